//! The realism picture: one small panel per statistic, the real tree in [`REAL`] blue and the simulated one in
//! [`SIM`] orange, each panel titled with the statistic's distance; a last panel names the two trees.
//!
//! Curves are profiles (by row or column) or normalised histograms; the car and ground statistics are dots, one
//! per car (against its distance) or per frame (height against roughness).

use super::RealismReport;
use super::cars::CarSample;
use super::tree::TreeStats;
use crate::plot::{Canvas, Rgb};

mod panel;
use panel::{
    GRID_COLS, HEADER, INK, PANEL, Panel, Style, TICKS, WHITE, draw_panel, ends, span, upto,
};

/// The real tree's colour.
pub const REAL: Rgb = [20, 80, 220];
/// The simulated tree's colour.
pub const SIM: Rgb = [235, 120, 0];

/// `(index, value)` points of a profile, `None` as a break.
fn profile(v: impl Iterator<Item = Option<f64>>) -> Vec<[f64; 2]> {
    v.enumerate()
        .map(|(k, y)| [k as f64, y.unwrap_or(f64::NAN)])
        .collect()
}

fn title(report: &RealismReport, key: &str, name: &str) -> String {
    let s = report.statistics.iter().find(|c| c.key == key);
    match s.and_then(|c| c.distance.map(|d| (d, c.unit.as_str()))) {
        Some((d, "")) => format!("{name}  d={d:.3}"),
        Some((d, u)) => format!("{name}  d={d:.3} {u}"),
        None => format!("{name}  d=n/a"),
    }
}

/// The panels' data, in the order of the statistics.
fn panels(r: &RealismReport) -> Vec<Panel> {
    let both = |f: &dyn Fn(&TreeStats) -> Vec<[f64; 2]>| (f(&r.real), f(&r.sim));
    let ys = |a: &[[f64; 2]], b: &[[f64; 2]]| a.iter().chain(b).map(|q| q[1]).collect::<Vec<_>>();
    let rows = r.real.map.rows.max(1) as f64 - 1.0;
    let cols = r.real.map.cols.max(1) as f64 - 1.0;
    let mut out = Vec::new();
    let mut add = |key: &str, name: &str, x, y, x_ticks, y_ticks, x_name, style, (real, sim)| {
        out.push(Panel {
            title: title(r, key, name),
            x,
            y,
            x_ticks,
            y_ticks,
            x_name,
            style,
            real,
            sim,
        });
    };
    let fill = both(&|t| profile(t.map.row_fill.iter().map(|&v| Some(v))));
    add(
        "row_fill",
        "row fill",
        (0.0, rows),
        (0.0, 1.0),
        ends(0.0, rows),
        ends(0.0, 1.0),
        "row",
        Style::Line,
        fill,
    );
    // Runs: the share of runs per doubling of length (bin k: lengths 2^k .. 2^(k+1) - 1).
    let runs = both(&|t| {
        let mut bins = vec![0.0; 10];
        let n = t.map.empty_runs.iter().sum::<u64>().max(1) as f64;
        for (len, &cnt) in t.map.empty_runs.iter().enumerate().skip(1) {
            let k = (len as f64).log2().floor() as usize;
            bins[k.min(9)] += cnt as f64 / n;
        }
        profile(bins.into_iter().map(Some))
    });
    let runs_y = upto(ys(&runs.0, &runs.1).into_iter(), 0.1);
    let run_ticks =
        [(0.0, "1"), (3.0, "8"), (6.0, "64"), (9.0, "512")].map(|(v, s)| (v, s.to_string()));
    add(
        "empty_runs",
        "empty runs",
        (0.0, 9.0),
        runs_y,
        run_ticks.to_vec(),
        ends(0.0, runs_y.1),
        "length",
        Style::Line,
        runs,
    );
    let far_x = (0.0, 80.0);
    let car = |f: fn(&CarSample) -> Option<f64>| {
        both(&|t| {
            t.cars
                .iter()
                .filter_map(|c| Some([c.distance_m, f(c)?]))
                .collect()
        })
    };
    let empty = car(|c| c.empty_fraction());
    add(
        "car_empty_cells",
        "empty in cars",
        far_x,
        (0.0, 1.0),
        ends(0.0, 80.0),
        ends(0.0, 1.0),
        "car m",
        Style::Dots,
        empty,
    );
    let pts = car(|c| Some((1.0 + c.points as f64).log10()));
    let log_ticks = [
        (0.0, "0"),
        (1.0, "10"),
        (2.0, "100"),
        (3.0, "1k"),
        (4.0, "10k"),
    ]
    .map(|(v, s)| (v, s.to_string()));
    add(
        "car_points",
        "points per car",
        far_x,
        (0.0, 4.0),
        ends(0.0, 80.0),
        log_ticks.to_vec(),
        "car m",
        Style::Dots,
        pts,
    );
    let range = both(&|t| t.map.range_m.points());
    let range_y = upto(ys(&range.0, &range.1).into_iter(), 0.01);
    let range_x = (0.0, super::map::RANGE_MAX_M);
    add(
        "range",
        "range d",
        range_x,
        range_y,
        ends(0.0, range_x.1),
        ends(0.0, range_y.1),
        "d m",
        Style::Line,
        range,
    );
    let far = both(&|t| profile(t.map.farthest_per_row_m.iter().copied()));
    add(
        "farthest_per_row",
        "farthest per row",
        (0.0, rows),
        range_x,
        ends(0.0, rows),
        ends(0.0, range_x.1),
        "row",
        Style::Line,
        far,
    );
    let shadow = both(&|t| profile(t.map.shadow_rows.iter().map(|&v| Some(v))));
    let shadow_y = upto(ys(&shadow.0, &shadow.1).into_iter(), 1.0);
    add(
        "ego_shadow",
        "ego shadow rows",
        (0.0, cols),
        shadow_y,
        ends(0.0, cols),
        ends(0.0, shadow_y.1),
        "column",
        Style::Line,
        shadow,
    );
    let ground = both(&|t| {
        t.ground
            .iter()
            .map(|g| [g.height_m, g.roughness_m])
            .collect()
    });
    let gx = span(ground.0.iter().chain(&ground.1).map(|q| q[0]), (-2.0, -1.5));
    let gy = upto(ys(&ground.0, &ground.1).into_iter(), 0.01);
    let dist = |key| {
        let c = r.statistics.iter().find(|c| c.key == key);
        c.and_then(|c| c.distance)
            .map_or("n/a".into(), |d| format!("{d:.3}"))
    };
    let g_title = format!(
        "ground height/rough d={}/{} m",
        dist("ground_height"),
        dist("ground_roughness")
    );
    out.push(Panel {
        title: g_title,
        x: gx,
        y: gy,
        x_ticks: ends(gx.0, gx.1),
        y_ticks: ends(0.0, gy.1),
        x_name: "height m",
        style: Style::Dots,
        real: ground.0,
        sim: ground.1,
    });
    let inten = both(&|t| t.map.intensity.points());
    let int_y = upto(ys(&inten.0, &inten.1).into_iter(), 0.02);
    out.push(Panel {
        title: title(r, "intensity", "intensity"),
        x: (0.0, 1.0),
        y: int_y,
        x_ticks: ends(0.0, 1.0),
        y_ticks: ends(0.0, int_y.1),
        x_name: "reflectance",
        style: Style::Line,
        real: inten.0,
        sim: inten.1,
    });
    out
}

/// The last characters of `s` that fit in `n` characters.
fn tail(s: &str, n: usize) -> String {
    let k = s.chars().count();
    if k <= n {
        s.to_string()
    } else {
        format!("...{}", s.chars().skip(k + 3 - n).collect::<String>())
    }
}

/// Draws the picture of a report.
pub fn draw(report: &RealismReport) -> Canvas {
    let panels = panels(report);
    let n = panels.len() + 1;
    let rows = n.div_ceil(GRID_COLS);
    let mut c = Canvas::new(GRID_COLS * PANEL.0, HEADER + rows * PANEL.1, WHITE);
    c.text(10, 10, "realism: simulated scans against real ones", 2, INK);
    for (i, p) in panels.iter().enumerate() {
        let (x, y) = (
            (i % GRID_COLS) * PANEL.0,
            HEADER + (i / GRID_COLS) * PANEL.1,
        );
        draw_panel(&mut c, x as i64, y as i64, p);
    }
    // The legend panel.
    let i = panels.len();
    let (x, y) = (
        ((i % GRID_COLS) * PANEL.0) as i64 + 10,
        (HEADER + (i / GRID_COLS) * PANEL.1) as i64 + 10,
    );
    let mut line = y;
    for (name, t, color) in [("real", &report.real, REAL), ("sim", &report.sim, SIM)] {
        c.fill_rect(x, line, x + 24, line + 8, color);
        c.text(x + 32, line, name, 1, color);
        let about = format!(
            "{} frames, {} labelled, {} cars",
            t.frames,
            t.labelled_frames,
            t.cars.len()
        );
        c.text(
            x + 32,
            line + 12,
            &tail(&t.root.display().to_string(), 36),
            1,
            INK,
        );
        c.text(x + 32, line + 24, &about, 1, INK);
        line += 44;
    }
    for (which, t) in [("real", &report.real), ("sim", &report.sim)] {
        if t.labelled_frames < t.frames {
            let s = format!(
                "{which}: {} unlabelled frames",
                t.frames - t.labelled_frames
            );
            c.text(x, line, &s, 1, TICKS);
            c.text(x, line + 12, "  (no car statistics from them)", 1, TICKS);
            line += 26;
        }
    }
    c.text(x, line + 8, "d: distance, 0 when equal", 1, TICKS);
    c
}
