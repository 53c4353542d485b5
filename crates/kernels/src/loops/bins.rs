//! The cell list the Verlet list is built from, and the list build's portable loops (binning,
//! the bin-order copies, a chunk's candidate test); the vector levels ([`crate::simd`]) compile
//! or replace them.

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
    pub(crate) bin_of: Vec<u32>,
    /// Positions, cells and indices of the beads in `order`, so that a bin's beads are
    /// contiguous, each followed by [`CANDIDATE_PAD`] unused entries ([`Candidates`]).
    pub(crate) sorted_x: Vec<f64>,
    pub(crate) sorted_y: Vec<f64>,
    pub(crate) sorted_cell: Vec<u32>,
    pub(crate) sorted_bead: Vec<u32>,
    /// With fewer than [`TABLE_BELOW`] bins a side, every bin's [`table_stencil`], recomputed only
    /// when the number of bins changes; empty otherwise ([`CellList::stencil`] computes those).
    pub(crate) stencils: Vec<([[u32; 2]; 9], u8)>,
    /// Build scratch, kept between builds: the per-chunk entries and the ghost slots by (bead,
    /// shift) of the serial merge.
    pub(crate) chunks: Vec<ChunkEntries>,
    pub(crate) ghosts: rustc_hash::FxHashMap<(u32, i32, i32), u32>,
}

/// Bins a side from which [`CellList::stencil`] computes a bin's runs instead of keeping a table.
pub(crate) const TABLE_BELOW: usize = 4;

/// [`CellList::stencils`] for a grid of `bins` a side: every bin's [`table_stencil`] below
/// [`TABLE_BELOW`] bins a side, else none.
pub(crate) fn stencil_table(bins: usize) -> Vec<([[u32; 2]; 9], u8)> {
    if bins < TABLE_BELOW {
        (0..bins * bins).map(|b| table_stencil(bins, b)).collect()
    } else {
        Vec::new()
    }
}

/// The distinct bins of the 3x3 neighbourhood of bin `b` of a grid of `bins` a side (9, or fewer
/// with < 3 bins a side), rows first (below, own, above), left to right within a row, merged into
/// runs of consecutive bins `[first, last]` and their count: an interior bin's three rows are
/// three runs, whose beads are contiguous in `order`.
pub(crate) fn table_stencil(bins: usize, b: usize) -> ([[u32; 2]; 9], u8) {
    let n = bins as isize;
    let (bx, by) = ((b % bins) as isize, (b / bins) as isize);
    let (mut distinct, mut count) = ([0u32; 9], 0);
    for oy in -1..=1 {
        for ox in -1..=1 {
            let nb = ((by + oy).rem_euclid(n) * n + (bx + ox).rem_euclid(n)) as u32;
            if !distinct[..count].contains(&nb) {
                distinct[count] = nb;
                count += 1;
            }
        }
    }
    let mut runs = ([[0u32; 2]; 9], 0u8);
    for &nb in &distinct[..count] {
        let last = runs.1 as usize;
        if last > 0 && runs.0[last - 1][1] + 1 == nb {
            runs.0[last - 1][1] = nb;
        } else {
            runs.0[last] = [nb, nb];
            runs.1 += 1;
        }
    }
    runs
}

/// The square grid of a [`CellList`]: `bins` bins of width `1 / inv_width` a side, over a
/// periodic box of side `side`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BinGrid {
    pub(crate) side: f64,
    pub(crate) inv_width: f64,
    pub(crate) bins: usize,
}

impl BinGrid {
    /// The bin column (or row) of coordinate `v`, wrapped into the box: `v - side floor(v /
    /// side)` in bin widths, truncated, at most `bins - 1` (a `NaN` goes to bin 0).
    #[inline(always)]
    pub(crate) fn coordinate(self, v: f64) -> usize {
        let w = v - self.side * floor_integer(v / self.side);
        ((w * self.inv_width) as usize).min(self.bins - 1)
    }
}

/// The bins (`row * bins + column`) of the beads at `x`, `y`: the portable code of
/// [`crate::simd::bin_indices`].
pub(crate) fn bin_indices(x: &[f64], y: &[f64], grid: BinGrid, bins_of: &mut [u32]) {
    for ((b, &x), &y) in bins_of.iter_mut().zip(x).zip(y) {
        *b = (grid.coordinate(y) * grid.bins + grid.coordinate(x)) as u32;
    }
}

/// `sorted[k] = bead[order[k]]` for positions and cells: the portable code of
/// [`crate::simd::gather_beads`]. Every index must be a bead's.
pub(crate) fn gather_beads(
    order: &[u32],
    bead: Bead<'_>,
    (sx, sy, sc): (&mut [f64], &mut [f64], &mut [u32]),
) {
    for (k, &i) in order.iter().enumerate() {
        let i = i as usize;
        (sx[k], sy[k], sc[k]) = (bead.x[i], bead.y[i], bead.cell[i]);
    }
}

/// Sorts the items `0 .. keys.len()` by their key (`< buckets`), stably: bucket `b` holds
/// `order[start[b] .. start[b + 1]]`, in increasing item order. `start` and `order` are refilled
/// (their allocations kept).
pub fn counting_sort(keys: &[u32], buckets: usize, start: &mut Vec<u32>, order: &mut Vec<u32>) {
    start.clear();
    start.resize(buckets + 1, 0);
    for &b in keys {
        start[b as usize + 1] += 1;
    }
    for b in 0..buckets {
        start[b + 1] += start[b];
    }
    // `start[b]` serves as bucket b's write cursor, which leaves it at the start of bucket b + 1;
    // shifting by one then restores the starts (no copy of `start`, no allocation).
    order.clear();
    order.resize(keys.len(), 0);
    for (i, &b) in keys.iter().enumerate() {
        let slot = &mut start[b as usize];
        order[*slot as usize] = i as u32;
        *slot += 1;
    }
    start.copy_within(0..buckets, 1);
    start[0] = 0;
}

/// Nearest integer (ties to even) for `|v| < 2^51`, without a libm call on baseline x86-64: adding
/// and subtracting 1.5 * 2^52 rounds in the floating-point unit. Exactly odd: `-v -> -result`.
#[inline(always)]
pub fn nearest_integer(v: f64) -> f64 {
    (v + NEAREST_MAGIC) - NEAREST_MAGIC
}

/// `v.floor()` for `|v| < 2^51`, by [`nearest_integer`] instead of a libm call on baseline x86-64
/// (the same value, `-0.0` aside, which no caller tells from `0.0`).
#[inline(always)]
pub fn floor_integer(v: f64) -> f64 {
    let r = nearest_integer(v);
    if r > v { r - 1.0 } else { r }
}

/// 1.5 * 2^52, the constant of [`nearest_integer`].
pub(crate) const NEAREST_MAGIC: f64 = 6_755_399_441_055_744.0;

/// One chunk's share of a list build (counts per bead, partners, shifts in whole box sides) and
/// its candidate row; kept from build to build so that a rebuild does not allocate.
#[derive(Clone, Debug, Default)]
pub(crate) struct ChunkEntries {
    pub(crate) counts: Vec<u32>,
    pub(crate) partner: Vec<u32>,
    pub(crate) shift: Vec<[i32; 2]>,
    /// The chunk's entries whose partner is a periodic image (indices into `partner`).
    pub(crate) ghost_entries: Vec<u32>,
}

/// Beads per chunk of a list build (the chunking never changes the list).
pub(crate) const BUILD_CHUNK: usize = 1024;

/// The periodic box and the list radius, as a list build's candidate test uses them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoxGeometry {
    pub(crate) side: f64,
    pub(crate) inv_side: f64,
    /// Squared list radius.
    pub(crate) r2: f64,
}

/// The beads' positions and cells, as a list build reads them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bead<'a> {
    pub(crate) x: &'a [f64],
    pub(crate) y: &'a [f64],
    pub(crate) cell: &'a [u32],
}

/// Entries the bin-sorted arrays of a [`CellList`] hold past the beads, so that a four-lane
/// candidate test can read whole vectors at the end of any run.
pub(crate) const CANDIDATE_PAD: usize = 3;

/// The candidates of one run of consecutive bins (bin-sorted positions, cells, bead indices):
/// the first `len` entries of each slice. Each slice holds [`CANDIDATE_PAD`] entries more (the
/// next bins' beads, or padding at the end), which a vector test may read but must not keep:
/// plain loads, where masked ones are slow on AVX2 (`docs/performance.md`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Candidates<'a> {
    /// How many candidates the run has (each slice holds [`CANDIDATE_PAD`] entries more).
    pub(crate) len: usize,
    pub(crate) x: &'a [f64],
    pub(crate) y: &'a [f64],
    pub(crate) cell: &'a [u32],
    pub(crate) bead: &'a [u32],
}

/// One chunk of a list build: for each bead of `beads`, in order, the kept candidates of its
/// stencil runs appended to the chunk's partners and shifts. `keep(run, (xi, yi, ci), box, row_j,
/// row_s, m)` is the candidate test for bead `(xi, yi)` of cell `ci`: it writes every candidate of
/// `run` at `row[m]`, advancing `m` past those within the radius and of another cell, and returns
/// the new `m`; the rows hold at least `m + run length + 8` entries.
///
/// The rows are the chunk's partner and shift arrays themselves, kept a whole vector longer than
/// the entries written so far (and cut to them at the end): candidates are written once, where
/// they stay if kept (a scratch row copied out per bead was slower: the copy's loads wait on the
/// row's overlapping vector stores).
#[inline(always)]
pub(crate) fn build_chunk(
    cl: &CellList,
    bead_of: Bead<'_>,
    beads: std::ops::Range<usize>,
    box_: BoxGeometry,
    chunk: &mut ChunkEntries,
    mut keep: impl FnMut(
        Candidates<'_>,
        (f64, f64, u32),
        BoxGeometry,
        &mut [u32],
        &mut [[i32; 2]],
        usize,
    ) -> usize,
) {
    let ChunkEntries {
        counts,
        partner,
        shift,
        ..
    } = chunk;
    counts.clear();
    // `partner[..used]` and `shift[..used]` are the chunk's entries so far.
    let mut used = 0usize;
    for i in beads {
        let bead = (bead_of.x[i], bead_of.y[i], bead_of.cell[i]);
        let (runs, count) = cl.stencil(cl.bin_of[i] as usize);
        let stencil = &runs[..count];
        let candidates: usize = stencil.iter().map(|&run| cl.slots(run).len()).sum();
        // Room for every candidate and a whole vector of eight lanes past the last one.
        if partner.len() < used + candidates + 8 {
            let len = (used + candidates + 8).max(2 * partner.len());
            partner.resize(len, 0);
            shift.resize(len, [0; 2]);
        }
        let mut m = used;
        for &run in stencil {
            let slots = cl.slots(run);
            let padded = slots.start..slots.end + CANDIDATE_PAD;
            let run = Candidates {
                len: slots.len(),
                x: &cl.sorted_x[padded.clone()],
                y: &cl.sorted_y[padded.clone()],
                cell: &cl.sorted_cell[padded.clone()],
                bead: &cl.sorted_bead[padded],
            };
            m = keep(run, bead, box_, partner, shift, m);
        }
        counts.push((m - used) as u32);
        used = m;
    }
    partner.truncate(used);
    shift.truncate(used);
}

/// The portable candidate test of [`build_chunk`], without a branch (half the candidates are of the same cell
/// and a third of the rest are in range, so branches would mispredict constantly).
pub(crate) fn keep_candidates(
    run: Candidates<'_>,
    (xi, yi, ci): (f64, f64, u32),
    box_: BoxGeometry,
    row_j: &mut [u32],
    row_s: &mut [[i32; 2]],
    mut m: usize,
) -> usize {
    let BoxGeometry { side, inv_side, r2 } = box_;
    let n = run.len;
    let (x, y, cell, bead) = (&run.x[..n], &run.y[..n], &run.cell[..n], &run.bead[..n]);
    for (((&xj, &yj), &cj), &j) in x.iter().zip(y).zip(cell).zip(bead) {
        let (ux, uy) = (xj - xi, yj - yi);
        let (kx, ky) = (
            nearest_integer(ux * inv_side),
            nearest_integer(uy * inv_side),
        );
        let (dx, dy) = (ux - side * kx, uy - side * ky);
        row_j[m] = j;
        // Whole numbers of sides (4 bytes each instead of 8): the shift is -side * k, rebuilt
        // exactly from the integer in the merge.
        row_s[m] = [kx as i32, ky as i32];
        m += usize::from((dx * dx + dy * dy < r2) & (cj != ci));
    }
    m
}

impl CellList {
    /// The 3x3 neighbourhood of bin `b` as runs of consecutive bins `[first, last]` (the first
    /// `count` of the array): [`table_stencil`], computed from the bin's row and column unless
    /// the grid is small enough to keep a table.
    ///
    /// With at least [`TABLE_BELOW`] bins a side the nine bins are distinct and no run spans two
    /// rows, so each row is one run, or two where it wraps around the box. (A table of every
    /// bin's runs, 76 bytes a bin, took 45 MB at 16,384 cells, read once per bead and build.)
    #[inline]
    pub(crate) fn stencil(&self, b: usize) -> ([[u32; 2]; 9], usize) {
        let n = self.bins;
        if n < TABLE_BELOW {
            let (runs, count) = self.stencils[b];
            return (runs, count as usize);
        }
        let (bx, by) = (b % n, b / n);
        let mut runs = [[0u32; 2]; 9];
        let mut count = 0;
        let mut push = |first: usize, last: usize| {
            runs[count] = [first as u32, last as u32];
            count += 1;
        };
        for row in [(by + n - 1) % n, by, (by + 1) % n] {
            let base = row * n;
            if bx == 0 {
                push(base + n - 1, base + n - 1);
                push(base, base + 1);
            } else if bx == n - 1 {
                push(base + n - 2, base + n - 1);
                push(base, base);
            } else {
                push(base + bx - 1, base + bx + 1);
            }
        }
        (runs, count)
    }

    /// The range of `order` holding the beads of the bins `first ..= last`.
    pub(crate) fn slots(&self, [first, last]: [u32; 2]) -> std::ops::Range<usize> {
        self.start[first as usize] as usize..self.start[last as usize + 1] as usize
    }
}
