//! The constant-velocity Kalman filter of AB3DMOT: state `(x, y, z, yaw, l, w, h, vx, vy, vz)`, measurement
//! `(x, y, z, yaw, l, w, h)`.

use nalgebra::{SMatrix, SVector, Vector3};
use velofcn_geom::{Box3, wrap_angle};

type S10 = SMatrix<f64, 10, 10>;
type V10 = SVector<f64, 10>;
type M7 = SMatrix<f64, 7, 7>;
type K = SMatrix<f64, 10, 7>;

/// Noise settings of the filter (standard deviations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Noise {
    /// White-noise acceleration, m/s^2 (per horizontal axis; vertical uses a tenth).
    pub accel: f64,
    /// Yaw random walk, rad/sqrt(s).
    pub yaw_rate: f64,
    /// Size random walk, m/sqrt(s).
    pub size_rate: f64,
    /// Measurement noise of the centre, m.
    pub pos: f64,
    /// Measurement noise of the yaw, rad.
    pub yaw: f64,
    /// Measurement noise of l, w, h, m.
    pub size: f64,
    /// Initial velocity uncertainty, m/s.
    pub init_velocity: f64,
}

/// One track's filter.
#[derive(Debug, Clone)]
pub(crate) struct Kalman {
    x: V10,
    p: S10,
}

fn measurement(b: &Box3) -> SVector<f64, 7> {
    SVector::<f64, 7>::from_column_slice(&[
        b.center.x, b.center.y, b.center.z, b.yaw, b.length, b.width, b.height,
    ])
}

impl Kalman {
    /// Starts at a detection, at rest, with a wide velocity prior.
    pub(crate) fn new(b: &Box3, n: &Noise) -> Self {
        let mut x = V10::zeros();
        x.fixed_rows_mut::<7>(0).copy_from(&measurement(b));
        x[3] = wrap_angle(x[3]);
        let mut p = S10::zeros();
        for i in 0..3 {
            p[(i, i)] = n.pos * n.pos;
            p[(i + 7, i + 7)] = n.init_velocity * n.init_velocity;
        }
        p[(3, 3)] = n.yaw * n.yaw;
        for i in 4..7 {
            p[(i, i)] = n.size * n.size;
        }
        Self { x, p }
    }

    /// Propagates by `dt` seconds.
    pub(crate) fn predict(&mut self, dt: f64, n: &Noise) {
        let mut f = S10::identity();
        let mut q = S10::zeros();
        for i in 0..3 {
            f[(i, i + 7)] = dt;
            // Discrete white-noise acceleration: G q G^T with G = (dt^2/2, dt).
            let a = if i == 2 { n.accel * 0.1 } else { n.accel };
            let a2 = a * a;
            q[(i, i)] = a2 * dt.powi(4) / 4.0;
            q[(i, i + 7)] = a2 * dt.powi(3) / 2.0;
            q[(i + 7, i)] = q[(i, i + 7)];
            q[(i + 7, i + 7)] = a2 * dt * dt;
        }
        q[(3, 3)] = n.yaw_rate * n.yaw_rate * dt;
        for i in 4..7 {
            q[(i, i)] = n.size_rate * n.size_rate * dt;
        }
        self.x = f * self.x;
        self.x[3] = wrap_angle(self.x[3]);
        self.p = f * self.p * f.transpose() + q;
    }

    /// Fuses a detection. A measured heading more than 90 degrees from the state's is turned by 180 degrees
    /// first (a box's front and back look alike), as AB3DMOT does; returns whether it was.
    pub(crate) fn update(&mut self, b: &Box3, n: &Noise) -> bool {
        let mut z = measurement(b);
        let mut dyaw = wrap_angle(z[3] - self.x[3]);
        let turned = dyaw.abs() > std::f64::consts::FRAC_PI_2;
        if turned {
            z[3] = wrap_angle(z[3] + std::f64::consts::PI);
            dyaw = wrap_angle(z[3] - self.x[3]);
        }
        let mut y = z - self.x.fixed_rows::<7>(0);
        y[3] = dyaw;
        let mut r = M7::zeros();
        for i in 0..3 {
            r[(i, i)] = n.pos * n.pos;
        }
        r[(3, 3)] = n.yaw * n.yaw;
        for i in 4..7 {
            r[(i, i)] = n.size * n.size;
        }
        // H = [I_7 | 0], so H P H^T and P H^T are blocks of P.
        let s = self.p.fixed_view::<7, 7>(0, 0) + r;
        let Some(s_inv) = s.try_inverse() else {
            return turned;
        };
        let pht: K = self.p.fixed_view::<10, 7>(0, 0).into_owned();
        let k = pht * s_inv;
        self.x += k * y;
        self.x[3] = wrap_angle(self.x[3]);
        // Joseph form keeps P symmetric positive definite.
        let mut ikh = S10::identity();
        ikh.fixed_view_mut::<10, 7>(0, 0)
            .copy_from(&(SMatrix::<f64, 10, 7>::identity() - k));
        self.p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        turned
    }

    /// Turns the state's heading by 180 degrees (the box and the velocity stay).
    pub(crate) fn turn(&mut self) {
        self.x[3] = wrap_angle(self.x[3] + std::f64::consts::PI);
    }

    /// The state as a box.
    pub(crate) fn bbox(&self) -> Box3 {
        Box3::new(
            Vector3::new(self.x[0], self.x[1], self.x[2]),
            self.x[4].abs(),
            self.x[5].abs(),
            self.x[6].abs(),
            self.x[3],
        )
    }

    /// The velocity estimate, m/s.
    pub(crate) fn velocity(&self) -> Vector3<f64> {
        Vector3::new(self.x[7], self.x[8], self.x[9])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise() -> Noise {
        Noise {
            accel: 1.0,
            yaw_rate: 0.1,
            size_rate: 0.01,
            pos: 0.1,
            yaw: 0.05,
            size: 0.1,
            init_velocity: 10.0,
        }
    }

    #[test]
    fn learns_a_constant_velocity_and_predicts_it() {
        let n = noise();
        let v = Vector3::new(8.0, -1.5, 0.0);
        let at = |t: f64| Box3::new(Vector3::new(10.0, 3.0, -0.9) + v * t, 4.2, 1.8, 1.5, 0.1);
        let mut kf = Kalman::new(&at(0.0), &n);
        for k in 1..30 {
            kf.predict(0.1, &n);
            kf.update(&at(k as f64 * 0.1), &n);
        }
        assert!((kf.velocity() - v).norm() < 0.05, "{:?}", kf.velocity());
        kf.predict(0.5, &n);
        let truth = at(3.4);
        assert!((kf.bbox().center - truth.center).norm() < 0.05);
        assert!((kf.bbox().length - 4.2).abs() < 1e-6);
        // Symmetric covariance.
        assert!((kf.p - kf.p.transpose()).norm() < 1e-9);
    }

    #[test]
    fn a_flipped_heading_is_not_a_turn() {
        let n = noise();
        let b = Box3::new(Vector3::new(10.0, 0.0, -0.9), 4.0, 1.8, 1.5, 3.1);
        let mut kf = Kalman::new(&b, &n);
        let mut flipped = b;
        flipped.yaw = wrap_angle(3.1 - std::f64::consts::PI);
        for _ in 0..5 {
            kf.predict(0.1, &n);
            kf.update(&flipped, &n);
        }
        assert!(
            wrap_angle(kf.bbox().yaw - 3.1).abs() < 1e-6,
            "{}",
            kf.bbox().yaw
        );
    }
}
