//! The force pass's public entry points (ring forces, pair forces, all forces) and the arrays it
//! derives from the neighbour list (cell groups, pairs by group), over plain slices.

use rayon::prelude::*;

use crate::kernels::blocks::{GroupBlocks, ListStamp, pair_forces_blocks};
use crate::loops::data::*;
use crate::loops::portable::*;
use crate::neighbour::NeighbourList;

/// Intracellular force of Eq. 1 plus the motility force, for the cells `cells`, written (not
/// added) into `fx`, `fy`, which hold the forces of exactly those cells' beads (the slice starts at
/// the first bead of `cells.start`).
///
/// With bond `b` joining bead `b` to bead `b + 1` and `d_b = r_b - r_{b+1}`, `l_b = |d_b|`, bond `b`
/// contributes the spring term `t_b = K_s (l_b - l0) d_b / l_b` (`-t_b` on bead `b`, `+t_b` on bead
/// `b + 1`) and the pressure term `n_b = (P l0 / 2) (-d_b.y, d_b.x) / l_b` on both beads, so
/// `f_b = t_{b-1} - t_b + n_{b-1} + n_b + F_mot p`. Two passes per ring, each over contiguous
/// slices of equal length so the compiler vectorises them (square root and division included):
/// the bond terms into `bonds`, then the bead sums.
pub fn ring_forces_range(
    (x, y): (&[f64], &[f64]),
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    cells: std::ops::Range<usize>,
    bonds: &mut BondTerms,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let beads = layout.starts[cells.start] as usize..layout.starts[cells.end] as usize;
    let (x, y) = (&x[beads.clone()], &y[beads]);
    ring_forces_local((x, y), layout, constants, cells, bonds, fx, fy);
}

/// Ring forces of all cells, in parallel over groups of whole cells (see
/// [`cell_groups`]); bit-identical to [`ring_forces_range`] over all cells.
pub fn ring_forces(
    x: &[f64],
    y: &[f64],
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    groups: &[std::ops::Range<usize>],
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let pieces = split_by_groups(layout, groups, fx, fy);
    pieces
        .into_par_iter()
        .for_each_init(BondTerms::default, |bonds, (cells, fx, fy)| {
            ring_forces_range((x, y), layout, constants, cells, bonds, fx, fy)
        });
}

/// Buffers of the force pass, kept between steps so that the step loop does not allocate: the
/// positions of beads and ghosts packed as `[x, y]` (one load per point in the pair gather).
/// The per-group buffers ([`PairBlock`], [`BondTerms`]) are per worker thread, so they stay in
/// that core's cache from group to group.
#[derive(Clone, Debug, Default)]
pub struct ForceScratch {
    /// Packed positions of beads and ghosts: after a [`forces_and_euler`](crate::kernels::forces_and_euler), the positions it
    /// moved the beads to, with their ghost images (which it writes too unless the list was
    /// rebuilt since); otherwise packed again from the beads by the next force pass.
    pub pos: Vec<[f64; 2]>,
    /// The beads' packed positions after the moves of [`forces_and_euler`](crate::kernels::forces_and_euler), written by the
    /// worker that moved them (so the next pass need not pack them again); swapped with `pos`.
    pub(crate) next: Vec<[f64; 2]>,
    /// Whether the beads' part of `pos` holds the positions the last [`forces_and_euler`](crate::kernels::forces_and_euler) moved
    /// the beads to.
    pub packed: bool,
    /// The list build whose ghosts the last [`forces_and_euler`](crate::kernels::forces_and_euler) wrote into `pos` with the moves
    /// (valid only with `packed`).
    pub(crate) ghosts_of_build: Option<u64>,
}

/// What a force pass reads besides the positions: the rings and their constants, the cell groups
/// ([`cell_groups`]), the neighbour list with its pairs by group ([`GroupPairs::sync`]) and the
/// pair law.
#[derive(Clone, Copy, Debug)]
pub struct ForceInputs<'a, L: PairPotential = PairLaw> {
    /// The rings.
    pub layout: RingLayout<'a>,
    /// Per-cell constants.
    pub constants: &'a [RingConstants],
    /// The cell groups, the pass's units of work.
    pub groups: &'a [std::ops::Range<usize>],
    /// The neighbour list.
    pub list: &'a NeighbourList,
    /// The list's pairs by group, derived from `list` and `groups` (read by [`PairPath::Groups`]).
    pub pairs: &'a GroupPairs,
    /// The list's ring blocks by group, derived from `list` and `groups` (read by
    /// [`PairPath::Blocks`]).
    pub blocks: &'a GroupBlocks,
    /// The pair law.
    pub law: &'a L,
}

/// The pair kernels a force pass can run: the same forces to about 1e-13 of the largest (another
/// order of summation), not the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PairPath {
    /// Ring blocks against their partners ([`GroupBlocks`], [`pair_forces_blocks`]).
    Blocks,
    /// Per group its mutual pairs and one-sided entries ([`GroupPairs`], [`pair_forces_group`]).
    Groups,
}

static PAIR_PATH: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Picks the pair kernel of every later force pass of the process ([`PairPath::Blocks`] unless
/// set), for `tissue-ecs bench --compare-pairs`, which times one against the other.
pub fn set_pair_path(path: PairPath) {
    PAIR_PATH.store(
        path == PairPath::Blocks,
        std::sync::atomic::Ordering::Relaxed,
    );
}

/// The pair kernel the force passes run ([`set_pair_path`]).
#[must_use]
pub fn pair_path() -> PairPath {
    if PAIR_PATH.load(std::sync::atomic::Ordering::Relaxed) {
        PairPath::Blocks
    } else {
        PairPath::Groups
    }
}

/// The pair forces of group `g` by the [`pair_path`], added to `fx`, `fy` (the group's beads,
/// bead `base` first).
#[allow(clippy::too_many_arguments)]
pub(crate) fn group_pair_forces<L: PairPotential>(
    path: PairPath,
    pos: &[[f64; 2]],
    (pairs, blocks): (&GroupPairs, &GroupBlocks),
    g: usize,
    law: &L,
    base: usize,
    block: &mut PairBlock,
    forces: (&mut [f64], &mut [f64]),
) {
    match path {
        PairPath::Blocks => pair_forces_blocks(pos, blocks, g, law, base, forces),
        PairPath::Groups => pair_forces_group(pos, pairs, g, law, base, block, forces),
    }
}

/// Checks that the derived arrays the [`pair_path`] reads are those of `groups`.
pub(crate) fn assert_current_pairs(
    path: PairPath,
    (pairs, blocks): (&GroupPairs, &GroupBlocks),
    groups: usize,
) {
    let have = match path {
        PairPath::Blocks => blocks.groups(),
        PairPath::Groups => pairs.groups(),
    };
    assert_eq!(have, groups, "group pairs of other groups");
}

thread_local! {
    pub(crate) static GROUP_BUFFERS: std::cell::RefCell<(PairBlock, BondTerms)> = Default::default();
}

/// Every force of the step in one parallel pass over the cell groups: ring and motility forces
/// ([`ring_forces_range`]) written, then pair forces ([`pair_forces_group`], from `pairs`, which
/// must be derived from `list` and `groups`: [`GroupPairs::sync`]) added, for the beads of each
/// group. Returns the total force on all beads, summed per group (four interleaved
/// partial sums) and then over groups in order, so it is the same for any number of threads. One
/// parallel region per call instead of one per kernel: waking the worker threads costs more than a
/// small kernel does.
pub fn all_forces<L: PairPotential>(
    (x, y): (&[f64], &[f64]),
    inputs: ForceInputs<'_, L>,
    scratch: &mut ForceScratch,
    (fx, fy): (&mut [f64], &mut [f64]),
) -> (f64, f64) {
    let ForceInputs {
        layout,
        constants,
        groups,
        list,
        pairs,
        blocks,
        law,
    } = inputs;
    let path = pair_path();
    assert_current_pairs(path, (pairs, blocks), groups.len());
    list.pack_positions(x, y, &mut scratch.pos);
    scratch.packed = false;
    scratch.ghosts_of_build = None;
    let pos = &scratch.pos;
    let pieces = split_by_groups(layout, groups, fx, fy);
    let partial: Vec<(f64, f64)> = pieces
        .into_par_iter()
        .enumerate()
        .with_max_len(crate::par::job_len(1))
        .map(|(g, (cells, fx, fy))| {
            let base = layout.starts[cells.start] as usize;
            GROUP_BUFFERS.with_borrow_mut(|(block, bonds)| {
                ring_forces_range((x, y), layout, constants, cells, bonds, fx, fy);
                let forces = (&mut *fx, &mut *fy);
                group_pair_forces(path, pos, (pairs, blocks), g, law, base, block, forces);
            });
            (sum4(fx), sum4(fy))
        })
        .collect();
    partial
        .iter()
        .fold((0.0, 0.0), |acc, p| (acc.0 + p.0, acc.1 + p.1))
}

/// The Euler half of [`forces_and_euler`](crate::kernels::forces_and_euler): `r += scale (F - <F>)`, `scale = dt / drag`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EulerParams {
    /// `dt / drag`.
    pub scale: f64,
    /// Subtract the mean force (the centre-of-mass frame); else the lab frame.
    pub centre_of_mass: bool,
    /// Rigid walls `(side, rc_rep)`: a bead closer than `rc_rep` to a wall has its force zeroed
    /// and does not move in this step (MODEL.md 3).
    pub walls: Option<(f64, f64)>,
}

/// What one step of [`forces_and_euler`](crate::kernels::forces_and_euler) (or of the separate force pass and Euler step) measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    /// Net force on all beads, summed in group order (before any wall freeze).
    pub net: (f64, f64),
    /// Largest squared bead step.
    pub max_step_squared: f64,
    /// Largest squared displacement from the neighbour list's reference positions.
    pub max_drift_squared: f64,
    /// Whether every step (hence every new position) is finite.
    pub finite: bool,
}

impl StepStats {
    /// The statistics of a step from those of its parts, each `(largest squared step, largest
    /// squared drift, a sum finite exactly when every step is)` as [`euler_chunk`] returns them.
    pub fn from_parts(net: (f64, f64), parts: impl IntoIterator<Item = (f64, f64, f64)>) -> Self {
        let mut stats = Self {
            net,
            finite: true,
            ..Self::default()
        };
        for (big, drift, sum) in parts {
            stats.max_step_squared = stats.max_step_squared.max(big);
            stats.max_drift_squared = stats.max_drift_squared.max(drift);
            stats.finite &= sum.is_finite();
        }
        stats
    }
}

/// Rigid walls (MODEL.md 3): zeroes the force of every bead closer than `rc` to a wall of the
/// box `[0, side]^2`, so that it does not move in this step (the frame is `Lab` with walls).
pub fn freeze_near_walls(
    (x, y): (&[f64], &[f64]),
    (fx, fy): (&mut [f64], &mut [f64]),
    side: f64,
    rc: f64,
) {
    for (i, (x, y)) in x.iter().zip(y).enumerate() {
        if crate::geometry::wall_distance(*x, *y, side) < rc {
            fx[i] = 0.0;
            fy[i] = 0.0;
        }
    }
}

/// Adds the inter-cell pair forces of the beads `beads` to `fx`, `fy` (which hold exactly those
/// beads, starting at `beads.start`), using the entries of `list` and the packed positions `pos`
/// of beads and ghosts ([`NeighbourList::pack_positions`]).
///
/// Works in blocks of list entries, every loop with a trip count that does not depend on how many
/// entries a bead has (a bead has a handful, so per-bead loops would mispredict their exit every
/// bead): gather the separations of the block's entries and keep, without branching, only those
/// inside `rc_adh` (typically one in three, as the skin is wide); compute the force coefficients of
/// the kept ones in a branch-free loop the compiler vectorises; add each kept entry's force to its
/// bead, in list order. Entries beyond the cut-off contribute exactly zero in [`PairLaw::force`].
/// The order of additions on a bead is fixed by the list alone, so the result is the same for any
/// chunking of the beads and any number of threads.
///
/// On x86-64 processors with AVX-512 the gather and the coefficients run in 8-lane vectors
/// ([`crate::simd`]); the operations are the same IEEE operations in the same order (no fused
/// multiply-adds), so the result is bit-identical to [`pair_forces_range_scalar`], which runs
/// everywhere else and is the reference the vector path is tested against.
pub fn pair_forces_range<L: PairPotential>(
    pos: &[[f64; 2]],
    list: &NeighbourList,
    law: &L,
    beads: std::ops::Range<usize>,
    block: &mut PairBlock,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let entries = list.entries_of(beads.clone());
    crate::simd::pair_entries::<false, L>(pos, entries, law, beads.start, block, fx, fy);
}

/// [`pair_forces_range`] in portable scalar code, whatever the processor.
pub fn pair_forces_range_scalar<L: PairPotential>(
    pos: &[[f64; 2]],
    list: &NeighbourList,
    law: &L,
    beads: std::ops::Range<usize>,
    block: &mut PairBlock,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let entries = list.entries_of(beads.clone());
    let start = beads.start;
    pair_blocks::<false, L>(pos, entries, law, start, block, (fx, fy), compact_scalar);
}

/// The pair forces of cell group `g` of `pairs` (whose beads `fx`, `fy` hold exactly, the first
/// being bead `base`): its mutual pairs, each added to both beads (`+f` to the owner, `-f` to
/// the partner, in list order), then its one-sided entries, added to their owners. Like
/// [`pair_forces_range`], vector code where the processor has AVX-512, with the same bits as
/// [`pair_forces_group_scalar`].
pub fn pair_forces_group<L: PairPotential>(
    pos: &[[f64; 2]],
    pairs: &GroupPairs,
    g: usize,
    law: &L,
    base: usize,
    block: &mut PairBlock,
    (fx, fy): (&mut [f64], &mut [f64]),
) {
    let (mutual, one_sided) = pairs.of_group(g);
    crate::simd::pair_entries::<true, L>(pos, mutual, law, base, block, fx, fy);
    crate::simd::pair_entries::<false, L>(pos, one_sided, law, base, block, fx, fy);
}

/// [`pair_forces_group`] in portable scalar code, whatever the processor.
pub fn pair_forces_group_scalar<L: PairPotential>(
    pos: &[[f64; 2]],
    pairs: &GroupPairs,
    g: usize,
    law: &L,
    base: usize,
    block: &mut PairBlock,
    (fx, fy): (&mut [f64], &mut [f64]),
) {
    let (mutual, one_sided) = pairs.of_group(g);
    pair_blocks::<true, L>(pos, mutual, law, base, block, (fx, fy), compact_scalar);
    pair_blocks::<false, L>(pos, one_sided, law, base, block, (fx, fy), compact_scalar);
}

/// Pair forces of all beads in parallel chunks; bit-identical to [`pair_forces_range`] over all
/// beads, whatever the chunking, because each bead's sum is formed by one thread in list order.
/// Allocates its buffers (the step loop uses [`all_forces`] with a kept [`ForceScratch`]).
pub fn pair_forces<L: PairPotential>(
    x: &[f64],
    y: &[f64],
    list: &NeighbourList,
    law: &L,
    chunk: usize,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let mut pos = Vec::new();
    list.pack_positions(x, y, &mut pos);
    fx.par_chunks_mut(chunk)
        .zip(fy.par_chunks_mut(chunk))
        .enumerate()
        .for_each_init(PairBlock::default, |block, (k, (fx, fy))| {
            let start = k * chunk;
            pair_forces_range(&pos, list, law, start..start + fx.len(), block, fx, fy);
        });
}

/// Reference implementation of the pair forces: every pair of beads of different cells, minimum
/// image in a periodic square box of side `side` (or no images if `side` is `None`). O(N^2); for
/// tests only.
pub fn pair_forces_brute_force<L: PairPotential>(
    x: &[f64],
    y: &[f64],
    cell_of: &[u32],
    law: &L,
    side: Option<f64>,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    for i in 0..x.len() {
        for j in 0..x.len() {
            if cell_of[i] == cell_of[j] {
                continue;
            }
            let (mut dx, mut dy) = (x[j] - x[i], y[j] - y[i]);
            if let Some(l) = side {
                dx -= l * (dx / l).round();
                dy -= l * (dy / l).round();
            }
            let (gx, gy) = law.force(dx, dy);
            fx[i] += gx;
            fy[i] += gy;
        }
    }
}

/// Splits the cells into contiguous groups of whole cells holding about `target_beads` beads each.
/// The grouping depends only on the layout, never on the number of threads.
#[must_use]
pub fn cell_groups(layout: RingLayout<'_>, target_beads: usize) -> Vec<std::ops::Range<usize>> {
    let mut groups = Vec::new();
    let mut start = 0;
    for a in 0..layout.cells() {
        let beads = (layout.starts[a + 1] - layout.starts[start]) as usize;
        if beads >= target_beads {
            groups.push(start..a + 1);
            start = a + 1;
        }
    }
    if start < layout.cells() {
        groups.push(start..layout.cells());
    }
    groups
}

/// The neighbour list rearranged for the force pass, by cell group ([`cell_groups`]): first the
/// group's *mutual* pairs, two beads of the group, each pair once (owner the lower bead index),
/// whose force the pair kernel adds to both beads; then the group's *one-sided* entries, whose
/// partner lies in another group or is a ghost image, added to the owner only (the partner's
/// group has the mirror entry). Each in the full list's order, so it is a function of the list
/// and the groups alone, and the order of additions on every bead is the same for any number of
/// threads.
///
/// Computing each mutual pair once saves the gather and the force of its mirror entry, and most
/// entries are mutual pairs inside a group (`docs/performance.md`).
///
/// Each part is padded (`[w, w]`, a bead with itself: no force) so that every aligned run of
/// eight entries has its owners within eight consecutive beads, which lets the vector kernel load
/// them as one window instead of gathering them (unpadded, the mutual pairs of a contact
/// stretch often span a gap).
#[derive(Clone, Debug, Default)]
pub struct GroupPairs {
    /// Per group: its `[owner, partner]` entries, mutual pairs first, and where they end.
    groups: Vec<(Vec<[u32; 2]>, usize)>,
    /// Per group: the partners of its one-sided entries, one per run of four beads (a 64-byte
    /// line of packed positions), in bead order ([`Self::partner_lines`]).
    partner_lines: Vec<Vec<u32>>,
    /// The list build and groups these entries were derived from.
    stamp: ListStamp,
}

impl GroupPairs {
    /// The mutual pairs and one-sided entries of group `g`.
    #[must_use]
    pub fn of_group(&self, g: usize) -> (&[[u32; 2]], &[[u32; 2]]) {
        let (pairs, split) = &self.groups[g];
        pairs.split_at(*split)
    }

    /// The partners of group `g`'s one-sided entries (in other groups, or ghosts), one for each
    /// run of four beads `4k .. 4k + 4` that holds any (the packed positions' 64-byte lines),
    /// in increasing order: what the force pass prefetches for a small tissue (see
    /// [`PARTNER_PREFETCH_BEADS`](crate::kernels::PARTNER_PREFETCH_BEADS)).
    #[must_use]
    pub fn partner_lines(&self, g: usize) -> &[u32] {
        self.partner_lines.get(g).map_or(&[], Vec::as_slice)
    }

    /// Number of groups.
    #[must_use]
    pub fn groups(&self) -> usize {
        self.groups.len()
    }

    /// Number of entries over all groups (mutual pairs counted once, padding included).
    #[must_use]
    pub fn len(&self) -> usize {
        self.groups.iter().map(|(p, _)| p.len()).sum()
    }

    /// Whether there are no entries.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the entries come from this build of `list` (its build count and length) and
    /// these `groups`.
    #[must_use]
    pub fn is_current(&self, list: &NeighbourList, groups: &[std::ops::Range<usize>]) -> bool {
        self.stamp.is_current(list, groups)
    }

    /// Rederives the entries from `list` and `groups` unless they are current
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

    /// Derives the entries from `list` and `groups` (see [`GroupPairs`]), one parallel task per
    /// group, each refilling that group's kept buffer.
    pub fn rebuild(
        &mut self,
        list: &NeighbourList,
        layout: RingLayout<'_>,
        groups: &[std::ops::Range<usize>],
    ) {
        self.groups.resize_with(groups.len(), Default::default);
        self.partner_lines
            .resize_with(groups.len(), Default::default);
        self.groups
            .par_iter_mut()
            .zip(self.partner_lines.par_iter_mut())
            .zip(groups)
            .with_max_len(crate::par::job_len(1))
            .for_each(|(((pairs, split), lines), g)| {
                let beads = layout.starts[g.start]..layout.starts[g.end];
                let of_group = list.entries_of(beads.start as usize..beads.end as usize);
                let entries = || of_group.iter().copied();
                pairs.clear();
                pad_to_windows(
                    pairs,
                    entries().filter(|&[o, j]| beads.contains(&j) && o < j),
                );
                *split = pairs.len();
                pad_to_windows(pairs, entries().filter(|&[_, j]| !beads.contains(&j)));
                lines.clear();
                lines.extend(entries().map(|[_, j]| j).filter(|j| !beads.contains(j)));
                lines.sort_unstable();
                lines.dedup_by_key(|j| *j / 4);
            });
        self.stamp = ListStamp::of(list, groups);
    }
}

/// Appends `entries` to `out` (whose length is a multiple of [`PAIR_LANES`]) in order, with
/// padding entries `[w, w]` inserted so that the owners of every aligned run of [`PAIR_LANES`]
/// entries lie within [`PAIR_LANES`] consecutive beads `w ..` from the run's first owner, and
/// `out` ends on a whole run. The vector pair kernel then takes the owners' positions from one
/// window of beads without a fallback; a padding entry is a bead paired with itself, at
/// separation zero, which the pair kernels skip (no force).
fn pad_to_windows(out: &mut Vec<[u32; 2]>, entries: impl Iterator<Item = [u32; 2]>) {
    let lanes = PAIR_LANES as u32;
    let mut window = 0u32;
    for [o, j] in entries {
        let lane = out.len() % PAIR_LANES;
        if lane != 0 && !(window..window + lanes).contains(&o) {
            out.resize(out.len() + PAIR_LANES - lane, [window, window]);
        }
        if out.len().is_multiple_of(PAIR_LANES) {
            window = o;
        }
        out.push([o, j]);
    }
    let lane = out.len() % PAIR_LANES;
    if lane != 0 {
        out.resize(out.len() + PAIR_LANES - lane, [window, window]);
    }
}

type Piece<'a> = (std::ops::Range<usize>, &'a mut [f64], &'a mut [f64]);

/// Splits the bead force buffers along the bead ranges of `groups` (contiguous, covering all cells).
fn split_by_groups<'a>(
    layout: RingLayout<'_>,
    groups: &[std::ops::Range<usize>],
    mut fx: &'a mut [f64],
    mut fy: &'a mut [f64],
) -> Vec<Piece<'a>> {
    let mut pieces = Vec::with_capacity(groups.len());
    for g in groups {
        let n = (layout.starts[g.end] - layout.starts[g.start]) as usize;
        let (hx, tx) = std::mem::take(&mut fx).split_at_mut(n);
        let (hy, ty) = std::mem::take(&mut fy).split_at_mut(n);
        pieces.push((g.clone(), hx, hy));
        fx = tx;
        fy = ty;
    }
    pieces
}
