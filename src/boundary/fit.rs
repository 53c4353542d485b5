//! The crossing's estimate from finished runs: a local weighted line through the transformed
//! observable with a between-run variance estimated from the data, and Fieller's interval for
//! the root (`docs/model.md`, "Locating the phase line").
//!
//! Each run `i` gives an axis value `x_i`, an observable `D_i` and its own standard error
//! `s_i` (possibly unknown: 0 or NaN). On the transformed scales `u = log10 x` (or `x`) and
//! `y = asinh(D / (threshold / 100))` (log-like near and above the threshold, linear through zero
//! so that the paper's slope estimator, which can be negative in a solid, keeps its sign), the
//! model near the line is `y_i = a + b (u_i - u_c) + e_i` with `e_i ~ N(0, s_i^2 + tau^2)`:
//! `tau^2`, the scatter between independent runs beyond their own errors, is found by Paule and
//! Mandel's moment equation, and the line's covariance is used with Student's t on `n - 2`
//! degrees of freedom. The crossing is the root of `a + b v = y_t`; Fieller's interval for it is
//! exact for this model and says "unbounded" when the slope is not resolved.

use statrs::distribution::{ContinuousCDF, StudentsT};

/// One finished run as the fit sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// The axis value (untransformed).
    pub x: f64,
    /// The observable (D_eff by the chosen estimator).
    pub value: f64,
    /// The run's own standard error of `value`; 0 or NaN when unknown.
    pub se: f64,
}

/// The axis's scale.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Scale {
    /// Searched and fitted in `log10 x` (the default; the bracket must be positive).
    #[default]
    Log,
    /// Searched and fitted in `x`.
    Linear,
}

impl Scale {
    /// The axis value on the fit's scale.
    #[must_use]
    pub fn to_u(self, x: f64) -> f64 {
        match self {
            Self::Log => x.log10(),
            Self::Linear => x,
        }
    }

    /// Back from the fit's scale.
    #[must_use]
    pub fn to_x(self, u: f64) -> f64 {
        match self {
            Self::Log => 10f64.powf(u),
            Self::Linear => u,
        }
    }

    /// `log` or `linear`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Log => "log",
            Self::Linear => "linear",
        }
    }
}

/// The observable's transform: `asinh(D / (threshold / 100))`.
#[must_use]
pub fn transform(value: f64, threshold: f64) -> f64 {
    (value / (0.01 * threshold)).asinh()
}

/// A standard error carried through [`transform`] (first order).
#[must_use]
pub fn transform_se(value: f64, se: f64, threshold: f64) -> f64 {
    let s = 0.01 * threshold;
    if se.is_finite() && se > 0.0 {
        se / value.hypot(s)
    } else {
        0.0
    }
}

/// A weighted line through points `(v, y)` with known variances plus a fitted `tau^2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    /// Intercept at `v = 0`.
    pub a: f64,
    /// Slope.
    pub b: f64,
    /// Covariance of (a, b): `[[aa, ab], [ab, bb]]`.
    pub cov: [f64; 3],
    /// The between-run variance found.
    pub tau2: f64,
    /// Number of points.
    pub n: usize,
}

fn weighted_line(v: &[f64], y: &[f64], var: &[f64], tau2: f64) -> Option<(Line, f64)> {
    let (mut sw, mut swv, mut swy, mut swvv, mut swvy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..v.len() {
        let w = 1.0 / (var[i] + tau2);
        sw += w;
        swv += w * v[i];
        swy += w * y[i];
        swvv += w * v[i] * v[i];
        swvy += w * v[i] * y[i];
    }
    let det = sw * swvv - swv * swv;
    if det.is_nan() || det <= 0.0 || !det.is_finite() {
        return None;
    }
    let b = (sw * swvy - swv * swy) / det;
    let a = (swy - b * swv) / sw;
    let q: f64 = (0..v.len())
        .map(|i| (y[i] - a - b * v[i]).powi(2) / (var[i] + tau2))
        .sum();
    let cov = [swvv / det, -swv / det, sw / det];
    Some((
        Line {
            a,
            b,
            cov,
            tau2,
            n: v.len(),
        },
        q,
    ))
}

/// The line with `tau^2` from Paule and Mandel's equation `Q(tau^2) = n - 2` (zero when the
/// runs' own errors already explain the scatter). `None` with fewer than three points or two
/// distinct `v`.
#[must_use]
pub fn fit_line(v: &[f64], y: &[f64], var: &[f64]) -> Option<Line> {
    let n = v.len();
    if n < 3 {
        return None;
    }
    let dof = (n - 2) as f64;
    // With every run's own error known, tau^2 = 0 may already explain the scatter; a run
    // without one needs tau^2 > 0.
    if var.iter().all(|&s| s > 0.0)
        && let Some((line0, q0)) = weighted_line(v, y, var, 0.0)
        && q0 <= dof
    {
        return Some(line0);
    }
    // Q falls monotonically in tau^2; bracket and bisect on a log scale.
    let spread = {
        let m = y.iter().sum::<f64>() / n as f64;
        y.iter().map(|t| (t - m).powi(2)).sum::<f64>() / n as f64
    };
    let mut hi = spread.max(1e-12);
    while weighted_line(v, y, var, hi).is_some_and(|(_, q)| q > dof) {
        hi *= 4.0;
        if hi > 1e12 {
            return None;
        }
    }
    let mut lo = 0.0f64;
    for _ in 0..100 {
        let mid = if lo == 0.0 {
            hi * 1e-6
        } else {
            (lo * hi).sqrt()
        };
        match weighted_line(v, y, var, mid) {
            Some((_, q)) if q > dof => lo = mid,
            _ => hi = mid,
        }
        if lo > 0.0 && hi / lo < 1.0 + 1e-9 {
            break;
        }
    }
    weighted_line(v, y, var, hi).map(|(l, _)| l)
}

/// Student's t quantile at probability `p` with `dof` degrees of freedom.
#[must_use]
pub fn t_quantile(p: f64, dof: f64) -> f64 {
    StudentsT::new(0.0, 1.0, dof).map_or(f64::INFINITY, |t| t.inverse_cdf(p))
}

/// A two-sided Student-t interval for the mean of `values` at `level` (e.g. 0.95): (mean, low,
/// high); `None` with fewer than two values.
#[must_use]
pub fn t_interval(values: &[f64], level: f64) -> Option<(f64, f64, f64)> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let m = values.iter().sum::<f64>() / n as f64;
    let var = values.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    let h = t_quantile(0.5 + level / 2.0, (n - 1) as f64) * (var / n as f64).sqrt();
    Some((m, m - h, m + h))
}

/// Fieller's interval for the root of `a + b v = y_t` at two-sided `level`, on the fit's scale:
/// `Some((v_hat, low, high))`, or `None` when the slope is not resolved at that level (the
/// interval is then unbounded).
#[must_use]
pub fn fieller(line: &Line, y_t: f64, level: f64) -> Option<(f64, f64, f64)> {
    if line.n < 3 || line.b == 0.0 {
        return None;
    }
    let t = t_quantile(0.5 + level / 2.0, (line.n - 2) as f64);
    let t2 = t * t;
    let [vaa, vab, vbb] = line.cov;
    let c = line.a - y_t;
    let a2 = line.b * line.b - t2 * vbb;
    if a2 <= 0.0 {
        return None;
    }
    let b1 = c * line.b - t2 * vab;
    let c0 = c * c - t2 * vaa;
    let disc = (b1 * b1 - a2 * c0).max(0.0);
    let r = disc.sqrt();
    let (lo, hi) = ((-b1 - r) / a2, (-b1 + r) / a2);
    Some((-c / line.b, lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exact_line_is_fitted_exactly_with_zero_tau() {
        let v = [-1.0, 0.0, 1.0, 2.0];
        let y: Vec<f64> = v.iter().map(|x| 3.0 - 2.0 * x).collect();
        let var = [0.01; 4];
        let l = fit_line(&v, &y, &var).unwrap();
        assert!((l.a - 3.0).abs() < 1e-12 && (l.b + 2.0).abs() < 1e-12);
        assert_eq!(l.tau2, 0.0);
        let (root, lo, hi) = fieller(&l, 0.0, 0.9).unwrap();
        assert!((root - 1.5).abs() < 1e-12);
        assert!(lo < 1.5 && hi > 1.5);
    }

    #[test]
    fn tau_absorbs_scatter_the_errors_do_not_explain() {
        // Residuals of +-1 with stated errors of 0.01: tau^2 must take Q to n - 2.
        let v = [0.0, 0.0, 1.0, 1.0, 2.0, 2.0];
        let y = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0];
        let var = [1e-4; 6];
        let l = fit_line(&v, &y, &var).unwrap();
        let q: f64 = (0..6)
            .map(|i| (y[i] - l.a - l.b * v[i]).powi(2) / (var[i] + l.tau2))
            .sum();
        assert!((q - 4.0).abs() < 1e-6, "Q = {q}");
        // Without stated errors tau^2 is the residual variance, RSS / (n - 2).
        let l0 = fit_line(&v, &y, &[0.0; 6]).unwrap();
        assert!((l0.tau2 - 6.0 / 4.0).abs() < 1e-6, "{}", l0.tau2);
    }

    #[test]
    fn an_unresolved_slope_gives_no_bounded_interval() {
        let v = [0.0, 1.0, 2.0];
        let y = [0.0, 1.0, -0.5];
        assert!(
            fit_line(&v, &y, &[0.0; 3])
                .and_then(|l| fieller(&l, 0.2, 0.9))
                .is_none()
        );
    }

    #[test]
    fn t_intervals_use_n_minus_one_degrees_of_freedom() {
        assert!((t_quantile(0.975, 1.0) - 12.7062).abs() < 1e-3);
        assert!((t_quantile(0.975, 4.0) - 2.7764).abs() < 1e-3);
        let (m, lo, hi) = t_interval(&[1.0, 3.0], 0.95).unwrap();
        assert!((m - 2.0).abs() < 1e-12 && (hi - m - 12.7062).abs() < 1e-3 && lo < -10.0);
    }
}
