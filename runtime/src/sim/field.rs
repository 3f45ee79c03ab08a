//! The narrow view of terrain that particles, silk attachments and picking need: a signed distance
//! in world units (docs/techniques.md §1.4, §8.6). The scene's terrain sampler implements it; the
//! analytic shapes here are exact fields for tests and for the error reports.
//!
//! Sign: positive inside the solid, negative in free space (the sidecar's convention, where the
//! mask's inside is the terrain).

use glam::Vec2;

/// A signed distance to the terrain surface, world units, positive inside the solid.
pub trait SignedDistance: Sync {
    fn distance(&self, point: Vec2) -> f32;

    /// Offset of the 4 normal samples around a contact point, world units (half a texel for a
    /// sampled field).
    fn normal_step(&self) -> f32;

    /// Largest `|sampled - true|` distance, world units (the quantisation of an 8-bit field). Swept
    /// collision keeps this much extra clearance so that it can never step through a wall.
    fn error_bound(&self) -> f32 {
        0.0
    }
}

/// The unit normal pointing out of the solid at `point`, from 4 samples (docs/techniques.md §1.4);
/// `None` where the field is flat (no direction).
pub fn outward_normal(field: &(impl SignedDistance + ?Sized), point: Vec2) -> Option<Vec2> {
    let step = field.normal_step();
    let gradient = Vec2::new(
        field.distance(point - Vec2::new(step, 0.0)) - field.distance(point + Vec2::new(step, 0.0)),
        field.distance(point - Vec2::new(0.0, step)) - field.distance(point + Vec2::new(0.0, step)),
    );
    gradient.try_normalize()
}

/// No terrain at all: free space everywhere.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoTerrain;

impl SignedDistance for NoTerrain {
    fn distance(&self, _point: Vec2) -> f32 {
        -1e30
    }

    fn normal_step(&self) -> f32 {
        0.5
    }
}

/// Solid on the side of a line opposite to `outward`.
#[derive(Debug, Clone, Copy)]
pub struct HalfPlane {
    pub point: Vec2,
    /// Unit normal pointing into free space.
    pub outward: Vec2,
}

impl SignedDistance for HalfPlane {
    fn distance(&self, point: Vec2) -> f32 {
        -(point - self.point).dot(self.outward)
    }

    fn normal_step(&self) -> f32 {
        0.5
    }
}

/// A solid disc.
#[derive(Debug, Clone, Copy)]
pub struct Disc {
    pub centre: Vec2,
    pub radius: f32,
}

impl SignedDistance for Disc {
    fn distance(&self, point: Vec2) -> f32 {
        self.radius - point.distance(self.centre)
    }

    fn normal_step(&self) -> f32 {
        0.5
    }
}

/// A solid axis-aligned box (walls, floors); the distance is exact inside and out.
#[derive(Debug, Clone, Copy)]
pub struct SolidBox {
    pub min: Vec2,
    pub max: Vec2,
}

impl SignedDistance for SolidBox {
    fn distance(&self, point: Vec2) -> f32 {
        let centre = (self.min + self.max) * 0.5;
        let half = (self.max - self.min) * 0.5;
        let q = (point - centre).abs() - half;
        let outside = q.max(Vec2::ZERO).length();
        let inside = q.x.max(q.y).min(0.0);
        -(outside + inside)
    }

    fn normal_step(&self) -> f32 {
        0.5
    }
}

/// The union of solids: exact in free space (the distance to the nearest one).
#[derive(Debug, Clone, Copy)]
pub struct Union<A, B>(pub A, pub B);

impl<A: SignedDistance, B: SignedDistance> SignedDistance for Union<A, B> {
    fn distance(&self, point: Vec2) -> f32 {
        self.0.distance(point).max(self.1.distance(point))
    }

    fn normal_step(&self) -> f32 {
        self.0.normal_step().min(self.1.normal_step())
    }

    fn error_bound(&self) -> f32 {
        self.0.error_bound().max(self.1.error_bound())
    }
}

impl<F: SignedDistance + ?Sized> SignedDistance for &F {
    fn distance(&self, point: Vec2) -> f32 {
        (**self).distance(point)
    }

    fn normal_step(&self) -> f32 {
        (**self).normal_step()
    }

    fn error_bound(&self) -> f32 {
        (**self).error_bound()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_field_is_the_euclidean_distance_outside_and_positive_inside() {
        let solid = SolidBox { min: Vec2::new(0.0, 0.0), max: Vec2::new(2.0, 1.0) };
        assert_eq!(solid.distance(Vec2::new(1.0, 0.5)), 0.5);
        assert_eq!(solid.distance(Vec2::new(5.0, 0.5)), -3.0);
        assert!((solid.distance(Vec2::new(5.0, 5.0)) + 5.0).abs() < 1e-6);
    }

    #[test]
    fn the_four_sample_normal_points_out_of_the_solid() {
        let ground = HalfPlane { point: Vec2::new(0.0, 10.0), outward: Vec2::new(0.0, -1.0) };
        let normal = outward_normal(&ground, Vec2::new(3.0, 9.5)).expect("a direction");
        assert!((normal - Vec2::new(0.0, -1.0)).length() < 1e-6);
        let disc = Disc { centre: Vec2::ZERO, radius: 2.0 };
        let normal = outward_normal(&disc, Vec2::new(0.0, 2.5)).expect("a direction");
        assert!((normal - Vec2::Y).length() < 1e-5);
    }
}
