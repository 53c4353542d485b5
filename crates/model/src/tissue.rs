//! The ECS data model: what defines the tissue (components and state resources, which a checkpoint
//! saves, [`StepState`] among them) apart from the step's parameters ([`StepParams`], one
//! definition of each) and the scratch the step needs (the [`Workspace`], rebuilt, never saved).
//!
//! Cells are entities with [`CellId`], [`Slot`], [`Ring`], [`Polarity`], [`Mechanics`],
//! [`Motility`], [`Birth`] and [`TargetArea`]. Beads are not entities: their positions live in the
//! structure-of-arrays resource [`Beads`], each cell's ring contiguous, so the force kernels run
//! over plain slices. A cell's [`Ring`] says which slice is its own and its [`Slot`] which entry of
//! every per-cell array; both change when the tissue does ([`tissue_ecs_step::topology`]), its [`CellId`]
//! never.

use bevy_ecs::prelude::*;
use rand_chacha::ChaCha8Rng;

use crate::trigger::Trigger;
use tissue_ecs_kernels::kernels::{ForceScratch, PairLaw, RingConstants, RingLayout};
use tissue_ecs_kernels::neighbour::{CellList, NeighbourList};

/// A cell's identity for the whole run: the `cell` column of every table. The cells a run starts
/// with are 0 .. N - 1; a cell born later (a daughter, a cell a system adds) takes the next id
/// never used ([`CellIds::next`]), so an id is never reused.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct CellId(pub u32);

/// A cell's position in the per-cell arrays (its ring's place in [`Beads::ring_start`], its entry
/// of the workspace's constants): dense, 0 .. cells - 1, and renumbered when cells are added or
/// removed. Equal to the [`CellId`] while the tissue never changed.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Slot(pub u32);

/// The [`CellId`] of every [`Slot`], and the next id to give (saved).
#[derive(Resource, Clone, Debug, Default, PartialEq, Eq)]
pub struct CellIds {
    /// `of_slot[a]` is the id of the cell in slot `a`.
    pub of_slot: Vec<u32>,
    /// The id the next new cell gets.
    pub next: u32,
}

impl CellIds {
    /// The id of the cell in `slot`.
    #[must_use]
    pub fn id(&self, slot: u32) -> u32 {
        self.of_slot[slot as usize]
    }

    /// The ids of a tissue that never changed: slot `a` is cell `a`.
    #[must_use]
    pub fn first(cells: usize) -> Self {
        Self {
            of_slot: (0..cells as u32).collect(),
            next: cells as u32,
        }
    }
}

/// Where a cell came from (saved; written to the `lineage` table when it ends).
#[derive(
    Component, Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize,
)]
pub struct Birth {
    /// The cell it divided from (`None` for the cells a run starts with and cells a system adds
    /// without a parent).
    pub parent: Option<u32>,
    /// Global step of its birth (0 for the cells a run starts with).
    pub step: u64,
    /// Divisions between it and a cell the run started with.
    pub generation: u32,
}

/// The target area of a growing cell (saved; `docs/model.md`, growth and division): the growth
/// law keeps its bead count such that its free area matches `now`, and divides it when `now`
/// reaches the scene's ratio times `birth`. Both are 0 for a cell that does not grow.
#[derive(
    Component, Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize,
)]
pub struct TargetArea {
    /// The target area now.
    pub now: f64,
    /// The target area at birth.
    pub birth: f64,
}

/// The cell's beads: `first .. first + len` in [`Beads`], counter-clockwise. Changes only when
/// the tissue does ([`tissue_ecs_step::topology`]).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Ring {
    /// Index of the first bead.
    pub first: u32,
    /// Number of beads `M` of this cell.
    pub len: u32,
}

impl Ring {
    /// The bead index range.
    #[must_use]
    pub fn range(&self) -> std::ops::Range<usize> {
        self.first as usize..(self.first + self.len) as usize
    }
}

/// Direction of self-propulsion, as an angle (radians, unwrapped: it diffuses freely).
#[derive(Component, Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Polarity {
    /// Angle `theta` of the polarity vector `(cos theta, sin theta)`.
    pub theta: f64,
}

/// Intracellular mechanics of one cell (Eq. 1).
#[derive(Component, Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Mechanics {
    /// Spring stiffness `K_s`.
    pub k_s: f64,
    /// Rest length `l0`.
    pub l0: f64,
    /// Internal pressure `P`.
    pub pressure: f64,
}

/// Self-propulsion of one cell.
#[derive(Component, Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Motility {
    /// Motility force per bead `F_mot`.
    pub f_mot: f64,
    /// Rotational diffusion `D_r` of the polarity.
    pub d_r: f64,
}

/// Declares [`CellState`] and [`CellStateQuery`] from one list of fields, so that a per-cell
/// component is named once: the spawn bundle, the record of a tissue edit, the saved cell of a
/// checkpoint and the query that reads them all follow from the list.
macro_rules! cell_state {
    ($($(#[$doc:meta])* $field:ident: $ty:ty,)*) => {
        /// A cell's state apart from its identity and place (its [`CellId`], [`Slot`] and
        /// [`Ring`]) and its beads: every per-cell component a checkpoint saves and an edit
        /// carries. A new per-cell component is a component type and one field here; the
        /// spawn, the edit records ([`tissue_ecs_step::topology::CellRecord`]), the checkpoint
        /// ([`tissue_ecs_step::state::SavedCell`]) and the query ([`CellStateQuery`]) take it from here.
        /// The fields' order is the checkpoint's.
        #[derive(Bundle, Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
        pub struct CellState {
            $($(#[$doc])* pub $field: $ty,)*
        }

        /// The components of a [`CellState`], read by a query.
        #[derive(bevy_ecs::query::QueryData)]
        pub struct CellStateQuery {
            $($(#[$doc])* pub $field: &'static $ty,)*
        }

        impl CellStateQueryItem<'_, '_> {
            /// The cell's state, copied.
            #[must_use]
            pub fn state(&self) -> CellState {
                CellState { $($field: *self.$field,)* }
            }
        }

        /// The components of a [`CellState`], written by a query (a system that changes a
        /// cell's state whatever its fields are).
        #[derive(bevy_ecs::query::QueryData)]
        #[query_data(mutable)]
        pub struct CellStateMut {
            $($(#[$doc])* pub $field: &'static mut $ty,)*
        }
    };
}

cell_state! {
    /// Its polarity.
    polarity: Polarity,
    /// Its mechanics.
    mechanics: Mechanics,
    /// Its motility.
    motility: Motility,
    /// Where it came from.
    birth: Birth,
    /// Its target area.
    target: TargetArea,
}

/// Bead state in structure-of-arrays form (unwrapped coordinates).
#[derive(Resource, Clone, Debug, Default)]
pub struct Beads {
    /// x of every bead.
    pub x: Vec<f64>,
    /// y of every bead.
    pub y: Vec<f64>,
    /// Owning cell of every bead, as its [`Slot`] (the [`CellIds`] give its id).
    pub cell: Vec<u32>,
    /// `ring_start[a] .. ring_start[a + 1]` are the beads of cell `a`.
    pub ring_start: Vec<u32>,
}

impl Beads {
    /// Number of beads.
    #[must_use]
    pub fn len(&self) -> usize {
        self.x.len()
    }
    /// Whether there are no beads.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// Number of cells.
    #[must_use]
    pub fn cells(&self) -> usize {
        self.ring_start.len().saturating_sub(1)
    }
    /// The ring layout for the kernels.
    #[must_use]
    pub fn layout(&self) -> RingLayout<'_> {
        RingLayout {
            starts: &self.ring_start,
        }
    }
    /// x and y of cell `a`'s beads.
    #[must_use]
    pub fn ring(&self, a: usize) -> (&[f64], &[f64]) {
        let r = self.layout().range(a);
        (&self.x[r.clone()], &self.y[r])
    }
}

/// The rings of `beads` in the order `order` (a permutation of the cells): ring `k` of the
/// result is ring `order[k]` of `beads`.
#[must_use]
pub fn reordered(beads: &Beads, order: &[usize]) -> Beads {
    let mut out = Beads {
        ring_start: Vec::with_capacity(order.len() + 1),
        ..Beads::default()
    };
    out.ring_start.push(0);
    for (k, &a) in order.iter().enumerate() {
        let (x, y) = beads.ring(a);
        out.x.extend_from_slice(x);
        out.y.extend_from_slice(y);
        out.cell.extend(std::iter::repeat_n(k as u32, x.len()));
        out.ring_start.push(out.x.len() as u32);
    }
    out
}

/// The periodic box.
#[derive(Resource, Clone, Copy, Debug)]
pub struct SimBox {
    /// Side `L`.
    pub side: f64,
    /// Rigid walls at 0 and L (else periodic).
    pub rigid: bool,
}

impl SimBox {
    /// The side neighbour searches use for a cut-off `cutoff`: `L` when periodic; for rigid
    /// walls a box padded by more than the cut-off, so that the minimum-image search never
    /// pairs beads across a wall.
    #[must_use]
    pub fn search_side(&self, cutoff: f64) -> f64 {
        tissue_ecs_kernels::geometry::search_side(self.side, self.rigid, cutoff)
    }
}

/// Reference frame of the integration.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize, PartialEq, Eq)]
pub enum Frame {
    /// After each step, shift all beads so the centre of mass of all beads stays put (the paper).
    #[default]
    CentreOfMass,
    /// No correction.
    Lab,
}

/// The step's parameters, set up from the scene and read by every system that needs them (the
/// Euler step, the polarity noise, the time columns, growth, the neighbour list): each is
/// defined here and nowhere else, as rapier's `IntegrationParameters`. Not saved: a resumed run
/// takes them from its scene.
#[derive(Resource, Clone, Copy, Debug)]
pub struct StepParams {
    /// Time step `dt`.
    pub dt: f64,
    /// Drag `c`.
    pub drag: f64,
    /// Reference frame.
    pub frame: Frame,
    /// A bead moving further than this in one step stops the run (length).
    pub max_step: f64,
    /// The inter-cell law (Eq. 2), tissue-wide.
    pub law: PairLaw,
    /// Verlet skin of the neighbour list.
    pub skin: f64,
    /// Take the Euler step in the force pass ([`tissue_ecs_kernels::kernels::forces_and_euler`]): one
    /// parallel pass per step instead of two, same results. Cleared by
    /// [`crate::sim::Simulation::add_systems`] when a system is added to the `Forces` or
    /// `Integrate` set, which must run between the two.
    pub fused: bool,
}

/// The time now, as a system parameter: the [`Clock`] and the step's `dt`. `now.columns(n)`
/// gives the `step`, `stage` and `time` columns of `n` rows of a table written now.
#[derive(bevy_ecs::system::SystemParam)]
pub struct Now<'w> {
    /// The clock.
    pub clock: Res<'w, Clock>,
    /// The step's parameters (`dt`).
    pub params: Res<'w, StepParams>,
}

impl Now<'_> {
    /// The global step.
    #[must_use]
    pub fn step(&self) -> u64 {
        self.clock.step
    }

    /// Time since the start of the current stage.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.clock.time(self.params.dt)
    }

    /// The `step`, `stage` and `time` columns of `rows` rows of a table written now.
    #[must_use]
    pub fn columns(&self, rows: usize) -> crate::output::Columns {
        self.clock.columns(self.params.dt, rows)
    }
}

/// Simulation clock.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct Clock {
    /// Global step count `t`, 0 before the first step.
    pub step: u64,
    /// Index of the current stage.
    pub stage: u32,
    /// Global step at which the current stage started.
    pub stage_start: u64,
    /// Whether motility and polarity noise are on in this stage.
    pub active: bool,
}

impl Clock {
    /// Time since the start of the current stage, at time step `dt` ([`StepParams::dt`]; a
    /// system reads both through [`Now`]).
    #[must_use]
    pub fn time(&self, dt: f64) -> f64 {
        (self.step - self.stage_start) as f64 * dt
    }

    /// The `step`, `stage` and `time` columns of `rows` rows of a table written now.
    #[must_use]
    pub fn columns(&self, dt: f64, rows: usize) -> crate::output::Columns {
        crate::output::Columns::at(self.step, self.stage, self.time(dt), rows)
    }
}

/// CRC-32 of the scene text, to match checkpoints with their run.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct SceneCrc(pub u32);

/// The random stream of the polarity noise (serialisable state).
#[derive(Resource, Clone, Debug)]
pub struct NoiseRng(pub ChaCha8Rng);

/// A probe or writer: a name and the trigger that decides when it runs. Put it on an entity
/// together with a marker component `P` and gate the system with [`probe_due::<P>`].
#[derive(Component, Clone, Debug)]
pub struct Probe {
    /// Name, for messages and timing.
    pub name: String,
    /// When it runs.
    pub trigger: Trigger,
}

impl Probe {
    /// A probe called `name` that runs when `trigger` fires.
    #[must_use]
    pub fn new(name: &str, trigger: Trigger) -> Self {
        let name = name.to_string();
        Self { name, trigger }
    }
}

/// Run condition: true when the trigger of the (first) [`Probe`] marked with `P` fires now.
pub fn probe_due<P: Component>(clock: Res<Clock>, probes: Query<&Probe, With<P>>) -> bool {
    probes.iter().any(|p| p.trigger.fires(clock.step))
}

/// What stopped a run early.
#[derive(Clone, Debug, PartialEq)]
pub enum Fault {
    /// A non-finite coordinate.
    NonFinite {
        /// Step at which it appeared.
        step: u64,
        /// The bead.
        bead: usize,
        /// Its cell.
        cell: u32,
    },
    /// A bead moved further than the bound in one step.
    Jump {
        /// Step.
        step: u64,
        /// The bead.
        bead: usize,
        /// Its cell.
        cell: u32,
        /// How far it moved.
        distance: f64,
        /// The bound.
        bound: f64,
    },
    /// A bead lies inside another cell's polygon.
    Overlap {
        /// Step.
        step: u64,
        /// The bead.
        bead: usize,
        /// Its cell.
        cell: u32,
        /// The cell it is inside.
        other: u32,
        /// How far inside (distance to the other cell's boundary).
        depth: f64,
    },
    /// A bead left a rigid box.
    Escaped {
        /// Step.
        step: u64,
        /// The bead.
        bead: usize,
        /// Its cell.
        cell: u32,
        /// Its position.
        x: f64,
        /// Its position.
        y: f64,
    },
    /// A user's probe failed (a Python probe raised, or returned rows that do not fit its
    /// table).
    Probe {
        /// Step.
        step: u64,
        /// The probe's name.
        name: String,
        /// What failed (a Python probe's traceback).
        message: String,
    },
    /// An edit of the tissue could not be applied (`tissue_ecs_step::topology`).
    Topology {
        /// Step.
        step: u64,
        /// What was wrong.
        message: String,
    },
    /// Writing output failed (a full disk, say).
    Output {
        /// The step at which it failed.
        step: u64,
        /// What failed.
        message: String,
    },
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NonFinite { step, bead, cell } => write!(
                f,
                "step {step}: bead {bead} of cell {cell} has a non-finite position (the integration blew up)"
            ),
            Self::Jump {
                step,
                bead,
                cell,
                distance,
                bound,
            } => write!(
                f,
                "step {step}: bead {bead} of cell {cell} moved {distance:.4} in one step, beyond the bound {bound} (the integration is unstable)"
            ),
            Self::Overlap {
                step,
                bead,
                cell,
                other,
                depth,
            } => write!(
                f,
                "step {step}: bead {bead} of cell {cell} is inside cell {other} ({depth:.4} from its boundary): the cells interpenetrate"
            ),
            Self::Escaped {
                step,
                bead,
                cell,
                x,
                y,
            } => write!(
                f,
                "step {step}: bead {bead} of cell {cell} left the rigid box at ({x:.4}, {y:.4}) (a step longer than rc_rep towards a wall)"
            ),
            Self::Probe {
                step,
                name,
                message,
            } => write!(f, "step {step}: probe `{name}` failed: {message}"),
            Self::Topology { step, message } => {
                write!(f, "step {step}: an edit of the tissue failed: {message}")
            }
            Self::Output { step, message } => write!(f, "step {step}: output failed: {message}"),
        }
    }
}

/// Faults raised by systems; the driver stops the run at the end of the step.
#[derive(Resource, Clone, Debug, Default)]
pub struct Health {
    /// The first fault, if any.
    pub fault: Option<Fault>,
}

impl Health {
    /// Records a fault unless one is already recorded.
    pub fn raise(&mut self, fault: Fault) {
        self.fault.get_or_insert(fault);
    }

    /// Records a failed write at `step` (unless a fault is already recorded).
    pub fn output_failed(&mut self, step: u64, error: &impl std::fmt::Display) {
        let message = error.to_string();
        self.raise(Fault::Output { step, message });
    }
}

/// What the step carries from one step to the next besides the tissue itself: with the
/// components, [`Beads`], [`Clock`] and [`NoiseRng`], all that a checkpoint saves for a resume
/// that continues to the bit ([`tissue_ecs_step::state::SavedState`]).
#[derive(Resource, Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepState {
    /// Positions the neighbour list was last built from (empty before the first build); a resume
    /// rebuilds the list from them.
    pub ref_x: Vec<f64>,
    /// Positions the neighbour list was last built from.
    pub ref_y: Vec<f64>,
    /// Neighbour-list builds so far.
    pub list_builds: u64,
    /// Largest squared bead displacement since the last list build, kept up to date by every
    /// system that moves beads (the Euler step).
    pub max_drift_squared: f64,
    /// Largest bead displacement of the last step.
    pub last_max_step: f64,
}

/// What the force pass tells the Euler step within one step.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct PassResult {
    /// Net force on all beads (removed in the centre-of-mass frame; zero in the lab frame).
    pub net_force: (f64, f64),
    /// What the fused pass measured when it took the Euler step itself.
    pub moved: Option<tissue_ecs_kernels::kernels::StepStats>,
}

/// Scratch of the step: force buffers, per-cell constants gathered from the components, the
/// neighbour list and its bins. All of it is rebuilt from the state ([`StepState`] and the
/// tissue); a checkpoint saves none of it.
#[derive(Resource, Debug, Default)]
pub struct Workspace {
    /// Force on every bead, x.
    pub fx: Vec<f64>,
    /// Force on every bead, y.
    pub fy: Vec<f64>,
    /// Per-cell constants for the ring kernel.
    pub constants: Vec<RingConstants>,
    /// Groups of whole cells for parallel ring forces.
    pub groups: Vec<std::ops::Range<usize>>,
    /// Neighbour list, built from [`StepState::ref_x`] and `ref_y`.
    pub list: NeighbourList,
    /// The list rearranged into ring blocks by group for the pair kernel (pairs inside a group
    /// once), rederived from `list` and `groups` by `compute_forces` whenever it is no longer
    /// current ([`tissue_ecs_kernels::kernels::GroupBlocks::is_current`]).
    pub blocks: tissue_ecs_kernels::kernels::GroupBlocks,
    /// Bins used to build it.
    pub bins: CellList,
    /// Buffers of the force pass.
    pub scratch: ForceScratch,
    /// Gaussian draws of the polarity noise, per cell.
    pub noise: Vec<f64>,
}

/// Bead chunk size of the parallel Euler step and reductions (fixed: results never depend on it
/// or on the thread count, only the work split does). Small enough that two threads get equal
/// shares of a paper-size tissue (25 chunks of 12,800 beads), large enough that a chunk's work
/// dwarfs the cost of handing it to a thread.
pub const BEAD_CHUNK: usize = 512;

/// Beads per cell group of the force pass ([`tissue_ecs_kernels::kernels::cell_groups`]): half of a tissue of
/// up to 3200 beads (groups of at least 800), a quarter of one of up to 12,800 (the paper size),
/// and above that about 1/8 of the tissue, between 1600 and 8192 beads. Depends only on the bead
/// count.
///
/// Small groups compute most pairs as one-sided entries, so fewer, larger groups do less work;
/// but with few groups two threads have little to balance. Groups of at most 8192 beads keep
/// what a group reads and writes (under 1 MiB) in one core's L2 from its ring kernel to its move.
/// With the cells numbered along a Hilbert curve a group is a compact patch, so most contacts
/// are inside one group, where the pair kernel computes each pair once
/// ([`tissue_ecs_kernels::kernels::GroupBlocks`]). The rule was chosen by alternated measurements of the
/// neighbouring rules (`docs/performance.md`).
#[must_use]
pub fn force_group_beads(beads: usize) -> usize {
    if beads <= 3200 {
        (beads / 2).max(800)
    } else if beads <= 12_800 {
        beads / 4
    } else {
        (beads / 8).clamp(1600, 8192)
    }
}
