//! Scenes: the RON files that describe a run (`docs/scenes.md`).
//!
//! A scene is parsed with serde (unknown fields and wrong types are errors with the line and
//! column ron reports), then validated field by field; every validation error names the file, the
//! line and column of the offending value (found with [`crate::ronpath`]) and the field path.

use serde::{Deserialize, Serialize};

pub use crate::output::Precision;
pub use crate::tissue::Frame;
use crate::trigger::Trigger;

mod load;
mod validate;

pub use load::{FieldError, LoadedScene, SceneError};

pub use validate::RSA_JAMMING_COVERAGE;

/// A whole scene as written in RON.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Seed of every random stream of the run (placement, polarity, noise).
    pub seed: u64,
    /// The simulation box.
    #[serde(rename = "box")]
    pub domain: Domain,
    /// How the cells are made.
    pub cells: CellsSpec,
    /// Tissue-wide parameters; anything left out takes the paper's value.
    #[serde(default)]
    pub params: ParamSpec,
    /// Per-cell parameter overrides for heterogeneous tissues.
    #[serde(default)]
    pub overrides: Vec<CellOverride>,
    /// The protocol, run in order.
    pub stages: Vec<Stage>,
    /// What to write and when.
    #[serde(default)]
    pub output: OutputSpec,
    /// Neighbour-list settings.
    #[serde(default)]
    pub neighbour: NeighbourSpec,
    /// Reference frame of the integration (default: `CentreOfMass` in a periodic box, `Lab`
    /// with rigid walls); see [`Scene::frame`].
    #[serde(default)]
    pub frame: Option<Frame>,
    /// Blow-up detection.
    #[serde(default)]
    pub safety: SafetySpec,
    /// In-run analysis probes (`docs/output.md`, analysis tables); none by default.
    #[serde(default)]
    pub analysis: Option<crate::analysis::pipeline::AnalysisConfig>,
    /// Many runs of this scene over a grid or list of parameter values (`crate::sweep`).
    #[serde(default)]
    pub sweep: Option<crate::sweep_plan::SweepSpec>,
    /// A search for where the phase line crosses an axis (`crate::boundary`).
    #[serde(default)]
    pub boundary: Option<crate::boundary::BoundarySpec>,
    /// Cells that grow, divide and are removed (`docs/model.md` 8); none by default.
    #[serde(default)]
    pub growth: Option<crate::growth::GrowthSpec>,
}

impl Scene {
    /// The reference frame in effect: as given, else `CentreOfMass` in a periodic box and `Lab`
    /// with rigid walls (the centre-of-mass shift would move beads frozen at a wall).
    #[must_use]
    pub fn frame(&self) -> Frame {
        self.frame.unwrap_or(if self.domain.is_rigid() {
            Frame::Lab
        } else {
            Frame::CentreOfMass
        })
    }
}

/// The simulation box.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Domain {
    /// Square periodic box of side `side`, minimum image, unwrapped coordinates.
    Periodic {
        /// Box side `L` (length).
        side: f64,
    },
    /// Square box with rigid walls at 0 and `side` on both axes: a bead closer than rc_rep to
    /// a wall is not moved in that step.
    Rigid {
        /// Box side `L` (length).
        side: f64,
    },
}

impl Domain {
    /// Box side.
    #[must_use]
    pub fn side(&self) -> f64 {
        match self {
            Self::Periodic { side } | Self::Rigid { side } => *side,
        }
    }

    /// Whether the box has rigid walls.
    #[must_use]
    pub fn is_rigid(&self) -> bool {
        matches!(self, Self::Rigid { .. })
    }
}

/// How the cells of the run are created.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum CellsSpec {
    /// Random non-overlapping centres, beads on circles (`docs/model.md` 4).
    Random {
        /// Number of cells `N`.
        count: u32,
        /// Beads per cell `M` (>= 3).
        beads: u32,
        /// Initial circle radius `a`.
        #[serde(default = "default_radius")]
        radius: f64,
        /// Extra gap `dr` between initial circles (centres at least `2a + dr` apart);
        /// defaults to `rc_rep`.
        #[serde(default)]
        gap: Option<f64>,
        /// Random angular jitter of the beads, as a fraction of the bead spacing (0 to 0.5).
        #[serde(default)]
        jitter: f64,
        /// `Uniform` (the default) or `Published`: the published code's square and separation
        /// test (gap 0.2 unless given).
        #[serde(default)]
        placement: crate::init::Placement,
    },
    /// The final (or a chosen) frame of a previous run, with its polarities when available.
    FromRun {
        /// The previous run's directory, or one Parquet file of frames (columns `cell`, `bead`,
        /// `x`, `y`, optionally `step`; any integer and float widths, any compression polars
        /// and pandas write). Relative paths are relative to the scene file (to the current
        /// directory for a shipped scene).
        run: String,
        /// Step to load; the last frame when left out.
        #[serde(default)]
        step: Option<u64>,
    },
    /// Bead positions and polarities of a checkpoint file (`checkpoints/ckpt-*.bin` of any run).
    FromCheckpoint {
        /// The checkpoint file (relative paths are relative to the scene file).
        file: String,
    },
}

fn default_radius() -> f64 {
    1.0
}

/// Tissue-wide parameters as a scene gives them: dimensional values or the dimensionless groups
/// of `docs/model.md` 1.1 (never both for one quantity). Missing values take the paper's defaults.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ParamSpec {
    pub k_s: Option<f64>,
    pub l0: Option<f64>,
    pub pressure: Option<f64>,
    pub k_adh: Option<f64>,
    pub k_rep: Option<f64>,
    pub rc_adh: Option<f64>,
    pub rc_rep: Option<f64>,
    pub drag: Option<f64>,
    pub f_mot: Option<f64>,
    pub d_r: Option<f64>,
    pub dt: Option<f64>,
    /// `P / K_s`.
    pub p_tilde: Option<f64>,
    /// `K_adh / K_s`.
    pub k_adh_tilde: Option<f64>,
    /// `F_mot / (K_s l0)`.
    pub v0_tilde: Option<f64>,
    /// `D_r c / K_s`.
    pub d_r_tilde: Option<f64>,
}

/// Parameters for cells `first .. first + count` that differ from the tissue-wide ones.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CellOverride {
    /// First cell index.
    pub first: u32,
    /// Number of cells.
    pub count: u32,
    #[serde(default)]
    pub k_s: Option<f64>,
    #[serde(default)]
    pub l0: Option<f64>,
    #[serde(default)]
    pub pressure: Option<f64>,
    #[serde(default)]
    pub f_mot: Option<f64>,
    #[serde(default)]
    pub d_r: Option<f64>,
}

/// One stage of the protocol.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub enum Stage {
    /// No motility, no polarity noise: cells inflate and relax.
    Passive {
        /// Steps.
        steps: u64,
    },
    /// Motility and rotational noise on; the stage clock restarts at 0.
    Active {
        /// Steps.
        steps: u64,
    },
}

impl Stage {
    /// Steps of the stage.
    #[must_use]
    pub fn steps(&self) -> u64 {
        match self {
            Self::Passive { steps } | Self::Active { steps } => *steps,
        }
    }
    /// Whether motility and noise are on.
    #[must_use]
    pub fn is_active(&self) -> bool {
        matches!(self, Self::Active { .. })
    }
    /// `passive` or `active`.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Passive { .. } => "passive",
            Self::Active { .. } => "active",
        }
    }
}

/// Outputs and their triggers (`docs/output.md`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Bead frames.
    #[serde(default)]
    pub frames: FramesSpec,
    /// Per-cell table; fires with the frames when left out.
    #[serde(default)]
    pub cells: Option<Trigger>,
    /// Observables time series.
    #[serde(default = "default_observables")]
    pub observables: Trigger,
    /// When buffered rows of every table are written out as a new part file.
    #[serde(default = "default_flush")]
    pub flush: Trigger,
    /// When a checkpoint is written (all tables are flushed first).
    #[serde(default = "default_checkpoint")]
    pub checkpoint: Trigger,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            frames: FramesSpec::default(),
            cells: None,
            observables: default_observables(),
            flush: default_flush(),
            checkpoint: default_checkpoint(),
        }
    }
}

fn default_observables() -> Trigger {
    Trigger::every(1000)
}

fn default_flush() -> Trigger {
    Trigger::every(50_000)
}

fn default_checkpoint() -> Trigger {
    Trigger::every(100_000)
}

/// Blow-up detection.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetySpec {
    /// A bead moving further than this in one step stops the run (length). Beads rattle by up to
    /// ~0.08 per step at the paper's parameters, so the default 0.5 (half a cell radius) leaves
    /// room for that and still catches an unstable integration within a few steps.
    #[serde(default = "default_max_step")]
    pub max_step: f64,
    /// When to look for interpenetrating cells.
    #[serde(default = "default_overlap_check")]
    pub overlap_check: Trigger,
    /// A bead counts as inside another cell when it is inside that cell's polygon by more than
    /// this (length); defaults to rc_rep, so beads rattling across an edge are not flagged.
    #[serde(default)]
    pub overlap_margin: Option<f64>,
}

impl Default for SafetySpec {
    fn default() -> Self {
        Self {
            max_step: default_max_step(),
            overlap_check: default_overlap_check(),
            overlap_margin: None,
        }
    }
}

fn default_overlap_check() -> Trigger {
    Trigger::every(1000)
}

fn default_max_step() -> f64 {
    0.5
}

/// Bead frame output.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FramesSpec {
    /// When to write a frame.
    #[serde(default = "default_frames")]
    pub trigger: Trigger,
    /// Float width of x and y.
    #[serde(default)]
    pub precision: Precision,
}

impl Default for FramesSpec {
    fn default() -> Self {
        Self {
            trigger: default_frames(),
            precision: Precision::F64,
        }
    }
}

fn default_frames() -> Trigger {
    Trigger::every(5000)
}

/// Verlet-list settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NeighbourSpec {
    /// Skin added to `rc_adh` (length); the list is rebuilt when a bead drifts by half of it.
    #[serde(default = "default_skin")]
    pub skin: f64,
}

impl Default for NeighbourSpec {
    fn default() -> Self {
        Self {
            skin: default_skin(),
        }
    }
}

fn default_skin() -> f64 {
    0.2
}
