//! Moving actors on a ground, turned into a [`Scene`] at any time.

use crate::ground::Ground;
use crate::objects::Model;
use crate::scene::{NO_OWNER, Primitive, Scene, SimObject};
use crate::shape::Shape;
use nalgebra::Vector3;
use velofcn_geom::Box3;

/// An object placed in the world, moving at constant speed along its heading and turning at a constant rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Actor {
    /// Parts and label size.
    pub model: Model,
    /// Ground position (x, y) at t = 0, lidar frame.
    pub pos: [f64; 2],
    /// Heading at t = 0, radians.
    pub yaw: f64,
    /// Speed along the heading, m/s.
    pub speed: f64,
    /// Turn rate, rad/s.
    pub yaw_rate: f64,
    /// Ground-truth track id (unique within a world).
    pub track_id: u64,
}

impl Actor {
    /// Position and heading at time `t` seconds (exact constant-turn-rate motion).
    pub fn pose_at(&self, t: f64) -> ([f64; 2], f64) {
        let yaw = self.yaw + self.yaw_rate * t;
        if self.yaw_rate.abs() < 1e-9 {
            let (s, c) = self.yaw.sin_cos();
            return (
                [
                    self.pos[0] + self.speed * t * c,
                    self.pos[1] + self.speed * t * s,
                ],
                yaw,
            );
        }
        let k = self.speed / self.yaw_rate;
        (
            [
                self.pos[0] + k * (yaw.sin() - self.yaw.sin()),
                self.pos[1] - k * (yaw.cos() - self.yaw.cos()),
            ],
            yaw,
        )
    }

    /// The label box at time `t` (on the ground under the actor).
    pub fn box_at(&self, ground: &Ground, t: f64) -> Box3 {
        let (p, yaw) = self.pose_at(t);
        let [l, w, h] = self.model.size;
        let base = ground.height(p[0], p[1]);
        Box3::new(Vector3::new(p[0], p[1], base + h / 2.0), l, w, h, yaw)
    }
}

/// A ground and its actors: everything needed to render any frame of a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// The ground.
    pub ground: Ground,
    /// Everything on it.
    pub actors: Vec<Actor>,
}

impl World {
    /// Fills `scene` with the world at time `t`: every part moved to its actor's pose, and one [`SimObject`] per
    /// labelled actor (its primitives carry the object's index as owner).
    pub fn scene_at(&self, t: f64, scene: &mut Scene) {
        scene.ground = self.ground;
        scene.prims.clear();
        scene.objects.clear();
        for a in &self.actors {
            let (p, yaw) = a.pose_at(t);
            let base = self.ground.height(p[0], p[1]);
            let owner = match a.model.kind {
                Some(kind) => {
                    let (s, c) = yaw.sin_cos();
                    scene.objects.push(SimObject {
                        kind,
                        bbox: a.box_at(&self.ground, t),
                        track_id: a.track_id,
                        velocity: Vector3::new(a.speed * c, a.speed * s, 0.0),
                    });
                    (scene.objects.len() - 1) as u32
                }
                None => NO_OWNER,
            };
            let (s, c) = yaw.sin_cos();
            let to_world = |x: f64, y: f64| [p[0] + c * x - s * y, p[1] + s * x + c * y];
            let compose = |r: [f64; 2]| [c * r[0] - s * r[1], s * r[0] + c * r[1]];
            for part in &a.model.parts {
                let shape = match part.shape {
                    Shape::Prism {
                        c: pc,
                        half,
                        rot,
                        z,
                    } => Shape::Prism {
                        c: to_world(pc[0], pc[1]),
                        half,
                        rot: compose(rot),
                        z: [z[0] + base, z[1] + base],
                    },
                    Shape::Cylinder { c: pc, r, z } => Shape::Cylinder {
                        c: to_world(pc[0], pc[1]),
                        r,
                        z: [z[0] + base, z[1] + base],
                    },
                    Shape::Ellipsoid { c: pc, r, rot } => {
                        let w = to_world(pc[0], pc[1]);
                        Shape::Ellipsoid {
                            c: [w[0], w[1], pc[2] + base],
                            r,
                            rot: compose(rot),
                        }
                    }
                };
                scene.prims.push(Primitive {
                    shape,
                    material: part.material,
                    owner,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ground::Road;
    use crate::objects::car;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn turning_motion_matches_small_step_integration() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let a = Actor {
            model: car(&mut rng),
            pos: [10.0, 2.0],
            yaw: 0.4,
            speed: 9.0,
            yaw_rate: 0.15,
            track_id: 1,
        };
        let (mut x, mut y, mut yaw) = (10.0, 2.0, 0.4f64);
        let dt = 1e-4;
        for _ in 0..30_000 {
            let mid = yaw + 0.5 * 0.15 * dt;
            x += 9.0 * dt * mid.cos();
            y += 9.0 * dt * mid.sin();
            yaw += 0.15 * dt;
        }
        let (p, ty) = a.pose_at(3.0);
        assert!((p[0] - x).abs() < 1e-6 && (p[1] - y).abs() < 1e-6 && (ty - yaw).abs() < 1e-9);
    }

    #[test]
    fn every_part_lies_in_the_label_box() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let road = Road {
            origin: [0.0, 0.0],
            dir: [1.0, 0.0],
            half_width: 7.0,
            lane_width: 3.5,
        };
        let ground = Ground::new(
            1.73,
            [0.01, 0.0],
            [[0.05, 0.0, 0.03, 0.0], [0.0, 0.1, 0.02, 0.0]],
            road,
        );
        for k in 0..30 {
            let model = match k % 5 {
                0 => crate::objects::van(&mut rng),
                1 => crate::objects::truck(&mut rng),
                2 => crate::objects::pedestrian(&mut rng),
                3 => crate::objects::cyclist(&mut rng),
                _ => car(&mut rng),
            };
            let world = World {
                ground,
                actors: vec![Actor {
                    model,
                    pos: [12.0, -3.0],
                    yaw: 0.3 * k as f64,
                    speed: 0.0,
                    yaw_rate: 0.0,
                    track_id: 7,
                }],
            };
            let mut scene = Scene {
                ground,
                prims: Vec::new(),
                objects: Vec::new(),
            };
            world.scene_at(0.0, &mut scene);
            let b = scene.objects[0].bbox;
            for p in &scene.prims {
                let pts: Vec<Vector3<f64>> = match p.shape {
                    Shape::Prism { c, half, rot, z } => {
                        let mut v = Vec::new();
                        for (a, bb) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                            let (x, y) = (a * half[0], bb * half[1]);
                            for zz in z {
                                v.push(Vector3::new(
                                    c[0] + rot[0] * x - rot[1] * y,
                                    c[1] + rot[1] * x + rot[0] * y,
                                    zz,
                                ));
                            }
                        }
                        v
                    }
                    Shape::Cylinder { c, z, .. } => {
                        z.iter().map(|&zz| Vector3::new(c[0], c[1], zz)).collect()
                    }
                    Shape::Ellipsoid { c, r, .. } => {
                        vec![
                            Vector3::new(c[0], c[1], c[2] + r[2]),
                            Vector3::new(c[0], c[1], c[2] - r[2]),
                        ]
                    }
                };
                for q in pts {
                    assert!(b.contains(&q, 0.02), "model {k}: {q:?} outside {b:?}");
                }
            }
        }
    }
}
