//! Draws `scripts/soak`'s time series as a PNG: one panel per quantity (RSS per process, end-to-end p99), one
//! line per series, with the project's own canvas (`velofcn_eval::plot::Canvas`).
//!
//! ```sh
//! cargo run -p velofcn-eval --example soak_plot -- series.csv soak.png
//! ```
//!
//! The CSV has a header line and the columns `panel,series,t_s,value` (panel: the panel's title with its unit,
//! e.g. `RSS (MiB)`; series: a line's name, e.g. `velofcn-infer`; t_s: seconds from the start).

use std::collections::BTreeMap;
use std::path::Path;

use velofcn_eval::plot::{Canvas, Rgb};

const W: usize = 1000;
const PANEL_H: usize = 320;
const MARGIN_L: f64 = 80.0;
const MARGIN_R: f64 = 190.0;
const MARGIN_T: f64 = 34.0;
const MARGIN_B: f64 = 36.0;
const COLOURS: [Rgb; 6] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
];

type Panels = BTreeMap<String, BTreeMap<String, Vec<(f64, f64)>>>;

fn read(path: &Path) -> Result<Panels, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut panels = Panels::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let [panel, series, t, v] = f[..] else {
            return Err(format!(
                "{}:{}: want panel,series,t_s,value",
                path.display(),
                n + 1
            ));
        };
        let (Ok(t), Ok(v)) = (t.trim().parse::<f64>(), v.trim().parse::<f64>()) else {
            return Err(format!("{}:{}: not numbers: {line}", path.display(), n + 1));
        };
        if t.is_finite() && v.is_finite() {
            panels
                .entry(panel.trim().to_string())
                .or_default()
                .entry(series.trim().to_string())
                .or_default()
                .push((t, v));
        }
    }
    Ok(panels)
}

/// A round step for about `n` ticks over `span`.
fn tick_step(span: f64, n: f64) -> f64 {
    let raw = (span / n).max(1e-9);
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p)
}

fn draw_panel(c: &mut Canvas, top: f64, title: &str, series: &BTreeMap<String, Vec<(f64, f64)>>) {
    let (x0, x1) = (MARGIN_L, W as f64 - MARGIN_R);
    let (y0, y1) = (top + MARGIN_T, top + PANEL_H as f64 - MARGIN_B);
    let pts = series.values().flatten();
    let t_max = pts.clone().map(|p| p.0).fold(0.0, f64::max).max(1.0);
    let v_max = pts.clone().map(|p| p.1).fold(0.0, f64::max);
    let v_min = pts.map(|p| p.1).fold(f64::INFINITY, f64::min).min(v_max);
    // from 0 unless the values sit far above it (RSS), so that growth shows
    let lo = if v_min > 0.5 * v_max {
        v_min * 0.95
    } else {
        0.0
    };
    let hi = if v_max > lo { v_max * 1.05 } else { lo + 1.0 };
    let px = |t: f64| x0 + (x1 - x0) * t / t_max;
    let py = |v: f64| y1 - (y1 - y0) * (v - lo) / (hi - lo);
    let grey = [200, 200, 200];
    let ink = [30, 30, 30];
    c.text(x0 as i64, (top + 10.0) as i64, title, 2, ink);
    let ts = tick_step(t_max, 8.0);
    let mut t = 0.0;
    while t <= t_max + 1e-9 {
        c.line(px(t), y0, px(t), y1, 1, grey);
        c.text(px(t) as i64 - 8, y1 as i64 + 6, &format!("{t:.0}"), 1, ink);
        t += ts;
    }
    c.text(x1 as i64 - 40, y1 as i64 + 20, "time (s)", 1, ink);
    let vs = tick_step(hi - lo, 5.0);
    let mut v = (lo / vs).ceil() * vs;
    while v <= hi + 1e-9 {
        c.line(x0, py(v), x1, py(v), 1, grey);
        let label = if vs < 1.0 {
            format!("{v:.1}")
        } else {
            format!("{v:.0}")
        };
        c.text(6, py(v) as i64 - 4, &label, 1, ink);
        v += vs;
    }
    c.line(x0, y0, x0, y1, 1, ink);
    c.line(x0, y1, x1, y1, 1, ink);
    for (k, (name, line)) in series.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        for w in line.windows(2) {
            c.line(px(w[0].0), py(w[0].1), px(w[1].0), py(w[1].1), 2, colour);
        }
        if let [only] = line[..] {
            c.fill_rect(
                px(only.0) as i64 - 2,
                py(only.1) as i64 - 2,
                px(only.0) as i64 + 3,
                py(only.1) as i64 + 3,
                colour,
            );
        }
        let ly = y0 as i64 + 14 * k as i64;
        c.fill_rect(x1 as i64 + 12, ly, x1 as i64 + 26, ly + 8, colour);
        c.text(x1 as i64 + 32, ly, name, 1, ink);
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [csv, png] = &args[..] else {
        return Err("usage: soak_plot SERIES.csv OUT.png (columns panel,series,t_s,value)".into());
    };
    let panels = read(Path::new(csv))?;
    if panels.is_empty() {
        return Err(format!("{csv}: no data").into());
    }
    let mut c = Canvas::new(W, PANEL_H * panels.len(), [255, 255, 255]);
    for (k, (title, series)) in panels.iter().enumerate() {
        draw_panel(&mut c, (k * PANEL_H) as f64, title, series);
    }
    c.save_png(Path::new(png))?;
    eprintln!("{png}: {} panels", panels.len());
    Ok(())
}
