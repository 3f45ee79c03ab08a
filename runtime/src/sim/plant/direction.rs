//! The direction of an angle, exact to one rounding, without a library call in the hot loops.

use glam::Vec2;

/// The direction `(cos angle, sin angle)` to within one f32 rounding per component, from basic
/// arithmetic only: inlined in the hot loops (a libm call spills every live float register) and the
/// same on every machine. The angle is reduced by the nearest multiple of pi/2 in f64 (Cody and
/// Waite's two-part pi/2, exact for |angle| < 1.6e6), then the Taylor series of sin to r^9 and of
/// cos to r^10 are summed in f64 on |r| <= pi/4, where the first omitted terms are below 2e-9
/// (a thirtieth of an f32 rounding); beyond that range, and for non-finite angles, it falls back to
/// the f64 library.
#[inline]
pub fn direction_of(angle: f32) -> Vec2 {
    // pi/2 as a 33-bit head (so that k * head is exact for |k| < 2^20) and the rest.
    const HALF_PI_HEAD: f64 = 1.570_796_326_734_125_6;
    const HALF_PI_TAIL: f64 = 6.077_100_506_506_192e-11;
    // Adding and subtracting 1.5 * 2^52 rounds to the nearest integer.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let x = f64::from(angle);
    if x.abs() >= 1.6e6 || x.is_nan() {
        let (sin, cos) = x.sin_cos();
        return Vec2::new(cos as f32, sin as f32);
    }
    let shifted = x * std::f64::consts::FRAC_2_PI + ROUND;
    let k = shifted - ROUND;
    let r = (x - k * HALF_PI_HEAD) - k * HALF_PI_TAIL;
    let r2 = r * r;
    let sin = r + r * r2 * (-1.0 / 6.0 + r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0 + r2 * (1.0 / 362_880.0))));
    let cos =
        1.0 + r2 * (-0.5 + r2 * (1.0 / 24.0 + r2 * (-1.0 / 720.0 + r2 * (1.0 / 40_320.0 + r2 * (-1.0 / 3_628_800.0)))));
    // Rotate (cos r, sin r) by k quarter turns: multiplying by 0 and 1 is exact, and takes no branch.
    const QUARTER_TURNS: [[f64; 2]; 4] = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]];
    // The low mantissa bits of `shifted` hold k in two's complement (1.5 * 2^52 is a multiple of 4).
    let [turn_cos, turn_sin] = QUARTER_TURNS[(shifted.to_bits() & 3) as usize];
    Vec2::new((turn_cos * cos - turn_sin * sin) as f32, (turn_sin * cos + turn_cos * sin) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direction_of_is_within_one_rounding_of_the_exact_direction() {
        let mut angles: Vec<f32> = (-20_000..=20_000).map(|k| k as f32 * 1.37e-3).collect();
        // Near multiples of pi/2, where one component is tiny and only relative error tells.
        for k in -8..=8 {
            let at = k as f32 * std::f32::consts::FRAC_PI_2;
            angles.extend([at, f32::from_bits(at.to_bits() + 1), f32::from_bits(at.to_bits().saturating_sub(1))]);
        }
        angles.extend([1e3, -7.5e4, 1.2e6, 3e6, -1e9, 0.0, -0.0]);
        for angle in angles {
            let exact = (f64::from(angle).cos(), f64::from(angle).sin());
            let got = direction_of(angle);
            for (value, exact) in [(got.x, exact.0), (got.y, exact.1)] {
                let error = (f64::from(value) - exact).abs();
                assert!(error <= f64::from(f32::EPSILON) * exact.abs().max(1e-30), "angle {angle}: {value} vs {exact}");
            }
        }
        assert!(direction_of(f32::NAN).is_nan() && direction_of(f32::INFINITY).is_nan());
    }
}
