//! The few ONNX messages the exporter writes (`onnx.proto`, IR version 8), each with the fields it needs and
//! their field numbers: [`Model`] (`ModelProto`), [`Graph`] (`GraphProto`), [`Node`] (`NodeProto`),
//! [`Attribute`] (`AttributeProto`), [`Tensor`] (`TensorProto`, data as `raw_data`) and [`ValueInfo`]
//! (`ValueInfoProto` with its `TypeProto.Tensor` and `TensorShapeProto`).
//!
//! Fields are encoded in field-number order, the order of protobuf's own serializers.

use crate::wire::Writer;

/// `TensorProto.DataType.FLOAT`.
pub const FLOAT: i32 = 1;
/// `TensorProto.DataType.INT64`.
pub const INT64: i32 = 7;

/// `ModelProto`.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// `ir_version` (1).
    pub ir_version: i64,
    /// `producer_name` (2).
    pub producer_name: String,
    /// `producer_version` (3).
    pub producer_version: String,
    /// `doc_string` (6); empty: not written.
    pub doc_string: String,
    /// `graph` (7).
    pub graph: Graph,
    /// `opset_import` (8): `(domain, version)`, `""` the default ONNX domain.
    pub opset_import: Vec<(String, i64)>,
    /// `metadata_props` (14): key, value.
    pub metadata_props: Vec<(String, String)>,
}

/// `GraphProto`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Graph {
    /// `node` (1), in topological order.
    pub nodes: Vec<Node>,
    /// `name` (2).
    pub name: String,
    /// `initializer` (5).
    pub initializers: Vec<Tensor>,
    /// `doc_string` (10); empty: not written.
    pub doc_string: String,
    /// `input` (11).
    pub inputs: Vec<ValueInfo>,
    /// `output` (12).
    pub outputs: Vec<ValueInfo>,
}

/// `NodeProto`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Node {
    /// `input` (1).
    pub inputs: Vec<String>,
    /// `output` (2).
    pub outputs: Vec<String>,
    /// `name` (3); empty: not written.
    pub name: String,
    /// `op_type` (4).
    pub op_type: String,
    /// `attribute` (5).
    pub attributes: Vec<Attribute>,
}

/// An attribute's value: `f` (2) with type FLOAT (1), `i` (3) with INT (2), `ints` (8) with INTS (7).
#[derive(Debug, Clone, PartialEq)]
pub enum AttrValue {
    /// A float.
    Float(f32),
    /// An integer.
    Int(i64),
    /// A list of integers.
    Ints(Vec<i64>),
}

/// `AttributeProto`.
#[derive(Debug, Clone, PartialEq)]
pub struct Attribute {
    /// `name` (1).
    pub name: String,
    /// The value and with it `type` (20).
    pub value: AttrValue,
}

/// A tensor's elements.
#[derive(Debug, Clone, PartialEq)]
pub enum TensorData {
    /// FLOAT.
    Float(Vec<f32>),
    /// INT64.
    Int64(Vec<i64>),
}

/// `TensorProto`: an initializer, its elements little-endian in `raw_data`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// `dims` (1).
    pub dims: Vec<i64>,
    /// The elements: `data_type` (2) and `raw_data` (9).
    pub data: TensorData,
    /// `name` (8).
    pub name: String,
}

/// `ValueInfoProto` of a tensor with a fixed shape.
#[derive(Debug, Clone, PartialEq)]
pub struct ValueInfo {
    /// `name` (1).
    pub name: String,
    /// `type.tensor_type.elem_type` (2.1.1).
    pub elem_type: i32,
    /// `type.tensor_type.shape.dim[].dim_value` (2.1.2.1.1).
    pub shape: Vec<i64>,
}

impl Model {
    /// The serialized model: the bytes of a `.onnx` file.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.int64(1, self.ir_version);
        w.string(2, &self.producer_name);
        w.string(3, &self.producer_version);
        if !self.doc_string.is_empty() {
            w.string(6, &self.doc_string);
        }
        w.message(7, |m| self.graph.encode(m));
        for (domain, version) in &self.opset_import {
            w.message(8, |m| {
                m.string(1, domain);
                m.int64(2, *version);
            });
        }
        for (key, value) in &self.metadata_props {
            w.message(14, |m| {
                m.string(1, key);
                m.string(2, value);
            });
        }
        w.into_bytes()
    }
}

impl Graph {
    /// Writes the graph's fields.
    pub fn encode(&self, w: &mut Writer) {
        for n in &self.nodes {
            w.message(1, |m| n.encode(m));
        }
        w.string(2, &self.name);
        for t in &self.initializers {
            w.message(5, |m| t.encode(m));
        }
        if !self.doc_string.is_empty() {
            w.string(10, &self.doc_string);
        }
        for v in &self.inputs {
            w.message(11, |m| v.encode(m));
        }
        for v in &self.outputs {
            w.message(12, |m| v.encode(m));
        }
    }
}

impl Node {
    /// A node without a name or attributes.
    pub fn new(op_type: &str, inputs: &[&str], outputs: &[&str]) -> Self {
        Self {
            inputs: inputs.iter().map(|s| s.to_string()).collect(),
            outputs: outputs.iter().map(|s| s.to_string()).collect(),
            name: String::new(),
            op_type: op_type.to_string(),
            attributes: Vec::new(),
        }
    }

    /// The same node with this name.
    pub fn named(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }

    /// The same node with one more attribute.
    pub fn attr(mut self, name: &str, value: AttrValue) -> Self {
        self.attributes.push(Attribute {
            name: name.to_string(),
            value,
        });
        self
    }

    /// Writes the node's fields.
    pub fn encode(&self, w: &mut Writer) {
        for s in &self.inputs {
            w.string(1, s);
        }
        for s in &self.outputs {
            w.string(2, s);
        }
        if !self.name.is_empty() {
            w.string(3, &self.name);
        }
        w.string(4, &self.op_type);
        for a in &self.attributes {
            w.message(5, |m| a.encode(m));
        }
    }
}

impl Attribute {
    /// Writes the attribute's fields.
    pub fn encode(&self, w: &mut Writer) {
        w.string(1, &self.name);
        let kind = match &self.value {
            AttrValue::Float(f) => {
                w.float(2, *f);
                1
            }
            AttrValue::Int(i) => {
                w.int64(3, *i);
                2
            }
            AttrValue::Ints(v) => {
                for i in v {
                    w.int64(8, *i);
                }
                7
            }
        };
        w.int64(20, kind);
    }
}

impl Tensor {
    /// A FLOAT initializer.
    pub fn float(name: &str, dims: &[usize], data: Vec<f32>) -> Self {
        Self {
            dims: dims.iter().map(|&d| d as i64).collect(),
            data: TensorData::Float(data),
            name: name.to_string(),
        }
    }

    /// An INT64 initializer.
    pub fn int64(name: &str, dims: &[usize], data: Vec<i64>) -> Self {
        Self {
            dims: dims.iter().map(|&d| d as i64).collect(),
            data: TensorData::Int64(data),
            name: name.to_string(),
        }
    }

    /// Writes the tensor's fields.
    pub fn encode(&self, w: &mut Writer) {
        for &d in &self.dims {
            w.int64(1, d);
        }
        let (kind, raw): (i32, Vec<u8>) = match &self.data {
            TensorData::Float(v) => (FLOAT, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
            TensorData::Int64(v) => (INT64, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        };
        w.int64(2, i64::from(kind));
        w.string(8, &self.name);
        w.bytes(9, &raw);
    }
}

impl ValueInfo {
    /// A FLOAT tensor of a fixed shape.
    pub fn float(name: &str, shape: &[usize]) -> Self {
        Self {
            name: name.to_string(),
            elem_type: FLOAT,
            shape: shape.iter().map(|&d| d as i64).collect(),
        }
    }

    /// Writes the value info's fields.
    pub fn encode(&self, w: &mut Writer) {
        w.string(1, &self.name);
        w.message(2, |ty| {
            ty.message(1, |t| {
                t.int64(1, i64::from(self.elem_type));
                t.message(2, |s| {
                    for &d in &self.shape {
                        s.message(1, |dim| dim.int64(1, d));
                    }
                });
            });
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x [1, 2] -> Mul(x, s = [2]) -> Softmax(axis 1) -> y [1, 2]`, opset 17, IR 8.
    pub(crate) fn tiny() -> Model {
        Model {
            ir_version: 8,
            producer_name: "velofcn".into(),
            producer_version: "0.1.0".into(),
            doc_string: String::new(),
            graph: Graph {
                nodes: vec![
                    Node::new("Mul", &["x", "s"], &["m"]),
                    Node::new("Softmax", &["m"], &["y"])
                        .named("sm")
                        .attr("axis", AttrValue::Int(1)),
                ],
                name: "g".into(),
                initializers: vec![Tensor::float("s", &[1], vec![2.0])],
                doc_string: String::new(),
                inputs: vec![ValueInfo::float("x", &[1, 2])],
                outputs: vec![ValueInfo::float("y", &[1, 2])],
            },
            opset_import: vec![(String::new(), 17)],
            metadata_props: Vec::new(),
        }
    }

    fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The bytes were checked against onnx 1.23.2's `SerializeToString` of the same model built with
    /// `onnx.helper` (`make_node`, `numpy_helper.from_array`, `make_tensor_value_info`, `make_model` with
    /// `ir_version = 8`): identical, and `onnx.checker.check_model` accepts them.
    #[test]
    fn a_tiny_model_has_the_expected_bytes() {
        let expected = concat!(
            // ir_version 8, producer_name "velofcn", producer_version "0.1.0"
            "0808",
            "1207",
            "76656c6f66636e",
            "1a05",
            "302e312e30",
            // graph (field 7), 0x6e bytes
            "3a6e",
            // node Mul: input "x", input "s", output "m", op_type "Mul"
            "0a0e",
            "0a0178",
            "0a0173",
            "12016d",
            "22034d756c",
            // node Softmax: input "m", output "y", name "sm", op_type, attribute {name "axis", i 1, type INT}
            "0a20",
            "0a016d",
            "120179",
            "1a02736d",
            "2207536f66746d6178",
            "2a0b",
            "0a0461786973",
            "1801",
            "a00102",
            // name "g"
            "120167",
            // initializer s: dims 1, data_type FLOAT, name "s", raw_data 2.0f
            "2a0d",
            "0801",
            "1001",
            "420173",
            "4a0400000040",
            // input x [1, 2]: name, type { tensor_type { elem_type 1, shape { dim 1, dim 2 } } }
            "5a13",
            "0a0178",
            "120e",
            "0a0c",
            "0801",
            "1208",
            "0a020801",
            "0a020802",
            // output y [1, 2]
            "6213",
            "0a0179",
            "120e",
            "0a0c",
            "0801",
            "1208",
            "0a020801",
            "0a020802",
            // opset_import { domain "", version 17 }
            "4204",
            "0a00",
            "1011",
        );
        assert_eq!(hex(&tiny().to_bytes()), expected);
    }
}
