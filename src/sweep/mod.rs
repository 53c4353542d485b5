//! Sweeps: one scene, many runs (`docs/scenes.md`, `sweep`).
//!
//! A scene's `sweep` declares a grid (Cartesian product) or an explicit list of points over any
//! scene paths, times a number of repeats. Every run is the scene with the point's values and the
//! repeat's seed applied as `--set` edits, written into a hive-style directory
//! `OUT/<name>=<value>/.../repeat=<r>/` (name: the last segment of the path) so that
//! `pl.scan_parquet("OUT/**/analysis/tissue/*.parquet", hive_partitioning=True)` reads a table of
//! the whole sweep with the parameters as columns. After the runs, `OUT/summary/` holds one row
//! per run with its parameters, status and summary observables.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::{Array, Float64Array, Int64Array, RecordBatch, StringArray};

use crate::analysis::msd as fit;
use crate::analysis::pipeline::{PhaseRule, phase_of};
use crate::manifest::RunStatus;
use crate::output::{self, Columns, OutputError, Tables};
use crate::scene::{LoadedScene, SceneError};

pub use crate::sweep_plan as plan;
pub mod import;
pub mod runner;
pub mod search;

pub use crate::sweep_plan::*;

/// The scene of one run: the sweep scene's text with `extra` edits (the command line's `--set`)
/// and the run's own, refused as a single scene is when its parameters make the step unstable.
///
/// # Errors
/// The edited scene is invalid or unstable (the caller names the point).
pub fn run_scene(
    base: &LoadedScene,
    extra: &[String],
    run: &SweepRun,
) -> Result<LoadedScene, SceneError> {
    let mut sets = extra.to_vec();
    sets.extend(run.sets());
    let scene = LoadedScene::from_text(base.file.clone(), &base.text, &sets)?;
    scene.refuse_unstable()?;
    Ok(scene)
}

/// The swept parameters' paths, in the order of every run's values.
fn swept_names(runs: &[SweepRun]) -> Vec<String> {
    runs.first()
        .map(|r| r.values.iter().map(|v| v.0.clone()).collect())
        .unwrap_or_default()
}

/// Mean over the rows of a float64 or int64 column (nulls skipped); `None` without values.
fn mean_in(batches: &[RecordBatch], column: &str) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for b in batches {
        let c = b.column_by_name(column)?;
        if let Some(a) = c.as_any().downcast_ref::<Float64Array>() {
            for i in 0..a.len() {
                if a.is_valid(i) {
                    sum += a.value(i);
                    n += 1;
                }
            }
        } else if let Some(a) = c.as_any().downcast_ref::<Int64Array>() {
            for i in 0..a.len() {
                sum += a.value(i) as f64;
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// The analysis tables `names` of a run, each read once; unreadable ones are left out.
fn analysis_tables<'a>(
    run: &Path,
    names: impl IntoIterator<Item = &'a str>,
) -> BTreeMap<&'a str, Vec<RecordBatch>> {
    let mut tables = BTreeMap::new();
    for name in names {
        if !tables.contains_key(name)
            && let Ok(b) = output::read_table(&run.join("analysis").join(name))
        {
            tables.insert(name, b);
        }
    }
    tables
}

/// Observables of the summary: (column, table, column in the table), each the mean over the
/// table's rows (the analysis window's frames).
pub const SUMMARY_OBSERVABLES: [(&str, &str, &str); 12] = [
    ("area_fraction", "tissue", "area_fraction"),
    ("mean_shape_index", "tissue", "mean_shape_index"),
    ("mean_z", "tissue", "mean_z"),
    (
        "mean_voronoi_shape_index",
        "tissue",
        "mean_voronoi_shape_index",
    ),
    ("bulk_cells", "tissue", "bulk_cells"),
    ("bulk_area_fraction", "tissue", "bulk_area_fraction"),
    ("bulk_mean_shape_index", "tissue", "bulk_mean_shape_index"),
    ("bulk_mean_z", "tissue", "bulk_mean_z"),
    ("d_eff", "diffusivity", "d_eff"),
    ("d_eff_slope", "diffusivity", "d_eff_slope"),
    ("d_eff_paper", "diffusivity", "d_eff_paper"),
    ("beta", "diffusivity", "beta"),
];

/// Writes `OUT/summary/` (replaced): one row per run with its index, parameters, repeat, seed,
/// status, steps done and the [`SUMMARY_OBSERVABLES`] read from its `analysis/` tables (null
/// when absent).
///
/// # Errors
/// A failed write.
pub fn write_summary(out: &Path, runs: &[SweepRun]) -> Result<PathBuf, OutputError> {
    let dir = out.join("summary");
    output::remove_dir(&dir)?;
    let names = swept_names(runs);
    let mut cols = Columns::new().i64("run", runs.iter().map(|r| r.index as i64));
    for (k, n) in names.iter().enumerate() {
        let v = runs
            .iter()
            .map(|r| r.values.get(k).filter(|v| &v.0 == n).map(|v| v.2));
        cols = cols.opt_f64(n, v);
    }
    cols = cols
        .i32("repeat", runs.iter().map(|r| r.repeat as i32))
        .str("seed", runs.iter().map(|r| r.seed.to_string()))
        .str(
            "status",
            runs.iter()
                .map(|r| RunStatus::of(&out.join(&r.dir)).as_str()),
        )
        .str("dir", runs.iter().map(|r| r.dir.to_string_lossy()));
    let analysed: Vec<_> = runs
        .iter()
        .map(|r| analysis_tables(&out.join(&r.dir), SUMMARY_OBSERVABLES.iter().map(|o| o.1)))
        .collect();
    for (c, table, column) in SUMMARY_OBSERVABLES {
        let v = analysed
            .iter()
            .map(|t| t.get(table).and_then(|b| mean_in(b, column)));
        cols = cols.opt_f64(c, v);
    }
    let mut tables = Tables::new(Some(out.to_path_buf()));
    tables.write("summary", cols)?;
    tables.finish()?;
    write_points(out, runs)?;
    Ok(dir)
}

/// One repeat's MSD curves, as its `analysis/msd` table has them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Curve {
    /// Lag times.
    pub lag_time: Vec<f64>,
    /// MSD averaged over time origins from t0.
    pub msd: Vec<f64>,
    /// MSD from the single origin t0, as the paper (empty where the table lacks it).
    pub msd_t0: Vec<f64>,
}

/// Ensemble statistics of one sweep point over its repeats (the paper averages the MSD over
/// cells and independent runs).
#[derive(Clone, Debug, PartialEq)]
pub struct Ensemble {
    /// Lag times of the ensemble MSD (those every repeat has).
    pub lag_time: Vec<f64>,
    /// The MSD averaged over the repeats' time-averaged MSDs.
    pub msd: Vec<f64>,
    /// Its standard error over repeats (null with one repeat).
    pub msd_se: Vec<Option<f64>>,
    /// The MSD from t0 averaged over the repeats (empty unless every repeat has it).
    pub msd_t0: Vec<f64>,
    /// Its standard error over repeats.
    pub msd_t0_se: Vec<Option<f64>>,
    /// D_eff (the ratio, `docs/model.md` 6.1) of the ensemble MSD over the fit window.
    pub d_eff: Option<f64>,
    /// The slope estimate of the ensemble MSD.
    pub d_eff_slope: Option<f64>,
    /// The paper's estimator on the ensemble MSD from t0 (`None` for runs too short for it).
    pub d_eff_paper: Option<f64>,
    /// The MSD exponent of the ensemble MSD.
    pub beta: Option<f64>,
}

/// Mean and standard error (sample standard deviation / sqrt(n)) of `v`; the error is `None`
/// below two values.
#[must_use]
pub fn mean_se(v: &[f64]) -> (Option<f64>, Option<f64>) {
    let n = v.len();
    if n == 0 {
        return (None, None);
    }
    let m = v.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (Some(m), None);
    }
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64;
    (Some(m), Some((var / n as f64).sqrt()))
}

/// Mean and standard error over the curves at each of the first `lags` lags.
fn mean_curve<'a>(
    curves: impl Iterator<Item = &'a [f64]> + Clone,
    lags: usize,
) -> (Vec<f64>, Vec<Option<f64>>) {
    (0..lags)
        .map(|k| {
            let v: Vec<f64> = curves.clone().map(|c| c[k]).collect();
            let (m, se) = mean_se(&v);
            (m.unwrap_or(f64::NAN), se)
        })
        .unzip()
}

/// The ensemble of `repeats`, with the fit `window` (times) and `d0` of the analysis.
#[must_use]
pub fn ensemble(repeats: &[Curve], window: (f64, f64), d0: f64) -> Ensemble {
    let lags = repeats
        .iter()
        .map(|r| r.lag_time.len().min(r.msd.len()))
        .min()
        .unwrap_or(0);
    let lag_time: Vec<f64> = repeats
        .first()
        .map_or_else(Vec::new, |r| r.lag_time[..lags].to_vec());
    let (msd, msd_se) = mean_curve(repeats.iter().map(|r| r.msd.as_slice()), lags);
    let (msd_t0, msd_t0_se) = if repeats.iter().all(|r| r.msd_t0.len() >= lags) {
        mean_curve(repeats.iter().map(|r| r.msd_t0.as_slice()), lags)
    } else {
        (Vec::new(), Vec::new())
    };
    // The lags as frames of the first spacing, for the fits of `analysis::msd`.
    let dt_frame = lag_time.first().copied().unwrap_or(1.0);
    let stats = |m: &[f64]| -> Vec<fit::LagStats> {
        lag_time
            .iter()
            .zip(m)
            .map(|(t, m)| fit::LagStats {
                lag: (t / dt_frame).round() as usize,
                msd: *m,
                alpha2: 0.0,
                samples: 0,
            })
            .collect()
    };
    let averaged = stats(&msd);
    Ensemble {
        d_eff: fit::effective_diffusivity(&averaged, dt_frame, window, d0),
        d_eff_slope: fit::effective_diffusivity_slope(&averaged, dt_frame, window, d0),
        d_eff_paper: fit::paper_diffusivity(&stats(&msd_t0), dt_frame, d0),
        beta: fit::msd_exponent(&averaged, dt_frame, window),
        lag_time,
        msd,
        msd_se,
        msd_t0,
        msd_t0_se,
    }
}

/// Float64 values of a column over a table's batches (nulls as NaN).
fn floats(batches: &[arrow_array::RecordBatch], column: &str) -> Option<Vec<f64>> {
    let mut v = Vec::new();
    for b in batches {
        let a = b
            .column_by_name(column)?
            .as_any()
            .downcast_ref::<Float64Array>()?;
        v.extend((0..a.len()).map(|i| if a.is_valid(i) { a.value(i) } else { f64::NAN }));
    }
    Some(v)
}

/// First string value of a column.
fn first_string(batches: &[arrow_array::RecordBatch], column: &str) -> Option<String> {
    let b = batches.iter().find(|b| b.num_rows() > 0)?;
    let a = b
        .column_by_name(column)?
        .as_any()
        .downcast_ref::<StringArray>()?;
    a.is_valid(0).then(|| a.value(0).to_string())
}

/// Writes `OUT/points/` (one row per sweep point: the ensemble D_eff by the ratio and the slope
/// from the repeats' averaged MSD, the paper's estimator from their averaged MSD from t0, beta,
/// their standard errors over repeats, the phase by the analysis's rule with the estimator that
/// decided it, and means with standard errors of the summary observables) and
/// `OUT/points_msd/` (both ensemble MSDs per point and lag). Only completed runs with an
/// `analysis/diffusivity` table count.
///
/// # Errors
/// A failed write.
#[allow(clippy::too_many_lines)]
pub fn write_points(out: &Path, runs: &[SweepRun]) -> Result<(), OutputError> {
    for t in ["points", "points_msd"] {
        output::remove_dir(&out.join(t))?;
    }
    let names = swept_names(runs);
    let mut groups: Vec<Vec<&SweepRun>> = Vec::new();
    for r in runs {
        match groups.last_mut() {
            Some(g) if g[0].values == r.values => g.push(r),
            _ => groups.push(vec![r]),
        }
    }
    let observables = [
        "area_fraction",
        "mean_shape_index",
        "mean_voronoi_shape_index",
        "mean_z",
    ];
    // Per point: the swept values, and the statistics in the order of the columns below.
    let mut params: Vec<Vec<Option<f64>>> = Vec::new();
    let mut point_stats: Vec<Vec<Option<f64>>> = Vec::new();
    let mut phases: Vec<Option<String>> = Vec::new();
    let mut rules: Vec<Option<String>> = Vec::new();
    let mut estimators: Vec<Option<String>> = Vec::new();
    let mut used: Vec<i32> = Vec::new();
    let (mut m_point, mut m_lag, mut m_msd, mut m_se) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut m_t0, mut m_t0_se) = (Vec::new(), Vec::new());
    for (p, g) in groups.iter().enumerate() {
        let mut curves = Vec::new();
        let (mut d_eff, mut d_slope, mut d_paper, mut beta) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut obs: Vec<Vec<f64>> = vec![Vec::new(); observables.len()];
        let mut setup = None;
        for r in g {
            let dir = out.join(&r.dir);
            if RunStatus::of(&dir) != RunStatus::Completed {
                continue;
            }
            let tables = analysis_tables(&dir, ["msd", "diffusivity", "tissue"]);
            let (Some(msd), Some(diff)) = (tables.get("msd"), tables.get("diffusivity")) else {
                continue;
            };
            let (Some(lag_time), Some(m)) = (floats(msd, "lag_time"), floats(msd, "msd")) else {
                continue;
            };
            let curve = Curve {
                lag_time,
                msd: m,
                msd_t0: floats(msd, "msd_t0").unwrap_or_default(),
            };
            let one = |c: &str| floats(diff, c).and_then(|v| v.first().copied());
            if setup.is_none() {
                setup = Some((
                    one("window_from_time").unwrap_or(f64::NAN),
                    one("window_to_time").unwrap_or(f64::NAN),
                    one("d0").unwrap_or(f64::NAN),
                    one("fluid_threshold").unwrap_or(0.001),
                    first_string(diff, "phase_rule").unwrap_or_else(|| "ratio".into()),
                ));
            }
            d_eff.extend(one("d_eff").filter(|v| v.is_finite()));
            d_slope.extend(one("d_eff_slope").filter(|v| v.is_finite()));
            d_paper.extend(one("d_eff_paper").filter(|v| v.is_finite()));
            beta.extend(one("beta").filter(|v| v.is_finite()));
            for (k, o) in observables.iter().enumerate() {
                obs[k].extend(tables.get("tissue").and_then(|b| mean_in(b, o)));
            }
            curves.push(curve);
        }
        used.push(curves.len() as i32);
        params.push(r_values(g[0], &names));
        let mut row: Vec<Option<f64>> = Vec::new();
        match setup {
            Some((w0, w1, d0, threshold, rule)) => {
                let e = ensemble(&curves, (w0, w1), d0);
                let (by, estimator) =
                    PhaseRule::from_name(&rule).pick(e.d_eff_paper, e.d_eff, e.d_eff_slope);
                phases.push(by.map(|d| phase_of(d, threshold).to_string()));
                rules.push(Some(rule));
                estimators.push(Some(estimator.to_string()));
                row.extend([
                    e.d_eff,
                    mean_se(&d_eff).1,
                    e.d_eff_slope,
                    mean_se(&d_slope).1,
                    e.d_eff_paper,
                    // Only where every repeat has its own paper estimate.
                    (d_paper.len() == curves.len())
                        .then(|| mean_se(&d_paper).1)
                        .flatten(),
                    e.beta,
                    mean_se(&beta).1,
                ]);
                for k in 0..e.lag_time.len() {
                    m_point.push(p as i64);
                    m_lag.push(e.lag_time[k]);
                    m_msd.push(e.msd[k]);
                    m_se.push(e.msd_se[k]);
                    m_t0.push(e.msd_t0.get(k).copied());
                    m_t0_se.push(e.msd_t0_se.get(k).copied().flatten());
                }
            }
            None => {
                phases.push(None);
                rules.push(None);
                estimators.push(None);
                row.extend([None; 8]);
            }
        }
        for o in &obs {
            let (m, se) = mean_se(o);
            row.extend([m, se]);
        }
        point_stats.push(row);
    }
    let stats = [
        "d_eff",
        "d_eff_se",
        "d_eff_slope",
        "d_eff_slope_se",
        "d_eff_paper",
        "d_eff_paper_se",
        "beta",
        "beta_se",
    ];
    let mut cols = Columns::new().i64("point", 0..groups.len() as i64);
    for (k, n) in names.iter().enumerate() {
        cols = cols.opt_f64(n, params.iter().map(|r| r[k]));
    }
    cols = cols.i32("repeats", used);
    let stat_names = stats.iter().map(|s| (*s).to_string());
    let obs_names = observables
        .iter()
        .flat_map(|o| [o.to_string(), format!("{o}_se")]);
    for (k, n) in stat_names.chain(obs_names).enumerate() {
        cols = cols.opt_f64(&n, point_stats.iter().map(|r| r[k]));
    }
    cols = cols
        .opt_str("phase", phases)
        .opt_str("phase_rule", rules)
        .opt_str("phase_estimator", estimators)
        .str("dir", groups.iter().map(|g| g[0].dir.to_string_lossy()));
    let mut tables = Tables::new(Some(out.to_path_buf()));
    tables.write("points", cols)?;
    let mut cols = Columns::new().i64("point", m_point.iter().copied());
    for (k, n) in names.iter().enumerate() {
        cols = cols.opt_f64(n, m_point.iter().map(|&p| params[p as usize][k]));
    }
    cols = cols
        .f64("lag_time", m_lag)
        .f64("msd", m_msd)
        .opt_f64("msd_se", m_se)
        .opt_f64("msd_t0", m_t0)
        .opt_f64("msd_t0_se", m_t0_se);
    tables.write("points_msd", cols)?;
    tables.finish()
}

/// A run's swept values in the order of `names`.
fn r_values(r: &SweepRun, names: &[String]) -> Vec<Option<f64>> {
    names
        .iter()
        .map(|n| r.values.iter().find(|v| &v.0 == n).map(|v| v.2))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known answers: the standard error of 1, 2, 3, 4 is sqrt(5/3 / 4); one value has none.
    #[test]
    fn mean_and_standard_error() {
        let (m, se) = mean_se(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m, Some(2.5));
        assert!((se.unwrap() - (5.0f64 / 3.0 / 4.0).sqrt()).abs() < 1e-15);
        assert_eq!(mean_se(&[7.0]), (Some(7.0), None));
        assert_eq!(mean_se(&[]), (None, None));
    }

    /// Two diffusive repeats, MSD = 4 D0 a t with a = 0.5 and 1.5: the ensemble MSD is their mean,
    /// so D_eff (ratio and slope) is 1.0, beta 1, and the MSD's error is |a1 - a2| / 2 of it.
    #[test]
    fn the_ensemble_averages_the_msd_before_fitting() {
        let d0 = 0.64;
        let t: Vec<f64> = (1..=100).map(|k| 5.0 * k as f64).collect();
        let run = |a: f64| Curve {
            lag_time: t.clone(),
            msd: t.iter().map(|x| 4.0 * d0 * a * x).collect(),
            msd_t0: Vec::new(),
        };
        let e = ensemble(&[run(0.5), run(1.5)], (250.0, 500.0), d0);
        assert!((e.d_eff.unwrap() - 1.0).abs() < 1e-12, "{:?}", e.d_eff);
        assert!((e.d_eff_slope.unwrap() - 1.0).abs() < 1e-12);
        assert!((e.beta.unwrap() - 1.0).abs() < 1e-12);
        let k = 9;
        assert!((e.msd[k] - 4.0 * d0 * t[k]).abs() < 1e-12);
        assert!((e.msd_se[k].unwrap() - 0.5 * 4.0 * d0 * t[k]).abs() < 1e-9);
        // Repeats of unequal length: the lags they share.
        assert!(e.msd_t0.is_empty() && e.d_eff_paper.is_none());
        let mut short = run(1.0);
        short.lag_time.truncate(60);
        short.msd.truncate(60);
        assert_eq!(
            ensemble(&[run(1.0), short], (100.0, 300.0), d0)
                .lag_time
                .len(),
            60
        );
    }

    /// Repeats as long as the paper's (lags to 9900 time units): the paper's estimator is the
    /// slope of the mean one-origin MSD over lags 5000-9900, here caged (flat) before 5000 and
    /// diffusive after with D_eff 0.002 and 0.004, so 0.003; shorter repeats get none.
    #[test]
    fn the_ensemble_gives_the_paper_estimator_on_the_mean_msd_from_t0() {
        let d0 = 0.64;
        let t: Vec<f64> = (1..=1980).map(|k| 5.0 * k as f64).collect();
        let run = |d: f64| Curve {
            lag_time: t.clone(),
            msd: t.iter().map(|x| 4.0 * d0 * 0.5 * x).collect(),
            msd_t0: t
                .iter()
                .map(|x| 3.0 + 4.0 * d0 * d * (x - 5000.0).max(0.0))
                .collect(),
        };
        let e = ensemble(&[run(0.002), run(0.004)], (4950.0, 9900.0), d0);
        assert!(
            (e.d_eff_paper.unwrap() - 0.003).abs() < 1e-12,
            "{:?}",
            e.d_eff_paper
        );
        assert!((e.d_eff.unwrap() - 0.5).abs() < 1e-12);
        let k = 1500;
        assert!((e.msd_t0_se[k].unwrap() - 4.0 * d0 * 0.001 * (t[k] - 5000.0)).abs() < 1e-9);
        let mut short = run(0.002);
        short.lag_time.truncate(1900);
        assert!(
            ensemble(&[short], (4750.0, 9500.0), d0)
                .d_eff_paper
                .is_none()
        );
    }

    #[test]
    fn a_grid_is_the_cartesian_product_times_the_repeats() {
        let spec = SweepSpec {
            grid: vec![
                ("params.p_tilde".into(), vec![0.1, 0.25]),
                ("params.k_adh".into(), vec![0.0, 1.0, 30.0]),
            ],
            points: vec![],
            repeats: 2,
            seeds: SeedPolicy::Common,
        };
        let r = runs(&spec, 7).unwrap();
        assert_eq!(r.len(), 12);
        assert_eq!(r[0].dir, PathBuf::from("p_tilde=0.1/k_adh=0/repeat=0"));
        assert_eq!(r[11].dir, PathBuf::from("p_tilde=0.25/k_adh=30/repeat=1"));
        assert_eq!(
            r[3].sets(),
            vec![
                "params.p_tilde=0.1",
                "params.k_adh=1",
                &format!("seed={}", r[3].seed)
            ]
        );
        // Repeat r has the same seed at every point, different seeds across repeats.
        assert!(
            r.iter()
                .filter(|x| x.repeat == 0)
                .all(|x| x.seed == r[0].seed)
        );
        assert_ne!(r[0].seed, r[1].seed);
        assert!(r.iter().enumerate().all(|(k, x)| x.index == k));
    }

    #[test]
    fn independent_seeds_differ_everywhere_and_survive_a_new_point() {
        let mut spec = SweepSpec {
            grid: vec![("params.k_adh_tilde".into(), vec![0.025, 0.042, 0.083])],
            points: vec![],
            repeats: 4,
            seeds: SeedPolicy::default(),
        };
        let r = runs(&spec, 2).unwrap();
        let mut seeds: Vec<u64> = r.iter().map(|x| x.seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), r.len(), "a seed used twice");
        // A point inserted in the grid moves indices but not the other runs' seeds.
        spec.grid[0].1.insert(2, 0.063);
        let wider = runs(&spec, 2).unwrap();
        for old in &r {
            let new = wider.iter().find(|w| w.dir == old.dir).unwrap();
            assert_eq!(new.seed, old.seed, "{}", old.label());
        }
        assert_eq!(
            wider[8].seed,
            point_seed(2, &[0.063], 0),
            "the stated derivation"
        );
    }

    #[test]
    fn bad_sweeps_are_refused_with_a_reason() {
        let mut spec = SweepSpec {
            grid: vec![],
            points: vec![],
            repeats: 1,
            seeds: SeedPolicy::default(),
        };
        assert!(runs(&spec, 1).unwrap_err().to_string().contains("needs"));
        spec.points = vec![vec![
            ("params.k_adh".into(), 1.0),
            ("other.k_adh".into(), 2.0),
        ]];
        assert!(runs(&spec, 1).unwrap_err().to_string().contains("clash"));
        spec.points = vec![vec![("params.k_adh".into(), 1.0)]];
        spec.repeats = 0;
        assert!(runs(&spec, 1).unwrap_err().to_string().contains("repeats"));
        spec.repeats = 1;
        spec.grid = vec![("params.d_r".into(), vec![])];
        assert!(runs(&spec, 1).unwrap_err().to_string().contains("not both"));
    }
}
