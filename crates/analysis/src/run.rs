//! `tissue-ecs analyze`: the analyses of a run directory's Parquet tables, written back as tables
//! under `RUN_DIR/analysis/` by the [`Analyzer`] the in-run `analysis` probe uses.

use std::path::{Path, PathBuf};

use arrow_array::{Float64Array, Int32Array, Int64Array};

use super::pipeline::{
    AnalysisConfig, Analyzer, PipelineError, Roster, RunInfo, Summary, default_from,
};
use tissue_ecs_model::manifest::{BoxKind, Manifest};
use tissue_ecs_model::output::{self, OutputError, column};

/// Why an analysis could not run.
#[derive(Debug, thiserror::Error)]
pub enum AnalyzeError {
    /// Reading or writing tables failed.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The analysis of the run in the directory failed.
    #[error("{0}: {1}")]
    Pipeline(PathBuf, #[source] PipelineError),
    /// The in-run analysis failed: sampling at a step, or when it finished (`None`).
    #[error("{at}{1}", at = .0.map(|s| format!("step {s}: ")).unwrap_or_default())]
    InRun(Option<i64>, #[source] PipelineError),
    /// The run directory lacks what the analysis needs: the directory, and what is missing.
    #[error("{0}: {1}")]
    Run(PathBuf, String),
}

impl AnalyzeError {
    /// The [`AnalyzeError::Run`] of a message about the run in `dir`.
    pub fn run_in(dir: &Path) -> impl Fn(String) -> Self + Copy + '_ {
        move |message| Self::Run(dir.to_path_buf(), message)
    }
}

/// The `lineage` table of a run, by cell id: its parent and generation.
#[derive(Debug, Default)]
pub struct Lineage(std::collections::HashMap<i32, (Option<i32>, i32)>);

impl Lineage {
    /// The run's `lineage` table, if it has one (a run whose scene has `growth`).
    ///
    /// # Errors
    /// Unreadable parts or missing columns.
    pub fn read(dir: &Path) -> Result<Option<Self>, AnalyzeError> {
        use arrow_array::Array;
        let table = dir.join("lineage");
        if !table.is_dir() {
            return Ok(None);
        }
        let fail = AnalyzeError::run_in(dir);
        let mut out = Self::default();
        for b in output::read_table(&table)? {
            let cell = column::<Int32Array>(&b, "cell").map_err(|e| fail(e.to_string()))?;
            let parent = column::<Int32Array>(&b, "parent").map_err(|e| fail(e.to_string()))?;
            let generation =
                column::<Int32Array>(&b, "generation").map_err(|e| fail(e.to_string()))?;
            for r in 0..b.num_rows() {
                let p = parent.is_valid(r).then(|| parent.value(r));
                out.0.insert(cell.value(r), (p, generation.value(r)));
            }
        }
        Ok(Some(out))
    }

    /// The first cell `id` descends from (itself for a first cell; `None` if the table does
    /// not know it yet: a cell alive in a run that has not ended).
    #[must_use]
    pub fn root(&self, mut id: i32) -> Option<i32> {
        for _ in 0..=self.0.len() {
            match self.0.get(&id)? {
                (Some(p), _) => id = *p,
                (None, _) => return Some(id),
            }
        }
        None
    }

    /// The parent of cell `id` (`Some(None)` for a cell without one), if the table knows it.
    #[must_use]
    pub fn parent(&self, id: i32) -> Option<Option<i32>> {
        self.0.get(&id).map(|g| g.0)
    }

    /// The generation of cell `id` (0 for a first cell), if the table knows it.
    #[must_use]
    pub fn generation(&self, id: i32) -> Option<i32> {
        self.0.get(&id).map(|g| g.1)
    }
}

/// The rest length of every cell of a run, by id: the manifest's for the first cells, and a
/// daughter's is its first ancestor's (daughters inherit their mother's mechanics).
#[derive(Debug)]
pub struct RestLengths {
    first: Vec<f64>,
    /// The one rest length of a tissue whose first cells share it.
    uniform: Option<f64>,
    lineage: Option<Lineage>,
}

impl RestLengths {
    /// The rest lengths of the run in `dir` whose first cells have `info.l0`.
    ///
    /// # Errors
    /// An unreadable `lineage` table.
    pub fn of_run(dir: &Path, info: &RunInfo) -> Result<Self, AnalyzeError> {
        let uniform = info
            .l0
            .first()
            .copied()
            .filter(|&l0| info.l0.iter().all(|&v| v == l0));
        Ok(Self {
            first: info.l0.clone(),
            uniform,
            // Every cell of a uniform tissue has the one rest length: no lineage needed.
            lineage: if uniform.is_some() {
                None
            } else {
                Lineage::read(dir)?
            },
        })
    }

    /// Cell `id`'s rest length.
    ///
    /// # Errors
    /// A cell born in the run whose first ancestor the `lineage` table does not name (a run
    /// that has not ended, in a tissue whose cells differ in rest length).
    pub fn of(&self, id: u32) -> Result<f64, UnknownRestLength> {
        if let Some(&l0) = self.first.get(id as usize) {
            return Ok(l0);
        }
        if let Some(l0) = self.uniform {
            return Ok(l0);
        }
        let root = self.lineage.as_ref().and_then(|l| l.root(id as i32));
        root.and_then(|r| self.first.get(r as usize).copied())
            .ok_or(UnknownRestLength { cell: id })
    }
}

/// A cell whose rest length [`RestLengths::of`] cannot give.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "cell {cell} was born in the run and its first ancestor is not in the lineage table (the run \
     has not ended); the first cells' rest lengths differ, so its own is unknown"
)]
pub struct UnknownRestLength {
    /// The cell's id.
    pub cell: u32,
}

/// Calls `each` with every sample of the run's `cells` table with `from <= step <= to`, in
/// step order, as (step, cell ids, centres, areas, shape indices), cells in ascending id order.
///
/// # Errors
/// Unreadable parts or missing columns.
pub fn for_each_cells_sample(
    dir: &Path,
    from: Option<i64>,
    to: Option<i64>,
    mut each: impl FnMut(i64, &[u32], Vec<(f64, f64)>, Vec<f64>, Vec<f64>) -> Result<(), AnalyzeError>,
) -> Result<usize, AnalyzeError> {
    let fail = AnalyzeError::run_in(dir);
    type Row = (i64, i32, f64, f64, f64, f64);
    let mut rows: Vec<Row> = Vec::new();
    let mut count = 0;
    let mut flush = |rows: &mut Vec<Row>| -> Result<(), AnalyzeError> {
        if rows.is_empty() {
            return Ok(());
        }
        rows.sort_by_key(|r| r.1);
        let step = rows[0].0;
        let ids: Vec<u32> = rows.iter().map(|r| r.1 as u32).collect();
        each(
            step,
            &ids,
            rows.iter().map(|r| (r.2, r.3)).collect(),
            rows.iter().map(|r| r.4).collect(),
            rows.iter().map(|r| r.5).collect(),
        )?;
        count += 1;
        rows.clear();
        Ok(())
    };
    for part in output::table_parts(&dir.join("cells"))? {
        for b in output::read_part(&part)? {
            let s = column::<Int64Array>(&b, "step").map_err(|e| fail(e.to_string()))?;
            let c = column::<Int32Array>(&b, "cell").map_err(|e| fail(e.to_string()))?;
            let x = column::<Float64Array>(&b, "x").map_err(|e| fail(e.to_string()))?;
            let y = column::<Float64Array>(&b, "y").map_err(|e| fail(e.to_string()))?;
            let area = column::<Float64Array>(&b, "area").map_err(|e| fail(e.to_string()))?;
            let shape =
                column::<Float64Array>(&b, "shape_index").map_err(|e| fail(e.to_string()))?;
            for r in 0..b.num_rows() {
                let step = s.value(r);
                if from.is_some_and(|f| step < f) || to.is_some_and(|t| step > t) {
                    continue;
                }
                if rows.last().is_some_and(|l| l.0 != step) {
                    flush(&mut rows)?;
                }
                rows.push((
                    step,
                    c.value(r),
                    x.value(r),
                    y.value(r),
                    area.value(r),
                    shape.value(r),
                ));
            }
        }
    }
    flush(&mut rows)?;
    Ok(count)
}

/// Calls `each` with every frame of the run's `frames` table with `from <= step <= to`, in step
/// order, as (step, stage, time, beads), reading one part at a time.
///
/// # Errors
/// Unreadable parts, missing columns, broken rings, or the first error `each` returns (which
/// stops the reading).
pub fn for_each_frame(
    dir: &Path,
    from: Option<i64>,
    to: Option<i64>,
    mut each: impl FnMut(i64, i32, f64, &tissue_ecs_model::tissue::Beads) -> Result<(), AnalyzeError>,
) -> Result<usize, AnalyzeError> {
    let parts = output::table_parts(&dir.join("frames"))?;
    for_each_frame_in(dir, &parts, from, to, |s, g, t, b, _| each(s, g, t, b))
}

/// [`for_each_frame`] over some of the `frames` parts only (each step's rows are in one part),
/// with the cell ids of the frame's rings (ascending: ring `a` is the cell `ids[a]` of the
/// `cell` column). The caller's error type `E` is `each`'s, so a reader of frames (a picture, an
/// export) keeps its own errors.
///
/// # Errors
/// Unreadable parts, missing columns, or broken rings; and any error of `each`, as it is.
pub fn for_each_frame_in<E: From<AnalyzeError>>(
    dir: &Path,
    parts: &[PathBuf],
    from: Option<i64>,
    to: Option<i64>,
    mut each: impl FnMut(i64, i32, f64, &tissue_ecs_model::tissue::Beads, &[i32]) -> Result<(), E>,
) -> Result<usize, E> {
    let fail = AnalyzeError::run_in(dir);
    let mut count = 0;
    let mut current: Option<(i64, i32, f64)> = None;
    let mut rows: Vec<(i32, i32, f64, f64)> = Vec::new();
    let mut flush = |key: (i64, i32, f64), rows: &mut Vec<(i32, i32, f64, f64)>| -> Result<(), E> {
        rows.sort_by_key(|r| (r.0, r.1));
        let mut b = tissue_ecs_model::tissue::Beads {
            ring_start: vec![0],
            ..Default::default()
        };
        let mut ids = Vec::new();
        for (k, r) in rows.iter().enumerate() {
            if k > 0 && rows[k - 1].0 != r.0 {
                b.ring_start.push(k as u32);
            }
            if k == 0 || rows[k - 1].0 != r.0 {
                ids.push(r.0);
            }
            b.x.push(r.2);
            b.y.push(r.3);
            b.cell.push(b.ring_start.len() as u32 - 1);
        }
        b.ring_start.push(rows.len() as u32);
        if b.ring_start.windows(2).any(|w| w[1] < w[0] + 3) {
            return Err(fail(format!(
                "frame at step {} has a ring with fewer than 3 beads",
                key.0
            ))
            .into());
        }
        each(key.0, key.1, key.2, &b, &ids)?;
        count += 1;
        rows.clear();
        Ok(())
    };
    for part in parts {
        for b in output::read_part(part).map_err(AnalyzeError::from)? {
            let s = column::<Int64Array>(&b, "step").map_err(|e| fail(e.to_string()))?;
            let g = column::<Int32Array>(&b, "stage").map_err(|e| fail(e.to_string()))?;
            let t = column::<Float64Array>(&b, "time").map_err(|e| fail(e.to_string()))?;
            let c = column::<Int32Array>(&b, "cell").map_err(|e| fail(e.to_string()))?;
            let k = column::<Int32Array>(&b, "bead").map_err(|e| fail(e.to_string()))?;
            let (x, y) = (
                output::floats(&b, "x").map_err(|e| fail(e.to_string()))?,
                output::floats(&b, "y").map_err(|e| fail(e.to_string()))?,
            );
            for r in 0..b.num_rows() {
                let step = s.value(r);
                if from.is_some_and(|f| step < f) || to.is_some_and(|t| step > t) {
                    continue;
                }
                if let Some(key) = current.filter(|cur| cur.0 != step) {
                    flush(key, &mut rows)?;
                }
                current = Some((step, g.value(r), t.value(r)));
                rows.push((c.value(r), k.value(r), x[r], y[r]));
            }
        }
    }
    if let Some(key) = current {
        flush(key, &mut rows)?;
    }
    Ok(count)
}

/// A run's `manifest.json`.
fn read_manifest(dir: &Path) -> Result<Manifest, AnalyzeError> {
    Manifest::read(dir)
        .map_err(|e| AnalyzeError::run_in(dir)(format!("no readable manifest.json ({e})")))
}

/// The [`RunInfo`] and default reference step of a run, from its `manifest.json`.
///
/// # Errors
/// No readable manifest, or one lacking the parameters.
pub fn run_info(dir: &Path) -> Result<(RunInfo, i64), AnalyzeError> {
    let fail = AnalyzeError::run_in(dir);
    let manifest = read_manifest(dir)?;
    let p = manifest
        .params
        .ok_or_else(|| fail("manifest.json has no params".into()))?;
    let mut l0 = vec![p.l0; manifest.cells];
    let overrides = manifest
        .scene
        .as_ref()
        .and_then(|s| s["overrides"].as_array());
    for o in overrides.into_iter().flatten() {
        if let (Some(first), Some(count), Some(v)) =
            (o["first"].as_u64(), o["count"].as_u64(), o["l0"].as_f64())
        {
            for r in l0.iter_mut().skip(first as usize).take(count as usize) {
                *r = v;
            }
        }
    }
    let stages: Vec<(bool, i64, i64)> = manifest
        .stages
        .iter()
        .map(|s| {
            let first = s.first_step as i64 - 1;
            (s.kind == "active", first, s.last_step as i64 - first)
        })
        .collect();
    let info = RunInfo {
        dt: p.dt,
        d0: p.d0(),
        side: manifest.box_side,
        rc_adh: p.rc_adh,
        rc_rep: p.rc_rep,
        l0,
        rigid: manifest.box_kind == BoxKind::Rigid,
    };
    Ok((info, default_from(&stages)))
}

/// The settings given for analysing a run again (the flags of `tissue-ecs analyze`); each one
/// left `None` is taken from the scene's `analysis` section ([`scene_analysis`]), else from
/// [`AnalysisConfig::default`]. `probes` empty means all, whatever the scene chose.
#[derive(Clone, Debug, Default)]
pub struct Reanalysis {
    /// Reference step t0.
    pub from: Option<i64>,
    /// Last step used.
    pub to: Option<i64>,
    /// Analyses to run; empty means all.
    pub probes: Vec<crate::pipeline::ProbeKind>,
    /// D_eff above which the tissue is called fluid.
    pub fluid_threshold: Option<f64>,
    /// Which D_eff estimate decides the phase.
    pub phase_rule: Option<crate::pipeline::PhaseRule>,
    /// Frames a contact change must persist to count for T1 events.
    pub t1_persist: Option<usize>,
    /// Lag of the displacement distributions in steps.
    pub displacement_lag: Option<i64>,
}

impl Reanalysis {
    /// The configuration for analysing the run in `dir` again: these settings over the
    /// scene's own.
    ///
    /// # Errors
    /// As [`scene_analysis`].
    pub fn config(&self, dir: &Path) -> Result<AnalysisConfig, AnalyzeError> {
        let scene = scene_analysis(dir)?.unwrap_or_default();
        Ok(AnalysisConfig {
            from: self.from.or(scene.from),
            to: self.to.or(scene.to),
            probes: self.probes.clone(),
            fluid_threshold: self.fluid_threshold.unwrap_or(scene.fluid_threshold),
            phase_rule: self.phase_rule.unwrap_or(scene.phase_rule),
            t1_persist: self.t1_persist.unwrap_or(scene.t1_persist),
            displacement_lag: self.displacement_lag.or(scene.displacement_lag),
            ..scene
        })
    }
}

/// The `analysis` section of the scene a run was made from, as its `manifest.json` records it
/// (`None` when the scene had none), so that analysing the run again starts from the settings
/// its in-run analysis used: the same t0, window and phase rule.
///
/// # Errors
/// No readable manifest, or a section this version cannot read (a run of another version).
pub fn scene_analysis(dir: &Path) -> Result<Option<AnalysisConfig>, AnalyzeError> {
    let fail = AnalyzeError::run_in(dir);
    let manifest = read_manifest(dir)?;
    match manifest
        .scene
        .as_ref()
        .map_or(&serde_json::Value::Null, |s| &s["analysis"])
    {
        serde_json::Value::Null => Ok(None),
        v => serde_json::from_value(v.clone())
            .map(Some)
            .map_err(|e| fail(format!("manifest.json: scene.analysis: {e}"))),
    }
}

/// Runs the analyses of `config` on a run directory, writing into `out` (default
/// `RUN_DIR/analysis/`, replaced).
///
/// # Errors
/// Missing tables or manifest, too few samples, unequal spacing, or failed writes.
pub fn analyze(
    dir: &Path,
    config: AnalysisConfig,
    out: Option<PathBuf>,
) -> Result<Summary, AnalyzeError> {
    let (info, default_t0) = run_info(dir)?;
    let rest = RestLengths::of_run(dir, &info)?;
    let pipe = |source| AnalyzeError::Pipeline(dir.to_path_buf(), source);
    let fail = AnalyzeError::run_in(dir);
    let out = out.unwrap_or_else(|| dir.join("analysis"));
    let mut a = Analyzer::new(config, info, default_t0, Some(out)).map_err(pipe)?;
    let (from, to) = (Some(a.from()), a.config().to);
    for_each_cells_sample(dir, from, to, |step, ids, c, ar, s| {
        a.push_cells(step, ids, c, ar, s).map_err(pipe)
    })?;
    let parts = output::table_parts(&dir.join("frames"))?;
    for_each_frame_in(dir, &parts, from, to, |step, stage, time, beads, ids| {
        let ids: Vec<u32> = ids.iter().map(|&id| id as u32).collect();
        let l0 = ids
            .iter()
            .map(|&id| rest.of(id))
            .collect::<Result<Vec<f64>, UnknownRestLength>>()
            .map_err(|m| fail(format!("frame at step {step}: {m}")))?;
        let roster = Roster { ids: &ids, l0: &l0 };
        a.push_frame(step, stage, time, beads, roster).map_err(pipe)
    })?;
    a.finish().map_err(pipe)
}
