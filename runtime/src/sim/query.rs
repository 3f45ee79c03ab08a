//! Query prefetch (docs/techniques.md §8.2): the regions a frame will ask about are declared as
//! AABBs at its start and put in an AABB tree; the particles are updated; a kd-tree is built over
//! the few queryable particles (the coins); the AABB tree is tested against the kd-tree. The answer
//! equals a brute-force test of every coin against every box on the post-update positions
//! ([`resolve_reference`]).
//!
//! A coin matches a box when its disc overlaps the closed box (the disc's distance to the box is
//! at most its radius). Results are sorted, so they are deterministic.

use glam::Vec2;

use super::particles::ParticleBuffer;

/// An axis-aligned box, closed on every side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Vec2,
    pub max: Vec2,
}

impl Aabb {
    pub const EMPTY: Self = Self { min: Vec2::splat(f32::INFINITY), max: Vec2::splat(f32::NEG_INFINITY) };

    pub fn new(min: Vec2, max: Vec2) -> Self {
        Self { min: min.min(max), max: min.max(max) }
    }

    pub fn around(centre: Vec2, radius: f32) -> Self {
        Self { min: centre - radius, max: centre + radius }
    }

    #[inline]
    pub fn overlaps(&self, other: &Aabb) -> bool {
        self.min.x <= other.max.x && other.min.x <= self.max.x && self.min.y <= other.max.y && other.min.y <= self.max.y
    }

    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb { min: self.min.min(other.min), max: self.max.max(other.max) }
    }

    pub fn centre(&self) -> Vec2 {
        (self.min + self.max) * 0.5
    }

    pub fn area(&self) -> f32 {
        let size = (self.max - self.min).max(Vec2::ZERO);
        size.x * size.y
    }

    /// True when a disc overlaps the box.
    #[inline]
    pub fn touches_disc(&self, centre: Vec2, radius: f32) -> bool {
        let nearest = centre.clamp(self.min, self.max);
        nearest.distance_squared(centre) <= radius * radius
    }

    pub fn is_finite(&self) -> bool {
        self.min.is_finite() && self.max.is_finite()
    }
}

/// Items per leaf.
const LEAF_SIZE: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: the items are `items[first..first + count]`. Inner (`count == 0`): the children are
    /// nodes `first` and `first + 1`.
    first: u32,
    count: u32,
}

/// A bounding-volume tree over boxes, built top down by median split along the longer axis of the
/// box centres (ties broken by index, so the tree is a pure function of its input).
#[derive(Debug, Clone, Default)]
pub struct AabbTree {
    nodes: Vec<Node>,
    items: Vec<u32>,
    boxes: Vec<Aabb>,
}

impl AabbTree {
    pub fn build(boxes: &[Aabb]) -> Self {
        let mut tree = Self { nodes: Vec::new(), items: (0..boxes.len() as u32).collect(), boxes: boxes.to_vec() };
        if !boxes.is_empty() {
            tree.nodes.push(Node { bounds: Aabb::EMPTY, first: 0, count: 0 });
            tree.split(0, 0, boxes.len(), None);
        }
        tree
    }

    /// Fills node `node` with items `start..end`. With `axis` fixed (kd-tree) the split axis
    /// alternates; otherwise it is the longer axis of the centres.
    fn split(&mut self, node: usize, start: usize, end: usize, axis: Option<usize>) {
        let bounds =
            self.items[start..end].iter().fold(Aabb::EMPTY, |all, &item| all.union(&self.boxes[item as usize]));
        self.nodes[node].bounds = bounds;
        if end - start <= LEAF_SIZE {
            self.nodes[node].first = start as u32;
            self.nodes[node].count = (end - start) as u32;
            return;
        }
        let centres = self.items[start..end]
            .iter()
            .fold(Aabb::EMPTY, |all, &item| all.union(&Aabb::around(self.boxes[item as usize].centre(), 0.0)));
        let along = axis.unwrap_or(if centres.max.x - centres.min.x >= centres.max.y - centres.min.y { 0 } else { 1 });
        let boxes = &self.boxes;
        self.items[start..end].sort_unstable_by(|&a, &b| {
            let (ca, cb) = (boxes[a as usize].centre()[along], boxes[b as usize].centre()[along]);
            ca.total_cmp(&cb).then(a.cmp(&b))
        });
        let middle = start + (end - start) / 2;
        let left = self.nodes.len();
        self.nodes.push(Node { bounds: Aabb::EMPTY, first: 0, count: 0 });
        self.nodes.push(Node { bounds: Aabb::EMPTY, first: 0, count: 0 });
        self.nodes[node].first = left as u32;
        self.nodes[node].count = 0;
        let next_axis = axis.map(|axis| 1 - axis);
        self.split(left, start, middle, next_axis);
        self.split(left + 1, middle, end, next_axis);
    }

    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Every item whose box overlaps `query`, sorted.
    pub fn overlapping(&self, query: &Aabb) -> Vec<u32> {
        let mut found = Vec::new();
        if self.nodes.is_empty() {
            return found;
        }
        let mut stack = vec![0usize];
        while let Some(index) = stack.pop() {
            let node = self.nodes[index];
            if !node.bounds.overlaps(query) {
                continue;
            }
            if node.count > 0 {
                let items = &self.items[node.first as usize..(node.first + node.count) as usize];
                found.extend(items.iter().filter(|&&item| self.boxes[item as usize].overlaps(query)));
            } else {
                stack.extend([node.first as usize, node.first as usize + 1]);
            }
        }
        found.sort_unstable();
        found
    }
}

/// A kd-tree over discs (the coins): median splits alternating between x and y, with the bounds of
/// each node's discs kept for the tree-against-tree test.
#[derive(Debug, Clone, Default)]
pub struct KdTree {
    tree: AabbTree,
    centres: Vec<Vec2>,
    radii: Vec<f32>,
}

impl KdTree {
    pub fn build(centres: &[Vec2], radii: &[f32]) -> Self {
        let boxes: Vec<Aabb> =
            centres.iter().zip(radii).map(|(&centre, &radius)| Aabb::around(centre, radius)).collect();
        let mut tree = AabbTree { nodes: Vec::new(), items: (0..boxes.len() as u32).collect(), boxes };
        if !centres.is_empty() {
            tree.nodes.push(Node { bounds: Aabb::EMPTY, first: 0, count: 0 });
            tree.split(0, 0, centres.len(), Some(0));
        }
        Self { tree, centres: centres.to_vec(), radii: radii.to_vec() }
    }
}

/// Every `(box, disc)` pair where the disc overlaps the box, by descending both trees at once
/// (the node with the larger area is opened first); sorted.
pub fn tree_against_tree(boxes: &AabbTree, discs: &KdTree) -> Vec<(u32, u32)> {
    let mut pairs = Vec::new();
    let (a, b) = (&boxes.nodes, &discs.tree.nodes);
    if a.is_empty() || b.is_empty() {
        return pairs;
    }
    let mut stack = vec![(0usize, 0usize)];
    while let Some((i, j)) = stack.pop() {
        let (node_a, node_b) = (a[i], b[j]);
        if !node_a.bounds.overlaps(&node_b.bounds) {
            continue;
        }
        match (node_a.count > 0, node_b.count > 0) {
            (true, true) => {
                for &query in &boxes.items[node_a.first as usize..(node_a.first + node_a.count) as usize] {
                    let region = boxes.boxes[query as usize];
                    for &disc in &discs.tree.items[node_b.first as usize..(node_b.first + node_b.count) as usize] {
                        if region.touches_disc(discs.centres[disc as usize], discs.radii[disc as usize]) {
                            pairs.push((query, disc));
                        }
                    }
                }
            }
            (false, true) => stack.extend([(node_a.first as usize, j), (node_a.first as usize + 1, j)]),
            (true, false) => stack.extend([(i, node_b.first as usize), (i, node_b.first as usize + 1)]),
            (false, false) => {
                if node_a.bounds.area() >= node_b.bounds.area() {
                    stack.extend([(node_a.first as usize, j), (node_a.first as usize + 1, j)]);
                } else {
                    stack.extend([(i, node_b.first as usize), (i, node_b.first as usize + 1)]);
                }
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

/// The boxes declared at the start of a frame, in their tree.
#[derive(Debug, Clone, Default)]
pub struct QueryPrefetch {
    tree: AabbTree,
}

/// The answer: for every declared box, the ids of the coins it touches, ascending.
pub type QueryAnswers = Vec<Vec<u32>>;

impl QueryPrefetch {
    /// Step 1: declare this frame's regions (non-finite boxes match nothing).
    pub fn declare(regions: &[Aabb]) -> Self {
        let regions: Vec<Aabb> =
            regions.iter().map(|region| if region.is_finite() { *region } else { Aabb::EMPTY }).collect();
        Self { tree: AabbTree::build(&regions) }
    }

    pub fn len(&self) -> usize {
        self.tree.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tree.is_empty()
    }

    /// Steps 3 and 4, after the particles were updated: a kd-tree over the coins, then the trees
    /// against each other.
    pub fn resolve(&self, particles: &ParticleBuffer) -> QueryAnswers {
        let coins: Vec<usize> = (0..particles.len()).filter(|&index| particles.coin(index)).collect();
        let centres: Vec<Vec2> = coins.iter().map(|&index| particles.position(index)).collect();
        let radii: Vec<f32> = coins.iter().map(|&index| particles.radius(index)).collect();
        let kd = KdTree::build(&centres, &radii);
        let mut answers = vec![Vec::new(); self.tree.len()];
        for (query, coin) in tree_against_tree(&self.tree, &kd) {
            answers[query as usize].push(particles.id(coins[coin as usize]));
        }
        for answer in &mut answers {
            answer.sort_unstable();
        }
        answers
    }
}

/// The brute-force answer: every coin against every box.
pub fn resolve_reference(regions: &[Aabb], particles: &ParticleBuffer) -> QueryAnswers {
    regions
        .iter()
        .map(|region| {
            let mut ids: Vec<u32> = (0..particles.len())
                .filter(|&index| {
                    particles.coin(index)
                        && region.is_finite()
                        && region.touches_disc(particles.position(index), particles.radius(index))
                })
                .map(|index| particles.id(index))
                .collect();
            ids.sort_unstable();
            ids
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::field::NoTerrain;
    use crate::sim::particles::{EmitterSpec, ParticleFrame, ParticleSettings, ParticleSystem};
    use crate::sim::rng::SplitMix64;

    fn random_box(rng: &mut SplitMix64, extent: f32, size: f32) -> Aabb {
        let corner = Vec2::new(rng.next_f32(), rng.next_f32()) * extent;
        Aabb::new(corner, corner + Vec2::new(rng.next_f32(), rng.next_f32()) * size)
    }

    #[test]
    fn the_aabb_tree_finds_exactly_the_overlapping_boxes() {
        let mut rng = SplitMix64::new(1);
        for count in [0, 1, 3, 4, 5, 17, 200] {
            let boxes: Vec<Aabb> = (0..count).map(|_| random_box(&mut rng, 100.0, 12.0)).collect();
            let tree = AabbTree::build(&boxes);
            for _ in 0..50 {
                let query = random_box(&mut rng, 100.0, 20.0);
                let expected: Vec<u32> = (0..count as u32).filter(|&i| boxes[i as usize].overlaps(&query)).collect();
                assert_eq!(tree.overlapping(&query), expected);
            }
        }
    }

    #[test]
    fn tree_against_tree_equals_every_box_against_every_disc() {
        let mut rng = SplitMix64::new(2);
        for (boxes, discs) in [(0, 10), (10, 0), (1, 1), (7, 300), (60, 2000), (300, 50)] {
            let regions: Vec<Aabb> = (0..boxes).map(|_| random_box(&mut rng, 200.0, 25.0)).collect();
            let centres: Vec<Vec2> = (0..discs).map(|_| Vec2::new(rng.next_f32(), rng.next_f32()) * 200.0).collect();
            let radii: Vec<f32> = (0..discs).map(|_| 0.2 + rng.next_f32() * 2.0).collect();
            let found = tree_against_tree(&AabbTree::build(&regions), &KdTree::build(&centres, &radii));
            let mut expected = Vec::new();
            for (query, region) in regions.iter().enumerate() {
                for disc in 0..discs {
                    if region.touches_disc(centres[disc], radii[disc]) {
                        expected.push((query as u32, disc as u32));
                    }
                }
            }
            assert_eq!(found, expected, "{boxes} boxes, {discs} discs");
        }
    }

    #[test]
    fn the_prefetch_answers_what_brute_force_finds_on_the_post_update_positions() {
        let settings = ParticleSettings { domain_max: Vec2::new(256.0, 128.0), max_speed: 60.0, ..Default::default() };
        let coins = EmitterSpec {
            position: Vec2::new(128.0, 20.0),
            spread: 40.0,
            rate: 600.0,
            velocity: Vec2::new(0.0, 10.0),
            velocity_spread: 60.0,
            coin: true,
            seed: 3,
            ..EmitterSpec::default()
        };
        let dust = EmitterSpec { coin: false, seed: 4, ..coins.clone() };
        let mut system = ParticleSystem::new(settings, vec![coins, dust]).expect("valid");
        let mut rng = SplitMix64::new(9);
        let mut matched = 0;
        for _ in 0..120 {
            // Declared before the update, answered after it.
            let regions: Vec<Aabb> = (0..12).map(|_| random_box(&mut rng, 240.0, 30.0)).collect();
            let prefetch = QueryPrefetch::declare(&regions);
            system.step(&ParticleFrame { gravity: Vec2::new(0.0, 9.81), wind: Vec2::ZERO }, &NoTerrain);
            let answers = prefetch.resolve(system.front());
            assert_eq!(answers, resolve_reference(&regions, system.front()));
            matched += answers.iter().map(Vec::len).sum::<usize>();
        }
        assert!(matched > 100, "the test must exercise real matches ({matched})");
    }

    #[test]
    fn a_disc_touching_a_box_corner_matches_and_one_just_beyond_does_not() {
        let region = Aabb::new(Vec2::ZERO, Vec2::ONE);
        assert!(region.touches_disc(Vec2::new(2.0, 1.0), 1.0));
        assert!(!region.touches_disc(Vec2::new(1.8, 1.8), 1.0));
        assert!(Aabb::new(Vec2::ZERO, Vec2::ONE).overlaps(&Aabb::new(Vec2::ONE, Vec2::splat(2.0))));
    }
}
