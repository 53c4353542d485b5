//! Force kernels: plain functions over slices, callable without a `World`.
//!
//! Every formula here is written out in `docs/model.md` section 2. Positions are unwrapped
//! (see [`crate::geometry`]); the only place the periodic box enters is the per-entry image shift
//! that the neighbour list stores for each inter-cell pair.
//!
//! The kernels are *gathers*: each bead's force is summed by the thread that owns that bead, in a
//! fixed order (ring neighbours, then the bead's neighbour-list entries in list order). That makes
//! the result bit-identical for any number of threads.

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
    /// Motility force on every bead of the cell, x component (`F_mot cos theta`).
    pub motility_x: f64,
    /// Motility force on every bead of the cell, y component (`F_mot sin theta`).
    pub motility_y: f64,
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

/// Intracellular force of Eq. 1 plus the motility force, for the cells `cells`, written (not
/// added) into `fx`, `fy`, which hold the forces of exactly those cells' beads (the slice starts at
/// the first bead of `cells.start`).
///
/// With bond `b` joining bead `b` to bead `b + 1` and `d_b = r_b - r_{b+1}`, `l_b = |d_b|`, bond `b`
/// contributes the spring term `t_b = K_s (l_b - l0) d_b / l_b` (`-t_b` on bead `b`, `+t_b` on bead
/// `b + 1`) and the pressure term `n_b = (P l0 / 2) (-d_b.y, d_b.x) / l_b` on both beads.
pub fn ring_forces_range(
    x: &[f64],
    y: &[f64],
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    cells: std::ops::Range<usize>,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let base = layout.starts[cells.start] as usize;
    for a in cells {
        let c = constants[a];
        let range = layout.range(a);
        let (xs, ys) = (&x[range.clone()], &y[range.clone()]);
        let (fxs, fys) = (
            &mut fx[range.start - base..range.end - base],
            &mut fy[range.start - base..range.end - base],
        );
        let half_p = 0.5 * c.pressure * c.l0;
        // Bond terms (t, n) of the bond from (xb, yb) to (xn, yn), d = r_b - r_next.
        let bond = |xb: f64, yb: f64, xn: f64, yn: f64| -> (f64, f64, f64, f64) {
            let (dx, dy) = (xb - xn, yb - yn);
            let l = (dx * dx + dy * dy).sqrt();
            let inv = 1.0 / l;
            let s = c.k_s * (l - c.l0) * inv;
            (s * dx, s * dy, -half_p * dy * inv, half_p * dx * inv)
        };
        let m = xs.len();
        // The bond entering the first bead is the ring's closing bond last -> first.
        let mut prev = bond(xs[m - 1], ys[m - 1], xs[0], ys[0]);
        let next_x = xs[1..].iter().chain(std::iter::once(&xs[0]));
        let next_y = ys[1..].iter().chain(std::iter::once(&ys[0]));
        for ((((&xb, &yb), (&xn, &yn)), fxb), fyb) in xs
            .iter()
            .zip(ys)
            .zip(next_x.zip(next_y))
            .zip(fxs.iter_mut())
            .zip(fys.iter_mut())
        {
            let cur = bond(xb, yb, xn, yn);
            *fxb = prev.0 - cur.0 + prev.2 + cur.2 + c.motility_x;
            *fyb = prev.1 - cur.1 + prev.3 + cur.3 + c.motility_y;
            prev = cur;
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
        .for_each(|(cells, fx, fy)| ring_forces_range(x, y, layout, constants, cells, fx, fy));
}

/// Entries handled per block by [`pair_forces_range`] (fits in L1 with its three buffers).
const PAIR_BLOCK: usize = 512;
const _: () = assert!(PAIR_BLOCK.is_power_of_two());

/// Every force of the step in one parallel pass over the cell groups: ring and motility forces
/// ([`ring_forces_range`]) written, then pair forces ([`pair_forces_range`]) added, for the beads
/// of each group. Returns the total force on all beads, summed per group ([`sum4`] order) and then
/// over groups in order, so it is the same for any number of threads. One parallel region per call
/// instead of one per kernel: waking the worker threads costs more than a small kernel does.
#[allow(clippy::too_many_arguments)]
pub fn all_forces(
    x: &[f64],
    y: &[f64],
    layout: RingLayout<'_>,
    constants: &[RingConstants],
    groups: &[std::ops::Range<usize>],
    list: &NeighbourList,
    law: &PairLaw,
    fx: &mut [f64],
    fy: &mut [f64],
) -> (f64, f64) {
    let pieces = split_by_groups(layout, groups, fx, fy);
    let partial: Vec<(f64, f64)> = pieces
        .into_par_iter()
        .map(|(cells, fx, fy)| {
            let beads = layout.starts[cells.start] as usize..layout.starts[cells.end] as usize;
            ring_forces_range(x, y, layout, constants, cells, fx, fy);
            pair_forces_range(x, y, list, law, beads, fx, fy);
            (sum4(fx), sum4(fy))
        })
        .collect();
    partial
        .iter()
        .fold((0.0, 0.0), |acc, p| (acc.0 + p.0, acc.1 + p.1))
}

/// Adds the inter-cell pair forces of the beads `beads` to `fx`, `fy` (which hold exactly those
/// beads, starting at `beads.start`), using the entries of `list`.
///
/// Works in blocks of list entries, every loop with a trip count that does not depend on how many
/// entries a bead has (a bead has a handful, so per-bead loops would mispredict their exit every
/// bead): gather the separations of the block's entries and keep, without branching, only those
/// inside `rc_adh` (typically one in three, as the skin is wide); compute the force coefficients of
/// the kept ones in a branch-free loop the compiler vectorises; add each kept entry's force to its
/// bead, in list order. Entries beyond the cut-off contribute exactly zero in [`PairLaw::force`].
/// The order of additions on a bead is fixed by the list alone, so the result is the same for any
/// chunking of the beads and any number of threads.
pub fn pair_forces_range(
    x: &[f64],
    y: &[f64],
    list: &NeighbourList,
    law: &PairLaw,
    beads: std::ops::Range<usize>,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    let base = beads.start;
    let rc2 = law.rc_adh * law.rc_adh;
    let mut dxb = [0.0f64; PAIR_BLOCK];
    let mut dyb = [0.0f64; PAIR_BLOCK];
    let mut r2b = [0.0f64; PAIR_BLOCK];
    let mut sb = [0.0f64; PAIR_BLOCK];
    let mut ob = [0u32; PAIR_BLOCK];
    let first = list.offsets[beads.start] as usize;
    let last = list.offsets[beads.end] as usize;
    let mut e0 = first;
    while e0 < last {
        let e1 = (e0 + PAIR_BLOCK).min(last);
        let mut m = 0;
        let entries = (
            &list.owner[e0..e1],
            &list.partner[e0..e1],
            &list.shift_x[e0..e1],
            &list.shift_y[e0..e1],
        );
        for (((&o, &j), &shx), &shy) in entries
            .0
            .iter()
            .zip(entries.1)
            .zip(entries.2)
            .zip(entries.3)
        {
            let (o, j) = (o as usize, j as usize);
            let dx = x[j] - x[o] + shx;
            let dy = y[j] - y[o] + shy;
            let r2 = dx * dx + dy * dy;
            // m < PAIR_BLOCK always; the mask (a power of two) lets the compiler drop the checks.
            let slot = m & (PAIR_BLOCK - 1);
            dxb[slot] = dx;
            dyb[slot] = dy;
            r2b[slot] = r2;
            ob[slot] = o as u32;
            m += usize::from(r2 < rc2 && r2 > 0.0);
        }
        pair_coefficients(&r2b[..m], law, &mut sb[..m]);
        for (((&o, &s), &dx), &dy) in ob[..m].iter().zip(&sb[..m]).zip(&dxb[..m]).zip(&dyb[..m]) {
            let o = o as usize - base;
            fx[o] += s * dx;
            fy[o] += s * dy;
        }
        e0 = e1;
    }
}

/// `s = f(r) / r` for squared separations `0 < r2 < rc_adh^2`, so that the force on bead i is
/// `s d`; the same operations as [`PairLaw::force`], without branches.
#[inline(always)]
fn pair_coefficients(r2: &[f64], law: &PairLaw, s: &mut [f64]) {
    let (k_rep, rc_rep, k_adh, rc_adh) = (law.k_rep, law.rc_rep, law.k_adh, law.rc_adh);
    for t in 0..s.len() {
        let r = r2[t].sqrt();
        let rep = -k_rep * (rc_rep - r);
        let adh = k_adh * (rc_adh - r);
        let mag = if r < rc_rep { rep } else { adh };
        s[t] = mag / r;
    }
}

/// Pair forces of all beads in parallel chunks; bit-identical to [`pair_forces_range`] over all
/// beads, whatever the chunking, because each bead's sum is formed by one thread in list order.
pub fn pair_forces(
    x: &[f64],
    y: &[f64],
    list: &NeighbourList,
    law: &PairLaw,
    chunk: usize,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    fx.par_chunks_mut(chunk)
        .zip(fy.par_chunks_mut(chunk))
        .enumerate()
        .for_each(|(k, (fx, fy))| {
            let start = k * chunk;
            pair_forces_range(x, y, list, law, start..start + fx.len(), fx, fy);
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
