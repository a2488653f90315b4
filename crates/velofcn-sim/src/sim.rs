//! The public simulator: single frames and 10 Hz sequences.

use crate::config::SimConfig;
use crate::error::SimError;
use crate::labels::make_labels;
use crate::raycast::{Caster, RayStats};
use crate::scene::{Scene, SimObject};
use crate::street::generate;
use crate::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use velofcn_kitti::{Calib, Label};

/// Frame period of a sequence (10 Hz, one turn of the sensor), seconds.
pub const FRAME_PERIOD_S: f64 = 0.1;

/// One simulated scan with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct SimFrame {
    /// `(x, y, z, reflectance)` returns, lidar frame, full 360 degrees.
    pub points: Vec<[f32; 4]>,
    /// KITTI labels of the objects in the camera's image (DontCare included).
    pub labels: Vec<Label>,
    /// The calibration written beside the scan.
    pub calib: Calib,
    /// Every ground-truth object of the scene, labelled or not (behind the sensor, hidden, ...).
    pub objects: Vec<SimObject>,
    /// Per object: the index of its line in `labels`, or `None`.
    pub label_index: Vec<Option<usize>>,
    /// Per object: ray counts of this scan (points, visible and potential rays).
    pub ray_stats: Vec<RayStats>,
    /// Time of the scan within its sequence, seconds (0 for single frames).
    pub stamp_s: f64,
}

impl Default for SimFrame {
    fn default() -> Self {
        Self {
            points: Vec::new(),
            labels: Vec::new(),
            calib: Calib::kitti_like(),
            objects: Vec::new(),
            label_index: Vec::new(),
            ray_stats: Vec::new(),
            stamp_s: 0.0,
        }
    }
}

/// splitmix64 of a seed and two stream numbers: independent, reproducible RNG seeds.
fn mix(seed: u64, a: u64, b: u64) -> u64 {
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn validate(cfg: &SimConfig) -> Result<(), SimError> {
    let check = |good: bool, field, reason: &str| {
        if good {
            Ok(())
        } else {
            Err(SimError::InvalidConfig {
                field,
                reason: reason.to_string(),
            })
        }
    };
    let e = &cfg.sensor.elevations_deg;
    check(
        !e.is_empty() && e.len() <= 64,
        "sensor.elevations_deg",
        "needs 1 to 64 lasers",
    )?;
    let ascending = e.windows(2).all(|w| w[0] < w[1]) && e.iter().all(|v| v.abs() < 89.0);
    check(
        ascending,
        "sensor.elevations_deg",
        "must be finite, strictly ascending, within +-89 degrees",
    )?;
    let s = &cfg.sensor;
    check(
        (1..=100_000).contains(&s.firings_per_turn),
        "sensor.firings_per_turn",
        "must be 1..=100000",
    )?;
    check(
        s.height > 0.0 && s.height < 10.0,
        "sensor.height",
        "must be in (0, 10) metres",
    )?;
    check(s.max_range > 1.0, "sensor.max_range", "must exceed 1 metre")?;
    if let Some(lasers) = s.lasers.as_ref().filter(|l| !l.is_empty()) {
        crate::lasers::validate(lasers)?;
        let mut own: Vec<f64> = lasers.iter().map(|l| l.vert_deg).collect();
        own.sort_by(f64::total_cmp);
        check(
            own.len() == e.len() && own.iter().zip(e).all(|(a, b)| (a - b).abs() < 1e-9),
            "sensor.elevations_deg",
            "differs from the elevations of sensor.lasers: give `lasers = []` for an ideal sensor at \
             elevations_deg, or leave elevations_deg out",
        )?;
    }
    if let Some(b) = &s.ego_body {
        let ordered =
            (0..3).all(|k| b.min[k].is_finite() && b.max[k].is_finite() && b.min[k] < b.max[k]);
        let outside = (0..3).any(|k| b.min[k] > 0.0 || b.max[k] < 0.0);
        check(
            ordered && outside,
            "sensor.ego_body",
            "needs finite min < max on each axis, and the sensor (the origin) outside the box",
        )?;
    }
    check(
        s.range_noise_sd >= 0.0,
        "sensor.range_noise_sd",
        "must be >= 0",
    )?;
    check(
        s.detect_range > 0.0,
        "sensor.detect_range",
        "must be positive",
    )?;
    check(
        (0.0..=1.0).contains(&s.dropout),
        "sensor.dropout",
        "must be in [0, 1]",
    )?;
    check(s.signal_noise >= 0.0, "sensor.signal_noise", "must be >= 0")?;
    let sc = &cfg.scene;
    let r = sc.vehicle_range;
    check(
        r[0] >= 0.0 && r[1] > r[0],
        "scene.vehicle_range",
        "needs 0 <= near < far",
    )?;
    let fractions = sc.van_fraction >= 0.0
        && sc.truck_fraction >= 0.0
        && sc.van_fraction + sc.truck_fraction <= 1.0;
    check(
        fractions,
        "scene.van_fraction",
        "van and truck fractions must be >= 0 and sum to at most 1",
    )?;
    check(
        (0.0..=1.0).contains(&sc.building_probability),
        "scene.building_probability",
        "must be in [0, 1]",
    )?;
    check(
        (0.0..0.2).contains(&sc.max_slope),
        "scene.max_slope",
        "must be in [0, 0.2)",
    )?;
    check(
        (0.0..1.0).contains(&sc.undulation),
        "scene.undulation",
        "must be in [0, 1) metres",
    )?;
    Ok(())
}

struct Renderer {
    cfg: SimConfig,
    caster: Caster,
    scene: Scene,
}

impl Renderer {
    fn new(cfg: SimConfig) -> Self {
        let caster = Caster::new(&cfg.sensor);
        let scene = Scene {
            ground: generate_dummy_ground(&cfg),
            prims: Vec::new(),
            objects: Vec::new(),
        };
        Self { cfg, caster, scene }
    }

    fn render(&mut self, world: &World, t: f64, scan_seed: u64, out: &mut SimFrame) {
        world.scene_at(t, &mut self.scene);
        let mut rng = ChaCha8Rng::seed_from_u64(scan_seed);
        out.points.clear();
        self.caster.cast(&self.scene, &mut rng, &mut out.points);
        out.calib = Calib::kitti_like();
        out.objects.clone_from(&self.scene.objects);
        out.ray_stats.clear();
        out.ray_stats.extend_from_slice(self.caster.stats());
        out.labels.clear();
        make_labels(
            &out.objects,
            &out.ray_stats,
            &out.calib,
            &self.cfg.labels,
            &mut out.labels,
            &mut out.label_index,
        );
        out.stamp_s = t;
    }
}

fn generate_dummy_ground(cfg: &SimConfig) -> crate::ground::Ground {
    let road = crate::ground::Road {
        origin: [0.0, 0.0],
        dir: [1.0, 0.0],
        half_width: 5.0,
        lane_width: 3.5,
    };
    crate::ground::Ground::new(cfg.sensor.height, [0.0; 2], [[0.0; 4]; 2], road)
}

/// Independent single frames: frame `i` is a fresh scene, a function of `(seed, i)` only.
pub struct Simulator {
    seed: u64,
    renderer: Renderer,
}

impl Simulator {
    /// A simulator; fails on an inconsistent config.
    pub fn new(cfg: SimConfig, seed: u64) -> Result<Self, SimError> {
        validate(&cfg)?;
        Ok(Self {
            seed,
            renderer: Renderer::new(cfg),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.renderer.cfg
    }

    /// The world (ground and actors) of frame `index`.
    pub fn world(&self, index: u64) -> World {
        let mut rng = ChaCha8Rng::seed_from_u64(mix(self.seed, index, 0));
        generate(&self.renderer.cfg, &mut rng)
    }

    /// Frame `index`: deterministic in `(seed, index)`.
    pub fn frame(&mut self, index: u64) -> SimFrame {
        let mut f = SimFrame::default();
        self.frame_into(index, &mut f);
        f
    }

    /// Frame `index` written into `out`, reusing its buffers.
    pub fn frame_into(&mut self, index: u64, out: &mut SimFrame) {
        let world = self.world(index);
        self.renderer
            .render(&world, 0.0, mix(self.seed, index, 1), out);
    }

    /// Sequence `index`: one world whose vehicles, cyclists and pedestrians move, scanned at 10 Hz.
    pub fn sequence(&self, index: u64) -> SequenceSim {
        let world = self.world(index ^ 0x5EC0_0000_0000_0000);
        SequenceSim {
            seed: mix(self.seed, index, 2),
            world,
            renderer: Renderer::new(self.renderer.cfg.clone()),
        }
    }
}

/// A 10 Hz sequence over one world: frame `k` is the scene at `k * 0.1` s (static sensor, moving actors with
/// constant speed and turn rate). `SimObject::track_id` identifies an object across frames.
pub struct SequenceSim {
    seed: u64,
    world: World,
    renderer: Renderer,
}

impl SequenceSim {
    /// The world being scanned.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Frame `k` of the sequence (deterministic).
    pub fn frame(&mut self, k: u64) -> SimFrame {
        let mut f = SimFrame::default();
        self.frame_into(k, &mut f);
        f
    }

    /// Frame `k` written into `out`, reusing its buffers.
    pub fn frame_into(&mut self, k: u64, out: &mut SimFrame) {
        self.renderer.render(
            &self.world,
            k as f64 * FRAME_PERIOD_S,
            mix(self.seed, k, 3),
            out,
        );
    }
}
