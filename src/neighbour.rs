//! Neighbour search: a cell list (square bins at least as wide as the list radius) used to build a
//! Verlet list of inter-cell bead pairs within `rc_adh + skin`.
//!
//! The list is rebuilt when some bead has moved more than half the skin since the last build, so
//! every pair that can come within `rc_adh` between builds is in the list. Beads rattle at the
//! published time step (up to ~0.08 per step, `docs/model.md` section 7), so the skin is wide
//! (default 0.2) and the list holds a few entries per bead.
//!
//! The list is *full*: a pair appears under both of its beads, with opposite image shifts, so the
//! force kernel can gather each bead's force without writing to another bead. Entries are ordered
//! by bin traversal, which depends only on the positions, never on the number of threads.

use rayon::prelude::*;

/// A full Verlet list in compressed-row form.
#[derive(Clone, Debug, Default)]
pub struct NeighbourList {
    /// `offsets[i] .. offsets[i + 1]` are the entries of bead `i`.
    pub offsets: Vec<u32>,
    /// The partner bead of each entry.
    pub partner: Vec<u32>,
    /// The bead each entry belongs to (`owner[e] = i` for `e` in `entries(i)`), so kernels can
    /// loop over entries without a loop per bead.
    pub owner: Vec<u32>,
    /// Image shift added to the unwrapped `x[j] - x[i]` of each entry (a multiple of the box side).
    pub shift_x: Vec<f64>,
    /// Image shift added to the unwrapped `y[j] - y[i]`.
    pub shift_y: Vec<f64>,
    /// Positions at the last build, to measure drift.
    pub ref_x: Vec<f64>,
    /// Positions at the last build.
    pub ref_y: Vec<f64>,
    /// Number of builds so far.
    pub builds: u64,
}

impl NeighbourList {
    /// Entry indices of bead `i`.
    #[inline(always)]
    #[must_use]
    pub fn entries(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i] as usize..self.offsets[i + 1] as usize
    }

    /// Number of entries (twice the number of pairs).
    #[must_use]
    pub fn len(&self) -> usize {
        self.partner.len()
    }

    /// Whether the list holds no pair.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.partner.is_empty()
    }
}

/// Square bins over a periodic box, rebuilt from scratch by a counting sort.
#[derive(Clone, Debug, Default)]
pub struct CellList {
    /// Bins per side.
    pub bins: usize,
    /// Bin side (length), `>=` the requested radius.
    pub width: f64,
    /// `start[b] .. start[b + 1]` index `order` for the beads in bin `b`.
    pub start: Vec<u32>,
    /// Bead indices sorted by bin (stable: increasing index within a bin).
    pub order: Vec<u32>,
    bin_of: Vec<u32>,
    /// The distinct bins of each bin's 3x3 neighbourhood (9, or fewer with < 3 bins a side),
    /// recomputed only when the number of bins changes.
    stencils: Vec<([u32; 9], u8)>,
}

impl CellList {
    /// Sorts the beads into bins of width at least `radius` over a box of side `side`.
    ///
    /// Positions may be unwrapped; they are wrapped into `[0, side)` for binning only.
    pub fn build(&mut self, x: &[f64], y: &[f64], side: f64, radius: f64) {
        let bins = ((side / radius).floor() as usize).max(1);
        if bins != self.bins || self.stencils.len() != bins * bins {
            self.bins = bins;
            self.build_stencils();
        }
        self.width = side / bins as f64;
        let inv = 1.0 / self.width;
        let bin_coord = |v: f64| -> usize {
            let w = v - side * (v / side).floor();
            ((w * inv) as usize).min(bins - 1)
        };
        self.bin_of.clear();
        self.bin_of
            .extend((0..x.len()).map(|i| (bin_coord(y[i]) * bins + bin_coord(x[i])) as u32));
        self.start.clear();
        self.start.resize(bins * bins + 1, 0);
        for &b in &self.bin_of {
            self.start[b as usize + 1] += 1;
        }
        for b in 0..bins * bins {
            self.start[b + 1] += self.start[b];
        }
        let mut fill = self.start.clone();
        self.order.clear();
        self.order.resize(x.len(), 0);
        for (i, &b) in self.bin_of.iter().enumerate() {
            let slot = &mut fill[b as usize];
            self.order[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    /// The distinct bins of the 3x3 neighbourhood of every bin.
    fn build_stencils(&mut self) {
        let n = self.bins as isize;
        self.stencils.clear();
        for b in 0..self.bins * self.bins {
            let (bx, by) = ((b % self.bins) as isize, (b / self.bins) as isize);
            let mut s = ([0u32; 9], 0u8);
            for oy in -1..=1 {
                for ox in -1..=1 {
                    let nb = ((by + oy).rem_euclid(n) * n + (bx + ox).rem_euclid(n)) as u32;
                    if !s.0[..s.1 as usize].contains(&nb) {
                        s.0[s.1 as usize] = nb;
                        s.1 += 1;
                    }
                }
            }
            self.stencils.push(s);
        }
    }

    /// The distinct bins of the 3x3 neighbourhood of bin `b`.
    fn stencil(&self, b: usize) -> &[u32] {
        let (bins, count) = &self.stencils[b];
        &bins[..*count as usize]
    }
}

/// Nearest integer (ties to even) for `|v| < 2^51`, without a libm call on baseline x86-64: adding
/// and subtracting 1.5 * 2^52 rounds in the floating-point unit. Exactly odd: `-v -> -result`.
#[inline(always)]
fn nearest_integer(v: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    (v + MAGIC) - MAGIC
}

/// One chunk's share of a list build: counts per bead, partners, shifts.
type ChunkEntries = (Vec<u32>, Vec<u32>, Vec<f64>, Vec<f64>);

/// Rebuilds `list` with every pair of beads of different cells closer than `radius` (minimum image
/// in the periodic box of side `side`). Requires `side >= 2 * radius` so the minimum image is
/// unique within the radius.
pub fn build_verlet_list(
    list: &mut NeighbourList,
    cells: &mut CellList,
    x: &[f64],
    y: &[f64],
    cell_of: &[u32],
    side: f64,
    radius: f64,
) {
    assert!(
        side >= 2.0 * radius,
        "box side {side} is below twice the list radius {radius}"
    );
    cells.build(x, y, side, radius);
    let r2 = radius * radius;
    let inv_side = 1.0 / side;
    let n = x.len();
    const CHUNK: usize = 2048;
    let cells_ref = &*cells;
    let per_chunk: Vec<ChunkEntries> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut counts = Vec::with_capacity(CHUNK);
            let (mut partner, mut sx, mut sy) = (Vec::new(), Vec::new(), Vec::new());
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                let before = partner.len();
                let (xi, yi, ci) = (x[i], y[i], cell_of[i]);
                for &b in cells_ref.stencil(cells_ref.bin_of[i] as usize) {
                    let b = b as usize;
                    let slots = cells_ref.start[b] as usize..cells_ref.start[b + 1] as usize;
                    for &j in &cells_ref.order[slots] {
                        let j = j as usize;
                        if cell_of[j] == ci {
                            continue;
                        }
                        let (ux, uy) = (x[j] - xi, y[j] - yi);
                        let shx = -side * nearest_integer(ux * inv_side);
                        let shy = -side * nearest_integer(uy * inv_side);
                        let (dx, dy) = (ux + shx, uy + shy);
                        if dx * dx + dy * dy < r2 {
                            partner.push(j as u32);
                            sx.push(shx);
                            sy.push(shy);
                        }
                    }
                }
                counts.push((partner.len() - before) as u32);
            }
            (counts, partner, sx, sy)
        })
        .collect();
    list.offsets.clear();
    list.offsets.push(0);
    list.partner.clear();
    list.owner.clear();
    list.shift_x.clear();
    list.shift_y.clear();
    let mut total = 0u32;
    for (counts, partner, sx, sy) in per_chunk {
        for c in counts {
            let bead = list.offsets.len() as u32 - 1;
            list.owner.extend(std::iter::repeat_n(bead, c as usize));
            total += c;
            list.offsets.push(total);
        }
        list.partner.extend_from_slice(&partner);
        list.shift_x.extend_from_slice(&sx);
        list.shift_y.extend_from_slice(&sy);
    }
    list.ref_x.clear();
    list.ref_x.extend_from_slice(x);
    list.ref_y.clear();
    list.ref_y.extend_from_slice(y);
    list.builds += 1;
}

/// Reference: all pairs (i, j), i != j, of different cells within `radius` under the minimum image,
/// sorted. O(N^2); for tests only.
#[must_use]
pub fn brute_force_pairs(
    x: &[f64],
    y: &[f64],
    cell_of: &[u32],
    side: f64,
    radius: f64,
) -> Vec<(u32, u32)> {
    let mut pairs = Vec::new();
    for i in 0..x.len() {
        for j in 0..x.len() {
            if cell_of[i] == cell_of[j] {
                continue;
            }
            let (mut dx, mut dy) = (x[j] - x[i], y[j] - y[i]);
            dx -= side * (dx / side).round();
            dy -= side * (dy / side).round();
            if dx * dx + dy * dy < radius * radius {
                pairs.push((i as u32, j as u32));
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

impl NeighbourList {
    /// All (i, j) entries of the list, sorted (for comparison with [`brute_force_pairs`]).
    #[must_use]
    pub fn sorted_pairs(&self) -> Vec<(u32, u32)> {
        let mut pairs = Vec::with_capacity(self.len());
        for i in 0..self.offsets.len().saturating_sub(1) {
            for e in self.entries(i) {
                pairs.push((i as u32, self.partner[e]));
            }
        }
        pairs.sort_unstable();
        pairs
    }
}
