//! The uniform grid of particle repulsion (docs/techniques.md §8.4, §8.5) and its two binning
//! schemes:
//!
//! - [`counting_sort`] and [`forward_ranges`] (sort and gather, after Green 2010): every particle
//!   in the cell of its centre by a stable counting sort, its state reordered into cell order; a
//!   particle meets the neighbours in the forward half of its 3x3 cells, read as two contiguous
//!   ranges of the sorted arrays, so each pair is computed once.
//! - [`MultiCellBins`] (the talk's, §8.5): every particle in each cell its bounding box overlaps
//!   (at most 2x2 with cells at least one diameter wide); a pair met in several cells is computed
//!   only in its owner, the top-left-most shared cell `cell(max(min_a, min_b))` (y down).
//!
//! Both need cells at least as wide as the largest diameter, so with radii far apart the small
//! particles crowd into few cells and the pairs tested grow with the square of the crowd. For
//! such mixes, [`ClassGrid`] keeps one level of cells per size class.
//!
//! All three are exact: they find the same pair sets as the brute-force [`contact_pairs_reference`].

use glam::Vec2;

use crate::sim::rng::mix;

/// The grid: `columns x rows` square cells from `origin`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSpec {
    pub origin: Vec2,
    pub cell_size: f32,
    pub columns: u32,
    pub rows: u32,
}

impl GridSpec {
    /// A grid covering `[min, max]` with cells of `cell_size` (at least one).
    pub fn covering(min: Vec2, max: Vec2, cell_size: f32) -> Self {
        let extent = (max - min).max(Vec2::splat(cell_size));
        let columns = (extent.x / cell_size).ceil().clamp(1.0, 65_535.0) as u32;
        let rows = (extent.y / cell_size).ceil().clamp(1.0, 65_535.0) as u32;
        Self { origin: min, cell_size, columns, rows }
    }

    pub fn cell_count(&self) -> usize {
        self.columns as usize * self.rows as usize
    }

    /// Column and row of a point, clamped into the grid (a point on a shared edge belongs to the
    /// cell on its right or below).
    #[inline]
    pub fn cell_of(&self, point: Vec2) -> (u32, u32) {
        // Truncation is floor for the non-negative values left after max(0) (and NaN becomes 0);
        // it avoids a libm call where SSE4.1 rounding is not available.
        let relative = (point - self.origin) / self.cell_size;
        let column = (relative.x.max(0.0) as u32).min(self.columns - 1);
        let row = (relative.y.max(0.0) as u32).min(self.rows - 1);
        (column, row)
    }

    #[inline]
    pub fn index(&self, column: u32, row: u32) -> usize {
        row as usize * self.columns as usize + column as usize
    }
}

/// Stable counting sort by cell: `keys` is split in `parts` (the system's last frame and its
/// newly spawned particles) read as one sequence. Fills `cell_start` (`cells + 1` entries, cell
/// `c` holds sorted slots `cell_start[c]..cell_start[c + 1]`) and calls `place(part, index, slot)`
/// once per key with its sorted slot. One counting pass and one placing pass over the keys; the
/// placing pass runs backwards over decrementing cell ends, so it needs no cursor array and
/// equal keys keep their input order.
pub fn counting_sort(
    cells: usize,
    parts: &[&[u32]],
    cell_start: &mut Vec<u32>,
    mut place: impl FnMut(usize, usize, usize),
) {
    cell_start.clear();
    cell_start.resize(cells + 1, 0);
    for keys in parts {
        for &key in *keys {
            cell_start[key as usize] += 1;
        }
    }
    // Inclusive prefix: every entry becomes the end of its cell.
    let mut total = 0u32;
    for entry in cell_start[..cells].iter_mut() {
        total += *entry;
        *entry = total;
    }
    cell_start[cells] = total;
    for (part, keys) in parts.iter().enumerate().rev() {
        for (index, &key) in keys.iter().enumerate().rev() {
            let end = &mut cell_start[key as usize];
            *end -= 1;
            place(part, index, *end as usize);
        }
    }
}

/// The forward half of the 3x3 neighbourhood of sorted slot `slot` in cell `(column, row)`: the
/// slots after it in its own row up to the end of the cell to its right, and the three cells
/// below (one contiguous range, since a row's cells are adjacent in sorted order). Over every
/// slot these visit each pair of particles in neighbouring cells exactly once, from the one
/// that comes first in sorted order, and read the particles straight from the sorted arrays.
#[inline]
pub fn forward_ranges(
    grid: &GridSpec,
    cell_start: &[u32],
    column: u32,
    row: u32,
    slot: usize,
) -> [std::ops::Range<usize>; 2] {
    let columns = grid.columns as usize;
    let row_base = row as usize * columns;
    let right = (column as usize + 1).min(columns - 1);
    let own = slot + 1..cell_start[row_base + right + 1] as usize;
    let below = if row + 1 < grid.rows {
        let below_base = row_base + columns;
        let left = (column as usize).saturating_sub(1);
        cell_start[below_base + left] as usize..cell_start[below_base + right + 1] as usize
    } else {
        0..0
    };
    [own, below]
}

/// Sort-and-gather binning of a set of points: their order by cell (stable), and where each
/// cell starts.
#[derive(Debug, Clone, Default)]
pub struct CellSort {
    /// `cell_start[c]..cell_start[c + 1]` are cell `c`'s particles in sorted order.
    pub cell_start: Vec<u32>,
    /// Sorted position to original particle index.
    pub order: Vec<u32>,
    /// The cell of each sorted position.
    pub sorted_cells: Vec<u32>,
}

impl CellSort {
    /// Counting sort by the cell of each centre; stable, so equal cells keep their input order.
    pub fn build(&mut self, grid: &GridSpec, x: &[f32], y: &[f32]) {
        let keys: Vec<u32> = x
            .iter()
            .zip(y)
            .map(|(&x, &y)| {
                let (column, row) = grid.cell_of(Vec2::new(x, y));
                grid.index(column, row) as u32
            })
            .collect();
        self.order.clear();
        self.order.resize(keys.len(), 0);
        self.sorted_cells.clear();
        self.sorted_cells.resize(keys.len(), 0);
        let (order, sorted_cells) = (&mut self.order, &mut self.sorted_cells);
        counting_sort(grid.cell_count(), &[&keys], &mut self.cell_start, |_, index, slot| {
            order[slot] = index as u32;
            sorted_cells[slot] = keys[index];
        });
    }
}

/// The talk's binning: each particle in every cell its bounding box overlaps.
#[derive(Debug, Clone, Default)]
pub struct MultiCellBins {
    /// `cell_start[c]..cell_start[c + 1]` index `entries` for cell `c`.
    pub cell_start: Vec<u32>,
    /// Particle indices, cell by cell, each cell in increasing particle order.
    pub entries: Vec<u32>,
    /// Cells that hold at least two particles, in increasing order.
    pub busy_cells: Vec<u32>,
}

/// The cell range `[first, last]` (inclusive) a bounding box covers.
#[inline]
pub fn box_cells(grid: &GridSpec, min: Vec2, max: Vec2) -> ((u32, u32), (u32, u32)) {
    (grid.cell_of(min), grid.cell_of(max))
}

impl MultiCellBins {
    pub fn build(&mut self, grid: &GridSpec, x: &[f32], y: &[f32], radius: &[f32]) {
        let cells = grid.cell_count();
        self.cell_start.clear();
        self.cell_start.resize(cells + 1, 0);
        let bounds = |index: usize| {
            let centre = Vec2::new(x[index], y[index]);
            box_cells(grid, centre - radius[index], centre + radius[index])
        };
        for index in 0..x.len() {
            let ((c0, r0), (c1, r1)) = bounds(index);
            for row in r0..=r1 {
                for column in c0..=c1 {
                    self.cell_start[grid.index(column, row) + 1] += 1;
                }
            }
        }
        self.busy_cells.clear();
        for cell in 0..cells {
            if self.cell_start[cell + 1] >= 2 {
                self.busy_cells.push(cell as u32);
            }
            self.cell_start[cell + 1] += self.cell_start[cell];
        }
        self.entries.clear();
        self.entries.resize(self.cell_start[cells] as usize, 0);
        let mut cursor: Vec<u32> = self.cell_start[..cells].to_vec();
        for index in 0..x.len() {
            let ((c0, r0), (c1, r1)) = bounds(index);
            for row in r0..=r1 {
                for column in c0..=c1 {
                    let slot = &mut cursor[grid.index(column, row)];
                    self.entries[*slot as usize] = index as u32;
                    *slot += 1;
                }
            }
        }
    }

    /// Calls `visit(a, b)` once for every pair whose bounding boxes overlap, in the pair's owner
    /// cell `cell(max(min_a, min_b))`; `a < b` by index within `cell`.
    #[inline]
    pub fn for_each_owned_pair(
        &self,
        grid: &GridSpec,
        cell: u32,
        x: &[f32],
        y: &[f32],
        radius: &[f32],
        mut visit: impl FnMut(usize, usize),
    ) {
        let range = self.cell_start[cell as usize] as usize..self.cell_start[cell as usize + 1] as usize;
        let members = &self.entries[range];
        for (slot, &a) in members.iter().enumerate() {
            let a = a as usize;
            let (min_ax, min_ay) = (x[a] - radius[a], y[a] - radius[a]);
            let (max_ax, max_ay) = (x[a] + radius[a], y[a] + radius[a]);
            for &b in &members[slot + 1..] {
                let b = b as usize;
                let (min_bx, min_by) = (x[b] - radius[b], y[b] - radius[b]);
                let (max_bx, max_by) = (x[b] + radius[b], y[b] + radius[b]);
                let shared_min = Vec2::new(min_ax.max(min_bx), min_ay.max(min_by));
                let overlap = shared_min.x <= max_ax.min(max_bx) && shared_min.y <= max_ay.min(max_by);
                if !overlap {
                    continue;
                }
                let (column, row) = grid.cell_of(shared_min);
                if grid.index(column, row) == cell as usize {
                    visit(a, b);
                }
            }
        }
    }
}

/// Two discs touch when their centres are closer than the sum of their radii.
#[inline]
pub fn discs_overlap(ax: f32, ay: f32, ar: f32, bx: f32, by: f32, br: f32) -> bool {
    let (dx, dy) = (bx - ax, by - ay);
    let reach = ar + br;
    dx * dx + dy * dy < reach * reach
}

/// Every overlapping pair `(a, b)`, `a < b`, by testing all pairs: the reference.
pub fn contact_pairs_reference(x: &[f32], y: &[f32], radius: &[f32]) -> Vec<(u32, u32)> {
    let mut pairs = Vec::new();
    for a in 0..x.len() {
        for b in a + 1..x.len() {
            if discs_overlap(x[a], y[a], radius[a], x[b], y[b], radius[b]) {
                pairs.push((a as u32, b as u32));
            }
        }
    }
    pairs
}

/// Every overlapping pair found by sort and gather (indices of the input order), sorted: the
/// traversal the particle system uses, each pair met once in the forward half-neighbourhood of
/// the particle that sorts first.
pub fn contact_pairs_sort_gather(grid: &GridSpec, x: &[f32], y: &[f32], radius: &[f32]) -> Vec<(u32, u32)> {
    let mut sort = CellSort::default();
    sort.build(grid, x, y);
    let mut pairs = Vec::new();
    for (slot, &a) in sort.order.iter().enumerate() {
        let a = a as usize;
        let cell = sort.sorted_cells[slot];
        let (column, row) = (cell % grid.columns, cell / grid.columns);
        for range in forward_ranges(grid, &sort.cell_start, column, row, slot) {
            for &b in &sort.order[range] {
                let b = b as usize;
                if discs_overlap(x[a], y[a], radius[a], x[b], y[b], radius[b]) {
                    pairs.push((a.min(b) as u32, a.max(b) as u32));
                }
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

/// Every overlapping pair found by the talk's multi-cell binning, sorted; also returns how many
/// times pairs were computed (each exactly once when the owner rule works).
pub fn contact_pairs_multi_cell(grid: &GridSpec, x: &[f32], y: &[f32], radius: &[f32]) -> (Vec<(u32, u32)>, usize) {
    let mut bins = MultiCellBins::default();
    bins.build(grid, x, y, radius);
    let mut pairs = Vec::new();
    let mut computed = 0;
    for &cell in &bins.busy_cells {
        bins.for_each_owned_pair(grid, cell, x, y, radius, |a, b| {
            if discs_overlap(x[a], y[a], radius[a], x[b], y[b], radius[b]) {
                computed += 1;
                pairs.push((a.min(b) as u32, a.max(b) as u32));
            }
        });
    }
    pairs.sort_unstable();
    (pairs, computed)
}

/// Most size classes a [`ClassGrid`] keeps (radii over a range of `2^15` : 1; smaller radii share
/// the finest class, where they only cost extra candidates).
pub const MAX_CLASSES: u32 = 16;

/// The grid of mixed radii: one level of cells per size class, class `k` with cells of
/// `finest * 2^k`, each particle in the finest class whose cell is at least its diameter. A pair
/// of one class is found in the 3x3 cells around either particle; a pair across classes is found
/// from the finer particle's side in the 3x3 cells of the coarser class around it (their reach,
/// at most half of each cell, is at most the coarser cell). So a particle's candidates are the
/// particles of its own size near it and the larger ones near it, never a crowd of much smaller
/// ones: the work stays proportional to the particles and their contacts, whatever the mix.
///
/// The cells are hashed into a fixed table of buckets (a dense grid of the finest cells over the
/// whole domain would not fit in memory): a bucket holds the cells of one row hash plus a
/// column, so a row's neighbouring cells are neighbouring buckets, and a cell's members are
/// told from the other cells of its bucket by their packed [`ClassGrid::cell_id`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassGrid {
    pub origin: Vec2,
    /// Cell size of class 0.
    pub finest: f32,
    pub classes: u32,
    /// Columns and rows of each class (points beyond the domain are clamped into its edge cells).
    columns: [u32; MAX_CLASSES as usize],
    rows: [u32; MAX_CLASSES as usize],
    /// Buckets minus one (their count is a power of two).
    mask: u32,
}

/// Bits of a packed cell coordinate in [`ClassGrid::cell_id`].
const CELL_BITS: u32 = 28;

impl ClassGrid {
    /// Classes from cells of `largest_cell` down to the first at most `smallest_diameter`, over
    /// `[min, max]`, with at least `buckets_at_least` hash buckets (rounded up to a power of two).
    pub fn covering(min: Vec2, max: Vec2, largest_cell: f32, smallest_diameter: f32, buckets_at_least: usize) -> Self {
        let ratio = (largest_cell / smallest_diameter.max(f32::MIN_POSITIVE)).max(1.0);
        let classes = (ratio.log2().ceil() as u32 + 1).clamp(1, MAX_CLASSES);
        // Powers of two scale exactly, so the coarsest cell is exactly `largest_cell`.
        let finest = largest_cell / (1u32 << (classes - 1)) as f32;
        let extent = (max - min).max(Vec2::splat(finest));
        let limit = ((1u32 << CELL_BITS) - 1) as f32;
        let mut columns = [1; MAX_CLASSES as usize];
        let mut rows = [1; MAX_CLASSES as usize];
        for class in 0..classes as usize {
            let cell = finest * (1u32 << class) as f32;
            columns[class] = (extent.x / cell).ceil().clamp(1.0, limit) as u32;
            rows[class] = (extent.y / cell).ceil().clamp(1.0, limit) as u32;
        }
        let buckets = buckets_at_least.clamp(1024, 1 << 24).next_power_of_two() as u32;
        Self { origin: min, finest, classes, columns, rows, mask: buckets - 1 }
    }

    pub fn bucket_count(&self) -> usize {
        self.mask as usize + 1
    }

    pub fn cell_size(&self, class: u32) -> f32 {
        self.finest * (1u32 << class) as f32
    }

    /// The finest class whose cell holds a disc of `radius` (the coarsest for larger ones).
    #[inline]
    pub fn class_of(&self, radius: f32) -> u32 {
        let diameter = 2.0 * radius;
        let mut class = 0;
        while class + 1 < self.classes && self.cell_size(class) < diameter {
            class += 1;
        }
        class
    }

    /// Column and row of a point in `class`, clamped into the grid (as [`GridSpec::cell_of`]).
    #[inline]
    pub fn cell_of(&self, class: u32, point: Vec2) -> (u32, u32) {
        let relative = (point - self.origin) / self.cell_size(class);
        let column = (relative.x.max(0.0) as u32).min(self.columns[class as usize] - 1);
        let row = (relative.y.max(0.0) as u32).min(self.rows[class as usize] - 1);
        (column, row)
    }

    /// Class, row and column packed into one comparable value.
    #[inline]
    pub fn cell_id(class: u32, column: u32, row: u32) -> u64 {
        (u64::from(class) << (2 * CELL_BITS)) | (u64::from(row) << CELL_BITS) | u64::from(column)
    }

    #[inline]
    pub fn bucket(&self, class: u32, column: u32, row: u32) -> u32 {
        let row_hash = mix((u64::from(class) << 32) | u64::from(row)) as u32;
        row_hash.wrapping_add(column) & self.mask
    }

    /// The bucket (sort key) and the cell id of a disc.
    #[inline]
    pub fn place(&self, point: Vec2, radius: f32) -> (u32, u64) {
        let class = self.class_of(radius);
        let (column, row) = self.cell_of(class, point);
        (self.bucket(class, column, row), Self::cell_id(class, column, row))
    }
}

/// Where a particle's grid cell comes from: the sort key of the next frame, computed where the
/// integration writes the particle.
pub trait CellKey: Sync {
    fn key(&self, point: Vec2, radius: f32) -> u32;
}

impl CellKey for GridSpec {
    #[inline(always)]
    fn key(&self, point: Vec2, _radius: f32) -> u32 {
        let (column, row) = self.cell_of(point);
        self.index(column, row) as u32
    }
}

impl CellKey for ClassGrid {
    #[inline(always)]
    fn key(&self, point: Vec2, radius: f32) -> u32 {
        self.place(point, radius).0
    }
}

/// The per-frame index of particles sorted by their [`ClassGrid`] buckets: each sorted slot's
/// class and cell, and which classes hold anyone.
#[derive(Debug, Clone, Default)]
pub struct ClassBins {
    class: Vec<u8>,
    /// Packed cell id of each sorted slot ([`ClassGrid::cell_id`]).
    cell: Vec<u64>,
    populated: [bool; MAX_CLASSES as usize],
}

impl ClassBins {
    /// Indexes the discs sorted by bucket.
    pub fn index(&mut self, grid: &ClassGrid, discs: impl Iterator<Item = (Vec2, f32)>) {
        self.class.clear();
        self.cell.clear();
        self.populated = [false; MAX_CLASSES as usize];
        for (centre, radius) in discs {
            let class = grid.class_of(radius);
            let (column, row) = grid.cell_of(class, centre);
            self.class.push(class as u8);
            self.cell.push(ClassGrid::cell_id(class, column, row));
            self.populated[class as usize] = true;
        }
    }

    /// Calls `visit(other, coarser)` for every candidate neighbour of sorted slot `slot` (centred at `point`)
    /// (`cell_start[b]..cell_start[b + 1]` being bucket `b`'s slots): the
    /// particles of its own class in the 3x3 cells around it (so a pair of one class is visited
    /// from both sides) and those of every coarser class in the 3x3 cells of that class around
    /// it (`coarser`, visited from this side only). Candidates include every disc that touches.
    #[inline]
    pub fn visit_candidates(
        &self,
        grid: &ClassGrid,
        cell_start: &[u32],
        point: Vec2,
        slot: usize,
        mut visit: impl FnMut(usize, bool),
    ) {
        let own = u32::from(self.class[slot]);
        for class in own..grid.classes {
            if !self.populated[class as usize] {
                continue;
            }
            let coarser = class != own;
            let (column, row) = if coarser { grid.cell_of(class, point) } else { self.unpack(slot) };
            let columns = grid.columns[class as usize];
            let rows = grid.rows[class as usize];
            for near_row in row.saturating_sub(1)..=(row + 1).min(rows - 1) {
                for near_column in column.saturating_sub(1)..=(column + 1).min(columns - 1) {
                    let id = ClassGrid::cell_id(class, near_column, near_row);
                    let bucket = grid.bucket(class, near_column, near_row) as usize;
                    let members = cell_start[bucket] as usize..cell_start[bucket + 1] as usize;
                    for other in members {
                        if self.cell[other] == id && other != slot {
                            visit(other, coarser);
                        }
                    }
                }
            }
        }
    }

    fn unpack(&self, slot: usize) -> (u32, u32) {
        let id = self.cell[slot];
        let mask = (1u64 << CELL_BITS) - 1;
        ((id & mask) as u32, ((id >> CELL_BITS) & mask) as u32)
    }
}

/// Every overlapping pair found by the size classes (indices of the input order), sorted; also
/// how many times pairs were found (each exactly once when the traversal is right: a pair of one
/// class counted from its lower slot, a pair across classes from the finer side).
pub fn contact_pairs_classes(grid: &ClassGrid, x: &[f32], y: &[f32], radius: &[f32]) -> (Vec<(u32, u32)>, usize) {
    let keys: Vec<u32> = (0..x.len()).map(|index| grid.key(Vec2::new(x[index], y[index]), radius[index])).collect();
    let mut order = vec![0u32; x.len()];
    let mut bins = ClassBins::default();
    let mut cell_start = Vec::new();
    counting_sort(grid.bucket_count(), &[&keys], &mut cell_start, |_, index, slot| order[slot] = index as u32);
    let gather = |values: &[f32]| order.iter().map(|&index| values[index as usize]).collect::<Vec<f32>>();
    let (sx, sy, sr) = (gather(x), gather(y), gather(radius));
    bins.index(grid, sx.iter().zip(&sy).zip(&sr).map(|((&x, &y), &r)| (Vec2::new(x, y), r)));
    let mut pairs = Vec::new();
    let mut found = 0;
    for slot in 0..sx.len() {
        bins.visit_candidates(grid, &cell_start, Vec2::new(sx[slot], sy[slot]), slot, |other, coarser| {
            if (coarser || other > slot) && discs_overlap(sx[slot], sy[slot], sr[slot], sx[other], sy[other], sr[other])
            {
                found += 1;
                let (a, b) = (order[slot], order[other]);
                pairs.push((a.min(b), a.max(b)));
            }
        });
    }
    pairs.sort_unstable();
    (pairs, found)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::SplitMix64;

    /// Random discs with some centres exactly on cell edges and corners and at the domain edges.
    fn awkward_discs(seed: u64, count: usize, grid: &GridSpec, max_radius: f32) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let mut rng = SplitMix64::new(seed);
        let size = Vec2::new(grid.columns as f32, grid.rows as f32) * grid.cell_size;
        let (mut x, mut y, mut r) = (Vec::new(), Vec::new(), Vec::new());
        for index in 0..count {
            let mut point = grid.origin + Vec2::new(rng.next_f32(), rng.next_f32()) * size;
            match index % 5 {
                // On a vertical cell edge, on a corner, on the domain border.
                0 => point.x = grid.origin.x + (point.x / grid.cell_size).round() * grid.cell_size,
                1 => point = grid.origin + ((point - grid.origin) / grid.cell_size).round() * grid.cell_size,
                2 => point.y = grid.origin.y + if rng.next_f32() < 0.5 { 0.0 } else { size.y },
                _ => {}
            }
            x.push(point.x);
            y.push(point.y);
            // Radii up to half a cell, some exactly half (pairs exactly one cell apart touch).
            r.push(if index % 7 == 0 { max_radius } else { max_radius * (0.25 + 0.75 * rng.next_f32()) });
        }
        (x, y, r)
    }

    #[test]
    fn both_binnings_find_exactly_the_brute_force_pairs() {
        for seed in 0..40 {
            let grid = GridSpec::covering(Vec2::new(-3.0, 5.0), Vec2::new(13.0, 17.0), 2.0);
            let count = 50 + (seed as usize * 37) % 400;
            let (x, y, r) = awkward_discs(seed, count, &grid, 1.0);
            let reference = contact_pairs_reference(&x, &y, &r);
            assert!(!reference.is_empty());
            assert_eq!(contact_pairs_sort_gather(&grid, &x, &y, &r), reference, "seed {seed}");
            let (multi, computed) = contact_pairs_multi_cell(&grid, &x, &y, &r);
            assert_eq!(multi, reference, "seed {seed}");
            assert_eq!(computed, reference.len(), "each pair exactly once, seed {seed}");
        }
    }

    #[test]
    fn coincident_and_exactly_touching_discs_are_handled_like_the_reference() {
        let grid = GridSpec::covering(Vec2::ZERO, Vec2::new(8.0, 8.0), 2.0);
        // Coincident at a corner, touching exactly (not overlapping), and overlapping across an
        // edge.
        let x = vec![2.0, 2.0, 4.0, 6.0, 6.0];
        let y = vec![2.0, 2.0, 2.0, 2.0, 2.9];
        let r = vec![1.0; 5];
        let reference = contact_pairs_reference(&x, &y, &r);
        assert_eq!(reference, vec![(0, 1), (3, 4)]);
        assert_eq!(contact_pairs_sort_gather(&grid, &x, &y, &r), reference);
        assert_eq!(contact_pairs_multi_cell(&grid, &x, &y, &r).0, reference);
    }

    #[test]
    fn the_counting_sort_is_stable_and_complete() {
        let grid = GridSpec::covering(Vec2::ZERO, Vec2::new(10.0, 10.0), 2.5);
        let (x, y, _) = awkward_discs(3, 300, &grid, 1.0);
        let mut sort = CellSort::default();
        sort.build(&grid, &x, &y);
        let mut seen = sort.order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..300).collect::<Vec<u32>>());
        let key = |index: u32| {
            let (column, row) = grid.cell_of(Vec2::new(x[index as usize], y[index as usize]));
            (grid.index(column, row), index)
        };
        assert!(sort.order.windows(2).all(|pair| key(pair[0]) < key(pair[1])));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        /// Random mixes of radii up to 2000:1 with part of the discs crowded into a small spot:
        /// the size classes find exactly the brute-force pairs, each once.
        #[test]
        fn size_classes_find_every_pair_once(
            seed in 0u64..1_000_000,
            count in 2usize..400,
            smallest in 0.01f32..1.0,
            spread_exponent in 0.0f32..11.0,
            crowded_share in 0.0f32..1.0,
            crowd_size in 0.01f32..10.0,
        ) {
            let largest = smallest * spread_exponent.exp2();
            let side = 30.0 * largest;
            let grid = ClassGrid::covering(Vec2::ZERO, Vec2::splat(side), 2.0 * largest, 2.0 * smallest, 2 * count);
            let mut rng = SplitMix64::new(seed);
            let crowd = Vec2::new(rng.next_f32(), rng.next_f32()) * side;
            let (mut x, mut y, mut r) = (Vec::new(), Vec::new(), Vec::new());
            for _ in 0..count {
                // Radii spread evenly in log over the range, some exactly at either end.
                let radius = match rng.next_u64() % 8 {
                    0 => smallest,
                    1 => largest,
                    _ => smallest * (spread_exponent * rng.next_f32()).exp2(),
                };
                let point = if rng.next_f32() < crowded_share {
                    crowd + (Vec2::new(rng.next_f32(), rng.next_f32()) - 0.5) * crowd_size * smallest
                } else {
                    Vec2::new(rng.next_f32(), rng.next_f32()) * side
                };
                x.push(point.x);
                y.push(point.y);
                r.push(radius);
            }
            let reference = contact_pairs_reference(&x, &y, &r);
            let (pairs, found) = contact_pairs_classes(&grid, &x, &y, &r);
            proptest::prop_assert_eq!(found, reference.len());
            proptest::prop_assert_eq!(pairs, reference);
        }
    }

    #[test]
    fn each_radius_lands_in_the_finest_class_that_holds_it() {
        let grid = ClassGrid::covering(Vec2::ZERO, Vec2::splat(100.0), 8.0, 1.0, 64);
        assert_eq!((grid.classes, grid.finest), (4, 1.0));
        assert_eq!([0.25, 0.5, 0.51, 1.0, 2.0, 3.9, 4.0, 9.0].map(|r| grid.class_of(r)), [0, 0, 1, 1, 2, 3, 3, 3]);
        let single = ClassGrid::covering(Vec2::ZERO, Vec2::splat(100.0), 2.0, 2.0, 64);
        assert_eq!(single.classes, 1);
    }
}
