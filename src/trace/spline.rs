//! The smooth spine of a branch: an interpolating spline through the trace's points with
//! centripetal (square-root-of-chord) knots, reparameterised by arc length.
//!
//! Two spline families are offered. Both use the centripetal knot spacing of Yuksel, Schaefer and
//! Keyser, "Parameterization and applications of Catmull-Rom curves", CAD 43 (2011), which cannot
//! form cusps or self-intersections within a span:
//! - [`SplineKind::Natural`]: a global C2 natural cubic spline per coordinate, as ImageJ's
//!   `PolygonRoi.fitSplineForStraightening` builds (zero second derivative at both ends);
//! - [`SplineKind::CatmullRom`]: the local C1 centripetal Catmull-Rom spline (moving one point
//!   moves only the two spans beside it).
//!
//! Every span is stored in Hermite form (end points and end derivatives with respect to the knot
//! parameter), then tabulated by arc length so that [`Spine::at`] answers in constant time.

use serde::{Deserialize, Serialize};

/// A 2-D point or vector in image pixels (x right, y down).
pub type Vec2 = [f64; 2];

/// Which interpolating spline smooths the trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SplineKind {
    /// Global natural cubic spline with square-root-of-chord knots.
    #[default]
    Natural,
    /// Local centripetal Catmull-Rom spline.
    CatmullRom,
}

/// Arc-length spacing of the spine's table, in pixels. Between table entries the position is a
/// cubic Hermite interpolant, accurate to far below 1e-4 px at this spacing.
const TABLE_STEP: f64 = 0.125;

/// Consecutive points closer than this (pixels) are merged: they carry no direction.
pub const DUPLICATE_DISTANCE: f64 = 1e-3;

/// Where the spine is at one arc length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpinePoint {
    pub position: Vec2,
    /// Unit tangent, base to tip.
    pub tangent: Vec2,
    /// Unit normal: the tangent turned by +90 degrees in the angle convention (from +x towards
    /// +y), which is the branch's right-hand side when looking from base to tip on screen.
    pub normal: Vec2,
    /// Signed curvature in 1/px, positive when the tangent turns towards +angle.
    pub curvature: f64,
}

/// A spline through a branch's points, tabulated by arc length.
#[derive(Debug, Clone)]
pub struct Spine {
    length: f64,
    /// Table entries every [`TABLE_STEP`] px, plus one at exactly `length`.
    table: Vec<SpinePoint>,
    /// Arc length of each input point (after merging duplicates) along the spine.
    knot_arc_lengths: Vec<f64>,
}

/// One cubic span in Hermite form over the knot interval [0, h].
#[derive(Debug, Clone, Copy)]
struct HermiteSpan {
    p0: Vec2,
    p1: Vec2,
    /// Derivatives with respect to the knot parameter at both ends.
    d0: Vec2,
    d1: Vec2,
    h: f64,
}

impl HermiteSpan {
    /// Position, first and second derivative at knot parameter t in [0, h].
    fn eval(&self, t: f64) -> (Vec2, Vec2, Vec2) {
        let u = t / self.h;
        let (h00, h10, h01, h11) = (
            2.0 * u * u * u - 3.0 * u * u + 1.0,
            u * u * u - 2.0 * u * u + u,
            -2.0 * u * u * u + 3.0 * u * u,
            u * u * u - u * u,
        );
        let (g00, g10, g01, g11) =
            (6.0 * u * u - 6.0 * u, 3.0 * u * u - 4.0 * u + 1.0, -6.0 * u * u + 6.0 * u, 3.0 * u * u - 2.0 * u);
        let (k00, k10, k01, k11) = (12.0 * u - 6.0, 6.0 * u - 4.0, -12.0 * u + 6.0, 6.0 * u - 2.0);
        let mut position = [0.0; 2];
        let mut first = [0.0; 2];
        let mut second = [0.0; 2];
        for axis in 0..2 {
            let (p0, p1, m0, m1) = (self.p0[axis], self.p1[axis], self.d0[axis] * self.h, self.d1[axis] * self.h);
            position[axis] = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1;
            first[axis] = (g00 * p0 + g10 * m0 + g01 * p1 + g11 * m1) / self.h;
            second[axis] = (k00 * p0 + k10 * m0 + k01 * p1 + k11 * m1) / (self.h * self.h);
        }
        (position, first, second)
    }

    /// Arc length over [a, b] by 5-point Gauss-Legendre quadrature.
    fn arc_length(&self, a: f64, b: f64) -> f64 {
        const NODES: [f64; 5] =
            [0.0, -0.538_469_310_105_683, 0.538_469_310_105_683, -0.906_179_845_938_664, 0.906_179_845_938_664];
        const WEIGHTS: [f64; 5] = [
            0.568_888_888_888_889,
            0.478_628_670_499_366,
            0.478_628_670_499_366,
            0.236_926_885_056_189,
            0.236_926_885_056_189,
        ];
        let (mid, half) = ((a + b) / 2.0, (b - a) / 2.0);
        NODES.iter().zip(WEIGHTS).map(|(node, weight)| weight * norm(self.eval(mid + half * node).1)).sum::<f64>()
            * half
    }
}

impl Spine {
    /// Builds the spine through `points` (pixels). Duplicate consecutive points are merged; fewer
    /// than two distinct points is an error message for the caller to put in context.
    pub fn through(points: &[Vec2], kind: SplineKind) -> Result<Self, String> {
        Self::through_within(points, kind, f64::INFINITY)
    }

    /// [`Spine::through`], refused before the arc-length table is allocated when the spine is
    /// longer than `max_length` pixels (the table costs about 512 bytes per pixel of length).
    pub fn through_within(points: &[Vec2], kind: SplineKind, max_length: f64) -> Result<Self, String> {
        let mut distinct: Vec<Vec2> = Vec::with_capacity(points.len());
        for &point in points {
            if !(point[0].is_finite() && point[1].is_finite()) {
                return Err(format!("point ({}, {}) is not a finite number", point[0], point[1]));
            }
            if distinct.last().is_none_or(|&last| distance(last, point) > DUPLICATE_DISTANCE) {
                distinct.push(point);
            }
        }
        if distinct.len() < 2 {
            return Err(format!("needs at least two distinct points, has {} ({} given)", distinct.len(), points.len()));
        }
        let spans = match kind {
            SplineKind::Natural => natural_spans(&distinct),
            SplineKind::CatmullRom => catmull_rom_spans(&distinct),
        };
        Self::tabulate(&spans, max_length)
    }

    fn tabulate(spans: &[HermiteSpan], max_length: f64) -> Result<Self, String> {
        // Fine sub-intervals per span give a monotone (t, s) table to invert.
        const SUBDIVISIONS: usize = 32;
        let mut knots = Vec::with_capacity(spans.len() * SUBDIVISIONS + 1); // (span, t, s)
        let mut knot_arc_lengths = vec![0.0];
        let mut s = 0.0;
        knots.push((0usize, 0.0, 0.0));
        for (index, span) in spans.iter().enumerate() {
            for step in 0..SUBDIVISIONS {
                let (a, b) =
                    (span.h * step as f64 / SUBDIVISIONS as f64, span.h * (step + 1) as f64 / SUBDIVISIONS as f64);
                s += span.arc_length(a, b);
                knots.push((index, b, s));
            }
            knot_arc_lengths.push(s);
        }
        let length = s;
        if length.is_nan() || length > max_length {
            return Err(format!(
                "is {length:.0} px long along its spline, over the {max_length:.0} px left of the trace's length limit"
            ));
        }
        let count = (length / TABLE_STEP).floor() as usize;
        let mut table = Vec::with_capacity(count + 2);
        let mut cursor = 0;
        let sample = |target: f64, cursor: &mut usize| {
            while *cursor + 1 < knots.len() - 1 && knots[*cursor + 1].2 < target {
                *cursor += 1;
            }
            let (span_index, t_end, s_end) = knots[*cursor + 1];
            let (_, t_start_raw, s_start) = knots[*cursor];
            let t_start = if knots[*cursor].0 == span_index { t_start_raw } else { 0.0 };
            let span = &spans[span_index];
            // Newton on s(t) = target inside the sub-interval, started from linear interpolation.
            let fraction = if s_end > s_start { (target - s_start) / (s_end - s_start) } else { 0.0 };
            let mut t = t_start + fraction.clamp(0.0, 1.0) * (t_end - t_start);
            for _ in 0..3 {
                let speed = norm(span.eval(t).1);
                if speed <= 0.0 {
                    break;
                }
                let error = s_start + span.arc_length(t_start, t) - target;
                t = (t - error / speed).clamp(t_start, t_end);
            }
            let (position, first, second) = span.eval(t);
            point_from_derivatives(position, first, second)
        };
        for index in 0..=count {
            table.push(sample(index as f64 * TABLE_STEP, &mut cursor));
        }
        if length - count as f64 * TABLE_STEP > 1e-9 {
            table.push(sample(length, &mut cursor));
        }
        Ok(Self { length, table, knot_arc_lengths })
    }

    /// Total arc length in pixels.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Arc length of every distinct input point.
    pub fn knot_arc_lengths(&self) -> &[f64] {
        &self.knot_arc_lengths
    }

    /// The spine at arc length `s`; outside [0, length] it continues straight along the end
    /// tangent (so sampling may reach past the ends).
    pub fn at(&self, s: f64) -> SpinePoint {
        if s <= 0.0 {
            return extend(self.table[0], s);
        }
        if s >= self.length {
            let end = self.table[self.table.len() - 1];
            return extend(end, s - self.length);
        }
        let index = ((s / TABLE_STEP).floor() as usize).min(self.table.len() - 2);
        let (a, b) = (self.table[index], self.table[index + 1]);
        let s_a = index as f64 * TABLE_STEP;
        let s_b = if index + 1 == self.table.len() - 1 { self.length } else { s_a + TABLE_STEP };
        let h = s_b - s_a;
        let u = ((s - s_a) / h).clamp(0.0, 1.0);
        // Cubic Hermite on the unit-speed tangents.
        let (h00, h10, h01, h11) = (
            2.0 * u * u * u - 3.0 * u * u + 1.0,
            u * u * u - 2.0 * u * u + u,
            -2.0 * u * u * u + 3.0 * u * u,
            u * u * u - u * u,
        );
        let position = [
            h00 * a.position[0] + h10 * h * a.tangent[0] + h01 * b.position[0] + h11 * h * b.tangent[0],
            h00 * a.position[1] + h10 * h * a.tangent[1] + h01 * b.position[1] + h11 * h * b.tangent[1],
        ];
        let tangent =
            normalize([a.tangent[0] * (1.0 - u) + b.tangent[0] * u, a.tangent[1] * (1.0 - u) + b.tangent[1] * u]);
        SpinePoint {
            position,
            tangent,
            normal: [-tangent[1], tangent[0]],
            curvature: a.curvature * (1.0 - u) + b.curvature * u,
        }
    }

    /// Tangent angle at `s`, radians from +x towards +y.
    pub fn angle_at(&self, s: f64) -> f64 {
        let tangent = self.at(s).tangent;
        tangent[1].atan2(tangent[0])
    }

    /// Arc length of the spine point nearest to `point` (a dense scan, then a local refinement).
    pub fn nearest_arc_length(&self, point: Vec2) -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for (index, entry) in self.table.iter().enumerate() {
            let d = distance(entry.position, point);
            if d < best.0 {
                best = (d, (index as f64 * TABLE_STEP).min(self.length));
            }
        }
        // Project onto the local tangent to go below the table step.
        let spine_point = self.at(best.1);
        let along = (point[0] - spine_point.position[0]) * spine_point.tangent[0]
            + (point[1] - spine_point.position[1]) * spine_point.tangent[1];
        (best.1 + along.clamp(-TABLE_STEP, TABLE_STEP)).clamp(0.0, self.length)
    }

    /// Largest |curvature| over [a, b], from the table.
    pub fn max_curvature(&self, a: f64, b: f64) -> f64 {
        let first = ((a / TABLE_STEP).floor() as usize).min(self.table.len() - 1);
        let last = ((b / TABLE_STEP).ceil() as usize).min(self.table.len() - 1);
        self.table[first..=last].iter().map(|entry| entry.curvature.abs()).fold(0.0, f64::max)
    }

    /// Total turning (radians) of the tangent over [a, b]: the integral of |curvature|.
    pub fn turning(&self, a: f64, b: f64) -> f64 {
        let steps = (((b - a) / TABLE_STEP).ceil() as usize).max(1);
        let h = (b - a) / steps as f64;
        (0..steps).map(|i| self.at(a + (i as f64 + 0.5) * h).curvature.abs() * h).sum()
    }
}

fn point_from_derivatives(position: Vec2, first: Vec2, second: Vec2) -> SpinePoint {
    let speed = norm(first);
    let tangent = if speed > 0.0 { [first[0] / speed, first[1] / speed] } else { [1.0, 0.0] };
    let curvature =
        if speed > 0.0 { (first[0] * second[1] - first[1] * second[0]) / (speed * speed * speed) } else { 0.0 };
    SpinePoint { position, tangent, normal: [-tangent[1], tangent[0]], curvature }
}

fn extend(end: SpinePoint, ds: f64) -> SpinePoint {
    SpinePoint {
        position: [end.position[0] + ds * end.tangent[0], end.position[1] + ds * end.tangent[1]],
        curvature: 0.0,
        ..end
    }
}

/// Centripetal knot intervals: the square root of the chord length.
fn knot_intervals(points: &[Vec2]) -> Vec<f64> {
    points.windows(2).map(|pair| distance(pair[0], pair[1]).sqrt()).collect()
}

/// Natural cubic spline per coordinate over centripetal knots (second derivative zero at both
/// ends), solved with the tridiagonal (Thomas) algorithm, returned as Hermite spans.
fn natural_spans(points: &[Vec2]) -> Vec<HermiteSpan> {
    let h = knot_intervals(points);
    let n = points.len();
    // Unknowns: second derivatives M_i; M_0 = M_{n-1} = 0.
    let mut second = vec![[0.0; 2]; n];
    if n > 2 {
        let inner = n - 2;
        let mut diagonal = vec![0.0; inner];
        let mut upper = vec![0.0; inner];
        let mut rhs = vec![[0.0; 2]; inner];
        for i in 0..inner {
            let (h0, h1) = (h[i], h[i + 1]);
            diagonal[i] = 2.0 * (h0 + h1);
            upper[i] = h1;
            for axis in 0..2 {
                rhs[i][axis] = 6.0
                    * ((points[i + 2][axis] - points[i + 1][axis]) / h1 - (points[i + 1][axis] - points[i][axis]) / h0);
            }
        }
        // Forward sweep (the sub-diagonal of row i is h[i]).
        for i in 1..inner {
            let factor = h[i] / diagonal[i - 1];
            diagonal[i] -= factor * upper[i - 1];
            for axis in 0..2 {
                rhs[i][axis] -= factor * rhs[i - 1][axis];
            }
        }
        for i in (0..inner).rev() {
            for axis in 0..2 {
                let next = if i + 1 < inner { second[i + 2][axis] } else { 0.0 };
                second[i + 1][axis] = (rhs[i][axis] - upper[i] * next) / diagonal[i];
            }
        }
    }
    (0..n - 1)
        .map(|i| {
            let hi = h[i];
            let mut d0 = [0.0; 2];
            let mut d1 = [0.0; 2];
            for axis in 0..2 {
                let slope = (points[i + 1][axis] - points[i][axis]) / hi;
                d0[axis] = slope - hi * (2.0 * second[i][axis] + second[i + 1][axis]) / 6.0;
                d1[axis] = slope + hi * (second[i][axis] + 2.0 * second[i + 1][axis]) / 6.0;
            }
            HermiteSpan { p0: points[i], p1: points[i + 1], d0, d1, h: hi }
        })
        .collect()
}

/// Centripetal Catmull-Rom spans; the missing neighbours at the ends are reflections
/// (p[-1] = 2 p[0] - p[1]), which keeps the end spans free of overshoot.
fn catmull_rom_spans(points: &[Vec2]) -> Vec<HermiteSpan> {
    let n = points.len();
    let mut extended = Vec::with_capacity(n + 2);
    extended.push(sub(scale(points[0], 2.0), points[1]));
    extended.extend_from_slice(points);
    extended.push(sub(scale(points[n - 1], 2.0), points[n - 2]));
    let h = knot_intervals(&extended);
    // Derivative at extended[i] (1 ..= n), w.r.t. the knot parameter.
    let derivative = |i: usize| -> Vec2 {
        let (h0, h1) = (h[i - 1], h[i]);
        let mut d = [0.0; 2];
        for (axis, value) in d.iter_mut().enumerate() {
            let (a, b, c) = (extended[i - 1][axis], extended[i][axis], extended[i + 1][axis]);
            *value = (b - a) / h0 - (c - a) / (h0 + h1) + (c - b) / h1;
        }
        d
    };
    (1..n)
        .map(|i| HermiteSpan {
            p0: extended[i],
            p1: extended[i + 1],
            d0: derivative(i),
            d1: derivative(i + 1),
            h: h[i],
        })
        .collect()
}

pub fn distance(a: Vec2, b: Vec2) -> f64 {
    norm(sub(a, b))
}

pub fn norm(v: Vec2) -> f64 {
    v[0].hypot(v[1])
}

pub fn sub(a: Vec2, b: Vec2) -> Vec2 {
    [a[0] - b[0], a[1] - b[1]]
}

pub fn add(a: Vec2, b: Vec2) -> Vec2 {
    [a[0] + b[0], a[1] + b[1]]
}

pub fn scale(v: Vec2, factor: f64) -> Vec2 {
    [v[0] * factor, v[1] * factor]
}

pub fn normalize(v: Vec2) -> Vec2 {
    let length = norm(v);
    if length > 0.0 { [v[0] / length, v[1] / length] } else { [1.0, 0.0] }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(angle: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let wrapped = angle - tau * (angle / tau).round();
    if wrapped <= -std::f64::consts::PI { wrapped + tau } else { wrapped }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle_points(radius: f64, spacing: f64, arc: f64) -> Vec<Vec2> {
        let count = (arc * radius / spacing).round() as usize;
        (0..=count)
            .map(|i| {
                let angle = arc * i as f64 / count as f64;
                [100.0 + radius * angle.cos(), 100.0 + radius * angle.sin()]
            })
            .collect()
    }

    #[test]
    fn a_straight_line_has_its_chord_length_and_no_curvature() {
        for kind in [SplineKind::Natural, SplineKind::CatmullRom] {
            let spine = Spine::through(&[[1.0, 2.0], [4.0, 6.0], [7.0, 10.0], [10.0, 14.0]], kind).expect("spine");
            assert!((spine.length() - 15.0).abs() < 1e-9, "{kind:?}: {}", spine.length());
            let middle = spine.at(7.5);
            assert!((middle.position[0] - 5.5).abs() < 1e-9 && (middle.position[1] - 8.0).abs() < 1e-9);
            assert!(middle.curvature.abs() < 1e-9);
            assert!((middle.tangent[0] - 0.6).abs() < 1e-12 && (middle.tangent[1] - 0.8).abs() < 1e-12);
        }
    }

    #[test]
    fn a_densely_sampled_circle_is_reproduced_in_position_length_and_curvature() {
        for kind in [SplineKind::Natural, SplineKind::CatmullRom] {
            let radius = 24.0;
            let spine = Spine::through(&circle_points(radius, 2.0, 4.0), kind).expect("spine");
            assert!((spine.length() - radius * 4.0).abs() < 0.01, "{kind:?}: length {}", spine.length());
            for i in 10..90 {
                let point = spine.at(i as f64);
                let r = distance(point.position, [100.0, 100.0]);
                assert!((r - radius).abs() < 1e-3, "{kind:?} at {i}: radius {r}");
                // Counter-clockwise in the math sense (angle grows): y down turns towards +angle.
                assert!((point.curvature - 1.0 / radius).abs() < 2e-3, "{kind:?} at {i}: {}", point.curvature);
            }
        }
    }

    #[test]
    fn the_normal_is_the_tangent_turned_towards_plus_y() {
        let spine = Spine::through(&[[0.0, 0.0], [10.0, 0.0]], SplineKind::Natural).expect("spine");
        let point = spine.at(5.0);
        assert_eq!(point.normal, [0.0, 1.0]);
    }

    #[test]
    fn duplicate_points_are_merged_and_a_single_point_is_refused() {
        let spine = Spine::through(&[[0.0, 0.0], [0.0, 0.0], [5.0, 0.0]], SplineKind::CatmullRom).expect("spine");
        assert_eq!(spine.knot_arc_lengths().len(), 2);
        assert!(Spine::through(&[[3.0, 3.0], [3.0, 3.0]], SplineKind::Natural).is_err());
        assert!(Spine::through(&[[f64::NAN, 3.0], [4.0, 3.0]], SplineKind::Natural).is_err());
    }

    #[test]
    fn beyond_the_ends_the_spine_continues_straight() {
        let spine = Spine::through(&[[0.0, 0.0], [10.0, 0.0]], SplineKind::Natural).expect("spine");
        for (s, x) in [(-2.0, -2.0), (12.0, 12.0)] {
            let position = spine.at(s).position;
            assert!((position[0] - x).abs() < 1e-9 && position[1].abs() < 1e-9, "{position:?}");
        }
    }

    #[test]
    fn nearest_arc_length_finds_the_foot_of_the_perpendicular() {
        let spine = Spine::through(&[[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]], SplineKind::Natural).expect("spine");
        assert!((spine.nearest_arc_length([7.3, 4.0]) - 7.3).abs() < 1e-9);
    }

    #[test]
    fn wrap_angle_lands_in_the_half_open_interval() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5 - 4.0 * PI) - 0.5).abs() < 1e-12);
    }
}
