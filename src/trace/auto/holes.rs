//! Holes in the paint: transparent areas the mask encloses (4-connected background pieces that
//! do not reach the image border). A speck of missing paint inside a branch would otherwise
//! thin into a loop and make the trace refuse the part; holes no wider than a fraction of the
//! branch's width around them are filled before thinning, larger ones are kept (a painted ring
//! or a self-touching curl) and described when the skeleton has a loop.

use crate::mask::Mask;
use crate::trace::spline::Vec2;

/// One enclosed transparent area.
#[derive(Debug, Clone, PartialEq)]
pub struct Hole {
    /// Mean of its pixel centres, part pixels.
    pub centre: Vec2,
    pub pixels: usize,
    /// Its larger bounding-box side, pixels.
    pub extent: usize,
    /// The width of the paint around it: twice the largest inside distance of the mask (as
    /// painted) within reach of the hole, the reach being the inside distance over the hole once
    /// it is filled.
    pub branch_width: f64,
    /// Its pixel indices.
    members: Vec<usize>,
}

/// Every enclosed transparent area of `mask`, in scan order of their first pixel.
pub(super) fn enclosed_holes(mask: &Mask) -> Vec<Hole> {
    let (width, height) = (mask.width, mask.height);
    let mut piece = vec![usize::MAX; width * height];
    let mut pieces: Vec<(Vec<usize>, bool)> = Vec::new();
    for start in 0..width * height {
        if mask.inside[start] || piece[start] != usize::MAX {
            continue;
        }
        let id = pieces.len();
        piece[start] = id;
        let mut members = vec![start];
        let mut touches_border = false;
        let mut cursor = 0;
        while cursor < members.len() {
            let index = members[cursor];
            cursor += 1;
            let (x, y) = (index % width, index / width);
            touches_border |= x == 0 || y == 0 || x + 1 == width || y + 1 == height;
            let mut visit = |next: usize| {
                if !mask.inside[next] && piece[next] == usize::MAX {
                    piece[next] = id;
                    members.push(next);
                }
            };
            if x > 0 {
                visit(index - 1);
            }
            if x + 1 < width {
                visit(index + 1);
            }
            if y > 0 {
                visit(index - width);
            }
            if y + 1 < height {
                visit(index + width);
            }
        }
        pieces.push((members, touches_border));
    }
    let holes: Vec<Vec<usize>> =
        pieces.into_iter().filter(|(_, touches_border)| !touches_border).map(|(members, _)| members).collect();
    if holes.is_empty() {
        return Vec::new();
    }
    let mut filled = mask.clone();
    for members in &holes {
        for &index in members {
            filled.inside[index] = true;
        }
    }
    let filled_field = crate::sdf::exact::signed_field(&filled);
    let painted_field = crate::sdf::exact::signed_field(mask);
    holes
        .into_iter()
        .map(|members| {
            let (mut sum, mut low, mut high) = ([0.0, 0.0], [usize::MAX; 2], [0usize; 2]);
            let mut reach = 0.0f64;
            for &index in &members {
                let (x, y) = (index % width, index / width);
                sum = [sum[0] + x as f64 + 0.5, sum[1] + y as f64 + 0.5];
                low = [low[0].min(x), low[1].min(y)];
                high = [high[0].max(x), high[1].max(y)];
                reach = reach.max(f64::from(filled_field.values[index]));
            }
            let reach = reach.ceil() as usize + 1;
            let mut deepest = 0.0f64;
            for y in low[1].saturating_sub(reach)..(high[1] + reach + 1).min(height) {
                for x in low[0].saturating_sub(reach)..(high[0] + reach + 1).min(width) {
                    deepest = deepest.max(f64::from(painted_field.values[y * width + x]));
                }
            }
            let count = members.len() as f64;
            Hole {
                centre: [sum[0] / count, sum[1] / count],
                pixels: members.len(),
                extent: (high[0] - low[0]).max(high[1] - low[1]) + 1,
                branch_width: 2.0 * (deepest + 0.5),
                members,
            }
        })
        .collect()
}

impl Hole {
    /// A hole of at most `max_pixels` and at most `fraction` of the branch's width across is a
    /// speck of missing paint.
    pub(super) fn is_small(&self, max_pixels: usize, fraction: f64) -> bool {
        self.pixels <= max_pixels && self.extent as f64 <= fraction * self.branch_width
    }

    pub(super) fn fill(&self, mask: &mut Mask) {
        for &index in &self.members {
            mask.inside[index] = true;
        }
    }

    /// Squared distance from `point` to the nearest of its pixel centres.
    pub(super) fn distance_squared_to(&self, point: Vec2, width: usize) -> f64 {
        self.members
            .iter()
            .map(|&index| {
                let (x, y) = ((index % width) as f64 + 0.5, (index / width) as f64 + 0.5);
                (x - point[0]).powi(2) + (y - point[1]).powi(2)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_areas_the_mask_encloses_are_holes_and_their_width_is_the_branchs() {
        // A 40x14 bar (rows 3..17) with a one-pixel hole at (12, 10) and a 3x3 hole at (30, 9),
        // in a 60x20 image: the background around the bar reaches the border and is no hole.
        let mask = Mask::from_fn(60, 20, |x, y| {
            let in_bar = (5..45).contains(&x) && (3..17).contains(&y);
            let speck = (x, y) == (12, 10);
            let square = (30..33).contains(&x) && (9..12).contains(&y);
            in_bar && !speck && !square
        });
        let holes = enclosed_holes(&mask);
        assert_eq!(holes.len(), 2);
        assert_eq!((holes[0].centre, holes[0].pixels, holes[0].extent), ([31.5, 10.5], 9, 3));
        assert_eq!((holes[1].centre, holes[1].pixels, holes[1].extent), ([12.5, 10.5], 1, 1));
        // The bar is 14 px tall (rows 3 to 16): at rows 9 and 10, away from the holes, the nearest
        // outside pixel centre is 7 px away, an inside distance of 6.5, so the width is
        // 2 x (6.5 + 0.5).
        for hole in &holes {
            assert_eq!(hole.branch_width, 14.0, "{hole:?}");
        }
        assert!(holes[1].is_small(1, 0.5) && holes[0].is_small(9, 0.25));
        assert!(!holes[0].is_small(9, 0.2) && !holes[0].is_small(8, 0.5));
    }
}
