//! Scenes: the RON files that describe a run (`docs/scenes.md`).
//!
//! A scene is parsed with serde (unknown fields and wrong types are errors with the line and
//! column ron reports), then validated field by field; every validation error names the file, the
//! line and column of the offending value (found with [`crate::ronpath`]) and the field path.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::output::Precision;
use crate::params::Params;
use crate::ronpath::{self, RonDoc, Segment};
use crate::shipped::{self, SceneSource, ShippedScene};
pub use crate::tissue::Frame;
use crate::trigger::Trigger;

mod validate;

pub use validate::RSA_JAMMING_COVERAGE;
use validate::validate;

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

/// One problem found in a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldError {
    /// 1-based line of the value (or of its nearest spelled-out parent).
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// Field path, e.g. `cells.beads`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// No file of that name, and no shipped scene either.
    #[error(
        "{file}: no such scene file, and no shipped scene of that name (shipped: {shipped}; `tissue-ecs scenes` lists them)"
    )]
    NotFound {
        /// The name as given.
        file: PathBuf,
        /// The shipped scenes' names.
        shipped: String,
    },
    /// The file could not be read.
    #[error("{0}: cannot read scene: {1}")]
    Io(PathBuf, #[source] std::io::Error),
    /// A `--set` argument is malformed or does not apply.
    #[error("{file}: --set {arg}: {message}")]
    Set {
        /// The scene file.
        file: PathBuf,
        /// The argument as given.
        arg: String,
        /// What is wrong.
        message: String,
    },
    /// The text does not parse into a scene, or its values are invalid.
    #[error("{}", format_field_errors(file, errors))]
    Invalid {
        /// The scene file.
        file: PathBuf,
        /// Every problem found.
        errors: Vec<FieldError>,
    },
    /// The parameters make the explicit step unstable: the run would blow up.
    #[error(
        "{file}: {name} = {value:.4}: {note} (`tissue-ecs check`, or `Scene.check()` in Python, gives every derived quantity)"
    )]
    Unstable {
        /// The scene file.
        file: PathBuf,
        /// The stability ratio.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is refused.
        note: String,
    },
}

fn format_field_errors(file: &Path, errors: &[FieldError]) -> String {
    let mut s = String::new();
    for (k, e) in errors.iter().enumerate() {
        if k > 0 {
            s.push('\n');
        }
        s.push_str(&format!(
            "{}:{}:{}: field `{}`: {}",
            file.display(),
            e.line,
            e.column,
            e.field,
            e.message
        ));
    }
    s
}

/// A scene read from a file, with the text it was parsed from (after `--set`).
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// Where it came from.
    pub file: PathBuf,
    /// The RON text after applying `--set` edits.
    pub text: String,
    /// The `--set` arguments applied, in order.
    pub sets: Vec<String>,
    /// Directory that relative paths in the scene (`cells: FromRun(run: ...)`) are relative to:
    /// the scene file's directory, made absolute when possible (the current directory for a
    /// shipped scene).
    pub base_dir: PathBuf,
    /// The parsed scene.
    pub scene: Scene,
    /// Resolved tissue-wide parameters.
    pub params: Params,
}

fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}

impl LoadedScene {
    /// The refusal every front end applies before a run (a single scene, each run of a sweep or
    /// a boundary search, Python): an error when a stability ratio of the explicit step says
    /// the run would blow up, else the warnings, one line each.
    ///
    /// # Errors
    /// [`SceneError::Unstable`] naming the ratio.
    pub fn refuse_unstable(&self) -> Result<Vec<String>, SceneError> {
        use crate::params::{Severity, stability};
        let mut warnings = Vec::new();
        for r in stability(&self.params) {
            match r.severity {
                Severity::Ok => {}
                Severity::Warning => warnings.push(format!(
                    "{}: {} = {:.4}: {}",
                    self.file.display(),
                    r.name,
                    r.value,
                    r.note
                )),
                Severity::Error => {
                    return Err(SceneError::Unstable {
                        file: self.file.clone(),
                        name: r.name,
                        value: r.value,
                        note: r.note,
                    });
                }
            }
        }
        Ok(warnings)
    }

    /// Loads the scene a command-line argument names: the file if it exists, otherwise the
    /// shipped scene of that name (`passive_jamming`, `scenes/passive_jamming.ron`; see
    /// [`crate::shipped`]), whose relative paths resolve against the current directory. Returns
    /// the shipped scene used, if any.
    ///
    /// # Errors
    /// [`SceneError`]: neither a file nor a shipped scene, or an invalid scene.
    pub fn load(
        arg: &Path,
        sets: &[String],
    ) -> Result<(Self, Option<&'static ShippedScene>), SceneError> {
        match shipped::resolve(arg) {
            SceneSource::File(f) => Ok((Self::from_file(f, sets)?, None)),
            SceneSource::Shipped(s) => {
                let scene = Self::from_text(PathBuf::from(s.file_name()), s.text, sets)?;
                Ok((scene, Some(s)))
            }
            SceneSource::Missing(file) => Err(SceneError::NotFound {
                file,
                shipped: shipped::names(),
            }),
        }
    }

    /// Reads, edits (`--set path=value`), parses and validates a scene file.
    ///
    /// # Errors
    /// [`SceneError`] naming the file, the line and column, and the field.
    pub fn from_file(file: impl AsRef<Path>, sets: &[String]) -> Result<Self, SceneError> {
        let file = file.as_ref().to_path_buf();
        let text = std::fs::read_to_string(&file).map_err(|e| SceneError::Io(file.clone(), e))?;
        Self::from_text(file, &text, sets)
    }

    /// As [`Self::from_file`], for scene text already in memory (`file` names it in messages).
    ///
    /// # Errors
    /// [`SceneError`] naming the file, the line and column, and the field.
    pub fn from_text(file: PathBuf, text: &str, sets: &[String]) -> Result<Self, SceneError> {
        let mut text = text.to_string();
        for arg in sets {
            let set_err = |message: String| SceneError::Set {
                file: file.clone(),
                arg: arg.clone(),
                message,
            };
            let (path, value) = arg
                .split_once('=')
                .ok_or_else(|| set_err("expected path=value, e.g. params.k_adh=30".into()))?;
            let path = ronpath::parse_path(path).map_err(|e| set_err(e.to_string()))?;
            if value.trim().is_empty() {
                return Err(set_err("the value is empty".into()));
            }
            // A parameter set in one spelling replaces the scene's other spelling of it.
            if let Some(other) = other_spelling(&path) {
                text = ronpath::remove_field(&text, &other).map_err(|e| set_err(e.to_string()))?;
            }
            text = ronpath::set_path(&text, &path, value.trim())
                .map_err(|e| set_err(e.to_string()))?;
        }
        let invalid = |errors: Vec<FieldError>| SceneError::Invalid {
            file: file.clone(),
            errors,
        };
        let doc = RonDoc::parse(&text).map_err(|(at, message)| {
            let (line, column) = ronpath::line_col(&text, at);
            invalid(vec![FieldError {
                line,
                column,
                field: "(scene)".into(),
                message,
            }])
        })?;
        let scene: Scene = ron_options().from_str(&text).map_err(|e| {
            let (line, column) = (e.span.start.line, e.span.start.col);
            let offset = offset_of(&text, line, column);
            let mut path = doc.path_at(offset);
            let message = match &e.code {
                ron::Error::MissingStructField { field, .. } => {
                    path.push(Segment::Field((*field).to_string()));
                    format!("the required field `{field}` is missing")
                }
                ron::Error::IntegerOutOfBounds => {
                    "integer out of range (this field takes a non-negative integer)".to_string()
                }
                other => other.to_string(),
            };
            let path = ronpath::format_path(&path);
            invalid(vec![FieldError {
                line,
                column,
                field: if path.is_empty() {
                    "(scene)".into()
                } else {
                    path
                },
                message,
            }])
        })?;
        let (params, mut problems) = resolve_params(&scene.params);
        problems.extend(validate(&scene, &params));
        if !problems.is_empty() {
            let errors = problems
                .into_iter()
                .map(|(path, message)| {
                    let segs = ronpath::parse_path(&path).unwrap_or_default();
                    let (line, column) = doc.locate(&segs);
                    FieldError {
                        line,
                        column,
                        field: path,
                        message,
                    }
                })
                .collect();
            return Err(invalid(errors));
        }
        let parent = file.parent().unwrap_or(Path::new("."));
        let parent = if parent.as_os_str().is_empty() {
            Path::new(".")
        } else {
            parent
        };
        let base_dir = parent
            .canonicalize()
            .unwrap_or_else(|_| parent.to_path_buf());
        Ok(Self {
            base_dir,
            file,
            text,
            sets: sets.to_vec(),
            scene,
            params,
        })
    }
}

fn offset_of(text: &str, line: usize, column: usize) -> usize {
    let mut off = 0;
    for (k, l) in text.split_inclusive('\n').enumerate() {
        if k + 1 == line {
            return off
                + l.char_indices()
                    .nth(column.saturating_sub(1))
                    .map_or(l.len(), |(b, _)| b);
        }
        off += l.len();
    }
    text.len()
}

/// The parameters a scene may give dimensional or dimensionless, as (dimensional, dimensionless).
pub const SPELLINGS: [(&str, &str); 4] = [
    ("pressure", "p_tilde"),
    ("k_adh", "k_adh_tilde"),
    ("f_mot", "v0_tilde"),
    ("d_r", "d_r_tilde"),
];

/// For `params.X` where X has two spellings, the path of the other one.
fn other_spelling(path: &[Segment]) -> Option<Vec<Segment>> {
    let [Segment::Field(p), Segment::Field(x)] = path else {
        return None;
    };
    if p != "params" {
        return None;
    }
    let other = SPELLINGS.iter().find_map(|(d, t)| {
        if x == d {
            Some(*t)
        } else if x == t {
            Some(*d)
        } else {
            None
        }
    })?;
    Some(vec![
        Segment::Field("params".into()),
        Segment::Field(other.into()),
    ])
}

/// Resolves dimensional and dimensionless parameters; returns the problems as (path, message).
fn resolve_params(s: &ParamSpec) -> (Params, Vec<(String, String)>) {
    let d = Params::default();
    let mut problems = Vec::new();
    let k_s = s.k_s.unwrap_or(d.k_s);
    let l0 = s.l0.unwrap_or(d.l0);
    let drag = s.drag.unwrap_or(d.drag);
    // A dimensional value or its dimensionless form (converted by `from_tilde`), not both.
    let mut pick = |(dim, dim_name): (Option<f64>, &str),
                    (tilde, tilde_name): (Option<f64>, &str),
                    from_tilde: &dyn Fn(f64) -> f64,
                    default: f64| match (dim, tilde) {
        (Some(_), Some(_)) => {
            let message = format!("both params.{dim_name} and params.{tilde_name} are given");
            problems.push((
                format!("params.{tilde_name}"),
                message + "; give one of them",
            ));
            default
        }
        (Some(v), None) => v,
        (None, Some(t)) => from_tilde(t),
        (None, None) => default,
    };
    let pressure = pick(
        (s.pressure, "pressure"),
        (s.p_tilde, "p_tilde"),
        &|t| t * k_s,
        d.pressure,
    );
    let k_adh = pick(
        (s.k_adh, "k_adh"),
        (s.k_adh_tilde, "k_adh_tilde"),
        &|t| t * k_s,
        d.k_adh,
    );
    let f_mot = pick(
        (s.f_mot, "f_mot"),
        (s.v0_tilde, "v0_tilde"),
        &|t| t * k_s * l0,
        d.f_mot,
    );
    let d_r = pick(
        (s.d_r, "d_r"),
        (s.d_r_tilde, "d_r_tilde"),
        &|t| t * k_s / drag,
        d.d_r,
    );
    let p = Params {
        k_s,
        l0,
        pressure,
        k_adh,
        k_rep: s.k_rep.unwrap_or(d.k_rep),
        rc_adh: s.rc_adh.unwrap_or(d.rc_adh),
        rc_rep: s.rc_rep.unwrap_or(d.rc_rep),
        drag,
        f_mot,
        d_r,
        dt: s.dt.unwrap_or(d.dt),
    };
    (p, problems)
}

impl fmt::Display for LoadedScene {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())
    }
}
