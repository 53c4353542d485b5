//! Mean-square displacement, the non-Gaussian parameter and the fits built on them.
//!
//! A track is `frames x cells` unwrapped cell centres sampled at equally spaced times.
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

/// MSD and alpha2 for lags `1 ..` from the single reference frame `t0`.
#[must_use]
pub fn from_reference(track: &[Vec<(f64, f64)>], t0: usize) -> Vec<LagStats> {
    (t0 + 1..track.len())
        .map(|t| {
            let (mut s2, mut s4) = (0.0, 0.0);
            for (a, b) in track[t0].iter().zip(&track[t]) {
                let d2 = displacement2(*a, *b);
                s2 += d2;
                s4 += d2 * d2;
            }
            stats(t - t0, s2, s4, track[t0].len())
        })
        .collect()
}

/// MSD and alpha2 for lags `1 ..`, averaged over all time origins from `t0` on.
#[must_use]
pub fn time_averaged(track: &[Vec<(f64, f64)>], t0: usize) -> Vec<LagStats> {
    let frames = track.len();
    (1..frames.saturating_sub(t0))
        .map(|lag| {
            let (mut s2, mut s4, mut n) = (0.0, 0.0, 0usize);
            for origin in t0..frames - lag {
                for (a, b) in track[origin].iter().zip(&track[origin + lag]) {
                    let d2 = displacement2(*a, *b);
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
/// `window.0 <= time <= window.1` (all time origins from `t0` = frame 0 on).
#[must_use]
pub fn per_cell_diffusivity(
    track: &[Vec<(f64, f64)>],
    dt_frame: f64,
    window: (f64, f64),
    d0: f64,
) -> Vec<f64> {
    let frames = track.len();
    let cells = track.first().map_or(0, Vec::len);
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
                .map(|&k| {
                    let sum: f64 = (0..frames - k)
                        .map(|o| displacement2(track[o][a], track[o + k][a]))
                        .sum();
                    (k as f64 * dt_frame, sum / (frames - k) as f64)
                })
                .unzip();
            linear_fit(&t, &m).map_or(f64::NAN, |(slope, _)| slope / (4.0 * d0))
        })
        .collect()
}

/// Path length of every cell's centre along a track: the sum of its moves between consecutive
/// frames.
#[must_use]
pub fn path_lengths(track: &[Vec<(f64, f64)>]) -> Vec<f64> {
    let mut path = vec![0.0; track.first().map_or(0, Vec::len)];
    for w in track.windows(2) {
        for (a, p) in path.iter_mut().enumerate() {
            *p += (w[1][a].0 - w[0][a].0).hypot(w[1][a].1 - w[0][a].1);
        }
    }
    path
}

/// The lag with the largest alpha2 (the paper's dt*), if any.
#[must_use]
pub fn alpha2_peak(stats: &[LagStats]) -> Option<usize> {
    stats
        .iter()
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
        .filter(|(t, _)| *t > 0.0 && *t >= window.0 && *t <= window.1)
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
        .filter(|(t, _)| *t >= window.0 && *t <= window.1)
        .unzip();
    linear_fit(&t, &m).map(|(slope, _)| slope / (4.0 * d0))
}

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
        assert!(paper_diffusivity(&track(1900), dt_frame, d0).is_none());
        assert!(paper_window(9800.0).is_none());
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
