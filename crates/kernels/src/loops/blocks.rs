//! The portable loop of the block pair kernel: blocks of four consecutive beads of one ring, each
//! against its partners ([`crate::kernels::GroupBlocks`]). The vector levels ([`crate::simd`])
//! compile this same Rust for their target features, so every level gives the same bits.

use crate::loops::data::PairPotential;

/// Beads per block: four f64 lanes, one AVX2 register (half an AVX-512 one).
pub(crate) const BLOCK_LANES: usize = 4;

/// The coordinate of a padding lane (past the last bead of a ring): its squared separation from
/// any bead is far beyond any cut-off, yet finite, so the lane computes a force that the cut-off
/// discards.
pub(crate) const FAR: f64 = 1e150;

/// What the kernel reads of one group's blocks.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BlockView<'a> {
    /// Per block, its first bead (an index into the packed positions).
    pub(crate) first: &'a [u32],
    /// Per block, how many of its lanes are beads (1 to 4; fewer only at the end of a ring).
    pub(crate) live: &'a [u8],
    /// Per block `b`, its mutual partners are `partners[offsets[2b] .. offsets[2b + 1]]` and its
    /// one-sided ones `partners[offsets[2b + 1] .. offsets[2b + 2]]`.
    pub(crate) offsets: &'a [u32],
    /// Slots in the packed positions: beads of the group (mutual) or of other groups and ghosts
    /// (one-sided).
    pub(crate) partners: &'a [u32],
    /// Per partner, where its force goes: the index of a mutual partner among the group's beads,
    /// [`NO_SINK`] for a one-sided one. (The kernel meets a block's partners in one loop, so one
    /// loop exit per block is mispredicted rather than two.)
    pub(crate) sinks: &'a [u32],
}

impl BlockView<'_> {
    /// Checks the lengths every block kernel indexes by: two offsets per block (and one), a sink
    /// per partner.
    pub(crate) fn check(&self) {
        assert_eq!(
            self.offsets.len(),
            2 * self.first.len() + 1,
            "block offsets of other blocks"
        );
        assert_eq!(
            self.partners.len(),
            self.sinks.len(),
            "sinks of other partners"
        );
    }
}

/// The sink of a one-sided partner: past every group's beads.
pub(crate) const NO_SINK: u32 = u32::MAX;

/// Adds the pair forces of a group's blocks to `fx`, `fy` (which hold exactly the group's beads,
/// the first being bead `base`), reading the packed positions `pos` of beads and ghosts.
///
/// Per block, its lanes' positions are held in registers and each partner is met in turn: four
/// separations, and, unless no lane is inside the cut-off (nearly half the partners of a wide
/// skin), the four coefficients computed without a branch (the cut-off a blend), added to the
/// block's accumulators, and their sum `(g0 + g1) + (g2 + g3)` subtracted from the partner's sink
/// (its force, for a mutual partner). The block's accumulators are added to its beads once,
/// after its last partner. The vector levels do exactly this, so they give these bits.
#[inline(always)]
pub(crate) fn block_pairs<L: PairPotential>(
    pos: &[[f64; 2]],
    blocks: BlockView<'_>,
    law: &L,
    base: usize,
    (fx, fy): (&mut [f64], &mut [f64]),
) {
    blocks.check();
    let rc2 = law.cutoff() * law.cutoff();
    let BlockView {
        first,
        live,
        offsets,
        partners,
        sinks,
    } = blocks;
    for (b, (&first, &live)) in first.iter().zip(live).enumerate() {
        let (first, live) = (first as usize, live as usize);
        let (mut bx, mut by) = ([FAR; BLOCK_LANES], [FAR; BLOCK_LANES]);
        for (l, p) in pos[first..first + live].iter().enumerate() {
            (bx[l], by[l]) = (p[0], p[1]);
        }
        let (mut ax, mut ay) = ([0.0; BLOCK_LANES], [0.0; BLOCK_LANES]);
        let entries = offsets[2 * b] as usize..offsets[2 * b + 2] as usize;
        for (&j, &sink) in partners[entries.clone()].iter().zip(&sinks[entries]) {
            let pj = pos[j as usize];
            let (mut dx, mut dy, mut q) = ([0.0; 4], [0.0; 4], [0.0; 4]);
            for l in 0..BLOCK_LANES {
                dx[l] = pj[0] - bx[l];
                dy[l] = pj[1] - by[l];
                q[l] = dx[l] * dx[l] + dy[l] * dy[l];
            }
            // Non-short-circuit ors: one test of four compares, not four branches.
            if !((q[0] < rc2) | (q[1] < rc2) | (q[2] < rc2) | (q[3] < rc2)) {
                continue;
            }
            let cs = law.coefficients(q);
            let (mut gx, mut gy) = ([0.0; 4], [0.0; 4]);
            for l in 0..BLOCK_LANES {
                let c = if q[l] < rc2 { cs[l] } else { 0.0 };
                gx[l] = c * dx[l];
                gy[l] = c * dy[l];
                ax[l] += gx[l];
                ay[l] += gy[l];
            }
            let s = sink as usize;
            if let (Some(x), Some(y)) = (fx.get_mut(s), fy.get_mut(s)) {
                *x -= (gx[0] + gx[1]) + (gx[2] + gx[3]);
                *y -= (gy[0] + gy[1]) + (gy[2] + gy[3]);
            }
        }
        let o = first - base;
        for l in 0..live {
            fx[o + l] += ax[l];
            fy[o + l] += ay[l];
        }
    }
}
