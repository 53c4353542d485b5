//! What an analysis is asked for and what it reports: the analyses ([`ProbeKind`]), the
//! `analysis` section of a scene ([`AnalysisConfig`]), the phase rule, what the run tells the
//! analyses ([`RunInfo`]) and the printed [`Summary`].

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The analyses a user can ask for (all by default).
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum ProbeKind {
    /// MSD and alpha2 from t0 and averaged over origins (`analysis/msd`).
    Msd,
    /// D_eff, MSD exponent, phase, dt*, per-cell D_a (`diffusivity`, `cell_diffusivity`).
    Diffusivity,
    /// P(dx) at dt*, raw and scaled, with fits (`displacements`, `displacement_fit`).
    Displacements,
    /// Shape index and area statistics, P(S) per frame and over the window.
    Shape,
    /// Area fraction phi and phi'.
    Packing,
    /// Bond tensions: per bond (last frame), per cell, distribution of l - l0.
    Tension,
    /// Coordination number, contact graph per frame, T1 events.
    Contacts,
    /// Periodic Voronoi tessellation of the centres: sides, Voronoi shape index.
    Voronoi,
    /// psi6 per cell from Voronoi neighbours; mean modulus and global order.
    Hexatic,
    /// Path length per cell normalised by the sum over cells, displacement field.
    Mobility,
    /// Junctions of three, four, five or more cells (rosettes, Fig. S9) per frame.
    Rosettes,
}

impl ProbeKind {
    /// Every analysis.
    pub const ALL: [ProbeKind; 11] = [
        ProbeKind::Msd,
        ProbeKind::Diffusivity,
        ProbeKind::Displacements,
        ProbeKind::Shape,
        ProbeKind::Packing,
        ProbeKind::Tension,
        ProbeKind::Contacts,
        ProbeKind::Voronoi,
        ProbeKind::Hexatic,
        ProbeKind::Mobility,
        ProbeKind::Rosettes,
    ];
}

/// The tables the analysis writes under `analysis/`: an analysis replaces these and leaves any
/// other table there (a user's probe's, `analysis/NAME`) alone.
pub const TABLES: [&str; 16] = [
    "bonds",
    "cell_diffusivity",
    "cell_structure",
    "contacts",
    "diffusivity",
    "displacement_fit",
    "displacements",
    "histograms",
    "junctions",
    "mobility",
    "msd",
    "rosettes",
    "shape",
    "shape_histograms",
    "t1_events",
    "tissue",
];

/// Removes the analysis's own tables ([`TABLES`]) from `dir`.
///
/// # Errors
/// A table directory cannot be removed.
pub fn clear_tables(dir: &Path) -> Result<(), tissue_ecs_model::output::OutputError> {
    for t in TABLES {
        tissue_ecs_model::output::remove_dir(&dir.join(t))?;
    }
    Ok(())
}

/// `fluid` above the threshold, else `solid` (the paper's rule, Fig. 3).
#[must_use]
pub fn phase_of(d_eff: f64, threshold: f64) -> &'static str {
    if d_eff > threshold { "fluid" } else { "solid" }
}

/// The D_eff estimate that decides the phase (`docs/model.md` 6.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum PhaseRule {
    /// The paper's estimator (`d_eff_paper`: the slope of the MSD from t0 over lags of 5e6 to
    /// 1e7 iterations, over 4 D0) where the run reaches that far, else the ratio.
    #[default]
    Paper,
    /// `MSD(dt) / (4 D0 dt)` of the time-origin-averaged MSD over the fit window (`d_eff`).
    Ratio,
    /// The time-origin-averaged MSD's slope over the fit window / (4 D0) (`d_eff_slope`).
    Slope,
}

impl PhaseRule {
    /// The rule's name as written in the tables.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Ratio => "ratio",
            Self::Slope => "slope",
        }
    }

    /// The estimate the rule picks and the name of the estimator it came from: the paper's
    /// falls back to the ratio where the run is too short for its window.
    #[must_use]
    pub fn pick(
        self,
        paper: Option<f64>,
        ratio: Option<f64>,
        slope: Option<f64>,
    ) -> (Option<f64>, &'static str) {
        match self {
            Self::Paper if paper.is_some() => (paper, "paper"),
            Self::Paper | Self::Ratio => (ratio, "ratio"),
            Self::Slope => (slope, "slope"),
        }
    }

    /// The rule of a name written by [`PhaseRule::name`] (older tables: `ratio`).
    #[must_use]
    pub fn from_name(name: &str) -> Self {
        match name {
            "paper" => Self::Paper,
            "slope" => Self::Slope,
            _ => Self::Ratio,
        }
    }
}

/// What to analyse and how; the `analysis` section of a scene and the flags of `analyze`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisConfig {
    /// When the in-run probe samples (scenes only; default: the cells trigger, which defaults to
    /// the frames trigger). Ignored by `tissue-ecs analyze`, which uses the samples the run wrote.
    pub trigger: Option<tissue_ecs_model::trigger::Trigger>,
    /// First step used, the reference t0 (`None`: [`default_from`]).
    pub from: Option<i64>,
    /// Last step used.
    pub to: Option<i64>,
    /// Analyses to run; empty means all.
    pub probes: Vec<ProbeKind>,
    /// D_eff above which the tissue is called fluid (the paper: 0.001).
    pub fluid_threshold: f64,
    /// Which D_eff estimate the phase rule uses (default the paper's estimator where the run is
    /// long enough for it, else the ratio).
    pub phase_rule: PhaseRule,
    /// Frames a contact change must persist to count for T1 events.
    pub t1_persist: usize,
    /// Lag of the displacement distributions in steps (`None`: dt*, the alpha2 peak).
    pub displacement_lag: Option<i64>,
    /// With rigid walls, a cell is in the bulk when none of its beads is closer than this to a
    /// wall (`None`: rc_rep, the distance at which a wall holds a bead still).
    pub bulk_margin: Option<f64>,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        Self {
            trigger: None,
            from: None,
            to: None,
            probes: Vec::new(),
            fluid_threshold: 0.001,
            phase_rule: PhaseRule::Paper,
            t1_persist: 3,
            displacement_lag: None,
            bulk_margin: None,
        }
    }
}

impl AnalysisConfig {
    /// Whether analysis `k` runs.
    #[must_use]
    pub fn wants(&self, k: ProbeKind) -> bool {
        self.probes.is_empty() || self.probes.contains(&k)
    }
}

/// The default t0: 1e5 steps into the last active stage when that stage is longer than 2e5
/// steps, else its first step; the first step of the run without an active stage.
/// `stages` are `(active, first_step, steps)`.
#[must_use]
pub fn default_from(stages: &[(bool, i64, i64)]) -> i64 {
    match stages.iter().rev().find(|s| s.0) {
        Some(&(_, first, steps)) if steps > 200_000 => first + 100_000,
        Some(&(_, first, _)) => first,
        None => 0,
    }
}

/// What the analyses need to know about the run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunInfo {
    /// Time step.
    pub dt: f64,
    /// Free diffusivity `D0 = v0^2 / (2 D_r)` (the normalisation of D_eff).
    pub d0: f64,
    /// Box side.
    pub side: f64,
    /// Adhesion cut-off (contacts).
    pub rc_adh: f64,
    /// Repulsion cut-off (phi').
    pub rc_rep: f64,
    /// Rest length of every cell's bonds.
    pub l0: Vec<f64>,
    /// Rigid walls (else periodic).
    pub rigid: bool,
}

/// What the analysis found, printed at the end.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    /// Effective diffusivity, the ratio estimator.
    pub d_eff: Option<f64>,
    /// Effective diffusivity, the paper's estimator (`None` for runs too short for it).
    pub d_eff_paper: Option<f64>,
    /// The estimator that decided the phase (`paper`, `ratio` or `slope`).
    pub phase_estimator: Option<&'static str>,
    /// MSD exponent.
    pub beta: Option<f64>,
    /// Why `beta` is not to be read as physics, where it is not (too few time origins).
    pub beta_note: Option<String>,
    /// `fluid` or `solid`.
    pub phase: Option<&'static str>,
    /// Lag of the alpha2 peak, in steps.
    pub dt_star: Option<i64>,
    /// Cell samples analysed.
    pub frames: usize,
    /// Bead frames analysed.
    pub bead_frames: usize,
    /// Reference step t0.
    pub t0: Option<i64>,
    /// Time-mean over the bead frames of the mean shape index.
    pub mean_shape_index: Option<f64>,
    /// Time-mean area fraction.
    pub area_fraction: Option<f64>,
    /// Time-mean coordination number.
    pub mean_z: Option<f64>,
    /// k of the k-gamma fit of the normalised cell areas.
    pub k_gamma: Option<f64>,
    /// T1 events found.
    pub t1_events: Option<usize>,
    /// Time-mean of the mean |psi6|.
    pub psi6: Option<f64>,
    /// Where the tables went.
    pub dir: Option<PathBuf>,
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or("n/a".to_string(), |v| {
        if (1e-3..1e4).contains(&v.abs()) {
            format!("{v:.4}")
        } else {
            format!("{v:.3e}")
        }
    })
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} cell samples and {} bead frames from step {}: D_eff {} (ratio), {} (paper's \
             slope), MSD exponent {}, phase {} (by the {}), alpha2 peak at {} steps",
            self.frames,
            self.bead_frames,
            self.t0.unwrap_or(0),
            fmt_opt(self.d_eff),
            self.d_eff_paper
                .map_or("n/a, run too short".to_string(), |v| fmt_opt(Some(v))),
            self.beta
                .map_or("n/a".to_string(), |v| match &self.beta_note {
                    Some(n) => format!("{v:.3} ({n})"),
                    None => format!("{v:.3}"),
                }),
            self.phase.unwrap_or("n/a"),
            self.phase_estimator.unwrap_or("n/a"),
            self.dt_star.map_or("n/a".to_string(), |v| v.to_string()),
        )?;
        write!(
            f,
            "  mean shape index {}, area fraction {}, mean Z {}, T1 events {}, mean |psi6| {}, \
             k-gamma k of A/<A> {}",
            fmt_opt(self.mean_shape_index),
            fmt_opt(self.area_fraction),
            fmt_opt(self.mean_z),
            self.t1_events.map_or("n/a".to_string(), |v| v.to_string()),
            fmt_opt(self.psi6),
            fmt_opt(self.k_gamma),
        )?;
        if let Some(d) = &self.dir {
            write!(f, "\ntables: {}", d.display())?;
        }
        Ok(())
    }
}
