//! The two car statistics, compared distance bin by distance bin.

use super::Comparison;
use super::judge::{Judge, Stat, fmt};
use crate::realism::cars::{CAR_BIN_EDGES_M, CarSample};
use crate::realism::dist::{mean, quantile, wasserstein_samples};
use crate::realism::tree::TreeStats;

const EMPTY: &str = "per distance bin (0-10, 10-20, 20-30, 30-40, 40+ m), Wasserstein-1 between the \
    per-car empty fractions; mean over the bins both trees have cars in";
const POINTS: &str = "per distance bin, Wasserstein-1 between the per-car log10(1 + points); mean over the \
    bins both trees have cars in";

/// The per-bin values `f` of the cars, bin by bin.
fn by_bin(cars: &[CarSample], f: impl Fn(&CarSample) -> Option<f64>) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new(); CAR_BIN_EDGES_M.len()];
    for c in cars {
        if let Some(v) = f(c) {
            out[c.bin()].push(v);
        }
    }
    out
}

/// The mean over the distance bins that both trees fill of `per_bin(real bin, sim bin)`.
fn mean_over_bins(
    a: &[Vec<f64>],
    b: &[Vec<f64>],
    per_bin: impl Fn(&[f64], &[f64]) -> Option<f64>,
) -> Option<f64> {
    let d: Vec<f64> = a.iter().zip(b).filter_map(|(x, y)| per_bin(x, y)).collect();
    mean(&d)
}

fn log_points(c: &CarSample) -> Option<f64> {
    Some((1.0 + c.points as f64).log10())
}

/// Why a tree has no car statistics, if it has none.
fn no_cars(t: &TreeStats, which: &str) -> Option<String> {
    if t.labelled_frames == 0 {
        Some(format!("n/a: the {which} tree has no labelled frames"))
    } else if t.cars.is_empty() {
        Some(format!("n/a: the {which} tree's labels hold no Car"))
    } else {
        None
    }
}

/// The two car statistics: empty cells in cars, and points per car.
pub(super) fn car_rows(real: &TreeStats, sim: &TreeStats) -> [Comparison; 2] {
    let skip = no_cars(real, "real").or_else(|| no_cars(sim, "simulated"));
    let summary = |t: &TreeStats,
                   f: &dyn Fn(&[f64]) -> Option<f64>,
                   name,
                   d,
                   v: &dyn Fn(&CarSample) -> Option<f64>| {
        if t.labelled_frames == 0 {
            return "unlabelled".to_string();
        }
        let vals: Vec<f64> = t.cars.iter().filter_map(v).collect();
        let n = vals.len();
        let s = if n == 1 { "" } else { "s" };
        format!("{name} {} ({n} car{s})", fmt(f(&vals), d, ""))
    };
    let frac = |c: &CarSample| c.empty_fraction();
    let pts = |c: &CarSample| Some(c.points as f64);
    let (ef_r, ef_s) = (by_bin(&real.cars, frac), by_bin(&sim.cars, frac));
    let (lp_r, lp_s) = (
        by_bin(&real.cars, log_points),
        by_bin(&sim.cars, log_points),
    );
    let (m_r, m_s) = (mean(&ef_r.concat()), mean(&ef_s.concat()));
    let empty = Stat {
        key: "car_empty_cells",
        name: "empty cells in cars",
        summaries: (
            summary(real, &mean, "mean", 2, &frac),
            summary(sim, &mean, "mean", 2, &frac),
        ),
        values: (m_r, m_s),
        distance: skip
            .is_none()
            .then(|| mean_over_bins(&ef_r, &ef_s, wasserstein_samples))
            .flatten(),
        unit: "",
        definition: EMPTY,
    };
    let judge = Judge::new(
        "cars' cells empty",
        (2, ""),
        (0.03, 0.0),
        ("too hollow", "too solid"),
    );
    let empty = match &skip {
        Some(why) => empty.verdict(why.clone()),
        None => empty.judge(&judge.shape(0.1)),
    };
    // Points fall steeply with distance, so the verdict compares medians bin by bin: the geometric mean of the
    // ratios sim / real over the bins both trees have.
    let ratio = {
        let logs: Vec<f64> = lp_r
            .iter()
            .zip(&lp_s)
            .filter_map(|(r, s)| Some(quantile(s, 0.5)? - quantile(r, 0.5)?))
            .collect();
        mean(&logs).map(|l| 10f64.powf(l))
    };
    let points_verdict = skip.clone().unwrap_or_else(|| match ratio {
        None => "n/a: no distance bin has cars in both trees".into(),
        Some(x) => {
            let word = if (0.87..=1.15).contains(&x) {
                "close"
            } else if x > 1.0 {
                "too many"
            } else {
                "too few"
            };
            format!(
                "sim cars have {x:.2}x the real points at equal distance (median by bin): {word}"
            )
        }
    });
    let median = |v: &[f64]| quantile(v, 0.5);
    let points = Stat {
        key: "car_points",
        name: "points per car",
        summaries: (
            summary(real, &median, "median", 0, &pts),
            summary(sim, &median, "median", 0, &pts),
        ),
        values: (
            skip.is_none().then_some(1.0),
            skip.is_none().then_some(ratio).flatten(),
        ),
        distance: skip
            .is_none()
            .then(|| mean_over_bins(&lp_r, &lp_s, wasserstein_samples))
            .flatten(),
        unit: "decades",
        definition: POINTS,
    }
    .verdict(points_verdict);
    [empty, points]
}
