//! The int8 layers of inference: conv2, conv3, deconv4, deconv5a, deconv5b and deconv6b as [`QLayer`]s
//! ([`crate::qconv`]), each quantizing its sources with their calibrated maxima. With the dense box head they
//! run in the forward's loop; with the sparse head deconv5b and deconv6b run at the sparse head's cells
//! ([`Int8Trunk::run_sparse_5b`], [`Int8Trunk::run_sparse_6b`]). conv1 and deconv6a stay f32, and every layer
//! still writes its f32 output, so the rest of the forward (the sparse head's reads included) is unchanged.

use crate::config::{LayerId, LayerShape};
use crate::model::Fcn;
use crate::qconv::{Int8Calibration, QLayer};
use faer::Par;

/// The layers run in int8 and the sources of each, concatenated in this order.
const INT8_LAYERS: [(LayerId, &[LayerId]); 6] = [
    (LayerId::Conv2, &[LayerId::Conv1]),
    (LayerId::Conv3, &[LayerId::Conv2]),
    (LayerId::Deconv4, &[LayerId::Conv3]),
    (LayerId::Deconv5a, &[LayerId::Conv2, LayerId::Deconv4]),
    (LayerId::Deconv5b, &[LayerId::Conv2, LayerId::Deconv4]),
    (LayerId::Deconv6b, &[LayerId::Conv1, LayerId::Deconv5b]),
];

/// The layers the forward's loop runs only with the dense box head (the sparse head runs them at its cells).
fn box_head_layer(id: LayerId) -> bool {
    matches!(id, LayerId::Deconv5b | LayerId::Deconv6b)
}

/// The sources of int8 layer `id` (none for another layer).
fn sources(id: LayerId) -> &'static [LayerId] {
    INT8_LAYERS
        .iter()
        .find(|l| l.0 == id)
        .map_or(&[][..], |l| l.1)
}

/// The calibrated maximum of source `src`, one of [`CALIBRATED`] (every source in [`INT8_LAYERS`] is).
fn act_max(cal: &Int8Calibration, src: LayerId) -> f32 {
    let i = CALIBRATED.iter().position(|&c| c == src);
    cal.act_max[i.unwrap_or(0)]
}

/// The input channels' scales of layer `id`: each source's maximum / 127 over its channels.
fn input_scales(id: LayerId, shapes: &[LayerShape; 8], cal: &Int8Calibration) -> Vec<f32> {
    let mut in_scale = Vec::with_capacity(shapes[id.index()].cin);
    for &src in sources(id) {
        let m = act_max(cal, src) / 127.0;
        in_scale.extend(std::iter::repeat_n(m, shapes[src.index()].cout()));
    }
    in_scale
}

/// The layers whose output maxima an [`Int8Calibration`] holds, in its order.
pub(crate) const CALIBRATED: [LayerId; 5] = [
    LayerId::Conv1,
    LayerId::Conv2,
    LayerId::Conv3,
    LayerId::Deconv4,
    LayerId::Deconv5b,
];

/// The int8 layers of one forward, packed for the model with stamp `packed_for`.
pub(crate) struct Int8Trunk {
    cal: Int8Calibration,
    /// Per layer of [`crate::LAYERS`]: its int8 plan, and its input channels' scales.
    layers: Vec<Option<(QLayer, Vec<f32>)>>,
    packed_for: u64,
    /// With the sparse box head: deconv5b at the cells it needs, reading deconv5a's image, packed for the model
    /// with stamp `packed_5b`.
    sparse_5b: Option<QLayer>,
    packed_5b: u64,
    /// With the sparse box head: deconv6b at the candidates, on its own image of conv1 and of deconv5b's
    /// computed cells, packed for the model with stamp `packed_6b`.
    sparse_6b: Option<(QLayer, Vec<f32>)>,
    packed_6b: u64,
}

impl Int8Trunk {
    /// Plans the int8 layers for `shapes` with calibration `cal`; every maximum must be finite and positive.
    /// With `dense_box_head` deconv5b and deconv6b run in the forward's loop; otherwise the sparse head runs
    /// them at its cells.
    pub fn new(shapes: &[LayerShape; 8], cal: Int8Calibration, dense_box_head: bool) -> Self {
        let mut layers: Vec<Option<(QLayer, Vec<f32>)>> = (0..8).map(|_| None).collect();
        for (id, _) in INT8_LAYERS {
            if box_head_layer(id) && !dense_box_head {
                continue;
            }
            let q = QLayer::new(&shapes[id.index()], id.is_deconv());
            layers[id.index()] = Some((q, input_scales(id, shapes, &cal)));
        }
        let s5b = &shapes[LayerId::Deconv5b.index()];
        let s5a = &shapes[LayerId::Deconv5a.index()];
        let same_geometry = (s5a.spec.kernel, s5a.spec.stride, s5a.spec.padding, s5a.cin)
            == (s5b.spec.kernel, s5b.spec.stride, s5b.spec.padding, s5b.cin);
        let sparse_5b =
            (!dense_box_head && same_geometry).then(|| QLayer::new(s5b, true).without_image());
        let sparse_6b = (!dense_box_head).then(|| {
            let id = LayerId::Deconv6b;
            (
                QLayer::new(&shapes[id.index()], true),
                input_scales(id, shapes, &cal),
            )
        });
        Self {
            cal,
            layers,
            packed_for: 0,
            sparse_5b,
            packed_5b: 0,
            sparse_6b,
            packed_6b: 0,
        }
    }

    /// deconv5b in int8 at the cells `cells` lists by phase ([`crate::sparse::SparseDeconv::cells`]), from
    /// deconv5a's image of the same forward, into `out` (`[cout, ho, wo]`; other cells untouched). Returns false
    /// (and does nothing) when this trunk has no sparse deconv5b (deconv5b's geometry differs from deconv5a's).
    pub fn run_sparse_5b(
        &mut self,
        fcn: &Fcn,
        cells: &[Vec<u32>],
        out: &mut [f32],
        par: Par,
    ) -> bool {
        let (Some(q), Some((image, in_scale))) = (
            self.sparse_5b.as_mut(),
            self.layers[LayerId::Deconv5a.index()].as_ref(),
        ) else {
            return false;
        };
        if self.packed_5b != fcn.stamp() {
            let p = fcn.layer(LayerId::Deconv5b);
            q.pack(&p.weight, &p.bias, in_scale);
            self.packed_5b = fcn.stamp();
        }
        q.forward_cells(image.image(), cells, true, out, par);
        true
    }

    /// The calibration in use.
    pub fn calibration(&self) -> Int8Calibration {
        self.cal
    }

    /// Runs layer `id` in int8 when it is one of the trunk's, from `acts` (the outputs of the layers before
    /// it) into `out`; returns false (and does nothing) for the other layers.
    pub fn run(
        &mut self,
        id: LayerId,
        fcn: &Fcn,
        acts: &[Vec<f32>],
        out: &mut [f32],
        par: Par,
    ) -> bool {
        let Some((q, in_scale)) = self.layers[id.index()].as_mut() else {
            return false;
        };
        if self.packed_for != fcn.stamp() {
            let p = fcn.layer(id);
            q.pack(&p.weight, &p.bias, in_scale);
        }
        let mut c0 = 0;
        for &src in sources(id) {
            let m = act_max(&self.cal, src);
            let x = &acts[src.index()];
            q.quantize_source(x, c0, 127.0 / m);
            c0 += x.len() / (q.plane_in());
        }
        q.forward(crate::net::has_relu(id), out, par);
        true
    }

    /// deconv6b in int8 at the candidates `cells` lists by phase ([`crate::sparse::SparseDeconv::cells`]) into
    /// `out` (`[cout, h, w]`; other cells untouched), from conv1's output and deconv5b's at the cells `read`
    /// (every cell a candidate reads; the others are not quantized). Returns false (and does nothing) when this
    /// trunk has no sparse deconv6b (the dense box head).
    #[allow(clippy::too_many_arguments)]
    pub fn run_sparse_6b(
        &mut self,
        fcn: &Fcn,
        conv1: &[f32],
        deconv5b: &[f32],
        read: &[Vec<u32>],
        cells: &[Vec<u32>],
        out: &mut [f32],
        par: Par,
    ) -> bool {
        let Some((q, in_scale)) = self.sparse_6b.as_mut() else {
            return false;
        };
        if self.packed_6b != fcn.stamp() {
            let p = fcn.layer(LayerId::Deconv6b);
            q.pack(&p.weight, &p.bias, in_scale);
            self.packed_6b = fcn.stamp();
        }
        let (m1, m5b) = (
            act_max(&self.cal, LayerId::Conv1),
            act_max(&self.cal, LayerId::Deconv5b),
        );
        q.quantize_source(conv1, 0, 127.0 / m1);
        let c0 = conv1.len() / q.plane_in();
        q.quantize_cells(
            deconv5b,
            c0,
            127.0 / m5b,
            read.iter().flatten().map(|&k| k as usize),
        );
        q.forward_cells(q.image(), cells, false, out, par);
        true
    }

    /// Marks the weights packed for `fcn` (after a whole forward).
    pub fn packed(&mut self, fcn: &Fcn) {
        self.packed_for = fcn.stamp();
    }
}
