//! Explicit vector code for the force pass and the list build, on x86-64 processors with AVX-512
//! or AVX2 (two [`Level`]s, detected at run time).
//!
//! The pair kernel ([`crate::kernels::pair_forces_range`]) spends most of its time gathering the
//! separations of neighbour-list entries and keeping the third of them inside the adhesion
//! cut-off. The compiler does not vectorise that loop (it needs gathers and compaction), so this
//! module writes it with AVX-512 intrinsics: eight entries at a time, the partners' coordinates
//! gathered, the owners' taken from one window of eight consecutive beads (a bead has about four
//! entries, so eight entries belong to two or three beads; gathered too where they do not fit),
//! one compare, and the kept lanes compressed to the front of the block's arrays. The force
//! coefficients of the kept entries are then computed by the same Rust loop as the portable path,
//! compiled for 8-lane vectors.
//!
//! Every arithmetic step is the same IEEE operation as in the portable path (subtract, multiply,
//! add, compare, square root, divide; no fused multiply-add), applied in the same order, so the
//! forces are bit-identical with and without this module: runs agree across machines and across
//! [`set_max_level`]. `tests/forces.rs` and `tests/simd.rs` check that on random configurations
//! and whole runs, the latter at every level the processor has.
//!
//! The Euler step of the fused pass (`euler_chunk_packed`), the list build's candidate test
//! (`build_chunk`) and the cell list's binning and bin-order copies (`bin_indices`,
//! `gather_beads`) are written with the same intrinsics, by the same rule (`tests/dynamics.rs`
//! and `tests/simd.rs` compare them with the portable code). The ring kernel is compiled a second
//! time for AVX-512 (`ring_forces_local`): the same Rust, which the compiler then vectorises eight
//! lanes wide instead of two (the default x86-64 target has only SSE2); the compiler never fuses a
//! multiply and an add on its own, so it gives the same bits as well.
//!
//! The AVX2 level (module `avx2`) is for processors without AVX-512, such as AMD's before Zen 4.
//! Its pair kernel takes four entries at a time: both coordinates of a separation in one
//! two-lane subtraction, unpacked into four-lane vectors, and the kept lanes moved to the front
//! by a permutation looked up from their mask (AVX2 has no compression). Its Euler step and the
//! list build's candidate test are written with intrinsics too; the ring kernel and the binning
//! are the portable code compiled for AVX2. On the AMD EPYC (Zen 1) of 2026-12-17 it ran the
//! paper tissue at 1.254 and 1.319 times the portable code's rate on one thread and 1.252 on two
//! (`tissue-ecs bench --compare-scalar`). There the ring kernel and the force coefficients wait
//! on a square root and a division per bond and per kept entry, which four-lane vectors do little
//! for on that core; an f32 seed and two Newton steps in their place (no f64 square root or
//! division) was slower still, 0.81 and 0.85 of the rate on one and two threads.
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

use crate::kernels::{BondTerms, PairBlock, PairLaw, RingConstants, RingLayout};
use crate::neighbour::{Bead, BinGrid, BoxGeometry, CellList, ChunkEntries};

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

/// Name of the pair kernel that [`level`] selects, for reports.
#[must_use]
pub fn pair_kernel_name() -> &'static str {
    level().name()
}

/// The pair kernel's block loop (`kernels::pair_blocks`) over `entries`, with the vector
/// gather of the [`level`], else the portable one (`kernels::compact_scalar`).
#[allow(unsafe_code)]
pub(crate) fn pair_entries<const MUTUAL: bool>(
    pos: &[[f64; 2]],
    entries: &[[u32; 2]],
    law: &PairLaw,
    base: usize,
    block: &mut PairBlock,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    match level() {
        Level::Avx512 => {
            // SAFETY: `level` has checked at run time that the processor supports AVX-512 F and
            // POPCNT, the target features `avx512::pair_entries` requires.
            unsafe { avx512::pair_entries::<MUTUAL>(pos, entries, law, base, block, fx, fy) };
            return;
        }
        Level::Avx2 => {
            // SAFETY: `level` has checked that the processor supports AVX2 and POPCNT.
            unsafe { avx2::pair_entries::<MUTUAL>(pos, entries, law, base, block, fx, fy) };
            return;
        }
        Level::Portable => {}
    }
    let compact = crate::kernels::compact_scalar;
    crate::kernels::pair_blocks::<MUTUAL>(pos, entries, law, base, block, fx, fy, compact);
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
#[allow(unsafe_code, clippy::too_many_arguments)]
pub(crate) fn ring_forces_local<P: crate::kernels::RingPositions>(
    positions: P,
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    cells: std::ops::Range<usize>,
    bonds: &mut BondTerms,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    match level() {
        Level::Avx512 => {
            // SAFETY: `level` has checked that the processor supports the function's features.
            unsafe {
                avx512::ring_forces_local(positions, layout, constants, cells, bonds, fx, fy)
            };
            return;
        }
        Level::Avx2 => {
            // SAFETY: as above.
            unsafe { avx2::ring_forces_local(positions, layout, constants, cells, bonds, fx, fy) };
            return;
        }
        Level::Portable => {}
    }
    crate::kernels::ring_forces_local(positions, layout, constants, cells, bonds, fx, fy);
}

/// [`crate::kernels::euler_chunk`] (packing), written for the [`level`]; with `stream` (at
/// AVX-512 or AVX2), the whole 64-byte (32-byte) pieces of `packed` are written with streaming
/// stores, which do not read the lines first and leave them out of the cache (then a store
/// fence). The same values either way.
#[allow(unsafe_code, clippy::too_many_arguments)]
pub(crate) fn euler_chunk_packed(
    x: &mut [f64],
    y: &mut [f64],
    f: (&[f64], &[f64]),
    reference: (&[f32], &[f32]),
    scale: f64,
    mean: (f64, f64),
    packed: &mut [[f64; 2]],
    stream: bool,
) -> (f64, f64, f64) {
    #[cfg(target_arch = "x86_64")]
    match level() {
        Level::Avx512 => {
            // SAFETY: `level` has checked that the processor supports the function's features.
            return unsafe {
                avx512::euler_chunk_packed(x, y, f, reference, scale, mean, packed, stream)
            };
        }
        Level::Avx2 => {
            // SAFETY: as above.
            return unsafe {
                avx2::euler_chunk_packed(x, y, f, reference, scale, mean, packed, stream)
            };
        }
        Level::Portable => {}
    }
    crate::kernels::euler_chunk::<true>(x, y, f, reference, scale, mean, packed)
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
    #[cfg(target_arch = "x86_64")]
    match level() {
        Level::Avx512 => {
            // SAFETY: `level` has checked that the processor supports the function's features.
            unsafe { avx512::build_chunk(cl, bead_of, beads, box_, chunk) };
            return;
        }
        Level::Avx2 => {
            // SAFETY: as above.
            unsafe { avx2::build_chunk(cl, bead_of, beads, box_, chunk) };
            return;
        }
        Level::Portable => {}
    }
    let keep = crate::neighbour::keep_candidates;
    crate::neighbour::build_chunk(cl, bead_of, beads, box_, chunk, keep);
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
    #[cfg(target_arch = "x86_64")]
    match level() {
        Level::Avx512 => {
            // SAFETY: `level` has checked that the processor supports the function's features.
            unsafe { avx512::bin_indices(x, y, grid, bins_of) };
            return;
        }
        Level::Avx2 => {
            // SAFETY: as above.
            unsafe { avx2::bin_indices(x, y, grid, bins_of) };
            return;
        }
        Level::Portable => {}
    }
    crate::neighbour::bin_indices(x, y, grid, bins_of);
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
    crate::neighbour::gather_beads(order, bead, sorted);
}

/// The entry points that are the same Rust at every vector level, compiled for the target
/// features `$features` inside a level's module, which must define `compact` (the pair kernel's
/// gather-and-keep step) and `keep_candidates` (the list build's candidate test):
/// `ring_forces_local` (the portable ring kernel, which the compiler vectorises for the level),
/// `pair_entries` (the pair kernel's block loop with the level's `compact`, and the coefficient
/// loop inlined into it vectorised for the level) and `build_chunk` (the list build's chunk loop
/// with the level's `keep_candidates`). Closures inherit their function's target features, so
/// they may call the level's functions.
#[cfg(target_arch = "x86_64")]
macro_rules! shared_entry_points {
    ($features:literal) => {
        #[target_feature(enable = $features)]
        #[allow(clippy::too_many_arguments)]
        pub(super) fn ring_forces_local<P: crate::kernels::RingPositions>(
            positions: P,
            layout: crate::kernels::RingLayout<'_>,
            constants: &[crate::kernels::RingConstants],
            cells: std::ops::Range<usize>,
            bonds: &mut crate::kernels::BondTerms,
            fx: &mut [f64],
            fy: &mut [f64],
        ) {
            crate::kernels::ring_forces_local(positions, layout, constants, cells, bonds, fx, fy);
        }

        #[target_feature(enable = $features)]
        pub(super) fn pair_entries<const MUTUAL: bool>(
            pos: &[[f64; 2]],
            entries: &[[u32; 2]],
            law: &crate::kernels::PairLaw,
            base: usize,
            block: &mut crate::kernels::PairBlock,
            fx: &mut [f64],
            fy: &mut [f64],
        ) {
            crate::kernels::pair_blocks::<MUTUAL>(
                pos,
                entries,
                law,
                base,
                block,
                fx,
                fy,
                |pos, pairs, rc2, block| compact(pos, pairs, rc2, block),
            );
        }

        #[target_feature(enable = $features)]
        pub(super) fn build_chunk(
            cl: &crate::neighbour::CellList,
            bead_of: crate::neighbour::Bead<'_>,
            beads: std::ops::Range<usize>,
            box_: crate::neighbour::BoxGeometry,
            chunk: &mut crate::neighbour::ChunkEntries,
        ) {
            crate::neighbour::build_chunk(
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
mod avx512 {
    shared_entry_points!("avx512f,popcnt");

    use crate::neighbour::{Bead, BinGrid, BoxGeometry, Candidates, NEAREST_MAGIC};

    /// The lanes of a vector of eight that hold one of the `rest` items still to do.
    #[inline(always)]
    fn tail_mask(rest: usize) -> std::arch::x86_64::__mmask8 {
        if rest >= 8 { 0xff } else { (1u8 << rest) - 1 }
    }

    /// The vector form of `neighbour::bin_indices`: the same division, floor, multiply and
    /// subtract as `BinGrid::coordinate`, the truncation clamped to `0 ..= bins - 1` before it
    /// instead of after (the same bin: `max(t, 0)` also sends a `NaN` to 0, as `as usize` does),
    /// the tail by the portable code.
    #[target_feature(enable = "avx512f,popcnt")]
    pub(super) fn bin_indices(x: &[f64], y: &[f64], grid: BinGrid, bins_of: &mut [u32]) {
        use std::arch::x86_64::{
            __m512d, _MM_FROUND_NO_EXC, _MM_FROUND_TO_NEG_INF, _mm256_add_epi32,
            _mm256_mullo_epi32, _mm256_set1_epi32, _mm256_storeu_si256, _mm512_cvttpd_epi32,
            _mm512_div_pd, _mm512_loadu_pd, _mm512_max_pd, _mm512_min_pd, _mm512_mul_pd,
            _mm512_roundscale_pd, _mm512_set1_pd, _mm512_setzero_pd, _mm512_sub_pd,
        };
        let n = bins_of.len();
        assert!(x.len() == n && y.len() == n);
        let side = _mm512_set1_pd(grid.side);
        let inv = _mm512_set1_pd(grid.inv_width);
        let last = _mm512_set1_pd((grid.bins - 1) as f64);
        let zero = _mm512_setzero_pd();
        // floor(v / side) by rounding towards minus infinity: the same value as the portable
        // `floor_integer` wherever that is exact (|v / side| < 2^51).
        let coordinate = |v: __m512d| {
            let k = _mm512_roundscale_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(
                _mm512_div_pd(v, side),
            );
            let w = _mm512_sub_pd(v, _mm512_mul_pd(side, k));
            _mm512_cvttpd_epi32(_mm512_min_pd(
                _mm512_max_pd(_mm512_mul_pd(w, inv), zero),
                last,
            ))
        };
        let bins = _mm256_set1_epi32(grid.bins as i32);
        let whole = n - n % 8;
        for i in (0..whole).step_by(8) {
            // SAFETY: i + 8 <= whole <= n, the length of all three slices.
            unsafe {
                let bx = coordinate(_mm512_loadu_pd(x.as_ptr().add(i)));
                let by = coordinate(_mm512_loadu_pd(y.as_ptr().add(i)));
                let b = _mm256_add_epi32(_mm256_mullo_epi32(by, bins), bx);
                _mm256_storeu_si256(bins_of.as_mut_ptr().add(i).cast(), b);
            }
        }
        crate::neighbour::bin_indices(&x[whole..], &y[whole..], grid, &mut bins_of[whole..]);
    }

    /// The vector form of `neighbour::gather_beads`. Safety: every index of `order` is below
    /// `bead.x.len()` (all three bead slices have that length), and the sorted slices have
    /// `order`'s.
    #[target_feature(enable = "avx512f,popcnt")]
    pub(super) unsafe fn gather_beads(
        order: &[u32],
        bead: Bead<'_>,
        (sx, sy, sc): (&mut [f64], &mut [f64], &mut [u32]),
    ) {
        use std::arch::x86_64::{
            _mm256_i32gather_epi32, _mm256_loadu_si256, _mm256_storeu_si256, _mm512_i32gather_pd,
            _mm512_storeu_pd,
        };
        let n = order.len();
        let whole = n - n % 8;
        for k in (0..whole).step_by(8) {
            // SAFETY: k + 8 <= n, the length of `order` and of the sorted slices; the gathered
            // indices are in bounds by the function's contract.
            unsafe {
                let i = _mm256_loadu_si256(order.as_ptr().add(k).cast());
                let x = _mm512_i32gather_pd::<8>(i, bead.x.as_ptr());
                let y = _mm512_i32gather_pd::<8>(i, bead.y.as_ptr());
                let c = _mm256_i32gather_epi32::<4>(bead.cell.as_ptr().cast(), i);
                _mm512_storeu_pd(sx.as_mut_ptr().add(k), x);
                _mm512_storeu_pd(sy.as_mut_ptr().add(k), y);
                _mm256_storeu_si256(sc.as_mut_ptr().add(k).cast(), c);
            }
        }
        crate::neighbour::gather_beads(
            &order[whole..],
            bead,
            (&mut sx[whole..], &mut sy[whole..], &mut sc[whole..]),
        );
    }

    /// The vector form of the portable candidate test (`neighbour::keep_candidates`), eight
    /// candidates at a time: the same operations (the nearest box image by the same rounding
    /// trick), the kept lanes compressed to `row[m..]`.
    #[target_feature(enable = "avx512f,popcnt")]
    fn keep_candidates(
        run: Candidates<'_>,
        (xi, yi, ci): (f64, f64, u32),
        box_: BoxGeometry,
        row_j: &mut [u32],
        row_s: &mut [[i32; 2]],
        mut m: usize,
    ) -> usize {
        use std::arch::x86_64::{
            _CMP_LT_OQ, _mm256_storeu_si256, _mm512_add_pd, _mm512_castsi512_si256,
            _mm512_cmp_pd_mask, _mm512_cmpneq_epi64_mask, _mm512_cvtepi64_epi32,
            _mm512_cvtepu32_epi64, _mm512_cvtpd_epi32, _mm512_maskz_compress_epi64,
            _mm512_maskz_loadu_epi32, _mm512_maskz_loadu_pd, _mm512_mul_pd, _mm512_or_si512,
            _mm512_set1_epi64, _mm512_set1_pd, _mm512_slli_epi64, _mm512_storeu_si512,
            _mm512_sub_pd,
        };
        let n = run.len;
        assert!(run.x.len() >= n && run.y.len() >= n && run.cell.len() >= n && run.bead.len() >= n);
        assert!(
            row_j.len() >= m + n + 8 && row_s.len() >= m + n + 8,
            "candidate rows too short"
        );
        let (xi, yi) = (_mm512_set1_pd(xi), _mm512_set1_pd(yi));
        let ci = _mm512_set1_epi64(i64::from(ci));
        let side = _mm512_set1_pd(box_.side);
        let inv_side = _mm512_set1_pd(box_.inv_side);
        let r2 = _mm512_set1_pd(box_.r2);
        let magic = _mm512_set1_pd(NEAREST_MAGIC);
        let nearest = |v| _mm512_sub_pd(_mm512_add_pd(v, magic), magic);
        let mut e = 0;
        while e < n {
            let rest = n - e;
            let lanes = tail_mask(rest);
            // SAFETY: the lanes set in `lanes` are candidates e .. e + 8 inside the run's slices
            // (all of at least n entries); masked-off lanes are not read.
            let (xj, yj, cj, j) = unsafe {
                (
                    _mm512_maskz_loadu_pd(lanes, run.x.as_ptr().add(e)),
                    _mm512_maskz_loadu_pd(lanes, run.y.as_ptr().add(e)),
                    _mm512_maskz_loadu_epi32(u16::from(lanes), run.cell.as_ptr().add(e).cast()),
                    _mm512_maskz_loadu_epi32(u16::from(lanes), run.bead.as_ptr().add(e).cast()),
                )
            };
            let cj = _mm512_cvtepu32_epi64(_mm512_castsi512_si256(cj));
            let j = _mm512_cvtepu32_epi64(_mm512_castsi512_si256(j));
            let ux = _mm512_sub_pd(xj, xi);
            let uy = _mm512_sub_pd(yj, yi);
            let kx = nearest(_mm512_mul_pd(ux, inv_side));
            let ky = nearest(_mm512_mul_pd(uy, inv_side));
            let dx = _mm512_sub_pd(ux, _mm512_mul_pd(side, kx));
            let dy = _mm512_sub_pd(uy, _mm512_mul_pd(side, ky));
            let q = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
            let keep =
                _mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, r2) & _mm512_cmpneq_epi64_mask(cj, ci) & lanes;
            // [kx, ky] as i32 in one 64-bit lane, kx in the low half (the layout of [i32; 2]).
            // k is a whole number far inside the i32 range for any position the run accepts
            // (|x| < 2^31 box sides), where the conversion is exact, as `as i32` is.
            let shift = _mm512_or_si512(
                _mm512_cvtepu32_epi64(_mm512_cvtpd_epi32(kx)),
                _mm512_slli_epi64::<32>(_mm512_cvtepu32_epi64(_mm512_cvtpd_epi32(ky))),
            );
            // SAFETY: m <= (m at entry) + e and the rows hold (m at entry) + n + 8 entries, so
            // the eight lanes stored at m fit.
            unsafe {
                _mm256_storeu_si256(
                    row_j.as_mut_ptr().add(m).cast(),
                    _mm512_cvtepi64_epi32(_mm512_maskz_compress_epi64(keep, j)),
                );
                _mm512_storeu_si512(
                    row_s.as_mut_ptr().add(m).cast(),
                    _mm512_maskz_compress_epi64(keep, shift),
                );
            }
            m += keep.count_ones() as usize;
            e += 8;
        }
        m
    }

    #[target_feature(enable = "avx512f,popcnt")]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn euler_chunk_packed(
        x: &mut [f64],
        y: &mut [f64],
        f: (&[f64], &[f64]),
        reference: (&[f32], &[f32]),
        scale: f64,
        mean: (f64, f64),
        packed: &mut [[f64; 2]],
        stream: bool,
    ) -> (f64, f64, f64) {
        use std::arch::x86_64::{
            _mm_sfence, _mm512_add_pd, _mm512_castps512_ps256, _mm512_cvtps_pd, _mm512_mask_add_pd,
            _mm512_mask_max_pd, _mm512_mask_storeu_pd, _mm512_maskz_loadu_pd,
            _mm512_maskz_loadu_ps, _mm512_mul_pd, _mm512_permutex2var_pd, _mm512_reduce_add_pd,
            _mm512_reduce_max_pd, _mm512_set_epi64, _mm512_set1_pd, _mm512_setzero_pd,
            _mm512_stream_pd, _mm512_sub_pd,
        };
        let n = x.len();
        let (fx, fy) = f;
        let (rx, ry) = reference;
        assert!(
            y.len() == n && fx.len() == n && fy.len() == n && rx.len() == n && ry.len() == n,
            "Euler chunk slices of different lengths"
        );
        assert_eq!(packed.len(), n, "packed positions of a different length");
        let scale = _mm512_set1_pd(scale);
        let (mx, my) = (_mm512_set1_pd(mean.0), _mm512_set1_pd(mean.1));
        // Lanes 0-3 of x and y interleaved, then lanes 4-7 ([x, y] pairs, as `packed` holds).
        let front = _mm512_set_epi64(11, 3, 10, 2, 9, 1, 8, 0);
        let back = _mm512_set_epi64(15, 7, 14, 6, 13, 5, 12, 4);
        let (mut big, mut drift, mut sum) = (
            _mm512_setzero_pd(),
            _mm512_setzero_pd(),
            _mm512_setzero_pd(),
        );
        let packed = packed.as_mut_ptr().cast::<f64>();
        // Streaming, the first iteration takes the beads before the first whose pair starts a
        // 64-byte line, so that the others store whole lines.
        let head = if stream {
            ((64 - (packed as usize) % 64) % 64 / 16).min(n)
        } else {
            0
        };
        let mut i = 0;
        let mut width = if head > 0 { head } else { 8 };
        while i < n {
            let lanes = tail_mask((n - i).min(width));
            // SAFETY: the lanes set in `lanes` are beads i .. i + 8 inside the slices (all of
            // length n, checked above); masked-off lanes are neither read nor written.
            unsafe {
                let load = |v: &[f64]| _mm512_maskz_loadu_pd(lanes, v.as_ptr().add(i));
                let dx = _mm512_mul_pd(scale, _mm512_sub_pd(load(fx), mx));
                let dy = _mm512_mul_pd(scale, _mm512_sub_pd(load(fy), my));
                let nx = _mm512_add_pd(load(x), dx);
                let ny = _mm512_add_pd(load(y), dy);
                _mm512_mask_storeu_pd(x.as_mut_ptr().add(i), lanes, nx);
                _mm512_mask_storeu_pd(y.as_mut_ptr().add(i), lanes, ny);
                // packed[i .. i + 8] as 16 f64s from 2 i: lanes 0-3 of the pairs, then 4-7.
                let low = lanes & 0x0f;
                let high = lanes >> 4;
                let spread =
                    |m: u8| (0..4).fold(0u8, |acc, b| acc | (((m >> b) & 1) * 3) << (2 * b));
                let (first, second) = (
                    _mm512_permutex2var_pd(nx, front, ny),
                    _mm512_permutex2var_pd(nx, back, ny),
                );
                if stream && lanes == 0xff && width == 8 {
                    // Two whole lines (`head` aligned them).
                    _mm512_stream_pd(packed.add(2 * i), first);
                    _mm512_stream_pd(packed.add(2 * i + 8), second);
                } else {
                    _mm512_mask_storeu_pd(packed.add(2 * i), spread(low), first);
                    _mm512_mask_storeu_pd(packed.add(2 * i + 8), spread(high), second);
                }
                // `max(d2, big)` is `d2 > big ? d2 : big`, the portable step's update.
                let d2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
                big = _mm512_mask_max_pd(big, lanes, d2, big);
                // The rounded references, widened exactly (the portable step's `f64::from`).
                let load32 = |v: &[f32]| {
                    _mm512_cvtps_pd(_mm512_castps512_ps256(_mm512_maskz_loadu_ps(
                        u16::from(lanes),
                        v.as_ptr().add(i),
                    )))
                };
                let ux = _mm512_sub_pd(nx, load32(rx));
                let uy = _mm512_sub_pd(ny, load32(ry));
                let u2 = _mm512_add_pd(_mm512_mul_pd(ux, ux), _mm512_mul_pd(uy, uy));
                drift = _mm512_mask_max_pd(drift, lanes, u2, drift);
                sum = _mm512_mask_add_pd(sum, lanes, sum, _mm512_add_pd(nx, ny));
            }
            i += width;
            width = 8;
        }
        if stream {
            // The streamed lines are ordered before whatever this thread stores next (the pass's
            // hand-over of the group).
            _mm_sfence();
        }
        // Maxima of non-negative values: the same whatever the order (NaN steps never enter
        // them, as in the portable step; the sum, only tested for finiteness, catches those).
        (
            _mm512_reduce_max_pd(big),
            _mm512_reduce_max_pd(drift),
            _mm512_reduce_add_pd(sum),
        )
    }

    use std::arch::x86_64::{
        __m512i, _CMP_GT_OQ, _CMP_LT_OQ, _mm512_add_epi64, _mm512_add_pd, _mm512_and_si512,
        _mm512_cmp_pd_mask, _mm512_cmplt_epu64_mask, _mm512_i64gather_pd, _mm512_loadu_pd,
        _mm512_maskz_compress_epi64, _mm512_maskz_compress_pd, _mm512_maskz_loadu_epi64,
        _mm512_max_epu64, _mm512_min_epu64, _mm512_mul_pd, _mm512_permutex2var_pd,
        _mm512_reduce_max_epu64, _mm512_set1_epi64, _mm512_set1_pd, _mm512_setzero_si512,
        _mm512_slli_epi64, _mm512_srli_epi64, _mm512_storeu_epi64, _mm512_storeu_pd,
        _mm512_sub_epi64, _mm512_sub_pd,
    };

    use crate::kernels::{PAIR_BLOCK, PairBlock};

    /// The vector form of the portable gather-and-keep step: for each entry `[o, j]` of `pairs`
    /// the separation `pos[j] - pos[o]` and the entry are kept, in order at the
    /// front of the block's arrays, if the square is below `rc2`. Returns the number kept.
    ///
    /// Indices are clamped to `pos` before the gathers (so no gather can read outside it), and a
    /// list with an index outside `pos` panics, as indexing does in the portable path.
    ///
    /// Not inlined: inlined into the block loop of [`pair_entries`], the pass ran at 0.74 to 1.0
    /// of this speed (paper tissue, separate runs alternated).
    #[target_feature(enable = "avx512f,popcnt")]
    #[inline(never)]
    fn compact(pos: &[[f64; 2]], pairs: &[[u32; 2]], rc2: f64, block: &mut PairBlock) -> usize {
        assert!(
            pairs.len() <= PAIR_BLOCK,
            "a block holds at most PAIR_BLOCK entries"
        );
        if pairs.is_empty() {
            return 0;
        }
        assert!(!pos.is_empty(), "neighbour-list entries without positions");
        let points = pos.len() as u64;
        let base = pos.as_ptr().cast::<f64>();
        let low = _mm512_set1_epi64(0xffff_ffff);
        let top = _mm512_set1_epi64((points - 1) as i64);
        let rc2 = _mm512_set1_pd(rc2);
        let eight = _mm512_set1_epi64(8);
        let one = _mm512_set1_epi64(1);
        let mut widest: __m512i = _mm512_setzero_si512();
        let mut m = 0usize;
        let mut e = 0usize;
        while e < pairs.len() {
            let rest = pairs.len() - e;
            let lanes = tail_mask(rest);
            // SAFETY: the lanes set in `lanes` are entries e .. e + 8 that lie inside `pairs`
            // (one `[u32; 2]` is 8 bytes, one 64-bit lane); masked-off lanes are not read.
            let v = unsafe { _mm512_maskz_loadu_epi64(lanes, pairs.as_ptr().add(e).cast()) };
            let o = _mm512_and_si512(v, low);
            let j = _mm512_srli_epi64::<32>(v);
            widest = _mm512_max_epu64(widest, _mm512_max_epu64(o, j));
            // Offsets in f64 units of pos[o][0] and pos[j][0]: 2 * index, index <= points - 1.
            let o2 = _mm512_slli_epi64::<1>(_mm512_min_epu64(o, top));
            let j2 = _mm512_slli_epi64::<1>(_mm512_min_epu64(j, top));
            // SAFETY: every offset is 2 * i (x) or 2 * i + 1 (y, from `base + 1`) with
            // i < pos.len(), so each gathered f64 lies inside `pos`, a slice of 2 * pos.len()
            // f64s.
            let (xj, yj) = unsafe {
                (
                    _mm512_i64gather_pd::<8>(j2, base),
                    _mm512_i64gather_pd::<8>(j2, base.add(1)),
                )
            };
            // The owners of eight consecutive entries are usually two or three consecutive beads
            // (a bead has about four entries), and always within eight in the force pass's
            // padded group pairs (`kernels::GroupPairs`): then their positions come from one
            // window of eight beads loaded whole and permuted, instead of two more gathers.
            let first = pairs[e][0] as usize;
            let rel = _mm512_sub_epi64(o, _mm512_set1_epi64(first as i64));
            let in_window = _mm512_cmplt_epu64_mask(rel, eight) | !lanes == 0xff;
            let (xo, yo) = if in_window && first + 8 <= pos.len() {
                let rel2 = _mm512_slli_epi64::<1>(rel);
                // SAFETY: first + 8 <= pos.len(), so the 16 f64s of pos[first .. first + 8]
                // lie inside `pos`.
                let (w0, w1) = unsafe {
                    (
                        _mm512_loadu_pd(base.add(2 * first)),
                        _mm512_loadu_pd(base.add(2 * first + 8)),
                    )
                };
                (
                    _mm512_permutex2var_pd(w0, rel2, w1),
                    _mm512_permutex2var_pd(w0, _mm512_add_epi64(rel2, one), w1),
                )
            } else {
                // SAFETY: as for the partners' gathers above.
                unsafe {
                    (
                        _mm512_i64gather_pd::<8>(o2, base),
                        _mm512_i64gather_pd::<8>(o2, base.add(1)),
                    )
                }
            };
            let dx = _mm512_sub_pd(xj, xo);
            let dy = _mm512_sub_pd(yj, yo);
            let q = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
            // 0 < q < rc2: coincident beads (and padding, a bead with itself) have no force.
            let keep = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, rc2)
                & _mm512_cmp_pd_mask::<_CMP_GT_OQ>(q, _mm512_set1_pd(0.0))
                & lanes;
            // Masked-off lanes (indices 0, q = 0) are cleared by `lanes`.
            // SAFETY: m <= e < pairs.len() <= PAIR_BLOCK, so the eight lanes stored at m end at
            // most at PAIR_BLOCK + 7, inside arrays of PAIR_BLOCK + 8.
            unsafe {
                _mm512_storeu_pd(
                    block.dx.as_mut_ptr().add(m),
                    _mm512_maskz_compress_pd(keep, dx),
                );
                _mm512_storeu_pd(
                    block.dy.as_mut_ptr().add(m),
                    _mm512_maskz_compress_pd(keep, dy),
                );
                _mm512_storeu_epi64(
                    block.kept.as_mut_ptr().add(m).cast(),
                    _mm512_maskz_compress_epi64(keep, v),
                );
            }
            m += keep.count_ones() as usize;
            e += 8;
        }
        assert!(
            _mm512_reduce_max_epu64(widest) < points,
            "neighbour-list entry beyond the {points} packed positions"
        );
        m
    }
}

/// The AVX2 level: the portable code compiled for four-lane vectors (ring kernel, Euler step,
/// binning, list build), and the pair kernel's gather-and-keep step written with intrinsics
/// (AVX2 has no compression instruction, so the kept lanes are moved to the front by a
/// permutation looked up from the lanes' mask).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2 {
    shared_entry_points!("avx2,popcnt");

    use std::arch::x86_64::{
        __m256d, _CMP_GT_OQ, _CMP_LT_OQ, _mm_cmpeq_epi32, _mm_loadu_pd, _mm_loadu_ps,
        _mm_loadu_si128, _mm_set1_epi32, _mm_sfence, _mm_shuffle_epi8, _mm_storeu_si128,
        _mm_sub_pd, _mm_unpackhi_epi32, _mm_unpacklo_epi32, _mm256_add_pd, _mm256_and_pd,
        _mm256_andnot_pd, _mm256_castpd_ps, _mm256_castpd128_pd256, _mm256_castps_pd,
        _mm256_castsi256_pd, _mm256_cmp_pd, _mm256_cmpgt_epi64, _mm256_cvtepi32_epi64,
        _mm256_cvtpd_epi32, _mm256_cvtps_pd, _mm256_insertf128_pd, _mm256_loadu_pd,
        _mm256_loadu_si256, _mm256_max_pd, _mm256_movemask_pd, _mm256_mul_pd,
        _mm256_permute2f128_pd, _mm256_permutevar8x32_epi32, _mm256_permutevar8x32_ps,
        _mm256_set_epi64x, _mm256_set_m128i, _mm256_set1_epi64x, _mm256_set1_pd, _mm256_setzero_pd,
        _mm256_storeu_pd, _mm256_storeu_si256, _mm256_stream_pd, _mm256_sub_pd, _mm256_unpackhi_pd,
        _mm256_unpacklo_pd,
    };

    use crate::kernels::{PAIR_BLOCK, PairBlock};
    use crate::neighbour::{BinGrid, BoxGeometry, CANDIDATE_PAD, Candidates, NEAREST_MAGIC};

    #[target_feature(enable = "avx2,popcnt")]
    pub(super) fn bin_indices(x: &[f64], y: &[f64], grid: BinGrid, bins_of: &mut [u32]) {
        crate::neighbour::bin_indices(x, y, grid, bins_of);
    }

    /// For each mask of four lanes, the `_mm_shuffle_epi8` indices that move the set lanes (32
    /// bits each) to the front, in order (the rest zeroed).
    static COMPRESS32: [[u8; 16]; 16] = {
        let mut table = [[0x80u8; 16]; 16];
        let mut mask = 0;
        while mask < 16 {
            let (mut kept, mut lane) = (0, 0);
            while lane < 4 {
                if (mask >> lane) & 1 == 1 {
                    let mut byte = 0;
                    while byte < 4 {
                        table[mask][4 * kept + byte] = (4 * lane + byte) as u8;
                        byte += 1;
                    }
                    kept += 1;
                }
                lane += 1;
            }
            mask += 1;
        }
        table
    };

    /// The vector form of the portable candidate test (`neighbour::keep_candidates`), four
    /// candidates at a time (the last ones by masked loads): the same operations (the nearest box
    /// image by the same rounding trick), the kept lanes moved to `row[m..]` by permutations
    /// looked up from their mask.
    #[target_feature(enable = "avx2,popcnt")]
    fn keep_candidates(
        run: Candidates<'_>,
        (xi, yi, ci): (f64, f64, u32),
        box_: BoxGeometry,
        row_j: &mut [u32],
        row_s: &mut [[i32; 2]],
        mut m: usize,
    ) -> usize {
        let n = run.len;
        // Whole vectors of four from every e < n, a multiple of 4: e + 4 <= n + 3.
        let readable = n + CANDIDATE_PAD;
        assert!(
            run.x.len() >= readable
                && run.y.len() >= readable
                && run.cell.len() >= readable
                && run.bead.len() >= readable,
            "candidate run without its padding"
        );
        assert!(
            row_j.len() >= m + n + 8 && row_s.len() >= m + n + 8,
            "candidate rows too short"
        );
        let (xi, yi) = (_mm256_set1_pd(xi), _mm256_set1_pd(yi));
        let ci = _mm_set1_epi32(ci as i32);
        let side = _mm256_set1_pd(box_.side);
        let inv_side = _mm256_set1_pd(box_.inv_side);
        let r2 = _mm256_set1_pd(box_.r2);
        let magic = _mm256_set1_pd(NEAREST_MAGIC);
        let nearest = |v| _mm256_sub_pd(_mm256_add_pd(v, magic), magic);
        let lane_index = _mm256_set_epi64x(3, 2, 1, 0);
        let mut e = 0;
        while e < n {
            let rest = (n - e).min(4);
            // All ones in the lanes of candidates e .. e + rest.
            let lanes = _mm256_cmpgt_epi64(_mm256_set1_epi64x(rest as i64), lane_index);
            // SAFETY: e + 4 <= n + CANDIDATE_PAD, within every slice (checked above). The
            // lanes past the run read the padding, and `present` drops them.
            let (xj, yj, cj, j) = unsafe {
                (
                    _mm256_loadu_pd(run.x.as_ptr().add(e)),
                    _mm256_loadu_pd(run.y.as_ptr().add(e)),
                    _mm_loadu_si128(run.cell.as_ptr().add(e).cast()),
                    _mm_loadu_si128(run.bead.as_ptr().add(e).cast()),
                )
            };
            let ux = _mm256_sub_pd(xj, xi);
            let uy = _mm256_sub_pd(yj, yi);
            let kx = nearest(_mm256_mul_pd(ux, inv_side));
            let ky = nearest(_mm256_mul_pd(uy, inv_side));
            let dx = _mm256_sub_pd(ux, _mm256_mul_pd(side, kx));
            let dy = _mm256_sub_pd(uy, _mm256_mul_pd(side, ky));
            let q = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
            let same = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm_cmpeq_epi32(cj, ci)));
            let keep = _mm256_andnot_pd(same, _mm256_cmp_pd::<_CMP_LT_OQ>(q, r2));
            let present = _mm256_movemask_pd(_mm256_castsi256_pd(lanes));
            let mask = (_mm256_movemask_pd(keep) & present) as usize;
            // [kx, ky] as i32 in one 64-bit lane, kx in the low half (the layout of [i32; 2]).
            // k is a whole number far inside the i32 range for any position the run accepts
            // (|x| < 2^31 box sides), where the conversion is exact, as `as i32` is.
            let (kx, ky) = (_mm256_cvtpd_epi32(kx), _mm256_cvtpd_epi32(ky));
            let shift = _mm256_set_m128i(_mm_unpackhi_epi32(kx, ky), _mm_unpacklo_epi32(kx, ky));
            // SAFETY: m <= (m at entry) + e and the rows hold (m at entry) + n + 8 entries, so
            // the four lanes stored at m fit; each table row is 32 (16) readable bytes.
            unsafe {
                let order = _mm256_loadu_si256(COMPRESS[mask & 15].as_ptr().cast());
                let order32 = _mm_loadu_si128(COMPRESS32[mask & 15].as_ptr().cast());
                _mm_storeu_si128(
                    row_j.as_mut_ptr().add(m).cast(),
                    _mm_shuffle_epi8(j, order32),
                );
                _mm256_storeu_si256(
                    row_s.as_mut_ptr().add(m).cast(),
                    _mm256_permutevar8x32_epi32(shift, order),
                );
            }
            m += mask.count_ones() as usize;
            e += 4;
        }
        m
    }

    /// The vector form of the portable Euler step (`kernels::euler_chunk`, packing), four beads
    /// at a time: the same operations per bead; the tail by the portable code. (The portable
    /// code compiled for AVX2 stays scalar: the packed stores keep it from vectorising.) With
    /// `stream`, the packed positions are written by streaming stores where `packed` can be
    /// aligned to 32 bytes (a head of one bead by the portable code), then a store fence.
    #[target_feature(enable = "avx2,popcnt")]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn euler_chunk_packed(
        x: &mut [f64],
        y: &mut [f64],
        f: (&[f64], &[f64]),
        reference: (&[f32], &[f32]),
        scale: f64,
        mean: (f64, f64),
        packed: &mut [[f64; 2]],
        stream: bool,
    ) -> (f64, f64, f64) {
        // `moves` checks the slices' lengths (and the head's slicing panics before it if they
        // are short).
        let n = x.len();
        let (fx, fy) = f;
        let (rx, ry) = reference;
        let address = packed.as_ptr() as usize;
        if stream && address.is_multiple_of(16) && n > 0 {
            // One bead first if that aligns the rest to 32 bytes.
            let head = (address % 32 / 16).min(n);
            let first = crate::kernels::euler_chunk::<true>(
                &mut x[..head],
                &mut y[..head],
                (&fx[..head], &fy[..head]),
                (&rx[..head], &ry[..head]),
                scale,
                mean,
                &mut packed[..head],
            );
            let rest = moves::<true>(
                &mut x[head..],
                &mut y[head..],
                (&fx[head..], &fy[head..]),
                (&rx[head..], &ry[head..]),
                scale,
                mean,
                &mut packed[head..],
            );
            // The streamed lines are ordered before whatever this thread stores next (the
            // pass's hand-over of the group).
            _mm_sfence();
            let max = |a: f64, b: f64| if a > b { a } else { b };
            return (max(rest.0, first.0), max(rest.1, first.1), rest.2 + first.2);
        }
        moves::<false>(x, y, f, reference, scale, mean, packed)
    }

    /// [`euler_chunk_packed`]'s loop; with `STREAM` the packed positions, which must then be
    /// 32-byte aligned, are written by streaming stores.
    #[target_feature(enable = "avx2,popcnt")]
    #[inline]
    fn moves<const STREAM: bool>(
        x: &mut [f64],
        y: &mut [f64],
        (fx, fy): (&[f64], &[f64]),
        (rx, ry): (&[f32], &[f32]),
        scale: f64,
        mean: (f64, f64),
        packed: &mut [[f64; 2]],
    ) -> (f64, f64, f64) {
        let n = x.len();
        assert!(
            y.len() == n && fx.len() == n && fy.len() == n && rx.len() == n && ry.len() == n,
            "Euler chunk slices of different lengths"
        );
        assert_eq!(packed.len(), n, "packed positions of a different length");
        assert!(!STREAM || (packed.as_ptr() as usize).is_multiple_of(32));
        let scale_v = _mm256_set1_pd(scale);
        let (mx, my) = (_mm256_set1_pd(mean.0), _mm256_set1_pd(mean.1));
        let (mut big, mut drift, mut sum) = (
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
        );
        let whole = n - n % 4;
        for i in (0..whole).step_by(4) {
            // SAFETY: i + 4 <= whole <= n, the length of every slice (checked above); `packed`
            // holds 2 n f64s, so its 8 at 2 i fit too.
            unsafe {
                let load = |v: &[f64]| _mm256_loadu_pd(v.as_ptr().add(i));
                let dx = _mm256_mul_pd(scale_v, _mm256_sub_pd(load(fx), mx));
                let dy = _mm256_mul_pd(scale_v, _mm256_sub_pd(load(fy), my));
                let nx = _mm256_add_pd(load(x), dx);
                let ny = _mm256_add_pd(load(y), dy);
                _mm256_storeu_pd(x.as_mut_ptr().add(i), nx);
                _mm256_storeu_pd(y.as_mut_ptr().add(i), ny);
                // [x0 y0 | x2 y2] and [x1 y1 | x3 y3], then their halves in bead order.
                let (even, odd) = (_mm256_unpacklo_pd(nx, ny), _mm256_unpackhi_pd(nx, ny));
                let out = packed.as_mut_ptr().add(i).cast::<f64>();
                let (low, high) = (
                    _mm256_permute2f128_pd::<0x20>(even, odd),
                    _mm256_permute2f128_pd::<0x31>(even, odd),
                );
                if STREAM {
                    // 32-byte aligned: `packed` is (asserted above), and i is a multiple of 4.
                    _mm256_stream_pd(out, low);
                    _mm256_stream_pd(out.add(4), high);
                } else {
                    _mm256_storeu_pd(out, low);
                    _mm256_storeu_pd(out.add(4), high);
                }
                // `max(d2, big)` is `d2 > big ? d2 : big`, the portable step's update.
                let d2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
                big = _mm256_max_pd(d2, big);
                // The rounded references, widened exactly (the portable step's `f64::from`).
                let load32 = |v: &[f32]| _mm256_cvtps_pd(_mm_loadu_ps(v.as_ptr().add(i)));
                let ux = _mm256_sub_pd(nx, load32(rx));
                let uy = _mm256_sub_pd(ny, load32(ry));
                let u2 = _mm256_add_pd(_mm256_mul_pd(ux, ux), _mm256_mul_pd(uy, uy));
                drift = _mm256_max_pd(u2, drift);
                sum = _mm256_add_pd(sum, _mm256_add_pd(nx, ny));
            }
        }
        let tail = crate::kernels::euler_chunk::<true>(
            &mut x[whole..],
            &mut y[whole..],
            (&fx[whole..], &fy[whole..]),
            (&rx[whole..], &ry[whole..]),
            scale,
            mean,
            &mut packed[whole..],
        );
        let lanes = |v: __m256d| {
            let mut a = [0.0f64; 4];
            // SAFETY: `a` holds four f64s.
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
            a
        };
        // Maxima of non-negative values: the same whatever the order (NaN steps never enter
        // them, as in the portable step; the sum, only tested for finiteness, catches those).
        let max = |v: __m256d, t: f64| {
            lanes(v)
                .into_iter()
                .fold(t, |m, a| if a > m { a } else { m })
        };
        (
            max(big, tail.0),
            max(drift, tail.1),
            lanes(sum).into_iter().sum::<f64>() + tail.2,
        )
    }

    /// For each mask of four lanes, the `_mm256_permutevar8x32` indices that move the set lanes
    /// (64 bits each, two 32-bit halves) to the front, in order.
    static COMPRESS: [[i32; 8]; 16] = {
        let mut table = [[0i32; 8]; 16];
        let mut mask = 0;
        while mask < 16 {
            let (mut kept, mut lane) = (0, 0);
            while lane < 4 {
                if (mask >> lane) & 1 == 1 {
                    table[mask][2 * kept] = 2 * lane;
                    table[mask][2 * kept + 1] = 2 * lane + 1;
                    kept += 1;
                }
                lane += 1;
            }
            mask += 1;
        }
        table
    };

    /// The vector form of the portable gather-and-keep step (`kernels::compact_scalar`), four
    /// entries at a time: each entry's separation `pos[j] - pos[o]` (both coordinates in one
    /// two-lane subtraction, as the portable step's two) and the entry are kept, in
    /// order at the front of the block's arrays, if the square is below `rc2` and above 0.
    /// Returns the number kept. A block with an index past `pos` panics, as indexing does in the
    /// portable step.
    #[target_feature(enable = "avx2,popcnt")]
    #[inline(never)]
    fn compact(pos: &[[f64; 2]], pairs: &[[u32; 2]], rc2: f64, block: &mut PairBlock) -> usize {
        assert!(
            pairs.len() <= PAIR_BLOCK,
            "a block holds at most PAIR_BLOCK entries"
        );
        // One check for the whole block (a loop the compiler vectorises) instead of two per
        // entry: the list's fields are public, so its indices cannot be trusted.
        let widest = pairs.as_flattened().iter().copied().max().unwrap_or(0);
        assert!(
            pairs.is_empty() || (widest as usize) < pos.len(),
            "neighbour-list entry beyond the {} packed positions",
            pos.len()
        );
        let limit = _mm256_set1_pd(rc2);
        let zero = _mm256_setzero_pd();
        let whole = pairs.len() - pairs.len() % 4;
        let (out_dx, out_dy) = (block.dx.as_mut_ptr(), block.dy.as_mut_ptr());
        let out_kept = block.kept.as_mut_ptr().cast::<u64>();
        let mut m = 0usize;
        for (e, four) in pairs[..whole].chunks_exact(4).enumerate() {
            let d = |[o, j]: [u32; 2]| {
                // SAFETY: every index of `pairs` is below pos.len() (checked above), and each
                // pointer is that of a `[f64; 2]`, two readable f64s.
                unsafe {
                    let (pj, po) = (pos.get_unchecked(j as usize), pos.get_unchecked(o as usize));
                    _mm_sub_pd(_mm_loadu_pd(pj.as_ptr()), _mm_loadu_pd(po.as_ptr()))
                }
            };
            // [d0 | d2] and [d1 | d3]; unpacking them gives [dx0, dx1, dx2, dx3] and the dys.
            let a = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(d(four[0])), d(four[2]));
            let b = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(d(four[1])), d(four[3]));
            let dx = _mm256_unpacklo_pd(a, b);
            let dy = _mm256_unpackhi_pd(a, b);
            let q = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
            // 0 < q < rc2: coincident beads (and padding, a bead with itself) have no force.
            let keep = _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_LT_OQ>(q, limit),
                _mm256_cmp_pd::<_CMP_GT_OQ>(q, zero),
            );
            let mask = _mm256_movemask_pd(keep) as usize;
            // SAFETY: `mask` < 16 indexes the table; an `[i32; 8]` is 32 readable bytes, as are
            // the four 8-byte entries of `four`. m <= 4 * e < PAIR_BLOCK, so the four lanes
            // stored at m end at most at PAIR_BLOCK + 3, inside arrays of PAIR_BLOCK + 8.
            unsafe {
                let order = _mm256_loadu_si256(COMPRESS[mask & 15].as_ptr().cast());
                let front = |v: __m256d| {
                    _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(v), order))
                };
                let v = _mm256_loadu_si256(four.as_ptr().cast());
                _mm256_storeu_pd(out_dx.add(m), front(dx));
                _mm256_storeu_pd(out_dy.add(m), front(dy));
                _mm256_storeu_si256(
                    out_kept.add(m).cast(),
                    _mm256_permutevar8x32_epi32(v, order),
                );
            }
            debug_assert!(m <= 4 * e);
            m += mask.count_ones() as usize;
        }
        crate::kernels::compact_scalar_from(pos, &pairs[whole..], rc2, block, m)
    }
}
