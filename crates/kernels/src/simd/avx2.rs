//! The AVX2 level: the portable code compiled for four-lane vectors (ring kernel, binning, list
//! build), and the Euler step and the list build's candidate test written with intrinsics (AVX2
//! has no compression instruction, so the kept lanes are moved to the front by a permutation
//! looked up from the lanes' mask).

shared_entry_points!("avx2,popcnt");

use std::arch::x86_64::{
    __m256d, _CMP_LT_OQ, _mm_cmpeq_epi32, _mm_loadu_ps, _mm_loadu_si128, _mm_set1_epi32,
    _mm_sfence, _mm_shuffle_epi8, _mm_storeu_si128, _mm_unpackhi_epi32, _mm_unpacklo_epi32,
    _mm256_add_pd, _mm256_andnot_pd, _mm256_castsi256_pd, _mm256_cmp_pd, _mm256_cmpgt_epi64,
    _mm256_cvtepi32_epi64, _mm256_cvtpd_epi32, _mm256_cvtps_pd, _mm256_loadu_pd,
    _mm256_loadu_si256, _mm256_max_pd, _mm256_movemask_pd, _mm256_mul_pd, _mm256_permute2f128_pd,
    _mm256_permutevar8x32_epi32, _mm256_set_epi64x, _mm256_set_m128i, _mm256_set1_epi64x,
    _mm256_set1_pd, _mm256_setzero_pd, _mm256_storeu_pd, _mm256_storeu_si256, _mm256_stream_pd,
    _mm256_sub_pd, _mm256_unpackhi_pd, _mm256_unpacklo_pd,
};

use crate::loops::bins::{BinGrid, BoxGeometry, CANDIDATE_PAD, Candidates, NEAREST_MAGIC};

#[target_feature(enable = "avx2,popcnt")]
pub(super) fn bin_indices(x: &[f64], y: &[f64], grid: BinGrid, bins_of: &mut [u32]) {
    crate::loops::bins::bin_indices(x, y, grid, bins_of);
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
pub(super) fn euler_chunk_packed(
    (x, y): (&mut [f64], &mut [f64]),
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
        let first = crate::loops::portable::euler_chunk::<true>(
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
    let tail = crate::loops::portable::euler_chunk::<true>(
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

/// The block pair kernel of this level (`super::blocks`).
#[target_feature(enable = "avx2,popcnt")]
pub(super) fn block_pairs<L: crate::loops::data::PairPotential>(
    pos: &[[f64; 2]],
    blocks: crate::loops::blocks::BlockView<'_>,
    law: &L,
    base: usize,
    forces: (&mut [f64], &mut [f64]),
) {
    super::blocks::block_pairs_avx2(pos, blocks, law, base, forces);
}
