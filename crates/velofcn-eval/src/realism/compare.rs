//! Statistic by statistic: a summary of each tree, one distance between the two, and a verdict.

use super::dist::{
    mean, mean_abs_diff, quantile, wasserstein_hist, wasserstein_samples, wasserstein_weighted,
};
use super::ground::GroundSample;
use super::tree::TreeStats;
use judge::{Judge, Stat, fmt};
use serde::{Deserialize, Serialize};

mod cars;
mod judge;

/// One statistic compared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// A stable key (`row_fill`, `empty_runs`, ...).
    pub key: String,
    /// The statistic's name in the table.
    pub name: String,
    /// The real tree's summary.
    pub real: String,
    /// The simulated tree's summary.
    pub sim: String,
    /// The number the verdict compares, real tree (`None` when the statistic has no data there). For points
    /// per car, 1, against the simulated tree's ratio of medians bin by bin.
    pub real_value: Option<f64>,
    /// The same for the simulated tree.
    pub sim_value: Option<f64>,
    /// The distance between the two distributions (0 when equal, larger when farther apart); `None` when a
    /// tree has no data for it.
    pub distance: Option<f64>,
    /// The distance's unit.
    pub unit: String,
    /// How the distance is defined.
    pub definition: String,
    /// One line: how the simulation differs.
    pub verdict: String,
}

const ROW_FILL: &str = "mean over the 64 rows of |real - sim| fill fraction";
const RUNS: &str = "Wasserstein-1 between the run-length distributions on a log2 scale (one unit = twice as \
    long); every maximal run of empty cells in a row is one sample, a wholly empty row a run of 512";
const RANGE: &str =
    "Wasserstein-1 between the histograms of d (1 m bins, 150 m and beyond in the last)";
const FARTHEST: &str = "mean over the rows that both trees fill of |real - sim| (a row's value: its \
    largest d, averaged over frames)";
const SHADOW: &str = "mean over the 512 columns of |real - sim| empty rows below the lowest filled cell \
    (averaged over frames)";
const GROUND: &str = "Wasserstein-1 between the per-frame values (ground ahead: 2 < x <= 20 m, |y| <= 10 m; \
    height the 5th percentile of z, roughness the standard deviation of z within 0.3 m of it)";
const INTENSITY: &str =
    "Wasserstein-1 between the intensity histograms of the map's points (50 bins over 0..1)";

/// Compares the simulated tree with the real one, statistic by statistic, in the order of the module's list.
pub fn compare(real: &TreeStats, sim: &TreeStats) -> Vec<Comparison> {
    let (rm, sm) = (&real.map, &sim.map);
    let both = |f: &dyn Fn(&TreeStats) -> String| (f(real), f(sim));
    let some = |v: &[f64]| v.iter().map(|&x| Some(x)).collect::<Vec<_>>();
    let mut out = Vec::new();

    let low_rows = |t: &TreeStats| t.map.row_fill.iter().filter(|&&f| f < 0.05).count();
    out.push(
        Stat {
            key: "row_fill",
            name: "row fill",
            summaries: both(&|t| format!("{:.2} ({} rows < 5%)", t.map.fill(), low_rows(t))),
            values: (Some(rm.fill()), Some(sm.fill())),
            distance: mean_abs_diff(&some(&rm.row_fill), &some(&sm.row_fill)),
            unit: "",
            definition: ROW_FILL,
        }
        .judge(
            &Judge::new("rows fill", (2, ""), (0.02, 0.0), ("too full", "too empty")).shape(0.05),
        ),
    );

    let median_run = |t: &TreeStats| t.map.median_run().map_or("-".into(), |n| n.to_string());
    let ((support, rc), (_, sc)) = (rm.runs_log2(), sm.runs_log2());
    out.push(
        Stat {
            key: "empty_runs",
            name: "empty runs along rows",
            summaries: both(&|t| {
                format!(
                    "{:.1} a row, median {}",
                    t.map.runs_per_row(),
                    median_run(t)
                )
            }),
            values: (Some(rm.runs_per_row()), Some(sm.runs_per_row())),
            distance: wasserstein_weighted(&support, &rc, &sc),
            unit: "doublings",
            definition: RUNS,
        }
        .judge(
            &Judge::new(
                "has",
                (1, " runs a row"),
                (0.0, 0.1),
                ("too many holes", "too few holes"),
            )
            .shape(0.25),
        ),
    );

    out.extend(cars::car_rows(real, sim));

    let q = |t: &TreeStats, p| t.map.range_m.quantile(p);
    out.push(
        Stat {
            key: "range",
            name: "range d of map points",
            summaries: both(&|t| {
                format!(
                    "median {}, p99 {}",
                    fmt(q(t, 0.5), 1, " m"),
                    fmt(q(t, 0.99), 0, " m")
                )
            }),
            values: (q(real, 0.5), q(sim, 0.5)),
            distance: wasserstein_hist(&rm.range_m, &sm.range_m),
            unit: "m",
            definition: RANGE,
        }
        .judge(
            &Judge::new(
                "median range",
                (1, " m"),
                (0.0, 0.05),
                ("too far", "too near"),
            )
            .shape(1.0),
        ),
    );

    let far = |t: &TreeStats| {
        t.map
            .farthest_per_row_m
            .iter()
            .flatten()
            .copied()
            .collect::<Vec<_>>()
    };
    let far_max = |t: &TreeStats| far(t).into_iter().reduce(f64::max);
    out.push(
        Stat {
            key: "farthest_per_row",
            name: "farthest return per row",
            summaries: both(&|t| {
                format!(
                    "mean {}, max {}",
                    fmt(mean(&far(t)), 1, " m"),
                    fmt(far_max(t), 0, " m")
                )
            }),
            values: (mean(&far(real)), mean(&far(sim))),
            distance: mean_abs_diff(&rm.farthest_per_row_m, &sm.farthest_per_row_m),
            unit: "m",
            definition: FARTHEST,
        }
        .judge(
            &Judge::new(
                "rows reach",
                (1, " m"),
                (0.0, 0.05),
                ("too far", "too near"),
            )
            .shape(3.0),
        ),
    );

    let shadow = |t: &TreeStats| mean(&t.map.shadow_rows);
    let shadow_median = |t: &TreeStats| quantile(&t.map.shadow_rows, 0.5);
    out.push(
        Stat {
            key: "ego_shadow",
            name: "empty bottom rows (ego shadow)",
            summaries: both(&|t| {
                format!(
                    "{} rows, median {}",
                    fmt(shadow(t), 1, ""),
                    fmt(shadow_median(t), 1, "")
                )
            }),
            values: (shadow(real), shadow(sim)),
            distance: mean_abs_diff(&some(&rm.shadow_rows), &some(&sm.shadow_rows)),
            unit: "rows",
            definition: SHADOW,
        }
        .judge(
            &Judge::new(
                "columns start",
                (1, " rows up"),
                (0.5, 0.0),
                ("shadow too deep", "shadow too shallow"),
            )
            .shape(1.0),
        ),
    );

    type Field = fn(&GroundSample) -> f64;
    let height: Field = |g| g.height_m;
    let rough: Field = |g| g.roughness_m;
    for (key, name, f, decimals, judge) in [
        (
            "ground_height",
            "ground height",
            height,
            2,
            Judge::new("ground at", (2, " m"), (0.05, 0.0), ("too high", "too low")).shape(0.05),
        ),
        (
            "ground_roughness",
            "ground roughness",
            rough,
            3,
            Judge::new(
                "ground spread",
                (3, " m"),
                (0.005, 0.15),
                ("too rough", "too smooth"),
            )
            .shape(0.01),
        ),
    ] {
        let values = |t: &TreeStats| t.ground.iter().map(f).collect::<Vec<_>>();
        let (gr, gs) = (values(real), values(sim));
        let median = |v: &[f64]| quantile(v, 0.5);
        let summary = |v: &[f64]| {
            format!(
                "median {} ({} frames)",
                fmt(median(v), decimals, " m"),
                v.len()
            )
        };
        out.push(
            Stat {
                key,
                name,
                summaries: (summary(&gr), summary(&gs)),
                values: (median(&gr), median(&gs)),
                distance: wasserstein_samples(&gr, &gs),
                unit: "m",
                definition: GROUND,
            }
            .judge(&judge),
        );
    }

    let int = |t: &TreeStats| t.map.intensity.mean();
    let int_median = |t: &TreeStats| t.map.intensity.quantile(0.5);
    out.push(
        Stat {
            key: "intensity",
            name: "intensity",
            summaries: both(&|t| {
                format!(
                    "mean {}, median {}",
                    fmt(int(t), 2, ""),
                    fmt(int_median(t), 2, "")
                )
            }),
            values: (int(real), int(sim)),
            distance: wasserstein_hist(&rm.intensity, &sm.intensity),
            unit: "",
            definition: INTENSITY,
        }
        .judge(
            &Judge::new(
                "mean intensity",
                (2, ""),
                (0.02, 0.0),
                ("too bright", "too dark"),
            )
            .shape(0.02),
        ),
    );
    out
}

/// The comparison as an aligned text table: statistic, real, sim, distance, verdict.
pub fn format_table(rows: &[Comparison]) -> String {
    let dist = |c: &Comparison| match c.distance {
        Some(d) if c.unit.is_empty() => format!("{d:.3}"),
        Some(d) => format!("{d:.3} {}", c.unit),
        None => "-".into(),
    };
    let head = ["statistic", "real", "sim", "distance", "verdict"];
    let cells: Vec<[String; 5]> = rows
        .iter()
        .map(|c| {
            [
                c.name.clone(),
                c.real.clone(),
                c.sim.clone(),
                dist(c),
                c.verdict.clone(),
            ]
        })
        .collect();
    let width = |k: usize| {
        cells
            .iter()
            .map(|r| r[k].chars().count())
            .chain([head[k].len()])
            .max()
            .unwrap_or(0)
    };
    let w: Vec<usize> = (0..4).map(width).collect();
    let line = |r: [&str; 5]| {
        format!(
            "{:<a$}  {:<b$}  {:<c$}  {:>d$}  {}\n",
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            a = w[0],
            b = w[1],
            c = w[2],
            d = w[3]
        )
    };
    let mut s = line(head);
    for r in &cells {
        s.push_str(&line([&r[0], &r[1], &r[2], &r[3], &r[4]]));
    }
    s
}

#[cfg(test)]
mod tests;
