//! Mean-square displacement, the non-Gaussian parameter and the fits built on them.
//!
//! A track is `frames x cells` unwrapped cell centres sampled at equally spaced times. In a
//! changing tissue a cell is absent from the frames before its birth and after its end: its
//! centre there is NaN (a row may also stop short of a cell born later), and every average below
//! runs over the cells present at both ends of each displacement. A fixed tissue has no absent
//! cell, and the sums run in the same order as without the rule.
//! - From a single reference frame t0 (as the paper): `MSD(k) = < |r(t0 + k) - r(t0)|^2 >_cells`.
//! - Averaged over time origins: the same, also averaged over every origin t0' >= t0 with
//!   `t0' + k` in the track.
//! - `alpha2(k) = <dr^4> / (2 <dr^2>^2) - 1` (2D: zero for Gaussian displacements).

/// MSD and alpha2 at one lag.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LagStats {
    /// Lag in frames.
    pub lag: usize,
    /// Mean-square displacement.
    pub msd: f64,
    /// Non-Gaussian parameter.
    pub alpha2: f64,
    /// Number of displacements averaged.
    pub samples: usize,
}

fn stats(lag: usize, sum2: f64, sum4: f64, n: usize) -> LagStats {
    if n == 0 {
        // No cell lives across this lag: no estimate, which every fit below skips.
        return LagStats {
            lag,
            msd: f64::NAN,
            alpha2: f64::NAN,
            samples: 0,
        };
    }
    let m2 = sum2 / n as f64;
    let m4 = sum4 / n as f64;
    LagStats {
        lag,
        msd: m2,
        alpha2: if m2 > 0.0 {
            m4 / (2.0 * m2 * m2) - 1.0
        } else {
            0.0
        },
        samples: n,
    }
}

fn displacement2(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    dx * dx + dy * dy
}

/// Whether a track entry is a cell present in that frame (absent ones are NaN).
#[must_use]
pub fn present(p: (f64, f64)) -> bool {
    !(p.0.is_nan() || p.1.is_nan())
}

/// The centre of cell `a` in `frame`, if the cell is present there.
fn at(frame: &[(f64, f64)], a: usize) -> Option<(f64, f64)> {
    frame.get(a).copied().filter(|&p| present(p))
}

/// The squared displacements between two frames of the cells present in both.
fn displacements2<'a>(
    from: &'a [(f64, f64)],
    to: &'a [(f64, f64)],
) -> impl Iterator<Item = f64> + 'a {
    from.iter()
        .zip(to)
        .filter(|(a, b)| present(**a) && present(**b))
        .map(|(a, b)| displacement2(*a, *b))
}

/// MSD and alpha2 for lags `1 ..` from the single reference frame `t0`, over the cells present
/// at `t0` and at `t0 + lag`.
#[must_use]
pub fn from_reference(track: &[Vec<(f64, f64)>], t0: usize) -> Vec<LagStats> {
    (t0 + 1..track.len())
        .map(|t| {
            let (mut s2, mut s4, mut n) = (0.0, 0.0, 0usize);
            for d2 in displacements2(&track[t0], &track[t]) {
                s2 += d2;
                s4 += d2 * d2;
                n += 1;
            }
            stats(t - t0, s2, s4, n)
        })
        .collect()
}

/// MSD and alpha2 for lags `1 ..`, averaged over all time origins from `t0` on and the cells
/// present at each origin and `lag` later.
#[must_use]
pub fn time_averaged(track: &[Vec<(f64, f64)>], t0: usize) -> Vec<LagStats> {
    let frames = track.len();
    (1..frames.saturating_sub(t0))
        .map(|lag| {
            let (mut s2, mut s4, mut n) = (0.0, 0.0, 0usize);
            for origin in t0..frames - lag {
                for d2 in displacements2(&track[origin], &track[origin + lag]) {
                    s2 += d2;
                    s4 += d2 * d2;
                    n += 1;
                }
            }
            stats(lag, s2, s4, n)
        })
        .collect()
}

/// Per-cell diffusivity `D_a = slope / (4 D0)` of each cell's time-averaged MSD over lags with
/// `window.0 <= time <= window.1` (all time origins from `t0` = frame 0 on at which the cell
/// is present, and present a lag later; NaN for a cell that lives across fewer than two of
/// the lags).
#[must_use]
pub fn per_cell_diffusivity(
    track: &[Vec<(f64, f64)>],
    dt_frame: f64,
    window: (f64, f64),
    d0: f64,
) -> Vec<f64> {
    per_cell_window(track, dt_frame, window, d0)
        .into_iter()
        .map(|c| c.0)
        .collect()
}

/// Per cell, over the lags of `window` of its time-averaged MSD: `(slope / (4 D0), mean of
/// MSD / (4 D0 lag))`, the cell's share of [`effective_diffusivity_slope`] and
/// [`effective_diffusivity`] (NaN where the cell lives across too few lags).
#[must_use]
pub fn per_cell_window(
    track: &[Vec<(f64, f64)>],
    dt_frame: f64,
    window: (f64, f64),
    d0: f64,
) -> Vec<(f64, f64)> {
    let frames = track.len();
    let cells = track.iter().map(Vec::len).max().unwrap_or(0);
    let lags: Vec<usize> = (1..frames)
        .filter(|&k| {
            let t = k as f64 * dt_frame;
            t >= window.0 && t <= window.1
        })
        .collect();
    (0..cells)
        .map(|a| {
            let (t, m): (Vec<f64>, Vec<f64>) = lags
                .iter()
                .filter_map(|&k| {
                    let (mut sum, mut n) = (0.0, 0usize);
                    for o in 0..frames - k {
                        if let (Some(p), Some(q)) = (at(&track[o], a), at(&track[o + k], a)) {
                            sum += displacement2(p, q);
                            n += 1;
                        }
                    }
                    (n > 0).then(|| (k as f64 * dt_frame, sum / n as f64))
                })
                .unzip();
            let slope = linear_fit(&t, &m).map_or(f64::NAN, |(slope, _)| slope / (4.0 * d0));
            let ratio = if t.is_empty() {
                f64::NAN
            } else {
                t.iter()
                    .zip(&m)
                    .map(|(t, m)| m / (4.0 * d0 * t))
                    .sum::<f64>()
                    / t.len() as f64
            };
            (slope, ratio)
        })
        .collect()
}

/// Per cell, the paper's estimator from one origin: the slope of `|r(t0 + lag) - r(t0)|^2`
/// over the lags of `window`, divided by 4 D0 (NaN where the cell is absent at t0 or lives
/// across fewer than two of the lags). Their mean over cells is [`paper_diffusivity`] in a
/// tissue whose cells all live through the run.
#[must_use]
pub fn per_cell_paper(
    track: &[Vec<(f64, f64)>],
    dt_frame: f64,
    window: (f64, f64),
    d0: f64,
) -> Vec<f64> {
    let cells = track.iter().map(Vec::len).max().unwrap_or(0);
    let Some(first) = track.first() else {
        return Vec::new();
    };
    (0..cells)
        .map(|a| {
            let Some(p) = at(first, a) else {
                return f64::NAN;
            };
            let (t, m): (Vec<f64>, Vec<f64>) = (1..track.len())
                .map(|k| (k, k as f64 * dt_frame))
                .filter(|(_, t)| *t >= window.0 && *t <= window.1)
                .filter_map(|(k, t)| at(&track[k], a).map(|q| (t, displacement2(p, q))))
                .unzip();
            linear_fit(&t, &m).map_or(f64::NAN, |(slope, _)| slope / (4.0 * d0))
        })
        .collect()
}

/// The standard error of the mean over cells of `values` (NaN ones skipped), cells taken as
/// independent: `sd / sqrt(n)`. `None` with fewer than two values.
#[must_use]
pub fn standard_error_over_cells(values: &[f64]) -> Option<f64> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n < 2 {
        return None;
    }
    let m = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    Some((var / n as f64).sqrt())
}

/// Path length of every cell's centre along a track: the sum of its moves between consecutive
/// frames in which it is present.
#[must_use]
pub fn path_lengths(track: &[Vec<(f64, f64)>]) -> Vec<f64> {
    let mut path = vec![0.0; track.iter().map(Vec::len).max().unwrap_or(0)];
    for w in track.windows(2) {
        for (a, p) in path.iter_mut().enumerate() {
            if let (Some(u), Some(v)) = (at(&w[0], a), at(&w[1], a)) {
                *p += (v.0 - u.0).hypot(v.1 - u.1);
            }
        }
    }
    path
}

/// The lag with the largest alpha2 (the paper's dt*), if any.
#[must_use]
pub fn alpha2_peak(stats: &[LagStats]) -> Option<usize> {
    stats
        .iter()
        .filter(|s| s.samples > 0)
        .max_by(|a, b| a.alpha2.total_cmp(&b.alpha2))
        .map(|s| s.lag)
}

/// Least-squares line `y = slope x + intercept`; `None` with fewer than two distinct x.
#[must_use]
pub fn linear_fit(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    let n = x.len().min(y.len());
    if n < 2 {
        return None;
    }
    let mx = x[..n].iter().sum::<f64>() / n as f64;
    let my = y[..n].iter().sum::<f64>() / n as f64;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for i in 0..n {
        sxx += (x[i] - mx) * (x[i] - mx);
        sxy += (x[i] - mx) * (y[i] - my);
    }
    (sxx > 0.0).then(|| (sxy / sxx, my - sxy / sxx * mx))
}

/// The paper's effective diffusivity `D_eff = MSD(dt) / (4 D0 dt)`, averaged over the lags with
/// `window.0 <= time <= window.1` (`docs/model.md` 5; `dt_frame` is the time between frames).
/// Always positive: a caged tissue's plateau gives a small value that falls as `1 / dt`.
#[must_use]
pub fn effective_diffusivity(
    stats: &[LagStats],
    dt_frame: f64,
    window: (f64, f64),
    d0: f64,
) -> Option<f64> {
    let ratios: Vec<f64> = stats
        .iter()
        .map(|s| (s.lag as f64 * dt_frame, s.msd))
        .filter(|(t, m)| *t > 0.0 && *t >= window.0 && *t <= window.1 && m.is_finite())
        .map(|(t, m)| m / (4.0 * d0 * t))
        .collect();
    (!ratios.is_empty()).then(|| ratios.iter().sum::<f64>() / ratios.len() as f64)
}

/// The second estimate, `slope / (4 D0)` of MSD against time over the same lags: equal to
/// [`effective_diffusivity`] for a diffusive tissue, near zero (and of either sign, on a noisy
/// plateau) for a caged one.
#[must_use]
pub fn effective_diffusivity_slope(
    stats: &[LagStats],
    dt_frame: f64,
    window: (f64, f64),
    d0: f64,
) -> Option<f64> {
    let (t, m): (Vec<f64>, Vec<f64>) = stats
        .iter()
        .map(|s| (s.lag as f64 * dt_frame, s.msd))
        .filter(|(t, m)| *t >= window.0 && *t <= window.1 && m.is_finite())
        .unzip();
    linear_fit(&t, &m).map(|(slope, _)| slope / (4.0 * d0))
}

/// The fewest independent time origins (the run's span over a lag) at which an MSD exponent is
/// reported without a note: below it, `beta` over the window says how few it has.
pub const BETA_MIN_ORIGINS: f64 = 4.0;

/// The paper's fit window for D_eff, as times: lags of 5e6 to 1e7 iterations at its
/// dt = 0.001 (SI IV B), so the same physical lags at any dt.
pub const PAPER_WINDOW: (f64, f64) = (5000.0, 10000.0);

/// The longest lag a run must reach for the paper's estimator: the paper's own, 1e7 active
/// iterations from t0 = 1e5 (9.9e6 iterations at dt = 0.001). Its MSD from t0 cannot reach the
/// window's nominal end of 1e7, so the window is cut at the longest lag.
pub const PAPER_REACH: f64 = 9900.0;

/// The paper's window cut at the longest lag `max_lag` (a time), or `None` when the run is
/// shorter than [`PAPER_REACH`].
#[must_use]
pub fn paper_window(max_lag: f64) -> Option<(f64, f64)> {
    // A thousandth of a frame's slack for lags built from frame counts times dt.
    (max_lag >= PAPER_REACH * (1.0 - 1e-9)).then(|| (PAPER_WINDOW.0, PAPER_WINDOW.1.min(max_lag)))
}

/// The fit window of the ratio, its slope and beta, as lag times: the paper's
/// [`PAPER_WINDOW`] when the lags reach its end (`max_lag`, a time), else the last half of the
/// lags. In time units, so a run at another dt fits the same physical lags.
#[must_use]
pub fn fit_window(max_lag: f64) -> (f64, f64) {
    if max_lag >= PAPER_WINDOW.1 {
        PAPER_WINDOW
    } else {
        (0.5 * max_lag, max_lag)
    }
}

/// The paper's estimator of D_eff: the slope of the single-origin MSD from t0 (`from_reference`)
/// over the paper's window, divided by 4 D0 (SI IV B). `None` when the run does not reach
/// [`PAPER_REACH`].
#[must_use]
pub fn paper_diffusivity(single: &[LagStats], dt_frame: f64, d0: f64) -> Option<f64> {
    let max_lag = single.last().map_or(0.0, |s| s.lag as f64 * dt_frame);
    let window = paper_window(max_lag)?;
    effective_diffusivity_slope(single, dt_frame, window, d0)
}

/// MSD exponent `beta` from a log-log fit over lags with `window.0 <= time <= window.1`.
#[must_use]
pub fn msd_exponent(stats: &[LagStats], dt_frame: f64, window: (f64, f64)) -> Option<f64> {
    let (t, m): (Vec<f64>, Vec<f64>) = stats
        .iter()
        .map(|s| (s.lag as f64 * dt_frame, s.msd))
        .filter(|(t, m)| *t >= window.0 && *t <= window.1 && *m > 0.0)
        .map(|(t, m)| (t.ln(), m.ln()))
        .unzip();
    linear_fit(&t, &m).map(|(slope, _)| slope)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    /// Brownian tracks with diffusion constant `d`, frame spacing `dt`.
    fn brownian(cells: usize, frames: usize, d: f64, dt: f64, seed: u64) -> Vec<Vec<(f64, f64)>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let s = (2.0 * d * dt).sqrt();
        let mut track = vec![vec![(0.0, 0.0); cells]];
        for _ in 1..frames {
            let prev = track.last().cloned().unwrap_or_default();
            let next = prev
                .iter()
                .map(|&(x, y)| {
                    let gx: f64 = StandardNormal.sample(&mut rng);
                    let gy: f64 = StandardNormal.sample(&mut rng);
                    (x + s * gx, y + s * gy)
                })
                .collect();
            track.push(next);
        }
        track
    }

    /// Brownian motion: MSD = 4 D t within 6% (5000 cells, seed fixed; |dr|^2 is exponential in
    /// 2D, so the single-origin standard error is 1/sqrt(5000) = 1.4%), alpha2 within 0.1 of zero,
    /// D_eff = 1 with D0 = D, beta = 1.
    #[test]
    fn brownian_tracks_give_4dt_and_gaussian_displacements() {
        let (d, dt) = (0.3, 0.5);
        let track = brownian(5000, 60, d, dt, 7);
        for s in [from_reference(&track, 0), time_averaged(&track, 0)] {
            for st in s.iter().filter(|st| st.lag <= 50) {
                let expected = 4.0 * d * st.lag as f64 * dt;
                assert!(
                    (st.msd - expected).abs() < 0.06 * expected,
                    "lag {}: {} vs {expected}",
                    st.lag,
                    st.msd
                );
                assert!(
                    st.alpha2.abs() < 0.1,
                    "lag {}: alpha2 {}",
                    st.lag,
                    st.alpha2
                );
            }
        }
        let ta = time_averaged(&track, 0);
        let deff = effective_diffusivity(&ta, dt, (5.0, 25.0), d).unwrap();
        assert!((deff - 1.0).abs() < 0.05, "{deff}");
        let slope = effective_diffusivity_slope(&ta, dt, (5.0, 25.0), d).unwrap();
        assert!((slope - 1.0).abs() < 0.05, "{slope}");
        let beta = msd_exponent(&ta, dt, (5.0, 25.0)).unwrap();
        assert!((beta - 1.0).abs() < 0.05, "{beta}");
    }

    /// Each cell's share averages to the tissue's estimate (all cells live through the track),
    /// and for independent cells the standard error over cells is the spread of the estimate
    /// between independent tissues: over 60 tissues of 100 Brownian cells, the mean standard
    /// error is within 25% of the between-tissue standard deviation, for both estimators.
    #[test]
    fn the_error_over_cells_is_the_spread_between_independent_tissues() {
        let (d, dt, window) = (0.3, 0.5, (5.0, 25.0));
        let (mut ratio, mut paper, mut se_ratio, mut se_paper) = (vec![], vec![], vec![], vec![]);
        for seed in 0..60 {
            let track = brownian(100, 60, d, dt, 100 + seed);
            let ta = time_averaged(&track, 0);
            let cells = per_cell_window(&track, dt, window, d);
            let shares: Vec<f64> = cells.iter().map(|c| c.1).collect();
            let tissue = effective_diffusivity(&ta, dt, window, d).unwrap();
            let mean = shares.iter().sum::<f64>() / shares.len() as f64;
            assert!((mean - tissue).abs() < 1e-12 * tissue, "{mean} vs {tissue}");
            let one = per_cell_paper(&track, dt, window, d);
            let single = from_reference(&track, 0);
            let tissue_paper = effective_diffusivity_slope(&single, dt, window, d).unwrap();
            let mean_paper = one.iter().sum::<f64>() / one.len() as f64;
            assert!(
                (mean_paper - tissue_paper).abs() < 1e-9,
                "{mean_paper} vs {tissue_paper}"
            );
            ratio.push(tissue);
            paper.push(tissue_paper);
            se_ratio.push(standard_error_over_cells(&shares).unwrap());
            se_paper.push(standard_error_over_cells(&one).unwrap());
        }
        let sd = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        };
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        for (name, values, ses) in [("ratio", &ratio, &se_ratio), ("paper", &paper, &se_paper)] {
            let (spread, se) = (sd(values), mean(ses));
            assert!(
                (se / spread - 1.0).abs() < 0.25,
                "{name}: se {se} vs spread {spread}"
            );
        }
    }

    /// A mixture of fast and slow cells is non-Gaussian: alpha2 = <D^2>/<D>^2 - 1 at every lag
    /// (here D = 0.1 and 0.9 in equal numbers: 0.64), and clearly above the Brownian value.
    #[test]
    fn a_mixture_of_diffusivities_has_the_expected_alpha2() {
        let slow = brownian(400, 60, 0.1, 1.0, 1);
        let fast = brownian(400, 60, 0.9, 1.0, 2);
        let track: Vec<Vec<(f64, f64)>> = slow
            .iter()
            .zip(&fast)
            .map(|(a, b)| a.iter().chain(b).copied().collect())
            .collect();
        let s = time_averaged(&track, 0);
        let a2 = s[9].alpha2;
        assert!((a2 - 0.64).abs() < 0.1, "{a2}");
        assert!(alpha2_peak(&s).is_some());
    }

    /// A caged track, MSD = m (1 - exp(-t / tau)): the ratio is the mean of MSD / (4 D0 t) over
    /// the window (here a plateau, so m / (4 D0) times the mean of 1 / t), always positive; the
    /// slope is near zero.
    #[test]
    fn a_plateau_gives_a_small_positive_ratio_and_a_vanishing_slope() {
        let (m, tau, d0, dt) = (1.6, 2.0, 0.64, 1.0);
        let stats: Vec<LagStats> = (1..=400)
            .map(|k| LagStats {
                lag: k,
                msd: m * (1.0 - (-(k as f64) * dt / tau).exp()),
                alpha2: 0.0,
                samples: 1,
            })
            .collect();
        let window = (200.0, 400.0);
        let ratio = effective_diffusivity(&stats, dt, window, d0).unwrap();
        let expected: f64 = (200..=400).map(|k| m / (4.0 * d0 * k as f64)).sum::<f64>() / 201.0;
        assert!(
            (ratio - expected).abs() < 1e-12 * expected,
            "{ratio} {expected}"
        );
        assert!(ratio > 0.0 && ratio < 0.004);
        let slope = effective_diffusivity_slope(&stats, dt, window, d0).unwrap();
        assert!(slope.abs() < 1e-12, "{slope}");
        assert!(effective_diffusivity(&stats, dt, (500.0, 600.0), d0).is_none());
    }

    /// An MSD that is caged up to 5000 and diffusive after: the paper's estimator sees only the
    /// diffusive part (slope 4 D0 x 0.01 gives 0.01); a run that stops short of the paper's
    /// reach gets no paper estimate.
    #[test]
    fn the_paper_estimator_fits_the_window_of_the_paper_only() {
        let (d0, dt_frame) = (0.64, 5.0);
        let msd = |t: f64| {
            if t < 5000.0 {
                t.sqrt()
            } else {
                5000f64.sqrt() + 4.0 * d0 * 0.01 * (t - 5000.0)
            }
        };
        let track = |frames: usize| -> Vec<LagStats> {
            (1..frames)
                .map(|k| LagStats {
                    lag: k,
                    msd: msd(k as f64 * dt_frame),
                    alpha2: 0.0,
                    samples: 1,
                })
                .collect()
        };
        // 1e7 active steps at dt 0.001 from t0 = 1e5, frames every 5000 steps: 1981 frames.
        let paper = track(1981);
        let d = paper_diffusivity(&paper, dt_frame, d0).unwrap();
        assert!((d - 0.01).abs() < 1e-12, "{d}");
        assert_eq!(paper_window(9900.0), Some((5000.0, 9900.0)));
        // The fit window is physical: the paper's 5000-10000 time units (not 5e6-1e7 steps of
        // whatever dt the run has) once the lags reach 10000, the last half before.
        assert_eq!(fit_window(12_000.0), (5000.0, 10000.0));
        assert_eq!(fit_window(10_000.0), (5000.0, 10000.0));
        assert_eq!(fit_window(9900.0), (4950.0, 9900.0));
        assert_eq!(fit_window(1900.0), (950.0, 1900.0));
        assert!(paper_diffusivity(&track(1900), dt_frame, d0).is_none());
        assert!(paper_window(9800.0).is_none());
    }

    /// `track` with each cell present only over a random interval of frames (NaN elsewhere),
    /// and rows before the last cell's birth often cut short of it, as a changing tissue's.
    fn with_lifetimes(track: &[Vec<(f64, f64)>], seed: u64) -> Vec<Vec<(f64, f64)>> {
        use rand::RngExt;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (frames, cells) = (track.len(), track[0].len());
        let life: Vec<(usize, usize)> = (0..cells)
            .map(|_| {
                let a = rng.random_range(0..frames);
                let b = rng.random_range(0..frames);
                (a.min(b), a.max(b))
            })
            .collect();
        (0..frames)
            .map(|t| {
                let mut row: Vec<(f64, f64)> = (0..cells)
                    .map(|a| {
                        if (life[a].0..=life[a].1).contains(&t) {
                            track[t][a]
                        } else {
                            (f64::NAN, f64::NAN)
                        }
                    })
                    .collect();
                // The last cell is absent before its birth: a row may leave it out.
                if t % 3 == 0 && t < life[cells - 1].0 {
                    row.pop();
                }
                row
            })
            .collect()
    }

    /// The same averages written out pair by pair over the cells present at both ends.
    fn brute_force(track: &[Vec<(f64, f64)>], lag: usize, origins: &[usize]) -> (f64, usize) {
        let mut d2 = Vec::new();
        for &o in origins.iter().filter(|&&o| o + lag < track.len()) {
            for a in 0..track[o].len() {
                let (Some(p), Some(q)) = (at(&track[o], a), at(&track[o + lag], a)) else {
                    continue;
                };
                d2.push((q.0 - p.0).powi(2) + (q.1 - p.1).powi(2));
            }
        }
        (d2.iter().sum::<f64>() / d2.len() as f64, d2.len())
    }

    /// With cells present over random intervals, every average runs over exactly the cells
    /// present at both ends of each displacement (against the pair-by-pair sums, to 1e-12), a
    /// lag nobody lives across gives no estimate, and the fits skip it.
    #[test]
    fn averages_run_over_the_cells_present_across_each_lag() {
        let track = with_lifetimes(&brownian(40, 30, 0.3, 0.5, 3), 11);
        let all: Vec<usize> = (0..track.len()).collect();
        for s in time_averaged(&track, 0) {
            let (m, n) = brute_force(&track, s.lag, &all);
            assert_eq!(s.samples, n, "lag {}", s.lag);
            if n > 0 {
                assert!((s.msd - m).abs() <= 1e-12 * m, "lag {}", s.lag);
            } else {
                assert!(s.msd.is_nan());
            }
        }
        for s in from_reference(&track, 4) {
            let (m, n) = brute_force(&track, s.lag, &[4]);
            assert_eq!(s.samples, n, "lag {}", s.lag);
            assert!(n == 0 && s.msd.is_nan() || (s.msd - m).abs() <= 1e-12 * m);
        }
        let d = per_cell_diffusivity(&track, 0.5, (1.0, 5.0), 0.3);
        assert_eq!(d.len(), 40);
        for (a, &da) in d.iter().enumerate() {
            let lags: Vec<(f64, f64)> = (2..=10)
                .filter_map(|k| {
                    let one: Vec<Vec<(f64, f64)>> = track
                        .iter()
                        .map(|r| vec![at(r, a).unwrap_or((f64::NAN, f64::NAN))])
                        .collect();
                    let (m, n) = brute_force(&one, k, &all);
                    (n > 0).then_some((k as f64 * 0.5, m))
                })
                .collect();
            let (t, m): (Vec<f64>, Vec<f64>) = lags.into_iter().unzip();
            match linear_fit(&t, &m) {
                Some((slope, _)) => {
                    let want = slope / (4.0 * 0.3);
                    assert!((da - want).abs() <= 1e-9 * want.abs().max(1e-9), "cell {a}");
                }
                None => assert!(da.is_nan(), "cell {a}"),
            }
        }
        let path = path_lengths(&track);
        for (a, &p) in path.iter().enumerate() {
            let want: f64 = track
                .windows(2)
                .filter_map(|w| Some((at(&w[0], a)?, at(&w[1], a)?)))
                .map(|(u, v)| (v.0 - u.0).hypot(v.1 - u.1))
                .sum();
            assert!((p - want).abs() <= 1e-12 * want.max(1.0), "cell {a}");
        }
        let mut none = track.clone();
        for r in none.iter_mut().skip(1) {
            r.iter_mut().for_each(|p| *p = (f64::NAN, f64::NAN));
        }
        let single = from_reference(&none, 0);
        assert!(single.iter().all(|s| s.samples == 0));
        assert_eq!(alpha2_peak(&single), None);
        assert_eq!(effective_diffusivity(&single, 0.5, (0.0, 100.0), 0.3), None);
    }

    /// Births and deaths do not bias the MSD of Brownian cells: 4 D t within 6% (5000 cells
    /// living random intervals of 60 frames, seeds fixed). Up to lag 10 about 3500 cells live
    /// across each lag, with a few independent windows each: a standard error near 1.5%.
    #[test]
    fn brownian_cells_that_come_and_go_still_give_4dt() {
        let (d, dt) = (0.3, 0.5);
        let track = with_lifetimes(&brownian(5000, 60, d, dt, 7), 5);
        for st in time_averaged(&track, 0).iter().filter(|s| s.lag <= 10) {
            let expected = 4.0 * d * st.lag as f64 * dt;
            assert!(
                (st.msd - expected).abs() < 0.06 * expected,
                "lag {}: {} vs {expected}",
                st.lag,
                st.msd
            );
        }
    }

    #[test]
    fn linear_fit_is_exact_on_a_line() {
        let x = [1.0, 2.0, 3.0, 5.0];
        let y: Vec<f64> = x.iter().map(|v| 2.5 * v - 1.0).collect();
        let (m, c) = linear_fit(&x, &y).unwrap();
        assert!((m - 2.5).abs() < 1e-12 && (c + 1.0).abs() < 1e-12);
        assert!(linear_fit(&[1.0, 1.0], &[0.0, 1.0]).is_none());
    }
}
