//! **Not in the paper.** Refits each detection's box to the scan's points: an L-shape fit of the heading, then
//! the sensor-facing faces moved onto the points.
//!
//! The network's box is a regression from one cell's view; its heading is typically a few degrees off and its
//! faces a few decimetres off the car's surface, which at BEV IoU 0.7 decides a hit. The points the lidar saw on
//! the car pin both down. For each detection:
//!
//! 1. **Points.** The valid points of the point map inside the box grown by `margin` in length and width, above
//!    its bottom plus `clearance` (the ground) and below its top plus `clearance`. Fewer than `min_points`: the
//!    box is kept.
//! 2. **Heading.** Over headings `yaw + k * yaw_step` within `yaw_range` of the network's, the one minimising the
//!    closeness cost `sum_i min(d_a(i), d_b(i))`, where `d_a(i)` is point i's distance to the nearer of the two
//!    extreme lines of the points along the heading and `d_b(i)` likewise across it: the points of a car seen
//!    from one side form an L on two faces, and the cost is least when the box's axes lie along them. Ties go to
//!    the heading nearest the network's. A range below 45 degrees keeps the network's choice of which axis is the
//!    length.
//! 3. **Size and faces.** Points gathered beyond a face that does not face the sensor (in the margin) count only
//!    when a chain of steps of at most `gap` along that axis links them to the face: a car parked `gap` or more behind
//!    or beside is not taken for this one's end. Beyond a face that the sensor sees, every point counts (that face may
//!    be where the box is short). The points' extents along and across the heading (trimmed by `trim` at each end)
//!    bound the length and width from below. Along each axis, when the sensor lies beyond one face, that face is what
//!    the lidar saw: the box moves so it lies on the points' extreme on that side, unless points of the map's edge
//!    columns lie within `face_band` of it (a car cut by the field of view ends in no face). When the sensor lies
//!    between the faces (a car seen broadside has both ends in view) and the points span at least `full_span` of the
//!    box along that axis, the box is centred on them; otherwise that axis is not moved. Each move is at most
//!    `max_shift`.
//!
//! This repeats up to `passes` times, each gathering the points with the last pass's box: a first box a few degrees
//! and decimetres off can cut off a car's end. It stops early once a pass leaves the box in place (within 1 mm and
//! 0.01 degrees). The height, the vertical centre and the NMS's removals are unchanged.

use crate::config::SizeGate;
use crate::error::{Result, invalid};
use crate::grid::PointGrid;
use crate::heading::ProfileConfig;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use velofcn_geom::{Box3, wrap_angle};

/// Settings of the point fit (the `[detect.fit]` table); disabled by default, the paper's box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PointFitConfig {
    /// Whether detections are refitted to the points.
    pub enabled: bool,
    /// Metres by which the box grows in length and width to gather its points.
    pub margin: f64,
    /// Points lower than the box's bottom plus this (metres) are ground and ignored; the gather also reaches this
    /// far above the top.
    pub clearance: f64,
    /// Fewer points than this leave the box as the network made it.
    pub min_points: usize,
    /// Half-width of the heading search around the network's heading, degrees (at most 90).
    pub yaw_range_deg: f64,
    /// Step of the heading search, degrees.
    pub yaw_step_deg: f64,
    /// Fraction of the points ignored at each end of an extent (robustness to strays), in [0, 0.25].
    pub trim: f64,
    /// Largest move of the centre along either axis, metres.
    pub max_shift: f64,
    /// With the sensor between a box's two faces on an axis, the fraction of the box's size the points must
    /// span on that axis for the box to be centred on them, in [0.5, 1].
    pub full_span: f64,
    /// Most rounds of gathering and fitting, in [1, 5]; the fit stops early once a round changes nothing.
    pub passes: u32,
    /// A fitted detection whose points span less than this fraction of both its length and its width is dropped
    /// (and counted in `DetectStats::implausible`); in [0, 1], 0 keeps all.
    pub min_span: f64,
    /// The heading search looks at every k-th point, k chosen so at most this many (>= 16) are looked at; the
    /// extents use all. Bounds the cost of near cars of thousands of points.
    pub search_points: usize,
    /// An extreme of the points with a point of the map's first or last column within this many metres is the
    /// field of view, not a face, and is not moved onto.
    pub face_band: f64,
    /// Points in the margin beyond a face count for the extents only when linked to the face by steps of at
    /// most this many metres along that axis (0: all count).
    pub gap: f64,
    /// Whether each NMS pick is fitted before it removes the candidates inside it: the removal then uses the box
    /// moved and turned onto the points, so the candidates on the car's seen faces go with it (instead of
    /// picking duplicates) and fewer of a close neighbour's do. A fitted box that the size gate would drop
    /// (with `size_gate.enabled`; often a fit stretched over two parked cars) is not used: the pick keeps its
    /// network box, so it does not remove the neighbour's candidates, and its detection is dropped (counted in
    /// `DetectStats::implausible`) without the refit, which from the same box would give the same fit. The fit
    /// stage then refits the other detections from their boxes.
    pub before_removal: bool,
    /// Whether a fit that the size gate would drop for being wider than a car is tried once more from the box
    /// turned a quarter-turn (same length and width). In a row of parked cars the network's box often lies across
    /// the car, its length along the row; the heading search (at most 45 degrees either way) cannot turn it, so
    /// the fit grows the width to the car's length and the gate drops a car it had found. Only with
    /// `size_gate.enabled`.
    pub quarter_turn: bool,
}

impl Default for PointFitConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            margin: 0.5,
            clearance: 0.3,
            min_points: 10,
            yaw_range_deg: 45.0,
            yaw_step_deg: 1.0,
            trim: 0.02,
            max_shift: 0.8,
            full_span: 0.8,
            passes: 2,
            min_span: 0.0,
            search_points: 256,
            face_band: 0.3,
            gap: 0.3,
            before_removal: false,
            quarter_turn: false,
        }
    }
}

impl PointFitConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        let finite_in = |field: &'static str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(invalid(field, format!("must be in [{lo}, {hi}], got {v}")))
            }
        };
        finite_in("fit.margin", self.margin, 0.0, 10.0)?;
        finite_in("fit.clearance", self.clearance, 0.0, 3.0)?;
        finite_in("fit.yaw_range_deg", self.yaw_range_deg, 0.0, 90.0)?;
        finite_in("fit.yaw_step_deg", self.yaw_step_deg, 0.05, 45.0)?;
        finite_in("fit.trim", self.trim, 0.0, 0.25)?;
        finite_in("fit.max_shift", self.max_shift, 0.0, 10.0)?;
        finite_in("fit.full_span", self.full_span, 0.5, 1.0)?;
        finite_in("fit.min_span", self.min_span, 0.0, 1.0)?;
        finite_in("fit.face_band", self.face_band, 0.0, 2.0)?;
        finite_in("fit.gap", self.gap, 0.0, 2.0)?;
        if !(1..=5).contains(&self.passes) {
            return Err(invalid("fit.passes", "must be in [1, 5]"));
        }
        if self.search_points < 16 {
            return Err(invalid("fit.search_points", "must be >= 16"));
        }
        if self.min_points < 3 {
            return Err(invalid("fit.min_points", "must be >= 3"));
        }
        Ok(())
    }
}

/// The scan's points and the fit's scratch buffers, reused between frames.
#[derive(Debug, Default, Clone)]
pub(crate) struct PointFitter {
    points: Vec<Vector3<f64>>,
    /// Whether each point lies in the map's first or last column.
    at_edge: Vec<bool>,
    /// Each point's vehicle probability.
    vehicle: Vec<f32>,
    grid: PointGrid,
    /// The gathered points relative to the box centre (BEV), and their coordinates along and across a heading.
    local: Vec<[f64; 2]>,
    edge: Vec<bool>,
    along: Vec<f64>,
    across: Vec<f64>,
    /// The points the heading search looks at, coordinate-major (`closeness`).
    xs: Vec<f64>,
    ys: Vec<f64>,
    /// The margin points beyond one face, sorted (for the gap cut).
    tail: Vec<f64>,
    /// The last pass's span: see [`PointFitter::span`].
    span: f64,
}

impl PointFitter {
    /// Forgets the last frame's points.
    pub(crate) fn clear(&mut self) {
        self.points.clear();
        self.at_edge.clear();
        self.vehicle.clear();
    }

    /// Adds one valid point of the scan (sensor frame); `at_edge`: it lies in the map's first or last column;
    /// `vehicle`: its vehicle probability.
    pub(crate) fn push(&mut self, p: Vector3<f64>, at_edge: bool, vehicle: f32) {
        self.points.push(p);
        self.at_edge.push(at_edge);
        self.vehicle.push(vehicle);
    }

    /// Indexes the points pushed since [`PointFitter::clear`]; call once before [`PointFitter::fit_gated`].
    pub(crate) fn index(&mut self) {
        self.grid.build(self.points.iter().map(|p| (p.x, p.y)));
    }

    /// [`PointFitter::fit_within`] with no bounds: every pass runs (the tests' reference).
    #[cfg(test)]
    pub(crate) fn fit(&mut self, cfg: &PointFitConfig, b: &Box3) -> Option<Box3> {
        self.fit_within(cfg, b, f64::INFINITY, f64::INFINITY)
    }

    /// The box refitted to the indexed points, or `None` when the first pass gathered fewer than `min_points`
    /// (or the gap cut left none of them). The passes stop early once the box is longer than `max_length` or
    /// wider than `max_width`: a pass never shrinks a box (each size is at least the last pass's), so the passes
    /// left could not bring it back. Whether the result is within the bounds is the same as with every pass, and
    /// a result within them is the same box.
    fn fit_within(
        &mut self,
        cfg: &PointFitConfig,
        b: &Box3,
        max_length: f64,
        max_width: f64,
    ) -> Option<Box3> {
        let mut fitted = self.fit_once(cfg, b)?;
        for _ in 1..cfg.passes {
            if fitted.length > max_length || fitted.width > max_width {
                break;
            }
            match self.fit_once(cfg, &fitted) {
                Some(f) => {
                    let settled = same_box(&f, &fitted);
                    fitted = f;
                    if settled {
                        break;
                    }
                }
                None => break,
            }
        }
        Some(fitted)
    }

    /// The fit of `b` checked against the size gate (its passes bounded by the gate's maxima,
    /// [`PointFitter::fit_within`]): `Some(Ok(box))` when the gate admits the fit, `Some(Err(box))` when it does
    /// not (the first fit), `None` with too few points. With `cfg.quarter_turn`, a fit the gate drops for its
    /// width (wider than a car: the box may lie across its car) is tried again from `b` turned by 90 degrees, and
    /// that fit is used when the gate admits it. [`PointFitter::span`] is then the last fit's.
    pub(crate) fn fit_gated(
        &mut self,
        cfg: &PointFitConfig,
        gate: &SizeGate,
        b: &Box3,
    ) -> Option<std::result::Result<Box3, Box3>> {
        let (max_length, max_width) = if gate.enabled {
            (gate.max_length, gate.max_width)
        } else {
            (f64::INFINITY, f64::INFINITY)
        };
        let first = self.fit_within(cfg, b, max_length, max_width)?;
        if gate.admits(first.length, first.width) {
            return Some(Ok(first));
        }
        if cfg.quarter_turn && first.width > gate.max_width {
            let turned = Box3 {
                yaw: wrap_angle(b.yaw + std::f64::consts::FRAC_PI_2),
                ..*b
            };
            if let Some(f) = self.fit_within(cfg, &turned, max_length, max_width)
                && gate.admits(f.length, f.width)
            {
                return Some(Ok(f));
            }
        }
        Some(Err(first))
    }

    /// How much of the last fitted box its points span: the larger of their trimmed extent over the length and
    /// over the width, in [0, 1]. A car shows at least one whole face; a pedestrian or a cyclist given a car's
    /// box does not.
    pub(crate) fn span(&self) -> f64 {
        self.span
    }

    /// The box's purity: the mean vehicle probability of the indexed points the fit would gather for `b` (see
    /// step 1 of the module docs), or `None` when there are none. See [`crate::RankConfig`].
    pub(crate) fn purity(&self, cfg: &PointFitConfig, b: &Box3) -> Option<f64> {
        let (mut sum, mut n) = (0.0, 0usize);
        for_each_gathered(&self.points, &self.grid, cfg, b, |i| {
            sum += f64::from(self.vehicle[i]);
            n += 1;
        });
        (n > 0).then(|| sum / n as f64)
    }

    /// The near-end step of box `b` ([`ProfileConfig`]): over the indexed points inside `b` grown by the
    /// profile's `margin` in length and width and above its bottom plus the fit's `clearance`, the distance along
    /// the box's axis, towards the sensor, from the nearest point to the nearest point higher than `high` times
    /// the box height above its bottom. `None` with fewer than `min_high_points` such high points, or fewer than
    /// the fit's `min_points` points.
    pub(crate) fn end_step(
        &self,
        cfg: &PointFitConfig,
        profile: &ProfileConfig,
        b: &Box3,
    ) -> Option<f64> {
        let gather = PointFitConfig {
            margin: profile.margin,
            ..*cfg
        };
        let (s, c) = b.yaw.sin_cos();
        // The sensor (origin) lies on this side of the box along its axis.
        let toward = if c * b.center.x + s * b.center.y > 0.0 {
            -1.0
        } else {
            1.0
        };
        let z_high = b.center.z - b.height / 2.0 + profile.high * b.height;
        let (mut near, mut near_high) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let (mut n, mut n_high) = (0usize, 0usize);
        for_each_gathered(&self.points, &self.grid, &gather, b, |i| {
            let p = &self.points[i];
            let a = toward * (c * (p.x - b.center.x) + s * (p.y - b.center.y));
            near = near.max(a);
            n += 1;
            if p.z > z_high {
                near_high = near_high.max(a);
                n_high += 1;
            }
        });
        (n >= cfg.min_points && n_high >= profile.min_high_points).then_some(near - near_high)
    }

    /// One pass: gather, heading search, size and faces.
    fn fit_once(&mut self, cfg: &PointFitConfig, b: &Box3) -> Option<Box3> {
        let Self {
            points,
            at_edge,
            grid,
            local,
            edge,
            along,
            across,
            xs,
            ys,
            tail,
            span,
            ..
        } = self;
        local.clear();
        edge.clear();
        for_each_gathered(points, grid, cfg, b, |i| {
            local.push([points[i].x - b.center.x, points[i].y - b.center.y]);
            edge.push(at_edge[i]);
        });
        if local.len() < cfg.min_points {
            return None;
        }
        let steps = (cfg.yaw_range_deg / cfg.yaw_step_deg).floor() as i64;
        // The search looks at every `stride`-th point: at most `search_points` of them.
        let stride = local.len().div_ceil(cfg.search_points);
        xs.clear();
        ys.clear();
        for &[x, y] in local.iter().step_by(stride) {
            xs.push(x);
            ys.push(y);
        }
        let yaw = search_heading(xs, ys, b.yaw, cfg.yaw_step_deg.to_radians(), steps);
        let (s, c) = yaw.sin_cos();
        along.clear();
        across.clear();
        for &[dx, dy] in local.iter() {
            along.push(c * dx + s * dy);
            across.push(-s * dx + c * dy);
        }
        // The sensor (origin) in the box's frame.
        let (sa, sb) = (
            -(c * b.center.x + s * b.center.y),
            s * b.center.x - c * b.center.y,
        );
        if cfg.gap > 0.0 {
            let ab = linked(along, b.length / 2.0, sa, cfg.gap, tail);
            let bb = linked(across, b.width / 2.0, sb, cfg.gap, tail);
            let inside = |v: f64, (lo, hi): (f64, f64)| v >= lo && v <= hi;
            let mut k = 0;
            for i in 0..along.len() {
                if inside(along[i], ab) && inside(across[i], bb) {
                    (along[k], across[k]) = (along[i], across[i]);
                    k += 1;
                }
            }
            along.truncate(k);
            across.truncate(k);
            if k == 0 {
                return None;
            }
        }
        let (a_lo, a_hi) = trimmed_extent(along, cfg.trim);
        let (b_lo, b_hi) = trimmed_extent(across, cfg.trim);
        let length = b.length.max(a_hi - a_lo);
        let width = b.width.max(b_hi - b_lo);
        *span = ((a_hi - a_lo) / length).max((b_hi - b_lo) / width);
        // Which extremes are the field of view's cut: [along lo, along hi, across lo, across hi].
        let cut = faces_cut(local, edge, yaw, [a_lo, a_hi, b_lo, b_hi], cfg.face_band);
        let shift = |lo, hi, sensor, size, cut: [bool; 2]| {
            face_shift(lo, hi, sensor, size, cfg.full_span, cut)
                .clamp(-cfg.max_shift, cfg.max_shift)
        };
        let da = shift(a_lo, a_hi, sa, length, [cut[0], cut[1]]);
        let db = shift(b_lo, b_hi, sb, width, [cut[2], cut[3]]);
        let center = Vector3::new(
            b.center.x + c * da - s * db,
            b.center.y + s * da + c * db,
            b.center.z,
        );
        Some(Box3 {
            center,
            length,
            width,
            height: b.height,
            yaw: wrap_angle(yaw),
        })
    }
}

/// Calls `f` with the index of each of `points` (indexed by `grid`) inside `b` grown by `cfg.margin` in length and
/// width, above its bottom plus `cfg.clearance` and below its top plus `cfg.clearance`.
fn for_each_gathered(
    points: &[Vector3<f64>],
    grid: &PointGrid,
    cfg: &PointFitConfig,
    b: &Box3,
    mut f: impl FnMut(usize),
) {
    let (s, c) = b.yaw.sin_cos();
    let (hl, hw) = (b.length / 2.0 + cfg.margin, b.width / 2.0 + cfg.margin);
    let reach = hl.hypot(hw);
    let (z0, z1) = (
        b.center.z - b.height / 2.0 + cfg.clearance,
        b.center.z + b.height / 2.0 + cfg.clearance,
    );
    grid.for_each_near(
        b.center.x - reach,
        b.center.x + reach,
        b.center.y - reach,
        b.center.y + reach,
        |i| {
            let p = &points[i];
            let (dx, dy) = (p.x - b.center.x, p.y - b.center.y);
            if (c * dx + s * dy).abs() <= hl
                && (-s * dx + c * dy).abs() <= hw
                && p.z > z0
                && p.z < z1
            {
                f(i);
            }
        },
    );
}

/// Whether a pass left the box where it was (within 1 mm and 0.01 degrees): the next would gather the same points
/// and give it again.
fn same_box(a: &Box3, b: &Box3) -> bool {
    const MM: f64 = 1e-3;
    (a.center - b.center).norm() < MM
        && (a.length - b.length).abs() < MM
        && (a.width - b.width).abs() < MM
        && wrap_angle(a.yaw - b.yaw).abs() < 0.01f64.to_radians()
}

/// The heading `yaw0 + k * step`, `|k| <= steps`, of least closeness cost of the points `(xs[i], ys[i])`: first
/// over every third `k`, then over the two steps either side of the best of those (the cost varies little over a
/// few steps, and this looks at about 3x fewer headings). On equal cost the heading nearest `yaw0` wins.
fn search_heading(xs: &[f64], ys: &[f64], yaw0: f64, step: f64, steps: i64) -> f64 {
    let avx2 = crate::index::has_avx2();
    let mut best = (f64::INFINITY, 0i64);
    let try_k = |k: i64, best: &mut (f64, i64)| {
        let cost = closeness(avx2, xs, ys, yaw0 + k as f64 * step);
        if cost < best.0 || (cost == best.0 && k.abs() < best.1.abs()) {
            *best = (cost, k);
        }
    };
    for k in (-steps..=steps).filter(|k| k % 3 == 0) {
        try_k(k, &mut best);
    }
    let centre = best.1;
    for k in [centre - 2, centre - 1, centre + 1, centre + 2] {
        if k.abs() <= steps && k % 3 != 0 {
            try_k(k, &mut best);
        }
    }
    yaw0 + best.1 as f64 * step
}

/// The range `[lo, hi]` of `v` (coordinates along one axis, the box centred at 0 with half-size `half`, the
/// sensor at `sensor`) that the gap cut keeps: everything within the faces; beyond a face the sensor lies beyond
/// (it faces the sensor), everything; beyond the others, the values that a chain of steps of at most `gap`,
/// starting at the face, reaches. `tail` is scratch.
fn linked(v: &[f64], half: f64, sensor: f64, gap: f64, tail: &mut Vec<f64>) -> (f64, f64) {
    let mut reach = |sign: f64| {
        if sign * sensor > half {
            return f64::INFINITY;
        }
        tail.clear();
        tail.extend(v.iter().map(|&x| sign * x).filter(|&x| x > half));
        tail.sort_unstable_by(f64::total_cmp);
        let mut end = half;
        for &x in tail.iter() {
            if x - end > gap {
                break;
            }
            end = x;
        }
        end
    };
    let hi = reach(1.0);
    (-reach(-1.0), hi)
}

/// The values at ranks `trim * (n - 1)` and `(1 - trim) * (n - 1)` (rounded) of a non-empty slice, which it
/// reorders.
fn trimmed_extent(v: &mut [f64], trim: f64) -> (f64, f64) {
    let last = v.len() - 1;
    let lo = (trim * last as f64).round() as usize;
    let hi = last - lo;
    let a = *v.select_nth_unstable_by(lo, f64::total_cmp).1;
    let b = *v.select_nth_unstable_by(hi, f64::total_cmp).1;
    (a, b)
}

/// Whether each extreme (`ext`: along lo, along hi, across lo, across hi) is the map's field of view rather than
/// a face: some point within `band` of it lies in an edge column of the map.
fn faces_cut(local: &[[f64; 2]], edge: &[bool], yaw: f64, ext: [f64; 4], band: f64) -> [bool; 4] {
    let (s, c) = yaw.sin_cos();
    let mut cut = [false; 4];
    for (&[dx, dy], _) in local.iter().zip(edge).filter(|(_, e)| **e) {
        let (a, b) = (c * dx + s * dy, -s * dx + c * dy);
        for (k, v) in [a, a, b, b].into_iter().enumerate() {
            cut[k] |= (v - ext[k]).abs() <= band;
        }
    }
    cut
}

/// How far to move a box of size `size` along one axis (centred at 0) so that its sensor-facing face lies on the
/// points' extreme on that side, unless `cut` says that extreme is the field of view (`[lo, hi]`). With the
/// sensor (at `sensor` on the axis) between the faces: the move that centres the box on the points `[lo, hi]` if
/// they span at least `full_span * size`, else 0.
fn face_shift(lo: f64, hi: f64, sensor: f64, size: f64, full_span: f64, cut: [bool; 2]) -> f64 {
    let half = size / 2.0;
    if sensor > half {
        if cut[1] { 0.0 } else { hi - half }
    } else if sensor < -half {
        if cut[0] { 0.0 } else { lo + half }
    } else if hi - lo >= full_span * size {
        (lo + hi) / 2.0
    } else {
        0.0
    }
}

mod closeness;
use closeness::closeness;

#[cfg(test)]
mod tests;
