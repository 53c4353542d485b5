//! Completed runs taken into a boundary search before its first round (`--seed-from DIR`): a
//! grid's runs at the paper's scale cost CPU-hours that a search should not spend again.
//!
//! A run is taken only when it is the search's own scene at some axis value: the same scene
//! field for field after the axis value (and the line's), the seed, `sweep` and `boundary` are
//! set aside, completed, inside the bracket, on one of the line's values, and with the search's
//! estimate of D_eff. Runs of a sweep with `seeds: Common` share a seed across points, which
//! makes their errors correlated; the search's fit treats runs as independent, so of the runs
//! that share a seed only one is taken: the one nearest the bracket's centre on the axis's
//! scale, a choice made from the axis values alone, never from the results. Every run left out
//! is reported with the reason.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::manifest::{Manifest, RunStatus};
use crate::output::OutputError;
use crate::ronpath::{RonDoc, parse_path};
use crate::scene::{LoadedScene, SceneError};
use crate::sweep::search::{
    self, Crossing, Round, SearchError, SearchRun, State, UnrunnableScene, estimator_value,
    run_result, scene_of, spec_of, sweep_run,
};
use crate::sweep_plan::fmt_value;

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Imported {
    /// Runs taken, as recorded in the search's state.
    pub taken: Vec<SearchRun>,
    /// Run directories left out, each with why.
    pub left_out: Vec<(PathBuf, String)>,
    /// The state already held this import (the same command given again): nothing changed.
    pub already: bool,
}

/// Every run directory under `dir` (a run's own directory, or a sweep's with runs below it).
fn run_dirs(dir: &Path, depth: usize, found: &mut Vec<PathBuf>) {
    if dir.join("manifest.json").is_file() {
        found.push(dir.to_path_buf());
        return;
    }
    if depth == 0 {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut subdirs: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    subdirs.sort();
    for d in subdirs {
        run_dirs(&d, depth - 1, found);
    }
}

/// The number written at `path` in a scene's text, if the text spells it out.
fn value_at(text: &str, path: &str) -> Option<f64> {
    let doc = RonDoc::parse(text).ok()?;
    let node = doc.node(&parse_path(path).ok()?)?;
    text.get(node.span.0..node.span.1)?.trim().parse().ok()
}

/// A scene as JSON without the fields a search run may differ in.
fn comparable(scene: &LoadedScene) -> serde_json::Value {
    let mut s = scene.scene.clone();
    s.seed = 0;
    s.sweep = None;
    s.boundary = None;
    serde_json::to_value(&s).unwrap_or_default()
}

/// One candidate: its directory, axis value, line index and value, seed.
struct Candidate {
    dir: PathBuf,
    x: f64,
    crossing: usize,
    line: Option<f64>,
    seed: u64,
}

/// Why a completed run is not taken into a search (each is said in the import's notes).
#[derive(Debug, thiserror::Error)]
pub enum LeftOut {
    /// The search's own scene has no boundary section.
    #[error(transparent)]
    Search(#[from] SearchError),
    /// Its manifest cannot be read.
    #[error("unreadable manifest ({0})")]
    Manifest(#[source] OutputError),
    /// It did not complete.
    #[error("not completed (status {0})")]
    NotCompleted(RunStatus),
    /// Its manifest lacks the scene text or the seed.
    #[error("its manifest has no scene text or seed")]
    NoScene,
    /// Its scene no longer loads.
    #[error("its scene no longer loads ({0})")]
    SceneLoads(#[source] SceneError),
    /// Its scene sets no value of this path (the axis or the line).
    #[error("its scene does not set `{0}`")]
    Unset(String),
    /// Its axis value lies outside the search's bracket.
    #[error("{axis} = {} lies outside the bracket ({}, {})", fmt_value(*x), fmt_value(*lo), fmt_value(*hi))]
    OutsideBracket {
        /// The axis.
        axis: String,
        /// Its value.
        x: f64,
        /// The bracket's low end.
        lo: f64,
        /// Its high end.
        hi: f64,
    },
    /// Its value of the line's path is none of the line's values.
    #[error("{path} = {} is not one of the line's values", fmt_value(*value))]
    OffTheLine {
        /// The line's path.
        path: String,
        /// The run's value.
        value: f64,
    },
    /// The search's scene at its values cannot run.
    #[error(transparent)]
    Unrunnable(#[from] UnrunnableScene),
    /// Its scene differs from the search's at its values (the top-level fields that differ).
    #[error("its scene differs from the search's at {axis} = {} in: {}", fmt_value(*x), .differ.join(", "))]
    Differs {
        /// The axis.
        axis: String,
        /// Its value.
        x: f64,
        /// The fields that differ.
        differ: Vec<String>,
    },
    /// Its analysis has no estimate of D_eff by the search's estimator.
    #[error("analysis/diffusivity has no {0} estimate of D_eff")]
    NoEstimate(&'static str),
}

/// Why the run in `dir` cannot be taken into the search, or what it is.
fn examine(base: &LoadedScene, extra: &[String], dir: &Path) -> Result<Candidate, LeftOut> {
    let spec = spec_of(base)?;
    let m = Manifest::read(dir).map_err(LeftOut::Manifest)?;
    if m.status != RunStatus::Completed {
        return Err(LeftOut::NotCompleted(m.status));
    }
    let (Some(scene_text), Some(seed)) = (m.scene_text.as_deref(), m.seed) else {
        return Err(LeftOut::NoScene);
    };
    let sets = m.sets.clone().unwrap_or_default();
    let file = PathBuf::from(m.scene_file.as_deref().unwrap_or("scene.ron"));
    let theirs = LoadedScene::from_text(file, scene_text, &sets).map_err(LeftOut::SceneLoads)?;
    let x = value_at(&theirs.text, &spec.axis).ok_or_else(|| LeftOut::Unset(spec.axis.clone()))?;
    let (lo, hi) = spec.bracket;
    if !(lo..=hi).contains(&x) {
        return Err(LeftOut::OutsideBracket {
            axis: spec.axis.clone(),
            x,
            lo,
            hi,
        });
    }
    let (crossing, line) = match &spec.line {
        None => (0, None),
        Some((path, values)) => {
            let v = value_at(&theirs.text, path).ok_or_else(|| LeftOut::Unset(path.clone()))?;
            let j = values
                .iter()
                .position(|&w| w.to_bits() == v.to_bits())
                .ok_or_else(|| LeftOut::OffTheLine {
                    path: path.clone(),
                    value: v,
                })?;
            (j, Some(v))
        }
    };
    let probe = SearchRun {
        index: 0,
        crossing,
        round: 0,
        x,
        line,
        seed,
        why: String::new(),
        dir: PathBuf::new(),
    };
    let ours = scene_of(
        base,
        extra,
        &sweep_run(&probe, &spec.axis, spec.line.as_ref()),
    )?;
    let (a, b) = (comparable(&theirs), comparable(&ours));
    if a != b {
        let differ: Vec<String> = match (a.as_object(), b.as_object()) {
            (Some(a), Some(b)) => b
                .keys()
                .chain(a.keys())
                .filter(|k| a.get(*k) != b.get(*k))
                .cloned()
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect(),
            _ => vec!["(scene)".into()],
        };
        return Err(LeftOut::Differs {
            axis: spec.axis.clone(),
            x,
            differ,
        });
    }
    if estimator_value(&spec, &run_result(dir)).is_none() {
        return Err(LeftOut::NoEstimate(spec.estimator.name()));
    }
    Ok(Candidate {
        dir: dir.to_path_buf(),
        x,
        crossing,
        line,
        seed,
    })
}

/// Takes the completed runs under `dirs` into the boundary search of `base` in `out`, which
/// must not have started a round yet (module docs: which runs are taken and why). Given again
/// with the same directories, it changes nothing.
///
/// # Errors
/// No `boundary` section; the search has already started, or imported from other
/// directories; a directory that does not exist; the state could not be written.
pub fn import(
    base: &LoadedScene,
    extra: &[String],
    out: &Path,
    dirs: &[PathBuf],
) -> Result<Imported, SearchError> {
    let spec = spec_of(base)?;
    let mut given = Vec::new();
    for d in dirs {
        let abs = std::fs::canonicalize(d).map_err(|e| SearchError::State {
            path: d.clone(),
            why: format!("--seed-from: no such directory ({e})"),
        })?;
        given.push(abs);
    }
    let mut state = State::load_or_new(out, &spec)?;
    if !state.runs.is_empty() || !state.imported_from.is_empty() || !state.crossings.is_empty() {
        if state.imported_from == given {
            return Ok(Imported {
                already: true,
                ..Imported::default()
            });
        }
        return Err(SearchError::State {
            path: out.join("boundary").join("state.json"),
            why: if state.imported_from.is_empty() {
                "the search has started its rounds; runs can be taken in (--seed-from) only before its first round".into()
            } else {
                format!(
                    "the search took its first runs from {}; give the same --seed-from, or none",
                    state
                        .imported_from
                        .iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            },
        });
    }
    let mut found = Vec::new();
    for d in &given {
        run_dirs(d, 4, &mut found);
    }
    found.sort();
    found.dedup();
    let mut left_out = Vec::new();
    let mut by_seed: BTreeMap<u64, Vec<Candidate>> = BTreeMap::new();
    for d in found {
        match examine(base, extra, &d) {
            Ok(c) => by_seed.entry(c.seed).or_default().push(c),
            Err(why) => left_out.push((d, why.to_string())),
        }
    }
    let centre = 0.5 * (spec.scale.to_u(spec.bracket.0) + spec.scale.to_u(spec.bracket.1));
    let mut kept = Vec::new();
    for (_, mut group) in by_seed {
        // Nearest the bracket's centre, then by directory: from the axis values alone.
        group.sort_by(|a, b| {
            let da = (spec.scale.to_u(a.x) - centre).abs();
            let db = (spec.scale.to_u(b.x) - centre).abs();
            da.total_cmp(&db).then_with(|| a.dir.cmp(&b.dir))
        });
        let mut group = group.into_iter();
        let Some(first) = group.next() else { continue };
        for other in group {
            left_out.push((
                other.dir,
                format!(
                    "shares its seed with {}; one run per seed keeps the runs independent",
                    first.dir.display()
                ),
            ));
        }
        kept.push(first);
    }
    kept.sort_by(|a, b| {
        (a.crossing, a.x)
            .partial_cmp(&(b.crossing, b.x))
            .unwrap_or(std::cmp::Ordering::Equal)
            .then_with(|| a.dir.cmp(&b.dir))
    });
    let lines: Vec<Option<f64>> = spec.line.as_ref().map_or_else(
        || vec![None],
        |(_, v)| v.iter().copied().map(Some).collect(),
    );
    for line in &lines {
        state.crossings.push(Crossing {
            line: *line,
            rounds: Vec::new(),
            status: None,
            reason: None,
            answer: None,
        });
    }
    let taken: Vec<SearchRun> = kept
        .into_iter()
        .enumerate()
        .map(|(index, c)| SearchRun {
            index,
            crossing: c.crossing,
            round: 0,
            x: c.x,
            line: c.line,
            seed: c.seed,
            why: format!("taken from {}", c.dir.display()),
            dir: c.dir,
        })
        .collect();
    for (j, crossing) in state.crossings.iter_mut().enumerate() {
        let runs: Vec<usize> = taken
            .iter()
            .filter(|r| r.crossing == j)
            .map(|r| r.index)
            .collect();
        if !runs.is_empty() {
            crossing.rounds.push(Round {
                runs_before: 0,
                estimate: None,
                runs,
            });
        }
    }
    left_out.sort();
    if taken.is_empty() {
        // Nothing recorded: the search is as if no --seed-from had been given.
        return Ok(Imported {
            taken,
            left_out,
            already: false,
        });
    }
    state.runs.clone_from(&taken);
    state.imported_from = given;
    state.save(out)?;
    search::write_tables(out, &state, &spec)?;
    Ok(Imported {
        taken,
        left_out,
        already: false,
    })
}
