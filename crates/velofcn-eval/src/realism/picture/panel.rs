//! One panel of the realism picture: axes with ticks, a title, and the two trees' series.

use super::{REAL, SIM};
use crate::plot::{Canvas, Rgb};

pub(super) const WHITE: Rgb = [255, 255, 255];
pub(super) const INK: Rgb = [0, 0, 0];
pub(super) const TICKS: Rgb = [110, 110, 110];
const GRID: Rgb = [225, 225, 225];
/// Panel size, pixels.
pub(super) const PANEL: (usize, usize) = (340, 240);
/// Panels across.
pub(super) const GRID_COLS: usize = 4;
/// The picture's title band, pixels.
pub(super) const HEADER: usize = 34;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Style {
    /// Consecutive finite points joined; a non-finite point breaks the line.
    Line,
    /// One 3 x 3 dot per point.
    Dots,
}

/// One panel: its axes' ranges and tick labels, and a real and a simulated series.
pub(super) struct Panel {
    pub title: String,
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub x_ticks: Vec<(f64, String)>,
    pub y_ticks: Vec<(f64, String)>,
    pub x_name: &'static str,
    pub style: Style,
    pub real: Vec<[f64; 2]>,
    pub sim: Vec<[f64; 2]>,
}

fn tick(v: f64) -> String {
    if v.abs() >= 10.0 || v == v.round() {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// Ticks at both ends and the middle of a range.
pub(super) fn ends(lo: f64, hi: f64) -> Vec<(f64, String)> {
    [lo, (lo + hi) / 2.0, hi]
        .iter()
        .map(|&v| (v, tick(v)))
        .collect()
}

/// A range `(lo, hi)` covering the finite values (`default` when there are none), a little padded.
pub(super) fn span(values: impl Iterator<Item = f64>, default: (f64, f64)) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return default;
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad, hi + pad)
}

/// `0..max` of the values (at least `floor`), the top rounded up to 1, 2, 2.5 or 5 times a power of ten.
pub(super) fn upto(values: impl Iterator<Item = f64>, floor: f64) -> (f64, f64) {
    let m = values.filter(|v| v.is_finite()).fold(floor, f64::max);
    if m <= 0.0 {
        return (0.0, 1.0);
    }
    let p = 10f64.powf(m.log10().floor());
    let top = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|k| k * p)
        .find(|&t| t >= m * (1.0 - 1e-12))
        .unwrap_or(m);
    (0.0, top)
}

/// Draws `p` with its top-left corner at `(x0, y0)`, [`PANEL`] pixels large.
pub(super) fn draw_panel(c: &mut Canvas, x0: i64, y0: i64, p: &Panel) {
    let (w, h) = (PANEL.0 as f64, PANEL.1 as f64);
    let (left, right, top, bottom) = (46.0, 12.0, 24.0, 30.0);
    let (px, py) = (x0 as f64 + left, y0 as f64 + top);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let sx = |v: f64| px + (v - p.x.0) / (p.x.1 - p.x.0) * pw;
    let sy = |v: f64| py + (1.0 - (v - p.y.0) / (p.y.1 - p.y.0)) * ph;
    c.text(x0 + 6, y0 + 6, &p.title, 1, INK);
    for (v, label) in &p.x_ticks {
        let x = sx(*v);
        c.line(x, py, x, py + ph, 1, GRID);
        let tw = 8 * label.chars().count() as i64;
        // Centred under the tick, but inside the panel.
        let lx = (x as i64 - tw / 2).min(x0 + PANEL.0 as i64 - tw - 2);
        c.text(lx, (py + ph) as i64 + 5, label, 1, TICKS);
    }
    for (v, label) in &p.y_ticks {
        let y = sy(*v);
        c.line(px, y, px + pw, y, 1, GRID);
        let tw = 8 * label.chars().count() as i64;
        c.text(px as i64 - tw - 4, y as i64 - 4, label, 1, TICKS);
    }
    let name_w = 8 * p.x_name.len() as i64;
    let name_y = (py + ph) as i64 + 16;
    c.text((px + pw) as i64 - name_w, name_y, p.x_name, 1, TICKS);
    let inside =
        |q: &[f64; 2]| q[0].is_finite() && q[1].is_finite() && (p.x.0..=p.x.1).contains(&q[0]);
    let clamp = |v: f64| sy(v.clamp(p.y.0, p.y.1));
    // Simulated first, so that the real tree's curve reads on top where they coincide.
    for (series, color) in [(&p.sim, SIM), (&p.real, REAL)] {
        match p.style {
            Style::Line => {
                for pair in series.windows(2) {
                    let (a, b) = (&pair[0], &pair[1]);
                    if inside(a) && inside(b) {
                        c.line(sx(a[0]), clamp(a[1]), sx(b[0]), clamp(b[1]), 2, color);
                    }
                }
            }
            Style::Dots => {
                for q in series.iter().filter(|q| inside(q)) {
                    let (x, y) = (sx(q[0]) as i64, clamp(q[1]) as i64);
                    c.fill_rect(x - 1, y - 1, x + 2, y + 2, color);
                }
            }
        }
    }
    c.line(px, py, px, py + ph, 1, INK);
    c.line(px, py + ph, px + pw, py + ph, 1, INK);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_tops_are_round_numbers() {
        let top = |m: f64| upto([m].into_iter(), 0.0).1;
        assert_eq!(top(0.87), 1.0);
        assert_eq!(top(0.13), 0.2);
        assert_eq!(top(0.22), 0.25);
        assert_eq!(top(14.9), 20.0);
        assert_eq!(top(3.0), 5.0);
        assert_eq!(top(0.0), 1.0);
        assert_eq!(upto(std::iter::empty(), 0.01).1, 0.01);
        assert_eq!(ends(0.0, 1.0)[1], (0.5, "0.50".to_string()));
        assert_eq!(span([f64::NAN].into_iter(), (-2.0, -1.5)), (-2.0, -1.5));
    }

    #[test]
    fn series_land_in_their_colours_inside_the_plot() {
        let mut c = Canvas::new(PANEL.0, PANEL.1, WHITE);
        let p = Panel {
            title: "t".into(),
            x: (0.0, 10.0),
            y: (0.0, 1.0),
            x_ticks: ends(0.0, 10.0),
            y_ticks: ends(0.0, 1.0),
            x_name: "x",
            style: Style::Line,
            real: vec![[0.0, 0.5], [10.0, 0.5]],
            sim: vec![[5.0, 0.0], [5.0, 1.0]],
        };
        draw_panel(&mut c, 0, 0, &p);
        // The plot spans x 46..328 and y 24..210: y = 0.5 is row 117, x = 5 column 187.
        assert_eq!(c.get(100, 117), Some(REAL));
        assert_eq!(c.get(187, 60), Some(SIM));
        // The real line is drawn over the simulated one where they cross.
        assert_eq!(c.get(187, 117), Some(REAL));
        let dots = Panel {
            style: Style::Dots,
            real: vec![[2.0, 0.25], [f64::NAN, 0.1]],
            ..p
        };
        let mut c = Canvas::new(PANEL.0, PANEL.1, WHITE);
        draw_panel(&mut c, 0, 0, &dots);
        // x = 2: 46 + 0.2 * 282 = 102.4; y = 0.25: 24 + 0.75 * 186 = 163.5.
        assert_eq!(c.get(102, 163), Some(REAL));
    }
}
