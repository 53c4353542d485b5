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
        let (first, last) = (range.start, range.end - 1);
        let half_p = 0.5 * c.pressure * c.l0;
        // Bond terms (t, n) of bond b, d_b = r_b - r_{b+1}.
        let bond = |b: usize, next: usize| -> (f64, f64, f64, f64) {
            let dx = x[b] - x[next];
            let dy = y[b] - y[next];
            let l = (dx * dx + dy * dy).sqrt();
            let inv = 1.0 / l;
            let s = c.k_s * (l - c.l0) * inv;
            (s * dx, s * dy, -half_p * dy * inv, half_p * dx * inv)
        };
        // The bond entering the first bead is the ring's closing bond last -> first.
        let (mut tx_prev, mut ty_prev, mut nx_prev, mut ny_prev) = bond(last, first);
        for i in range {
            let next = if i == last { first } else { i + 1 };
            let (tx, ty, nx, ny) = bond(i, next);
            fx[i - base] = tx_prev - tx + nx_prev + nx + c.motility_x;
            fy[i - base] = ty_prev - ty + ny_prev + ny + c.motility_y;
            (tx_prev, ty_prev, nx_prev, ny_prev) = (tx, ty, nx, ny);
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

/// Adds the inter-cell pair forces of the beads `beads` to `fx`, `fy` (which hold exactly those
/// beads, starting at `beads.start`), using the entries of `list`.
///
/// Works in blocks of consecutive beads: gather the separations of all their entries and keep
/// (without branching) only those inside `rc_adh` - typically one in four, as the skin is wide -
/// then compute the force coefficients of the kept ones in a branch-free loop the compiler
/// vectorises (square root and division dominate the cost), then sum each bead's kept entries
/// in list order. Entries beyond the cut-off contribute exactly zero in [`PairLaw::force`], so
/// the sums equal those of the plain loop over all entries.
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
    let off = &list.offsets;
    let rc2 = law.rc_adh * law.rc_adh;
    let mut dxb = [0.0f64; PAIR_BLOCK];
    let mut dyb = [0.0f64; PAIR_BLOCK];
    let mut r2b = [0.0f64; PAIR_BLOCK];
    let mut sb = [0.0f64; PAIR_BLOCK];
    let mut ends = [0usize; PAIR_BLOCK];
    let mut i = beads.start;
    while i < beads.end {
        let e0 = off[i] as usize;
        let mut k = i;
        while k < beads.end && off[k + 1] as usize - e0 <= PAIR_BLOCK && k - i < PAIR_BLOCK {
            k += 1;
        }
        if k == i {
            // More entries than a block (never at sane densities): one bead on its own.
            let (mut sx, mut sy) = (0.0, 0.0);
            for e in list.entries(i) {
                let j = list.partner[e] as usize;
                let (gx, gy) =
                    law.force(x[j] - x[i] + list.shift_x[e], y[j] - y[i] + list.shift_y[e]);
                sx += gx;
                sy += gy;
            }
            fx[i - base] += sx;
            fy[i - base] += sy;
            i += 1;
            continue;
        }
        let mut m = 0;
        for b in i..k {
            let (xb, yb) = (x[b], y[b]);
            for e in off[b] as usize..off[b + 1] as usize {
                let j = list.partner[e] as usize;
                let dx = x[j] - xb + list.shift_x[e];
                let dy = y[j] - yb + list.shift_y[e];
                let r2 = dx * dx + dy * dy;
                dxb[m] = dx;
                dyb[m] = dy;
                r2b[m] = r2;
                m += usize::from(r2 < rc2 && r2 > 0.0);
            }
            ends[b - i] = m;
        }
        pair_coefficients(&r2b[..m], law, &mut sb[..m]);
        let mut t = 0;
        for b in i..k {
            let (mut sx, mut sy) = (0.0, 0.0);
            while t < ends[b - i] {
                sx += sb[t] * dxb[t];
                sy += sb[t] * dyb[t];
                t += 1;
            }
            fx[b - base] += sx;
            fy[b - base] += sy;
        }
        i = k;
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

/// Sums of `a` and of `b` (equal lengths) in fixed-size blocks summed in order, four interleaved
/// accumulators per block: the same bits for any number of threads.
#[must_use]
pub fn ordered_sum(a: &[f64], b: &[f64], block: usize) -> (f64, f64) {
    let partial: Vec<(f64, f64)> = a
        .par_chunks(block)
        .zip(b.par_chunks(block))
        .map(|(a, b)| (sum4(a), sum4(b)))
        .collect();
    partial
        .iter()
        .fold((0.0, 0.0), |acc, p| (acc.0 + p.0, acc.1 + p.1))
}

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
