//! Zhang-Suen thinning (Zhang and Suen, "A fast parallel algorithm for thinning digital patterns",
//! CACM 27(3), 1984): the mask becomes a one-pixel skeleton.

use crate::mask::Mask;

/// Zhang-Suen thinning; beyond the image counts as background.
pub fn zhang_suen(mask: &Mask) -> Vec<bool> {
    let (width, height) = (mask.width, mask.height);
    let mut on = mask.inside.clone();
    let at = |on: &[bool], x: i64, y: i64| -> bool {
        x >= 0 && y >= 0 && (x as usize) < width && (y as usize) < height && on[y as usize * width + x as usize]
    };
    let mut removals = Vec::new();
    loop {
        let mut changed = false;
        for step in 0..2 {
            removals.clear();
            for y in 0..height as i64 {
                for x in 0..width as i64 {
                    if !on[y as usize * width + x as usize] {
                        continue;
                    }
                    // P2..P9 clockwise from north.
                    let p = [
                        at(&on, x, y - 1),
                        at(&on, x + 1, y - 1),
                        at(&on, x + 1, y),
                        at(&on, x + 1, y + 1),
                        at(&on, x, y + 1),
                        at(&on, x - 1, y + 1),
                        at(&on, x - 1, y),
                        at(&on, x - 1, y - 1),
                    ];
                    let count = p.iter().filter(|&&v| v).count();
                    if !(2..=6).contains(&count) {
                        continue;
                    }
                    let transitions = (0..8).filter(|&i| !p[i] && p[(i + 1) % 8]).count();
                    if transitions != 1 {
                        continue;
                    }
                    let (p2, p4, p6, p8) = (p[0], p[2], p[4], p[6]);
                    // Step 1 needs P2.P4.P6 = 0 and P4.P6.P8 = 0; step 2 P2.P4.P8 = 0 and P2.P6.P8 = 0.
                    let keep = if step == 0 { p4 && p6 && (p2 || p8) } else { p2 && p8 && (p4 || p6) };
                    if !keep {
                        removals.push(y as usize * width + x as usize);
                    }
                }
            }
            for &index in &removals {
                on[index] = false;
            }
            changed |= !removals.is_empty();
        }
        if !changed {
            return on;
        }
    }
}

#[cfg(test)]
mod tests {
    use sprig_runtime::sim::rng::SplitMix64;

    use super::*;

    #[test]
    fn thinning_a_bar_leaves_a_one_pixel_line_along_its_middle() {
        let mask = Mask::from_fn(30, 9, |x, y| (3..27).contains(&x) && (2..7).contains(&y));
        let skeleton = zhang_suen(&mask);
        for y in 0..9 {
            for x in 6..24 {
                assert_eq!(skeleton[y * 30 + x], y == 4, "({x}, {y})");
            }
        }
    }

    /// Zhang-Suen thinning written as the paper states it, on a copy of the image padded with one
    /// ring of background (the production rule: beyond the image is background). P2..P9 are the
    /// neighbours of P1 clockwise from north; B(P1) counts the ones among them, A(P1) the 0 -> 1
    /// patterns in P2, P3, ..., P9, P2. The first sub-iteration deletes P1 when 2 <= B(P1) <= 6,
    /// A(P1) = 1, P2 * P4 * P6 = 0 and P4 * P6 * P8 = 0; the second when the same holds with
    /// P2 * P4 * P8 = 0 and P2 * P6 * P8 = 0. Every deletion of a sub-iteration is decided on the
    /// image as it was before it; the iterations go on until one deletes nothing.
    fn zhang_suen_by_definition(mask: &Mask) -> Vec<bool> {
        let (width, height) = (mask.width, mask.height);
        // image[row][column], one background pixel all round.
        let mut image = vec![vec![0u8; width + 2]; height + 2];
        for y in 0..height {
            for x in 0..width {
                image[y + 1][x + 1] = u8::from(mask.inside[y * width + x]);
            }
        }
        loop {
            let mut deleted_any = false;
            for sub_iteration in [1, 2] {
                let before = image.clone();
                for i in 1..=height {
                    for j in 1..=width {
                        if before[i][j] == 0 {
                            continue;
                        }
                        let p2 = before[i - 1][j];
                        let p3 = before[i - 1][j + 1];
                        let p4 = before[i][j + 1];
                        let p5 = before[i + 1][j + 1];
                        let p6 = before[i + 1][j];
                        let p7 = before[i + 1][j - 1];
                        let p8 = before[i][j - 1];
                        let p9 = before[i - 1][j - 1];
                        let b = p2 + p3 + p4 + p5 + p6 + p7 + p8 + p9;
                        let sequence = [p2, p3, p4, p5, p6, p7, p8, p9, p2];
                        let a = sequence.windows(2).filter(|pair| pair[0] == 0 && pair[1] == 1).count();
                        let (c, d) = if sub_iteration == 1 {
                            (p2 * p4 * p6, p4 * p6 * p8)
                        } else {
                            (p2 * p4 * p8, p2 * p6 * p8)
                        };
                        if (2..=6).contains(&b) && a == 1 && c == 0 && d == 0 {
                            image[i][j] = 0;
                            deleted_any = true;
                        }
                    }
                }
            }
            if !deleted_any {
                break;
            }
        }
        (0..height).flat_map(|y| (0..width).map(move |x| (x, y))).map(|(x, y)| image[y + 1][x + 1] == 1).collect()
    }

    /// A random small mask: noise of a random density, or a union of a few random rectangles.
    fn random_mask(rng: &mut SplitMix64) -> Mask {
        let width = 1 + (rng.next_u64() % 14) as usize;
        let height = 1 + (rng.next_u64() % 14) as usize;
        if rng.next_u64().is_multiple_of(2) {
            let density = 0.2 + 0.7 * rng.next_f64();
            let inside: Vec<bool> = (0..width * height).map(|_| rng.next_f64() < density).collect();
            Mask::from_fn(width, height, |x, y| inside[y * width + x])
        } else {
            let rectangles: Vec<[usize; 4]> = (0..1 + rng.next_u64() % 4)
                .map(|_| {
                    let (x0, y0) =
                        ((rng.next_u64() % width as u64) as usize, (rng.next_u64() % height as u64) as usize);
                    let (x1, y1) = (x0 + 1 + (rng.next_u64() % 8) as usize, y0 + 1 + (rng.next_u64() % 8) as usize);
                    [x0, y0, x1, y1]
                })
                .collect();
            Mask::from_fn(width, height, |x, y| {
                rectangles.iter().any(|r| (r[0]..r[2]).contains(&x) && (r[1]..r[3]).contains(&y))
            })
        }
    }

    #[test]
    fn thinning_matches_the_papers_definition_pixel_for_pixel_on_random_masks() {
        let mut rng = SplitMix64::new(0x7a5e);
        for case in 0..3000 {
            let mask = random_mask(&mut rng);
            let expected = zhang_suen_by_definition(&mask);
            assert_eq!(
                zhang_suen(&mask),
                expected,
                "case {case}: {}x{} mask {:?}",
                mask.width,
                mask.height,
                mask.inside
            );
        }
        // Edge cases: empty, full, one pixel.
        for mask in
            [Mask::from_fn(5, 4, |_, _| false), Mask::from_fn(5, 4, |_, _| true), Mask::from_fn(1, 1, |_, _| true)]
        {
            assert_eq!(zhang_suen(&mask), zhang_suen_by_definition(&mask));
        }
    }
}
