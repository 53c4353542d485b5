//! Initial configurations (`docs/model.md` section 4): random non-overlapping circles, or the
//! frame of a previous run.

use std::path::{Path, PathBuf};

use arrow_array::{Array, Float64Array, Int32Array, Int64Array};
use rand::{Rng, RngExt};

use crate::output::{column, read_part, read_table};

/// Bead positions and polarities of every cell, before the ECS world exists.
#[derive(Clone, Debug, Default)]
pub struct Configuration {
    /// Bead x, ring by ring.
    pub x: Vec<f64>,
    /// Bead y.
    pub y: Vec<f64>,
    /// Prefix offsets of the rings (`cells + 1` entries).
    pub ring_start: Vec<u32>,
    /// Polarity angle of every cell.
    pub theta: Vec<f64>,
}

/// Why a configuration could not be made.
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    /// Random placement gave up.
    #[error(
        "could place only {placed} of {requested} cells (centres at least {min_distance} apart in a {side} x {side} box) after {attempts} attempts: the box is too crowded for random placement; use fewer or smaller cells, a smaller gap or a larger box"
    )]
    Crowded {
        /// Cells placed.
        placed: usize,
        /// Cells asked for.
        requested: usize,
        /// Minimum centre distance.
        min_distance: f64,
        /// Box side.
        side: f64,
        /// Attempts made.
        attempts: u64,
    },
    /// A previous run (its directory) could not be loaded, and why.
    #[error("cells.run `{0}`: {1}")]
    FromRun(PathBuf, String),
}

/// What [`random_circles`] places.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circles {
    /// Number of circles.
    pub count: usize,
    /// Beads per circle.
    pub beads: usize,
    /// Radius.
    pub radius: f64,
    /// Smallest distance between two circles (and, with walls, between a circle and a wall).
    pub gap: f64,
    /// Angular jitter of the beads, a fraction of their spacing.
    pub jitter: f64,
    /// Rigid walls (else a periodic box).
    pub walls: bool,
    /// Where the centres go.
    pub placement: Placement,
}

/// Where random placement puts the initial centres (`docs/model.md` 4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Placement {
    /// Uniform in the box, separations by the minimum image (the paper's text).
    #[default]
    Uniform,
    /// As the published code does it: uniform in `[a + 0.05, sqrt(7.3 N)]^2`, which leaves a
    /// strip along two edges of the paper's box empty, with a separation test that ignores the
    /// periodic images (gap 0.2 unless given).
    Published,
}

impl Placement {
    /// The square the centres are drawn from, as (lowest, highest) coordinate, for `count`
    /// circles of `radius` (the published code's `sqrt(7.3 N)`, for its box of 46 at N = 256).
    #[must_use]
    pub fn published_range(count: usize, radius: f64) -> (f64, f64) {
        (radius + 0.05, (7.3 * count as f64).sqrt())
    }
}

/// The position of the square `(x, y)` along the Hilbert curve that visits every square of a
/// `grid` x `grid` grid (`grid` a power of two) moving each time to a square sharing a side: from
/// `(0, 0)` at 0 to `(grid - 1, 0)` at `grid^2 - 1`.
#[must_use]
pub fn hilbert_index(grid: u32, mut x: u32, mut y: u32) -> u64 {
    assert!(
        grid.is_power_of_two() && x < grid && y < grid,
        "square outside the grid"
    );
    let mut d = 0u64;
    let mut s = grid / 2;
    while s > 0 {
        let (rx, ry) = (u32::from(x & s != 0), u32::from(y & s != 0));
        d += u64::from(s) * u64::from(s) * u64::from((3 * rx) ^ ry);
        // Rotate the quadrant so that the curve's sub-square starts where the last one ended.
        if ry == 0 {
            if rx == 1 {
                x = s - 1 - (x & (s - 1));
                y = s - 1 - (y & (s - 1));
            }
            std::mem::swap(&mut x, &mut y);
        }
        s /= 2;
    }
    d
}

/// Places `count` circles of radius `radius`, centres at least `2 radius + gap` apart (minimum
/// image), `beads` beads each, evenly spaced counter-clockwise, angular jitter `jitter` times the
/// spacing. Polarity angles are uniform. Cells are numbered along a Hilbert curve
/// ([`hilbert_index`]), so that cells close in index are close in space and every run of
/// consecutive cells is a compact patch.
///
/// # Errors
/// [`InitError::Crowded`] when the cells cannot all be placed.
pub fn random_circles<R: Rng>(
    rng: &mut R,
    side: f64,
    c: &Circles,
) -> Result<Configuration, InitError> {
    let Circles {
        count,
        beads,
        radius,
        gap,
        jitter,
        walls,
        placement,
    } = *c;
    let min_d = 2.0 * radius + gap;
    let published = placement == Placement::Published;
    // With rigid walls every circle stays `gap` clear of them (so no bead starts frozen). The
    // minimum-image test below is then exact: two centres near opposite walls are at least
    // 2 (radius + gap) > min_d apart through the boundary.
    let (lo, span) = if published {
        let (lo, hi) = Placement::published_range(count, radius);
        (lo, hi - lo)
    } else if walls {
        (radius + gap, side - 2.0 * (radius + gap))
    } else {
        (0.0, side)
    };
    // The published code's test ignores the periodic images.
    let image = |d: f64| {
        if published {
            d
        } else {
            d - side * (d / side).round()
        }
    };
    let bins = ((side / min_d).floor() as usize).max(1);
    let width = side / bins as f64;
    let mut grid: Vec<Vec<usize>> = vec![Vec::new(); bins * bins];
    let mut centres: Vec<(f64, f64)> = Vec::with_capacity(count);
    let max_attempts = 2_000_000u64.max(2000 * count as u64);
    let mut attempts = 0u64;
    let bin = |v: f64| ((v / width) as usize).min(bins - 1);
    while centres.len() < count {
        if attempts >= max_attempts {
            return Err(InitError::Crowded {
                placed: centres.len(),
                requested: count,
                min_distance: min_d,
                side,
                attempts,
            });
        }
        attempts += 1;
        let cx = lo + rng.random::<f64>() * span;
        let cy = lo + rng.random::<f64>() * span;
        let (bx, by) = (bin(cx) as isize, bin(cy) as isize);
        let n = bins as isize;
        let mut ok = true;
        'scan: for oy in -1..=1 {
            for ox in -1..=1 {
                let b = ((by + oy).rem_euclid(n) * n + (bx + ox).rem_euclid(n)) as usize;
                for &k in &grid[b] {
                    let (dx, dy) = (image(centres[k].0 - cx), image(centres[k].1 - cy));
                    if dx * dx + dy * dy < min_d * min_d {
                        ok = false;
                        break 'scan;
                    }
                }
            }
        }
        if bins < 3 {
            // The 3x3 stencil does not cover every image with fewer than 3 bins: check all.
            ok = centres.iter().all(|&(x, y)| {
                let (dx, dy) = (image(x - cx), image(y - cy));
                dx * dx + dy * dy >= min_d * min_d
            });
        }
        if ok {
            grid[bin(cy) * bins + bin(cx)].push(centres.len());
            centres.push((cx, cy));
        }
    }
    // Number the cells along a Hilbert curve over a grid of squares about a cell across, so that
    // any run of consecutive cells (a force group) is a compact patch of the tissue.
    let order = (side / min_d).ceil().max(1.0) as u32;
    let grid = order.next_power_of_two();
    let square = |v: f64| ((v / side * f64::from(grid)).floor().max(0.0) as u32).min(grid - 1);
    let key = |c: &(f64, f64)| hilbert_index(grid, square(c.0), square(c.1));
    centres.sort_by(|a, b| {
        key(a)
            .cmp(&key(b))
            .then(a.0.total_cmp(&b.0))
            .then(a.1.total_cmp(&b.1))
    });
    let mut conf = Configuration {
        ring_start: vec![0],
        ..Configuration::default()
    };
    let spacing = std::f64::consts::TAU / beads as f64;
    for &(cx, cy) in &centres {
        for k in 0..beads {
            let mut phi = spacing * k as f64;
            if jitter > 0.0 {
                phi += jitter * spacing * (2.0 * rng.random::<f64>() - 1.0);
            }
            conf.x.push(cx + radius * phi.cos());
            conf.y.push(cy + radius * phi.sin());
        }
        conf.ring_start.push(conf.x.len() as u32);
        conf.theta.push(rng.random::<f64>() * std::f64::consts::TAU);
    }
    Ok(conf)
}

/// Loads the frame at `step` (the last frame when `None`) of the run in `run`, with the
/// polarities of its per-cell table at that step (random when the table lacks that step).
///
/// # Errors
/// [`InitError::FromRun`] when the run has no frames, lacks the step, or its rings are broken.
pub fn from_run<R: Rng>(
    rng: &mut R,
    run: &Path,
    step: Option<u64>,
) -> Result<Configuration, InitError> {
    let fail = |message: String| InitError::FromRun(run.to_path_buf(), message);
    // A run directory's frames, or one Parquet file of frames made elsewhere.
    let frames = if run.is_file() {
        read_part(run)
    } else {
        read_table(&run.join("frames"))
    }
    .map_err(|e| fail(e.to_string()))?;
    // Any integer width and any float width are accepted, as polars and pandas write them; a
    // table without `step` is one frame.
    let col = |b: &arrow_array::RecordBatch, name: &str| {
        b.column_by_name(name)
            .cloned()
            .ok_or_else(|| fail(format!("column `{name}` is missing")))
    };
    let steps = |b: &arrow_array::RecordBatch| -> Result<Option<Vec<i64>>, InitError> {
        b.column_by_name("step")
            .map(|s| ints(s.as_ref()).map_err(|m| fail(format!("column `step`: {m}"))))
            .transpose()
    };
    let mut last = None::<i64>;
    let mut has_steps = false;
    for b in &frames {
        if let Some(s) = steps(b)? {
            has_steps = true;
            if let Some(&m) = s.iter().max() {
                last = Some(last.map_or(m, |l: i64| l.max(m)));
            }
        } else if b.num_rows() > 0 {
            last = Some(last.unwrap_or(0));
        }
    }
    let Some(last) = last else {
        return Err(fail("the run has no frames".into()));
    };
    if !has_steps && step.is_some() {
        return Err(fail(
            "the frames have no `step` column, so `step` cannot pick one: leave it out".into(),
        ));
    }
    let want = step.map_or(last, |s| s as i64);
    let mut rows: Vec<(i64, i64, f64, f64)> = Vec::new();
    for b in &frames {
        let s = steps(b)?;
        let c = ints(col(b, "cell")?.as_ref()).map_err(|m| fail(format!("column `cell`: {m}")))?;
        let k = ints(col(b, "bead")?.as_ref()).map_err(|m| fail(format!("column `bead`: {m}")))?;
        let x = crate::output::floats(b, "x").map_err(|e| fail(e.to_string()))?;
        let y = crate::output::floats(b, "y").map_err(|e| fail(e.to_string()))?;
        for r in 0..b.num_rows() {
            if s.as_ref().is_none_or(|s| s[r] == want) {
                rows.push((c[r], k[r], x[r], y[r]));
            }
        }
    }
    if rows.is_empty() {
        return Err(fail(format!(
            "no frame at step {want} (the last frame is at step {last})"
        )));
    }
    rows.sort_by_key(|r| (r.0, r.1));
    let mut conf = Configuration {
        ring_start: vec![0],
        ..Configuration::default()
    };
    let mut expected_cell = 0;
    let mut i = 0;
    while i < rows.len() {
        let cell = rows[i].0;
        if cell != expected_cell {
            return Err(fail(format!(
                "frame at step {want}: cell {expected_cell} is missing"
            )));
        }
        let mut k = 0;
        while i < rows.len() && rows[i].0 == cell {
            if rows[i].1 != k {
                return Err(fail(format!(
                    "frame at step {want}: cell {cell} lacks bead {k}"
                )));
            }
            conf.x.push(rows[i].2);
            conf.y.push(rows[i].3);
            k += 1;
            i += 1;
        }
        if k < 3 {
            return Err(fail(format!("cell {cell} has {k} beads; a ring needs 3")));
        }
        conf.ring_start.push(conf.x.len() as u32);
        expected_cell += 1;
    }
    let cells = conf.ring_start.len() - 1;
    conf.theta = (0..cells)
        .map(|_| rng.random::<f64>() * std::f64::consts::TAU)
        .collect();
    if let Ok(table) = read_table(&run.join("cells"))
        && run.is_dir()
    {
        for b in &table {
            let (Ok(s), Ok(c), Ok(p)) = (
                column::<Int64Array>(b, "step"),
                column::<Int32Array>(b, "cell"),
                column::<Float64Array>(b, "polarity"),
            ) else {
                continue;
            };
            for r in 0..b.num_rows() {
                let a = c.value(r) as usize;
                if s.value(r) == want && a < cells {
                    conf.theta[a] = p.value(r);
                }
            }
        }
    }
    Ok(conf)
}

/// The values of an integer column of any width, signed or not.
fn ints(a: &dyn Array) -> Result<Vec<i64>, String> {
    use arrow_array::types::{
        Int8Type, Int16Type, Int32Type, Int64Type, UInt8Type, UInt16Type, UInt32Type, UInt64Type,
    };
    use arrow_array::{ArrowPrimitiveType, PrimitiveArray};
    fn get<T: ArrowPrimitiveType>(a: &dyn Array) -> Option<Vec<i64>>
    where
        T::Native: TryInto<i64>,
    {
        let p = a.as_any().downcast_ref::<PrimitiveArray<T>>()?;
        p.values().iter().map(|&v| v.try_into().ok()).collect()
    }
    if a.null_count() > 0 {
        return Err("has missing values".into());
    }
    get::<Int32Type>(a)
        .or_else(|| get::<Int64Type>(a))
        .or_else(|| get::<Int16Type>(a))
        .or_else(|| get::<Int8Type>(a))
        .or_else(|| get::<UInt8Type>(a))
        .or_else(|| get::<UInt16Type>(a))
        .or_else(|| get::<UInt32Type>(a))
        .or_else(|| get::<UInt64Type>(a))
        .ok_or_else(|| format!("must be integers, not {}", a.data_type()))
}
