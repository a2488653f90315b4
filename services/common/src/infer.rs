//! infer: the FCN's forward pass (Fig. 2) on each point map, read in place; the objectness
//! and box maps are written once, straight into the loaned `velofcn/box_map` sample.

use anyhow::Result;
#[cfg(test)]
use velofcn_config::BoxHead;
use velofcn_config::PipelineConfig;
use velofcn_fcn::{BoxHeadContext, Fcn, FcnConfig, Int8Calibration, Par};
use velofcn_geom::{Plane, PointMapRef};
use velofcn_ipc::Bus;
use velofcn_msgs::{Stage, point_map};

use crate::ports::{MapOutput, NewestPointMap};
use crate::stage::{Task, Verdict, serve};

/// The network with its preallocated context: a point map in, a box map out (2 objectness
/// planes, the 24 box planes of eq. 3, then the 2 front/rear planes).
pub struct Infer {
    fcn: Fcn,
    head: BoxHeadContext,
    par: Par,
    dims: (usize, usize),
}

impl std::fmt::Debug for Infer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Infer")
            .field("dims", &self.dims)
            .finish_non_exhaustive()
    }
}

/// Loads the configured model, or initialises one from the seed when the file is missing.
pub fn load_model(c: &PipelineConfig) -> Result<Fcn> {
    let m = &c.model;
    if m.path.exists() {
        tracing::info!(path = %m.path.display(), "loading model");
        Ok(Fcn::load(&m.path)?)
    } else {
        tracing::warn!(path = %m.path.display(), seed = m.seed, "model file not found: using untrained weights from a fixed seed (detections are not meaningful)");
        Ok(Fcn::init(FcnConfig::default(), m.seed)?)
    }
}

impl Task for Infer {
    const STAGE: Stage = Stage::Infer;
    type In<'a> = PointMapRef<'a>;
    type Out<'a> = &'a mut [f32];

    fn new(config: &PipelineConfig, threads: usize) -> Result<Self> {
        let (rows, cols) = (config.projection.rows, config.projection.cols);
        let fcn = load_model(config)?;
        let mut head = BoxHeadContext::new(fcn.config(), rows, cols, config.sparse_box_head())?;
        head.set_int8(
            config
                .int8_act_max()
                .map(|act_max| Int8Calibration { act_max }),
        )?;
        let par = velofcn_fcn::par_for(threads);
        tracing::info!(rows, cols, threads, box_head = ?config.infer.box_head,
            precision = ?config.infer.precision, "network ready");
        Ok(Self {
            fcn,
            head,
            par,
            dims: (rows, cols),
        })
    }

    /// Runs the network on `points`' (d, z) planes into `out` (`28 x rows x cols`,
    /// `velofcn_msgs::BOX_MAP_PLANES`). A model without the front/rear head gets 0.5 in both of
    /// those planes (heading unknown up to a half-turn). With `[infer] box_head = "sparse"` the
    /// box planes hold values only at detect's candidate cells and NaN elsewhere. A map of other
    /// dimensions than the context's is rejected.
    fn process(&mut self, points: PointMapRef<'_>, out: &mut [f32]) -> Result<Verdict> {
        if (points.rows(), points.cols()) != self.dims {
            return Ok(Verdict::Reject(
                "point map of other dimensions than the model context",
            ));
        }
        let n = self.dims.0 * self.dims.1;
        let (objectness, rest) = out.split_at_mut(2 * n);
        let (boxes, unknown) = rest.split_at_mut(self.fcn.config().deconv6b.out_channels * n);
        self.head.forward_into(
            &self.fcn,
            points.fcn_input(),
            points.plane(Plane::Mask),
            objectness,
            boxes,
            self.par,
        )?;
        unknown.fill(0.5);
        Ok(Verdict::Publish)
    }
}

const ABOUT: &str = "velofcn's infer stage: runs the paper's fully convolutional network on each \
velofcn/point_map sample, read in place, and writes the objectness map and the 24-channel box \
map in place into velofcn/box_map. Only the newest point map is inferred; older queued ones are \
counted as dropped.";

/// `velofcn-infer`'s main.
pub fn main() -> Result<()> {
    let open = |bus: &Bus, c: &PipelineConfig| {
        Ok((NewestPointMap::open(bus, c)?, MapOutput::box_map(bus, c)?))
    };
    serve(
        "velofcn-infer",
        ABOUT,
        |c| &c.process.infer,
        open,
        |t: &mut Infer, sample, loan| {
            t.process(
                point_map(sample.header(), sample.data())?,
                loan.payload_mut(),
            )
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use velofcn_geom::Projector;
    use velofcn_msgs::box_map_len;

    #[test]
    fn the_box_map_is_the_networks_output_in_place() {
        let mut c = PipelineConfig::default();
        c.model.path = "no/such/model.safetensors".into(); // the seeded weights
        c.infer.box_head = BoxHead::Dense;
        let mut infer = Infer::new(&c, 1).unwrap();
        let scan = velofcn_sim::Simulator::new(velofcn_sim::SimConfig::default(), 2)
            .unwrap()
            .frame(0)
            .points;
        let (map, _) = Projector::new(c.projection).unwrap().project(&scan);
        let (rows, cols) = (map.rows, map.cols);
        let mut out = vec![f32::NAN; box_map_len(rows, cols)];
        assert_eq!(
            infer.process(map.view(), &mut out).unwrap(),
            Verdict::Publish
        );

        let fcn = load_model(&c).unwrap();
        let mut ctx = velofcn_fcn::InferenceContext::new(fcn.config(), 1, rows, cols).unwrap();
        let want = ctx.forward(&fcn, map.view().fcn_input(), Par::Seq).unwrap();
        let n = rows * cols;
        assert_eq!(&out[..2 * n], want.objectness);
        assert_eq!(&out[2 * n..], want.boxes);
        assert!(fcn.config().has_heading() && want.boxes.len() == 26 * n);
    }

    /// The shipped model on a simulated scan: the sparse box map (the shipped config's) equals the dense one
    /// at every cell detect decodes, is NaN at the others, and detect finds the same boxes in both.
    #[test]
    fn the_sparse_box_map_gives_detect_what_the_dense_one_does() {
        let mut c = PipelineConfig::default();
        c.model.path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../models/velofcn-sim.safetensors"
        )
        .into();
        assert_eq!(c.infer.box_head, BoxHead::Sparse);
        let mut sparse = Infer::new(&c, 1).unwrap();
        c.infer.box_head = BoxHead::Dense;
        let mut dense = Infer::new(&c, 1).unwrap();
        let scan = velofcn_sim::Simulator::new(velofcn_sim::SimConfig::default(), 3)
            .unwrap()
            .frame(0)
            .points;
        let (map, _) = Projector::new(c.projection).unwrap().project(&scan);
        let (rows, cols) = (map.rows, map.cols);
        let n = rows * cols;
        let mut a = vec![0.0; box_map_len(rows, cols)];
        let mut b = vec![0.0; box_map_len(rows, cols)];
        sparse.process(map.view(), &mut a).unwrap();
        dense.process(map.view(), &mut b).unwrap();
        assert_eq!(a[..2 * n], b[..2 * n]);
        let mask = map.view().plane(Plane::Mask);
        let thr = c.detect.objectness_threshold;
        let cand = |k: usize| mask[k] != 0.0 && b[n + k] > b[k] && b[n + k] > thr;
        let count = (0..n).filter(|&k| cand(k)).count();
        assert!(count > 100, "{count} candidates: the scan should hold cars");
        for plane in 2..2 + 26 {
            for k in 0..n {
                let (x, y) = (a[plane * n + k], b[plane * n + k]);
                if cand(k) {
                    assert!(
                        (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                        "plane {plane} cell {k}: {x} vs {y}"
                    );
                } else {
                    assert!(x.is_nan(), "plane {plane} cell {k}");
                }
            }
        }
        let mut det = velofcn_detector::Detector::new(c.detect).unwrap();
        let boxes = |out: &[f32], det: &mut velofcn_detector::Detector| {
            det.detect(map.view(), &out[..2 * n], &out[2 * n..28 * n])
                .unwrap()
                .to_vec()
        };
        let (da, db) = (boxes(&a, &mut det), boxes(&b, &mut det));
        assert!(!db.is_empty());
        assert_eq!(da.len(), db.len());
        for (x, y) in da.iter().zip(&db) {
            assert!(
                (x.bbox.center - y.bbox.center).norm() < 1e-3
                    && (x.score - y.score).abs() < 1e-3 * y.score.abs().max(1.0),
                "{x:?} vs {y:?}"
            );
        }
    }

    #[test]
    fn a_model_without_the_front_rear_head_leaves_the_heading_unknown() {
        let c = PipelineConfig::default();
        let mut config = FcnConfig::default();
        config.deconv6b.out_channels = velofcn_fcn::BOX_CHANNELS;
        let fcn = Fcn::init(config, 3).unwrap();
        let (rows, cols) = (c.projection.rows, c.projection.cols);
        let mut infer = Infer {
            head: BoxHeadContext::new(fcn.config(), rows, cols, None).unwrap(),
            fcn,
            par: Par::Seq,
            dims: (rows, cols),
        };
        let data = vec![0.0; 6 * rows * cols];
        let mut out = vec![f32::NAN; box_map_len(rows, cols)];
        let map = PointMapRef::new(rows, cols, &data).unwrap();
        assert_eq!(infer.process(map, &mut out).unwrap(), Verdict::Publish);
        let n = rows * cols;
        assert!(out[26 * n..].iter().all(|&v| v == 0.5));
        assert!(out[..26 * n].iter().all(|v| v.is_finite()));
    }

    #[test]
    fn a_point_map_of_other_dimensions_is_rejected() {
        let mut c = PipelineConfig::default();
        c.model.path = "no/such/model.safetensors".into();
        let mut infer = Infer::new(&c, 1).unwrap();
        let data = vec![0.0; 6 * 32 * 256];
        let small = PointMapRef::new(32, 256, &data).unwrap();
        let mut out = vec![0.0; box_map_len(64, 512)];
        assert!(matches!(
            infer.process(small, &mut out).unwrap(),
            Verdict::Reject(_)
        ));
    }
}
