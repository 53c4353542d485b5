//! The fused force-and-move pass: the work-sharing of cell groups between workers, each group's
//! ring and pair forces, and the Euler step of each worker's groups once every force is summed.

use crate::kernels::blocks::pair_forces_blocks;
use crate::kernels::forces::*;
use crate::loops::data::*;
use crate::loops::portable::*;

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
pub fn forces_and_euler<L: PairPotential>(
    (x, y): (&mut [f64], &mut [f64]),
    inputs: ForceInputs<'_, L>,
    scratch: &mut ForceScratch,
    (fx, fy): (&mut [f64], &mut [f64]),
    reference: (&[f32], &[f32]),
    euler: EulerParams,
    packed: bool,
) -> StepStats {
    let ForceInputs {
        layout,
        constants,
        groups,
        list,
        blocks,
        law,
    } = inputs;
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
    assert_current_blocks(blocks, groups.len());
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
                    Lookahead::Partners(blocks.partner_lines(g))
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
                BOND_TERMS.with_borrow_mut(|bonds| {
                    ring_forces_prefetching(
                        layout,
                        constants,
                        p.cells.clone(),
                        bonds,
                        (p.fx, p.fy),
                        (pos, ahead),
                        claim,
                    );
                });
                pair_forces_blocks(pos, blocks, g, law, base, (&mut *p.fx, &mut *p.fy));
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
                    (p.x, p.y),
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

/// The threshold in force: [`STREAM_BEADS_PER_WORKER`] if set, else 2^19 beads at AVX-512 (a
/// 2 MiB L2) and 2^18 otherwise, where streaming began to gain (`docs/performance.md`).
#[must_use]
pub fn stream_beads_per_worker() -> usize {
    match STREAM_BEADS_PER_WORKER.load(std::sync::atomic::Ordering::Relaxed) {
        usize::MAX if crate::simd::level() == crate::simd::Level::Avx512 => 1 << 19,
        usize::MAX => 1 << 18,
        set => set,
    }
}

/// Tissues of fewer beads than this prefetch, before a group's ring kernel, the packed positions
/// of all its one-sided entries' partners ([`GroupBlocks::partner_lines`](crate::kernels::GroupBlocks::partner_lines)); larger ones a share of
/// the next group's positions with each batch: beyond this size a group's partners do not stay
/// in the first-level cache until they are used (`docs/performance.md`).
pub const PARTNER_PREFETCH_BEADS: usize = 1 << 18;

/// Which packed positions [`ring_forces_prefetching`] fetches besides the next batch's beads.
enum Lookahead<'a> {
    /// One partner per line of the group's one-sided entries ([`GroupBlocks::partner_lines`](crate::kernels::GroupBlocks::partner_lines)),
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
/// read next: those of the next batch's beads, and those `ahead` ([`Lookahead`]); a tissue
/// larger than the caches otherwise has the pair kernel wait for each gathered line. The same
/// forces, bit for bit (the ring kernel works cell by cell).
///
/// Reading the packed positions rather than the beads' `x`, `y` (the same values, so the same
/// bits) leaves the force phase one copy of the positions to fetch instead of two, which gains
/// on large tissues.
///
/// Each batch also claims for writing the lines of `claim` (the group's packed positions of the
/// next pass, which its move writes; empty with one worker) with
/// [`crate::simd::prefetch_for_write`]: the last pass's pair kernels read those lines, on both
/// cores, so without the claim every line the move writes waits for the other core to give up
/// its copy (`docs/performance.md`).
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
