//! Growth: each segment chases its full length exponentially from its start time
//! (docs/techniques.md §3.4), and the start times come from a depth map, bright parts first
//! (docs/techniques.md §3.5).

/// A segment counts as fully grown, and snaps to its full length, once it is within this fraction
/// of it. Far below what f32 lengths resolve, so the snap is invisible and the growth curve stays
/// the same at any step size.
pub const GROWN_TOLERANCE: f64 = 1e-7;

/// One step of the exponential chase, l <- L + (l - L) e^(-h / tau): the exact solution of
/// dl/dt = (L - l) / tau over `h`, so the result does not depend on how a span is split into steps.
/// Monotone towards `target`, never past it, for any `h >= 0`.
pub fn chase(length: f64, target: f64, h: f64, tau: f64) -> f64 {
    target + (length - target) * (-h / tau).exp()
}

/// The naive per-frame form, l += (L - l) h / tau, kept to measure what the exact form saves:
/// its error is O(h), it overshoots for h / tau > 1 and diverges for h / tau > 2.
pub fn chase_naive(length: f64, target: f64, h: f64, tau: f64) -> f64 {
    length + (target - length) * h / tau
}

/// Advances a segment's length over the step [time, time + h]. Before `start` the segment has
/// length 0; a step that straddles `start` chases only for the part after it.
pub fn advance(length: f64, target: f64, start: f64, tau: f64, time: f64, h: f64) -> f64 {
    let end = time + h;
    if end <= start || length >= target {
        return length;
    }
    let elapsed = end - start.max(time);
    let next = chase(length, target, elapsed, tau);
    if target - next <= GROWN_TOLERANCE * target { target } else { next }
}

/// The length at `time` in closed form, L (1 - e^(-(t - start) / tau)): what [`advance`] computes
/// step by step, up to the snap at [`GROWN_TOLERANCE`].
pub fn length_at(target: f64, start: f64, tau: f64, time: f64) -> f64 {
    if time <= start { 0.0 } else { -target * (-(time - start) / tau).exp_m1() }
}

/// The time by which a segment is fully grown (snapped to its length).
pub fn completion_time(start: f64, tau: f64) -> f64 {
    start + tau * (1.0 / GROWN_TOLERANCE).ln()
}

/// Start time of a segment whose base has depth-map brightness `brightness` (0 black .. 1 white),
/// for a growth that spreads over `duration` seconds: bright parts first, t = duration (1 - b).
/// Brightness outside [0, 1] is clamped, NaN counts as black.
pub fn start_from_depth(brightness: f32, duration: f32) -> f32 {
    let b = if brightness.is_nan() { 0.0 } else { brightness.clamp(0.0, 1.0) };
    duration * (1.0 - b)
}

/// The order in which segments start growing: by start time, ties by index, so equal times (an
/// all-black or all-white map, or any tie) give one deterministic order.
pub fn growth_order(starts: &[f32]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..starts.len() as u32).collect();
    order.sort_by(|&a, &b| starts[a as usize].total_cmp(&starts[b as usize]).then(a.cmp(&b)));
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chase_matches_the_closed_form_at_any_step() {
        for steps_per_second in [30.0, 60.0, 240.0, 7.3] {
            let h = 1.0 / steps_per_second;
            let mut length = 0.0;
            for n in 0..(3.0 * steps_per_second) as usize {
                length = chase(length, 10.0, h, 0.5);
                let exact = length_at(10.0, 0.0, 0.5, (n + 1) as f64 * h);
                assert!((length - exact).abs() < 1e-12, "{steps_per_second} Hz step {n}");
            }
        }
    }

    #[test]
    fn naive_chase_is_off_by_almost_one_percent_at_30_hz() {
        let (mut exact, mut naive) = (0.0, 0.0);
        for _ in 0..30 {
            exact = chase(exact, 1.0, 1.0 / 30.0, 0.5);
            naive = chase_naive(naive, 1.0, 1.0 / 30.0, 0.5);
        }
        // The research notes measured +9.1e-3 L at t = 1 s.
        assert!((naive - exact - 9.1e-3).abs() < 2e-4, "{}", naive - exact);
        // And it overshoots past h / tau = 1, diverges past 2.
        assert!(chase_naive(0.0, 1.0, 1.5, 1.0) > 1.0);
        let mut diverging = 0.0;
        for _ in 0..100 {
            diverging = chase_naive(diverging, 1.0, 2.5, 1.0);
        }
        assert!(diverging.abs() > 1e6);
    }

    #[test]
    fn growth_from_zero_is_monotone_never_overshoots_and_completes() {
        let (start, tau, target) = (0.31, 0.4, 3.0);
        let h = 1.0 / 60.0;
        let mut length = 0.0;
        let mut time = 0.0;
        while time < completion_time(start, tau) + h {
            let next = advance(length, target, start, tau, time, h);
            assert!(next >= length && next <= target && next.is_finite());
            length = next;
            time += h;
        }
        assert_eq!(length, target);
    }

    #[test]
    fn growth_curves_at_30_and_240_hz_agree_within_a_millionth() {
        let (start, tau, target) = (0.05, 0.5, 1.0);
        let (mut coarse, mut fine) = (0.0, 0.0);
        for frame in 0..300 {
            let t = f64::from(frame) / 30.0;
            coarse = advance(coarse, target, start, tau, t, 1.0 / 30.0);
            for sub in 0..8 {
                fine = advance(fine, target, start, tau, t + f64::from(sub) / 240.0, 1.0 / 240.0);
            }
            assert!((coarse - fine).abs() <= 1e-6 * target, "frame {frame}: {coarse} vs {fine}");
        }
    }

    #[test]
    fn a_segment_of_length_zero_stays_zero() {
        assert_eq!(advance(0.0, 0.0, 0.0, 0.5, 1.0, 1.0 / 60.0), 0.0);
    }

    #[test]
    fn depth_map_order_is_bright_first_with_ties_by_index() {
        assert_eq!(start_from_depth(1.0, 4.0), 0.0);
        assert_eq!(start_from_depth(0.0, 4.0), 4.0);
        assert_eq!(start_from_depth(f32::NAN, 4.0), 4.0);
        let black: Vec<f32> = [0.0; 5].iter().map(|&b| start_from_depth(b, 2.0)).collect();
        assert_eq!(growth_order(&black), vec![0, 1, 2, 3, 4]);
        let white: Vec<f32> = [1.0; 3].iter().map(|&b| start_from_depth(b, 2.0)).collect();
        assert_eq!(growth_order(&white), vec![0, 1, 2]);
        let ties: Vec<f32> = [0.5, 1.0, 0.5, 0.0, 1.0].iter().map(|&b| start_from_depth(b, 2.0)).collect();
        assert_eq!(growth_order(&ties), vec![1, 4, 0, 2, 3]);
    }
}
