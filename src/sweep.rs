//! Sweeps: one scene, many runs (`docs/scenes.md`, `sweep`).
//!
//! A scene's `sweep` declares a grid (Cartesian product) or an explicit list of points over any
//! scene paths, times a number of repeats. Every run is the scene with the point's values and the
//! repeat's seed applied as `--set` edits, written into a hive-style directory
//! `OUT/<name>=<value>/.../repeat=<r>/` (name: the last segment of the path) so that
//! `pl.scan_parquet("OUT/**/analysis/tissue/*.parquet", hive_partitioning=True)` reads a table of
//! the whole sweep with the parameters as columns. After the runs, `OUT/summary/` holds one row
//! per run with its parameters, status and summary observables.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float64Array, Int32Array, Int64Array, StringArray};
use arrow_schema::{DataType, Field};
use serde::{Deserialize, Serialize};

use crate::output::{self, OutputError, Tables};
use crate::scene::{LoadedScene, SceneError};

/// The `sweep` section of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Cartesian product of values over scene paths: `[("params.p_tilde", [0.1, 0.2])]`.
    #[serde(default)]
    pub grid: Vec<(String, Vec<f64>)>,
    /// Or an explicit list of points: `[[("params.k_adh", 0.01), ("params.d_r", 0.1)], ...]`.
    #[serde(default)]
    pub points: Vec<Vec<(String, f64)>>,
    /// Independent repeats of every point (seeds derived from the scene seed).
    #[serde(default = "one")]
    pub repeats: u32,
}

fn one() -> u32 {
    1
}

/// One run of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRun {
    /// Index in the sweep (for `--point`).
    pub index: usize,
    /// (column name, scene path, value) of every swept parameter.
    pub values: Vec<(String, String, f64)>,
    /// Repeat number.
    pub repeat: u32,
    /// The run's seed.
    pub seed: u64,
    /// Run directory relative to the sweep's output directory.
    pub dir: PathBuf,
}

impl SweepRun {
    /// The `--set` edits that make this run's scene.
    #[must_use]
    pub fn sets(&self) -> Vec<String> {
        let mut s: Vec<String> = self
            .values
            .iter()
            .map(|(_, path, v)| format!("{path}={}", fmt_value(*v)))
            .collect();
        s.push(format!("seed={}", self.seed));
        s
    }

    /// `name=value ... repeat=r`.
    #[must_use]
    pub fn label(&self) -> String {
        let mut parts: Vec<String> = self
            .values
            .iter()
            .map(|(n, _, v)| format!("{n}={}", fmt_value(*v)))
            .collect();
        parts.push(format!("repeat={}", self.repeat));
        parts.join(" ")
    }
}

/// A value as written in directory names and `--set`: shortest round-trip form.
#[must_use]
pub fn fmt_value(v: f64) -> String {
    format!("{v}")
}

/// The seed of repeat `r` of a sweep with scene seed `seed` (SplitMix64 of both): the same at
/// every point, so a curve across the grid compares like with like, and independent across
/// repeats.
#[must_use]
pub fn repeat_seed(seed: u64, r: u32) -> u64 {
    let mut z = seed ^ (u64::from(r) + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Column name of a scene path: its last field name (`params.p_tilde` -> `p_tilde`,
/// `stages[1].steps` -> `steps`).
fn column_name(path: &str) -> String {
    let last = path.rsplit('.').next().unwrap_or(path);
    last.split('[').next().unwrap_or(last).to_string()
}

/// Every run of the sweep, point-major, repeats innermost.
///
/// # Errors
/// Both `grid` and `points`, neither, an empty value list, zero repeats, or two paths with the
/// same column name.
pub fn runs(spec: &SweepSpec, seed: u64) -> Result<Vec<SweepRun>, String> {
    if spec.repeats == 0 {
        return Err("sweep.repeats must be at least 1".into());
    }
    let points: Vec<Vec<(String, f64)>> = match (spec.grid.is_empty(), spec.points.is_empty()) {
        (false, false) => return Err("give sweep.grid or sweep.points, not both".into()),
        (true, true) => return Err("a sweep needs sweep.grid or sweep.points".into()),
        (false, true) => {
            let mut pts: Vec<Vec<(String, f64)>> = vec![Vec::new()];
            for (path, values) in &spec.grid {
                if values.is_empty() {
                    return Err(format!("sweep.grid: no values for `{path}`"));
                }
                pts = pts
                    .into_iter()
                    .flat_map(|p| {
                        values.iter().map(move |v| {
                            let mut q = p.clone();
                            q.push((path.clone(), *v));
                            q
                        })
                    })
                    .collect();
            }
            pts
        }
        (true, false) => spec.points.clone(),
    };
    let mut out = Vec::new();
    for (k, point) in points.iter().enumerate() {
        let mut names: Vec<String> = point.iter().map(|(p, _)| column_name(p)).collect();
        names.sort();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!(
                "sweep point {k}: two paths end in `{}`; directory names would clash",
                w[0]
            ));
        }
        if let Some((p, v)) = point.iter().find(|(_, v)| !v.is_finite()) {
            return Err(format!("sweep point {k}: `{p}` = {v} is not finite"));
        }
        for r in 0..spec.repeats {
            let values: Vec<(String, String, f64)> = point
                .iter()
                .map(|(p, v)| (column_name(p), p.clone(), *v))
                .collect();
            let mut dir = PathBuf::new();
            for (n, _, v) in &values {
                dir.push(format!("{n}={}", fmt_value(*v)));
            }
            dir.push(format!("repeat={r}"));
            out.push(SweepRun {
                index: out.len(),
                values,
                repeat: r,
                seed: repeat_seed(seed, r),
                dir,
            });
        }
    }
    Ok(out)
}

/// The scene of one run: the sweep scene's text with `extra` edits (the command line's `--set`)
/// and the run's own.
///
/// # Errors
/// The edited scene is invalid (the message names the point).
pub fn run_scene(
    base: &LoadedScene,
    extra: &[String],
    run: &SweepRun,
) -> Result<LoadedScene, SceneError> {
    let mut sets = extra.to_vec();
    sets.extend(run.sets());
    LoadedScene::from_text(base.file.clone(), &base.text, &sets)
}

/// Status of a run directory: `completed`, `failed`, `interrupted`, `running` (or killed), or
/// `missing`.
#[must_use]
pub fn status(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("manifest.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|m| m["status"].as_str().map(str::to_string))
        .unwrap_or_else(|| "missing".into())
}

/// Mean over rows of a float64 column of a table (nulls skipped); `None` without values.
fn mean_of(table: &Path, column: &str) -> Option<f64> {
    let batches = output::read_table(table).ok()?;
    let (mut sum, mut n) = (0.0, 0usize);
    for b in &batches {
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

/// Observables of the summary: (column, table, column in the table), each the mean over the
/// table's rows (the analysis window's frames).
pub const SUMMARY_OBSERVABLES: [(&str, &str, &str); 10] = [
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
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|source| OutputError::Io {
            path: dir.clone(),
            source,
        })?;
    }
    let mut fields = vec![Field::new("run", DataType::Int64, false)];
    let names: Vec<String> = runs
        .first()
        .map(|r| r.values.iter().map(|v| v.0.clone()).collect())
        .unwrap_or_default();
    for n in &names {
        fields.push(Field::new(n, DataType::Float64, true));
    }
    fields.push(Field::new("repeat", DataType::Int32, false));
    fields.push(Field::new("seed", DataType::Utf8, false));
    fields.push(Field::new("status", DataType::Utf8, false));
    fields.push(Field::new("dir", DataType::Utf8, false));
    for (c, _, _) in SUMMARY_OBSERVABLES {
        fields.push(Field::new(c, DataType::Float64, true));
    }
    let mut cols: Vec<ArrayRef> = vec![Arc::new(Int64Array::from_iter_values(
        runs.iter().map(|r| r.index as i64),
    ))];
    for (k, n) in names.iter().enumerate() {
        cols.push(Arc::new(
            runs.iter()
                .map(|r| r.values.get(k).filter(|v| &v.0 == n).map(|v| v.2))
                .collect::<Float64Array>(),
        ));
    }
    cols.push(Arc::new(Int32Array::from_iter_values(
        runs.iter().map(|r| r.repeat as i32),
    )));
    cols.push(Arc::new(StringArray::from_iter_values(
        runs.iter().map(|r| r.seed.to_string()),
    )));
    cols.push(Arc::new(StringArray::from_iter_values(
        runs.iter().map(|r| status(&out.join(&r.dir))),
    )));
    cols.push(Arc::new(StringArray::from_iter_values(
        runs.iter().map(|r| r.dir.to_string_lossy().into_owned()),
    )));
    for (_, table, column) in SUMMARY_OBSERVABLES {
        cols.push(Arc::new(
            runs.iter()
                .map(|r| mean_of(&out.join(&r.dir).join("analysis").join(table), column))
                .collect::<Float64Array>(),
        ));
    }
    let mut tables = Tables::new(Some(out.to_path_buf()));
    tables.append_columns("summary", output::schema(fields), cols)?;
    tables.flush_all()?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_is_the_cartesian_product_times_the_repeats() {
        let spec = SweepSpec {
            grid: vec![
                ("params.p_tilde".into(), vec![0.1, 0.25]),
                ("params.k_adh".into(), vec![0.0, 1.0, 30.0]),
            ],
            points: vec![],
            repeats: 2,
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
    fn bad_sweeps_are_refused_with_a_reason() {
        let mut spec = SweepSpec {
            grid: vec![],
            points: vec![],
            repeats: 1,
        };
        assert!(runs(&spec, 1).unwrap_err().contains("needs"));
        spec.points = vec![vec![
            ("params.k_adh".into(), 1.0),
            ("other.k_adh".into(), 2.0),
        ]];
        assert!(runs(&spec, 1).unwrap_err().contains("clash"));
        spec.points = vec![vec![("params.k_adh".into(), 1.0)]];
        spec.repeats = 0;
        assert!(runs(&spec, 1).unwrap_err().contains("repeats"));
        spec.repeats = 1;
        spec.grid = vec![("params.d_r".into(), vec![])];
        assert!(runs(&spec, 1).unwrap_err().contains("not both"));
    }
}
