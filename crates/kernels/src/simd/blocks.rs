//! The block pair kernel in AVX2 intrinsics, which the AVX-512 level runs too. A block's four
//! lanes sit in one 256-bit register per coordinate, each partner broadcast against them. (The portable Rust compiled for these
//! levels interleaves x and y and shuffles them back each partner.)
//!
//! The lanes are held in the order the unpacking of two packed-position vectors gives, beads
//! `[0, 2, 1, 3]` of the block, and a partner's sum is taken as the 128-bit halves' sum and then
//! its two lanes': `(g0 + g1) + (g2 + g3)` in bead order, as the portable code adds them
//! (`loops::blocks`). Every other operation is that code's, lane for lane, in the same order, so
//! the bits are too.

use std::arch::x86_64::{
    __m256d, _CMP_LT_OQ, _mm_add_pd, _mm_add_sd, _mm_cvtsd_f64, _mm_unpackhi_pd, _mm256_add_pd,
    _mm256_and_pd, _mm256_castpd256_pd128, _mm256_cmp_pd, _mm256_extractf128_pd, _mm256_loadu_pd,
    _mm256_movemask_pd, _mm256_mul_pd, _mm256_set1_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    _mm256_sub_pd, _mm256_unpackhi_pd, _mm256_unpacklo_pd,
};

use crate::loops::blocks::{BLOCK_LANES, BlockView, FAR};
use crate::loops::data::PairPotential;

/// Register lane `r` holds bead `LANE_BEAD[r]` of the block.
const LANE_BEAD: [usize; BLOCK_LANES] = [0, 2, 1, 3];

/// Where a step's partner forces go: into the group's forces for a mutual partner, else into a
/// spare, picked without a branch (a block's mutual partners come first, then its one-sided
/// ones, so a branch would mispredict once per block). The spares rotate over eight slots so
/// that consecutive one-sided partners do not wait on each other's writes.
struct Sinks {
    fx: *mut f64,
    fy: *mut f64,
    n: usize,
    spare: [[f64; 2]; 8],
    turn: usize,
}

impl Sinks {
    #[inline(always)]
    fn new(fx: &mut [f64], fy: &mut [f64]) -> Self {
        Self {
            n: fx.len().min(fy.len()),
            fx: fx.as_mut_ptr(),
            fy: fy.as_mut_ptr(),
            spare: [[0.0; 2]; 8],
            turn: 0,
        }
    }

    /// Subtracts `(gx, gy)` from sink `s` (a bead of the group, or past them: a spare).
    #[inline(always)]
    fn subtract(&mut self, s: u32, (gx, gy): (f64, f64)) {
        let s = s as usize;
        let into = s < self.n;
        self.turn = (self.turn + 1) & 7;
        let spare = &raw mut self.spare[self.turn];
        let tx = std::hint::select_unpredictable(into, self.fx.wrapping_add(s), spare.cast());
        let ty = std::hint::select_unpredictable(
            into,
            self.fy.wrapping_add(s),
            spare.cast::<f64>().wrapping_add(1),
        );
        // SAFETY: each points into its force slice (s < n, both slices borrowed mutably for
        // the life of `self`) or into the spare.
        unsafe {
            *tx -= gx;
            *ty -= gy;
        }
    }
}

/// The block's four lanes, in register order: its beads `[0, 2, 1, 3]`, padding lanes at [`FAR`].
#[inline(always)]
fn block_lanes(pos: &[[f64; 2]], first: usize, live: usize) -> ([f64; 4], [f64; 4]) {
    let (mut lx, mut ly) = ([FAR; BLOCK_LANES], [FAR; BLOCK_LANES]);
    for (r, &k) in LANE_BEAD.iter().enumerate() {
        if k < live {
            (lx[r], ly[r]) = (pos[first + k][0], pos[first + k][1]);
        }
    }
    (lx, ly)
}

/// The block's lanes in two registers (see [`block_lanes`]); a whole block by two loads and two
/// unpacks.
#[target_feature(enable = "avx2,popcnt")]
#[inline]
fn load_lanes(pos: &[[f64; 2]], first: usize, live: usize) -> (__m256d, __m256d) {
    if live == BLOCK_LANES {
        let p = &pos[first..first + BLOCK_LANES];
        // SAFETY: `p` holds four points, eight f64, read as two vectors of four.
        let (lo, hi) = unsafe {
            (
                _mm256_loadu_pd(p.as_ptr().cast()),
                _mm256_loadu_pd(p.as_ptr().add(2).cast()),
            )
        };
        // [x0 y0 x1 y1], [x2 y2 x3 y3] -> [x0 x2 x1 x3], [y0 y2 y1 y3].
        (_mm256_unpacklo_pd(lo, hi), _mm256_unpackhi_pd(lo, hi))
    } else {
        let (lx, ly) = block_lanes(pos, first, live);
        // SAFETY: four f64 each.
        unsafe { (_mm256_loadu_pd(lx.as_ptr()), _mm256_loadu_pd(ly.as_ptr())) }
    }
}

/// Adds the block's accumulators (register order) to its beads.
#[target_feature(enable = "avx2,popcnt")]
#[inline]
fn add_to_block(
    (fx, fy): (&mut [f64], &mut [f64]),
    at: usize,
    live: usize,
    (ax, ay): (__m256d, __m256d),
) {
    let (mut x, mut y) = ([0.0; BLOCK_LANES], [0.0; BLOCK_LANES]);
    // SAFETY: four f64 each.
    unsafe {
        _mm256_storeu_pd(x.as_mut_ptr(), ax);
        _mm256_storeu_pd(y.as_mut_ptr(), ay);
    }
    for (r, &k) in LANE_BEAD.iter().enumerate() {
        if k < live {
            fx[at + k] += x[r];
            fy[at + k] += y[r];
        }
    }
}

/// `(r0 + r2) + (r1 + r3)` of the register lanes: `(g0 + g1) + (g2 + g3)` in bead order.
#[target_feature(enable = "avx2,popcnt")]
#[inline]
fn horizontal_sum(v: __m256d) -> f64 {
    let s = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
    _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)))
}

/// [`crate::loops::blocks::block_pairs`] in AVX2, which the AVX-512 level runs too (four lanes
/// are what a block has; two partners in one eight-lane register measured slower, as more of
/// them are computed).
#[target_feature(enable = "avx2,popcnt")]
pub(super) fn block_pairs_avx2<L: PairPotential>(
    pos: &[[f64; 2]],
    blocks: BlockView<'_>,
    law: &L,
    base: usize,
    (fx, fy): (&mut [f64], &mut [f64]),
) {
    blocks.check();
    let rc2 = _mm256_set1_pd(law.cutoff() * law.cutoff());
    let BlockView {
        first,
        live,
        offsets,
        partners,
        sinks,
    } = blocks;
    for (b, (&first, &live)) in first.iter().zip(live).enumerate() {
        let (first, live) = (first as usize, live as usize);
        let (bx, by) = load_lanes(pos, first, live);
        let (mut ax, mut ay) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut sink = Sinks::new(fx, fy);
        let entries = offsets[2 * b] as usize..offsets[2 * b + 2] as usize;
        for (&j, &s) in partners[entries.clone()].iter().zip(&sinks[entries]) {
            let p = pos[j as usize];
            let dx = _mm256_sub_pd(_mm256_set1_pd(p[0]), bx);
            let dy = _mm256_sub_pd(_mm256_set1_pd(p[1]), by);
            let q = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
            let inside = _mm256_cmp_pd::<_CMP_LT_OQ>(q, rc2);
            if _mm256_movemask_pd(inside) == 0 {
                continue;
            }
            let mut qs = [0.0; 4];
            // SAFETY: four f64.
            unsafe { _mm256_storeu_pd(qs.as_mut_ptr(), q) };
            let cs = law.coefficients(qs);
            // SAFETY: four f64.
            let c = _mm256_and_pd(unsafe { _mm256_loadu_pd(cs.as_ptr()) }, inside);
            let (gx, gy) = (_mm256_mul_pd(c, dx), _mm256_mul_pd(c, dy));
            ax = _mm256_add_pd(ax, gx);
            ay = _mm256_add_pd(ay, gy);
            sink.subtract(s, (horizontal_sum(gx), horizontal_sum(gy)));
        }
        add_to_block((fx, fy), first - base, live, (ax, ay));
    }
}
