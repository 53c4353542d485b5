shared_entry_points!("avx512f,popcnt");

use crate::loops::bins::{Bead, BinGrid, BoxGeometry, Candidates, NEAREST_MAGIC};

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
        __m512d, _MM_FROUND_NO_EXC, _MM_FROUND_TO_NEG_INF, _mm256_add_epi32, _mm256_mullo_epi32,
        _mm256_set1_epi32, _mm256_storeu_si256, _mm512_cvttpd_epi32, _mm512_div_pd,
        _mm512_loadu_pd, _mm512_max_pd, _mm512_min_pd, _mm512_mul_pd, _mm512_roundscale_pd,
        _mm512_set1_pd, _mm512_setzero_pd, _mm512_sub_pd,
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
    crate::loops::bins::bin_indices(&x[whole..], &y[whole..], grid, &mut bins_of[whole..]);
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
    crate::loops::bins::gather_beads(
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
        _CMP_LT_OQ, _mm256_storeu_si256, _mm512_add_pd, _mm512_castsi512_si256, _mm512_cmp_pd_mask,
        _mm512_cmpneq_epi64_mask, _mm512_cvtepi64_epi32, _mm512_cvtepu32_epi64, _mm512_cvtpd_epi32,
        _mm512_maskz_compress_epi64, _mm512_maskz_loadu_epi32, _mm512_maskz_loadu_pd,
        _mm512_mul_pd, _mm512_or_si512, _mm512_set1_epi64, _mm512_set1_pd, _mm512_slli_epi64,
        _mm512_storeu_si512, _mm512_sub_pd,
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
pub(super) fn euler_chunk_packed(
    (x, y): (&mut [f64], &mut [f64]),
    f: (&[f64], &[f64]),
    reference: (&[f32], &[f32]),
    scale: f64,
    mean: (f64, f64),
    packed: &mut [[f64; 2]],
    stream: bool,
) -> (f64, f64, f64) {
    use std::arch::x86_64::{
        _mm_sfence, _mm512_add_pd, _mm512_castps512_ps256, _mm512_cvtps_pd, _mm512_mask_add_pd,
        _mm512_mask_max_pd, _mm512_mask_storeu_pd, _mm512_maskz_loadu_pd, _mm512_maskz_loadu_ps,
        _mm512_mul_pd, _mm512_permutex2var_pd, _mm512_reduce_add_pd, _mm512_reduce_max_pd,
        _mm512_set_epi64, _mm512_set1_pd, _mm512_setzero_pd, _mm512_stream_pd, _mm512_sub_pd,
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
            let spread = |m: u8| (0..4).fold(0u8, |acc, b| acc | (((m >> b) & 1) * 3) << (2 * b));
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

/// The block pair kernel of this level: the AVX2 code of `super::blocks`.
#[target_feature(enable = "avx512f,popcnt")]
pub(super) fn block_pairs<L: crate::loops::data::PairPotential>(
    pos: &[[f64; 2]],
    blocks: crate::loops::blocks::BlockView<'_>,
    law: &L,
    base: usize,
    forces: (&mut [f64], &mut [f64]),
) {
    super::blocks::block_pairs_avx2(pos, blocks, law, base, forces);
}
