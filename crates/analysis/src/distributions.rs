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

/// A histogram filled sample by sample (for distributions over many frames that are not kept).
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    /// Lower edge of the first bin.
    pub lo: f64,
    /// Upper edge of the last bin.
    pub hi: f64,
    counts: Vec<u64>,
    total: u64,
}

impl Histogram {
    /// `bins` equal bins on `[lo, hi)`.
    #[must_use]
    pub fn new(lo: f64, hi: f64, bins: usize) -> Self {
        Self {
            lo,
            hi,
            counts: vec![0; bins.max(1)],
            total: 0,
        }
    }

    /// Counts `v` (outside the range: in the normalisation only).
    pub fn add(&mut self, v: f64) {
        self.total += 1;
        let bins = self.counts.len();
        if v >= self.lo && v < self.hi {
            let w = (self.hi - self.lo) / bins as f64;
            self.counts[(((v - self.lo) / w) as usize).min(bins - 1)] += 1;
        }
    }

    /// Samples counted, inside the range or not.
    #[must_use]
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Bin edges `(low, high)`.
    #[must_use]
    pub fn edges(&self) -> Vec<(f64, f64)> {
        let bins = self.counts.len();
        let w = (self.hi - self.lo) / bins as f64;
        (0..bins)
            .map(|k| (self.lo + k as f64 * w, self.lo + (k + 1) as f64 * w))
            .collect()
    }

    /// Probability density per bin (integrates to the fraction of samples inside the range).
    #[must_use]
    pub fn density(&self) -> Vec<f64> {
        let w = (self.hi - self.lo) / self.counts.len() as f64;
        let n = self.total.max(1) as f64;
        self.counts.iter().map(|&c| c as f64 / (n * w)).collect()
    }

    /// Raw counts per bin.
    #[must_use]
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }
}

/// Fit of the exponential tail `p(x) = c exp(-|x| / length)` of a symmetric density: a
/// least-squares line through `ln p` against `|x|` over the bins whose centre has
/// `|x| >= from` and which hold at least `min_count` samples (both sides pooled).
/// Returns `(length, c)`; `None` with fewer than three such bins or a non-decaying tail.
#[must_use]
pub fn exponential_tail(h: &Histogram, from: f64, min_count: u64) -> Option<(f64, f64)> {
    let (xs, ys): (Vec<f64>, Vec<f64>) = h
        .edges()
        .iter()
        .zip(h.density())
        .zip(h.counts())
        .filter(|((e, _), c)| (0.5 * (e.0 + e.1)).abs() >= from && **c >= min_count)
        .map(|((e, d), _)| ((0.5 * (e.0 + e.1)).abs(), d.ln()))
        .unzip();
    if xs.len() < 3 {
        return None;
    }
    let (slope, intercept) = super::msd::linear_fit(&xs, &ys)?;
    (slope < 0.0).then(|| (-1.0 / slope, intercept.exp()))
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

    /// Laplace samples of scale 0.7 (density exp(-|x|/0.7) / 1.4): the tail fit finds length
    /// 0.7 within 5% and the prefactor 1/1.4 within 10% (200,000 samples, seed fixed).
    #[test]
    fn exponential_tail_fit_recovers_the_laplace_scale() {
        use rand::RngExt;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let mut h = Histogram::new(-8.0, 8.0, 160);
        for _ in 0..200_000 {
            let u: f64 = rng.random::<f64>() - 0.5;
            h.add(-0.7 * u.signum() * (1.0 - 2.0 * u.abs()).ln());
        }
        let (len, c) = exponential_tail(&h, 0.7, 20).unwrap();
        assert!((len - 0.7).abs() < 0.035, "{len}");
        assert!((c - 1.0 / 1.4).abs() < 0.07, "{c}");
        // Starting the fit further out changes nothing for the Laplace tail...
        let (len_far, _) = exponential_tail(&h, 2.1, 20).unwrap();
        assert!((len_far - 0.7).abs() < 0.05, "{len_far}");
        // ...but a Gaussian has no exponential tail of fixed length: the fit over the far tail
        // gives a length more than 20% shorter than over the body.
        let mut g = Histogram::new(-8.0, 8.0, 160);
        let normal = rand_distr::Normal::new(0.0, 1.0).unwrap();
        for _ in 0..200_000 {
            g.add(normal.sample(&mut rng));
        }
        let (near, _) = exponential_tail(&g, 0.5, 20).unwrap();
        let (far, _) = exponential_tail(&g, 2.5, 20).unwrap();
        assert!(far < 0.8 * near, "{near} {far}");
    }

    #[test]
    fn histogram_matches_density() {
        let x: Vec<f64> = (0..1000).map(|i| (i as f64 / 997.0).sin()).collect();
        let mut h = Histogram::new(-0.5, 0.9, 17);
        for &v in &x {
            h.add(v);
        }
        assert_eq!(h.density(), density(&x, -0.5, 0.9, 17));
        assert_eq!(h.total(), 1000);
    }

    #[test]
    fn density_integrates_to_the_fraction_inside() {
        let x: Vec<f64> = (0..1000).map(|i| i as f64 / 1000.0).collect();
        let h = density(&x, 0.0, 0.5, 10);
        let total: f64 = h.iter().map(|v| v * 0.05).sum();
        assert!((total - 0.5).abs() < 1e-12);
    }
}
