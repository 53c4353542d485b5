//! The search's memory, `OUT/boundary/state.json`: its crossings, their rounds and every run,
//! written before a round starts so that a stopped search goes on where it was.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::boundary::plan::Estimate;
use crate::boundary::spec::BoundarySpec;
use crate::output::{self, OutputError};

use super::SearchError;

/// One run of the search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchRun {
    /// Index over the whole search.
    pub index: usize,
    /// Which crossing (index into the line's values; 0 without a line).
    pub crossing: usize,
    /// The round of that crossing.
    pub round: usize,
    /// The axis value.
    pub x: f64,
    /// The line's value, if the search traces a line.
    pub line: Option<f64>,
    /// The run's seed.
    pub seed: u64,
    /// Why the planner put it there.
    pub why: String,
    /// Run directory relative to the search's output directory.
    pub dir: PathBuf,
}

/// The estimate as recorded.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimateRecord {
    /// Point estimate.
    pub x: Option<f64>,
    /// Interval low end (None: unbounded).
    pub low: Option<f64>,
    /// Interval high end.
    pub high: Option<f64>,
    /// Runs in the local fit.
    pub runs_in_fit: usize,
    /// Between-run standard deviation on the fit's scale.
    pub tau: Option<f64>,
    /// Whether the data are monotone near the line.
    pub monotone: bool,
    /// What limits it.
    pub note: String,
}

impl From<&Estimate> for EstimateRecord {
    fn from(e: &Estimate) -> Self {
        Self {
            x: e.x,
            low: e.low,
            high: e.high,
            runs_in_fit: e.runs_in_fit,
            tau: e.tau,
            monotone: e.monotone,
            note: e.note.clone(),
        }
    }
}

/// One round: the estimate from the runs before it and the runs it started.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Round {
    /// Runs finished before it.
    pub runs_before: usize,
    /// The estimate from them.
    pub estimate: Option<EstimateRecord>,
    /// The runs it started (indices).
    pub runs: Vec<usize>,
}

/// One crossing (one value of the line, or the only one).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Crossing {
    /// The line's value.
    pub line: Option<f64>,
    /// Its rounds so far.
    pub rounds: Vec<Round>,
    /// `converged`, `budget` or `failed`, once stopped.
    pub status: Option<String>,
    /// Why it failed, or what limited it.
    pub reason: Option<String>,
    /// The final estimate.
    pub answer: Option<EstimateRecord>,
}

/// The search's memory, `OUT/boundary/state.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// `tissue-ecs boundary`.
    pub format: String,
    /// The boundary section it was made for (a search is not continued under another).
    pub spec: BoundarySpec,
    /// Every run started.
    pub runs: Vec<SearchRun>,
    /// Every crossing begun.
    pub crossings: Vec<Crossing>,
    /// The directories completed runs were taken from before the first round (`--seed-from`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub imported_from: Vec<PathBuf>,
}

const FORMAT: &str = "tissue-ecs boundary";

impl State {
    pub(super) fn path(out: &Path) -> PathBuf {
        out.join("boundary").join("state.json")
    }

    /// The state of the search in `out`, or a new one for `spec`. A state made under another
    /// budget (`max_runs`, `max_cpu_hours`) takes `spec`'s, and its crossings stopped by the
    /// budget are reopened.
    ///
    /// # Errors
    /// An unreadable state, or one made for another boundary section.
    pub fn load_or_new(out: &Path, spec: &BoundarySpec) -> Result<Self, SearchError> {
        let path = Self::path(out);
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Ok(Self {
                format: FORMAT.into(),
                spec: spec.clone(),
                runs: Vec::new(),
                crossings: Vec::new(),
                imported_from: Vec::new(),
            });
        };
        let mut state: Self = serde_json::from_str(&text).map_err(|e| SearchError::State {
            path: path.clone(),
            why: format!("not a boundary search's state ({e})"),
        })?;
        if state.spec != *spec {
            let budget_only = BoundarySpec {
                max_runs: spec.max_runs,
                max_cpu_hours: spec.max_cpu_hours,
                ..state.spec.clone()
            } == *spec;
            if !budget_only {
                return Err(SearchError::State {
                    path,
                    why: "made for another `boundary` section (only `max_runs` and `max_cpu_hours` may change between calls); give another --out, or remove the directory to start afresh".into(),
                });
            }
            // A new budget: the runs so far stand (the budget only caps how many runs a round
            // starts), and the crossings the old budget stopped are decided again under it.
            state.spec = spec.clone();
            for c in &mut state.crossings {
                if c.status.as_deref() == Some("budget") {
                    (c.status, c.reason, c.answer) = (None, None, None);
                }
            }
        }
        Ok(state)
    }

    pub(crate) fn save(&self, out: &Path) -> Result<(), SearchError> {
        let value = serde_json::to_value(self).map_err(|e| SearchError::State {
            path: Self::path(out),
            why: e.to_string(),
        })?;
        std::fs::create_dir_all(out.join("boundary"))
            .map_err(|e| OutputError::Io(out.join("boundary"), e))?;
        output::write_json_atomic(&Self::path(out), &value)?;
        Ok(())
    }
}
