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
        self.inside.iter().filter(|&&inside| inside).count()
    }
}
