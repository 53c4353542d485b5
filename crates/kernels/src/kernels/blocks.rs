//! The pair forces by ring blocks: the neighbour list rearranged into blocks of four consecutive
//! beads of a ring and their partners ([`GroupBlocks`]), and the kernel over them
//! ([`pair_forces_blocks`]), the cluster-pair scheme of molecular dynamics (Pall and Hess,
//! Comput. Phys. Commun. 184, 2641 (2013)) with the rings' own blocks as clusters.

use rayon::prelude::*;

use crate::loops::blocks::{BLOCK_LANES, BlockView, NO_SINK};
use crate::loops::data::{PairPotential, RingLayout};
use crate::neighbour::NeighbourList;

/// The neighbour list rearranged for the block pair kernel, by cell group
/// ([`cell_groups`](crate::kernels::cell_groups)): each cell's beads cut into blocks of four
/// consecutive beads (the last block of a ring holds the one to four left), and per block the
/// beads it meets, each once (a block that meets none is left out):
///
/// - its *mutual* partners: beads of the same group in a later block that the list pairs with
///   any bead of the block; the kernel adds each pair's force to both sides, so every pair of the
///   group is computed once;
/// - its *one-sided* partners: beads of other groups and ghost images that the list pairs with
///   any bead of the block; the kernel adds the force to the block only (the partner's group has
///   the mirror).
///
/// A partner is met by all four lanes of the block, also those the list does not pair it with:
/// those lie beyond the cut-off (the list holds every pair within it), where the force is zero.
/// Each part is sorted by slot, so the order of additions on every bead is a function of the list
/// and the groups alone, the same for any number of threads.
///
/// Against a per-entry kernel over the list, the block kernel keeps a block's four positions and
/// forces in registers, meets a partner once for four beads, and tests the cut-off by a mask
/// instead of compacting the kept entries; a partner with no lane inside is skipped
/// (`docs/performance.md`).
#[derive(Clone, Debug, Default)]
pub struct GroupBlocks {
    groups: Vec<Blocks>,
    /// The list build and groups these blocks were derived from.
    stamp: ListStamp,
}

/// One group's blocks (see [`BlockView`]) and the partners its one-sided entries read.
#[derive(Clone, Debug, Default)]
struct Blocks {
    first: Vec<u32>,
    live: Vec<u8>,
    offsets: Vec<u32>,
    partners: Vec<u32>,
    sinks: Vec<u32>,
    /// The one-sided partners, one per run of four slots (a 64-byte line of packed positions),
    /// in increasing order.
    partner_lines: Vec<u32>,
    /// Scratch of the build: the block of each of the group's beads.
    block_of: Vec<u32>,
}

impl GroupBlocks {
    /// Number of groups.
    #[must_use]
    pub fn groups(&self) -> usize {
        self.groups.len()
    }

    /// Number of blocks over all groups.
    #[must_use]
    pub fn blocks(&self) -> usize {
        self.groups.iter().map(|g| g.first.len()).sum()
    }

    /// Number of block-partner entries over all groups (mutual and one-sided).
    #[must_use]
    pub fn len(&self) -> usize {
        self.groups.iter().map(|g| g.partners.len()).sum()
    }

    /// Whether there are no entries.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The partners of group `g`'s one-sided entries, one per run of four slots, in increasing
    /// order: what the force pass prefetches for a small tissue (see
    /// [`PARTNER_PREFETCH_BEADS`](crate::kernels::PARTNER_PREFETCH_BEADS)).
    #[must_use]
    pub fn partner_lines(&self, g: usize) -> &[u32] {
        self.groups
            .get(g)
            .map_or(&[], |b| b.partner_lines.as_slice())
    }

    /// Group `g`'s blocks: per block its first bead, its live lanes, and its mutual and
    /// one-sided partners (slots in the packed positions).
    pub fn of_group(&self, g: usize) -> impl Iterator<Item = (usize, usize, &[u32], &[u32])> + '_ {
        let b = &self.groups[g];
        (0..b.first.len()).map(move |k| {
            let o = |i: usize| b.offsets[i] as usize;
            (
                b.first[k] as usize,
                usize::from(b.live[k]),
                &b.partners[o(2 * k)..o(2 * k + 1)],
                &b.partners[o(2 * k + 1)..o(2 * k + 2)],
            )
        })
    }

    pub(crate) fn view(&self, g: usize) -> BlockView<'_> {
        let b = &self.groups[g];
        BlockView {
            first: &b.first,
            live: &b.live,
            offsets: &b.offsets,
            partners: &b.partners,
            sinks: &b.sinks,
        }
    }

    /// Whether the blocks come from this build of `list` (its build count and length) and these
    /// `groups`.
    #[must_use]
    pub fn is_current(&self, list: &NeighbourList, groups: &[std::ops::Range<usize>]) -> bool {
        self.stamp.is_current(list, groups)
    }

    /// Rederives the blocks from `list` and `groups` unless they are current
    /// ([`Self::is_current`]).
    pub fn sync(
        &mut self,
        list: &NeighbourList,
        layout: RingLayout<'_>,
        groups: &[std::ops::Range<usize>],
    ) {
        if !self.is_current(list, groups) {
            self.rebuild(list, layout, groups);
        }
    }

    /// Derives the blocks from `list` and `groups` (see [`GroupBlocks`]), one parallel task per
    /// group, each refilling that group's buffers.
    pub fn rebuild(
        &mut self,
        list: &NeighbourList,
        layout: RingLayout<'_>,
        groups: &[std::ops::Range<usize>],
    ) {
        self.groups.resize_with(groups.len(), Default::default);
        self.groups
            .par_iter_mut()
            .zip(groups)
            .with_max_len(crate::par::job_len(1))
            .for_each(|(blocks, cells)| blocks.rebuild(list, layout, cells.clone()));
        self.stamp = ListStamp::of(list, groups);
    }
}

impl Blocks {
    fn rebuild(
        &mut self,
        list: &NeighbourList,
        layout: RingLayout<'_>,
        cells: std::ops::Range<usize>,
    ) {
        let beads = layout.starts[cells.start] as usize..layout.starts[cells.end] as usize;
        let (s, e) = (beads.start as u32, beads.end as u32);
        self.first.clear();
        self.live.clear();
        self.block_of.clear();
        for a in cells {
            let ring = layout.range(a);
            let mut k = ring.start;
            while k < ring.end {
                let live = (ring.end - k).min(BLOCK_LANES);
                let b = self.first.len() as u32;
                self.block_of.extend(std::iter::repeat_n(b, live));
                self.first.push(k as u32);
                self.live.push(live as u8);
                k += live;
            }
        }
        self.offsets.clear();
        self.partners.clear();
        self.offsets.push(0);
        let (mut one_sided, mut kept) = (Vec::new(), Vec::new());
        for (b, (&first, &live)) in self.first.iter().zip(&self.live).enumerate() {
            let own = first as usize..first as usize + usize::from(live);
            let start = self.partners.len();
            one_sided.clear();
            for &[_, j] in list.entries_of(own) {
                if (s..e).contains(&j) {
                    if self.block_of[(j - s) as usize] as usize > b {
                        self.partners.push(j);
                    }
                } else {
                    one_sided.push(j);
                }
            }
            self.partners[start..].sort_unstable();
            dedup_tail(&mut self.partners, start);
            let split = self.partners.len() as u32;
            one_sided.sort_unstable();
            one_sided.dedup();
            self.partners.extend_from_slice(&one_sided);
            if self.partners.len() > start {
                self.offsets.push(split);
                self.offsets.push(self.partners.len() as u32);
                kept.push(b);
            }
        }
        // A block without partners adds nothing (its mutual pairs are its partners' blocks'):
        // it is left out, which a third of the blocks of a confluent tissue are.
        for (k, &b) in kept.iter().enumerate() {
            self.first[k] = self.first[b];
            self.live[k] = self.live[b];
        }
        self.first.truncate(kept.len());
        self.live.truncate(kept.len());
        // A mutual partner's force goes to its bead of the group, a one-sided one's nowhere.
        self.sinks.clear();
        for k in 0..self.first.len() {
            let o = |i: usize| self.offsets[i] as usize;
            let (mutual, one_sided) = (o(2 * k)..o(2 * k + 1), o(2 * k + 1)..o(2 * k + 2));
            let local = |j: u32| j - s;
            self.sinks
                .extend(self.partners[mutual].iter().map(|&j| local(j)));
            self.sinks
                .extend(std::iter::repeat_n(NO_SINK, one_sided.len()));
        }
        self.partner_lines.clear();
        for k in 0..self.first.len() {
            let o = |i: usize| self.offsets[i] as usize;
            self.partner_lines
                .extend_from_slice(&self.partners[o(2 * k + 1)..o(2 * k + 2)]);
        }
        self.partner_lines.sort_unstable();
        self.partner_lines.dedup_by_key(|j| *j / 4);
    }
}

/// What [`GroupBlocks`] were derived from: the list's build count and length, and the groups.
#[derive(Clone, Debug, Default)]
pub(crate) struct ListStamp(Option<(u64, usize, Vec<std::ops::Range<usize>>)>);

impl ListStamp {
    /// The stamp of `list` and `groups`.
    pub(crate) fn of(list: &NeighbourList, groups: &[std::ops::Range<usize>]) -> Self {
        Self(Some((list.builds, list.len(), groups.to_vec())))
    }

    /// Whether this is the stamp of `list` and `groups`.
    pub(crate) fn is_current(
        &self,
        list: &NeighbourList,
        groups: &[std::ops::Range<usize>],
    ) -> bool {
        self.0.as_ref().is_some_and(|(builds, len, g)| {
            *builds == list.builds && *len == list.len() && g.as_slice() == groups
        })
    }
}

/// Removes repeated values from the sorted tail `v[start..]`.
fn dedup_tail(v: &mut Vec<u32>, start: usize) {
    let mut w = start;
    for r in start..v.len() {
        if w == start || v[r] != v[w - 1] {
            v[w] = v[r];
            w += 1;
        }
    }
    v.truncate(w);
}

/// Adds the pair forces of cell group `g` of `blocks` to `fx`, `fy` (which hold exactly the
/// group's beads, the first being bead `base`), from the packed positions `pos` of beads and
/// ghosts ([`NeighbourList::pack_positions`]): every block against its mutual partners (each pair
/// added to both beads) and then its one-sided ones (added to the block). The portable Rust
/// compiled for the [`crate::simd::level`] where the processor has AVX2 or AVX-512: the same
/// operations, so the same bits as [`pair_forces_blocks_scalar`].
pub fn pair_forces_blocks<L: PairPotential>(
    pos: &[[f64; 2]],
    blocks: &GroupBlocks,
    g: usize,
    law: &L,
    base: usize,
    (fx, fy): (&mut [f64], &mut [f64]),
) {
    crate::simd::block_pairs(pos, blocks.view(g), law, base, (fx, fy));
}

/// [`pair_forces_blocks`] in portable code, whatever the processor.
pub fn pair_forces_blocks_scalar<L: PairPotential>(
    pos: &[[f64; 2]],
    blocks: &GroupBlocks,
    g: usize,
    law: &L,
    base: usize,
    (fx, fy): (&mut [f64], &mut [f64]),
) {
    crate::loops::blocks::block_pairs(pos, blocks.view(g), law, base, (fx, fy));
}
