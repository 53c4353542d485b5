//! Running a boundary search: rounds of runs chosen by [`plan::decide`], executed by the sweep
//! runner, recorded in `OUT/boundary/` before they start so that a search stopped anywhere (a
//! run, the planner, the whole process) goes on where it was when started again: unfinished
//! runs are resumed from their checkpoints, none is run twice, and the planner's choices depend
//! only on the finished runs.
//!
//! Layout: `OUT/runs/run=NNNN/` (normal run directories), `OUT/boundary/state.json` (the rounds
//! and their runs, the search's memory), and the tables `OUT/boundary/runs/`,
//! `OUT/boundary/rounds/` and `OUT/boundary/crossings/` (`docs/output.md`).

mod results;
mod state;
mod tables;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::boundary::fit::Observation;
use crate::boundary::plan::{self, SearchFailure, Stop};
use crate::boundary::spec::{BoundarySpec, Estimator};
use crate::manifest::RunStatus;
use crate::output::OutputError;
use crate::scene::{LoadedScene, SceneError};
use crate::sweep::runner::{self, Outcome, RunOptions};
use crate::sweep_plan::{SweepRun, column_name, fmt_value, splitmix};

pub use results::{RunResult, run_result};
pub use state::{Crossing, EstimateRecord, Round, SearchRun, State};
pub use tables::write_tables;

/// Why a search could not go on.
#[derive(Debug, thiserror::Error)]
pub enum SearchError {
    /// The scene has no `boundary` section.
    #[error("{0}: not a boundary search (no `boundary` section)")]
    NotASearch(PathBuf),
    /// A run's scene is invalid.
    #[error("boundary run {index} ({label}): {source}")]
    Scene {
        /// The run.
        index: usize,
        /// Its parameters.
        label: String,
        /// Why.
        source: SceneError,
    },
    /// The state file or a table could not be read or written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The state file is not this search's.
    #[error("{path}: {why}")]
    State {
        /// The state file.
        path: PathBuf,
        /// Why it is refused.
        why: String,
    },
}

/// The seed of run `index` of a boundary search of a scene with seed `seed`: SplitMix64 chained
/// over the seed, a fixed tag and the index. Runs are numbered over the whole search (every
/// crossing of a line), so no two runs share a seed.
#[must_use]
pub fn run_seed(seed: u64, index: usize) -> u64 {
    // "tissue-ecs boundary", a stream of its own.
    splitmix(splitmix(seed ^ 0x626f_756e_6461_7279) ^ index as u64)
}

/// What the caller is told as the search goes.
pub struct Hooks<'a> {
    /// Steps advanced by any run.
    pub advanced: &'a (dyn Fn(u64) + Sync),
    /// A run finished, with its outcome.
    pub finished: &'a (dyn Fn(&SweepRun, &Outcome) + Sync),
    /// A line of news (a round chosen, an estimate, a stop).
    pub say: &'a dyn Fn(&str),
    /// The runs of a round are about to start: their number and steps each.
    pub round_started: &'a dyn Fn(usize, u64),
}

/// How a search call ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Ended {
    /// Every crossing stopped (converged, budget or failed).
    Done(Vec<Crossing>),
    /// Stopped on request; the same call again goes on.
    Interrupted,
}

pub(crate) fn sweep_run(
    out_label: &SearchRun,
    axis: &str,
    line: Option<&(String, Vec<f64>)>,
) -> SweepRun {
    let mut values = vec![(column_name(axis), axis.to_string(), out_label.x)];
    if let (Some((path, _)), Some(v)) = (line, out_label.line) {
        values.insert(0, (column_name(path), path.clone(), v));
    }
    SweepRun {
        index: out_label.index,
        values,
        repeat: 0,
        seed: out_label.seed,
        dir: out_label.dir.clone(),
    }
}

fn label(r: &SweepRun) -> String {
    r.values
        .iter()
        .map(|(n, _, v)| format!("{n}={}", fmt_value(*v)))
        .chain(std::iter::once(format!("run={}", r.index)))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A search run whose scene cannot run.
#[derive(Debug, thiserror::Error)]
pub enum UnrunnableScene {
    /// The values the search sets make the scene invalid.
    #[error(transparent)]
    Invalid(SceneError),
    /// The parameters at the run's values are numerically unstable: the values, and the refusal.
    #[error("{source} (at {at})")]
    Unstable {
        /// The run's values.
        at: String,
        /// The refusal.
        source: SceneError,
    },
}

/// The scene of search run `r`, refused like a single run when its parameters are numerically
/// unstable.
pub(crate) fn scene_of(
    base: &LoadedScene,
    extra: &[String],
    r: &SweepRun,
) -> Result<LoadedScene, UnrunnableScene> {
    let mut sets = extra.to_vec();
    sets.extend(r.sets());
    let scene = LoadedScene::from_text(base.file.clone(), &base.text, &sets)
        .map_err(UnrunnableScene::Invalid)?;
    scene
        .refuse_unstable()
        .map_err(|source| UnrunnableScene::Unstable {
            at: label(r),
            source,
        })?;
    Ok(scene)
}

/// The scene's boundary section.
pub(crate) fn spec_of(base: &LoadedScene) -> Result<BoundarySpec, SearchError> {
    base.scene
        .boundary
        .clone()
        .ok_or_else(|| SearchError::NotASearch(base.file.clone()))
}

/// What a search needs next.
#[derive(Clone, Debug, PartialEq)]
pub enum Next {
    /// These runs (of one round) must run: the round just chosen, or one left unfinished.
    Run(Vec<SearchRun>),
    /// Every crossing has stopped.
    Done(Vec<Crossing>),
}

pub(crate) fn estimator_value(spec: &BoundarySpec, r: &RunResult) -> Option<(f64, Option<f64>)> {
    match spec.estimator {
        Estimator::Ratio => r.ratio,
        Estimator::Paper => r.paper,
    }
}

/// The planner's step on disk: reads the search in `out`, stops the crossings whose runs say
/// so, and returns the runs that must run next (recording a new round, before any of its runs
/// starts, when the last one is finished), or that every crossing is done. `batch` is the
/// round size unless the section gives one. Runs nothing itself, so the command line's local
/// loop and a Slurm planner job share it.
///
/// # Errors
/// No `boundary` section, a bracket end that makes no runnable scene, or the state or tables
/// could not be read or written.
#[allow(clippy::too_many_lines)]
pub fn plan(
    base: &LoadedScene,
    extra: &[String],
    out: &Path,
    batch: usize,
    say: &dyn Fn(&str),
) -> Result<Next, SearchError> {
    let spec = spec_of(base)?;
    let settings = spec.settings(batch);
    let lines: Vec<Option<f64>> = spec.line.as_ref().map_or_else(
        || vec![None],
        |(_, v)| v.iter().copied().map(Some).collect(),
    );
    // Both ends of the bracket at every line value must make valid, stable scenes.
    for (j, l) in lines.iter().enumerate() {
        for x in [spec.bracket.0, spec.bracket.1] {
            let probe = SearchRun {
                index: 0,
                crossing: j,
                round: 0,
                x,
                line: *l,
                seed: base.scene.seed,
                why: String::new(),
                dir: PathBuf::new(),
            };
            let r = sweep_run(&probe, &spec.axis, spec.line.as_ref());
            if let Err(why) = scene_of(base, extra, &r) {
                return Err(SearchError::State {
                    path: base.file.clone(),
                    why: format!(
                        "boundary: the bracket's end {} makes no runnable scene: {why}",
                        fmt_value(x)
                    ),
                });
            }
        }
    }
    let mut state = State::load_or_new(out, &spec)?;
    let mut guess: Option<(f64, f64)> = None;
    for (j, line_value) in lines.iter().enumerate() {
        if state.crossings.len() <= j {
            state.crossings.push(Crossing {
                line: *line_value,
                rounds: Vec::new(),
                status: None,
                reason: None,
                answer: None,
            });
        }
        let prefix = line_value.map_or(String::new(), |v| {
            format!(
                "{}={}: ",
                spec.line.as_ref().map_or("", |l| l.0.as_str()),
                fmt_value(v)
            )
        });
        if state.crossings[j].status.is_none() {
            let mine: Vec<SearchRun> = state
                .runs
                .iter()
                .filter(|r| r.crossing == j)
                .cloned()
                .collect();
            let status = |r: &SearchRun| RunStatus::of(&out.join(&r.dir));
            let pending: Vec<SearchRun> = mine
                .iter()
                .filter(|r| status(r) != RunStatus::Completed)
                .cloned()
                .collect();
            if let Some(bad) = pending.iter().find(|r| status(r) == RunStatus::Failed) {
                let c = &mut state.crossings[j];
                c.status = Some("failed".into());
                c.reason = Some(format!(
                    "run {} ({}) failed, so its result is missing; its manifest says why",
                    bad.index,
                    bad.dir.display()
                ));
                say(&format!(
                    "{prefix}failed: {}",
                    c.reason.as_deref().unwrap_or("")
                ));
                state.save(out)?;
                write_tables(out, &state, &spec)?;
            } else if !pending.is_empty() {
                return Ok(Next::Run(pending));
            } else {
                // Every run of this crossing is finished: decide.
                let results: Vec<RunResult> =
                    mine.iter().map(|r| run_result(&out.join(&r.dir))).collect();
                let mut obs = Vec::new();
                let mut missing = None;
                for (r, res) in mine.iter().zip(&results) {
                    match estimator_value(&spec, res) {
                        Some((v, se)) => obs.push(Observation {
                            x: r.x,
                            value: v,
                            se: se.unwrap_or(0.0),
                        }),
                        None => missing = Some(r),
                    }
                }
                let cpu = results::total_cpu_hours(&results);
                let mut decision = plan::decide(&settings, &obs, guess);
                if let Some(r) = missing {
                    decision.round.clear();
                    decision.stop = Some(Stop::Failed(SearchFailure::NoEstimate {
                        index: r.index,
                        dir: r.dir.clone(),
                        estimator: spec.estimator.name(),
                        hint: if spec.estimator == Estimator::Paper {
                            ": the paper's estimator needs runs whose MSD reaches a lag of 9900 time units; use estimator: Ratio or lengthen the active stage"
                        } else {
                            ": give the scene an `analysis` section with the diffusivity probe"
                        },
                    }));
                }
                if decision.stop.is_none()
                    && let Some(max) = spec.max_cpu_hours
                    && cpu >= max
                {
                    decision.round.clear();
                    decision.stop = Some(Stop::Budget);
                }
                let record = decision.estimate.as_ref().map(EstimateRecord::from);
                say(&format!(
                    "{prefix}{} run(s), {:.2} CPU-hours: {}",
                    obs.len(),
                    cpu,
                    describe(record.as_ref(), spec.level)
                ));
                let round = state.crossings[j].rounds.len();
                let first = state.runs.len();
                let mut new_runs = Vec::new();
                for (k, p) in decision.round.iter().enumerate() {
                    let index = first + k;
                    let mut dir = PathBuf::from("runs");
                    dir.push(format!("run={index:04}"));
                    new_runs.push(SearchRun {
                        index,
                        crossing: j,
                        round,
                        x: p.x,
                        line: *line_value,
                        seed: run_seed(base.scene.seed, index),
                        why: p.why.to_string(),
                        dir,
                    });
                }
                // A chosen run whose scene cannot run stops the crossing before anything starts.
                if decision.stop.is_none()
                    && let Some(why) = new_runs.iter().find_map(|r| {
                        scene_of(base, extra, &sweep_run(r, &spec.axis, spec.line.as_ref())).err()
                    })
                {
                    new_runs.clear();
                    decision.stop = Some(Stop::Failed(SearchFailure::Unrunnable(Arc::new(why))));
                }
                let c = &mut state.crossings[j];
                if let Some(s) = decision.stop {
                    c.status = Some(s.name().into());
                    c.reason = match &s {
                        Stop::Failed(why) => Some(why.to_string()),
                        Stop::Budget => Some(format!(
                            "the budget ({} runs{}) is spent; the interval is what it reached (raise it, `--set boundary.max_runs=N` or `boundary.max_cpu_hours=H`, and run the same command to go on)",
                            spec.max_runs,
                            spec.max_cpu_hours
                                .map_or(String::new(), |h| format!(" or {h} CPU-hours"))
                        )),
                        Stop::Converged => None,
                    };
                    c.answer = record;
                    say(&format!(
                        "{prefix}{}{}",
                        s.name(),
                        c.reason
                            .as_ref()
                            .map_or(String::new(), |r| format!(": {r}"))
                    ));
                    state.save(out)?;
                    write_tables(out, &state, &spec)?;
                } else {
                    say(&format!(
                        "{prefix}round {round}: {} run(s) at {} ({})",
                        new_runs.len(),
                        new_runs
                            .iter()
                            .map(|r| format!("{:.4e}", r.x))
                            .collect::<Vec<_>>()
                            .join(", "),
                        decision.round.first().map_or("", |p| p.why)
                    ));
                    c.rounds.push(Round {
                        runs_before: obs.len(),
                        estimate: record,
                        runs: new_runs.iter().map(|r| r.index).collect(),
                    });
                    state.runs.extend(new_runs.iter().cloned());
                    // The round is on disk before any of its runs starts.
                    state.save(out)?;
                    write_tables(out, &state, &spec)?;
                    return Ok(Next::Run(new_runs));
                }
            }
        }
        let c = &state.crossings[j];
        guess = c.answer.as_ref().and_then(|a| {
            let x = a.x?;
            let h = match (a.low, a.high) {
                (Some(l), Some(h)) => 0.5 * (spec.scale.to_u(h) - spec.scale.to_u(l)),
                _ => 0.0,
            };
            Some((x, h))
        });
    }
    Ok(Next::Done(state.crossings.clone()))
}

/// Runs the search runs `runs` of the search of `base` in `out`, several at once as `options`
/// shares the threads; the outcomes go to `hooks`. Returns the failures that are not the run's
/// own (a lock held by another process), which the caller cannot plan past.
fn execute_runs(
    base: &LoadedScene,
    extra: &[String],
    out: &Path,
    runs: &[SearchRun],
    options: &RunOptions,
    stop: &Arc<AtomicBool>,
    hooks: &Hooks<'_>,
) -> Result<Vec<String>, SearchError> {
    let spec = spec_of(base)?;
    let sweep_runs: Vec<SweepRun> = runs
        .iter()
        .enumerate()
        .map(|(k, r)| SweepRun {
            index: k,
            ..sweep_run(r, &spec.axis, spec.line.as_ref())
        })
        .collect();
    let mut scenes = Vec::new();
    for (r, s) in sweep_runs.iter().zip(runs) {
        scenes.push(scene_of(base, extra, r).map_err(|why| SearchError::State {
            path: out.join(&s.dir),
            why: why.to_string(),
        })?);
    }
    let steps: u64 = base.scene.stages.iter().map(|s| s.steps()).sum();
    (hooks.round_started)(runs.len(), steps);
    let locked = std::sync::Mutex::new(Vec::<String>::new());
    let finished = |r: &SweepRun, o: &Outcome| {
        let named = SweepRun {
            index: runs[r.index].index,
            ..r.clone()
        };
        if matches!(o, Outcome::Locked(_))
            && let Ok(mut f) = locked.lock()
        {
            f.push(format!("run {} ({}): {o}", named.index, label(&named)));
        }
        (hooks.finished)(&named, o);
    };
    let todo: Vec<usize> = (0..runs.len()).collect();
    runner::execute(
        (&sweep_runs, &scenes),
        &todo,
        out,
        options,
        stop,
        hooks.advanced,
        &finished,
    );
    Ok(locked.into_inner().unwrap_or_default())
}

/// Runs (or continues) the boundary search of `base` into `out`: [`plan`] and its runs, round
/// after round, until every crossing stops or `stop` is set.
///
/// # Errors
/// As [`plan`]; and a run whose directory another process holds.
pub fn run(
    base: &LoadedScene,
    extra: &[String],
    out: &Path,
    options: &RunOptions,
    stop: &Arc<AtomicBool>,
    hooks: &Hooks<'_>,
) -> Result<Ended, SearchError> {
    loop {
        match plan(base, extra, out, options.threads, hooks.say)? {
            Next::Done(c) => return Ok(Ended::Done(c)),
            Next::Run(runs) => {
                let locked = execute_runs(base, extra, out, &runs, options, stop, hooks)?;
                if stop.load(Ordering::Relaxed) {
                    return Ok(Ended::Interrupted);
                }
                if let Some(l) = locked.first() {
                    return Err(SearchError::State {
                        path: out.to_path_buf(),
                        why: format!("another process holds a run of this search: {l}"),
                    });
                }
            }
        }
    }
}

/// Runs search run `index` alone (a Slurm array task): resumed from its checkpoint when it was
/// stopped, skipped when completed.
///
/// # Errors
/// No such run in the search's state, or its scene is invalid.
pub fn run_one(
    base: &LoadedScene,
    extra: &[String],
    out: &Path,
    index: usize,
    options: &RunOptions,
    stop: &Arc<AtomicBool>,
    hooks: &Hooks<'_>,
) -> Result<Vec<String>, SearchError> {
    let spec = spec_of(base)?;
    let state = State::load_or_new(out, &spec)?;
    let run = state
        .runs
        .iter()
        .find(|r| r.index == index)
        .cloned()
        .ok_or_else(|| SearchError::State {
            path: State::path(out),
            why: format!(
                "the search has no run {index} (it has {}; `tissue-ecs slurm` chooses them)",
                state.runs.len()
            ),
        })?;
    execute_runs(base, extra, out, &[run], options, stop, hooks)
}

/// The estimate in a phrase: `K = 0.0421 (90% interval 0.0398 - 0.0447, +-6.0%)`.
#[must_use]
pub fn describe(e: Option<&EstimateRecord>, level: f64) -> String {
    let Some(e) = e else {
        return "no estimate yet".into();
    };
    let pct = 100.0 * level;
    let text = match (e.x, e.low, e.high) {
        (Some(x), Some(l), Some(h)) => format!(
            "crossing {x:.4e} ({pct:.0}% interval {l:.4e} - {h:.4e}, +-{:.1}%)",
            100.0 * (h - l) / (2.0 * x.abs())
        ),
        (Some(x), ..) => format!("crossing near {x:.4e}, {pct:.0}% interval unbounded"),
        _ => "no crossing located yet".into(),
    };
    if e.note.is_empty() {
        text
    } else {
        format!("{text}; {}", e.note)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run's axis value comes back from state.json bit for bit (else a run started from the
    /// state, as a Slurm task does, would run another parameter than the planner chose).
    #[test]
    fn axis_values_round_trip_through_the_state_exactly() {
        let xs = [
            0.215_443_469_003_188_3,
            1.0 / 3.0,
            4.641_588_833_612_777_5,
            1e-300,
            0.1 + 0.2,
        ];
        let runs: Vec<SearchRun> = xs
            .iter()
            .enumerate()
            .map(|(index, &x)| SearchRun {
                index,
                crossing: 0,
                round: 0,
                x,
                line: Some(x * 7.0),
                seed: run_seed(1, index),
                why: String::new(),
                dir: PathBuf::new(),
            })
            .collect();
        let text = serde_json::to_string(&runs).unwrap();
        let back: Vec<SearchRun> = serde_json::from_str(&text).unwrap();
        for (a, b) in runs.iter().zip(&back) {
            assert_eq!(a.x.to_bits(), b.x.to_bits());
            assert_eq!(a.line.map(f64::to_bits), b.line.map(f64::to_bits));
        }
        assert_ne!(run_seed(1, 0), run_seed(1, 1));
    }
}
