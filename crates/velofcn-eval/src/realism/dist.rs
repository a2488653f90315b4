//! Histograms and the distances between two distributions: Wasserstein-1 (earth mover's) and the mean absolute
//! difference of two profiles.

use serde::{Deserialize, Serialize};

/// A histogram of fixed-width bins `[lo + k width, lo + (k + 1) width)`. Values below the first bin count in the
/// first, values at or above the last in the last (so the ends read "or less" and "or more"); non-finite values
/// are not counted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Histogram {
    /// Lower edge of bin 0.
    pub lo: f64,
    /// Width of a bin.
    pub width: f64,
    /// Count per bin.
    pub counts: Vec<u64>,
}

impl Histogram {
    /// `bins` bins spanning `[lo, hi)`. `bins` is at least 1 and the width positive (a degenerate range gets
    /// width 1).
    pub fn new(lo: f64, hi: f64, bins: usize) -> Self {
        let bins = bins.max(1);
        let width = (hi - lo) / bins as f64;
        let width = if width.is_finite() && width > 0.0 {
            width
        } else {
            1.0
        };
        Self {
            lo,
            width,
            counts: vec![0; bins],
        }
    }

    /// The bin of `v` (clamped to the ends), or `None` for a non-finite value.
    pub fn bin(&self, v: f64) -> Option<usize> {
        if !v.is_finite() || self.counts.is_empty() {
            return None;
        }
        let k = ((v - self.lo) / self.width).floor();
        Some(k.clamp(0.0, (self.counts.len() - 1) as f64) as usize)
    }

    /// Counts `v`.
    pub fn add(&mut self, v: f64) {
        if let Some(k) = self.bin(v) {
            self.counts[k] += 1;
        }
    }

    /// Values counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The centre of bin `k`.
    pub fn centre(&self, k: usize) -> f64 {
        self.lo + (k as f64 + 0.5) * self.width
    }

    /// The bin centres.
    pub fn centres(&self) -> Vec<f64> {
        (0..self.counts.len()).map(|k| self.centre(k)).collect()
    }

    /// Each bin's share of the total (all 0 when empty).
    pub fn fractions(&self) -> Vec<f64> {
        let n = self.total().max(1) as f64;
        self.counts.iter().map(|&c| c as f64 / n).collect()
    }

    /// `[centre, fraction]` per bin, for a plot.
    pub fn points(&self) -> Vec<[f64; 2]> {
        self.centres()
            .into_iter()
            .zip(self.fractions())
            .map(|(x, y)| [x, y])
            .collect()
    }

    /// The mean, with each value at its bin's centre; `None` when empty.
    pub fn mean(&self) -> Option<f64> {
        let n = self.total();
        (n > 0).then(|| {
            let s: f64 = (0..self.counts.len())
                .map(|k| self.counts[k] as f64 * self.centre(k))
                .sum();
            s / n as f64
        })
    }

    /// The `q`-quantile (0..1), linear within the bin that holds it; `None` when empty.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        let n = self.total();
        if n == 0 {
            return None;
        }
        let want = q.clamp(0.0, 1.0) * n as f64;
        let mut below = 0.0;
        for (k, &c) in self.counts.iter().enumerate() {
            let c = c as f64;
            if c > 0.0 && below + c >= want {
                let f = ((want - below) / c).clamp(0.0, 1.0);
                return Some(self.lo + (k as f64 + f) * self.width);
            }
            below += c;
        }
        Some(self.lo + self.counts.len() as f64 * self.width)
    }
}

/// Wasserstein-1 between two weightings of one sorted support: `sum_k |A_k - B_k| (s_{k+1} - s_k)`, `A` and `B`
/// the cumulative shares up to `s_k`. That is the exact earth mover's distance, in the support's unit, between
/// the two distributions with mass `a[k]` and `b[k]` at `support[k]`. `None` when either has no mass or the
/// lengths differ.
pub fn wasserstein_weighted(support: &[f64], a: &[f64], b: &[f64]) -> Option<f64> {
    if a.len() != support.len() || b.len() != support.len() {
        return None;
    }
    let (na, nb): (f64, f64) = (a.iter().sum(), b.iter().sum());
    if !(na > 0.0 && nb > 0.0) {
        return None;
    }
    let (mut ca, mut cb, mut w) = (0.0, 0.0, 0.0);
    for k in 0..support.len().saturating_sub(1) {
        ca += a[k] / na;
        cb += b[k] / nb;
        w += (ca - cb).abs() * (support[k + 1] - support[k]);
    }
    Some(w)
}

/// Wasserstein-1 between two histograms of the same bins, each count at its bin's centre (unit: the histogram's
/// value unit). `None` when either is empty or the bins differ.
pub fn wasserstein_hist(a: &Histogram, b: &Histogram) -> Option<f64> {
    if a.lo != b.lo || a.width != b.width {
        return None;
    }
    let f = |h: &Histogram| h.counts.iter().map(|&c| c as f64).collect::<Vec<_>>();
    wasserstein_weighted(&a.centres(), &f(a), &f(b))
}

/// Wasserstein-1 between the empirical distributions of two samples (each value weighs `1 / n`): the area
/// between their cumulative distribution functions. Non-finite values are skipped; `None` when either sample is
/// then empty.
pub fn wasserstein_samples(a: &[f64], b: &[f64]) -> Option<f64> {
    let clean = |s: &[f64]| {
        let mut v: Vec<f64> = s.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let (a, b) = (clean(a), clean(b));
    if a.is_empty() || b.is_empty() {
        return None;
    }
    let mut all: Vec<f64> = a.iter().chain(&b).copied().collect();
    all.sort_by(f64::total_cmp);
    let (mut i, mut j, mut w) = (0usize, 0usize, 0.0);
    for k in 0..all.len() - 1 {
        while i < a.len() && a[i] <= all[k] {
            i += 1;
        }
        while j < b.len() && b[j] <= all[k] {
            j += 1;
        }
        let (fa, fb) = (i as f64 / a.len() as f64, j as f64 / b.len() as f64);
        w += (fa - fb).abs() * (all[k + 1] - all[k]);
    }
    Some(w)
}

/// The mean of `|a[k] - b[k]|` over the indices where both profiles have a finite value; `None` where there is
/// none.
pub fn mean_abs_diff(a: &[Option<f64>], b: &[Option<f64>]) -> Option<f64> {
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .filter_map(|(x, y)| match (x, y) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Some((x - y).abs()),
            _ => None,
        })
        .collect();
    (!d.is_empty()).then(|| d.iter().sum::<f64>() / d.len() as f64)
}

/// The `q`-quantile (0..1) of a sample, linear between order statistics; `None` when it has no finite value.
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    Some(v[lo] + (pos - lo as f64) * (v[hi] - v[lo]))
}

/// The mean of the finite values; `None` when there is none.
pub fn mean(values: &[f64]) -> Option<f64> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn histogram_bins_clamp_and_summarise() {
        let mut h = Histogram::new(0.0, 10.0, 5);
        for v in [-3.0, 0.5, 2.0, 3.9, 9.99, 42.0, f64::NAN] {
            h.add(v);
        }
        assert_eq!(h.counts, vec![2, 2, 0, 0, 2]);
        assert_eq!(h.total(), 6);
        assert!(close(h.centre(1), 3.0));
        // Centres 1, 1, 3, 3, 9, 9.
        assert!(close(h.mean().unwrap(), 26.0 / 6.0));
        assert!(close(h.quantile(0.5).unwrap(), 3.0)); // the middle of bin 1 (values 3 and 4 of 6)
        assert!(close(h.quantile(4.0 / 6.0).unwrap(), 4.0)); // its end
        assert!(close(h.quantile(0.25).unwrap(), 1.5)); // 1.5 of bin 0's 2 values
        assert_eq!(Histogram::new(0.0, 1.0, 3).mean(), None);
        assert_eq!(Histogram::new(0.0, 1.0, 3).quantile(0.5), None);
    }

    #[test]
    fn wasserstein_is_zero_for_identical_inputs_and_grows_with_a_shift() {
        let mut a = Histogram::new(0.0, 100.0, 100);
        for v in [10.5, 20.5, 20.5, 33.5] {
            a.add(v);
        }
        assert_eq!(wasserstein_hist(&a, &a), Some(0.0));
        let mut last = 0.0;
        for shift in 1..6 {
            let mut b = Histogram::new(0.0, 100.0, 100);
            for v in [10.5, 20.5, 20.5, 33.5] {
                b.add(v + f64::from(shift));
            }
            let w = wasserstein_hist(&a, &b).unwrap();
            // A rigid shift of every value by s moves all mass s bins: W1 = s metres.
            assert!(close(w, f64::from(shift)), "{shift}: {w}");
            assert!(w > last);
            last = w;
        }
        // Different bins or an empty side: no distance.
        assert_eq!(wasserstein_hist(&a, &Histogram::new(0.0, 100.0, 50)), None);
        assert_eq!(wasserstein_hist(&a, &Histogram::new(0.0, 100.0, 100)), None);
    }

    #[test]
    fn wasserstein_of_samples_matches_hand_computed_cases() {
        assert_eq!(
            wasserstein_samples(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]),
            Some(0.0)
        );
        // {0} against {1}: all mass moves 1.
        assert!(close(wasserstein_samples(&[0.0], &[1.0]).unwrap(), 1.0));
        // {0, 2} against {1}: each half moves 1.
        assert!(close(
            wasserstein_samples(&[0.0, 2.0], &[1.0]).unwrap(),
            1.0
        ));
        // {0, 0, 0, 4} against {0}: a quarter moves 4.
        assert!(close(
            wasserstein_samples(&[0.0, 0.0, 0.0, 4.0], &[0.0]).unwrap(),
            1.0
        ));
        let base = [0.1, 0.4, 0.45, 0.9];
        let shifted: Vec<f64> = base.iter().map(|v| v + 0.25).collect();
        assert!(close(wasserstein_samples(&base, &shifted).unwrap(), 0.25));
        assert_eq!(wasserstein_samples(&[], &[1.0]), None);
        assert_eq!(wasserstein_samples(&[f64::NAN], &[1.0]), None);
        // Weighted: mass 1 at 0 against mass 1 at 2 (support 0, 1, 2).
        let w = wasserstein_weighted(&[0.0, 1.0, 2.0], &[1.0, 0.0, 0.0], &[0.0, 0.0, 3.0]);
        assert!(close(w.unwrap(), 2.0));
        assert_eq!(
            wasserstein_weighted(&[0.0, 1.0], &[0.0, 0.0], &[1.0, 0.0]),
            None
        );
    }

    #[test]
    fn profile_difference_skips_missing_values() {
        let a = [Some(1.0), Some(2.0), None, Some(4.0)];
        let b = [Some(1.5), None, Some(3.0), Some(3.0)];
        assert!(close(mean_abs_diff(&a, &b).unwrap(), 0.75));
        assert_eq!(mean_abs_diff(&a, &a), Some(0.0));
        assert_eq!(mean_abs_diff(&[None], &[Some(1.0)]), None);
    }

    #[test]
    fn sample_quantiles_and_means() {
        let v = [4.0, 1.0, 3.0, 2.0, f64::NAN];
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 1.0), Some(4.0));
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(mean(&v), Some(2.5));
        assert_eq!(quantile(&[], 0.5), None);
        assert_eq!(mean(&[]), None);
    }
}
