//! Coverage and binary masks: what a distance field or a trace is computed from.

/// Per-pixel coverage in [0, 1], row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f32>,
}

/// A binary mask, row-major, top row first; `true` is inside.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub inside: Vec<bool>,
}

impl Coverage {
    /// A pixel is inside when its coverage is at least `threshold`.
    pub fn threshold(&self, threshold: f32) -> Mask {
        Mask {
            width: self.width,
            height: self.height,
            inside: self.values.iter().map(|&value| value >= threshold).collect(),
        }
    }

    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.values[y * self.width + x]
    }
}

impl Mask {
    pub fn new(width: usize, height: usize, inside: Vec<bool>) -> Self {
        assert_eq!(inside.len(), width * height, "mask size");
        Self { width, height, inside }
    }

    /// Builds a mask from a predicate on pixel coordinates.
    pub fn from_fn(width: usize, height: usize, mut is_inside: impl FnMut(usize, usize) -> bool) -> Self {
        let mut inside = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                inside.push(is_inside(x, y));
            }
        }
        Self { width, height, inside }
    }

    pub fn at(&self, x: usize, y: usize) -> bool {
        self.inside[y * self.width + x]
    }

    pub fn inside_count(&self) -> usize {
        count_true(&self.inside)
    }
}

/// How many of `values` are `true`. Summed in bytes over blocks of 255, which the compiler
/// vectorises (`filter().count()` ran at 2.3 instructions a value).
pub fn count_true(values: &[bool]) -> usize {
    values.chunks(255).map(|block| usize::from(block.iter().fold(0u8, |sum, &value| sum + u8::from(value)))).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_inside_count_is_the_number_of_inside_pixels() {
        let mut random = sprig_runtime::sim::rng::SplitMix64::new(0x5eed_c0de);
        for (width, height) in [(0, 0), (1, 1), (255, 1), (256, 1), (17, 31), (509, 3), (1024, 70)] {
            for density in [0, 1, 50, 99, 100] {
                let mask = Mask::from_fn(width, height, |_, _| random.next_u64() % 100 < density);
                let mut brute = 0;
                for y in 0..height {
                    for x in 0..width {
                        brute += usize::from(mask.at(x, y));
                    }
                }
                assert_eq!(mask.inside_count(), brute, "{width}x{height} at {density} %");
            }
        }
    }
}
