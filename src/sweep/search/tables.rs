//! The search's tables, `OUT/boundary/{runs,rounds,crossings}/`, rewritten from its state and
//! its finished runs.

use std::path::Path;

use crate::boundary::spec::{BoundarySpec, Estimator};
use crate::manifest::RunStatus;
use crate::output::{self, Columns, Tables};
use crate::sweep_plan::{column_name, fmt_value};

use super::SearchError;
use super::results::{RunResult, run_result};
use super::state::{Crossing, Round, State};

/// Writes `OUT/boundary/{runs,rounds,crossings}/` (replaced) from the state and the finished
/// runs.
///
/// # Errors
/// A failed write.
pub fn write_tables(out: &Path, state: &State, spec: &BoundarySpec) -> Result<(), SearchError> {
    let dir = out.join("boundary");
    for t in ["runs", "rounds", "crossings"] {
        output::remove_dir(&dir.join(t))?;
    }
    let results: Vec<RunResult> = state
        .runs
        .iter()
        .map(|r| run_result(&out.join(&r.dir)))
        .collect();
    let by = |r: &RunResult| match spec.estimator {
        Estimator::Ratio => r.ratio,
        Estimator::Paper => r.paper,
    };
    let axis = column_name(&spec.axis);
    let line = spec.line.as_ref().map(|l| column_name(&l.0));
    let mut tables = Tables::new(Some(dir.clone()));
    let mut runs = Columns::new()
        .i64("run", state.runs.iter().map(|r| r.index as i64))
        .i64("crossing", state.runs.iter().map(|r| r.crossing as i64))
        .i64("round", state.runs.iter().map(|r| r.round as i64));
    if let Some(l) = &line {
        runs = runs.opt_f64(l, state.runs.iter().map(|r| r.line));
    }
    runs = runs
        .f64(&axis, state.runs.iter().map(|r| r.x))
        .str("seed", state.runs.iter().map(|r| r.seed.to_string()))
        .str(
            "status",
            state
                .runs
                .iter()
                .map(|r| RunStatus::of(&out.join(&r.dir)).as_str()),
        )
        .opt_f64("d_eff", results.iter().map(|r| r.ratio.map(|v| v.0)))
        .opt_f64(
            "d_eff_se_cells",
            results.iter().map(|r| r.ratio.and_then(|v| v.1)),
        )
        .opt_f64("d_eff_paper", results.iter().map(|r| r.paper.map(|v| v.0)))
        .opt_f64(
            "d_eff_paper_se_cells",
            results.iter().map(|r| r.paper.and_then(|v| v.1)),
        )
        .opt_str(
            "phase",
            results.iter().map(|r| {
                by(r).map(|v| {
                    if v.0 > spec.threshold {
                        "fluid"
                    } else {
                        "solid"
                    }
                })
            }),
        )
        .str(
            "estimator",
            state.runs.iter().map(|_| spec.estimator.name()),
        )
        .opt_f64("cpu_hours", results.iter().map(|r| r.cpu_hours))
        .str("why", state.runs.iter().map(|r| r.why.clone()))
        .str(
            "dir",
            state
                .runs
                .iter()
                .map(|r| r.dir.to_string_lossy().into_owned()),
        );
    tables.write("runs", runs)?;
    let rounds: Vec<(usize, &Crossing, usize, &Round)> = state
        .crossings
        .iter()
        .enumerate()
        .flat_map(|(j, c)| c.rounds.iter().enumerate().map(move |(k, r)| (j, c, k, r)))
        .collect();
    let est = |r: &Round| r.estimate.clone().unwrap_or_default();
    let mut cols = Columns::new().i64("crossing", rounds.iter().map(|r| r.0 as i64));
    if let Some(l) = &line {
        cols = cols.opt_f64(l, rounds.iter().map(|r| r.1.line));
    }
    cols = cols
        .i64("round", rounds.iter().map(|r| r.2 as i64))
        .i64("runs_before", rounds.iter().map(|r| r.3.runs_before as i64))
        .opt_f64("estimate", rounds.iter().map(|r| est(r.3).x))
        .opt_f64("low", rounds.iter().map(|r| est(r.3).low))
        .opt_f64("high", rounds.iter().map(|r| est(r.3).high))
        .f64("level", rounds.iter().map(|_| spec.level))
        .str(
            "chosen",
            rounds.iter().map(|r| {
                r.3.runs
                    .iter()
                    .map(|&i| fmt_value(state.runs[i].x))
                    .collect::<Vec<_>>()
                    .join(" ")
            }),
        )
        .str(
            "why",
            rounds.iter().map(|r| {
                r.3.runs
                    .first()
                    .map_or(String::new(), |&i| state.runs[i].why.clone())
            }),
        )
        .str("note", rounds.iter().map(|r| est(r.3).note));
    tables.write("rounds", cols)?;
    let cpu = |j: usize| {
        let of_crossing = state
            .runs
            .iter()
            .zip(&results)
            .filter(|(r, _)| r.crossing == j);
        super::results::total_cpu_hours(of_crossing.map(|(_, res)| res))
    };
    let count = |j: usize| state.runs.iter().filter(|r| r.crossing == j).count() as i64;
    let c = &state.crossings;
    // A crossing still running has no answer yet: its row carries the estimate of its last
    // round that had one, and the note says which, so the table never loses what a search knows.
    let answer = |k: usize| match &c[k].answer {
        Some(a) => a.clone(),
        None => c[k]
            .rounds
            .iter()
            .enumerate()
            .rev()
            .find_map(|(i, r)| r.estimate.clone().map(|e| (i, e)))
            .map(|(i, mut e)| {
                let then = if e.note.is_empty() {
                    String::new()
                } else {
                    format!("; {}", e.note)
                };
                e.note = format!("running: the estimate of round {i}{then}");
                e
            })
            .unwrap_or_default(),
    };
    let mut cols = Columns::new().i64("crossing", (0..c.len()).map(|k| k as i64));
    if let Some(l) = &line {
        cols = cols.opt_f64(l, c.iter().map(|c| c.line));
    }
    cols = cols
        .str("axis", c.iter().map(|_| spec.axis.clone()))
        .opt_str("status", c.iter().map(|c| c.status.clone()))
        .opt_f64("estimate", (0..c.len()).map(|k| answer(k).x))
        .opt_f64("low", (0..c.len()).map(|k| answer(k).low))
        .opt_f64("high", (0..c.len()).map(|k| answer(k).high))
        .f64("level", c.iter().map(|_| spec.level))
        .str("estimator", c.iter().map(|_| spec.estimator.name()))
        .f64("threshold", c.iter().map(|_| spec.threshold))
        .i64("runs", (0..c.len()).map(count))
        .i64(
            "runs_in_fit",
            (0..c.len()).map(|k| answer(k).runs_in_fit as i64),
        )
        .f64("cpu_hours", (0..c.len()).map(cpu))
        .opt_str("reason", c.iter().map(|c| c.reason.clone()))
        .str("note", (0..c.len()).map(|k| answer(k).note));
    tables.write("crossings", cols)?;
    tables.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::search::state::EstimateRecord;

    /// A crossing still running has no answer: its row carries the estimate of its last round
    /// that had one (not a later round without a fit), and the note names that round; once
    /// stopped, the answer.
    #[test]
    fn a_running_crossing_row_carries_its_last_estimate() {
        let spec: BoundarySpec =
            ron::from_str("(axis: \"params.k_adh\", bracket: (0.01, 1.0))").unwrap();
        let estimate = |x: f64| EstimateRecord {
            x: Some(x),
            low: Some(0.9 * x),
            high: Some(1.1 * x),
            runs_in_fit: 5,
            note: "a note".into(),
            ..EstimateRecord::default()
        };
        let round = |e: Option<EstimateRecord>| Round {
            runs_before: 4,
            estimate: e,
            runs: Vec::new(),
        };
        let mut state = State {
            format: "tissue-ecs boundary".into(),
            spec: spec.clone(),
            runs: Vec::new(),
            crossings: vec![Crossing {
                line: None,
                rounds: vec![
                    round(None),
                    round(Some(estimate(0.3))),
                    round(Some(estimate(0.2))),
                    round(None),
                ],
                status: None,
                reason: None,
                answer: None,
            }],
            imported_from: Vec::new(),
        };
        let dir = tempfile::tempdir().unwrap();
        let row = |state: &State| {
            write_tables(dir.path(), state, &spec).unwrap();
            let b = crate::output::read_table(&dir.path().join("boundary/crossings")).unwrap();
            let f = |name: &str| {
                let c = b[0].column_by_name(name).unwrap();
                let a = c
                    .as_any()
                    .downcast_ref::<arrow_array::Float64Array>()
                    .unwrap();
                arrow_array::Array::is_valid(a, 0).then(|| a.value(0))
            };
            let note = b[0].column_by_name("note").unwrap();
            let note = note
                .as_any()
                .downcast_ref::<arrow_array::StringArray>()
                .unwrap();
            (
                f("estimate"),
                f("low"),
                f("high"),
                note.value(0).to_string(),
            )
        };
        let (x, low, high, note) = row(&state);
        assert_eq!(
            (x, low, high),
            (Some(0.2), Some(0.9 * 0.2), Some(1.1 * 0.2))
        );
        assert_eq!(note, "running: the estimate of round 2; a note");
        state.crossings[0].status = Some("converged".into());
        state.crossings[0].answer = Some(estimate(0.25));
        let (x, _, _, note) = row(&state);
        assert_eq!((x, note.as_str()), (Some(0.25), "a note"));
    }
}
