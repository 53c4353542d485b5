//! A sweep's plan: the `sweep` section of a scene and the runs it expands to (each run's point,
//! repeat, seed, directory and `--set` edits).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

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
    /// How runs' seeds are derived from the scene seed (default: independent at every point).
    #[serde(default)]
    pub seeds: SeedPolicy,
}

/// How a sweep's runs get their seeds from the scene seed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SeedPolicy {
    /// Every run its own seed, from the scene seed, the point's values and the repeat
    /// ([`point_seed`]): the runs at different points are independent, so per-point errors are.
    #[default]
    Independent,
    /// Repeat r has the same seed at every point ([`repeat_seed`]): common random numbers, which
    /// make a curve across the grid smoother than its per-point errors say.
    Common,
}

impl SeedPolicy {
    /// `independent` or `common`, as written in tables.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Independent => "independent",
            Self::Common => "common",
        }
    }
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

/// The seed of repeat `r` of a sweep with scene seed `seed` under [`SeedPolicy::Common`]
/// (SplitMix64 of both): the same at every point, independent across repeats.
#[must_use]
pub fn repeat_seed(seed: u64, r: u32) -> u64 {
    let mut z = seed ^ (u64::from(r) + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// SplitMix64's finaliser of `z` plus its increment: a bijection that scatters nearby inputs.
#[must_use]
pub fn splitmix(z: u64) -> u64 {
    let mut z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of repeat `r` at the sweep point `values` (in the sweep's path order) of a scene
/// with seed `seed`: SplitMix64 chained over the seed, a domain tag, each value's bits and the
/// repeat. It depends on the point's values, not its index, so adding a point to a grid leaves
/// every other run's seed (and any completed run) as it was.
#[must_use]
pub fn point_seed(seed: u64, values: &[f64], r: u32) -> u64 {
    // "tissue-ecs sweep point", so these never coincide with `repeat_seed`'s stream by design.
    let mut z = splitmix(seed ^ 0x7377_6565_7020_7074);
    for v in values {
        z = splitmix(z ^ v.to_bits());
    }
    splitmix(z ^ u64::from(r))
}

/// Column name of a scene path: its last field name (`params.p_tilde` -> `p_tilde`,
/// `stages[1].steps` -> `steps`).
#[must_use]
pub fn column_name(path: &str) -> String {
    let last = path.rsplit('.').next().unwrap_or(path);
    last.split('[').next().unwrap_or(last).to_string()
}

/// Why a sweep section expands to no runs.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// `repeats: 0`.
    #[error("sweep.repeats must be at least 1")]
    NoRepeats,
    /// Both `grid` and `points`.
    #[error("give sweep.grid or sweep.points, not both")]
    GridAndPoints,
    /// Neither.
    #[error("a sweep needs sweep.grid or sweep.points")]
    NoPoints,
    /// A grid path without values.
    #[error("sweep.grid: no values for `{0}`")]
    NoValues(String),
    /// Two paths of a point end in the same segment, so their directory names would clash.
    #[error("sweep point {0}: two paths end in `{1}`; directory names would clash")]
    Clash(usize, String),
    /// A point's value at a path is not finite.
    #[error("sweep point {0}: `{1}` = {2} is not finite")]
    NotFinite(usize, String, f64),
}

/// Every run of the sweep, point-major, repeats innermost.
///
/// # Errors
/// Both `grid` and `points`, neither, an empty value list, zero repeats, or two paths with the
/// same column name.
pub fn runs(spec: &SweepSpec, seed: u64) -> Result<Vec<SweepRun>, SweepError> {
    if spec.repeats == 0 {
        return Err(SweepError::NoRepeats);
    }
    let points: Vec<Vec<(String, f64)>> = match (spec.grid.is_empty(), spec.points.is_empty()) {
        (false, false) => return Err(SweepError::GridAndPoints),
        (true, true) => return Err(SweepError::NoPoints),
        (false, true) => {
            let mut pts: Vec<Vec<(String, f64)>> = vec![Vec::new()];
            for (path, values) in &spec.grid {
                if values.is_empty() {
                    return Err(SweepError::NoValues(path.clone()));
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
            return Err(SweepError::Clash(k, w[0].clone()));
        }
        if let Some((p, v)) = point.iter().find(|(_, v)| !v.is_finite()) {
            return Err(SweepError::NotFinite(k, p.clone(), *v));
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
            let seed = match spec.seeds {
                SeedPolicy::Independent => {
                    point_seed(seed, &values.iter().map(|v| v.2).collect::<Vec<_>>(), r)
                }
                SeedPolicy::Common => repeat_seed(seed, r),
            };
            out.push(SweepRun {
                index: out.len(),
                values,
                repeat: r,
                seed,
                dir,
            });
        }
    }
    Ok(out)
}
