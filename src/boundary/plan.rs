//! The boundary search's planner: from the finished runs, the crossing's estimate and the next
//! round's runs. Pure functions of the finished runs, so a search stopped and started again makes
//! the same choices (`docs/model.md`, "Locating the phase line").
//!
//! A round goes through these cases in order:
//! 1. No run yet: the round's runs are spread evenly over the bracket, ends included (or around
//!    a neighbour's crossing, when warm-started).
//! 2. No run on one side of the threshold: that side's end of the bracket is run; if it has been
//!    run already, the bracket does not bracket and the search fails with which way to widen it.
//! 3. The local fit ([`estimate`]) gives no bounded interval: runs go between the last fluid
//!    and the first solid design point (bisection), or, where that segment is already short,
//!    across it to resolve the slope.
//! 4. Otherwise each run goes where it narrows the expected Fieller interval most, within the fit's
//!    window (greedy over 21 candidates, with the fitted line and between-run variance).
//!
//! The search stops `converged` once the interval is within the target and inside the bracket,
//! `budget` when the run budget is spent (the last round is cut to what is left), `failed` when
//! the bracket does not bracket.

use super::fit::{self, Line, Observation, Scale};

/// Which side of the crossing is fluid.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum FluidSide {
    /// Fluid below the crossing (D_eff falls as the axis rises: adhesion, pressure).
    #[default]
    Below,
    /// Fluid above it (D_eff rises with the axis: motility, rotational noise).
    Above,
}

/// How narrow the interval must be.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Target {
    /// Half the interval's width over the estimate, `(high - low) / (2 x)`: `Relative(0.1)` is
    /// +-10%.
    Relative(f64),
    /// Half the interval's width in the axis's units.
    Absolute(f64),
}

impl Default for Target {
    fn default() -> Self {
        Self::Relative(0.1)
    }
}

/// Everything the planner needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// The bracket's low end (axis units).
    pub lo: f64,
    /// The bracket's high end.
    pub hi: f64,
    /// Search scale.
    pub scale: Scale,
    /// The phase threshold of the observable.
    pub threshold: f64,
    /// Which side is fluid.
    pub fluid: FluidSide,
    /// The interval to reach.
    pub target: Target,
    /// The interval's two-sided confidence level.
    pub level: f64,
    /// Runs per round.
    pub batch: usize,
    /// The most runs the search may use.
    pub max_runs: usize,
    /// The fewest runs before it may stop `converged`.
    pub min_runs: usize,
}

impl Settings {
    fn u_lo(&self) -> f64 {
        self.scale.to_u(self.lo)
    }
    fn u_hi(&self) -> f64 {
        self.scale.to_u(self.hi)
    }
    fn y_t(&self) -> f64 {
        fit::transform(self.threshold, self.threshold)
    }
    /// The target half-width on the fit's scale, near `u`.
    fn h_target(&self, u: f64) -> f64 {
        match (self.target, self.scale) {
            (Target::Relative(r), Scale::Log) => (1.0 + r).log10(),
            (Target::Relative(r), Scale::Linear) => r * u.abs(),
            (Target::Absolute(a), Scale::Log) => (1.0 + a / self.scale.to_x(u)).log10(),
            (Target::Absolute(a), Scale::Linear) => a,
        }
    }
    /// Whether a transformed value lies on the fluid side.
    fn is_fluid(&self, y: f64) -> bool {
        y > self.y_t()
    }
    /// +1 when the fluid side is below (the line falls), -1 when above.
    fn falling(&self) -> f64 {
        match self.fluid {
            FluidSide::Below => 1.0,
            FluidSide::Above => -1.0,
        }
    }
}

/// The crossing as the runs so far locate it.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// The point estimate (axis units), where the local line crosses the threshold.
    pub x: Option<f64>,
    /// The interval's ends at `Settings::level`; `None` when unbounded on that side.
    pub low: Option<f64>,
    /// See `low`.
    pub high: Option<f64>,
    /// Runs in the local fit.
    pub runs_in_fit: usize,
    /// The axis range of the runs in the fit.
    pub window: (f64, f64),
    /// The fitted line's slope on the fit's scales.
    pub slope: Option<f64>,
    /// The between-run standard deviation found, on the transformed scale.
    pub tau: Option<f64>,
    /// Whether the data are monotone near the line.
    pub monotone: bool,
    /// What limits the estimate, in a sentence (empty when nothing does).
    pub note: String,
}

impl Estimate {
    /// The interval's relative half-width `(high - low) / (2 x)`, if bounded.
    #[must_use]
    pub fn relative_half_width(&self) -> Option<f64> {
        match (self.x, self.low, self.high) {
            (Some(x), Some(l), Some(h)) if x != 0.0 => Some((h - l) / (2.0 * x.abs())),
            _ => None,
        }
    }

    /// Whether the interval is bounded and within `target`.
    #[must_use]
    pub fn within(&self, target: Target) -> bool {
        // Below MIN_FIT runs the between-run variance is too poorly known to stop on.
        if !self.monotone || self.runs_in_fit < MIN_FIT {
            return false;
        }
        match (target, self.low, self.high) {
            (Target::Relative(r), ..) => self.relative_half_width().is_some_and(|w| w <= r),
            (Target::Absolute(a), Some(l), Some(h)) => (h - l) / 2.0 <= a,
            _ => false,
        }
    }
}

/// The fewest runs in the local fit for a search to stop `converged`: with fewer, tau^2 is often
/// estimated as zero by chance and a search that stops the first time its interval looks narrow
/// reports intervals that cover less than their level (measured on the synthetic D_eff).
pub const MIN_FIT: usize = 14;

/// Why a search stopped.
#[derive(Clone, Debug, PartialEq)]
pub enum Stop {
    /// The interval is within the target.
    Converged,
    /// The run budget is spent; the estimate is what it reached.
    Budget,
    /// The search cannot go on: why.
    Failed(SearchFailure),
}

/// Why a search cannot go on.
#[derive(Clone, Debug, thiserror::Error)]
pub enum SearchFailure {
    /// Every run is one phase, the bracket's end on that side included.
    #[error(
        "the bracket does not bracket: every run is {phase}, its {end} end {x:.4e} included; the \
         {other} side lies beyond it: {way} the bracket's {end} end",
        other = if *.phase == "fluid" { "solid" } else { "fluid" },
        way = if *.end == "high" { "raise" } else { "lower" }
    )]
    NotBracketed {
        /// The phase of every run: `fluid` or `solid`.
        phase: &'static str,
        /// The end that was run: `high` or `low`.
        end: &'static str,
        /// Its axis value.
        x: f64,
    },
    /// A run has no estimate of D_eff by the search's estimator.
    #[error("run {index} ({}) has no {estimator} estimate of D_eff in analysis/diffusivity{hint}", .dir.display())]
    NoEstimate {
        /// The run's index.
        index: usize,
        /// Its directory.
        dir: std::path::PathBuf,
        /// The estimator's name.
        estimator: &'static str,
        /// What to change.
        hint: &'static str,
    },
    /// A run the planner chose has a scene that cannot run.
    #[error(transparent)]
    Unrunnable(std::sync::Arc<dyn std::error::Error + Send + Sync>),
}

/// Two failures are the same when they say the same (an unrunnable scene's error is not
/// comparable itself).
impl PartialEq for SearchFailure {
    fn eq(&self, other: &Self) -> bool {
        self.to_string() == other.to_string()
    }
}

impl Stop {
    /// `converged`, `budget` or `failed`.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::Budget => "budget",
            Self::Failed(_) => "failed",
        }
    }
}

/// One run the planner asks for.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposal {
    /// Axis value.
    pub x: f64,
    /// Why there, in a few words.
    pub why: &'static str,
}

/// The planner's answer: the estimate from the runs so far, and either the next round or why
/// the search stops.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The estimate (None before any fit is possible).
    pub estimate: Option<Estimate>,
    /// The next round's runs (empty when stopping).
    pub round: Vec<Proposal>,
    /// Set when the search stops.
    pub stop: Option<Stop>,
}

/// A design point: a distinct axis value with its runs' mean transformed value, their number
/// and the mean of their own variances.
struct Point {
    u: f64,
    y: f64,
    n: usize,
    var: f64,
}

fn design_points(s: &Settings, obs: &[Observation]) -> Vec<Point> {
    let mut by_u = transformed(s, obs);
    by_u.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut points: Vec<Point> = Vec::new();
    for (u, y, var) in by_u {
        match points.last_mut() {
            Some(p) if (p.u - u).abs() <= 1e-12 * u.abs().max(1.0) => {
                p.y += y;
                p.var += var;
                p.n += 1;
            }
            _ => points.push(Point { u, y, n: 1, var }),
        }
    }
    for p in &mut points {
        p.y /= p.n as f64;
        p.var /= p.n as f64;
    }
    points
}

/// The outermost pair of design points that cross back significantly: a point on the solid side
/// before (along the falling direction) a point on the fluid side, their difference beyond what
/// the scatter allows at `level` with Bonferroni's correction over the pairs tested. The scatter
/// of one run is the pooled variance of replicates at the same point where at least two points
/// have them, else the runs' own variance plus `tau2`. `None` when the data are monotone within
/// their errors.
fn inversion(
    s: &Settings,
    points: &[Point],
    data: &[(f64, f64, f64)],
    tau2: f64,
) -> Option<(f64, f64)> {
    let sign = s.falling();
    let pairs: Vec<(&Point, &Point)> = points
        .iter()
        .flat_map(|i| points.iter().map(move |j| (i, j)))
        .filter(|(i, j)| (j.u - i.u) * sign > 0.0 && !s.is_fluid(i.y) && s.is_fluid(j.y))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    // Pure error: the spread of runs about their own point's mean.
    let (mut ss, mut dof, mut replicated) = (0.0, 0usize, 0usize);
    for p in points.iter().filter(|p| p.n >= 2) {
        let ys = data
            .iter()
            .filter(|d| (d.0 - p.u).abs() <= 1e-12 * p.u.abs().max(1.0));
        ss += ys.map(|d| (d.1 - p.y).powi(2)).sum::<f64>();
        dof += p.n - 1;
        replicated += 1;
    }
    let pure = (replicated >= 2 && dof >= 5).then(|| ss / dof as f64);
    let z = fit::t_quantile(1.0 - (1.0 - s.level) / (2.0 * pairs.len() as f64), 1e6);
    let mut hull: Option<(f64, f64)> = None;
    for (i, j) in pairs {
        let var = |p: &Point| pure.unwrap_or(p.var + tau2) / p.n as f64;
        if j.y - i.y > z * (var(i) + var(j)).sqrt() {
            let (a, b) = (i.u.min(j.u), i.u.max(j.u));
            hull = Some(hull.map_or((a, b), |h| (h.0.min(a), h.1.max(b))));
        }
    }
    hull
}

/// The transformed data of `obs`: (u, y, variance of y from the runs' own errors).
fn transformed(s: &Settings, obs: &[Observation]) -> Vec<(f64, f64, f64)> {
    obs.iter()
        .map(|o| {
            let se = fit::transform_se(o.value, o.se, s.threshold);
            (
                s.scale.to_u(o.x),
                fit::transform(o.value, s.threshold),
                se * se,
            )
        })
        .collect()
}

/// The runs whose `u` lies within `w` of `centre`, widened until there are at least three
/// distinct design points with one on each side of `centre`.
fn window(points: &[Point], centre: f64, w: f64) -> (f64, f64) {
    let mut lo = centre - w;
    let mut hi = centre + w;
    loop {
        let inside: Vec<&Point> = points.iter().filter(|p| p.u >= lo && p.u <= hi).collect();
        let below = inside.iter().any(|p| p.u < centre);
        let above = inside.iter().any(|p| p.u > centre);
        if inside.len() >= 3 && below && above {
            return (lo, hi);
        }
        // The nearest design point outside, on the side that needs one (else either side).
        let next_below = points
            .iter()
            .filter(|p| p.u < lo)
            .map(|p| p.u)
            .reduce(f64::max);
        let next_above = points
            .iter()
            .filter(|p| p.u > hi)
            .map(|p| p.u)
            .reduce(f64::min);
        match (next_below, next_above) {
            (None, None) => return (lo, hi),
            (Some(b), None) => lo = b,
            (None, Some(a)) => hi = a,
            (Some(b), Some(a)) => {
                if !below && above {
                    lo = b;
                } else if !above && below {
                    hi = a;
                } else if centre - b <= a - centre {
                    lo = b;
                } else {
                    hi = a;
                }
            }
        }
    }
}

struct LocalFit {
    line: Line,
    centre: f64,
    range: (f64, f64),
    root: Option<(f64, f64, f64)>,
    data: Vec<(f64, f64, f64)>,
}

fn fit_in(
    s: &Settings,
    data: &[(f64, f64, f64)],
    centre: f64,
    range: (f64, f64),
) -> Option<LocalFit> {
    let inside: Vec<(f64, f64, f64)> = data
        .iter()
        .copied()
        .filter(|d| d.0 >= range.0 && d.0 <= range.1)
        .collect();
    let v: Vec<f64> = inside.iter().map(|d| d.0 - centre).collect();
    let y: Vec<f64> = inside.iter().map(|d| d.1).collect();
    let var: Vec<f64> = inside.iter().map(|d| d.2).collect();
    let line = fit::fit_line(&v, &y, &var)?;
    let root =
        fit::fieller(&line, s.y_t(), s.level).map(|(r, l, h)| (r + centre, l + centre, h + centre));
    Some(LocalFit {
        line,
        centre,
        range,
        root,
        data: inside,
    })
}

/// The half-width of the local fit's window around the root `r` with interval `(l, h)`: 2.5
/// times the interval's half-width, never below six target half-widths (so that a fit near
/// convergence keeps the runs of the last rounds, and the line's curvature over the window
/// stays small against the interval).
fn fit_half_width(s: &Settings, r: f64, l: f64, h: f64) -> f64 {
    (2.5 * (h - l) / 2.0).max(6.0 * s.h_target(r))
}

/// The crossing's estimate from the runs `obs`: a local fit around the crossing, re-centred
/// and narrowed to [`fit_half_width`] a few times. `None` when no fit is possible yet (fewer than three runs, two design points, or
/// no run on one side of the threshold).
#[must_use]
pub fn estimate(s: &Settings, obs: &[Observation]) -> Option<Estimate> {
    Some(local_fit(s, obs)?.0)
}

fn local_fit(s: &Settings, obs: &[Observation]) -> Option<(Estimate, Option<LocalFit>)> {
    let points = design_points(s, obs);
    let data = transformed(s, obs);
    let (fluid, solid): (Vec<&Point>, Vec<&Point>) = points.iter().partition(|p| s.is_fluid(p.y));
    if fluid.is_empty() || solid.is_empty() || points.len() < 2 || obs.len() < 3 {
        return None;
    }
    let sign = s.falling();
    // The segment where the mean crosses: last fluid to first solid along the falling direction.
    let (last_fluid, first_solid) = if sign > 0.0 {
        (
            fluid.iter().map(|p| p.u).reduce(f64::max)?,
            solid.iter().map(|p| p.u).reduce(f64::min)?,
        )
    } else {
        (
            fluid.iter().map(|p| p.u).reduce(f64::min)?,
            solid.iter().map(|p| p.u).reduce(f64::max)?,
        )
    };
    let monotone_means = (first_solid - last_fluid) * sign > 0.0;
    let guess = {
        let pf = points.iter().find(|p| p.u == last_fluid)?;
        let ps = points.iter().find(|p| p.u == first_solid)?;
        let f = (pf.y - s.y_t()) / (pf.y - ps.y);
        pf.u + f.clamp(0.0, 1.0) * (ps.u - pf.u)
    };
    let span = points.last()?.u - points.first()?.u;
    let mut centre = guess;
    let mut w = span;
    let mut best: Option<LocalFit> = None;
    for _ in 0..6 {
        let range = window(&points, centre, w);
        let Some(f) = fit_in(s, &data, centre, range) else {
            break;
        };
        let next = f.root.filter(|_| f.line.b * sign < 0.0);
        let done = match next {
            Some((r, l, h)) => {
                let w_new = fit_half_width(s, r, l, h);
                let moved = (r - centre).abs();
                centre = r.clamp(s.u_lo().min(s.u_hi()), s.u_lo().max(s.u_hi()));
                let settled = w_new >= w && moved < 0.1 * s.h_target(r);
                w = w.min(w_new);
                settled
            }
            None => true,
        };
        best = Some(f);
        if done {
            break;
        }
    }
    let mut note = String::new();
    let to_x = |u: f64| s.scale.to_x(u);
    let Some(f) = best else {
        return Some((
            Estimate {
                x: None,
                low: None,
                high: None,
                runs_in_fit: 0,
                window: (to_x(points[0].u), to_x(points[points.len() - 1].u)),
                slope: None,
                tau: None,
                monotone: monotone_means,
                note: "too few design points for a line".into(),
            },
            None,
        ));
    };
    let inverted = inversion(s, &points, &data, f.line.tau2);
    let mut monotone = inverted.is_none();
    let (mut x, mut low, mut high) = (None, None, None);
    match f.root {
        Some(_) if f.line.b * sign >= 0.0 => {
            monotone = false;
            note = format!(
                "the local slope has the wrong sign between {:.4e} and {:.4e}: no crossing is supported there",
                to_x(f.range.0.max(points[0].u)),
                to_x(f.range.1.min(points[points.len() - 1].u))
            );
        }
        Some((r, l, h)) => {
            x = Some(to_x(r));
            low = Some(to_x(l));
            high = Some(to_x(h));
        }
        None => {
            note = "the local slope is not resolved at this level".into();
            let (ulo, uhi) = (s.u_lo().min(s.u_hi()), s.u_lo().max(s.u_hi()));
            // A point estimate only from a line of the right sign, inside the bracket.
            x = Some(f.centre + (s.y_t() - f.line.a) / f.line.b)
                .filter(|u| u.is_finite() && *u >= ulo && *u <= uhi && f.line.b * sign < 0.0)
                .map(to_x);
        }
    }
    if let Some((a, b)) = inverted {
        // Means that cross back beyond their errors: the crossing may lie anywhere between.
        low = low.map(|l| l.min(to_x(a)));
        high = high.map(|h| h.max(to_x(b)));
        note = format!(
            "not monotone: runs at {:.4e} are solid and at {:.4e} fluid beyond their errors; the interval covers both",
            to_x(if sign > 0.0 { a } else { b }),
            to_x(if sign > 0.0 { b } else { a })
        );
    }
    Some((
        Estimate {
            x,
            low,
            high,
            runs_in_fit: f.data.len(),
            window: (
                to_x(f.data.iter().map(|d| d.0).fold(f64::INFINITY, f64::min)),
                to_x(f.data.iter().map(|d| d.0).fold(f64::NEG_INFINITY, f64::max)),
            ),
            slope: Some(f.line.b),
            tau: Some(f.line.tau2.sqrt()),
            monotone,
            note,
        },
        Some(f),
    ))
}

/// The expected Fieller width on the fit's scale after adding runs at `extra` (each with the
/// runs' median variance plus tau^2), the line kept as fitted; infinite when unbounded.
fn expected_width(s: &Settings, f: &LocalFit, extra: &[f64]) -> f64 {
    let tau2 = f.line.tau2;
    let mut var: Vec<f64> = f.data.iter().map(|d| d.2).collect();
    var.sort_by(f64::total_cmp);
    let typical = var[var.len() / 2] + tau2;
    let (mut m00, mut m01, mut m11) = (0.0, 0.0, 0.0);
    for d in &f.data {
        let w = 1.0 / (d.2 + tau2);
        let v = d.0 - f.centre;
        m00 += w;
        m01 += w * v;
        m11 += w * v * v;
    }
    for &u in extra {
        let v = u - f.centre;
        m00 += 1.0 / typical;
        m01 += v / typical;
        m11 += v * v / typical;
    }
    let det = m00 * m11 - m01 * m01;
    if det <= 0.0 {
        return f64::INFINITY;
    }
    let line = Line {
        cov: [m11 / det, -m01 / det, m00 / det],
        n: f.data.len() + extra.len(),
        ..f.line
    };
    match fit::fieller(&line, s.y_t(), s.level) {
        Some((_, l, h)) => h - l,
        None => f64::INFINITY,
    }
}

/// The planner: the estimate from `obs` and the next round (see the module's cases). `guess`
/// (axis value, interval half-width on the fit's scale) warm-starts the first round.
#[must_use]
pub fn decide(s: &Settings, obs: &[Observation], guess: Option<(f64, f64)>) -> Decision {
    let (ulo, uhi) = (s.u_lo(), s.u_hi());
    let clamp = |u: f64| u.clamp(ulo, uhi);
    let left = s.max_runs.saturating_sub(obs.len());
    let batch = s.batch.max(1).min(left);
    let mk = |us: Vec<f64>, why: &'static str| -> Vec<Proposal> {
        us.into_iter()
            .map(|u| Proposal {
                x: s.scale.to_x(clamp(u)),
                why,
            })
            .collect()
    };
    let fitted = local_fit(s, obs);
    let estimate = fitted.as_ref().map(|f| f.0.clone());
    let stop = |stop: Stop, estimate: Option<Estimate>| Decision {
        estimate,
        round: Vec::new(),
        stop: Some(stop),
    };
    // An interval that reaches past the bracket rests on extrapolation: not converged.
    let inside = |e: &Estimate| {
        let (lo, hi) = (s.lo.min(s.hi), s.lo.max(s.hi));
        e.low.is_some_and(|l| l >= lo) && e.high.is_some_and(|h| h <= hi)
    };
    if let Some(e) = &estimate
        && e.within(s.target)
        && inside(e)
        && obs.len() >= s.min_runs
    {
        return stop(Stop::Converged, estimate);
    }
    if obs.is_empty() {
        if batch == 0 {
            return stop(Stop::Budget, None);
        }
        if let Some((x, h)) = guess {
            let c = clamp(s.scale.to_u(x));
            let d = (3.0 * h).max(4.0 * s.h_target(c));
            let us = spread(c - d, c + d, batch);
            return Decision {
                estimate: None,
                round: mk(us, "around the neighbouring crossing"),
                stop: None,
            };
        }
        return Decision {
            estimate: None,
            round: mk(spread(ulo, uhi, batch), "over the bracket"),
            stop: None,
        };
    }
    let points = design_points(s, obs);
    let have_fluid = points.iter().any(|p| s.is_fluid(p.y));
    let have_solid = points.iter().any(|p| !s.is_fluid(p.y));
    let sign = s.falling();
    // The bracket's fluid end and solid end on the fit's scale.
    let (fluid_end, solid_end) = if sign > 0.0 { (ulo, uhi) } else { (uhi, ulo) };
    let ran = |u: f64| {
        points
            .iter()
            .any(|p| (p.u - u).abs() <= 1e-12 * u.abs().max(1.0))
    };
    // A side with no run yet, its end, and the phase every run then has.
    for (have, end, other) in [
        (have_fluid, fluid_end, "solid"),
        (have_solid, solid_end, "fluid"),
    ] {
        if have {
            continue;
        }
        if ran(end) {
            return stop(
                Stop::Failed(SearchFailure::NotBracketed {
                    phase: other,
                    end: if end == uhi { "high" } else { "low" },
                    x: s.scale.to_x(end),
                }),
                estimate,
            );
        }
        if batch == 0 {
            return stop(Stop::Budget, estimate);
        }
        // The end, and the rest of the round between the nearest run and the end.
        let nearest = if end == uhi {
            points.iter().map(|p| p.u).fold(f64::NEG_INFINITY, f64::max)
        } else {
            points.iter().map(|p| p.u).fold(f64::INFINITY, f64::min)
        };
        let mut us = vec![end];
        us.extend(
            spread(nearest, end, batch + 1)
                .into_iter()
                .skip(1)
                .take(batch - 1),
        );
        return Decision {
            estimate,
            round: mk(us, "find the other phase"),
            stop: None,
        };
    }
    if batch == 0 {
        return stop(Stop::Budget, estimate);
    }
    let (e, f) = match fitted {
        Some((e, f)) => (Some(e), f),
        None => (None, None),
    };
    let monotone = e.as_ref().is_none_or(|e| e.monotone);
    let bounded = e
        .as_ref()
        .is_some_and(|e| e.low.is_some() && e.high.is_some() && e.monotone);
    match f {
        Some(f) if bounded => {
            let (r, l, h) = f.root.expect("bounded");
            // Within half the fit's window, so that the new runs stay inside the next fits.
            // Within the fit's window and half its half-width of the root, so that the new
            // runs stay inside the next fits.
            let w = 0.5 * fit_half_width(s, r, l, h);
            let (a, b) = ((r - w).max(f.range.0), (r + w).min(f.range.1));
            let candidates: Vec<f64> = (0..=20)
                .map(|j| clamp(a + (b - a) * f64::from(j) / 20.0))
                .collect();
            let mut chosen: Vec<f64> = Vec::new();
            for _ in 0..batch {
                let best = candidates
                    .iter()
                    .copied()
                    .map(|c| {
                        let mut with = chosen.clone();
                        with.push(c);
                        (c, expected_width(s, &f, &with))
                    })
                    .min_by(|a, b| {
                        a.1.total_cmp(&b.1)
                            .then((a.0 - r).abs().total_cmp(&(b.0 - r).abs()))
                    })
                    .map_or(r, |c| c.0);
                chosen.push(best);
            }
            Decision {
                estimate: e,
                round: mk(chosen, "narrows the interval most"),
                stop: None,
            }
        }
        _ => {
            // Bisection of the segment where the means cross, or across it when it is short.
            let fluid_u: Vec<f64> = points
                .iter()
                .filter(|p| s.is_fluid(p.y))
                .map(|p| p.u)
                .collect();
            let solid_u: Vec<f64> = points
                .iter()
                .filter(|p| !s.is_fluid(p.y))
                .map(|p| p.u)
                .collect();
            let (a, b) = if sign > 0.0 {
                (
                    fluid_u.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    solid_u.iter().copied().fold(f64::INFINITY, f64::min),
                )
            } else {
                (
                    fluid_u.iter().copied().fold(f64::INFINITY, f64::min),
                    solid_u.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                )
            };
            // Means that cross back (a fluid point past a solid one, within their errors): the
            // runs go across that overlap, not to its middle again and again.
            let crossed_back = (b - a) * sign < 0.0;
            let (a, b) = (a.min(b), a.max(b));
            let mid = 0.5 * (a + b);
            let short = b - a <= 4.0 * s.h_target(mid);
            let us = if short || !monotone || crossed_back {
                let d = (0.5 * (b - a)).max(2.0 * s.h_target(mid));
                let mut us = spread(mid - d, mid + d, batch.max(2));
                if batch == 1 {
                    // One run a round: the side with fewer runs, so that rounds alternate.
                    let count = |u: f64| {
                        points
                            .iter()
                            .filter(|p| (p.u - u).abs() < 1e-9)
                            .map(|p| p.n)
                            .sum::<usize>()
                    };
                    if count(us[1]) < count(us[0]) {
                        us.swap(0, 1);
                    }
                }
                us.into_iter().take(batch).collect()
            } else {
                spread(a, b, batch + 2)[1..=batch].to_vec()
            };
            Decision {
                estimate: e,
                round: mk(
                    us,
                    if short || !monotone || crossed_back {
                        "resolve the slope"
                    } else {
                        "bisect"
                    },
                ),
                stop: None,
            }
        }
    }
}

/// `n` evenly spaced values from `a` to `b` (both included; the midpoint for `n == 1`).
fn spread(a: f64, b: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![0.5 * (a + b)],
        _ => (0..n)
            .map(|k| a + (b - a) * k as f64 / (n - 1) as f64)
            .collect(),
    }
}
