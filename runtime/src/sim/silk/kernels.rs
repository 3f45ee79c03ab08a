//! The row kernels of the lane layout: one node (or link) row of every lane of a block, written
//! to vectorise, and the lane arrays they work on.

/// Chains per block: the width of the lane arrays every kernel loops over.
pub const LANES: usize = 16;
pub(super) type Lanes = [f64; LANES];
pub(super) const ZERO: Lanes = [0.0; LANES];

/// Below this length (m) a link has no direction: its constraint is skipped for the substep, and
/// the other links pull the nodes apart again.
pub const DEGENERATE_LENGTH: f64 = 1e-9;

/// The swing centre of a block's substep: the first node's position and velocity per lane.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pivot {
    pub(super) x: Lanes,
    pub(super) y: Lanes,
    pub(super) vx: Lanes,
    pub(super) vy: Lanes,
    /// Whether any lane damps radially at all.
    pub(super) damp: bool,
}

// The row kernels: one node (or link) of every lane of a block. Each takes its rows as separate
// reference parameters, which the compiler knows do not alias, and uses selects instead of
// branches, so the lane loops vectorise; they are kept out of line because inlined into the
// sweep they lose that knowledge and stay scalar (measured: 2.5x the instructions).

/// Position Verlet of one node row: `x+ = x + v h + a h^2` with `v h = x - x-` (docs/techniques.md §7.3), the radial
/// part of the velocity relative to the swing centre decaying by `damping_fraction`.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub(super) fn integrate_row(
    x: &mut Lanes,
    y: &mut Lanes,
    px: &mut Lanes,
    py: &mut Lanes,
    w: &Lanes,
    ax: &Lanes,
    ay: &Lanes,
    pivot: &Pivot,
    damping_fraction: &Lanes,
) {
    for lane in 0..LANES {
        let mut vx = x[lane] - px[lane];
        let mut vy = y[lane] - py[lane];
        if pivot.damp {
            let rx = pivot.x[lane] - x[lane];
            let ry = pivot.y[lane] - y[lane];
            let r2 = rx * rx + ry * ry;
            let inverse_r2 = if r2 > DEGENERATE_LENGTH * DEGENERATE_LENGTH { 1.0 / r2 } else { 0.0 };
            let radial =
                ((vx - pivot.vx[lane]) * rx + (vy - pivot.vy[lane]) * ry) * inverse_r2 * damping_fraction[lane];
            vx -= radial * rx;
            vy -= radial * ry;
        }
        let moving = w[lane] > 0.0;
        let next_x = x[lane] + vx + ax[lane];
        let next_y = y[lane] + vy + ay[lane];
        px[lane] = if moving { x[lane] } else { px[lane] };
        py[lane] = if moving { y[lane] } else { py[lane] };
        x[lane] = if moving { next_x } else { x[lane] };
        y[lane] = if moving { next_y } else { y[lane] };
    }
}

/// One XPBD projection of a link row with `lambda = 0` (see `ChainBlock::project_links`).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub(super) fn project_row(
    xa: &mut Lanes,
    ya: &mut Lanes,
    xb: &mut Lanes,
    yb: &mut Lanes,
    wa: &Lanes,
    wb: &Lanes,
    rest: &Lanes,
    inverse_denominator: &Lanes,
) {
    for lane in 0..LANES {
        let dx = xb[lane] - xa[lane];
        let dy = yb[lane] - ya[lane];
        let length = (dx * dx + dy * dy).sqrt();
        // A coincident pair has no direction: skip it this substep (its neighbours recover it).
        let valid = length > DEGENERATE_LENGTH;
        let inverse_length = if valid { 1.0 / length } else { 0.0 };
        let delta = -(length - rest[lane]) * inverse_denominator[lane];
        let delta = if valid { delta } else { 0.0 };
        let nx = dx * inverse_length * delta;
        let ny = dy * inverse_length * delta;
        xa[lane] -= wa[lane] * nx;
        ya[lane] -= wa[lane] * ny;
        xb[lane] += wb[lane] * nx;
        yb[lane] += wb[lane] * ny;
    }
}

/// The maximum node distance of node row `b` against its predecessor `a` (see
/// `ChainBlock::clamp_node_distance`).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub(super) fn clamp_distance_row(
    xb: &mut Lanes,
    yb: &mut Lanes,
    pxb: &mut Lanes,
    pyb: &mut Lanes,
    xa: &Lanes,
    ya: &Lanes,
    pxa: &Lanes,
    pya: &Lanes,
    w: &Lanes,
    max_distance: &Lanes,
) {
    if !any_longer(xb, yb, xa, ya, max_distance, w) {
        return;
    }
    for lane in 0..LANES {
        let dx = xb[lane] - xa[lane];
        let dy = yb[lane] - ya[lane];
        let length = (dx * dx + dy * dy).sqrt();
        let too_far = (length > max_distance[lane]) & (w[lane] > 0.0);
        let inverse_length = if too_far { 1.0 / length } else { 0.0 };
        let scale = max_distance[lane] * inverse_length - 1.0;
        let shift_x = if too_far { dx * scale } else { 0.0 };
        let shift_y = if too_far { dy * scale } else { 0.0 };
        let (nx, ny) = (dx * inverse_length, dy * inverse_length);
        let outward = ((xb[lane] - pxb[lane]) - (xa[lane] - pxa[lane])) * nx
            + ((yb[lane] - pyb[lane]) - (ya[lane] - pya[lane])) * ny;
        xb[lane] += shift_x;
        yb[lane] += shift_y;
        let removed = if outward > 0.0 { outward } else { 0.0 };
        pxb[lane] += shift_x + removed * nx;
        pyb[lane] += shift_y + removed * ny;
    }
}

/// The maximum node speed of one node row (see `ChainBlock::clamp_node_speed`).
#[inline(never)]
pub(super) fn clamp_speed_row(x: &Lanes, y: &Lanes, px: &mut Lanes, py: &mut Lanes, w: &Lanes, max_step: &Lanes) {
    if !any_longer(x, y, px, py, max_step, w) {
        return;
    }
    for lane in 0..LANES {
        let vx = x[lane] - px[lane];
        let vy = y[lane] - py[lane];
        let speed = (vx * vx + vy * vy).sqrt();
        let too_fast = (speed > max_step[lane]) & (w[lane] > 0.0);
        let keep = max_step[lane] / speed;
        px[lane] = if too_fast { x[lane] - vx * keep } else { px[lane] };
        py[lane] = if too_fast { y[lane] - vy * keep } else { py[lane] };
    }
}

/// Whether `(bx - ax, by - ay)` is longer than `limit` in any lane that moves (`w > 0`). The clamps
/// rarely act: they test squared lengths first and skip the row when no lane needs them.
#[inline(always)]
fn any_longer(bx: &Lanes, by: &Lanes, ax: &Lanes, ay: &Lanes, limit: &Lanes, w: &Lanes) -> bool {
    let mut any = false;
    for lane in 0..LANES {
        let dx = bx[lane] - ax[lane];
        let dy = by[lane] - ay[lane];
        any |= (dx * dx + dy * dy > limit[lane] * limit[lane]) & (w[lane] > 0.0);
    }
    any
}
