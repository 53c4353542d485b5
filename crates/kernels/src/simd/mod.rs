//! Explicit vector code for the force pass and the list build, on x86-64 processors with AVX-512
//! or AVX2 (two [`Level`]s, detected at run time).
//!
//! The pair kernel ([`crate::kernels::pair_forces_blocks`]) holds a block of four consecutive ring
//! beads in one four-lane register per coordinate and meets each partner with all four at once:
//! four separations, the cut-off as a mask, a skip when no lane is inside, four coefficients, the
//! block's forces accumulated in registers and the partner's taken by a horizontal sum (module
//! `blocks`, AVX2 intrinsics, which the AVX-512 level runs too: four lanes are what a block has).
//!
//! Every arithmetic step is the same IEEE operation as in the portable path (subtract, multiply,
//! add, compare, square root, divide; no fused multiply-add), applied in the same order, so the
//! forces are bit-identical with and without this module: runs agree across machines and across
//! [`set_max_level`]. `tests/block_kernel.rs` and `tests/simd.rs` check that on random
//! configurations and whole runs, the latter at every level the processor has.
//!
//! The Euler step of the fused pass (`euler_chunk_packed`), the list build's candidate test
//! (`build_chunk`) and the cell list's binning and bin-order copies (`bin_indices`,
//! `gather_beads`) are written with intrinsics by the same rule, at AVX-512 (eight lanes) and at
//! AVX2 (four; for processors without AVX-512, such as AMD's before Zen 4), and `tests/dynamics.rs`
//! and `tests/simd.rs` compare them with the portable code. The ring kernel is the portable Rust
//! compiled again for each level (`ring_forces_local`), which the compiler then vectorises eight
//! or four lanes wide instead of two (the default x86-64 target has only SSE2); the compiler
//! never fuses a multiply and an add on its own, so it gives the same bits as well.
//! `tissue-ecs bench --compare-scalar` measures a level against the portable code;
//! `docs/performance.md` has the figures.
//!
//! Each entry point here runs the vector code of the [`level`] (the highest the processor supports,
//! unless capped by [`set_max_level`]), else the portable code it mirrors.
//!
//! The prefetches (`prefetch`, and `prefetch_for_write`, which claims lines for writing) are
//! hints: they change no result.
//!
//! Most of the crate's `unsafe` code is here: the intrinsics (available on stable Rust since
//! 1.89), one inline `prefetchw` instruction, and the runtime check that makes calling them
//! sound. The rest is [`crate::par::fork`]'s hand-over of a borrowed task to a waiting worker.

use std::sync::atomic::{AtomicU8, Ordering};

use crate::loops::data::{BondTerms, PairPotential, RingConstants, RingLayout};

use crate::loops::bins::{Bead, BinGrid, BoxGeometry, CellList, ChunkEntries};

/// The instruction sets the vector code is written for, lowest first. Every level gives the
/// same bits; a higher one is faster where the processor has it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// The portable code: whatever the compiler makes of it for the build's target (SSE2 on the
    /// default x86-64 target).
    Portable,
    /// AVX2 (with POPCNT): four-lane vectors, for processors without AVX-512 (AMD's before Zen
    /// 4, Intel's desktop ones since Alder Lake).
    Avx2,
    /// AVX-512 F (with POPCNT): eight-lane vectors with masks and compression.
    Avx512,
}

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 3] = [Level::Portable, Level::Avx2, Level::Avx512];

    /// The name used in reports ("scalar", "AVX2", "AVX-512").
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Level::Portable => "scalar",
            Level::Avx2 => "AVX2",
            Level::Avx512 => "AVX-512",
        }
    }
}

static CAP: AtomicU8 = AtomicU8::new(Level::Avx512 as u8);

/// Allows (the default) or forbids the vector code for the whole process: the same as
/// [`set_max_level`] with [`Level::Avx512`] or [`Level::Portable`]. The results are the same
/// bits either way; this exists to measure the difference (`tissue-ecs bench --compare-scalar`)
/// and to rule the vector code out when chasing a problem.
pub fn set_enabled(enabled: bool) {
    set_max_level(if enabled {
        Level::Avx512
    } else {
        Level::Portable
    });
}

/// Caps the vector code at `level` for the whole process (the default cap is the highest,
/// [`Level::Avx512`]); the code that runs is the highest level below the cap that the processor
/// supports ([`level`]). Tests use it to compare every supported level with the portable code.
pub fn set_max_level(level: Level) {
    CAP.store(level as u8, Ordering::Relaxed);
}

/// The highest level this processor supports (detected at run time).
#[must_use]
pub fn detected_level() -> Level {
    detected()
}

/// The levels this processor supports, lowest first ([`Level::Portable`] always).
#[must_use]
pub fn supported_levels() -> Vec<Level> {
    Level::ALL
        .into_iter()
        .filter(|&l| l <= detected())
        .collect()
}

/// The level the vector code runs at: the highest the processor supports, capped by
/// [`set_max_level`].
#[must_use]
pub fn level() -> Level {
    let cap = match CAP.load(Ordering::Relaxed) {
        0 => Level::Portable,
        1 => Level::Avx2,
        _ => Level::Avx512,
    };
    cap.min(detected())
}

/// Whether any vector code runs ([`level`] above [`Level::Portable`]).
#[must_use]
pub fn active() -> bool {
    level() != Level::Portable
}

#[cfg(target_arch = "x86_64")]
fn detected() -> Level {
    use std::arch::is_x86_feature_detected as has;
    if !has!("popcnt") {
        Level::Portable
    } else if has!("avx512f") {
        Level::Avx512
    } else if has!("avx2") {
        Level::Avx2
    } else {
        Level::Portable
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detected() -> Level {
    Level::Portable
}

/// Calls `$f` of the [`level`]'s module (`avx512` or `avx2`) and returns what it returns; at
/// [`Level::Portable`] (or off x86-64) it does nothing, and the caller's portable code follows.
/// The one place the level is dispatched.
macro_rules! at_level {
    ($f:ident $(::<$($g:ident),+>)? ($($a:expr),* $(,)?)) => {
        #[cfg(target_arch = "x86_64")]
        match level() {
            // SAFETY: `level` has checked at run time that the processor supports the target
            // features the level's functions are compiled for.
            Level::Avx512 => return unsafe { avx512::$f$(::<$($g),+>)?($($a),*) },
            Level::Avx2 => return unsafe { avx2::$f$(::<$($g),+>)?($($a),*) },
            Level::Portable => {}
        }
    };
}

/// Name of the pair kernel that [`level`] selects, for reports: the block kernel's AVX2 code runs
/// at both vector levels (a block has four lanes).
#[must_use]
pub fn pair_kernel_name() -> &'static str {
    match level() {
        Level::Portable => Level::Portable.name(),
        Level::Avx2 | Level::Avx512 => Level::Avx2.name(),
    }
}

/// The block pair kernel (`loops::blocks::block_pairs`) in the [`level`]'s intrinsics (module
/// `blocks`), else the portable code: the same operations, so the same bits.
#[allow(unsafe_code)]
pub(crate) fn block_pairs<L: PairPotential>(
    pos: &[[f64; 2]],
    blocks: crate::loops::blocks::BlockView<'_>,
    law: &L,
    base: usize,
    forces: (&mut [f64], &mut [f64]),
) {
    at_level!(block_pairs::<L>(pos, blocks, law, base, forces));
    crate::loops::blocks::block_pairs(pos, blocks, law, base, forces);
}

/// Asks the processor to bring the cache lines of `points` into its caches (a hint: nothing is
/// read, nothing can fault, results are unaffected). On x86-64 a `prefetcht0` per 64-byte line;
/// elsewhere nothing.
#[allow(unsafe_code)]
#[inline(always)]
pub(crate) fn prefetch(points: &[[f64; 2]]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let start = points.as_ptr().cast::<i8>();
        for offset in (0..std::mem::size_of_val(points)).step_by(64) {
            // SAFETY: a prefetch reads nothing and never faults, whatever the address; the
            // address is inside `points` anyway. SSE, which has the instruction, is part of the
            // x86-64 baseline.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(offset)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = points;
}

/// Asks the processor to bring the cache lines of `points` into its caches ready to be written
/// (`prefetchw`: the line is taken in exclusive state, so another core's copy is invalidated
/// now rather than when the write comes), at [`Level::Avx512`]; a hint, results are unaffected.
/// Every processor with AVX-512 has the instruction (Intel's since Broadwell, every x86-64 AMD
/// one); elsewhere nothing is done.
#[allow(unsafe_code)]
#[inline(always)]
pub(crate) fn prefetch_for_write(points: &[[f64; 2]]) {
    #[cfg(target_arch = "x86_64")]
    if level() == Level::Avx512 {
        let start = points.as_ptr().cast::<u8>();
        for offset in (0..std::mem::size_of_val(points)).step_by(64) {
            // SAFETY: a prefetch reads and writes nothing and never faults, whatever the address
            // (the address is inside `points` anyway); `level` has checked for AVX-512, whose
            // processors all have PREFETCHW. (Rust's `prfchw` target feature is not stable, so
            // the instruction is written out.)
            unsafe {
                std::arch::asm!(
                    "prefetchw byte ptr [{line}]",
                    line = in(reg) start.wrapping_add(offset),
                    options(nostack, preserves_flags, readonly)
                );
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = points;
}

/// [`crate::kernels::ring_forces_local`], compiled for the [`level`] (AVX-512 or AVX2).
#[allow(unsafe_code)]
pub(crate) fn ring_forces_local<P: crate::loops::data::RingPositions>(
    positions: P,
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    cells: std::ops::Range<usize>,
    bonds: &mut BondTerms,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    at_level!(ring_forces_local(
        positions, layout, constants, cells, bonds, fx, fy
    ));
    crate::loops::portable::ring_forces_local(positions, layout, constants, cells, bonds, fx, fy);
}

/// [`crate::kernels::euler_chunk`] (packing), written for the [`level`]; with `stream` (at
/// AVX-512 or AVX2), the whole 64-byte (32-byte) pieces of `packed` are written with streaming
/// stores, which do not read the lines first and leave them out of the cache (then a store
/// fence). The same values either way.
#[allow(unsafe_code)]
pub(crate) fn euler_chunk_packed(
    (x, y): (&mut [f64], &mut [f64]),
    f: (&[f64], &[f64]),
    reference: (&[f32], &[f32]),
    scale: f64,
    mean: (f64, f64),
    packed: &mut [[f64; 2]],
    stream: bool,
) -> (f64, f64, f64) {
    at_level!(euler_chunk_packed(
        (x, y),
        f,
        reference,
        scale,
        mean,
        packed,
        stream
    ));
    crate::loops::portable::euler_chunk::<true>(x, y, f, reference, scale, mean, packed)
}

/// One chunk of a neighbour-list build ([`crate::neighbour::build_verlet_list`]), with the vector
/// candidate test of the [`level`], else the portable one (`neighbour::keep_candidates`).
#[allow(unsafe_code)]
pub(crate) fn build_chunk(
    cl: &CellList,
    bead_of: Bead<'_>,
    beads: std::ops::Range<usize>,
    box_: BoxGeometry,
    chunk: &mut ChunkEntries,
) {
    at_level!(build_chunk(cl, bead_of, beads, box_, chunk));
    let keep = crate::loops::bins::keep_candidates;
    crate::loops::bins::build_chunk(cl, bead_of, beads, box_, chunk, keep);
}

/// The bins of the beads at `x`, `y` (a cell-list build's first step), eight beads at a time at
/// [`Level::Avx512`], else by the portable `neighbour::bin_indices` (compiled for AVX2 at that
/// level); the same bins either way (for
/// coordinates within 2^51 box sides, where the portable floor is exact; the run stops long
/// before a bead gets that far).
#[allow(unsafe_code)]
pub(crate) fn bin_indices(x: &[f64], y: &[f64], grid: BinGrid, bins_of: &mut [u32]) {
    assert!(
        x.len() == bins_of.len() && y.len() == bins_of.len(),
        "bin indices of slices of different lengths"
    );
    at_level!(bin_indices(x, y, grid, bins_of));
    crate::loops::bins::bin_indices(x, y, grid, bins_of);
}

/// `sorted[k] = bead[order[k]]` for positions and cells (a cell-list build's copies in bin
/// order), eight gathers at a time at [`Level::Avx512`], else by the portable
/// `neighbour::gather_beads`.
///
/// # Panics
/// If an index of `order` is not a bead's, or the slices differ in length.
#[allow(unsafe_code)]
pub(crate) fn gather_beads(
    order: &[u32],
    bead: Bead<'_>,
    sorted: (&mut [f64], &mut [f64], &mut [u32]),
) {
    let n = order.len();
    assert!(
        sorted.0.len() == n && sorted.1.len() == n && sorted.2.len() == n,
        "sorted copies of another length than the order"
    );
    assert!(bead.y.len() == bead.x.len() && bead.cell.len() == bead.x.len());
    #[cfg(target_arch = "x86_64")]
    if level() == Level::Avx512 {
        // The gathers read bead.x[i] for every i of `order` unchecked, as a signed 32-bit offset.
        assert!(
            bead.x.len() <= i32::MAX as usize && order.iter().all(|&i| (i as usize) < bead.x.len()),
            "an index of the order past the beads"
        );
        // SAFETY: `level` has checked that the processor supports the function's features;
        // every index is in bounds (checked above).
        unsafe { avx512::gather_beads(order, bead, sorted) };
        return;
    }
    crate::loops::bins::gather_beads(order, bead, sorted);
}

/// The entry points that are the same Rust at every vector level, compiled for the target
/// features `$features` inside a level's module, which must define `keep_candidates` (the list
/// build's candidate test): `ring_forces_local` (the portable ring kernel, which the compiler
/// vectorises for the level) and `build_chunk` (the list build's chunk loop with the level's
/// `keep_candidates`). Closures inherit their function's target features, so
/// they may call the level's functions.
#[cfg(target_arch = "x86_64")]
macro_rules! shared_entry_points {
    ($features:literal) => {
        #[target_feature(enable = $features)]
        pub(super) fn ring_forces_local<P: crate::loops::data::RingPositions>(
            positions: P,
            layout: crate::loops::data::RingLayout<'_>,
            constants: &[crate::loops::data::RingConstants],
            cells: std::ops::Range<usize>,
            bonds: &mut crate::loops::data::BondTerms,
            fx: &mut [f64],
            fy: &mut [f64],
        ) {
            crate::loops::portable::ring_forces_local(
                positions, layout, constants, cells, bonds, fx, fy,
            );
        }

        #[target_feature(enable = $features)]
        pub(super) fn build_chunk(
            cl: &crate::loops::bins::CellList,
            bead_of: crate::loops::bins::Bead<'_>,
            beads: std::ops::Range<usize>,
            box_: crate::loops::bins::BoxGeometry,
            chunk: &mut crate::loops::bins::ChunkEntries,
        ) {
            crate::loops::bins::build_chunk(
                cl,
                bead_of,
                beads,
                box_,
                chunk,
                |run, bead, b, j, s, m| keep_candidates(run, bead, b, j, s, m),
            );
        }
    };
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2;
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx512;
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod blocks;
