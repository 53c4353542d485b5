//! `tissue-ecs analyze`: the analyses of a run directory's Parquet tables, written back as tables
//! under `RUN_DIR/analysis/` through the same [`Tables`] writer the simulation uses.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, Int32Array, Int64Array, StringArray};
use arrow_schema::{DataType, Field};

use super::msd;
use crate::output::{self, OutputError, Tables, column, read_table};

/// Why an analysis could not run.
#[derive(Debug, thiserror::Error)]
pub enum AnalyzeError {
    /// Reading or writing tables failed.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The run directory lacks what the analysis needs.
    #[error("{dir}: {message}")]
    Run {
        /// The run directory.
        dir: PathBuf,
        /// What is missing or inconsistent.
        message: String,
    },
}

/// Cell centres of a run: frame steps and, per frame, every cell's centre.
#[derive(Clone, Debug, Default)]
pub struct CentreTrack {
    /// Global step of each frame.
    pub steps: Vec<i64>,
    /// Stage of each frame.
    pub stages: Vec<i32>,
    /// `centres[frame][cell]`, unwrapped.
    pub centres: Vec<Vec<(f64, f64)>>,
    /// `areas[frame][cell]`.
    pub areas: Vec<Vec<f64>>,
    /// `shapes[frame][cell]`: shape index.
    pub shapes: Vec<Vec<f64>>,
}

/// Reads the `cells` table of a run into a track over steps `from ..= to`.
///
/// # Errors
/// Missing or malformed table, or frames with differing cell counts.
pub fn read_centres(
    dir: &Path,
    from: Option<i64>,
    to: Option<i64>,
) -> Result<CentreTrack, AnalyzeError> {
    let fail = |message: String| AnalyzeError::Run {
        dir: dir.to_path_buf(),
        message,
    };
    type Row = (i64, i32, i32, f64, f64, f64, f64);
    let mut rows: Vec<Row> = Vec::new();
    for b in read_table(&dir.join("cells"))? {
        let s = column::<Int64Array>(&b, "step").map_err(fail)?;
        let g = column::<Int32Array>(&b, "stage").map_err(fail)?;
        let c = column::<Int32Array>(&b, "cell").map_err(fail)?;
        let x = column::<Float64Array>(&b, "x").map_err(fail)?;
        let y = column::<Float64Array>(&b, "y").map_err(fail)?;
        let area = column::<Float64Array>(&b, "area").map_err(fail)?;
        let shape = column::<Float64Array>(&b, "shape_index").map_err(fail)?;
        for r in 0..b.num_rows() {
            let step = s.value(r);
            if from.is_some_and(|f| step < f) || to.is_some_and(|t| step > t) {
                continue;
            }
            rows.push((
                step,
                g.value(r),
                c.value(r),
                x.value(r),
                y.value(r),
                area.value(r),
                shape.value(r),
            ));
        }
    }
    rows.sort_by_key(|r| (r.0, r.2));
    let mut track = CentreTrack::default();
    for r in rows {
        if track.steps.last() != Some(&r.0) {
            track.steps.push(r.0);
            track.stages.push(r.1);
            track.centres.push(Vec::new());
            track.areas.push(Vec::new());
            track.shapes.push(Vec::new());
        }
        if let (Some(c), Some(a), Some(s)) = (
            track.centres.last_mut(),
            track.areas.last_mut(),
            track.shapes.last_mut(),
        ) {
            c.push((r.3, r.4));
            a.push(r.5);
            s.push(r.6);
        }
    }
    if let Some(n) = track.centres.first().map(Vec::len)
        && let Some(k) = track.centres.iter().position(|f| f.len() != n)
    {
        return Err(fail(format!(
            "frame at step {} has {} cells, the first has {n}",
            track.steps[k],
            track.centres[k].len()
        )));
    }
    Ok(track)
}

/// Calls `each` with every frame of the run's `frames` table with `from <= step <= to`, in step
/// order, as (step, stage, time, beads), reading one part at a time.
///
/// # Errors
/// Unreadable parts, missing columns, or broken rings.
pub fn for_each_frame(
    dir: &Path,
    from: Option<i64>,
    to: Option<i64>,
    mut each: impl FnMut(i64, i32, f64, &crate::tissue::Beads),
) -> Result<usize, AnalyzeError> {
    let fail = |message: String| AnalyzeError::Run {
        dir: dir.to_path_buf(),
        message,
    };
    let parts = output::table_parts(&dir.join("frames"))?;
    let mut count = 0;
    let mut current: Option<(i64, i32, f64)> = None;
    let mut rows: Vec<(i32, i32, f64, f64)> = Vec::new();
    let mut flush =
        |key: (i64, i32, f64), rows: &mut Vec<(i32, i32, f64, f64)>| -> Result<(), AnalyzeError> {
            rows.sort_by_key(|r| (r.0, r.1));
            let mut b = crate::tissue::Beads {
                ring_start: vec![0],
                ..Default::default()
            };
            for (k, r) in rows.iter().enumerate() {
                if k > 0 && rows[k - 1].0 != r.0 {
                    b.ring_start.push(k as u32);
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
                )));
            }
            each(key.0, key.1, key.2, &b);
            count += 1;
            rows.clear();
            Ok(())
        };
    for part in parts {
        for b in output::read_part(&part)? {
            let s = column::<Int64Array>(&b, "step").map_err(fail)?;
            let g = column::<Int32Array>(&b, "stage").map_err(fail)?;
            let t = column::<Float64Array>(&b, "time").map_err(fail)?;
            let c = column::<Int32Array>(&b, "cell").map_err(fail)?;
            let k = column::<Int32Array>(&b, "bead").map_err(fail)?;
            let x = column::<Float64Array>(&b, "x")
                .map_err(|_| fail("frames must be float64 for analysis".into()))?;
            let y = column::<Float64Array>(&b, "y").map_err(fail)?;
            for r in 0..b.num_rows() {
                let step = s.value(r);
                if from.is_some_and(|f| step < f) || to.is_some_and(|t| step > t) {
                    continue;
                }
                if let Some(key) = current.filter(|cur| cur.0 != step) {
                    flush(key, &mut rows)?;
                }
                current = Some((step, g.value(r), t.value(r)));
                rows.push((c.value(r), k.value(r), x.value(r), y.value(r)));
            }
        }
    }
    if let Some(key) = current {
        flush(key, &mut rows)?;
    }
    Ok(count)
}

/// What `analyze` found, for the printed summary.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    /// Effective diffusivity.
    pub d_eff: Option<f64>,
    /// MSD exponent.
    pub beta: Option<f64>,
    /// `fluid` or `solid`.
    pub phase: Option<&'static str>,
    /// Lag of the alpha2 peak, in steps.
    pub dt_star: Option<i64>,
    /// Frames analysed and the reference step.
    pub frames: usize,
    /// Reference step t0.
    pub t0: Option<i64>,
    /// Time-mean over the analysed frames of the mean shape index.
    pub mean_shape_index: Option<f64>,
    /// Time-mean area fraction.
    pub area_fraction: Option<f64>,
    /// Time-mean coordination number.
    pub mean_z: Option<f64>,
    /// k of the k-gamma fit of the normalised cell areas.
    pub k_gamma: Option<f64>,
}

/// Runs the `msd` and `diffusivity` analyses on a run directory and writes
/// `analysis/msd/` and `analysis/diffusivity/`.
///
/// `from`: the reference step t0 (default: 1e5 steps into the last active stage when the run
/// has frames there, else its first frame); `to`: the last step used; `fluid_threshold`: D_eff
/// above which the tissue is called fluid (the paper: 0.001).
///
/// # Errors
/// Missing tables or manifest, too few frames, unequal frame spacing, or failed writes.
pub fn analyze(
    dir: &Path,
    from: Option<i64>,
    to: Option<i64>,
    fluid_threshold: f64,
) -> Result<Summary, AnalyzeError> {
    let fail = |message: String| AnalyzeError::Run {
        dir: dir.to_path_buf(),
        message,
    };
    let manifest: serde_json::Value = std::fs::read_to_string(dir.join("manifest.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| fail("no readable manifest.json".into()))?;
    let p = &manifest["params"];
    let num = |k: &str| {
        p[k].as_f64()
            .ok_or_else(|| fail(format!("manifest lacks params.{k}")))
    };
    let (dt, f_mot, drag, d_r) = (num("dt")?, num("f_mot")?, num("drag")?, num("d_r")?);
    let d0 = (f_mot / drag).powi(2) / (2.0 * d_r);
    let from = from.or_else(|| {
        let stages = manifest["stages"].as_array()?;
        let last_active = stages.iter().rev().find(|s| s["kind"] == "active")?;
        let first = last_active["first_step"].as_i64()? - 1;
        Some(first + 100_000)
    });
    let mut track = read_centres(dir, from, to)?;
    if track.steps.len() < 3 && from.is_some() {
        // Too short for the steady-state default: use everything.
        track = read_centres(dir, None, to)?;
    }
    if track.steps.len() < 3 {
        return Err(fail(format!(
            "{} frame(s) in range; the MSD needs at least 3",
            track.steps.len()
        )));
    }
    let spacing = track.steps[1] - track.steps[0];
    if let Some(w) = track.steps.windows(2).find(|w| w[1] - w[0] != spacing) {
        return Err(fail(format!(
            "frames are not equally spaced ({} to {} after a spacing of {spacing})",
            w[0], w[1]
        )));
    }
    let dt_frame = spacing as f64 * dt;
    let single = msd::from_reference(&track.centres, 0);
    let averaged = msd::time_averaged(&track.centres, 0);
    let mut tables = Tables::new(Some(dir.join("analysis")));
    let msd_schema = output::schema(vec![
        Field::new("lag_steps", DataType::Int64, false),
        Field::new("lag_time", DataType::Float64, false),
        Field::new("msd_t0", DataType::Float64, false),
        Field::new("alpha2_t0", DataType::Float64, false),
        Field::new("msd", DataType::Float64, false),
        Field::new("alpha2", DataType::Float64, false),
        Field::new("samples", DataType::Int64, false),
    ]);
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(
            averaged.iter().map(|s| s.lag as i64 * spacing),
        )),
        Arc::new(Float64Array::from_iter_values(
            averaged.iter().map(|s| s.lag as f64 * dt_frame),
        )),
        Arc::new(Float64Array::from_iter_values(single.iter().map(|s| s.msd))),
        Arc::new(Float64Array::from_iter_values(
            single.iter().map(|s| s.alpha2),
        )),
        Arc::new(Float64Array::from_iter_values(
            averaged.iter().map(|s| s.msd),
        )),
        Arc::new(Float64Array::from_iter_values(
            averaged.iter().map(|s| s.alpha2),
        )),
        Arc::new(Int64Array::from_iter_values(
            averaged.iter().map(|s| s.samples as i64),
        )),
    ];
    tables.append_columns("msd", msd_schema, cols)?;
    // Fit window: the paper's 5e6 - 1e7 steps when the lags reach that far, else the last half.
    let max_lag = averaged.last().map_or(0.0, |s| s.lag as f64 * dt_frame);
    let paper = (5e6 * dt, 1e7 * dt);
    let window = if max_lag >= paper.1 {
        paper
    } else {
        (0.5 * max_lag, max_lag)
    };
    let d_eff = msd::effective_diffusivity(&averaged, dt_frame, window, d0);
    let beta = msd::msd_exponent(&averaged, dt_frame, window);
    let phase = d_eff.map(|d| {
        if d > fluid_threshold {
            "fluid"
        } else {
            "solid"
        }
    });
    let dt_star = msd::alpha2_peak(&single).map(|k| k as i64 * spacing);
    let diff_schema = output::schema(vec![
        Field::new("t0_step", DataType::Int64, false),
        Field::new("window_from_time", DataType::Float64, false),
        Field::new("window_to_time", DataType::Float64, false),
        Field::new("d0", DataType::Float64, false),
        Field::new("d_eff", DataType::Float64, true),
        Field::new("beta", DataType::Float64, true),
        Field::new("phase", DataType::Utf8, true),
        Field::new("fluid_threshold", DataType::Float64, false),
        Field::new("dt_star_steps", DataType::Int64, true),
    ]);
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(vec![track.steps[0]])),
        Arc::new(Float64Array::from(vec![window.0])),
        Arc::new(Float64Array::from(vec![window.1])),
        Arc::new(Float64Array::from(vec![d0])),
        Arc::new(Float64Array::from(vec![d_eff])),
        Arc::new(Float64Array::from(vec![beta])),
        Arc::new(StringArray::from(vec![phase])),
        Arc::new(Float64Array::from(vec![fluid_threshold])),
        Arc::new(Int64Array::from(vec![dt_star])),
    ];
    tables.append_columns("diffusivity", diff_schema, cols)?;
    let d_a = msd::per_cell_diffusivity(&track.centres, dt_frame, window, d0);
    let cell_schema = output::schema(vec![
        Field::new("cell", DataType::Int32, false),
        Field::new("d_a", DataType::Float64, false),
    ]);
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int32Array::from_iter_values(0..d_a.len() as i32)),
        Arc::new(Float64Array::from(d_a)),
    ];
    tables.append_columns("cell_diffusivity", cell_schema, cols)?;
    // Shape index and area distributions over the window of frames.
    let shapes: Vec<f64> = track.shapes.iter().flatten().copied().collect();
    let normalised_areas: Vec<f64> = track
        .areas
        .iter()
        .flat_map(|f| {
            let mean = f.iter().sum::<f64>() / f.len() as f64;
            f.iter().map(move |a| a / mean)
        })
        .collect();
    let k_gamma = super::distributions::fit_k_gamma(&normalised_areas);
    let s_mean = shapes.iter().sum::<f64>() / shapes.len() as f64;
    let s_sigma =
        (shapes.iter().map(|v| (v - s_mean).powi(2)).sum::<f64>() / shapes.len() as f64).sqrt();
    let shape_schema = output::schema(vec![
        Field::new("frames", DataType::Int64, false),
        Field::new("mean_shape_index", DataType::Float64, false),
        Field::new("sigma_shape_index", DataType::Float64, false),
        Field::new("k_gamma", DataType::Float64, true),
    ]);
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(vec![track.steps.len() as i64])),
        Arc::new(Float64Array::from(vec![s_mean])),
        Arc::new(Float64Array::from(vec![s_sigma])),
        Arc::new(Float64Array::from(vec![k_gamma])),
    ];
    tables.append_columns("shape", shape_schema, cols)?;
    let (lo, hi, bins) = (3.4, 5.0, 80usize);
    let hist_schema = output::schema(vec![
        Field::new("quantity", DataType::Utf8, false),
        Field::new("low", DataType::Float64, false),
        Field::new("high", DataType::Float64, false),
        Field::new("density", DataType::Float64, false),
    ]);
    for (name, values, lo, hi) in [
        ("shape_index", &shapes, lo, hi),
        ("area_over_mean", &normalised_areas, 0.0, 3.0),
    ] {
        let d = super::distributions::density(values, lo, hi, bins);
        let w = (hi - lo) / bins as f64;
        let cols: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(vec![name; bins])),
            Arc::new(Float64Array::from_iter_values(
                (0..bins).map(|k| lo + k as f64 * w),
            )),
            Arc::new(Float64Array::from_iter_values(
                (0..bins).map(|k| lo + (k + 1) as f64 * w),
            )),
            Arc::new(Float64Array::from(d)),
        ];
        tables.append_columns("histograms", hist_schema.clone(), cols)?;
    }
    // Structure of every bead frame in range.
    let side = manifest["box_side"]
        .as_f64()
        .ok_or_else(|| fail("manifest lacks box_side".into()))?;
    let (l0, rc_adh, rc_rep) = (num("l0")?, num("rc_adh")?, num("rc_rep")?);
    let cells = track.centres[0].len();
    let mut rest = vec![l0; cells];
    for o in manifest["scene"]["overrides"]
        .as_array()
        .into_iter()
        .flatten()
    {
        if let (Some(first), Some(count), Some(v)) =
            (o["first"].as_u64(), o["count"].as_u64(), o["l0"].as_f64())
        {
            for r in rest.iter_mut().skip(first as usize).take(count as usize) {
                *r = v;
            }
        }
    }
    let mut rows: Vec<(i64, i32, f64, super::tissue::TissueRow)> = Vec::new();
    for_each_frame(dir, Some(track.steps[0]), to, |step, stage, time, beads| {
        if beads.cells() == rest.len() {
            rows.push((
                step,
                stage,
                time,
                super::tissue::tissue_row(beads, &rest, side, rc_adh, rc_rep),
            ));
        }
    })?;
    let tissue_schema = output::schema(vec![
        Field::new("step", DataType::Int64, false),
        Field::new("stage", DataType::Int32, false),
        Field::new("time", DataType::Float64, false),
        Field::new("area_fraction", DataType::Float64, false),
        Field::new("area_fraction_prime", DataType::Float64, false),
        Field::new("mean_shape_index", DataType::Float64, false),
        Field::new("sigma_shape_index", DataType::Float64, false),
        Field::new("mean_tension", DataType::Float64, false),
        Field::new("mean_z", DataType::Float64, false),
    ]);
    let col = |f: fn(&super::tissue::TissueRow) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| f(&r.3))))
    };
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(rows.iter().map(|r| r.0))),
        Arc::new(Int32Array::from_iter_values(rows.iter().map(|r| r.1))),
        Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.2))),
        col(|r| r.phi),
        col(|r| r.phi_prime),
        col(|r| r.mean_shape_index),
        col(|r| r.sigma_shape_index),
        col(|r| r.mean_tension),
        col(|r| r.mean_z),
    ];
    tables.append_columns("tissue", tissue_schema, cols)?;
    tables.flush_all()?;
    let mean = |f: fn(&super::tissue::TissueRow) -> f64| {
        (!rows.is_empty()).then(|| rows.iter().map(|r| f(&r.3)).sum::<f64>() / rows.len() as f64)
    };
    Ok(Summary {
        d_eff,
        beta,
        phase,
        dt_star,
        frames: track.steps.len(),
        t0: track.steps.first().copied(),
        mean_shape_index: mean(|r| r.mean_shape_index),
        area_fraction: mean(|r| r.phi),
        mean_z: mean(|r| r.mean_z),
        k_gamma,
    })
}
