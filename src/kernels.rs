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

/// Adds the inter-cell pair forces of the beads `beads` to `fx`, `fy` (which hold exactly those
/// beads, starting at `beads.start`), using the entries of `list`.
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
    for i in beads {
        let (xi, yi) = (x[i], y[i]);
        let (mut sx, mut sy) = (0.0, 0.0);
        for e in list.entries(i) {
            let j = list.partner[e] as usize;
            let (gx, gy) = law.force(x[j] - xi + list.shift_x[e], y[j] - yi + list.shift_y[e]);
            sx += gx;
            sy += gy;
        }
        fx[i - base] += sx;
        fy[i - base] += sy;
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

/// Sum over `0..len` of `term(i)` in fixed-size blocks summed in order: the same bits for any
/// number of threads.
pub fn ordered_sum<F>(len: usize, block: usize, term: F) -> (f64, f64)
where
    F: Fn(usize) -> (f64, f64) + Sync,
{
    let blocks = len.div_ceil(block);
    let partial: Vec<(f64, f64)> = (0..blocks)
        .into_par_iter()
        .map(|b| {
            let mut s = (0.0, 0.0);
            for i in b * block..((b + 1) * block).min(len) {
                let t = term(i);
                s.0 += t.0;
                s.1 += t.1;
            }
            s
        })
        .collect();
    partial
        .iter()
        .fold((0.0, 0.0), |acc, p| (acc.0 + p.0, acc.1 + p.1))
}
