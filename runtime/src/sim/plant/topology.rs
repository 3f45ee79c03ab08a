//! A plant's segments as chains: the runs the passes walk, and where one chain forks off another.

use std::ops::Range;

use super::model::{NO_PARENT, PlantModel};

/// A maximal run of consecutive segments each hanging from the one before it: a branch, or the
/// part of one up to where another chain starts. The passes walk chains and carry the parent's
/// values from one segment to the next instead of looking them up.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Chain {
    pub(super) segments: Range<usize>,
    /// The segment the first one hangs from; `None` for one standing on its anchor.
    pub(super) parent: Option<usize>,
    /// The chains that hang from this chain's segments, as a range of [`Topology::forks`].
    pub(super) forks: Range<usize>,
}

/// A chain hanging from a segment of another.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Fork {
    pub(super) segment: usize,
    pub(super) chain: usize,
}

/// A plant's segments as chains. Parents come before children, so the chains in order are root to
/// tip and in reverse tip to root: a fork's chain starts after the segment it hangs from.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Topology {
    pub(super) chains: Vec<Chain>,
    /// Grouped by the chain holding their segment, each group in segment order.
    pub(super) forks: Vec<Fork>,
}

impl Topology {
    pub(super) fn of(model: &PlantModel) -> Self {
        let mut chains: Vec<Chain> = Vec::new();
        for (i, segment) in model.segments.iter().enumerate() {
            let parent = (segment.parent != NO_PARENT).then_some(segment.parent as usize);
            match chains.last_mut() {
                Some(chain) if parent.is_some() && parent == i.checked_sub(1) => chain.segments.end = i + 1,
                _ => chains.push(Chain { segments: i..i + 1, parent, forks: 0..0 }),
            }
        }
        let mut forks: Vec<(usize, Fork)> = Vec::new();
        for (k, chain) in chains.iter().enumerate() {
            if let Some(segment) = chain.parent {
                let holder = chains.partition_point(|c| c.segments.start <= segment).saturating_sub(1);
                forks.push((holder, Fork { segment, chain: k }));
            }
        }
        forks.sort_by_key(|&(holder, fork)| (holder, fork.segment, fork.chain));
        for (k, chain) in chains.iter_mut().enumerate() {
            let from = forks.partition_point(|&(holder, _)| holder < k);
            let to = forks.partition_point(|&(holder, _)| holder <= k);
            chain.forks = from..to;
        }
        Self { chains, forks: forks.into_iter().map(|(_, fork)| fork).collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plant::testing::branched_model;

    #[test]
    fn a_branched_plant_is_walked_as_chains_with_forks_in_segment_order() {
        let topology = Topology::of(&branched_model());
        let starts: Vec<(Range<usize>, Option<usize>)> =
            topology.chains.iter().map(|chain| (chain.segments.clone(), chain.parent)).collect();
        assert_eq!(starts, vec![(0..12, None), (12..16, Some(3)), (16..18, Some(13)), (18..21, None)]);
        assert_eq!(topology.chains[0].forks, 0..1);
        assert_eq!(topology.forks[0], Fork { segment: 3, chain: 1 });
        assert_eq!(topology.forks[topology.chains[1].forks.clone()], [Fork { segment: 13, chain: 2 }]);
        assert!(topology.chains[2].forks.is_empty() && topology.chains[3].forks.is_empty());
    }
}
