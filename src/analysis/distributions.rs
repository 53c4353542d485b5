//! Distributions: the k-gamma fit of normalised cell areas and histograms.

/// Maximum-likelihood shape `k` of the k-gamma distribution `(k^k / Gamma(k)) x^(k-1) exp(-k x)`
/// (mean 1) for samples `x` (normalised by their mean here). The likelihood equation
/// `ln k - digamma(k) = -<ln x>` has a left side decreasing from infinity to 0, so it is solved by
/// bisection on ln k. `None` for fewer than two positive samples or identical samples.
#[must_use]
pub fn fit_k_gamma(x: &[f64]) -> Option<f64> {
    let pos: Vec<f64> = x
        .iter()
        .copied()
        .filter(|v| *v > 0.0 && v.is_finite())
        .collect();
    if pos.len() < 2 {
        return None;
    }
    let mean = pos.iter().sum::<f64>() / pos.len() as f64;
    let s = -pos.iter().map(|v| (v / mean).ln()).sum::<f64>() / pos.len() as f64;
    if s <= 1e-14 {
        return None;
    }
    let f = |k: f64| k.ln() - statrs::function::gamma::digamma(k) - s;
    let (mut lo, mut hi) = (-20.0f64, 30.0f64); // ln k
    if f(lo.exp()) < 0.0 || f(hi.exp()) > 0.0 {
        return None;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid.exp()) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some((0.5 * (lo + hi)).exp())
}

/// Normalised histogram (a probability density) of `x` over `bins` equal bins on `[lo, hi)`;
/// values outside are counted in no bin but in the normalisation.
#[must_use]
pub fn density(x: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<f64> {
    let mut h = vec![0.0; bins];
    let w = (hi - lo) / bins as f64;
    for &v in x {
        if v >= lo && v < hi {
            h[(((v - lo) / w) as usize).min(bins - 1)] += 1.0;
        }
    }
    let n = x.len().max(1) as f64;
    for c in &mut h {
        *c /= n * w;
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Gamma};

    /// Synthetic gamma samples: the fit recovers k within 5% for small and large k (20,000
    /// samples, seed fixed; the MLE's relative standard error is about 1% here).
    #[test]
    fn k_gamma_fit_recovers_k_from_synthetic_samples() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for k in [1.5, 3.5, 9.0] {
            let g = Gamma::new(k, 2.0 / k).unwrap(); // mean 2: the fit normalises
            let x: Vec<f64> = (0..20_000).map(|_| g.sample(&mut rng)).collect();
            let fit = fit_k_gamma(&x).unwrap();
            assert!((fit - k).abs() < 0.05 * k, "k = {k}: fitted {fit}");
        }
        assert!(fit_k_gamma(&[1.0, 1.0, 1.0]).is_none());
        assert!(fit_k_gamma(&[1.0]).is_none());
    }

    #[test]
    fn density_integrates_to_the_fraction_inside() {
        let x: Vec<f64> = (0..1000).map(|i| i as f64 / 1000.0).collect();
        let h = density(&x, 0.0, 0.5, 10);
        let total: f64 = h.iter().map(|v| v * 0.05).sum();
        assert!((total - 0.5).abs() < 1e-12);
    }
}
