//! The portable loops of the kernels: the ring kernel, the per-entry pair kernel over the full
//! list (the reference of the block kernel's tests), the force coefficients and the Euler step.
//! The vector levels ([`crate::simd`]) compile the same Rust for their target features or replace
//! a step with intrinsics that give the same bits.

use crate::loops::data::{
    BondTerms, PAIR_BLOCK, PairBlock, PairPotential, RingConstants, RingLayout, RingPositions,
};

/// [`ring_forces_range`] with `positions` (`(x, y)` slices or packed pairs) holding, like `fx`,
/// `fy`, exactly the beads of `cells`.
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

/// Euler update of one chunk with its statistics, four lanes at a time so the compiler keeps
/// the running maxima in vector registers; with `PACK`, the new positions also go into
/// `packed` as `[x, y]` (which then holds exactly the chunk's beads). The drift is measured from
/// the list's rounded references ([`NeighbourList::ref32_x`](crate::neighbour::NeighbourList::ref32_x)).
#[inline(always)]
pub fn euler_chunk<const PACK: bool>(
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

/// The per-entry pair kernel over `entries` (`[owner, partner]`, bead `base` first in `fx`,
/// `fy`), block by block: the separations gathered and those with squared separation below the
/// cut-off kept at the front of the block's arrays without a branch (coincident beads have no
/// force), their coefficients computed, and each kept entry's force added to its owner in order.
#[inline(always)]
pub(crate) fn pair_entries<L: PairPotential>(
    pos: &[[f64; 2]],
    entries: &[[u32; 2]],
    law: &L,
    base: usize,
    block: &mut PairBlock,
    (fx, fy): (&mut [f64], &mut [f64]),
) {
    let rc2 = law.cutoff() * law.cutoff();
    for chunk in entries.chunks(PAIR_BLOCK) {
        let PairBlock { dx, dy, s, kept } = block;
        let mut m = 0;
        for &[o, j] in chunk {
            let (pj, po) = (pos[j as usize], pos[o as usize]);
            let (x, y) = (pj[0] - po[0], pj[1] - po[1]);
            let q = x * x + y * y;
            // m < PAIR_BLOCK always; the mask (a power of two) lets the compiler drop the checks.
            let slot = m & (PAIR_BLOCK - 1);
            (dx[slot], dy[slot], kept[slot]) = (x, y, [o, j]);
            m += usize::from((q < rc2) & (q > 0.0));
        }
        pair_coefficients(&dx[..m], &dy[..m], law, &mut s[..m]);
        for k in 0..m {
            let (c, [o, _]) = (s[k], kept[k]);
            let o = o as usize - base;
            fx[o] += c * dx[k];
            fy[o] += c * dy[k];
        }
    }
}

/// `s = f(r) / r` for separations `d = (dx, dy)` with `0 <= |d|^2 < rc_adh^2`, so that the force
/// on bead i is `s d`: [`PairLaw::coefficient`], the law's one formula, over a block.
#[inline(always)]
pub(crate) fn pair_coefficients<L: PairPotential>(dx: &[f64], dy: &[f64], law: &L, s: &mut [f64]) {
    for ((s, &x), &y) in s.iter_mut().zip(dx).zip(dy) {
        *s = law.coefficient(x * x + y * y);
    }
}

/// Sum of `v` with four interleaved accumulators (a fixed order, vectorisable).
pub(crate) fn sum4(v: &[f64]) -> f64 {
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
