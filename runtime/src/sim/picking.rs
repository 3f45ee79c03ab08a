//! Collision by picking (docs/techniques.md §5): objects (terrain, plant segments, silk links,
//! particles) are rasterised at low resolution into a buffer whose value is the object's id (0 =
//! none), with nearest sampling and no blending; local picking (§5.2) renders only a window around
//! each query point and equals the same crop of a full render bit for bit, borders included.
//!
//! Coverage rule ([`Coverage::Centre`], the default): a texel belongs to a shape when the texel's
//! centre lies inside the closed shape; later objects overwrite earlier ones (the order of the
//! object list, terrain first). Consequence: any shape that contains a disc of diameter `sqrt 2`
//! texels covers at least one texel centre (the covering radius of the texel lattice is
//! `sqrt 2 / 2`), as does any capsule at least one texel wide and one long; thinner or smaller
//! shapes can fall between centres and are lost ([`PickScene::lost_objects`] reports them).
//! [`Coverage::Conservative`] grows every shape by half a texel diagonal, so that every shape
//! touching a texel covers it and nothing is lost, at the price of fatter silhouettes.
//!
//! Ids: object `i` of the list is stored as `i + 1`, at most `2^24 - 1` (24-bit RGB).

use glam::Vec2;

use super::field::SignedDistance;
use super::query::{Aabb, AabbTree};

/// Largest id a 24-bit picking texel can hold.
pub const MAX_ID: u32 = (1 << 24) - 1;

/// The 24-bit colour of an id (0 is none), as the GPU path would write it.
pub fn encode(id: u32) -> [u8; 3] {
    let id = id.min(MAX_ID);
    [(id >> 16) as u8, (id >> 8) as u8, id as u8]
}

/// The id of a 24-bit colour.
pub fn decode(rgb: [u8; 3]) -> u32 {
    (u32::from(rgb[0]) << 16) | (u32::from(rgb[1]) << 8) | u32::from(rgb[2])
}

/// How texels are assigned to shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Coverage {
    /// The texel centre must be inside the shape.
    #[default]
    Centre,
    /// The shape grown by half a texel diagonal (covers every texel it touches).
    Conservative,
}

/// Something pickable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PickShape {
    /// A segment with round caps (plant segments, silk links).
    Capsule {
        a: Vec2,
        b: Vec2,
        radius: f32,
    },
    Disc {
        centre: Vec2,
        radius: f32,
    },
}

impl PickShape {
    fn bounds(&self, grow: f32) -> Aabb {
        match *self {
            Self::Capsule { a, b, radius } => Aabb::new(a.min(b) - (radius + grow), a.max(b) + (radius + grow)),
            Self::Disc { centre, radius } => Aabb::around(centre, radius + grow),
        }
    }

    #[inline]
    fn contains(&self, point: Vec2, grow: f32) -> bool {
        match *self {
            Self::Capsule { a, b, radius } => {
                let along = b - a;
                let length_squared = along.length_squared();
                let t =
                    if length_squared > 0.0 { ((point - a).dot(along) / length_squared).clamp(0.0, 1.0) } else { 0.0 };
                let reach = radius + grow;
                (a + along * t).distance_squared(point) <= reach * reach
            }
            Self::Disc { centre, radius } => {
                let reach = radius + grow;
                centre.distance_squared(point) <= reach * reach
            }
        }
    }

    fn is_finite(&self) -> bool {
        match *self {
            Self::Capsule { a, b, radius } => a.is_finite() && b.is_finite() && radius.is_finite(),
            Self::Disc { centre, radius } => centre.is_finite() && radius.is_finite(),
        }
    }
}

/// Where the picking buffer lies in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickingLayout {
    /// World position of the buffer's top-left corner.
    pub origin: Vec2,
    /// World units per picking texel.
    pub texel_size: f32,
    pub width: u32,
    pub height: u32,
}

impl PickingLayout {
    /// World position of a texel's centre.
    #[inline]
    pub fn centre_of(&self, column: u32, row: u32) -> Vec2 {
        self.origin + (Vec2::new(column as f32, row as f32) + 0.5) * self.texel_size
    }

    /// The texel holding a world point (nearest sampling), if inside the buffer.
    pub fn texel_of(&self, point: Vec2) -> Option<(u32, u32)> {
        let relative = ((point - self.origin) / self.texel_size).floor();
        let inside =
            relative.x >= 0.0 && relative.y >= 0.0 && relative.x < self.width as f32 && relative.y < self.height as f32;
        inside.then_some((relative.x as u32, relative.y as u32))
    }

    pub fn full(&self) -> TexelRect {
        TexelRect { column: 0, row: 0, width: self.width, height: self.height }
    }

    /// The `(2 radius + 1)^2` window around a texel, clipped to the buffer.
    pub fn window_around(&self, column: u32, row: u32, radius: u32) -> TexelRect {
        let first_column = column.saturating_sub(radius);
        let first_row = row.saturating_sub(radius);
        let last_column = (column.saturating_add(radius)).min(self.width.saturating_sub(1));
        let last_row = (row.saturating_add(radius)).min(self.height.saturating_sub(1));
        TexelRect {
            column: first_column,
            row: first_row,
            width: last_column + 1 - first_column,
            height: last_row + 1 - first_row,
        }
    }
}

/// A rectangle of texels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TexelRect {
    pub column: u32,
    pub row: u32,
    pub width: u32,
    pub height: u32,
}

/// Rendered ids over a rectangle, row by row.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IdImage {
    pub rect: TexelRect,
    pub ids: Vec<u32>,
}

impl IdImage {
    pub fn get(&self, column: u32, row: u32) -> u32 {
        self.ids[((row - self.rect.row) * self.rect.width + (column - self.rect.column)) as usize]
    }

    /// The same rectangle cut out of a larger image.
    pub fn crop(&self, rect: TexelRect) -> IdImage {
        let mut ids = Vec::with_capacity((rect.width * rect.height) as usize);
        for row in rect.row..rect.row + rect.height {
            for column in rect.column..rect.column + rect.width {
                ids.push(self.get(column, row));
            }
        }
        IdImage { rect, ids }
    }

    /// The image as 24-bit RGB, the form a GPU picking target holds.
    pub fn to_rgb8(&self) -> Vec<u8> {
        self.ids.iter().flat_map(|&id| encode(id)).collect()
    }
}

/// The pickable world of one frame: objects in drawing order and, optionally, the terrain.
#[derive(Debug, Clone)]
pub struct PickScene {
    objects: Vec<PickShape>,
    tree: AabbTree,
    grow: f32,
    coverage: Coverage,
    layout: PickingLayout,
    /// Id of the terrain (drawn under everything), if the scene has terrain.
    terrain_id: Option<u32>,
}

impl PickScene {
    /// `objects[i]` gets id `i + 1 + first_object_id_offset` where the offset is 1 when there is
    /// terrain (the terrain is id 1). Objects beyond [`MAX_ID`] or not finite are dropped (they
    /// render nothing and are reported lost).
    pub fn new(layout: PickingLayout, coverage: Coverage, objects: Vec<PickShape>, has_terrain: bool) -> Self {
        let grow = match coverage {
            Coverage::Centre => 0.0,
            Coverage::Conservative => layout.texel_size * std::f32::consts::FRAC_1_SQRT_2,
        };
        let bounds: Vec<Aabb> =
            objects.iter().map(|shape| if shape.is_finite() { shape.bounds(grow) } else { Aabb::EMPTY }).collect();
        Self { tree: AabbTree::build(&bounds), objects, grow, coverage, layout, terrain_id: has_terrain.then_some(1) }
    }

    pub fn layout(&self) -> &PickingLayout {
        &self.layout
    }

    pub fn coverage(&self) -> Coverage {
        self.coverage
    }

    /// The id object `index` is drawn with.
    pub fn id_of(&self, index: usize) -> u32 {
        index as u32 + 1 + u32::from(self.terrain_id.is_some())
    }

    /// The object an id stands for: `None` for 0 and the terrain, else the object index.
    pub fn object_of(&self, id: u32) -> Option<usize> {
        let first = 1 + u32::from(self.terrain_id.is_some());
        (id >= first).then(|| (id - first) as usize).filter(|&index| index < self.objects.len())
    }

    pub fn terrain_id(&self) -> Option<u32> {
        self.terrain_id
    }

    /// Renders a rectangle: terrain where the field is inside at the texel centre, then every
    /// object overlapping the rectangle in list order.
    pub fn render(&self, rect: TexelRect, field: Option<&dyn SignedDistance>) -> IdImage {
        let layout = &self.layout;
        let mut ids = vec![0u32; (rect.width * rect.height) as usize];
        if let (Some(terrain), Some(field)) = (self.terrain_id, field) {
            for row in 0..rect.height {
                for column in 0..rect.width {
                    let centre = layout.centre_of(rect.column + column, rect.row + row);
                    if field.distance(centre) > -self.grow {
                        ids[(row * rect.width + column) as usize] = terrain;
                    }
                }
            }
        }
        if rect.width == 0 || rect.height == 0 {
            return IdImage { rect, ids };
        }
        let world = Aabb::new(
            layout.centre_of(rect.column, rect.row),
            layout.centre_of(rect.column + rect.width - 1, rect.row + rect.height - 1),
        );
        // overlapping() is sorted, which is the drawing order.
        for index in self.tree.overlapping(&world) {
            let shape = self.objects[index as usize];
            let id = self.id_of(index as usize);
            if id > MAX_ID {
                continue;
            }
            let bounds = shape.bounds(self.grow);
            // Texels whose centres can be inside: centre = origin + (i + 0.5) t within bounds.
            let first = ((bounds.min - layout.origin) / layout.texel_size - 0.5).ceil();
            let last = ((bounds.max - layout.origin) / layout.texel_size - 0.5).floor();
            let column_range = clip(first.x, last.x, rect.column, rect.width);
            let row_range = clip(first.y, last.y, rect.row, rect.height);
            for row in row_range {
                for column in column_range.clone() {
                    if shape.contains(layout.centre_of(column, row), self.grow) {
                        ids[((row - rect.row) * rect.width + (column - rect.column)) as usize] = id;
                    }
                }
            }
        }
        IdImage { rect, ids }
    }

    /// The whole buffer.
    pub fn render_full(&self, field: Option<&dyn SignedDistance>) -> IdImage {
        self.render(self.layout.full(), field)
    }

    /// Local picking (§5.2): only the window of `radius` texels around `point`, or `None` when
    /// the point is outside the buffer.
    pub fn render_local(&self, point: Vec2, radius: u32, field: Option<&dyn SignedDistance>) -> Option<IdImage> {
        let (column, row) = self.layout.texel_of(point)?;
        Some(self.render(self.layout.window_around(column, row, radius), field))
    }

    /// The id under a point in a rendered image (nearest sampling), 0 when outside it.
    pub fn pick(&self, image: &IdImage, point: Vec2) -> u32 {
        let Some((column, row)) = self.layout.texel_of(point) else { return 0 };
        let rect = image.rect;
        let inside = column >= rect.column
            && row >= rect.row
            && column < rect.column + rect.width
            && row < rect.row + rect.height;
        if inside { image.get(column, row) } else { 0 }
    }

    /// Objects that cover no texel of a full render (sub-texel objects lost by the coverage rule,
    /// or hidden under later ones), as indices.
    pub fn lost_objects(&self, full: &IdImage) -> Vec<usize> {
        let mut seen = vec![false; self.objects.len()];
        for &id in &full.ids {
            if let Some(index) = self.object_of(id) {
                seen[index] = true;
            }
        }
        (0..self.objects.len()).filter(|&index| !seen[index]).collect()
    }

    pub fn objects(&self) -> &[PickShape] {
        &self.objects
    }
}

/// Texel indices `first..=last` clipped to `[start, start + size)`.
fn clip(first: f32, last: f32, start: u32, size: u32) -> std::ops::Range<u32> {
    let low = first.max(start as f32);
    let high = (last + 1.0).min((start + size) as f32);
    if low.is_nan() || high.is_nan() || low >= high {
        return 0..0;
    }
    low as u32..high as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::field::Disc;
    use crate::sim::rng::SplitMix64;

    fn layout() -> PickingLayout {
        PickingLayout { origin: Vec2::new(-3.0, 2.0), texel_size: 0.5, width: 64, height: 40 }
    }

    fn random_scene(seed: u64, coverage: Coverage, count: usize) -> PickScene {
        let mut rng = SplitMix64::new(seed);
        let world = Vec2::new(64.0, 40.0) * 0.5;
        let objects = (0..count)
            .map(|index| {
                // Some objects straddle the borders or lie partly outside.
                let a = layout().origin + (Vec2::new(rng.next_f32(), rng.next_f32()) * 1.2 - 0.1) * world;
                if index % 3 == 0 {
                    PickShape::Disc { centre: a, radius: rng.next_f32() * 1.5 }
                } else {
                    let b = a + (Vec2::new(rng.next_f32(), rng.next_f32()) - 0.5) * 8.0;
                    PickShape::Capsule { a, b, radius: rng.next_f32() * 0.6 }
                }
            })
            .collect();
        PickScene::new(layout(), coverage, objects, true)
    }

    #[test]
    fn every_id_round_trips_through_its_colour() {
        for id in 0..=MAX_ID {
            assert_eq!(decode(encode(id)), id);
        }
    }

    #[test]
    fn local_windows_equal_the_crop_of_a_full_render_bit_for_bit_at_every_edge() {
        let terrain = Disc { centre: Vec2::new(10.0, 30.0), radius: 9.0 };
        for coverage in [Coverage::Centre, Coverage::Conservative] {
            for seed in 0..8 {
                let scene = random_scene(seed, coverage, 60);
                let full = scene.render_full(Some(&terrain));
                let mut rng = SplitMix64::new(seed + 100);
                let extent = Vec2::new(64.0, 40.0) * 0.5;
                let mut points: Vec<Vec2> =
                    (0..40).map(|_| layout().origin + Vec2::new(rng.next_f32(), rng.next_f32()) * extent).collect();
                // The four corners and the middle of each edge.
                for (u, v) in
                    [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.5, 0.0), (0.0, 0.5), (1.0, 0.5), (0.5, 1.0)]
                {
                    points.push(layout().origin + Vec2::new(u, v) * (extent - 1e-3));
                }
                for point in points {
                    for radius in [0, 1, 3, 8] {
                        let local = scene.render_local(point, radius, Some(&terrain)).expect("inside");
                        assert_eq!(local, full.crop(local.rect), "seed {seed}, {point}, radius {radius}");
                        assert_eq!(scene.pick(&local, point), scene.pick(&full, point));
                    }
                }
            }
        }
    }

    #[test]
    fn every_texel_holds_none_or_a_valid_id_never_a_blend() {
        let scene = random_scene(3, Coverage::Centre, 200);
        let full = scene.render_full(Some(&Disc { centre: Vec2::ZERO, radius: 4.0 }));
        let valid = 0..=scene.id_of(199);
        assert!(full.ids.iter().all(|id| valid.contains(id)));
        assert!(full.ids.contains(&1), "terrain drawn");
    }

    #[test]
    fn shapes_holding_a_disc_of_root_two_texels_are_always_found_and_smaller_ones_reported() {
        let mut rng = SplitMix64::new(4);
        let texel = layout().texel_size;
        let mut lost_small = 0;
        for _ in 0..2000 {
            let centre = layout().origin + Vec2::new(4.0 + rng.next_f32() * 20.0, 4.0 + rng.next_f32() * 12.0);
            let found = PickScene::new(
                layout(),
                Coverage::Centre,
                vec![PickShape::Disc { centre, radius: texel * std::f32::consts::FRAC_1_SQRT_2 * 1.0001 }],
                false,
            );
            assert!(found.lost_objects(&found.render_full(None)).is_empty(), "{centre}");
            let direction = Vec2::from_angle(rng.next_f32() * std::f32::consts::TAU);
            let wide = PickScene::new(
                layout(),
                Coverage::Centre,
                vec![PickShape::Capsule { a: centre, b: centre + direction * texel, radius: texel * 0.5 }],
                false,
            );
            assert!(wide.lost_objects(&wide.render_full(None)).is_empty(), "{centre} {direction}");
            let tiny = vec![PickShape::Disc { centre, radius: texel * 0.2 }];
            let centre_rule = PickScene::new(layout(), Coverage::Centre, tiny.clone(), false);
            lost_small += centre_rule.lost_objects(&centre_rule.render_full(None)).len();
            let conservative = PickScene::new(layout(), Coverage::Conservative, tiny, false);
            assert!(conservative.lost_objects(&conservative.render_full(None)).is_empty());
        }
        // A disc of 0.4 texel covers a centre with probability pi 0.2^2 = 12.6%.
        assert!((1600..1900).contains(&lost_small), "{lost_small} of 2000 tiny discs lost");
    }

    #[test]
    fn later_objects_draw_over_earlier_ones_and_ids_map_back_to_objects() {
        let both = vec![
            PickShape::Disc { centre: Vec2::new(5.0, 10.0), radius: 2.0 },
            PickShape::Disc { centre: Vec2::new(5.0, 10.0), radius: 1.0 },
        ];
        let scene = PickScene::new(layout(), Coverage::Centre, both, true);
        let full = scene.render_full(None);
        let id = scene.pick(&full, Vec2::new(5.1, 10.1));
        assert_eq!(scene.object_of(id), Some(1));
        assert_eq!(scene.object_of(scene.pick(&full, Vec2::new(6.6, 10.1))), Some(0));
        assert_eq!(scene.object_of(1), None, "1 is the terrain");
        assert_eq!(scene.pick(&full, Vec2::new(-100.0, 0.0)), 0);
    }
}
