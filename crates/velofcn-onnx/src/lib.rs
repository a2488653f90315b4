//! # velofcn-onnx: the velofcn network as an ONNX model
//!
//! [`export`] turns a trained [`Fcn`] (as [`Fcn::load`] reads it from a safetensors file) into an ONNX model
//! (IR version 8, opset 17: Softmax over one axis and Split with its sizes as an input need opset 13 or later)
//! for a fixed input size, and [`write_file`] writes it as a `.onnx` file. The protobuf encoding is this
//! crate's own ([`wire`], [`proto`]): no `protoc`, no generated code, no Python.
//!
//! ## Inputs and outputs
//!
//! | name | shape | what |
//! |---|---|---|
//! | `input` | `[1, 2, H, W]` float32 | the point map's first two planes, raw: `d` (horizontal range) and `z` (height), metres; empty cells 0 |
//! | `objectness` | `[1, 2, H, W]` float32 | softmax over deconv6a: background, vehicle probability |
//! | `boxes` | `[1, C, H, W]` float32 | deconv6b: the 24 box channels of eq. (4) (no activation); with `C = 26`, channels 24-25 are the front/rear head after its own softmax |
//!
//! `H x W` is the point map's size (64 x 512 for the shipped projection); `C` is 24 or 26, as the model's config
//! says ([`FcnConfig::has_heading`]). The input scale of the model's config is the graph's first node (a `Mul`),
//! so the caller feeds metres, as to [`velofcn_fcn::InferenceContext::forward`]; both outputs are what that
//! forward returns.
//!
//! ## The graph
//!
//! `Mul(input, input_scale)`, conv1..conv3 (`Conv` + `Relu`), deconv4 (`ConvTranspose` + `Relu`),
//! `Concat(conv2, deconv4)` into deconv5a and deconv5b (`ConvTranspose` + `Relu`), `Concat(conv1, deconv5a)` into
//! deconv6a then `Softmax(axis 1)` = `objectness`, `Concat(conv1, deconv5b)` into deconv6b = `boxes` (for 26
//! channels: `Split [24, 2]`, `Softmax` on the 2, `Concat`). Weights are the initializers `LAYER.weight` and
//! `LAYER.bias` in the layouts of `Conv` (`[cout, cin, kh, kw]`) and `ConvTranspose` (`[cin, cout, kh, kw]`),
//! which are velofcn-fcn's own. The model's metadata carries the network config as JSON under
//! `velofcn.config`.
//!
//! ```
//! use velofcn_fcn::{Fcn, FcnConfig};
//! let fcn = Fcn::init(FcnConfig::default(), 1).unwrap();
//! let model = velofcn_onnx::export(&fcn, 64, 512).unwrap();
//! assert_eq!(model.graph.outputs[1].shape, [1, 26, 64, 512]);
//! let bytes = model.to_bytes();
//! assert!(bytes.len() > 4 * fcn.config().num_params()); // float32 weights and biases
//! ```
#![warn(missing_docs)]

pub mod proto;
pub mod wire;

use std::path::{Path, PathBuf};

use proto::{AttrValue, Graph, Model, Node, Tensor, ValueInfo};
use velofcn_fcn::{
    BOX_CHANNELS, Fcn, FcnConfig, HEADING_CHANNELS, IN_CHANNELS, LayerId, OBJ_CHANNELS,
};

/// The input's name.
pub const INPUT: &str = "input";
/// The objectness output's name.
pub const OBJECTNESS: &str = "objectness";
/// The box map output's name.
pub const BOXES: &str = "boxes";
/// The ONNX operator set the graph is written for.
pub const OPSET: i64 = 17;
/// The ONNX IR version written (onnx 1.10 and later read it).
pub const IR_VERSION: i64 = 8;
/// The metadata key under which the network config is stored as JSON.
pub const CONFIG_KEY: &str = "velofcn.config";

/// What can fail.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The network does not fit the input size (or its config is invalid).
    #[error("the network at {rows} x {cols}: {source}")]
    Shape {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
        /// velofcn-fcn's reason.
        source: velofcn_fcn::Error,
    },
    /// The file could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// The ONNX model of `fcn` for a `[1, 2, rows, cols]` input (see the crate documentation for the graph).
pub fn export(fcn: &Fcn, rows: usize, cols: usize) -> Result<Model, Error> {
    let cfg = fcn.config();
    cfg.shapes(rows, cols)
        .map_err(|source| Error::Shape { rows, cols, source })?;
    let mut b = Builder {
        fcn,
        cfg,
        nodes: Vec::new(),
        inits: Vec::new(),
    };
    b.inits.push(Tensor::float(
        "input_scale",
        &[1, IN_CHANNELS, 1, 1],
        cfg.input_scale.to_vec(),
    ));
    b.nodes
        .push(Node::new("Mul", &[INPUT, "input_scale"], &["scaled"]));
    let c1 = b.layer(LayerId::Conv1, "scaled", true);
    let c2 = b.layer(LayerId::Conv2, c1, true);
    let c3 = b.layer(LayerId::Conv3, c2, true);
    let d4 = b.layer(LayerId::Deconv4, c3, true);
    b.nodes.push(concat(&[c2, d4], "cat5"));
    let d5a = b.layer(LayerId::Deconv5a, "cat5", true);
    let d5b = b.layer(LayerId::Deconv5b, "cat5", true);
    b.nodes.push(concat(&[c1, d5a], "cat6a"));
    b.nodes.push(concat(&[c1, d5b], "cat6b"));
    let logits = b.layer(LayerId::Deconv6a, "cat6a", false);
    b.nodes.push(softmax(logits, OBJECTNESS));
    let cb = cfg.deconv6b.out_channels;
    if cfg.has_heading() {
        let raw = b.layer(LayerId::Deconv6b, "cat6b", false);
        b.inits.push(Tensor::int64(
            "split_sizes",
            &[2],
            vec![BOX_CHANNELS as i64, HEADING_CHANNELS as i64],
        ));
        b.nodes.push(
            Node::new("Split", &[raw, "split_sizes"], &["box24", "head"])
                .attr("axis", AttrValue::Int(1)),
        );
        b.nodes.push(softmax("head", "head_p"));
        b.nodes.push(concat(&["box24", "head_p"], BOXES));
    } else {
        // deconv6b's output is the graph's output under its own name.
        let last = b.layer(LayerId::Deconv6b, "cat6b", false);
        let node = b.nodes.last_mut().expect("deconv6b was just added");
        debug_assert_eq!(node.outputs, [last]);
        node.outputs = vec![BOXES.to_string()];
    }
    let graph = Graph {
        nodes: b.nodes,
        name: "velofcn".into(),
        initializers: b.inits,
        doc_string: format!(
            "velofcn FCN (Li, Zhang, Xia 2016). input [1,2,{rows},{cols}]: d and z in metres (empty cells 0); \
             objectness [1,2,{rows},{cols}]: softmax (background, vehicle); boxes [1,{cb},{rows},{cols}]: the \
             24 corner offsets of eq. (4){}",
            if cfg.has_heading() {
                ", then the front/rear probabilities"
            } else {
                ""
            }
        ),
        inputs: vec![ValueInfo::float(INPUT, &[1, IN_CHANNELS, rows, cols])],
        outputs: vec![
            ValueInfo::float(OBJECTNESS, &[1, OBJ_CHANNELS, rows, cols]),
            ValueInfo::float(BOXES, &[1, cb, rows, cols]),
        ],
    };
    Ok(Model {
        ir_version: IR_VERSION,
        producer_name: "velofcn".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: String::new(),
        graph,
        opset_import: vec![(String::new(), OPSET)],
        metadata_props: vec![(
            CONFIG_KEY.into(),
            serde_json::to_string(cfg).expect("an FcnConfig serializes"),
        )],
    })
}

/// Exports `fcn` for a `[1, 2, rows, cols]` input ([`export`]) and writes it to `path`; returns the bytes
/// written.
pub fn write_file(fcn: &Fcn, rows: usize, cols: usize, path: &Path) -> Result<usize, Error> {
    let bytes = export(fcn, rows, cols)?.to_bytes();
    std::fs::write(path, &bytes).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(bytes.len())
}

struct Builder<'a> {
    fcn: &'a Fcn,
    cfg: &'a FcnConfig,
    nodes: Vec<Node>,
    inits: Vec<Tensor>,
}

impl Builder<'_> {
    /// Adds layer `id` reading `input`, its initializers, and a `Relu` when `relu`; returns the name of what it
    /// outputs (the layer's name).
    fn layer(&mut self, id: LayerId, input: &str, relu: bool) -> &'static str {
        let name = id.name();
        let s = self.cfg.spec(id);
        let (cin, cout) = (self.cfg.in_channels(id), s.out_channels);
        let [kh, kw] = s.kernel;
        let wshape = if id.is_deconv() {
            [cin, cout, kh, kw]
        } else {
            [cout, cin, kh, kw]
        };
        let p = self.fcn.layer(id);
        let (w, b) = (format!("{name}.weight"), format!("{name}.bias"));
        self.inits
            .push(Tensor::float(&w, &wshape, p.weight.clone()));
        self.inits.push(Tensor::float(&b, &[cout], p.bias.clone()));
        let pre = format!("{name}_pre");
        let out = if relu { pre.as_str() } else { name };
        let op = if id.is_deconv() {
            "ConvTranspose"
        } else {
            "Conv"
        };
        let ints = |v: [usize; 2]| AttrValue::Ints(v.iter().map(|&x| x as i64).collect());
        let [ph, pw] = s.padding;
        // Attributes sorted by name, as onnx's `make_node` writes them.
        self.nodes.push(
            Node::new(op, &[input, &w, &b], &[out])
                .named(name)
                .attr("kernel_shape", ints(s.kernel))
                .attr(
                    "pads",
                    AttrValue::Ints([ph, pw, ph, pw].iter().map(|&x| x as i64).collect()),
                )
                .attr("strides", ints(s.stride)),
        );
        if relu {
            self.nodes.push(Node::new("Relu", &[&pre], &[name]));
        }
        name
    }
}

fn concat(inputs: &[&str], out: &str) -> Node {
    Node::new("Concat", inputs, &[out]).attr("axis", AttrValue::Int(1))
}

fn softmax(input: &str, out: &str) -> Node {
    Node::new("Softmax", &[input], &[out]).attr("axis", AttrValue::Int(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_network_has_the_documented_graph() {
        let fcn = Fcn::init(FcnConfig::default(), 3).unwrap();
        let m = export(&fcn, 64, 512).unwrap();
        let g = &m.graph;
        let ops: Vec<&str> = g.nodes.iter().map(|n| n.op_type.as_str()).collect();
        assert_eq!(
            ops.iter().filter(|o| **o == "ConvTranspose").count(),
            5,
            "{ops:?}"
        );
        assert_eq!(ops.iter().filter(|o| **o == "Conv").count(), 3);
        assert_eq!(ops.iter().filter(|o| **o == "Relu").count(), 6);
        assert_eq!(ops.iter().filter(|o| **o == "Softmax").count(), 2);
        assert_eq!(ops[..2], ["Mul", "Conv"]);
        assert_eq!(
            ops[ops.len() - 4..],
            ["ConvTranspose", "Split", "Softmax", "Concat"]
        );
        assert_eq!(g.initializers.len(), 1 + 16 + 1);
        let params: usize = g
            .initializers
            .iter()
            .filter(|t| t.name.contains('.'))
            .map(|t| t.dims.iter().product::<i64>() as usize)
            .sum();
        assert_eq!(params, fcn.config().num_params());
        assert_eq!(g.inputs[0].shape, [1, 2, 64, 512]);
        assert_eq!(g.outputs[0].shape, [1, 2, 64, 512]);
        // Every node input is the graph input, an initializer or an earlier node's output.
        let mut known: Vec<&str> = vec![INPUT];
        known.extend(g.initializers.iter().map(|t| t.name.as_str()));
        for n in &g.nodes {
            for i in &n.inputs {
                assert!(
                    known.contains(&i.as_str()),
                    "{} reads unknown {i}",
                    n.op_type
                );
            }
            known.extend(n.outputs.iter().map(String::as_str));
        }
        assert!(known.contains(&OBJECTNESS) && known.contains(&BOXES));
        // The config round-trips through the metadata.
        let back: FcnConfig = serde_json::from_str(&m.metadata_props[0].1).unwrap();
        assert_eq!(&back, fcn.config());
    }

    #[test]
    fn the_paper_network_ends_in_deconv6b_named_boxes() {
        let mut cfg = FcnConfig::default();
        cfg.deconv6b.out_channels = BOX_CHANNELS;
        let fcn = Fcn::init(cfg, 3).unwrap();
        let m = export(&fcn, 64, 512).unwrap();
        let last = m.graph.nodes.last().unwrap();
        assert_eq!(
            (last.op_type.as_str(), last.outputs[0].as_str()),
            ("ConvTranspose", BOXES)
        );
        assert_eq!(m.graph.outputs[1].shape, [1, 24, 64, 512]);
        assert!(!m.graph.nodes.iter().any(|n| n.op_type == "Split"));
    }

    #[test]
    fn a_size_the_network_does_not_fit_is_an_error() {
        let fcn = Fcn::init(FcnConfig::default(), 3).unwrap();
        let e = export(&fcn, 64, 510).unwrap_err().to_string();
        assert!(e.contains("64 x 510") && e.contains("deconv"), "{e}");
    }
}
