//! The plain data the force kernels read and write: the force laws' parameters (with the laws
//! themselves), the ring layout, the positions a ring kernel reads, and the pair kernel's block.

/// Per-cell mechanical constants used by the ring kernel, in code units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RingConstants {
    /// Bead-bead spring stiffness `K_s` (force / length).
    pub k_s: f64,
    /// Spring rest length `l0` (length).
    pub l0: f64,
    /// Internal pressure `P`; the force per bond normal is `P l0 / 2` per bead (force / length).
    pub pressure: f64,
    /// Magnitude `F_mot` of the motility force on every bead of the cell (zero in passive
    /// stages).
    pub motility: f64,
    /// Polarity angle `theta` of the cell: the motility force is `F_mot (cos theta, sin theta)`.
    /// The ring kernel takes the sine and cosine itself, once per cell, so that they are computed
    /// by the worker threads of the force pass rather than one after another before it.
    pub polarity: f64,
}

impl RingConstants {
    /// The motility force `F_mot (cos theta, sin theta)` on each of the cell's beads; zero
    /// without the sine and cosine when `F_mot` is zero (passive stages), which would cost a
    /// share of the step for nothing (`docs/performance.md`).
    #[inline]
    #[must_use]
    pub fn motility_force(&self) -> (f64, f64) {
        if self.motility == 0.0 {
            return (0.0, 0.0);
        }
        let (s, c) = self.polarity.sin_cos();
        (self.motility * c, self.motility * s)
    }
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
    /// The law's one formula (Eq. 2): the signed magnitude at `r` inside the adhesion cut-off,
    /// both branches computed and one chosen, so that a loop over pairs vectorises. Every
    /// path (the kernels' coefficients, [`Self::force`], [`Self::magnitude`]) goes through it.
    #[inline(always)]
    fn inside(&self, r: f64) -> f64 {
        let rep = -self.k_rep * (self.rc_rep - r);
        let adh = self.k_adh * (self.rc_adh - r);
        if r < self.rc_rep { rep } else { adh }
    }

    /// Signed magnitude `f(r)` of the force on bead i along the unit vector `u` from i to j:
    /// negative pushes i away from j, positive pulls it towards j.
    #[inline(always)]
    #[must_use]
    pub fn magnitude(&self, r: f64) -> f64 {
        if r <= self.rc_adh {
            self.inside(r)
        } else {
            0.0
        }
    }

    /// `s = f(r) / r` at the squared separation `q = r^2`, `0 <= q < rc_adh^2`, so that the
    /// force on bead i is `s d` for `d = r_j - r_i`; coincident beads (`q = 0`) get 0.
    #[inline(always)]
    #[must_use]
    pub fn coefficient(&self, q: f64) -> f64 {
        let r = q.sqrt();
        let c = self.inside(r) / r;
        if q > 0.0 { c } else { 0.0 }
    }

    /// Force on bead i from bead j, where `(dx, dy) = r_j - r_i` (minimum image): the
    /// [`PairPotential`] rule, so callers need not import the trait.
    #[inline(always)]
    #[must_use]
    pub fn force(&self, dx: f64, dy: f64) -> (f64, f64) {
        PairPotential::force(self, dx, dy)
    }
}

/// A pair force between beads of different cells, written once: the force on bead i from bead j
/// at separation `d = r_j - r_i` is `coefficient(|d|^2) d` inside [`Self::cutoff`], zero beyond.
/// Every pair kernel (portable, AVX2, AVX-512, the fused pass) is generic over it and computes the
/// coefficient through it, so a new law is a type implementing this trait (and a test against
/// [`pair_forces_brute_force`](crate::kernels::pair_forces_brute_force)); [`PairLaw`] is the
/// model's.
pub trait PairPotential: Sync {
    /// The separation beyond which the force is zero; the neighbour list must reach it.
    fn cutoff(&self) -> f64;

    /// `s = f(r) / r` at the squared separation `q = r^2`, `0 <= q < cutoff^2`, written so that
    /// a loop over pairs vectorises (no early exit); 0 at `q = 0`.
    fn coefficient(&self, q: f64) -> f64;

    /// [`Self::coefficient`] of `N` squared separations at once (eight), what the block pair kernel
    /// calls; it may be called with separations beyond the cut-off (whose coefficients it
    /// discards), so it must not panic there. The default maps `coefficient` over the lanes,
    /// which the compiler vectorises at each level; a law may override it with code that gives
    /// the same bits.
    #[inline(always)]
    fn coefficients<const N: usize>(&self, q: [f64; N]) -> [f64; N] {
        // A plain loop: `array::map` is not always inlined, and out of line it is not compiled
        // for the caller's vector level.
        let mut c = [0.0; N];
        for k in 0..N {
            c[k] = self.coefficient(q[k]);
        }
        c
    }

    /// Force on bead i from bead j, where `(dx, dy) = r_j - r_i` (minimum image).
    #[inline(always)]
    fn force(&self, dx: f64, dy: f64) -> (f64, f64) {
        let r2 = dx * dx + dy * dy;
        let rc = self.cutoff();
        if r2 > rc * rc || r2 == 0.0 {
            return (0.0, 0.0);
        }
        let s = self.coefficient(r2);
        (s * dx, s * dy)
    }
}

impl PairPotential for PairLaw {
    #[inline(always)]
    fn cutoff(&self) -> f64 {
        self.rc_adh
    }

    #[inline(always)]
    fn coefficient(&self, q: f64) -> f64 {
        PairLaw::coefficient(self, q)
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

/// Per-bond terms of one ring, reused from cell to cell (see [`ring_forces_range`](crate::kernels::ring_forces_range)).
#[derive(Clone, Debug, Default)]
pub struct BondTerms {
    pub(crate) tx: Vec<f64>,
    pub(crate) ty: Vec<f64>,
    pub(crate) nx: Vec<f64>,
    pub(crate) ny: Vec<f64>,
}

/// Where the ring kernel reads a ring's bead positions: separate `x` and `y` slices, or packed
/// `[x, y]` pairs (the fused pass, whose pair kernel then finds them in the cache). The same
/// values, so the same forces.
pub(crate) trait RingPositions: Copy {
    /// The beads `r` of these.
    fn slice(self, r: std::ops::Range<usize>) -> Self;
    /// The position of bead `i`.
    fn at(self, i: usize) -> (f64, f64);
}

impl RingPositions for (&[f64], &[f64]) {
    #[inline(always)]
    fn slice(self, r: std::ops::Range<usize>) -> Self {
        (&self.0[r.clone()], &self.1[r])
    }
    #[inline(always)]
    fn at(self, i: usize) -> (f64, f64) {
        (self.0[i], self.1[i])
    }
}

impl RingPositions for &[[f64; 2]] {
    #[inline(always)]
    fn slice(self, r: std::ops::Range<usize>) -> Self {
        &self[r]
    }
    #[inline(always)]
    fn at(self, i: usize) -> (f64, f64) {
        (self[i][0], self[i][1])
    }
}

/// Entries handled per block by [`pair_forces_range`] (fits in L1 with its buffers).
pub(crate) const PAIR_BLOCK: usize = 512;

const _: () = assert!(PAIR_BLOCK.is_power_of_two());

/// The kept entries of one block of [`pair_forces_range`]: of the entries inside `rc_adh`, the
/// separations, force coefficients and the entries `[owner, partner]` themselves.
#[derive(Clone, Debug)]
pub struct PairBlock {
    pub(crate) dx: Box<[f64; PAIR_BLOCK]>,
    pub(crate) dy: Box<[f64; PAIR_BLOCK]>,
    pub(crate) s: Box<[f64; PAIR_BLOCK]>,
    pub(crate) kept: Box<[[u32; 2]; PAIR_BLOCK]>,
}

impl Default for PairBlock {
    fn default() -> Self {
        Self {
            dx: Box::new([0.0; PAIR_BLOCK]),
            dy: Box::new([0.0; PAIR_BLOCK]),
            s: Box::new([0.0; PAIR_BLOCK]),
            kept: Box::new([[0; 2]; PAIR_BLOCK]),
        }
    }
}
