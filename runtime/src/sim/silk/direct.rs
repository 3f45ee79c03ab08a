//! The direct solve of a block's XPBD links: one Newton step on whole chains, the tridiagonal
//! system solved exactly by the Thomas algorithm (after Han and Harada 2013), with its scratch.

use super::kernels::{DEGENERATE_LENGTH, LANES, Lanes, ZERO};

/// Scratch of the direct solve: link directions and the Thomas algorithm's sweep values.
#[derive(Debug, Clone, Default)]
pub(super) struct DirectSolve {
    direction_x: Vec<Lanes>,
    direction_y: Vec<Lanes>,
    upper: Vec<Lanes>,
    right: Vec<Lanes>,
}

impl DirectSolve {
    /// Sizes the scratch for `links` links (once: a block's link count never changes).
    pub(super) fn prepare(&mut self, links: usize) {
        if self.upper.len() != links {
            for scratch in [&mut self.direction_x, &mut self.direction_y, &mut self.upper, &mut self.right] {
                *scratch = vec![ZERO; links];
            }
        }
    }

    /// One Newton step of XPBD on whole chains. With `n_i` the direction of link `i`, the system
    /// `A dl = -C - alpha~ lambda` has `A_ii = w_i + w_i+1 + alpha~` and
    /// `A_i,i+1 = -w_i+1 (n_i . n_i+1)`; it is weakly diagonally dominant, so the Thomas algorithm
    /// needs no pivoting. Then `x_i += w_i (n_i-1 dl_i-1 - n_i dl_i)`. A coincident link gets an
    /// empty row (dl = 0), like the Gauss-Seidel skip.
    /// `x`, `y`, `inverse_mass` are a block's node rows and `rest`, `lambda` its link rows.
    pub(super) fn solve(
        &mut self,
        x: &mut [Lanes],
        y: &mut [Lanes],
        inverse_mass: &[Lanes],
        rest: &[Lanes],
        lambda: &mut [Lanes],
        alpha_tilde: &Lanes,
    ) {
        let links = rest.len();
        // Directions and right-hand sides `-C - alpha~ lambda` (0 for a coincident link).
        for link in 0..links {
            for lane in 0..LANES {
                let dx = x[link + 1][lane] - x[link][lane];
                let dy = y[link + 1][lane] - y[link][lane];
                let length = (dx * dx + dy * dy).sqrt();
                let valid = length > DEGENERATE_LENGTH;
                let inverse_length = if valid { 1.0 / length } else { 0.0 };
                self.direction_x[link][lane] = dx * inverse_length;
                self.direction_y[link][lane] = dy * inverse_length;
                let right = -(length - rest[link][lane]) - alpha_tilde[lane] * lambda[link][lane];
                self.right[link][lane] = if valid { right } else { 0.0 };
            }
        }
        // Thomas forward sweep: `upper` becomes c'_i = c_i / p_i and `right` d'_i, with the pivot
        // p_i = b_i - a_i c'_i-1 and a_i = c_i-1 (the matrix is symmetric).
        let mut previous_upper = ZERO;
        let mut previous_right = ZERO;
        for link in 0..links {
            for lane in 0..LANES {
                let (nx, ny) = (self.direction_x[link][lane], self.direction_y[link][lane]);
                let wa = inverse_mass[link][lane];
                let wb = inverse_mass[link + 1][lane];
                let lower = if link > 0 {
                    -wa * (nx * self.direction_x[link - 1][lane] + ny * self.direction_y[link - 1][lane])
                } else {
                    0.0
                };
                let upper = if link + 1 < links {
                    -wb * (nx * self.direction_x[link + 1][lane] + ny * self.direction_y[link + 1][lane])
                } else {
                    0.0
                };
                let diagonal = wa + wb + alpha_tilde[lane];
                let pivot = diagonal - lower * previous_upper[lane];
                let inverse_pivot = if pivot > 1e-12 * diagonal { 1.0 / pivot } else { 0.0 };
                previous_upper[lane] = upper * inverse_pivot;
                previous_right[lane] = (self.right[link][lane] - lower * previous_right[lane]) * inverse_pivot;
                self.upper[link][lane] = previous_upper[lane];
                self.right[link][lane] = previous_right[lane];
            }
        }
        // Back substitution: dl_i = d'_i - c'_i dl_i+1, in place in `right`.
        for link in (0..links.saturating_sub(1)).rev() {
            for lane in 0..LANES {
                self.right[link][lane] -= self.upper[link][lane] * self.right[link + 1][lane];
            }
        }
        for link in 0..links {
            for lane in 0..LANES {
                let delta = self.right[link][lane];
                lambda[link][lane] += delta;
                let (nx, ny) = (self.direction_x[link][lane] * delta, self.direction_y[link][lane] * delta);
                let (wa, wb) = (inverse_mass[link][lane], inverse_mass[link + 1][lane]);
                x[link][lane] -= wa * nx;
                y[link][lane] -= wa * ny;
                x[link + 1][lane] += wb * nx;
                y[link + 1][lane] += wb * ny;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use crate::check::cases::silk as cases;
    use crate::sim::silk::{LinkSolver, SilkFrame, SilkSystem, SolverSettings};

    #[test]
    fn the_direct_solve_equals_gauss_seidel_on_a_single_link() {
        // One link has a 1x1 system: both solvers take the identical step.
        let chain = cases::laid_out(&cases::canonical_chain(1), DVec2::X);
        let frame = SilkFrame { gravity: cases::GRAVITY, wind: DVec2::ZERO, anchors: &[DVec2::ZERO] };
        let run = |solver| {
            let settings = SolverSettings { solver, ..SolverSettings::DEFAULT };
            let mut system =
                SilkSystem::new(settings, std::slice::from_ref(&chain), &[DVec2::ZERO]).expect("valid test chain");
            for _ in 0..30 {
                system.step(&frame);
            }
            system.positions(0)
        };
        let (a, b) = (run(LinkSolver::GaussSeidel), run(LinkSolver::Direct));
        for (p, q) in a.iter().zip(&b) {
            assert!(p.distance(*q) < 1e-12, "{p} {q}");
        }
    }
}
