//! The scan: each laser x one turn of firings cast against a [`Scene`], nearest hit per ray.
//!
//! Each laser's ray is its own ([`crate::lasers`]): at column azimuth `a` laser `l` points at `a + rot_l` from
//! its own origin `O_l`, and a return at range `r` along it is the point `O_l + r D_l`. An ideal sensor (no
//! corrections, [`SensorConfig::lasers`] `None`) is the special case where all rays of a column share the
//! origin and the azimuth.
//!
//! Firing order: a turn starts behind the sensor and goes round clockwise seen from above, as the head turns
//! (Velodyne azimuth increasing, the simulator's counter-clockwise azimuth decreasing: column `n - 1` first,
//! column 0 last). Within a firing the lasers fire by laser id: the upper block (ids 0-31), then the lower
//! block (ids 32-63), the order in which a packet carries and the decoder returns them. Points are appended in
//! that order. The scene is frozen for the turn (no motion within a turn), so the order sets no timing.
//!
//! Acceleration: each primitive's bounding circle (widened by the largest horizontal origin offset) gives an
//! azimuth interval and, from its z range (widened by the origins' heights), a range of lasers by elevation;
//! primitives are binned into 1-degree azimuth sectors once per scan by the interval of column azimuths whose
//! rays can reach them (widened by the lasers' rotational corrections). A column then visits only the
//! primitives of its sector whose interval contains it, and for each only the lasers that can reach it. Ideal
//! sensors split vertical-axis shapes into one 2D slab test per column and a per-laser interval test (see
//! [`crate::shape`]); calibrated ones do the 2D test per laser ray, with the shape seen from the ray's origin.
//! Nothing is allocated per ray; the buffers grow during the first scans and are reused.

use crate::config::SensorConfig;
use crate::lasers::shifted_ground;
use crate::lasers::{
    DISTANCE_UNIT_M, column_encoder_azimuth, encoder_to_azimuth, ray_from, shifted,
};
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
/// Of the pulses a car's glass lets into the cabin, the share that the seats and headrests return.
const INTERIOR_P: f32 = 0.3;
/// Their reflectance: dark trim behind two passes of glass.
const INTERIOR_RHO: f32 = 0.05;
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

/// Where one returned point came from: its firing and laser, and its range along the laser's ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayReturn {
    /// Column (firing) index, 0..firings_per_turn; its encoder azimuth is [`Caster::encoder_azimuth`].
    pub column: u32,
    /// Laser id.
    pub laser: u8,
    /// Range from the laser's origin, metres (noise included): what the sensor measures before its distance
    /// bias, the point being `origin + range * direction`.
    pub range: f64,
}

#[derive(Debug, Clone, Copy)]
struct Laser {
    id: u8,
    sin: f64,
    cos: f64,
    tan: f64,
    elev: f64,
    /// Rotational correction (radians, counter-clockwise), its cosine and sine, and its offset from the
    /// middle of all lasers' corrections.
    rot_cs: [f64; 2],
    drot: f64,
    vo: f64,
    ho: f64,
    min_range: f64,
}

/// One laser's ray in the current column.
#[derive(Debug, Clone, Copy, Default)]
struct Ray {
    o: [f64; 3],
    u: [f64; 2],
}

#[derive(Debug, Clone, Copy)]
struct Cull {
    /// Interval of column azimuths whose rays may reach the primitive (centre, half width).
    az: f64,
    half: f64,
    /// Half width of a single laser's azimuth interval around the primitive's own azimuth.
    lhalf: f64,
    /// Range of lasers (positions in elevation order).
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
    /// False when the pulse ended at `t` without a return (lost inside a cabin).
    returns: bool,
}

const EMPTY: Best = Best {
    t: f64::INFINITY,
    cos: 0.0,
    rho: 0.0,
    spread: 0.0,
    owner: NO_OWNER,
    geo_t: f64::INFINITY,
    geo_owner: NO_OWNER,
    returns: true,
};

/// Reusable ray caster for one sensor configuration.
#[derive(Debug, Clone)]
pub struct Caster {
    cfg: SensorConfig,
    /// Lasers in firing order (by id).
    lasers: Vec<Laser>,
    /// Laser indices by ascending elevation.
    by_elev: Vec<u8>,
    /// All rays of a column share the origin and azimuth (an ideal sensor).
    coaxial: bool,
    /// Middle of the rotational corrections, their half spread; largest horizontal origin offset; lowest and
    /// highest origin.
    rot_mid: f64,
    rot_half: f64,
    reach: f64,
    oz: [f64; 2],
    cols: Vec<[f64; 3]>,
    rays: Vec<Ray>,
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

#[inline]
fn wrap(d: f64) -> f64 {
    if d > PI {
        d - TAU
    } else if d < -PI {
        d + TAU
    } else {
        d
    }
}

#[inline]
fn to_sector(a: f64) -> usize {
    (((a + PI) / TAU * SECTORS as f64).floor() as i64).rem_euclid(SECTORS as i64) as usize
}

impl Caster {
    /// A caster for `cfg`; the caller has validated it (at most 64 lasers, firings > 0). The lasers are
    /// [`SensorConfig::laser_geometry`]. Columns are centred at `-180 + (c + 0.5) * 360 / n` degrees; with a
    /// per-laser geometry ([`SensorConfig::lasers`]) they are rounded to the encoder's 0.01 degree
    /// ([`Caster::encoder_azimuth`]), so that a packet carries a firing's azimuth exactly.
    pub fn new(cfg: &SensorConfig) -> Self {
        let mut geometry = cfg.laser_geometry();
        geometry.sort_by_key(|l| l.id);
        let rots: Vec<f64> = geometry.iter().map(|g| g.rot_deg.to_radians()).collect();
        let (lo, hi) = rots
            .iter()
            .fold((0.0f64, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
        let rot_mid = (lo + hi) / 2.0;
        let lasers: Vec<Laser> = geometry
            .iter()
            .zip(&rots)
            .map(|(g, &rot)| {
                let e = g.vert_deg.to_radians();
                Laser {
                    id: g.id,
                    sin: e.sin(),
                    cos: e.cos(),
                    tan: e.tan(),
                    elev: e,
                    rot_cs: [rot.cos(), rot.sin()],
                    drot: rot - rot_mid,
                    vo: g.vert_offset_m,
                    ho: g.horiz_offset_m,
                    // The raw count must be at least one unit.
                    min_range: MIN_RANGE.max(g.dist_correction_m + DISTANCE_UNIT_M),
                }
            })
            .collect();
        let mut by_elev: Vec<u8> = (0..lasers.len() as u8).collect();
        by_elev.sort_by(|&a, &b| lasers[a as usize].elev.total_cmp(&lasers[b as usize].elev));
        let coaxial = geometry
            .iter()
            .all(|g| g.rot_deg == 0.0 && g.vert_offset_m == 0.0 && g.horiz_offset_m == 0.0);
        let (mut reach, mut oz) = (0.0f64, [0.0f64, 0.0f64]);
        for la in &lasers {
            let (o, _) = ray_from(la.vo, la.ho, [1.0, 0.0], la.sin, la.cos);
            reach = reach.max(o[0].hypot(o[1]));
            oz = [oz[0].min(o[2]), oz[1].max(o[2])];
        }
        let n = cfg.firings_per_turn.max(1);
        let cols: Vec<[f64; 3]> = (0..n)
            .map(|c| {
                let a = if cfg.is_calibrated() {
                    encoder_to_azimuth(column_encoder_azimuth(c, n))
                } else {
                    -PI + (c as f64 + 0.5) * TAU / n as f64
                };
                [a.cos(), a.sin(), a]
            })
            .collect();
        let mut caster = Self {
            cfg: cfg.clone(),
            best: vec![EMPTY; lasers.len()],
            rays: vec![Ray::default(); lasers.len()],
            lasers,
            by_elev,
            coaxial,
            rot_mid,
            rot_half: (hi - lo) / 2.0,
            reach,
            oz,
            cols,
            ego: Vec::new(),
            culls: Vec::new(),
            sectors: vec![Vec::new(); SECTORS],
            global: Vec::new(),
            masks: Vec::new(),
            touched: Vec::new(),
            stats: Vec::new(),
        };
        caster.ego = (0..n)
            .map(|c| {
                let mut bits = 0u64;
                if let Some(body) = caster.cfg.ego_body {
                    caster.column_rays(c);
                    for (l, (la, r)) in caster.lasers.iter().zip(&caster.rays).enumerate() {
                        let d = [la.cos * r.u[0], la.cos * r.u[1], la.sin];
                        if body.blocks_from(r.o, d) {
                            bits |= 1 << l;
                        }
                    }
                }
                bits
            })
            .collect();
        caster
    }

    /// Per-object ray counts of the last scan, indexed like [`Scene::objects`].
    pub fn stats(&self) -> &[RayStats] {
        &self.stats
    }

    /// The encoder azimuth of column `c` in the packet's 0.01-degree units (Velodyne's, clockwise): exact with a
    /// per-laser geometry, the column's azimuth rounded to the unit for an ideal sensor.
    pub fn encoder_azimuth(&self, c: usize) -> u16 {
        column_encoder_azimuth(c, self.cols.len())
    }

    /// Casts one full turn, appending `(x, y, z, reflectance)` points to `out` in firing order (module doc).
    pub fn cast(&mut self, scene: &Scene, rng: &mut ChaCha8Rng, out: &mut Vec<[f32; 4]>) {
        self.cast_traced(scene, rng, out, None);
    }

    /// [`Caster::cast`], also appending to `trace` (when given) where each point came from, one entry per point
    /// in the same order.
    pub fn cast_traced(
        &mut self,
        scene: &Scene,
        rng: &mut ChaCha8Rng,
        out: &mut Vec<[f32; 4]>,
        mut trace: Option<&mut Vec<RayReturn>>,
    ) {
        self.bin(scene);
        self.stats.clear();
        self.stats.resize(scene.objects.len(), RayStats::default());
        self.masks.clear();
        self.masks.resize(scene.objects.len(), 0);
        for c in (0..self.cols.len()).rev() {
            let az = self.cols[c][2];
            self.column_rays(c);
            self.ground_column(scene);
            let sector = to_sector(az);
            let ng = self.global.len();
            for k in 0..ng + self.sectors[sector].len() {
                let i = if k < ng {
                    self.global[k]
                } else {
                    self.sectors[sector][k - ng]
                } as usize;
                let cull = self.culls[i];
                let d = wrap(az - cull.az);
                if d.abs() > cull.half {
                    continue;
                }
                self.primitive_column(scene, i, cull, d, rng);
            }
            self.finish_column(c, rng, out, trace.as_deref_mut());
        }
    }

    /// The rays of column `c`, into `self.rays`.
    fn column_rays(&mut self, c: usize) {
        let [ux, uy, _] = self.cols[c];
        for (r, la) in self.rays.iter_mut().zip(&self.lasers) {
            let [cr, sr] = la.rot_cs;
            let u = [ux * cr - uy * sr, ux * sr + uy * cr];
            r.o = ray_from(la.vo, la.ho, u, la.sin, la.cos).0;
            r.u = u;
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
            // Any ray's horizontal line passes within `reach` of the sensor axis.
            let r = r + 0.01 + self.reach;
            let (z0, z1) = (z[0] - self.oz[1], z[1] - self.oz[0]);
            let (az, lhalf, lo_e, hi_e) = if d <= r * 1.05 {
                (0.0, PI + 0.1, -PI / 2.0, PI / 2.0)
            } else {
                let (near, far) = (d - r, d + r);
                let lo_e = elev_of(z0, if z0 < 0.0 { near } else { far });
                let hi_e = elev_of(z1, if z1 > 0.0 { near } else { far });
                (c[1].atan2(c[0]), (r / d).asin(), lo_e, hi_e)
            };
            let lasers = &self.lasers;
            let lo = self
                .by_elev
                .partition_point(|&l| lasers[l as usize].elev < lo_e - 1e-9);
            let hi = self
                .by_elev
                .partition_point(|&l| lasers[l as usize].elev <= hi_e + 1e-9);
            // Laser l's ray at column azimuth a points at a + rot_l: it can reach the primitive when
            // |a + rot_l - az| <= lhalf, so columns within lhalf + rot_half of az - rot_mid.
            let half = if lo >= hi {
                -1.0
            } else {
                lhalf + self.rot_half
            };
            self.culls.push(Cull {
                az: az - self.rot_mid,
                half,
                lhalf,
                lo,
                hi,
            });
            if half < 0.0 {
                continue;
            }
            if half > PI / 2.0 {
                self.global.push(i as u32);
                continue;
            }
            let first = to_sector(az - self.rot_mid - half) as i64;
            let count = ((to_sector(az - self.rot_mid + half) as i64 - first)
                .rem_euclid(SECTORS as i64))
                + 1;
            for k in 0..count {
                self.sectors[((first + k) % SECTORS as i64) as usize].push(i as u32);
            }
        }
    }

    fn ground_column(&mut self, scene: &Scene) {
        for (l, (laser, r)) in self.lasers.iter().zip(&self.rays).enumerate() {
            let b = &mut self.best[l];
            *b = EMPTY;
            let hit = if self.coaxial {
                scene.ground.hit(r.u, laser.sin, laser.cos)
            } else {
                shifted_ground(&scene.ground, r.o).hit(r.u, laser.sin, laser.cos)
            };
            if let Some((t, cos)) = hit {
                let s = t * laser.cos;
                let m = scene
                    .ground
                    .material_at(r.o[0] + s * r.u[0], r.o[1] + s * r.u[1]);
                b.t = t;
                b.cos = cos;
                b.rho = m.reflectance;
                b.spread = m.spread;
                b.geo_t = t;
            }
        }
    }

    /// Primitive `i` against the lasers of the current column that `cull` lets through; `d` is the column's
    /// azimuth less `cull.az`.
    fn primitive_column(
        &mut self,
        scene: &Scene,
        i: usize,
        cull: Cull,
        d: f64,
        rng: &mut ChaCha8Rng,
    ) {
        let p = &scene.prims[i];
        let ellipsoid = matches!(p.shape, Shape::Ellipsoid { .. });
        if self.coaxial && !ellipsoid {
            let u = self.rays[0].u;
            let Some(span) = p.shape.span(u[0], u[1]) else {
                return;
            };
            let z = p.shape.z_range();
            for k in cull.lo..cull.hi {
                let l = self.by_elev[k] as usize;
                let la = self.lasers[l];
                if let Some(h) = vertical_hit(&span, z, la.tan, la.sin, la.cos) {
                    self.consider(l, &h, &p.material, p.owner, rng);
                }
            }
            return;
        }
        for k in cull.lo..cull.hi {
            let l = self.by_elev[k] as usize;
            let la = self.lasers[l];
            if (d + la.drot).abs() > cull.lhalf {
                continue;
            }
            let r = self.rays[l];
            let shape = if self.coaxial {
                p.shape
            } else {
                shifted(&p.shape, r.o)
            };
            let hit = if ellipsoid {
                shape.ellipsoid_hit([la.cos * r.u[0], la.cos * r.u[1], la.sin])
            } else {
                shape
                    .span(r.u[0], r.u[1])
                    .and_then(|s| vertical_hit(&s, shape.z_range(), la.tan, la.sin, la.cos))
            };
            if let Some(h) = hit {
                self.consider(l, &h, &p.material, p.owner, rng);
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
        // A glass roll: a return from the glass with probability `p`. Else a pane lets the pulse through, and a
        // cabin's glass lets it in: with probability INTERIOR_P it returns from the seats and headrests, somewhere
        // in the middle of the cabin (dark, behind two passes of glass: the signal model loses it far away);
        // otherwise it ends there unseen. Real scans show a car's windows as holes, not as the scene behind it.
        let glass = |p: f32, cabin: bool, rng: &mut ChaCha8Rng| {
            let u = rng.random::<f32>();
            let interior = (1.0 - p) * INTERIOR_P;
            if u < p {
                (h.t_in, true, GLASS_RHO)
            } else if !cabin {
                (f64::INFINITY, true, GLASS_RHO)
            } else if u < p + interior {
                // (u - p) / interior is uniform in [0, 1): where along the cabin the seat is.
                let at = 0.2 + 0.6 * f64::from((u - p) / interior);
                (h.t_in + at * (h.t_out - h.t_in), true, INTERIOR_RHO)
            } else {
                (h.t_in, false, GLASS_RHO)
            }
        };
        // (range of the return or infinity when the pulse goes through, whether it returns, reflectance, spread,
        // first surface).
        let ((t, returns, rho), spread, geo) = match m.surface {
            Surface::Solid => ((h.t_in, true, m.reflectance), m.spread, h.t_in),
            Surface::Glass { p } => (glass(p, false, rng), 0.04, h.t_in),
            Surface::Cabin {
                glass_half,
                glass_p,
            } => {
                if h.cap || (!h.end && h.along.abs() > glass_half as f64) {
                    ((h.t_in, true, m.reflectance), m.spread, h.t_in)
                } else {
                    (glass(glass_p, true, rng), 0.04, h.t_in)
                }
            }
            Surface::Foliage { mean_free_path } => {
                let depth = -(1.0 - rng.random::<f64>()).ln() * mean_free_path as f64;
                let t = h.t_in + depth;
                let t = if t < h.t_out { t } else { f64::INFINITY };
                ((t, true, m.reflectance), m.spread, t)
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
            b.returns = returns;
        }
    }

    fn finish_column(
        &mut self,
        c: usize,
        rng: &mut ChaCha8Rng,
        out: &mut Vec<[f32; 4]>,
        mut trace: Option<&mut Vec<RayReturn>>,
    ) {
        let cfg = &self.cfg;
        let ego = self.ego[c];
        for (l, ((b, la), ray)) in self
            .best
            .iter()
            .zip(&self.lasers)
            .zip(&self.rays)
            .enumerate()
        {
            if ego >> l & 1 == 1 {
                // The ego vehicle's body takes the pulse: nothing beyond it is seen.
                continue;
            }
            if b.geo_owner != NO_OWNER {
                self.stats[b.geo_owner as usize].visible += 1;
            }
            if !b.t.is_finite() || !b.returns || rng.random::<f64>() < cfg.dropout {
                continue;
            }
            let range = b.t + cfg.range_noise_sd * rng.sample::<f64, _>(StandardNormal);
            if range < la.min_range || range > cfg.max_range {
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
                (ray.o[0] + s * ray.u[0]) as f32,
                (ray.o[1] + s * ray.u[1]) as f32,
                (ray.o[2] + range * la.sin) as f32,
                intensity as f32,
            ]);
            if let Some(t) = trace.as_deref_mut() {
                t.push(RayReturn {
                    column: c as u32,
                    laser: la.id,
                    range,
                });
            }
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
