//! The scan: 64 lasers x one turn of firings cast against a [`Scene`], nearest hit per ray.
//!
//! Acceleration: each primitive's bounding circle gives an azimuth interval and, from its z range, a range of
//! lasers; primitives are binned into 1-degree azimuth sectors once per scan. A column (one firing of all lasers)
//! then visits only the primitives of its sector whose interval contains it, and for each only the lasers that can
//! reach it. Vertical-axis shapes are split into a per-column 2D slab test and a per-laser interval test (see
//! [`crate::shape`]). Nothing is allocated per ray; the buffers grow during the first scans and are reused.

use crate::config::SensorConfig;
use crate::scene::{NO_OWNER, Scene};
use crate::shape::{Hit, Material, Shape, Surface, vertical_hit};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::{PI, TAU};

const SECTORS: usize = 360;
/// Weak returns (signal under this many times the detection threshold) read reflectance 0, as the many exact
/// zeros in KITTI scans do.
const ZERO_INTENSITY_SIGNAL: f64 = 9.0;
/// Reflectance of the few returns that glass gives.
const GLASS_RHO: f32 = 0.08;
/// No return closer than this (the sensor's own housing and the roof of the car under it).
const MIN_RANGE: f64 = 0.9;

/// Per-object ray counts of one scan.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RayStats {
    /// Rays that meet the object's surface, ignoring everything else in the scene.
    pub potential: u32,
    /// Rays whose first surface is the object's (before dropout and range noise).
    pub visible: u32,
    /// Returned points that came from the object.
    pub points: u32,
}

#[derive(Debug, Clone, Copy)]
struct Laser {
    sin: f64,
    cos: f64,
    tan: f64,
    elev: f64,
}

#[derive(Debug, Clone, Copy)]
struct Cull {
    az: f64,
    half: f64,
    lo: usize,
    hi: usize,
}

#[derive(Debug, Clone, Copy)]
struct Best {
    t: f64,
    cos: f64,
    rho: f32,
    spread: f32,
    owner: u32,
    geo_t: f64,
    geo_owner: u32,
}

const EMPTY: Best = Best {
    t: f64::INFINITY,
    cos: 0.0,
    rho: 0.0,
    spread: 0.0,
    owner: NO_OWNER,
    geo_t: f64::INFINITY,
    geo_owner: NO_OWNER,
};

/// Reusable ray caster for one sensor configuration.
#[derive(Debug, Clone)]
pub struct Caster {
    cfg: SensorConfig,
    lasers: Vec<Laser>,
    cols: Vec<[f64; 3]>,
    culls: Vec<Cull>,
    sectors: Vec<Vec<u32>>,
    global: Vec<u32>,
    best: Vec<Best>,
    masks: Vec<u64>,
    touched: Vec<u32>,
    stats: Vec<RayStats>,
    /// Per column, bit `l` set where laser `l`'s ray meets the ego body (fixed to the sensor, so computed once).
    ego: Vec<u64>,
}

impl Caster {
    /// A caster for `cfg`; the caller has validated it (at most 64 ascending elevations, firings > 0).
    pub fn new(cfg: &SensorConfig) -> Self {
        let lasers: Vec<Laser> = cfg
            .elevations_deg
            .iter()
            .map(|d| {
                let e = d.to_radians();
                Laser {
                    sin: e.sin(),
                    cos: e.cos(),
                    tan: e.tan(),
                    elev: e,
                }
            })
            .collect();
        let n = cfg.firings_per_turn.max(1);
        let cols: Vec<[f64; 3]> = (0..n)
            .map(|c| {
                let a = -PI + (c as f64 + 0.5) * TAU / n as f64;
                [a.cos(), a.sin(), a]
            })
            .collect();
        let ego = cols
            .iter()
            .map(|&[ux, uy, _]| {
                let mut bits = 0u64;
                if let Some(body) = &cfg.ego_body {
                    for (l, la) in lasers.iter().enumerate() {
                        if body.blocks([la.cos * ux, la.cos * uy, la.sin]) {
                            bits |= 1 << l;
                        }
                    }
                }
                bits
            })
            .collect();
        Self {
            cfg: cfg.clone(),
            lasers,
            cols,
            ego,
            culls: Vec::new(),
            sectors: vec![Vec::new(); SECTORS],
            global: Vec::new(),
            best: vec![EMPTY; cfg.elevations_deg.len()],
            masks: Vec::new(),
            touched: Vec::new(),
            stats: Vec::new(),
        }
    }

    /// Per-object ray counts of the last scan, indexed like [`Scene::objects`].
    pub fn stats(&self) -> &[RayStats] {
        &self.stats
    }

    /// Casts one full turn, appending `(x, y, z, reflectance)` points to `out` column by column (azimuth from
    /// -180 degrees, counter-clockwise), lasers from the lowest within a column.
    pub fn cast(&mut self, scene: &Scene, rng: &mut ChaCha8Rng, out: &mut Vec<[f32; 4]>) {
        self.bin(scene);
        self.stats.clear();
        self.stats.resize(scene.objects.len(), RayStats::default());
        self.masks.clear();
        self.masks.resize(scene.objects.len(), 0);
        let ncols = self.cols.len();
        for c in 0..ncols {
            let [ux, uy, az] = self.cols[c];
            self.ground_column(scene, [ux, uy]);
            let sector = c * SECTORS / ncols;
            for k in 0..self.global.len() + self.sectors[sector].len() {
                let i = if k < self.global.len() {
                    self.global[k]
                } else {
                    self.sectors[sector][k - self.global.len()]
                } as usize;
                let cull = self.culls[i];
                let mut d = az - cull.az;
                if d > PI {
                    d -= TAU;
                } else if d < -PI {
                    d += TAU;
                }
                if d.abs() > cull.half {
                    continue;
                }
                self.primitive_column(scene, i, cull, [ux, uy], rng);
            }
            self.finish_column(c, [ux, uy], rng, out);
        }
    }

    fn bin(&mut self, scene: &Scene) {
        for s in &mut self.sectors {
            s.clear();
        }
        self.global.clear();
        self.culls.clear();
        let elev_of = |z: f64, s: f64| z.atan2(s.max(1e-9));
        for (i, p) in scene.prims.iter().enumerate() {
            let (c, r, z) = p.shape.bounds();
            let d = c[0].hypot(c[1]);
            let r = r + 0.01;
            let (az, half, lo_e, hi_e) = if d <= r * 1.05 {
                (0.0, PI + 0.1, -PI / 2.0, PI / 2.0)
            } else {
                let (near, far) = (d - r, d + r);
                let lo_e = if z[0] < 0.0 {
                    elev_of(z[0], near)
                } else {
                    elev_of(z[0], far)
                };
                let hi_e = if z[1] > 0.0 {
                    elev_of(z[1], near)
                } else {
                    elev_of(z[1], far)
                };
                (c[1].atan2(c[0]), (r / d).asin(), lo_e, hi_e)
            };
            let lo = self.lasers.partition_point(|l| l.elev < lo_e - 1e-9);
            let hi = self.lasers.partition_point(|l| l.elev <= hi_e + 1e-9);
            if lo >= hi {
                self.culls.push(Cull {
                    az,
                    half: -1.0,
                    lo,
                    hi,
                });
                continue;
            }
            self.culls.push(Cull { az, half, lo, hi });
            if half > PI / 2.0 {
                self.global.push(i as u32);
                continue;
            }
            let to_sector = |a: f64| {
                (((a + PI) / TAU * SECTORS as f64).floor() as i64).rem_euclid(SECTORS as i64)
            };
            let first = to_sector(az - half);
            let count = ((to_sector(az + half) - first).rem_euclid(SECTORS as i64)) + 1;
            for k in 0..count {
                self.sectors[((first + k) % SECTORS as i64) as usize].push(i as u32);
            }
        }
    }

    fn ground_column(&mut self, scene: &Scene, u: [f64; 2]) {
        for (l, laser) in self.lasers.iter().enumerate() {
            let b = &mut self.best[l];
            *b = EMPTY;
            if let Some((t, cos)) = scene.ground.hit(u, laser.sin, laser.cos) {
                let s = t * laser.cos;
                let m = scene.ground.material_at(s * u[0], s * u[1]);
                b.t = t;
                b.cos = cos;
                b.rho = m.reflectance;
                b.spread = m.spread;
                b.geo_t = t;
            }
        }
    }

    fn primitive_column(
        &mut self,
        scene: &Scene,
        i: usize,
        cull: Cull,
        u: [f64; 2],
        rng: &mut ChaCha8Rng,
    ) {
        let p = &scene.prims[i];
        match p.shape {
            Shape::Ellipsoid { .. } => {
                for l in cull.lo..cull.hi {
                    let la = self.lasers[l];
                    let d = [la.cos * u[0], la.cos * u[1], la.sin];
                    if let Some(h) = p.shape.ellipsoid_hit(d) {
                        self.consider(l, &h, &p.material, p.owner, rng);
                    }
                }
            }
            _ => {
                let Some(span) = p.shape.span(u[0], u[1]) else {
                    return;
                };
                let z = p.shape.z_range();
                for l in cull.lo..cull.hi {
                    let la = self.lasers[l];
                    if let Some(h) = vertical_hit(&span, z, la.tan, la.sin, la.cos) {
                        self.consider(l, &h, &p.material, p.owner, rng);
                    }
                }
            }
        }
    }

    #[inline]
    fn consider(&mut self, l: usize, h: &Hit, m: &Material, owner: u32, rng: &mut ChaCha8Rng) {
        if owner != NO_OWNER {
            let mask = &mut self.masks[owner as usize];
            if *mask == 0 {
                self.touched.push(owner);
            }
            *mask |= 1u64 << l;
        }
        let b = &mut self.best[l];
        if h.t_in >= b.t && h.t_in >= b.geo_t {
            return;
        }
        let glass = |p: f32, rng: &mut ChaCha8Rng| {
            if rng.random::<f32>() < p {
                h.t_in
            } else {
                f64::INFINITY
            }
        };
        // (range of the return or infinity when the pulse goes through, reflectance, spread, first surface).
        let (t, rho, spread, geo) = match m.surface {
            Surface::Solid => (h.t_in, m.reflectance, m.spread, h.t_in),
            Surface::Glass { p } => (glass(p, rng), GLASS_RHO, 0.04, h.t_in),
            Surface::Cabin {
                glass_half,
                glass_p,
            } => {
                if h.cap || (!h.end && h.along.abs() > glass_half as f64) {
                    (h.t_in, m.reflectance, m.spread, h.t_in)
                } else {
                    (glass(glass_p, rng), GLASS_RHO, 0.04, h.t_in)
                }
            }
            Surface::Foliage { mean_free_path } => {
                let depth = -(1.0 - rng.random::<f64>()).ln() * mean_free_path as f64;
                let t = h.t_in + depth;
                let t = if t < h.t_out { t } else { f64::INFINITY };
                (t, m.reflectance, m.spread, t)
            }
        };
        if geo < b.geo_t {
            b.geo_t = geo;
            b.geo_owner = owner;
        }
        if t < b.t {
            b.t = t;
            b.cos = h.cos_inc;
            b.rho = rho;
            b.spread = spread;
            b.owner = owner;
        }
    }

    fn finish_column(
        &mut self,
        c: usize,
        u: [f64; 2],
        rng: &mut ChaCha8Rng,
        out: &mut Vec<[f32; 4]>,
    ) {
        let cfg = &self.cfg;
        let ego = self.ego[c];
        for (l, (b, la)) in self.best.iter().zip(&self.lasers).enumerate() {
            if ego >> l & 1 == 1 {
                // The ego vehicle's body takes the pulse: nothing beyond it is seen.
                continue;
            }
            if b.geo_owner != NO_OWNER {
                self.stats[b.geo_owner as usize].visible += 1;
            }
            if !b.t.is_finite() || rng.random::<f64>() < cfg.dropout {
                continue;
            }
            let range = b.t + cfg.range_noise_sd * rng.sample::<f64, _>(StandardNormal);
            if !(MIN_RANGE..=cfg.max_range).contains(&range) {
                continue;
            }
            let rho = (b.rho as f64 + b.spread as f64 * rng.sample::<f64, _>(StandardNormal))
                .clamp(0.005, 1.0);
            let r = cfg.detect_range / range;
            let signal = rho
                * b.cos.sqrt()
                * r
                * r
                * (cfg.signal_noise * rng.sample::<f64, _>(StandardNormal)).exp();
            if signal < 1.0 {
                continue;
            }
            let intensity = if signal < ZERO_INTENSITY_SIGNAL {
                0.0
            } else {
                ((rho * (0.8 + 0.2 * b.cos)) * 100.0).round() / 100.0
            };
            let s = range * la.cos;
            out.push([
                (s * u[0]) as f32,
                (s * u[1]) as f32,
                (range * la.sin) as f32,
                intensity as f32,
            ]);
            if b.owner != NO_OWNER {
                self.stats[b.owner as usize].points += 1;
            }
        }
        for &o in &self.touched {
            let m = &mut self.masks[o as usize];
            self.stats[o as usize].potential += m.count_ones();
            *m = 0;
        }
        self.touched.clear();
    }
}
