//! Pictures: the precision-recall curve and the four panels of the paper's Fig. 1, as PNGs with titles and
//! legends in an 8 x 8 bitmap font.
//!
//! Colours:
//! - PR curve ([`pr_curve_png`]): white background, light grey grid every 0.1, recall on x (0..1, left to
//!   right), precision on y (0..1, bottom to top); Easy [`EASY`] green, Moderate [`MODERATE`] blue, Hard
//!   [`HARD`] red, named with their APs in the legend. Each curve is the devkit's interpolated precision at the
//!   41 recall samples `i / 40`.
//! - Panels (a) and (b) ([`map_png`]): one map cell is `sx x sy` pixels, row 0 at the top, column 0 at the left
//!   (the +y side), as the sensor sees it. Empty cells are black; values use [`ramp`] (dark blue low, yellow
//!   high): (a) the d channel, near bright / far dark; (b) the vehicle confidence 0..1.
//! - Panels (c) and (d) ([`bev_png`]): bird's-eye view, lidar x forward pointing up the picture, y left pointing
//!   left, sensor at the bottom centre, grid every 10 m. Points dark grey ([`POINTS`]); ground-truth cars green
//!   ([`GROUND_TRUTH`]), other ground truth (Van, Truck) olive ([`GROUND_TRUTH_OTHER`]); candidate boxes thin red
//!   ([`CANDIDATE`]); boxes after NMS thick blue ([`DETECTION`]); the ground truth is drawn over them. A box's heading is a line from its centre to its
//!   front edge.

mod canvas;
mod fig1;

pub use canvas::{Canvas, Rgb, ramp};
pub use fig1::{DEPTH_FAR_M, Fig1, write_fig1};

use crate::{EvalError, N_SAMPLE_PTS};
use std::path::Path;
use velofcn_geom::Box3;

/// Easy curve colour.
pub const EASY: Rgb = [0, 150, 0];
/// Moderate curve colour.
pub const MODERATE: Rgb = [20, 80, 220];
/// Hard curve colour.
pub const HARD: Rgb = [220, 30, 30];
/// BEV point colour.
pub const POINTS: Rgb = [90, 90, 90];
/// Ground-truth Car colour.
pub const GROUND_TRUTH: Rgb = [0, 170, 0];
/// Other ground-truth colour (Van, Truck: ignored in training and evaluation).
pub const GROUND_TRUTH_OTHER: Rgb = [150, 150, 0];
/// Candidate box colour (before NMS).
pub const CANDIDATE: Rgb = [235, 60, 60];
/// Detection colour (after NMS).
pub const DETECTION: Rgb = [30, 70, 230];

const GRID: Rgb = [225, 225, 225];
const AXES: Rgb = [0, 0, 0];
const WHITE: Rgb = [255, 255, 255];
const TICKS: Rgb = [140, 140, 140];

/// One curve of a precision-recall plot.
#[derive(Debug, Clone, Copy)]
pub struct PrCurve<'a> {
    /// The devkit's interpolated precision at the 41 recall samples `i / 40`.
    pub precision: &'a [f64],
    /// Its colour.
    pub color: Rgb,
    /// Its line in the legend (for example `"Moderate  AP11  75.4  AP40  75.0  1739 cars"`).
    pub label: &'a str,
}

/// Draws precision-recall curves (41 samples each, recall `i / 40`) under `title`, with ticks every 0.2, the axis
/// names and a legend of the curves' labels in their colours; values are clamped to [0, 1], NaN drawn as 0.
pub fn pr_curve_png(path: &Path, title: &str, curves: &[PrCurve<'_>]) -> Result<(), EvalError> {
    let (w, h) = (640usize, 480usize);
    let (left, right, top, bottom) = (56.0, 24.0, 44.0, 52.0);
    let mut c = Canvas::new(w, h, WHITE);
    let (pw, ph) = (w as f64 - left - right, h as f64 - top - bottom);
    let to_px = |r: f64, p: f64| (left + r * pw, top + (1.0 - p) * ph);
    for k in 0..=10 {
        let t = f64::from(k) / 10.0;
        let (x, _) = to_px(t, 0.0);
        let (_, y) = to_px(0.0, t);
        c.line(x, top, x, top + ph, 1, GRID);
        c.line(left, y, left + pw, y, 1, GRID);
        if k % 2 == 0 {
            let tick = format!("{t:.1}");
            let tw = canvas::text_width(&tick, 1);
            c.text(x as i64 - tw / 2, (top + ph) as i64 + 8, &tick, 1, AXES);
            c.text(left as i64 - tw - 8, y as i64 - 4, &tick, 1, AXES);
        }
    }
    for curve in curves {
        let values = curve.precision;
        if values.len() != N_SAMPLE_PTS {
            return Err(EvalError::Size {
                what: "precision curve",
                expected: N_SAMPLE_PTS,
                got: values.len(),
            });
        }
        let clean = |v: f64| {
            if v.is_finite() {
                v.clamp(0.0, 1.0)
            } else {
                0.0
            }
        };
        for i in 1..N_SAMPLE_PTS {
            let r = |k: usize| k as f64 / (N_SAMPLE_PTS - 1) as f64;
            let (x0, y0) = to_px(r(i - 1), clean(values[i - 1]));
            let (x1, y1) = to_px(r(i), clean(values[i]));
            c.line(x0, y0, x1, y1, 3, curve.color);
        }
    }
    c.line(left, top, left, top + ph, 2, AXES);
    c.line(left, top + ph, left + pw, top + ph, 2, AXES);
    c.line(left + pw, top, left + pw, top + ph, 1, AXES);
    c.line(left, top, left + pw, top, 1, AXES);
    c.text(left as i64, 12, title, 2, AXES);
    let name = "recall";
    let x = (left + pw / 2.0) as i64 - canvas::text_width(name, 1) / 2;
    c.text(x, h as i64 - 22, name, 1, AXES);
    c.text(8, top as i64 - 14, "precision", 1, AXES);
    // The legend sits in the lower left, which a useful detector's curves leave empty.
    let widest = curves
        .iter()
        .map(|k| canvas::text_width(k.label, 1))
        .max()
        .unwrap_or(0);
    let (lx, ly) = (
        left as i64 + 14,
        (top + ph) as i64 - 14 - 14 * curves.len() as i64,
    );
    if !curves.is_empty() {
        c.fill_rect(
            lx - 6,
            ly - 6,
            lx + 34 + widest + 6,
            ly + 14 * curves.len() as i64,
            WHITE,
        );
    }
    for (i, k) in curves.iter().enumerate() {
        let y = ly + 14 * i as i64;
        c.line(
            lx as f64,
            y as f64 + 3.5,
            lx as f64 + 24.0,
            y as f64 + 3.5,
            3,
            k.color,
        );
        c.text(lx + 34, y, k.label, 1, AXES);
    }
    c.save_png(path)
}

/// One map of [`maps_png`]: `rows x cols` cells of `values`, empty where `mask` is 0, with a caption.
#[derive(Debug, Clone, Copy)]
pub struct MapPanel<'a> {
    /// Drawn in white on black at the panel's top left (nothing when empty).
    pub caption: &'a str,
    /// Map rows.
    pub rows: usize,
    /// Map columns.
    pub cols: usize,
    /// `rows * cols` values, row-major.
    pub values: &'a [f32],
    /// `rows * cols` flags; 0 = empty (black).
    pub mask: &'a [f32],
}

/// Draws a `rows x cols` map (panels a and b of Fig. 1): cell `k` gets `ramp((values[k] - lo) / (hi - lo))`,
/// reversed when `hi < lo`, black where `mask[k] == 0`; each cell is `sx x sy` pixels; `caption` (if not empty)
/// in white on black at the top left.
#[allow(clippy::too_many_arguments)]
pub fn map_png(
    path: &Path,
    caption: &str,
    rows: usize,
    cols: usize,
    values: &[f32],
    mask: &[f32],
    lo: f64,
    hi: f64,
    scale: (usize, usize),
) -> Result<(), EvalError> {
    let panel = MapPanel {
        caption,
        rows,
        cols,
        values,
        mask,
    };
    maps_png(path, &[panel], lo, hi, scale)
}

/// Draws maps one above the other, 8 grey pixels apart, at the same scale and in the same colours as
/// [`map_png`] (e.g. a real scan above a simulated one). The picture is as wide as the widest map.
pub fn maps_png(
    path: &Path,
    panels: &[MapPanel<'_>],
    lo: f64,
    hi: f64,
    (sx, sy): (usize, usize),
) -> Result<(), EvalError> {
    const GAP: usize = 8;
    for p in panels {
        for (what, got) in [("map values", p.values.len()), ("map mask", p.mask.len())] {
            if got != p.rows * p.cols {
                return Err(EvalError::Size {
                    what,
                    expected: p.rows * p.cols,
                    got,
                });
            }
        }
    }
    let width = panels.iter().map(|p| p.cols * sx).max().unwrap_or(1).max(1);
    let height =
        panels.iter().map(|p| p.rows * sy).sum::<usize>() + GAP * panels.len().saturating_sub(1);
    let mut c = Canvas::new(width, height.max(1), [96, 96, 96]);
    let mut top = 0usize;
    for p in panels {
        c.fill_rect(
            0,
            top as i64,
            width as i64,
            (top + p.rows * sy) as i64,
            [0, 0, 0],
        );
        for r in 0..p.rows {
            for q in 0..p.cols {
                let k = r * p.cols + q;
                if p.mask[k] == 0.0 {
                    continue;
                }
                let color = ramp((f64::from(p.values[k]) - lo) / (hi - lo));
                let (x, y) = ((q * sx) as i64, (top + r * sy) as i64);
                c.fill_rect(x, y, x + sx as i64, y + sy as i64, color);
            }
        }
        if !p.caption.is_empty() {
            c.label(6, top as i64 + 6, p.caption, 1, WHITE, [0, 0, 0]);
        }
        top += p.rows * sy + GAP;
    }
    c.save_png(path)
}

/// The region and scale of a bird's-eye view, lidar frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BevView {
    /// Forward range `[min, max]`, metres (bottom to top of the picture).
    pub x_range: [f64; 2],
    /// Lateral range `[min, max]`, metres (right to left of the picture).
    pub y_range: [f64; 2],
    /// Pixels per metre.
    pub px_per_m: f64,
}

impl Default for BevView {
    /// The camera's front field: 0..70 m ahead, 40 m either side, 10 px/m.
    fn default() -> Self {
        Self {
            x_range: [0.0, 70.0],
            y_range: [-40.0, 40.0],
            px_per_m: 10.0,
        }
    }
}

impl BevView {
    fn size(&self) -> (usize, usize) {
        let w = ((self.y_range[1] - self.y_range[0]) * self.px_per_m)
            .ceil()
            .max(1.0) as usize;
        let h = ((self.x_range[1] - self.x_range[0]) * self.px_per_m)
            .ceil()
            .max(1.0) as usize;
        (w.min(8192), h.min(8192))
    }

    /// Pixel coordinates (column, row) of lidar (x, y).
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (self.y_range[1] - y) * self.px_per_m,
            (self.x_range[1] - x) * self.px_per_m,
        )
    }
}

/// Boxes drawn in one colour and pen width.
#[derive(Debug, Clone, Copy)]
pub struct BoxLayer<'a> {
    /// The boxes.
    pub boxes: &'a [Box3],
    /// Their colour.
    pub color: Rgb,
    /// Pen width, pixels.
    pub thick: u32,
}

/// Draws a bird's-eye view (panels c and d of Fig. 1): a 10 m grid with its forward distances, the points
/// `(x, y)`, then each layer in order (later layers on top), and `caption` (if not empty) at the top left.
pub fn bev_png(
    path: &Path,
    caption: &str,
    view: &BevView,
    points: &[[f64; 2]],
    layers: &[BoxLayer<'_>],
) -> Result<(), EvalError> {
    let (w, h) = view.size();
    let mut c = Canvas::new(w, h, WHITE);
    let grid = |a: f64, b: f64| {
        ((a / 10.0).ceil() as i64..=(b / 10.0).floor() as i64).map(|k| k as f64 * 10.0)
    };
    let mut ticks = Vec::new();
    for gx in grid(view.x_range[0], view.x_range[1]) {
        let (_, y) = view.to_px(gx, 0.0);
        c.line(0.0, y, w as f64, y, 1, GRID);
        ticks.push((gx, y));
    }
    for gy in grid(view.y_range[0], view.y_range[1]) {
        let (x, _) = view.to_px(0.0, gy);
        c.line(x, 0.0, x, h as f64, 1, GRID);
    }
    for p in points {
        let (x, y) = view.to_px(p[0], p[1]);
        if x.is_finite() && y.is_finite() {
            c.set(x.round() as i64, y.round() as i64, POINTS);
        }
    }
    for layer in layers {
        for b in layer.boxes {
            let q = b.bev_corners();
            for i in 0..4 {
                let (x0, y0) = view.to_px(q[i][0], q[i][1]);
                let (x1, y1) = view.to_px(q[(i + 1) % 4][0], q[(i + 1) % 4][1]);
                c.line(x0, y0, x1, y1, layer.thick, layer.color);
            }
            // CORNER_ORDER: corners 0 and 3 are the front edge.
            let front = [(q[0][0] + q[3][0]) / 2.0, (q[0][1] + q[3][1]) / 2.0];
            let (x0, y0) = view.to_px(b.center.x, b.center.y);
            let (x1, y1) = view.to_px(front[0], front[1]);
            c.line(x0, y0, x1, y1, layer.thick, layer.color);
        }
    }
    for (gx, y) in ticks {
        c.text(4, y as i64 - 10, &format!("{gx:.0} m"), 1, TICKS);
    }
    if !caption.is_empty() {
        c.label(8, 8, caption, 1, AXES, WHITE);
    }
    // The sensor.
    let (sx, sy) = view.to_px(0.0, 0.0);
    c.fill_rect(
        sx as i64 - 3,
        sy as i64 - 6,
        sx as i64 + 4,
        sy as i64 + 1,
        AXES,
    );
    c.save_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        (info.width, info.height, buf)
    }

    fn pixel(img: &(u32, u32, Vec<u8>), x: usize, y: usize) -> [u8; 3] {
        let k = (y * img.0 as usize + x) * 3;
        [img.2[k], img.2[k + 1], img.2[k + 2]]
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("velofcn-eval-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn pr_curve_puts_a_flat_curve_where_it_belongs() {
        let path = tmp("pr.png");
        let half = [0.5; N_SAMPLE_PTS];
        let curve = |precision| PrCurve {
            precision,
            color: MODERATE,
            label: "Moderate",
        };
        pr_curve_png(&path, "Car BEV AP", &[curve(&half)]).unwrap();
        let img = decode(&path);
        // y of precision 0.5: 44 + 0.5 * 384 = 236; x of recall 0.5: 56 + 0.5 * 560 = 336.
        assert_eq!(pixel(&img, 336, 236), MODERATE);
        assert_ne!(pixel(&img, 336, 206), MODERATE);
        // The title's row and the legend's swatch (lower left: x 70..94, y 428 - 28 + 3.5) are drawn.
        assert!((56..400).any(|x| pixel(&img, x, 20) == AXES));
        assert_eq!(pixel(&img, 80, 404), MODERATE);
        assert!(pr_curve_png(&path, "", &[curve(&half[..40])]).is_err());
    }

    #[test]
    fn map_cells_follow_values_and_mask() {
        let path = tmp("map.png");
        let values = [0.0, 1.0, 0.5, 0.25, 0.0, 0.0];
        let mask = [1.0, 1.0, 1.0, 1.0, 0.0, 1.0];
        map_png(&path, "", 2, 3, &values, &mask, 0.0, 1.0, (2, 3)).unwrap();
        let img = decode(&path);
        assert_eq!((img.0, img.1), (6, 6));
        assert_eq!(pixel(&img, 0, 0), ramp(0.0));
        assert_eq!(pixel(&img, 3, 2), ramp(1.0));
        assert_eq!(pixel(&img, 2, 4), [0, 0, 0]); // masked cell (row 1, col 1)
        assert!(map_png(&path, "", 2, 3, &values[..5], &mask, 0.0, 1.0, (1, 1)).is_err());
    }

    #[test]
    fn bev_draws_boxes_at_their_place() {
        let path = tmp("bev.png");
        let view = BevView::default();
        // A car 20 m ahead, 5 m to the left, 4 m long (along x) and 2 m wide.
        let car = [Box3::new(Vector3::new(20.0, 5.0, -0.8), 4.0, 2.0, 1.5, 0.0)];
        bev_png(
            &path,
            "",
            &view,
            &[[30.0, -10.0]],
            &[BoxLayer {
                boxes: &car,
                color: DETECTION,
                thick: 1,
            }],
        )
        .unwrap();
        let img = decode(&path);
        assert_eq!((img.0, img.1), (800, 700));
        // Left edge y = 6: column (40 - 6) * 10 = 340; x from 18 to 22: rows 480..520.
        assert_eq!(pixel(&img, 340, 500), DETECTION);
        // The centre of the box is empty except for the heading line (row 500 from the centre to the front).
        assert_ne!(pixel(&img, 345, 510), DETECTION);
        assert_eq!(pixel(&img, 350, 490), DETECTION); // heading line, column of y = 5
        assert_eq!(pixel(&img, 500, 400), POINTS); // the point (30, -10)
    }
}
