//! The `boundary` section of a scene (`docs/scenes.md`, "Boundary searches").

use serde::{Deserialize, Serialize};

use super::fit::Scale;
use super::plan::{FluidSide, Settings, Target};

/// Which estimate of D_eff the search locates the crossing of.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Estimator {
    /// `d_eff`: MSD / (4 D0 lag) of the time-averaged MSD over the fit window (the default:
    /// always positive, the less noisy of the two).
    #[default]
    Ratio,
    /// `d_eff_paper`: the paper's slope of the MSD from t0 over lags 5000-10000 (runs must
    /// reach a lag of 9900 time units).
    Paper,
}

impl Estimator {
    /// The diffusivity table's columns of the estimate and of its per-run error.
    #[must_use]
    pub fn columns(self) -> (&'static str, &'static str) {
        match self {
            Self::Ratio => ("d_eff", "d_eff_se_cells"),
            Self::Paper => ("d_eff_paper", "d_eff_paper_se_cells"),
        }
    }

    /// `ratio` or `paper`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Ratio => "ratio",
            Self::Paper => "paper",
        }
    }
}

/// A boundary search: where the observable crosses its threshold along one axis of the scene,
/// or along it at each value of a second axis (a line across a phase plane).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    /// The searched axis: any scene path `--set` accepts (`params.k_adh_tilde`).
    pub axis: String,
    /// The axis's bracket `(low, high)`; the crossing must lie between.
    pub bracket: (f64, f64),
    /// `Log` (the default) or `Linear`.
    #[serde(default)]
    pub scale: Scale,
    /// The estimate of D_eff located.
    #[serde(default)]
    pub estimator: Estimator,
    /// The phase threshold on D_eff (the paper's 0.001).
    #[serde(default = "default_threshold")]
    pub threshold: f64,
    /// Which side of the crossing is fluid along the axis (`Below` for adhesion).
    #[serde(default)]
    pub fluid: FluidSide,
    /// A second axis and its values: one crossing per value, each search warm-started from the
    /// previous value's answer.
    #[serde(default)]
    pub line: Option<(String, Vec<f64>)>,
    /// The interval to reach (default `Relative(0.1)`: +-10% of the crossing).
    #[serde(default)]
    pub target: Target,
    /// The interval's two-sided confidence level.
    #[serde(default = "default_level")]
    pub level: f64,
    /// The most runs per crossing.
    #[serde(default = "default_max_runs")]
    pub max_runs: u32,
    /// The most CPU-hours per crossing (the runs' wall time times their threads), if any.
    #[serde(default)]
    pub max_cpu_hours: Option<f64>,
    /// Runs per round (default: the worker threads locally, the array size on Slurm).
    #[serde(default)]
    pub batch: Option<u32>,
    /// The fewest runs before a crossing may be called converged.
    #[serde(default)]
    pub min_runs: u32,
}

fn default_threshold() -> f64 {
    1e-3
}
fn default_level() -> f64 {
    0.9
}
fn default_max_runs() -> u32 {
    60
}

impl BoundarySpec {
    /// The planner's settings with `batch` runs per round.
    #[must_use]
    pub fn settings(&self, batch: usize) -> Settings {
        Settings {
            lo: self.bracket.0,
            hi: self.bracket.1,
            scale: self.scale,
            threshold: self.threshold,
            fluid: self.fluid,
            target: self.target,
            level: self.level,
            batch: self.batch.map_or(batch, |b| b as usize).max(1),
            max_runs: self.max_runs as usize,
            min_runs: self.min_runs as usize,
        }
    }

    /// Every problem of the section, as (field path, message).
    #[must_use]
    pub fn problems(&self) -> Vec<(String, String)> {
        let mut e = Vec::new();
        let mut need = |ok: bool, path: &str, msg: String| {
            if !ok {
                e.push((format!("boundary.{path}"), msg));
            }
        };
        let (lo, hi) = self.bracket;
        need(
            lo.is_finite() && hi.is_finite() && lo < hi,
            "bracket",
            format!("must be (low, high) with low < high, got ({lo}, {hi})"),
        );
        need(
            self.scale != Scale::Log || lo > 0.0,
            "bracket",
            format!("a Log axis needs a bracket above zero, got low = {lo} (or use scale: Linear)"),
        );
        need(
            self.threshold.is_finite() && self.threshold > 0.0,
            "threshold",
            format!("must be a finite number > 0, got {}", self.threshold),
        );
        need(
            self.level > 0.5 && self.level < 1.0,
            "level",
            format!("must lie between 0.5 and 1, got {}", self.level),
        );
        need(
            self.max_runs >= 4,
            "max_runs",
            format!("a crossing needs at least 4 runs, got {}", self.max_runs),
        );
        let t = match self.target {
            Target::Relative(r) | Target::Absolute(r) => r,
        };
        need(
            t.is_finite() && t > 0.0,
            "target",
            format!("must be a finite number > 0, got {t}"),
        );
        if let Some(h) = self.max_cpu_hours {
            need(
                h.is_finite() && h > 0.0,
                "max_cpu_hours",
                format!("must be a finite number > 0, got {h}"),
            );
        }
        need(
            self.batch != Some(0),
            "batch",
            "must be at least 1".to_string(),
        );
        if let Some((path, values)) = &self.line {
            need(
                !values.is_empty() && values.iter().all(|v| v.is_finite()),
                "line",
                format!("`{path}` needs a list of finite values"),
            );
            need(
                path != &self.axis,
                "line",
                format!("the line's axis `{path}` is the searched axis"),
            );
        }
        e
    }
}
