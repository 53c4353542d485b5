//! The force pass's public entry points (ring forces, pair forces, all forces) and the arrays it
//! reads besides the list (cell groups), over plain slices.

use rayon::prelude::*;

use crate::kernels::blocks::{GroupBlocks, pair_forces_blocks};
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
/// The per-group bond terms ([`BondTerms`]) are per worker thread, so they stay in that core's
/// cache from group to group.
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
/// ([`cell_groups`]), the neighbour list with its ring blocks by group ([`GroupBlocks::sync`])
/// and the pair law.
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
    /// The list's ring blocks by group, derived from `list` and `groups`.
    pub blocks: &'a GroupBlocks,
    /// The pair law.
    pub law: &'a L,
}

thread_local! {
    pub(crate) static BOND_TERMS: std::cell::RefCell<BondTerms> = Default::default();
}

/// Checks that `blocks` were derived for `groups` groups.
pub(crate) fn assert_current_blocks(blocks: &GroupBlocks, groups: usize) {
    assert_eq!(blocks.groups(), groups, "ring blocks of other groups");
}

/// Every force of the step in one parallel pass over the cell groups: ring and motility forces
/// ([`ring_forces_range`]) written, then pair forces ([`pair_forces_blocks`], from `blocks`, which
/// must be derived from `list` and `groups`: [`GroupBlocks::sync`]) added, for the beads of each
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
        blocks,
        law,
    } = inputs;
    assert_current_blocks(blocks, groups.len());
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
            BOND_TERMS.with_borrow_mut(|bonds| {
                ring_forces_range((x, y), layout, constants, cells, bonds, fx, fy);
            });
            pair_forces_blocks(pos, blocks, g, law, base, (&mut *fx, &mut *fy));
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
/// beads, starting at `beads.start`), from every entry of `list` of those beads (each pair from
/// both sides) and the packed positions `pos` of beads and ghosts
/// ([`NeighbourList::pack_positions`]).
///
/// The per-bead reference the step's block kernel ([`pair_forces_blocks`]) is tested against, in
/// portable code: in blocks of list entries, the separations gathered and, without branching,
/// only those inside `rc_adh` kept, their coefficients computed in a branch-free loop, each kept
/// entry's force added to its bead in list order. The order of additions on a bead is fixed by
/// the list alone, so the result is the same for any chunking of the beads.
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
    let start = beads.start;
    pair_entries(pos, entries, law, start, block, (fx, fy));
}

/// Pair forces of all beads in parallel chunks by [`pair_forces_range`]; bit-identical to it over
/// all beads, whatever the chunking, because each bead's sum is formed by one thread in list
/// order. Allocates its buffers (the step uses [`all_forces`] with a kept [`ForceScratch`]).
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
