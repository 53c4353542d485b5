//! Neighbour search: a cell list (square bins at least as wide as the list radius) used to build a
//! Verlet list of inter-cell bead pairs within `rc_adh + skin`.
//!
//! The list is rebuilt when some bead has moved more than half the skin since the last build, so
//! every pair that can come within `rc_adh` between builds is in the list. Beads rattle at the
//! published time step (up to ~0.08 per step, `docs/model.md` section 7), so the skin is wide
//! (default 0.2) and the list holds a few entries per bead. The drift is measured from the build's
//! positions rounded to `f32` (`NeighbourList::ref32_x`), so the test is that drift plus the
//! rounding's largest size (`ref_error`, a relative 2^-24) against half the skin.
//!
//! The list is *full*: a pair appears under both of its beads (through a ghost image when the
//! minimum image is across the box), so the force kernel can gather each bead's force without
//! writing to another bead. Entries are ordered by bin traversal, which depends only on the
//! positions, never on the number of threads.

use rayon::prelude::*;

pub use crate::loops::bins::CellList;
pub(crate) use crate::loops::bins::*;
/// Shared with the overlap check, which bins cell centres the same way.
pub use crate::loops::bins::{counting_sort, floor_integer, nearest_integer};

/// A full Verlet list in compressed-row form, with the periodic images of partners as *ghosts*.
///
/// An entry is `[owner, slot]`: `slot < n` is the partner bead itself, `slot = n + g` is ghost `g`,
/// the image `r_src + shift` of bead `src = ghost_source[g]` by `shift = ghost_shift[g]` (multiples
/// of the box side). The force kernel reads a packed position array of `n + ghosts` points
/// ([`NeighbourList::pack_positions`]), so its loop carries no image shift at all; each distinct
/// (bead, shift) is one ghost, numbered by source bead (then by first appearance in the entries),
/// so that the ghosts of a range of beads are one run ([`NeighbourList::ghosts_of`]).
#[derive(Clone, Debug, Default)]
pub struct NeighbourList {
    /// `offsets[i] .. offsets[i + 1]` are the entries of bead `i`.
    pub offsets: Vec<u32>,
    /// `[owner, slot]` of each entry: the bead it belongs to (so kernels can loop over entries
    /// without a loop per bead) and the partner's slot in the packed positions.
    pub pairs: Vec<[u32; 2]>,
    /// Source bead of each ghost.
    pub ghost_source: Vec<u32>,
    /// Image shift of each ghost.
    pub ghost_shift: Vec<[f64; 2]>,
    /// The positions of the last build rounded to `f32`: what the Euler step measures each bead's drift from
    /// (half the bytes to read per step; the tissue beyond the caches streams them from memory).
    pub ref32_x: Vec<f32>,
    /// The positions of the last build rounded to `f32`, y.
    pub ref32_y: Vec<f32>,
    /// A bound on the distance between a bead's position at the build and its rounded reference:
    /// the largest `|dx| + |dy|` over the beads (at most `(|x| + |y|) 2^-24`). The drift from the
    /// build is at most the drift from the rounded reference plus this, so the rebuild test
    /// allows for it.
    pub ref_error: f64,
    /// Number of builds of this list (a version the force pass's derived arrays are stamped
    /// with; the run's count is `tissue_ecs_model::tissue::StepState::list_builds`).
    pub builds: u64,
}

impl NeighbourList {
    /// Entry indices of bead `i`.
    #[inline(always)]
    #[must_use]
    pub fn entries(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i] as usize..self.offsets[i + 1] as usize
    }

    /// The `[owner, slot]` entries of the beads `beads`, in list order (one contiguous run).
    #[must_use]
    pub fn entries_of(&self, beads: std::ops::Range<usize>) -> &[[u32; 2]] {
        &self.pairs[self.offsets[beads.start] as usize..self.offsets[beads.end] as usize]
    }

    /// Number of entries (twice the number of pairs).
    #[must_use]
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether the list holds no pair.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// Number of beads the list was built for (the first ghost's slot).
    #[must_use]
    pub fn beads(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// The partner bead of entry `e` and the image shift to add to its unwrapped position.
    #[must_use]
    pub fn partner(&self, e: usize) -> (usize, [f64; 2]) {
        let slot = self.pairs[e][1] as usize;
        match slot.checked_sub(self.beads()) {
            None => (slot, [0.0; 2]),
            Some(g) => (self.ghost_source[g] as usize, self.ghost_shift[g]),
        }
    }

    /// Fills `pos` with the beads' positions `[x, y]` followed by the ghosts' (source position
    /// plus shift), the array the entries' slots index. The beads' part is filled in parallel
    /// chunks (plain copies: the result does not depend on the split).
    pub fn pack_positions(&self, x: &[f64], y: &[f64], pos: &mut Vec<[f64; 2]>) {
        const CHUNK: usize = 4096;
        let n = x.len();
        pos.resize(n + self.ghost_source.len(), [0.0; 2]);
        let (beads, ghosts) = pos.split_at_mut(n);
        beads
            .par_chunks_mut(CHUNK)
            .zip(x.par_chunks(CHUNK).zip(y.par_chunks(CHUNK)))
            .for_each(|(p, (x, y))| {
                for ((p, &a), &b) in p.iter_mut().zip(x).zip(y) {
                    *p = [a, b];
                }
            });
        self.fill_ghosts(0..self.ghost_source.len(), x, y, 0, ghosts);
    }

    /// [`Self::pack_positions`] for the ghosts only: `pos` already holds the beads' positions in
    /// its first `x.len()` entries; it is cut or extended to the ghosts of this list.
    pub fn pack_ghosts(&self, x: &[f64], y: &[f64], pos: &mut Vec<[f64; 2]>) {
        let n = x.len();
        pos.resize(n + self.ghost_source.len(), [0.0; 2]);
        self.fill_ghosts(0..self.ghost_source.len(), x, y, 0, &mut pos[n..]);
    }

    /// Writes the positions of the ghosts `ghosts` (source plus shift) to `images`, one per
    /// ghost, from positions `x`, `y` of the beads from `base` on (which must hold the ghosts'
    /// sources). The one place a ghost's position is formed, so the fused pass, which writes a
    /// group's ghosts after moving it, gives the same bits as packing them afresh.
    pub(crate) fn fill_ghosts(
        &self,
        ghosts: std::ops::Range<usize>,
        x: &[f64],
        y: &[f64],
        base: usize,
        images: &mut [[f64; 2]],
    ) {
        let (source, shift) = (
            &self.ghost_source[ghosts.clone()],
            &self.ghost_shift[ghosts],
        );
        for ((p, &j), sh) in images.iter_mut().zip(source).zip(shift) {
            let j = j as usize - base;
            *p = [x[j] + sh[0], y[j] + sh[1]];
        }
    }
}

/// Rebuilds `list` with every pair of beads of different cells closer than `radius` (minimum image
/// in the periodic box of side `side`). Requires `side >= 2 * radius` so the minimum image is
/// unique within the radius.
///
/// For each bead, in index order, the candidates are the beads of its 3x3 bins, read from
/// bin-sorted copies of the positions (contiguous per bin); every candidate is written to a
/// scratch row and kept by advancing the row's length by the test result, without a branch (half
/// the candidates are of the same cell and a third of the rest are in range, so branches would
/// mispredict constantly). Entries are ordered by stencil bin, then bead index within the bin.
pub fn build_verlet_list(
    list: &mut NeighbourList,
    cells: &mut CellList,
    x: &[f64],
    y: &[f64],
    cell_of: &[u32],
    side: f64,
    radius: f64,
) {
    search_and_merge(list, cells, x, y, cell_of, side, radius, None);
}

/// Beads that keep their reference position through an edit of the tissue: `of[i]` is the index
/// bead `i` had when `list` was built, or [`KeptBeads::FRESH`] for a bead new to the list.
#[derive(Clone, Debug)]
pub struct KeptBeads<'a> {
    /// Old index of every bead, or [`Self::FRESH`].
    pub of: &'a [u32],
}

impl KeptBeads<'_> {
    /// A bead with no reference position yet.
    pub const FRESH: u32 = u32::MAX;
}

/// What [`build_verlet_list`] would build from the reference positions `x`, `y` (every kept
/// bead's from the last build, a fresh bead's where it is now), made from `list` without its
/// full cost: a chunk of beads none of whose 3x3 bins holds a fresh bead keeps its entries,
/// renumbered (its candidates are the same beads in the same order, less the removed ones); only
/// the chunks near fresh beads are searched again. The result is the same list, entry for entry
/// (tested), so a resume, which rebuilds the list from the saved reference positions, continues
/// it to the bit; and it is a valid Verlet list, since every bead's drift is measured from its own
/// reference.
#[allow(clippy::too_many_arguments)]
pub fn patch_verlet_list(
    list: &mut NeighbourList,
    cells: &mut CellList,
    x: &[f64],
    y: &[f64],
    cell_of: &[u32],
    side: f64,
    radius: f64,
    kept: &KeptBeads<'_>,
) {
    search_and_merge(list, cells, x, y, cell_of, side, radius, Some(kept));
}

/// A build ([`build_verlet_list`], `kept` None) or a patch ([`patch_verlet_list`]): the bins,
/// each chunk's entries (searched, or with `kept` taken from `list` where no fresh bead is among
/// the chunk's candidates), then the merge.
#[allow(clippy::too_many_arguments)]
fn search_and_merge(
    list: &mut NeighbourList,
    cells: &mut CellList,
    x: &[f64],
    y: &[f64],
    cell_of: &[u32],
    side: f64,
    radius: f64,
    kept: Option<&KeptBeads<'_>>,
) {
    assert!(
        side >= 2.0 * radius,
        "box side {side} is below twice the list radius {radius}"
    );
    let n = x.len();
    cells.build(x, y, cell_of, side, radius);
    let reuse = kept.map(|kept| Reuse::new(list, cells, kept, side));
    let box_ = BoxGeometry {
        side,
        inv_side: 1.0 / side,
        r2: radius * radius,
    };
    let mut chunks = std::mem::take(&mut cells.chunks);
    chunks.resize_with(n.div_ceil(BUILD_CHUNK), Default::default);
    let (cl, old) = (&*cells, &*list);
    chunks
        .par_iter_mut()
        .enumerate()
        .with_max_len(crate::par::job_len(1))
        .for_each(|(c, chunk)| {
            let beads = c * BUILD_CHUNK..((c + 1) * BUILD_CHUNK).min(n);
            match &reuse {
                Some(r) if r.can_reuse(cl, beads.clone()) => r.entries(old, beads, chunk),
                _ => {
                    let bead_of = Bead {
                        x,
                        y,
                        cell: cell_of,
                    };
                    crate::simd::build_chunk(cl, bead_of, beads, box_, chunk);
                }
            }
        });
    cells.chunks = chunks;
    merge_chunks(list, cells, x, y, side);
}

/// What a patch needs to keep a chunk's entries from the old list.
struct Reuse<'a> {
    kept: &'a KeptBeads<'a>,
    /// The new index of each old bead, or [`KeptBeads::FRESH`] for one that is gone.
    new_of: Vec<u32>,
    /// The bins whose beads see a fresh bead among their candidates.
    near_fresh: Vec<bool>,
    /// Each old ghost's image shift as the whole numbers of sides the chunks hold (the merge
    /// makes the shift -side * k, so k comes back exactly).
    ghost_k: Vec<[i32; 2]>,
}

impl<'a> Reuse<'a> {
    fn new(list: &NeighbourList, cells: &CellList, kept: &'a KeptBeads<'a>, side: f64) -> Self {
        let mut new_of = vec![KeptBeads::FRESH; list.beads()];
        let mut near_fresh = vec![false; cells.bins * cells.bins];
        for (i, &o) in kept.of.iter().enumerate() {
            if o == KeptBeads::FRESH {
                let (runs, count) = cells.stencil(cells.bin_of[i] as usize);
                for &[first, last] in &runs[..count] {
                    near_fresh[first as usize..=last as usize].fill(true);
                }
            } else {
                new_of[o as usize] = i as u32;
            }
        }
        let ghost_k = list
            .ghost_shift
            .iter()
            .map(|sh| {
                [
                    (-sh[0] / side).round() as i32,
                    (-sh[1] / side).round() as i32,
                ]
            })
            .collect();
        Self {
            kept,
            new_of,
            near_fresh,
            ghost_k,
        }
    }

    /// Whether no bead of `beads` is fresh or has a fresh bead among its candidates.
    fn can_reuse(&self, cl: &CellList, mut beads: std::ops::Range<usize>) -> bool {
        beads
            .all(|i| self.kept.of[i] != KeptBeads::FRESH && !self.near_fresh[cl.bin_of[i] as usize])
    }

    /// The chunk of `beads`' entries from `old`, renumbered, without the partners that are gone.
    fn entries(
        &self,
        old: &NeighbourList,
        beads: std::ops::Range<usize>,
        chunk: &mut ChunkEntries,
    ) {
        let ChunkEntries {
            counts,
            partner,
            shift,
            ..
        } = chunk;
        counts.clear();
        partner.clear();
        shift.clear();
        let of = self.kept.of;
        let first = old.offsets[of[beads.start] as usize] as usize;
        let last = old.offsets[of[beads.end - 1] as usize + 1] as usize;
        partner.reserve(last.saturating_sub(first));
        shift.reserve(last.saturating_sub(first));
        let old_n = old.beads();
        for i in beads {
            let before = partner.len();
            for &[_, slot] in &old.pairs[old.entries(of[i] as usize)] {
                let (j, k) = match (slot as usize).checked_sub(old_n) {
                    None => (slot as usize, [0; 2]),
                    Some(g) => (old.ghost_source[g] as usize, self.ghost_k[g]),
                };
                let j = self.new_of[j];
                if j != KeptBeads::FRESH {
                    partner.push(j);
                    shift.push(k);
                }
            }
            counts.push((partner.len() - before) as u32);
        }
    }
}

/// The second half of a build: the entries of `cells.chunks` (each chunk's beads' partners and
/// image shifts, in order) laid out as `list`, its ghosts numbered, its reference positions
/// rounded and its build count advanced.
fn merge_chunks(list: &mut NeighbourList, cells: &mut CellList, x: &[f64], y: &[f64], side: f64) {
    let n = x.len();
    let mut chunks = std::mem::take(&mut cells.chunks);
    // Each chunk's entries go to their place in the list in parallel (the partner's slot, or for
    // now the partner itself where it is a ghost); then one serial pass over the ghost entries
    // alone, in entry order, numbers the ghosts by first appearance and points those entries at
    // them.
    let total: usize = chunks.iter().map(|c| c.partner.len()).sum();
    list.offsets.clear();
    list.offsets.resize(n + 1, 0);
    list.pairs.clear();
    list.pairs.resize(total, [0; 2]);
    {
        let (mut pairs, mut offsets) = (&mut list.pairs[..], &mut list.offsets[1..]);
        let mut work = Vec::with_capacity(chunks.len());
        let mut base = 0u32;
        for (c, chunk) in chunks.iter_mut().enumerate() {
            let entries = chunk.partner.len();
            let (p, rest_p) = std::mem::take(&mut pairs).split_at_mut(entries);
            let (o, rest_o) = std::mem::take(&mut offsets).split_at_mut(chunk.counts.len());
            work.push((c * BUILD_CHUNK, base, chunk, p, o));
            base += entries as u32;
            (pairs, offsets) = (rest_p, rest_o);
        }
        assert!(offsets.is_empty(), "chunks of a build cover the beads");
        work.into_par_iter()
            .with_max_len(crate::par::job_len(1))
            .for_each(|(first, base, chunk, pairs, offsets)| {
                chunk.ghost_entries.clear();
                let mut e = 0usize;
                for (k, &c) in chunk.counts.iter().enumerate() {
                    let bead = (first + k) as u32;
                    let end = e + c as usize;
                    for (pair, (&j, sh)) in pairs[e..end]
                        .iter_mut()
                        .zip(chunk.partner[e..end].iter().zip(&chunk.shift[e..end]))
                    {
                        *pair = [bead, j];
                        if *sh != [0; 2] {
                            chunk.ghost_entries.push(e as u32);
                        }
                        e += 1;
                    }
                    offsets[k] = base + end as u32;
                }
            });
    }
    list.ghost_source.clear();
    list.ghost_shift.clear();
    let ghosts = &mut cells.ghosts;
    ghosts.clear();
    let mut ghost_entries = Vec::new();
    let mut base = 0usize;
    for chunk in &chunks {
        ghost_entries.extend(chunk.ghost_entries.iter().map(|&e| base + e as usize));
        for &e in &chunk.ghost_entries {
            let (j, sh) = (chunk.partner[e as usize], chunk.shift[e as usize]);
            let next = list.ghost_source.len() as u32;
            let g = *ghosts.entry((j, sh[0], sh[1])).or_insert_with(|| {
                list.ghost_source.push(j);
                list.ghost_shift
                    .push([-side * f64::from(sh[0]), -side * f64::from(sh[1])]);
                next
            });
            list.pairs[base + e as usize][1] = n as u32 + g;
        }
        base += chunk.partner.len();
    }
    cells.chunks = chunks;
    number_ghosts_by_source(list, n, &ghost_entries);
    // The build's positions rounded to f32 for the Euler step's drift test.
    for (rounded, v) in [(&mut list.ref32_x, x), (&mut list.ref32_y, y)] {
        rounded.resize(n, 0.0);
        rounded
            .par_chunks_mut(BUILD_CHUNK)
            .zip(v.par_chunks(BUILD_CHUNK))
            .for_each(|(q, v)| {
                for (q, &v) in q.iter_mut().zip(v) {
                    *q = v as f32;
                }
            });
    }
    // A maximum, so the same whatever the chunking. `|dx| + |dy|` bounds the distance and costs
    // a nanosecond where `hypot` costs tens (`docs/performance.md`).
    list.ref_error = (0..n)
        .into_par_iter()
        .with_min_len(BUILD_CHUNK)
        .map(|i| {
            (x[i] - f64::from(list.ref32_x[i])).abs() + (y[i] - f64::from(list.ref32_y[i])).abs()
        })
        .reduce(|| 0.0, f64::max);
    list.builds += 1;
}

/// Renumbers the ghosts of a freshly merged list (numbered by first appearance) in order of
/// their source bead, then of first appearance, and rewrites the ghost slots of the entries
/// `ghost_entries` (all those with a ghost partner) to match: the ghosts of any range of beads
/// are then one run of slots, which the force pass refreshes with the beads' moves. The entries
/// and their order are unchanged.
fn number_ghosts_by_source(list: &mut NeighbourList, n: usize, ghost_entries: &[usize]) {
    let ghosts = list.ghost_source.len();
    if ghosts == 0 || list.ghost_source.is_sorted() {
        return;
    }
    let mut order: Vec<u32> = (0..ghosts as u32).collect();
    order.sort_by_key(|&g| (list.ghost_source[g as usize], g));
    let mut slot_of = vec![0u32; ghosts];
    for (new, &old) in order.iter().enumerate() {
        slot_of[old as usize] = new as u32;
    }
    list.ghost_source = order
        .iter()
        .map(|&g| list.ghost_source[g as usize])
        .collect();
    list.ghost_shift = order
        .iter()
        .map(|&g| list.ghost_shift[g as usize])
        .collect();
    let first_ghost = n as u32;
    for &e in ghost_entries {
        let slot = &mut list.pairs[e][1];
        *slot = first_ghost + slot_of[(*slot - first_ghost) as usize];
    }
}

impl NeighbourList {
    /// The ghosts whose source beads are `beads`: one run of ghost indices, as the list numbers
    /// ghosts by source bead.
    #[must_use]
    pub fn ghosts_of(&self, beads: std::ops::Range<usize>) -> std::ops::Range<usize> {
        let at = |b: usize| self.ghost_source.partition_point(|&s| (s as usize) < b);
        at(beads.start)..at(beads.end)
    }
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
        for i in 0..self.beads() {
            for e in self.entries(i) {
                pairs.push((i as u32, self.partner(e).0 as u32));
            }
        }
        pairs.sort_unstable();
        pairs
    }
}

impl CellList {
    /// Sorts the beads (positions `x`, `y`, cells `cell_of`) into bins of width at least `radius`
    /// over a box of side `side`.
    ///
    /// Positions may be unwrapped; they are wrapped into `[0, side)` for binning only.
    pub fn build(&mut self, x: &[f64], y: &[f64], cell_of: &[u32], side: f64, radius: f64) {
        let bins = ((side / radius).floor() as usize).max(1);
        let tabled = if bins < TABLE_BELOW { bins * bins } else { 0 };
        if bins != self.bins || self.stencils.len() != tabled {
            self.bins = bins;
            self.stencils = stencil_table(bins);
        }
        self.width = side / bins as f64;
        let grid = BinGrid {
            side,
            inv_width: 1.0 / self.width,
            bins,
        };
        // The per-bead parts in parallel chunks (plain maps: the result does not depend on the
        // split), the counting sort between them serial.
        const CHUNK: usize = 4096;
        self.bin_of.resize(x.len(), 0);
        self.bin_of
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, bins_of)| {
                let r = c * CHUNK..c * CHUNK + bins_of.len();
                crate::simd::bin_indices(&x[r.clone()], &y[r], grid, bins_of);
            });
        counting_sort(&self.bin_of, bins * bins, &mut self.start, &mut self.order);
        let n = x.len();
        self.sorted_x.resize(n + CANDIDATE_PAD, 0.0);
        self.sorted_y.resize(n + CANDIDATE_PAD, 0.0);
        self.sorted_cell.resize(n + CANDIDATE_PAD, 0);
        self.sorted_bead.clear();
        self.sorted_bead.extend_from_slice(&self.order);
        self.sorted_bead.extend([0; CANDIDATE_PAD]);
        self.order
            .par_chunks(CHUNK)
            .zip(self.sorted_x[..n].par_chunks_mut(CHUNK))
            .zip(self.sorted_y[..n].par_chunks_mut(CHUNK))
            .zip(self.sorted_cell[..n].par_chunks_mut(CHUNK))
            .for_each(|(((order, sx), sy), sc)| {
                crate::simd::gather_beads(
                    order,
                    Bead {
                        x,
                        y,
                        cell: cell_of,
                    },
                    (sx, sy, sc),
                );
            });
    }
}

#[cfg(test)]
mod tests {
    use super::{
        CellList, TABLE_BELOW, floor_integer, nearest_integer, stencil_table, table_stencil,
    };

    /// The stencil computed from a bin's row and column is the table's, for every bin of grids
    /// from one bin a side (all tabled) to well past the table's limit.
    #[test]
    fn computed_stencils_match_the_table() {
        for bins in 1..=TABLE_BELOW + 9 {
            let cl = CellList {
                bins,
                stencils: stencil_table(bins),
                ..CellList::default()
            };
            for b in 0..bins * bins {
                let (runs, count) = table_stencil(bins, b);
                let (got, got_count) = cl.stencil(b);
                assert_eq!(
                    &got[..got_count],
                    &runs[..count as usize],
                    "bin {b} of {bins} a side"
                );
            }
        }
    }

    /// The rounding trick against libm: whole numbers, halves (ties to even), values next to
    /// whole numbers, negative and large unwrapped coordinates.
    #[test]
    fn the_rounding_trick_matches_libm() {
        let mut values = vec![0.0, 0.5, 1.5, 2.5, -0.5, -1.5, 1e12 + 0.5, -3e14 - 0.25];
        for k in -300i32..300 {
            let k = f64::from(k) * 7.3;
            values.extend([
                k,
                k.next_up(),
                k.next_down(),
                k.round(),
                k.round().next_down(),
            ]);
        }
        for v in values {
            assert_eq!(floor_integer(v), v.floor(), "floor of {v}");
            assert_eq!(nearest_integer(v), v.round_ties_even(), "nearest of {v}");
        }
    }
}
