//! Street layouts: a straight road with driving lanes and parking lanes, parked rows, traffic, a parking lot,
//! sidewalks with pedestrians, poles and trees, buildings and walls behind them.

use crate::config::{SceneConfig, SimConfig};
use crate::ground::{Ground, Road};
use crate::objects::{self, Model};
use crate::world::{Actor, World};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::{FRAC_PI_2, PI};
use velofcn_geom::{Box3, bev_intersection_area};

/// Half-angle of the camera's horizontal field (KITTI P2: atan(621 / 721) = 40.7 degrees).
pub const CAMERA_HALF_FOV: f64 = 0.71;

struct Placer {
    boxes: Vec<Box3>,
    actors: Vec<Actor>,
    next_id: u64,
}

impl Placer {
    /// Adds the actor unless its footprint (grown by `margin`) overlaps an earlier one.
    fn try_add(&mut self, model: Model, pos: [f64; 2], yaw: f64, speed: f64, margin: f64) -> bool {
        let [l, w, h] = model.size;
        let b = Box3::new(
            nalgebra::Vector3::new(pos[0], pos[1], 0.0),
            l + 2.0 * margin,
            w + 2.0 * margin,
            h,
            yaw,
        );
        let r = 0.5 * b.length.hypot(b.width);
        for o in &self.boxes {
            let ro = 0.5 * o.length.hypot(o.width);
            let d = (o.center.x - pos[0]).hypot(o.center.y - pos[1]);
            if d < r + ro && bev_intersection_area(o, &b) > 0.0 {
                return false;
            }
        }
        self.boxes.push(b);
        self.next_id += 1;
        self.actors.push(Actor {
            model,
            pos,
            yaw,
            speed,
            yaw_rate: 0.0,
            track_id: self.next_id,
        });
        true
    }
}

/// Whether a ground point is in the front band where vehicles get labels: inside the camera's field and within
/// `range` metres.
pub fn in_front_band(p: [f64; 2], range: [f64; 2]) -> bool {
    let d = p[0].hypot(p[1]);
    p[0] > 0.0 && p[1].atan2(p[0]).abs() < CAMERA_HALF_FOV && d >= range[0] && d <= range[1]
}

mod parked;

use parked::{Row, Slot, coin, draw, parked_row, vehicle};

/// Generates one world: the sensor at the origin in a driving lane, 1.73 m above the road.
pub fn generate(cfg: &SimConfig, rng: &mut ChaCha8Rng) -> World {
    let sc = &cfg.scene;
    let heading = (0.04 * rng.sample::<f64, _>(StandardNormal)).clamp(-0.12, 0.12);
    let dir = [heading.cos(), heading.sin()];
    let left = [-dir[1], dir[0]];
    let lanes = rng.random_range(2..=4usize);
    let lw = rng.random_range(3.2..3.7);
    let mut rows = [None; 2]; // right, left
    for r in &mut rows {
        if coin(rng, sc.parked_row_probability) {
            *r = Some(if coin(rng, sc.angled_row_probability) {
                Row::Angled(rng.random_range(0.7..FRAC_PI_2))
            } else {
                Row::Parallel
            });
        }
    }
    let pw = rows.map(|r| r.map_or(0.0, Row::lane_width));
    let paved = lanes as f64 * lw + pw[0] + pw[1];
    let hw = paved / 2.0;
    let first_lane = -hw + pw[0];
    let forward_lanes = lanes.div_ceil(2);
    let ego_lane = rng.random_range(0..forward_lanes);
    let ego_across = first_lane + (ego_lane as f64 + 0.5) * lw;
    let road = Road {
        origin: [-ego_across * left[0], -ego_across * left[1]],
        dir,
        half_width: hw,
        lane_width: lw,
    };
    let s = sc.max_slope;
    let slope = [rng.random_range(-s..=s), rng.random_range(-s..=s) * 0.5];
    let mut wave = || {
        let k = rng.random_range(0.03..0.12);
        let a: f64 = rng.random_range(0.0..PI);
        [
            k * a.cos(),
            k * a.sin(),
            sc.undulation * rng.random_range(0.3..1.0),
            rng.random_range(0.0..PI),
        ]
    };
    let waves = [wave(), wave()];
    let kerb = |rng: &mut ChaCha8Rng| {
        if coin(rng, sc.kerb_probability) {
            draw(rng, sc.kerb_height).clamp(0.0, 0.5)
        } else {
            0.0
        }
    };
    let kerbs = [kerb(rng), kerb(rng)];
    let ground = Ground::new(cfg.sensor.height, slope, waves, road).with_kerb(kerbs);
    let mut placer = Placer {
        boxes: Vec::new(),
        actors: Vec::new(),
        next_id: 0,
    };
    // The ego vehicle's own footprint.
    placer.boxes.push(Box3::new(
        nalgebra::Vector3::zeros(),
        5.0,
        2.2,
        1.6,
        heading,
    ));

    // Vehicle slots: parked rows along the kerbs (placed first, nearest first, so that the rows stay dense),
    // traffic in the lanes, maybe a parking lot.
    let mut row_slots = Vec::new();
    for (side, row) in [-1.0, 1.0].into_iter().zip(rows) {
        if let Some(row) = row {
            row_slots.extend(parked_row(rng, sc, &road, side, row, hw));
        }
    }
    let dist = |s: &Slot| s.pos[0].hypot(s.pos[1]);
    row_slots.sort_by(|a, b| dist(a).total_cmp(&dist(b)));
    let mut slots = Vec::new();
    for lane in 0..lanes {
        let across = first_lane + (lane as f64 + 0.5) * lw;
        let forward = lane < forward_lanes;
        let speed = if lane == ego_lane {
            0.0
        } else {
            rng.random_range(6.0..14.0)
        };
        let mut a = rng.random_range(-60.0..-40.0);
        while a < 90.0 {
            let p = road.world(a, across + rng.random_range(-0.3..0.3));
            let yaw = heading + if forward { 0.0 } else { PI } + rng.random_range(-0.03..0.03);
            slots.push(Slot {
                pos: p,
                yaw,
                speed,
                parked: false,
                model: None,
                margin: 0.35,
            });
            a += rng.random_range(9.0..35.0);
        }
    }
    let lot_side = if rng.random_bool(0.3) {
        Some(if rng.random_bool(0.5) { 1.0 } else { -1.0 })
    } else {
        None
    };
    if let Some(side) = lot_side {
        for row in 0..2 {
            let across = side * (hw + 4.0 + 2.6 + row as f64 * 5.6);
            let facing = if row == 0 { -side } else { side } * FRAC_PI_2;
            let mut a = rng.random_range(-30.0..0.0);
            while a < 70.0 {
                if rng.random_bool(0.7) {
                    let p = road.world(a, across);
                    slots.push(Slot {
                        pos: p,
                        yaw: heading + facing + rng.random_range(-0.08..0.08),
                        speed: 0.0,
                        parked: true,
                        model: None,
                        margin: 0.35,
                    });
                }
                a += rng.random_range(2.6..3.1);
            }
        }
    }
    slots.shuffle(rng);
    let want_front = rng.random_range(0..=sc.max_front_vehicles);
    // Half of the (shuffled) traffic and lot slots first, then the parked rows, then the other half, so that
    // neither crowds the other out of the quotas.
    let (mut front, mut other) = (0, 0);
    let later = slots.split_off(slots.len() / 2);
    for slot in slots.into_iter().chain(row_slots).chain(later) {
        let is_front = in_front_band(slot.pos, sc.vehicle_range);
        if (is_front && front >= want_front) || (!is_front && other >= sc.max_other_vehicles) {
            continue;
        }
        let model = match slot.model {
            Some(m) => m,
            None => vehicle(rng, sc, slot.parked),
        };
        if placer.try_add(model, slot.pos, slot.yaw, slot.speed, slot.margin) {
            if is_front {
                front += 1;
            } else {
                other += 1;
            }
        }
    }

    // Cyclists near the right edge of the driving lanes, pedestrians on the sidewalks.
    for _ in 0..rng.random_range(0..=sc.max_cyclists) {
        let p = road.world(
            rng.random_range(-20.0..60.0),
            first_lane + rng.random_range(0.5..1.0),
        );
        let m = objects::cyclist(rng);
        let speed = rng.random_range(2.5..6.0);
        placer.try_add(m, p, heading + rng.random_range(-0.05..0.05), speed, 0.3);
    }
    for _ in 0..rng.random_range(0..=sc.max_pedestrians) {
        let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let p = road.world(
            rng.random_range(-20.0..50.0),
            side * (hw + rng.random_range(0.6..3.2)),
        );
        let m = objects::pedestrian(rng);
        let walking = rng.random_bool(0.7);
        let yaw = if walking {
            heading + if rng.random_bool(0.5) { 0.0 } else { PI } + rng.random_range(-0.2..0.2)
        } else {
            rng.random_range(-PI..PI)
        };
        let speed = if walking {
            rng.random_range(0.8..1.6)
        } else {
            0.0
        };
        placer.try_add(m, p, yaw, speed, 0.2);
    }

    // Scenery within `scenery_range`: poles at the kerb, trees and bushes on the pavement, hedges at the kerb or
    // the back of the pavement, fences behind it, buildings (with gaps) or walls at the facade distance.
    let reach = sc.scenery_range;
    let along = |rng: &mut ChaCha8Rng| rng.random_range(-0.75 * reach..0.95 * reach);
    for side in [-1.0, 1.0] {
        let sidewalk = draw(rng, sc.sidewalk_width).max(0.5);
        let back = hw + sidewalk;
        let lot = lot_side == Some(side);
        let facade = draw(rng, sc.building_distance).max(back + 0.6) + if lot { 14.0 } else { 0.0 };
        for _ in 0..rng.random_range(0..=sc.max_poles / 2) {
            let p = road.world(along(rng), side * (hw + 0.4));
            placer.try_add(objects::pole(rng), p, heading, 0.0, 0.1);
        }
        for _ in 0..rng.random_range(0..=sc.max_vegetation / 2) {
            let p = road.world(
                along(rng),
                side * (hw + rng.random_range(1.2..sidewalk.max(1.3))),
            );
            let m = objects::vegetation(rng);
            placer.try_add(m, p, rng.random_range(-PI..PI), 0.0, 0.0);
        }
        if coin(rng, sc.hedge_probability) {
            let at_kerb = rng.random_bool(0.4);
            let mut a = rng.random_range(-0.75 * reach..-0.5 * reach);
            while a < 0.9 * reach {
                let len = rng.random_range(3.0..12.0);
                if rng.random_bool(0.7) {
                    let m = objects::hedge(rng, len);
                    let off = if at_kerb {
                        hw + 0.3
                    } else {
                        back - m.size[1] - 0.1
                    };
                    let p = road.world(a + len / 2.0, side * (off + m.size[1] / 2.0));
                    placer.try_add(m, p, heading, 0.0, 0.0);
                }
                a += len + rng.random_range(0.5..8.0);
            }
        }
        if coin(rng, sc.fence_probability) {
            let mut a = rng.random_range(-0.75 * reach..-0.5 * reach);
            while a < 0.9 * reach {
                let len = rng.random_range(4.0..20.0);
                if rng.random_bool(0.75) {
                    let p = road.world(a + len / 2.0, side * (back + 0.1));
                    placer.try_add(objects::fence(rng, len), p, heading, 0.0, 0.0);
                }
                a += len + rng.random_range(0.0..6.0);
            }
        }
        let build = coin(rng, sc.building_probability);
        let mut a = rng.random_range(-reach..-0.8 * reach);
        while a < reach {
            let len = rng.random_range(10.0..40.0f64).min(reach + 5.0 - a);
            if len < 4.0 {
                break;
            }
            if build && rng.random_bool(0.8) {
                let depth = rng.random_range(8.0..16.0);
                let p = road.world(
                    a + len / 2.0,
                    side * (facade + rng.random_range(0.0..3.0) + depth / 2.0),
                );
                placer.try_add(objects::building(rng, len, depth), p, heading, 0.0, 0.0);
            } else if rng.random_bool(0.4) {
                let p = road.world(a + len / 2.0, side * (back + 0.3));
                placer.try_add(objects::building(rng, len, 0.3), p, heading, 0.0, 0.0);
            }
            a += len + rng.random_range(0.0..15.0);
        }
    }
    // Gentle turns for some moving vehicles, for the tracker.
    for a in &mut placer.actors {
        if a.speed > 2.0 && rng.random_bool(0.3) {
            a.yaw_rate = rng.random_range(-0.04..0.04);
        }
    }
    World {
        ground,
        actors: placer.actors,
    }
}

#[cfg(test)]
mod tests;
