//! Force kernels: plain functions over slices, callable without a `World`.
//!
//! Every formula here is written out in `docs/model.md` section 2. Positions are unwrapped
//! (see [`crate::geometry`]); the only place the periodic box enters is the neighbour list's ghost
//! images, partners shifted by whole box sides, whose positions the pair kernel reads packed
//! after the beads' ([`crate::neighbour::NeighbourList::pack_positions`]).
//!
//! Each bead's force is summed by the thread that owns that bead's cell group, in a fixed order:
//! ring neighbours, then the pair forces of its group in [`GroupPairs`] order (the pairs with both
//! beads in the group, each computed once and added to both, then the entries whose partner is
//! outside the group). The groups depend only on the cells, never on the threads, so the result
//! is bit-identical for any number of threads.

use rayon::prelude::*;

use crate::neighbour::NeighbourList;

/// Per-cell mechanical constants used by the ring kernel, in code units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RingConstants {
    /// Bead-bead spring stiffness `K_s` (force / length).
    pub k_s: f64,
    /// Spring rest length `l0` (length).
    pub l0: f64,
    /// Internal pressure `P`; the force per bond normal is `P l0 / 2` per bead (force / length).
    pub pressure: f64,
    /// Magnitude `F_mot` of the motility force on every bead of the cell (zero in passive
    /// stages).
    pub motility: f64,
    /// Polarity angle `theta` of the cell: the motility force is `F_mot (cos theta, sin theta)`.
    /// The ring kernel takes the sine and cosine itself, once per cell, so that they are computed
    /// by the worker threads of the force pass rather than one after another before it.
    pub polarity: f64,
}

impl RingConstants {
    /// The motility force `F_mot (cos theta, sin theta)` on each of the cell's beads; zero
    /// without the sine and cosine when `F_mot` is zero (passive stages, where they took about
    /// 3% of a step).
    #[inline]
    #[must_use]
    pub fn motility_force(&self) -> (f64, f64) {
        if self.motility == 0.0 {
            return (0.0, 0.0);
        }
        let (s, c) = self.polarity.sin_cos();
        (self.motility * c, self.motility * s)
    }
}

/// The inter-cell pair law of Eq. 2 (`docs/model.md` 2.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairLaw {
    /// Repulsion stiffness `K_rep`.
    pub k_rep: f64,
    /// Repulsion cut-off `rc_rep` (length).
    pub rc_rep: f64,
    /// Adhesion stiffness `K_adh`.
    pub k_adh: f64,
    /// Adhesion cut-off `rc_adh` (length), `rc_adh > rc_rep`.
    pub rc_adh: f64,
}

impl PairLaw {
    /// Signed magnitude `f(r)` of the force on bead i along the unit vector `u` from i to j:
    /// negative pushes i away from j, positive pulls it towards j.
    #[inline(always)]
    #[must_use]
    pub fn magnitude(&self, r: f64) -> f64 {
        if r < self.rc_rep {
            -self.k_rep * (self.rc_rep - r)
        } else if r <= self.rc_adh {
            self.k_adh * (self.rc_adh - r)
        } else {
            0.0
        }
    }

    /// Force on bead i from bead j, where `(dx, dy) = r_j - r_i` (minimum image).
    #[inline(always)]
    #[must_use]
    pub fn force(&self, dx: f64, dy: f64) -> (f64, f64) {
        let r2 = dx * dx + dy * dy;
        if r2 > self.rc_adh * self.rc_adh || r2 == 0.0 {
            return (0.0, 0.0);
        }
        let r = r2.sqrt();
        let s = self.magnitude(r) / r;
        (s * dx, s * dy)
    }
}

/// The ring topology: cell `a` owns beads `starts[a] .. starts[a + 1]`, counter-clockwise.
#[derive(Clone, Copy, Debug)]
pub struct RingLayout<'a> {
    /// Prefix offsets, `len = cells + 1`, `starts[0] = 0`.
    pub starts: &'a [u32],
}

impl RingLayout<'_> {
    /// Number of cells.
    #[must_use]
    pub fn cells(&self) -> usize {
        self.starts.len() - 1
    }

    /// Bead index range of cell `a`.
    #[must_use]
    pub fn range(&self, a: usize) -> std::ops::Range<usize> {
        self.starts[a] as usize..self.starts[a + 1] as usize
    }
}

/// Per-bond terms of one ring, reused from cell to cell (see [`ring_forces_range`]).
#[derive(Clone, Debug, Default)]
pub struct BondTerms {
    tx: Vec<f64>,
    ty: Vec<f64>,
    nx: Vec<f64>,
    ny: Vec<f64>,
}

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
#[allow(clippy::too_many_arguments)]
pub fn ring_forces_range(
    x: &[f64],
    y: &[f64],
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

/// Where the ring kernel reads a ring's bead positions: separate `x` and `y` slices, or packed
/// `[x, y]` pairs (the fused pass, whose pair kernel then finds them in the cache). The same
/// values, so the same forces.
pub(crate) trait RingPositions: Copy {
    /// The beads `r` of these.
    fn slice(self, r: std::ops::Range<usize>) -> Self;
    /// The position of bead `i`.
    fn at(self, i: usize) -> (f64, f64);
}

impl RingPositions for (&[f64], &[f64]) {
    #[inline(always)]
    fn slice(self, r: std::ops::Range<usize>) -> Self {
        (&self.0[r.clone()], &self.1[r])
    }
    #[inline(always)]
    fn at(self, i: usize) -> (f64, f64) {
        (self.0[i], self.1[i])
    }
}

impl RingPositions for &[[f64; 2]] {
    #[inline(always)]
    fn slice(self, r: std::ops::Range<usize>) -> Self {
        &self[r]
    }
    #[inline(always)]
    fn at(self, i: usize) -> (f64, f64) {
        (self[i][0], self[i][1])
    }
}

/// [`ring_forces_range`] with `positions` (`(x, y)` slices or packed pairs) holding, like `fx`,
/// `fy`, exactly the beads of `cells`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn ring_forces_local<P: RingPositions>(
    positions: P,
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    cells: std::ops::Range<usize>,
    bonds: &mut BondTerms,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let base = layout.starts[cells.start] as usize;
    for a in cells {
        let c = constants[a];
        let range = layout.range(a);
        let m = range.len();
        let ring = positions.slice(range.start - base..range.end - base);
        let (fxs, fys) = (
            &mut fx[range.start - base..range.end - base],
            &mut fy[range.start - base..range.end - base],
        );
        for v in [&mut bonds.tx, &mut bonds.ty, &mut bonds.nx, &mut bonds.ny] {
            if v.len() < m {
                v.resize(m, 0.0);
            }
        }
        let (tx, ty) = (&mut bonds.tx[..m], &mut bonds.ty[..m]);
        let (nx, ny) = (&mut bonds.nx[..m], &mut bonds.ny[..m]);
        let half_p = 0.5 * c.pressure * c.l0;
        let (motility_x, motility_y) = c.motility_force();
        let bond = |xb: f64, yb: f64, xn: f64, yn: f64| -> [f64; 4] {
            let (dx, dy) = (xb - xn, yb - yn);
            let l = (dx * dx + dy * dy).sqrt();
            let inv = 1.0 / l;
            let s = c.k_s * (l - c.l0) * inv;
            [s * dx, s * dy, -half_p * dy * inv, half_p * dx * inv]
        };
        // Bonds 0 .. m-2 join bead b to b + 1; bond m-1 closes the ring (last -> first).
        let open = m - 1;
        {
            let (r0, r1) = (ring.slice(0..open), ring.slice(1..m));
            let (tx, ty, nx, ny) = (
                &mut tx[..open],
                &mut ty[..open],
                &mut nx[..open],
                &mut ny[..open],
            );
            for b in 0..open {
                let ((x0, y0), (x1, y1)) = (r0.at(b), r1.at(b));
                let t = bond(x0, y0, x1, y1);
                tx[b] = t[0];
                ty[b] = t[1];
                nx[b] = t[2];
                ny[b] = t[3];
            }
        }
        let ((xl, yl), (xf, yf)) = (ring.at(open), ring.at(0));
        let t = bond(xl, yl, xf, yf);
        (tx[open], ty[open], nx[open], ny[open]) = (t[0], t[1], t[2], t[3]);
        // Bead 0 takes the closing bond as its entering bond; bead b >= 1 takes bond b - 1.
        fxs[0] = tx[open] - tx[0] + nx[open] + nx[0] + motility_x;
        fys[0] = ty[open] - ty[0] + ny[open] + ny[0] + motility_y;
        let (f1x, f1y) = (&mut fxs[1..], &mut fys[1..]);
        let (tpx, tcx, tpy, tcy) = (&tx[..open], &tx[1..], &ty[..open], &ty[1..]);
        let (npx, ncx, npy, ncy) = (&nx[..open], &nx[1..], &ny[..open], &ny[1..]);
        for b in 0..open {
            f1x[b] = tpx[b] - tcx[b] + npx[b] + ncx[b] + motility_x;
            f1y[b] = tpy[b] - tcy[b] + npy[b] + ncy[b] + motility_y;
        }
    }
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
            ring_forces_range(x, y, layout, constants, cells, bonds, fx, fy)
        });
}

/// Entries handled per block by [`pair_forces_range`] (fits in L1 with its buffers).
pub(crate) const PAIR_BLOCK: usize = 512;
const _: () = assert!(PAIR_BLOCK.is_power_of_two());
/// Lanes of the vector pair kernel (eight f64 in an AVX-512 register).
pub(crate) const PAIR_LANES: usize = 8;
const _: () = assert!(PAIR_BLOCK.is_multiple_of(PAIR_LANES));
/// Slack at the end of each [`PairBlock`] array: a vector compaction stores whole vectors of
/// eight lanes, of which only the kept ones count.
const PAIR_SLACK: usize = 8;

/// The compacted entries of one block of the pair kernel: of the entries inside `rc_adh`, the
/// separations, force coefficients and the entries `[owner, partner]` themselves (one 64-bit
/// word each, which the vector gather compresses in one instruction where separate owner and
/// partner arrays took two compressions and two narrowings; in one process, 200-step blocks
/// alternated between the two, 1.02 to 1.08 faster, paper tissue, one and two threads).
/// Computing the separations again in the scatter instead of keeping them, from the positions
/// just gathered, was 18 to 25% slower: the scatter's additions then wait on those loads. The
/// squared distances, though, are computed again from the kept separations (the same
/// operations, so the same bits) rather than kept: the AVX2 gather-and-keep step, bound on Zen 1
/// by its loads, stores and permutations, then does one permutation and one store fewer per
/// four entries (alternated 200-step blocks in one process, paper tissue: 1.012 to 1.043 on one
/// thread, 1.037 to 1.052 on two).
#[derive(Clone, Debug)]
pub struct PairBlock {
    pub(crate) dx: Box<[f64; PAIR_BLOCK + PAIR_SLACK]>,
    pub(crate) dy: Box<[f64; PAIR_BLOCK + PAIR_SLACK]>,
    s: Box<[f64; PAIR_BLOCK + PAIR_SLACK]>,
    pub(crate) kept: Box<[[u32; 2]; PAIR_BLOCK + PAIR_SLACK]>,
}

impl Default for PairBlock {
    fn default() -> Self {
        Self {
            dx: Box::new([0.0; PAIR_BLOCK + PAIR_SLACK]),
            dy: Box::new([0.0; PAIR_BLOCK + PAIR_SLACK]),
            s: Box::new([0.0; PAIR_BLOCK + PAIR_SLACK]),
            kept: Box::new([[0; 2]; PAIR_BLOCK + PAIR_SLACK]),
        }
    }
}

/// Buffers of the force pass, kept between steps so that the step loop does not allocate: the
/// positions of beads and ghosts packed as `[x, y]` (one load per point in the pair gather).
/// The per-group buffers ([`PairBlock`], [`BondTerms`]) are per worker thread, so they stay in
/// that core's cache from group to group.
#[derive(Clone, Debug, Default)]
pub struct ForceScratch {
    /// Packed positions of beads and ghosts: after a [`forces_and_euler`], the positions it
    /// moved the beads to, with their ghost images (which it writes too unless the list was
    /// rebuilt since); otherwise packed again from the beads by the next force pass.
    pub pos: Vec<[f64; 2]>,
    /// The beads' packed positions after the moves of [`forces_and_euler`], written by the
    /// worker that moved them (so the next pass need not pack them again); swapped with `pos`.
    next: Vec<[f64; 2]>,
    /// Whether the beads' part of `pos` holds the positions the last [`forces_and_euler`] moved
    /// the beads to.
    pub packed: bool,
    /// The list build whose ghosts the last [`forces_and_euler`] wrote into `pos` with the moves
    /// (valid only with `packed`).
    ghosts_of_build: Option<u64>,
}

thread_local! {
    static GROUP_BUFFERS: std::cell::RefCell<(PairBlock, BondTerms)> = Default::default();
}

/// Every force of the step in one parallel pass over the cell groups: ring and motility forces
/// ([`ring_forces_range`]) written, then pair forces ([`pair_forces_group`], from `pairs`, which
/// must be derived from `list` and `groups`: [`GroupPairs::sync`]) added, for the beads of each
/// group. Returns the total force on all beads, summed per group (four interleaved
/// partial sums) and then over groups in order, so it is the same for any number of threads. One
/// parallel region per call instead of one per kernel: waking the worker threads costs more than a
/// small kernel does.
#[allow(clippy::too_many_arguments)]
pub fn all_forces(
    x: &[f64],
    y: &[f64],
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    groups: &[std::ops::Range<usize>],
    list: &NeighbourList,
    pairs: &GroupPairs,
    law: &PairLaw,
    scratch: &mut ForceScratch,
    fx: &mut [f64],
    fy: &mut [f64],
) -> (f64, f64) {
    assert_eq!(pairs.groups(), groups.len(), "group pairs of other groups");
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
                ring_forces_range(x, y, layout, constants, cells, bonds, fx, fy);
                pair_forces_group(pos, pairs, g, law, base, block, fx, fy);
            });
            (sum4(fx), sum4(fy))
        })
        .collect();
    partial
        .iter()
        .fold((0.0, 0.0), |acc, p| (acc.0 + p.0, acc.1 + p.1))
}

/// The Euler half of [`forces_and_euler`]: `r += scale (F - <F>)`, `scale = dt / drag`.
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

/// What one step of [`forces_and_euler`] (or of the separate force pass and Euler step) measured.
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
    pub(crate) fn from_parts(
        net: (f64, f64),
        parts: impl IntoIterator<Item = (f64, f64, f64)>,
    ) -> Self {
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
pub(crate) fn freeze_near_walls(
    (x, y): (&[f64], &[f64]),
    (fx, fy): (&mut [f64], &mut [f64]),
    side: f64,
    rc: f64,
) {
    for (i, (x, y)) in x.iter().zip(y).enumerate() {
        if crate::tissue::wall_distance(*x, *y, side) < rc {
            fx[i] = 0.0;
            fy[i] = 0.0;
        }
    }
}

/// Workers whose phase times [`PassPhases`] keeps (the others run untimed).
pub const PHASE_WORKERS: usize = 16;

/// Wall time of the phases of [`forces_and_euler`], per worker, summed over the passes run while
/// enabled (`tissue-ecs bench --phases`): computing forces, waiting for the other workers' last
/// groups (the centre-of-mass frame needs every force before any move), and moving. Off by
/// default; when on, each worker reads the clock four times per pass.
#[derive(Debug)]
pub struct PassPhases {
    on: std::sync::atomic::AtomicBool,
    passes: std::sync::atomic::AtomicU64,
    ns: [[std::sync::atomic::AtomicU64; 3]; PHASE_WORKERS],
}

/// The phase timers of the fused pass.
pub static PASS_PHASES: PassPhases = PassPhases {
    on: std::sync::atomic::AtomicBool::new(false),
    passes: std::sync::atomic::AtomicU64::new(0),
    ns: [const { [const { std::sync::atomic::AtomicU64::new(0) }; 3] }; PHASE_WORKERS],
};

impl PassPhases {
    /// Starts (`true`) or stops timing the passes.
    pub fn enable(&self, on: bool) {
        self.on.store(on, std::sync::atomic::Ordering::Relaxed);
    }

    /// Clears the sums.
    pub fn reset(&self) {
        use std::sync::atomic::Ordering::Relaxed;
        self.passes.store(0, Relaxed);
        self.ns.iter().flatten().for_each(|t| t.store(0, Relaxed));
    }

    /// The passes timed, and per worker (up to `workers`) the mean microseconds per pass spent
    /// computing forces, waiting and moving.
    #[must_use]
    pub fn per_pass(&self, workers: usize) -> (u64, Vec<[f64; 3]>) {
        use std::sync::atomic::Ordering::Relaxed;
        let passes = self.passes.load(Relaxed);
        let mean =
            |t: &std::sync::atomic::AtomicU64| t.load(Relaxed) as f64 / 1e3 / passes.max(1) as f64;
        let times = self.ns[..workers.min(PHASE_WORKERS)]
            .iter()
            .map(|w| [mean(&w[0]), mean(&w[1]), mean(&w[2])])
            .collect();
        (passes, times)
    }

    fn add(&self, worker: usize, phases: [std::time::Duration; 3]) {
        if let Some(w) = self.ns.get(worker) {
            for (t, d) in w.iter().zip(phases) {
                t.fetch_add(d.as_nanos() as u64, std::sync::atomic::Ordering::Relaxed);
            }
        }
    }
}

/// One group of cells in [`forces_and_euler`]: its cells, the positions and forces of exactly
/// their beads, and what its Euler step measured.
struct GroupPiece<'a> {
    cells: std::ops::Range<usize>,
    x: &'a mut [f64],
    y: &'a mut [f64],
    fx: &'a mut [f64],
    fy: &'a mut [f64],
    /// The group's part of [`ForceScratch::next`].
    next: &'a mut [[f64; 2]],
    /// The ghost images of the group's beads, in [`ForceScratch::next`] after the beads, and
    /// the indices of those ghosts in the list.
    ghosts: (&'a mut [[f64; 2]], std::ops::Range<usize>),
    stats: (f64, f64, f64),
}

/// Forces and the Euler step in one parallel region: every force of [`all_forces`], then, once
/// all groups have their forces (the centre-of-mass frame needs their sum), the Euler step of
/// every group, moving `x`, `y`. The same operations in the same order as [`all_forces`]
/// followed by the Euler step over bead chunks, so the same bits; what it saves is a second
/// hand-over of work to the threads per step and a second pass over the bead arrays (a group's
/// forces and positions are still in the cache of the core that computed them).
///
/// Each worker owns a contiguous share of the groups (neighbours in space), takes them from the
/// front and then other shares' groups from the back (any number of workers, one included,
/// computes the same thing); a worker that runs out of force work waits for the groups still
/// being computed (always by a running worker), then moves first the groups it computed itself.
/// The force on a bead near a rigid wall is zeroed before its step (`freeze_near_walls`, as
/// `freeze_wall_beads` does in the separate systems).
#[allow(clippy::too_many_arguments)]
pub fn forces_and_euler(
    x: &mut [f64],
    y: &mut [f64],
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    groups: &[std::ops::Range<usize>],
    list: &NeighbourList,
    pairs: &GroupPairs,
    law: &PairLaw,
    scratch: &mut ForceScratch,
    fx: &mut [f64],
    fy: &mut [f64],
    reference: (&[f32], &[f32]),
    euler: EulerParams,
    packed: bool,
) -> StepStats {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
    assert_eq!(pairs.groups(), groups.len(), "group pairs of other groups");
    let n = x.len();
    let ghosts = list.ghost_source.len();
    if !packed || scratch.pos.len() < n {
        list.pack_positions(x, y, &mut scratch.pos);
    } else if scratch.ghosts_of_build != Some(list.builds) || scratch.pos.len() != n + ghosts {
        // The first pass after a list build: the moves of the last pass wrote the old ghosts.
        list.pack_ghosts(x, y, &mut scratch.pos);
    }
    scratch.next.resize(n + ghosts, [0.0; 2]);
    let pos = &scratch.pos;
    let mut pieces = Vec::with_capacity(groups.len());
    {
        let (mut x, mut y, mut fx, mut fy) = (x, y, &mut *fx, &mut *fy);
        let (mut next, mut next_ghosts) = scratch.next.split_at_mut(n);
        for g in groups {
            let beads = layout.starts[g.start] as usize..layout.starts[g.end] as usize;
            let m = beads.len();
            let (hx, tx) = std::mem::take(&mut x).split_at_mut(m);
            let (hy, ty) = std::mem::take(&mut y).split_at_mut(m);
            let (hfx, tfx) = std::mem::take(&mut fx).split_at_mut(m);
            let (hfy, tfy) = std::mem::take(&mut fy).split_at_mut(m);
            let (hn, tn) = std::mem::take(&mut next).split_at_mut(m);
            // Ghosts are numbered by source bead, so the groups' ghosts are consecutive runs.
            let own_ghosts = list.ghosts_of(beads);
            let (hg, tg) = std::mem::take(&mut next_ghosts).split_at_mut(own_ghosts.len());
            pieces.push(Mutex::new(GroupPiece {
                cells: g.clone(),
                x: hx,
                y: hy,
                fx: hfx,
                fy: hfy,
                next: hn,
                ghosts: (hg, own_ghosts),
                stats: (0.0, 0.0, 0.0),
            }));
            (x, y, fx, fy, next, next_ghosts) = (tx, ty, tfx, tfy, tn, tg);
        }
        assert!(next_ghosts.is_empty(), "ghosts of beads outside the groups");
    }
    let count = pieces.len();
    let nets: Vec<[AtomicU64; 2]> = (0..count).map(|_| Default::default()).collect();
    let computed_by: Vec<AtomicUsize> = (0..count).map(|_| AtomicUsize::new(0)).collect();
    let moved: Vec<AtomicBool> = (0..count).map(|_| AtomicBool::new(false)).collect();
    let workers = rayon::current_num_threads().clamp(1, count.max(1));
    // Worker k owns the groups [k count / workers, (k + 1) count / workers) (neighbours in space,
    // so the partners its pair gathers read are mostly its own beads), takes them from the front
    // and, when they are gone, takes other workers' groups from the back.
    let ranges: Vec<AtomicU64> = (0..workers)
        .map(|k| AtomicU64::new(pack_range(k * count / workers, (k + 1) * count / workers)))
        .collect();
    let done = AtomicUsize::new(0);
    let net_in_order = || {
        nets.iter().fold((0.0, 0.0), |acc, v| {
            let p = (
                f64::from_bits(v[0].load(Ordering::Relaxed)),
                f64::from_bits(v[1].load(Ordering::Relaxed)),
            );
            (acc.0 + p.0, acc.1 + p.1)
        })
    };
    let stream = n / workers >= stream_beads_per_worker();
    let partners_first = n < PARTNER_PREFETCH_BEADS;
    let timed = PASS_PHASES.on.load(Ordering::Relaxed);
    let work = |worker: usize| {
        let clock = || timed.then(std::time::Instant::now);
        let started = clock();
        let victims = (0..workers).map(|v| (worker + v) % workers);
        for (v, range) in victims.map(|v| (v, &ranges[v])) {
            while let Some(g) = claim(range, v == worker) {
                // Counts the group as done even if its computation panics, so the other workers
                // do not wait for it forever and the scope can hand on the panic.
                let _done = CountOnDrop(&done);
                let mut guard = pieces[g].lock().expect("a force group panicked");
                let p = &mut *guard;
                let base = layout.starts[p.cells.start] as usize;
                let ahead = if partners_first {
                    Lookahead::Partners(pairs.partner_lines(g))
                } else {
                    Lookahead::NextGroup(groups.get(g + 1).map_or(0..0, |h| {
                        layout.starts[h.start] as usize..layout.starts[h.end] as usize
                    }))
                };
                // With other workers, the group's ghost images, written after its move, are
                // claimed now, and its next positions batch by batch in the ring kernel. (One
                // worker shares the lines with nobody, and moves a group only after every other
                // group's forces, by when a large tissue has evicted the claimed lines.)
                let (claim, ghosts): (&[[f64; 2]], &[[f64; 2]]) = if workers > 1 {
                    (p.next, p.ghosts.0)
                } else {
                    (&[], &[])
                };
                crate::simd::prefetch_for_write(ghosts);
                GROUP_BUFFERS.with_borrow_mut(|(block, bonds)| {
                    ring_forces_prefetching(
                        layout,
                        constants,
                        p.cells.clone(),
                        bonds,
                        (p.fx, p.fy),
                        (pos, ahead),
                        claim,
                    );
                    pair_forces_group(pos, pairs, g, law, base, block, p.fx, p.fy);
                });
                nets[g][0].store(sum4(p.fx).to_bits(), Ordering::Relaxed);
                nets[g][1].store(sum4(p.fy).to_bits(), Ordering::Relaxed);
                computed_by[g].store(worker + 1, Ordering::Relaxed);
                // Unlocked before `_done` publishes the group's forces and sums.
                drop(guard);
            }
        }
        // The remaining groups are being computed by running workers.
        let computed = clock();
        crate::par::wait_while(|| done.load(Ordering::Acquire) < count);
        let waited = clock();
        let mean = if euler.centre_of_mass {
            let net = net_in_order();
            (net.0 / n as f64, net.1 / n as f64)
        } else {
            (0.0, 0.0)
        };
        for own_first in [true, false] {
            for g in 0..count {
                if own_first && computed_by[g].load(Ordering::Relaxed) != worker + 1 {
                    continue;
                }
                if moved[g].swap(true, Ordering::Relaxed) {
                    continue;
                }
                let mut guard = pieces[g].lock().expect("a force group panicked");
                let p = &mut *guard;
                let beads =
                    layout.starts[p.cells.start] as usize..layout.starts[p.cells.end] as usize;
                let base = beads.start;
                if let Some((side, rc)) = euler.walls {
                    freeze_near_walls((p.x, p.y), (p.fx, p.fy), side, rc);
                }
                p.stats = crate::simd::euler_chunk_packed(
                    p.x,
                    p.y,
                    (p.fx, p.fy),
                    (&reference.0[beads.clone()], &reference.1[beads]),
                    euler.scale,
                    mean,
                    p.next,
                    stream,
                );
                // The ghosts of the group's beads at the new positions.
                let (images, of) = (&mut *p.ghosts.0, p.ghosts.1.clone());
                list.fill_ghosts(of, p.x, p.y, base, images);
            }
        }
        if let (Some(a), Some(b), Some(c)) = (started, computed, waited) {
            PASS_PHASES.add(worker, [b - a, c - b, c.elapsed()]);
        }
    };
    crate::par::fork(workers, &work);
    if timed {
        PASS_PHASES.passes.fetch_add(1, Ordering::Relaxed);
    }
    let stats = StepStats::from_parts(
        net_in_order(),
        pieces
            .into_iter()
            .map(|p| p.into_inner().expect("a force group panicked").stats),
    );
    std::mem::swap(&mut scratch.pos, &mut scratch.next);
    scratch.packed = true;
    scratch.ghosts_of_build = Some(list.builds);
    stats
}

/// Beads per worker from which [`forces_and_euler`]'s moves store the next packed positions
/// past the cache (streaming stores, `simd::euler_chunk_packed`, at the AVX-512 and AVX2 levels):
/// a tissue that large is read back from memory in the next pass anyway, and the ordinary stores
/// would first read every line they write (16 of the step's ~180 bytes per bead). The default,
/// `usize::MAX`, picks by the vector level ([`stream_beads_per_worker`]); another value
/// overrides it (tests set 0). The same bits either way.
pub static STREAM_BEADS_PER_WORKER: std::sync::atomic::AtomicUsize =
    std::sync::atomic::AtomicUsize::new(usize::MAX);

/// The threshold in force: [`STREAM_BEADS_PER_WORKER`] if set, else by the vector level.
/// - AVX-512: 2^19. On the Sapphire Rapids-class machine of 2026-12-15 (L2 2 MiB per core,
///   about 32 MiB of L3 in effect: a read-and-write loop falls from 25 to 12 GB/s between 32 and
///   64 MiB), alternated 200-step blocks with and without gave 1.047, 1.053 and 1.068 at 16,384
///   cells on one thread (819,200 beads), but 0.988 on two (409,600 per worker), 0.982 at 4,096
///   cells and 0.931 at 256 on one.
/// - Otherwise 2^18. On the AMD EPYC (Zen 1, 512 KiB of L2 per core, 8 MiB of L3) of 2026-12-17,
///   AVX2: 1.019 at 16,384 cells on one thread and 1.026 on two (409,600 per worker); 1.007 at
///   4,096 cells on one (204,800 beads, which then do not stream) and 1.020 and 1.041 at 4,096
///   on two in the biased block order of the time (`tissue-ecs bench --compare-*` before
///   e4fe37a), so within noise there.
#[must_use]
pub fn stream_beads_per_worker() -> usize {
    match STREAM_BEADS_PER_WORKER.load(std::sync::atomic::Ordering::Relaxed) {
        usize::MAX if crate::simd::level() == crate::simd::Level::Avx512 => 1 << 19,
        usize::MAX => 1 << 18,
        set => set,
    }
}

/// Tissues of fewer beads than this prefetch, before a group's ring kernel, the packed positions
/// of all its one-sided entries' partners ([`GroupPairs::partner_lines`]); larger ones a share of
/// the next group's positions with each batch. Alternated 200-step blocks in one
/// process, partners against next group: 1.060 and 1.062 at 64 cells on two threads, 1.009 and
/// 1.032 at 256, 1.035 at 1,024 and 1.017 at 4,096 on two, 1.061 at 4,096 on one, 0.993 at 64
/// on one; but 0.973 at 16,384 cells on one thread and 0.991 on two, where a group's partners
/// (about 2,000 lines) do not stay in the first-level cache until they are used and the tissue
/// streams from memory.
pub const PARTNER_PREFETCH_BEADS: usize = 1 << 18;

/// Which packed positions [`ring_forces_prefetching`] fetches besides the next batch's beads.
enum Lookahead<'a> {
    /// One partner per line of the group's one-sided entries ([`GroupPairs::partner_lines`]),
    /// all before the first batch: at 64 cells on two threads, most lie in the other worker's
    /// groups, whose last moves wrote them, so each is a transfer from the other core.
    Partners(&'a [u32]),
    /// The beads of the next group, where most partners of the group's one-sided entries lie,
    /// a share with each batch.
    NextGroup(std::ops::Range<usize>),
}

/// The ring kernel of a group in the fused pass ([`crate::simd::ring_forces_local`]), reading
/// the packed positions (`pos`), run in batches of [`RING_BATCH`] cells, which meanwhile asks the
/// processor to fetch the packed positions the ring kernel and then the group's pair kernel will
/// read next: those of the next batch's beads, and those `ahead` ([`Lookahead`]). A tissue
/// larger than the caches otherwise has the pair kernel wait for each gathered line (at 16,384
/// cells, with the cells numbered in strips, 31% of the gather step's samples sat on the
/// instruction that uses the gathered positions, against 12% at the paper size). The same
/// forces, bit for bit (the ring kernel works cell by cell).
///
/// In one process, 200-step blocks alternated with and without the prefetches: 1.075 on one
/// thread and 1.032 on two at 16,384 cells, 1.019 on one at 256, for those of the next batch;
/// with those of the next group as well, 1.018, 1.052 and 1.024 more.
///
/// Reading the packed positions rather than the beads' `x`, `y` (the same values, so the same
/// bits) leaves the force phase one copy of the positions to fetch instead of two. In one
/// process, 200-step blocks alternated against the `x`, `y` version on the AMD EPYC of
/// 2026-12-17: 1.076 at 16,384 cells on two threads, 1.039 at 4,096 on two and 1.024 on one;
/// 0.985 to 1.002 at the paper size (six runs on one and two threads, within noise).
///
/// Each batch also claims for writing the lines of `claim` (the group's packed positions of the
/// next pass, which its move writes; empty with one worker) with
/// [`crate::simd::prefetch_for_write`]: the last pass's pair kernels read those lines, on both
/// cores, so without the claim every line the move writes waits for the other core to give up
/// its copy. With two threads, alternated in one process: the move of a 64-cell tissue from 10.0
/// and 6.6 us per pass (the two workers) to 3.3 and 3.4, the whole step 1.16 to 1.23 times as
/// fast (three runs); the paper tissue 1.04, 16,384 cells 1.05 (single runs); one thread within
/// noise (1.01 at 64 cells, 0.97 at 256). Claiming a whole group's lines at once, before its
/// forces, did as well for 64 cells but slowed groups of 6400 beads (1,024 cells) by up to 8%.
#[allow(clippy::too_many_arguments)]
fn ring_forces_prefetching(
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    cells: std::ops::Range<usize>,
    bonds: &mut BondTerms,
    (fx, fy): (&mut [f64], &mut [f64]),
    (pos, ahead): (&[[f64; 2]], Lookahead<'_>),
    claim: &[[f64; 2]],
) {
    let bead = |a: usize| layout.starts[a.min(cells.end)] as usize;
    let base = bead(cells.start);
    let batches = cells.len().div_ceil(RING_BATCH).max(1);
    let ahead = match ahead {
        Lookahead::Partners(partners) => {
            for &j in partners {
                crate::simd::prefetch(&pos[j as usize..=j as usize]);
            }
            0..0
        }
        Lookahead::NextGroup(beads) => beads,
    };
    let share = ahead.len().div_ceil(batches);
    crate::simd::prefetch(&pos[base..bead(cells.start + RING_BATCH)]);
    for (k, a) in cells.clone().step_by(RING_BATCH).enumerate() {
        let b = (a + RING_BATCH).min(cells.end);
        crate::simd::prefetch(&pos[bead(b)..bead(b + RING_BATCH)]);
        let lo = (ahead.start + k * share).min(ahead.end);
        crate::simd::prefetch(&pos[lo..(lo + share).min(ahead.end)]);
        let r = bead(a) - base..bead(b) - base;
        if !claim.is_empty() {
            crate::simd::prefetch_for_write(&claim[r.clone()]);
        }
        crate::simd::ring_forces_local(
            &pos[bead(a)..bead(b)],
            layout,
            constants,
            a..b,
            bonds,
            &mut fx[r.clone()],
            &mut fy[r],
        );
    }
}

/// Cells per batch of [`ring_forces_prefetching`] (400 beads of 50: the prefetches of one batch
/// arrive while the ring kernel computes the previous one).
const RING_BATCH: usize = 8;

/// Euler update of one chunk with its statistics, four lanes at a time so the compiler keeps
/// the running maxima in vector registers; with `PACK`, the new positions also go into
/// `packed` as `[x, y]` (which then holds exactly the chunk's beads). The drift is measured from
/// the list's rounded references ([`NeighbourList::ref32_x`]).
#[inline(always)]
pub(crate) fn euler_chunk<const PACK: bool>(
    x: &mut [f64],
    y: &mut [f64],
    f: (&[f64], &[f64]),
    reference: (&[f32], &[f32]),
    scale: f64,
    mean: (f64, f64),
    packed: &mut [[f64; 2]],
) -> (f64, f64, f64) {
    let n = x.len();
    if PACK {
        assert_eq!(packed.len(), n);
    }
    // Equal lengths, so the chunked loop below carries no bounds checks and vectorises.
    let (fx, fy) = (&f.0[..n], &f.1[..n]);
    let (rx, ry) = (&reference.0[..n], &reference.1[..n]);
    let (mut big, mut drift, mut sum) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4]);
    let mut lane = |l: usize, i: usize, x: &mut f64, y: &mut f64, f: (f64, f64), r: (f32, f32)| {
        let dx = scale * (f.0 - mean.0);
        let dy = scale * (f.1 - mean.1);
        *x += dx;
        *y += dy;
        if PACK {
            packed[i] = [*x, *y];
        }
        let d2 = dx * dx + dy * dy;
        big[l] = if d2 > big[l] { d2 } else { big[l] };
        let (ux, uy) = (*x - f64::from(r.0), *y - f64::from(r.1));
        let u2 = ux * ux + uy * uy;
        drift[l] = if u2 > drift[l] { u2 } else { drift[l] };
        sum[l] += *x + *y;
    };
    let lanes = n / 4 * 4;
    let (xh, xt) = x.split_at_mut(lanes);
    let (yh, yt) = y.split_at_mut(lanes);
    for (k, (((((xc, yc), fxc), fyc), rxc), ryc)) in xh
        .chunks_exact_mut(4)
        .zip(yh.chunks_exact_mut(4))
        .zip(fx.chunks_exact(4))
        .zip(fy.chunks_exact(4))
        .zip(rx.chunks_exact(4))
        .zip(ry.chunks_exact(4))
        .enumerate()
    {
        for l in 0..4 {
            lane(
                l,
                4 * k + l,
                &mut xc[l],
                &mut yc[l],
                (fxc[l], fyc[l]),
                (rxc[l], ryc[l]),
            );
        }
    }
    for (k, (x, y)) in xt.iter_mut().zip(yt.iter_mut()).enumerate() {
        let i = lanes + k;
        lane(0, i, x, y, (fx[i], fy[i]), (rx[i], ry[i]));
    }
    let max4 = |v: [f64; 4]| v.iter().fold(0.0f64, |m, &a| if a > m { a } else { m });
    // A NaN step or drift is caught by the sum, which NaN and infinity make non-finite.
    (max4(big), max4(drift), sum.iter().sum())
}

/// Adds one to a counter when dropped (with release ordering: what the dropping thread wrote
/// before is visible to whoever sees the new count).
struct CountOnDrop<'a>(&'a std::sync::atomic::AtomicUsize);

impl Drop for CountOnDrop<'_> {
    fn drop(&mut self) {
        self.0.fetch_add(1, std::sync::atomic::Ordering::Release);
    }
}

/// A range `[lo, hi)` of group indices in one atomic word.
fn pack_range(lo: usize, hi: usize) -> u64 {
    ((lo as u64) << 32) | hi as u64
}

/// Takes one group from `range`: the first if `front` (the owner), else the last (a thief).
fn claim(range: &std::sync::atomic::AtomicU64, front: bool) -> Option<usize> {
    use std::sync::atomic::Ordering;
    let mut cur = range.load(Ordering::Relaxed);
    loop {
        let (lo, hi) = ((cur >> 32) as usize, (cur & 0xffff_ffff) as usize);
        if lo >= hi {
            return None;
        }
        let (next, g) = if front {
            (pack_range(lo + 1, hi), lo)
        } else {
            (pack_range(lo, hi - 1), hi - 1)
        };
        match range.compare_exchange_weak(cur, next, Ordering::Relaxed, Ordering::Relaxed) {
            Ok(_) => return Some(g),
            Err(seen) => cur = seen,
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
pub fn pair_forces_range(
    pos: &[[f64; 2]],
    list: &NeighbourList,
    law: &PairLaw,
    beads: std::ops::Range<usize>,
    block: &mut PairBlock,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let entries = list.entries_of(beads.clone());
    crate::simd::pair_entries::<false>(pos, entries, law, beads.start, block, fx, fy);
}

/// [`pair_forces_range`] in portable scalar code, whatever the processor.
pub fn pair_forces_range_scalar(
    pos: &[[f64; 2]],
    list: &NeighbourList,
    law: &PairLaw,
    beads: std::ops::Range<usize>,
    block: &mut PairBlock,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let entries = list.entries_of(beads.clone());
    pair_blocks::<false>(
        pos,
        entries,
        law,
        beads.start,
        block,
        fx,
        fy,
        compact_scalar,
    );
}

/// The pair forces of cell group `g` of `pairs` (whose beads `fx`, `fy` hold exactly, the first
/// being bead `base`): its mutual pairs, each added to both beads (`+f` to the owner, `-f` to
/// the partner, in list order), then its one-sided entries, added to their owners. Like
/// [`pair_forces_range`], vector code where the processor has AVX-512, with the same bits as
/// [`pair_forces_group_scalar`].
#[allow(clippy::too_many_arguments)]
pub fn pair_forces_group(
    pos: &[[f64; 2]],
    pairs: &GroupPairs,
    g: usize,
    law: &PairLaw,
    base: usize,
    block: &mut PairBlock,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let (mutual, one_sided) = pairs.of_group(g);
    crate::simd::pair_entries::<true>(pos, mutual, law, base, block, fx, fy);
    crate::simd::pair_entries::<false>(pos, one_sided, law, base, block, fx, fy);
}

/// [`pair_forces_group`] in portable scalar code, whatever the processor.
#[allow(clippy::too_many_arguments)]
pub fn pair_forces_group_scalar(
    pos: &[[f64; 2]],
    pairs: &GroupPairs,
    g: usize,
    law: &PairLaw,
    base: usize,
    block: &mut PairBlock,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let (mutual, one_sided) = pairs.of_group(g);
    pair_blocks::<true>(pos, mutual, law, base, block, fx, fy, compact_scalar);
    pair_blocks::<false>(pos, one_sided, law, base, block, fx, fy, compact_scalar);
}

/// The block loop of the pair kernels over `entries` (`[owner, partner]`, bead `base` first in
/// `fx`, `fy`), with the gather-and-keep step `compact`, which writes the kept entries (those
/// with squared separation below `rc2`, in order) to the front of the block's arrays and returns
/// how many it kept. With `MUTUAL` the force is also subtracted from the partner, which must then
/// be one of `fx`'s beads.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn pair_blocks<const MUTUAL: bool>(
    pos: &[[f64; 2]],
    entries: &[[u32; 2]],
    law: &PairLaw,
    base: usize,
    block: &mut PairBlock,
    fx: &mut [f64],
    fy: &mut [f64],
    mut compact: impl FnMut(&[[f64; 2]], &[[u32; 2]], f64, &mut PairBlock) -> usize,
) {
    let rc2 = law.rc_adh * law.rc_adh;
    for chunk in entries.chunks(PAIR_BLOCK) {
        let m = compact(pos, chunk, rc2, block);
        let PairBlock { dx, dy, s, kept } = block;
        pair_coefficients(&dx[..m], &dy[..m], law, &mut s[..m]);
        let (s, dx, dy, kept) = (&s[..m], &dx[..m], &dy[..m], &kept[..m]);
        for k in 0..m {
            let (c, [o, j]) = (s[k], kept[k]);
            let (gx, gy) = (c * dx[k], c * dy[k]);
            let o = o as usize - base;
            fx[o] += gx;
            fy[o] += gy;
            if MUTUAL {
                let j = j as usize - base;
                fx[j] -= gx;
                fy[j] -= gy;
            }
        }
    }
}

/// The scalar gather-and-keep step of [`pair_blocks`]: every entry's separation is stored, and
/// the slot advances only for the kept ones (no branch).
pub(crate) fn compact_scalar(
    pos: &[[f64; 2]],
    pairs: &[[u32; 2]],
    rc2: f64,
    block: &mut PairBlock,
) -> usize {
    compact_scalar_from(pos, pairs, rc2, block, 0)
}

/// [`compact_scalar`] with the block's first `m` slots already taken: the kept entries of
/// `pairs` go to slots `m ..`, and the new count is returned (the vector steps finish their
/// blocks' last entries with it). Requires `m + pairs.len() <= PAIR_BLOCK`.
#[inline(always)]
pub(crate) fn compact_scalar_from(
    pos: &[[f64; 2]],
    pairs: &[[u32; 2]],
    rc2: f64,
    block: &mut PairBlock,
    mut m: usize,
) -> usize {
    debug_assert!(m + pairs.len() <= PAIR_BLOCK);
    for &[o, j] in pairs {
        let (pj, po) = (pos[j as usize], pos[o as usize]);
        let dx = pj[0] - po[0];
        let dy = pj[1] - po[1];
        let q = dx * dx + dy * dy;
        // m < PAIR_BLOCK always; the mask (a power of two) lets the compiler drop the checks.
        let slot = m & (PAIR_BLOCK - 1);
        block.dx[slot] = dx;
        block.dy[slot] = dy;
        block.kept[slot] = [o, j];
        // Coincident beads (and padding, a bead with itself) have no force: not kept.
        m += usize::from((q < rc2) & (q > 0.0));
    }
    m
}

/// `s = f(r) / r` for separations `d = (dx, dy)` with `0 <= |d|^2 < rc_adh^2`, so that the force
/// on bead i is `s d`; the same operations as [`PairLaw::force`], without branches (coincident
/// beads, `d = 0`, get `s = 0` as there).
#[inline(always)]
fn pair_coefficients(dx: &[f64], dy: &[f64], law: &PairLaw, s: &mut [f64]) {
    let (k_rep, rc_rep, k_adh, rc_adh) = (law.k_rep, law.rc_rep, law.k_adh, law.rc_adh);
    for ((s, &x), &y) in s.iter_mut().zip(dx).zip(dy) {
        // The gather-and-keep step's square, by the same operations.
        let q = x * x + y * y;
        let r = q.sqrt();
        let rep = -k_rep * (rc_rep - r);
        let adh = k_adh * (rc_adh - r);
        let mag = if r < rc_rep { rep } else { adh };
        let c = mag / r;
        *s = if q > 0.0 { c } else { 0.0 };
    }
}

/// Pair forces of all beads in parallel chunks; bit-identical to [`pair_forces_range`] over all
/// beads, whatever the chunking, because each bead's sum is formed by one thread in list order.
/// Allocates its buffers (the step loop uses [`all_forces`] with a kept [`ForceScratch`]).
pub fn pair_forces(
    x: &[f64],
    y: &[f64],
    list: &NeighbourList,
    law: &PairLaw,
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
pub fn pair_forces_brute_force(
    x: &[f64],
    y: &[f64],
    cell_of: &[u32],
    law: &PairLaw,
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
/// Computing each mutual pair once saves the gather and the force of its mirror entry: at the
/// paper size, groups of 1/8 of the tissue hold 78% of the entries as mutual pairs.
///
/// Each part is padded (`[w, w]`, a bead with itself: no force) so that every aligned run of
/// eight entries has its owners within eight consecutive beads, which lets the vector kernel load
/// them as one window instead of gathering them. In one run each, alternated, paper tissue: 4.1e7
/// against 3.8e7 and 4.4e7 against 3.9e7 bead-steps/s on one thread, 6.8e7 against 6.4e7 and
/// 7.1e7 against 6.3e7 on two, against the unpadded parts (whose mutual pairs, a few per contact
/// stretch of a cell, often spanned a gap).
#[derive(Clone, Debug, Default)]
pub struct GroupPairs {
    /// Per group: its `[owner, partner]` entries, mutual pairs first, and where they end.
    groups: Vec<(Vec<[u32; 2]>, usize)>,
    /// Per group: the partners of its one-sided entries, one per run of four beads (a 64-byte
    /// line of packed positions), in bead order ([`Self::partner_lines`]).
    partner_lines: Vec<Vec<u32>>,
    /// The list build and groups these entries were derived from.
    stamp: Option<(u64, usize, Vec<std::ops::Range<usize>>)>,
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
    /// [`PARTNER_PREFETCH_BEADS`]).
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
        self.stamp.as_ref().is_some_and(|(builds, len, g)| {
            *builds == list.builds && *len == list.len() && g.as_slice() == groups
        })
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
        self.stamp = Some((list.builds, list.len(), groups.to_vec()));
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

/// Sum of `v` with four interleaved accumulators (a fixed order, vectorisable).
fn sum4(v: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for l in 0..4 {
            acc[l] += c[l];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for &r in chunks.remainder() {
        s += r;
    }
    s
}
