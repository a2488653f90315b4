//! Parked rows along the kerb: the slots of a row of parked cars (parallel, angled or perpendicular), and the
//! draws the street layout shares.

use super::*;

pub(super) struct Slot {
    pub(super) pos: [f64; 2],
    pub(super) yaw: f64,
    pub(super) speed: f64,
    pub(super) parked: bool,
    /// The vehicle, when the layout needed its size (parked rows); otherwise drawn at placement.
    pub(super) model: Option<Model>,
    /// Clearance to other objects, metres.
    pub(super) margin: f64,
}

/// How a side's parking lane is used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Row {
    /// Cars parallel to the kerb, nose to tail.
    Parallel,
    /// Cars side by side at this angle to the street (radians, up to a right angle) in a wider bay.
    Angled(f64),
}

impl Row {
    /// Width of the parking lane, metres.
    pub(super) fn lane_width(self) -> f64 {
        match self {
            Row::Parallel => 2.3,
            Row::Angled(th) => 5.2 * th.sin() + 2.0 * th.cos() + 0.3,
        }
    }
}

/// A draw from the closed range `r` (its ends in either order).
pub(super) fn draw(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
    let (lo, hi) = (r[0].min(r[1]), r[0].max(r[1]));
    if lo < hi {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

/// A coin with probability `p` (clamped to [0, 1]).
pub(super) fn coin(rng: &mut ChaCha8Rng, p: f64) -> bool {
    rng.random_bool(p.clamp(0.0, 1.0))
}

/// A passenger car or, by `van_fraction`, a van (trucks only in traffic).
pub(super) fn vehicle(rng: &mut ChaCha8Rng, sc: &SceneConfig, parked: bool) -> Model {
    let u: f64 = rng.random();
    if u < sc.truck_fraction && !parked {
        objects::truck(rng)
    } else if u < sc.truck_fraction + sc.van_fraction {
        objects::van(rng)
    } else {
        objects::car(rng)
    }
}

/// The slots of a row of parked cars on `side` (-1 right, +1 left) of `road`, whose paved half width is `hw`,
/// in a parking lane `pw` wide; `heading` is the road's. Neighbours keep the row's gap between their bodies.
pub(super) fn parked_row(
    rng: &mut ChaCha8Rng,
    sc: &SceneConfig,
    road: &Road,
    side: f64,
    row: Row,
    hw: f64,
) -> Vec<Slot> {
    let heading = road.heading();
    let pw = row.lane_width();
    let occupancy = draw(rng, sc.parked_occupancy).clamp(0.0, 1.0);
    let forward = side < 0.0 || rng.random_bool(0.4);
    let mut slots = Vec::new();
    let mut a = rng.random_range(-55.0..-45.0);
    let mut prev_half = 0.0;
    while a < 0.9 * sc.scenery_range {
        let model = vehicle(rng, sc, true);
        let [l, w, _] = model.size;
        let gap = draw(rng, sc.parked_gap).max(0.0);
        let (pos, yaw, half) = match row {
            Row::Parallel => {
                let flip = if forward ^ rng.random_bool(0.1) {
                    0.0
                } else {
                    PI
                };
                let across = side * (hw - 0.25 - w / 2.0 + rng.random_range(-0.08..0.08));
                let centre = a + prev_half + gap + l / 2.0;
                let yaw = heading + flip + rng.random_range(-0.03..0.03);
                (road.world(centre, across), yaw, l / 2.0)
            }
            Row::Angled(th) => {
                // Side by side: the along-street step that leaves `gap` between the bodies' long sides.
                let centre = a + (prev_half + gap + w / 2.0) / th.sin();
                let nose_out = if rng.random_bool(0.2) { PI } else { 0.0 };
                let yaw = heading - side * th + nose_out + rng.random_range(-0.03..0.03);
                let across = side * (hw - pw / 2.0 + 0.15);
                (road.world(centre, across), yaw, w / 2.0)
            }
        };
        let (along, across) = road.local(pos[0], pos[1]);
        a = along;
        prev_half = half;
        if !rng.random_bool(occupancy) {
            continue;
        }
        let double = row == Row::Parallel && coin(rng, sc.double_parked_probability);
        slots.push(Slot {
            pos,
            yaw,
            speed: 0.0,
            parked: true,
            model: Some(model),
            margin: 0.12,
        });
        if double {
            let m = vehicle(rng, sc, true);
            let off = across - side * (w / 2.0 + m.size[1] / 2.0 + rng.random_range(0.3..0.7));
            slots.push(Slot {
                pos: road.world(along + rng.random_range(-1.0..1.0), off),
                yaw: yaw + rng.random_range(-0.12..0.12),
                speed: 0.0,
                parked: true,
                model: Some(m),
                margin: 0.2,
            });
        }
    }
    slots
}
