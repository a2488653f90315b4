//! Data augmentation (paper, "Data Augmentation"): a random 3D rigid transform near identity, applied to the
//! points and the boxes *before* the projection of eq. (1), so the synthesized scan keeps the lidar's
//! `delta-theta` / `delta-phi` geometry. The translation zooms the range image, the rotation rotates it.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};
use velofcn_geom::Box3;

use crate::error::{Result, TrainError};

/// Ranges of the random transform. Every component is drawn uniformly in `[-max, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AugmentConfig {
    /// Turn augmentation off (the identity transform for every frame).
    pub enabled: bool,
    /// Rotation about the lidar's z axis, degrees (rotates the map left/right).
    pub max_yaw_deg: f64,
    /// Rotation about x and y (roll, pitch), degrees. Boxes stay upright: a tilted box is replaced by the upright
    /// box fitted to its 8 transformed corners ([`Box3::from_corners`]), so keep this to a degree or two.
    pub max_tilt_deg: f64,
    /// Translation `[x, y, z]`, metres (x moves the scene nearer or farther: the zoom).
    pub max_translation_m: [f64; 3],
}

impl Default for AugmentConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_yaw_deg: 10.0,
            max_tilt_deg: 1.0,
            max_translation_m: [3.0, 1.5, 0.1],
        }
    }
}

impl AugmentConfig {
    /// Rejects negative or non-finite ranges and tilts of 10 degrees or more.
    pub fn validate(&self) -> Result<()> {
        let bad = |field, reason: String| Err(TrainError::Config { field, reason });
        crate::error::check_non_negative(&[
            ("augment.max_yaw_deg", self.max_yaw_deg),
            ("augment.max_tilt_deg", self.max_tilt_deg),
        ])?;
        if self.max_tilt_deg >= 10.0 {
            return bad(
                "augment.max_tilt_deg",
                format!(
                    "{} degrees is not near identity (boxes are kept upright)",
                    self.max_tilt_deg
                ),
            );
        }
        if self
            .max_translation_m
            .iter()
            .any(|v| !(v.is_finite() && *v >= 0.0))
        {
            return bad(
                "augment.max_translation_m",
                format!("must be >= 0, got {:?}", self.max_translation_m),
            );
        }
        Ok(())
    }

    /// Draws one transform (the identity when disabled; it still consumes no randomness then).
    pub fn sample(&self, rng: &mut impl Rng) -> RigidTransform {
        if !self.enabled {
            return RigidTransform::identity();
        }
        let mut u = |m: f64| {
            if m > 0.0 {
                rng.random_range(-m..=m)
            } else {
                0.0
            }
        };
        let yaw = u(self.max_yaw_deg).to_radians();
        let pitch = u(self.max_tilt_deg).to_radians();
        let roll = u(self.max_tilt_deg).to_radians();
        let t = self.max_translation_m;
        let translation = Vector3::new(u(t[0]), u(t[1]), u(t[2]));
        RigidTransform::new(roll, pitch, yaw, translation)
    }
}

/// `p -> R p + t` with `R = Rz(yaw) Ry(pitch) Rx(roll)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    /// The rotation `R`.
    pub rotation: Matrix3<f64>,
    /// The translation `t`, metres.
    pub translation: Vector3<f64>,
    /// The yaw part of `R`, radians (added to box headings).
    pub yaw: f64,
}

impl RigidTransform {
    /// The identity.
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
            yaw: 0.0,
        }
    }

    /// `Rz(yaw) Ry(pitch) Rx(roll)` then `+ translation`.
    pub fn new(roll: f64, pitch: f64, yaw: f64, translation: Vector3<f64>) -> Self {
        let r = Rotation3::from_euler_angles(roll, pitch, yaw);
        Self {
            rotation: *r.matrix(),
            translation,
            yaw,
        }
    }

    /// Whether this is exactly the identity.
    pub fn is_identity(&self) -> bool {
        self.rotation == Matrix3::identity() && self.translation == Vector3::zeros()
    }

    /// Transforms one point.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// Transforms `src` (x, y, z, intensity) into `dst` (cleared first; intensity kept). Reuses `dst`'s storage.
    pub fn apply_points(&self, src: &[[f32; 4]], dst: &mut Vec<[f32; 4]>) {
        dst.clear();
        let r = self.rotation.cast::<f32>();
        let t = self.translation.cast::<f32>();
        dst.extend(src.iter().map(|p| {
            let q = r * Vector3::new(p[0], p[1], p[2]) + t;
            [q.x, q.y, q.z, p[3]]
        }));
    }

    /// Transforms a box: its 8 corners are moved exactly and the upright box fitted to them is returned, which
    /// is exact when the rotation is about z only.
    pub fn apply_box(&self, b: &Box3) -> Box3 {
        let corners = b.corners().map(|c| self.apply(&c));
        let mut out = Box3::from_corners(&corners);
        // Keep the heading continuous with the input's (from_corners returns it in (-pi, pi]).
        out.yaw = velofcn_geom::wrap_angle(
            b.yaw + self.yaw + velofcn_geom::wrap_angle(out.yaw - b.yaw - self.yaw),
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn yaw_and_translation_move_boxes_exactly_with_their_points() {
        let t = RigidTransform::new(0.0, 0.0, 0.2, Vector3::new(1.5, -0.5, 0.05));
        let car = Box3::new(Vector3::new(12.0, 3.0, -0.8), 4.2, 1.8, 1.5, -0.4);
        let moved = t.apply_box(&car);
        assert!((moved.center - t.apply(&car.center)).norm() < 1e-12);
        assert!((moved.yaw - velofcn_geom::wrap_angle(-0.4 + 0.2)).abs() < 1e-12);
        assert!((moved.length - 4.2).abs() < 1e-12 && (moved.width - 1.8).abs() < 1e-12);
        assert!((moved.height - 1.5).abs() < 1e-12);
        // Points inside stay inside, points outside stay outside.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..2000 {
            let p = car.center
                + Vector3::new(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-1.5..1.5),
                );
            if car.contains(&p, -1e-6) {
                assert!(moved.contains(&t.apply(&p), 0.0));
            }
            if !car.contains(&p, 1e-6) {
                assert!(!moved.contains(&t.apply(&p), 0.0));
            }
        }
    }

    #[test]
    fn points_keep_intensity_and_follow_the_transform() {
        let t = RigidTransform::new(0.01, -0.02, 0.3, Vector3::new(0.5, 0.2, 0.0));
        let src = [[10.0f32, 1.0, -1.0, 0.7], [5.0, -2.0, 0.5, 0.1]];
        let mut dst = Vec::new();
        t.apply_points(&src, &mut dst);
        for (s, d) in src.iter().zip(&dst) {
            let want = t.apply(&Vector3::new(s[0] as f64, s[1] as f64, s[2] as f64));
            assert!((Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64) - want).norm() < 1e-5);
            assert_eq!(s[3], d[3]);
        }
    }

    #[test]
    fn samples_stay_in_range_and_are_seeded() {
        let cfg = AugmentConfig::default();
        cfg.validate().unwrap();
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..100).map(|_| cfg.sample(&mut rng)).collect::<Vec<_>>()
        };
        let a = draw(9);
        assert_eq!(a, draw(9));
        assert_ne!(a, draw(10));
        for t in &a {
            assert!(t.yaw.abs() <= cfg.max_yaw_deg.to_radians() + 1e-12);
            for i in 0..3 {
                assert!(t.translation[i].abs() <= cfg.max_translation_m[i]);
            }
            // Rotation is orthonormal and near identity.
            assert!((t.rotation.transpose() * t.rotation - Matrix3::identity()).norm() < 1e-12);
            assert!((t.rotation - Matrix3::identity()).norm() < 0.3);
        }
        let off = AugmentConfig {
            enabled: false,
            ..cfg
        };
        assert!(off.sample(&mut ChaCha8Rng::seed_from_u64(1)).is_identity());
        let bad = AugmentConfig {
            max_tilt_deg: 30.0,
            ..cfg
        };
        assert!(bad.validate().is_err());
    }
}
