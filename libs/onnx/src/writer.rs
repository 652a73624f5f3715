//! A minimal ONNX model writer (hand-encoded protobuf), so tests and tools can build small
//! models with a real model's tensor signature without Python. Writes IR version 8 with the
//! default-domain opset you name (ONNX Runtime 1.32 rejects IR version 14).

use crate::manifest::DType;

/// IR version written into every model.
pub const IR_VERSION: i64 = 8;

/// A node attribute.
#[derive(Debug, Clone, PartialEq)]
pub enum Attribute {
    Int(String, i64),
    Float(String, f32),
    Ints(String, Vec<i64>),
    Floats(String, Vec<f32>),
    Str(String, String),
}

impl Attribute {
    pub fn int(name: &str, v: i64) -> Attribute {
        Attribute::Int(name.to_string(), v)
    }
    pub fn float(name: &str, v: f32) -> Attribute {
        Attribute::Float(name.to_string(), v)
    }
    pub fn ints(name: &str, v: &[i64]) -> Attribute {
        Attribute::Ints(name.to_string(), v.to_vec())
    }
    pub fn floats(name: &str, v: &[f32]) -> Attribute {
        Attribute::Floats(name.to_string(), v.to_vec())
    }
    pub fn string(name: &str, v: &str) -> Attribute {
        Attribute::Str(name.to_string(), v.to_string())
    }
}

#[derive(Debug, Clone)]
struct Node {
    op_type: String,
    inputs: Vec<String>,
    outputs: Vec<String>,
    attributes: Vec<Attribute>,
}

#[derive(Debug, Clone)]
struct ValueInfo {
    name: String,
    dtype: DType,
    /// `-1` becomes a named dynamic dimension.
    dims: Vec<i64>,
}

#[derive(Debug, Clone)]
enum InitData {
    F32(Vec<f32>),
    I64(Vec<i64>),
}

#[derive(Debug, Clone)]
struct Initializer {
    name: String,
    dims: Vec<i64>,
    data: InitData,
}

/// Builds one graph and serialises it as a model.
#[derive(Debug, Clone, Default)]
pub struct GraphBuilder {
    name: String,
    nodes: Vec<Node>,
    inputs: Vec<ValueInfo>,
    outputs: Vec<ValueInfo>,
    initializers: Vec<Initializer>,
}

impl GraphBuilder {
    pub fn new(name: &str) -> GraphBuilder {
        GraphBuilder {
            name: name.to_string(),
            ..GraphBuilder::default()
        }
    }

    /// Declares a graph input.
    pub fn input(&mut self, name: &str, dtype: DType, dims: &[i64]) -> &mut Self {
        self.inputs.push(ValueInfo {
            name: name.to_string(),
            dtype,
            dims: dims.to_vec(),
        });
        self
    }

    /// Declares a graph output.
    pub fn output(&mut self, name: &str, dtype: DType, dims: &[i64]) -> &mut Self {
        self.outputs.push(ValueInfo {
            name: name.to_string(),
            dtype,
            dims: dims.to_vec(),
        });
        self
    }

    /// A float constant tensor.
    pub fn constant_f32(&mut self, name: &str, dims: &[i64], data: &[f32]) -> &mut Self {
        self.initializers.push(Initializer {
            name: name.to_string(),
            dims: dims.to_vec(),
            data: InitData::F32(data.to_vec()),
        });
        self
    }

    /// An int64 constant tensor.
    pub fn constant_i64(&mut self, name: &str, dims: &[i64], data: &[i64]) -> &mut Self {
        self.initializers.push(Initializer {
            name: name.to_string(),
            dims: dims.to_vec(),
            data: InitData::I64(data.to_vec()),
        });
        self
    }

    /// Appends a default-domain operator node (nodes must be in topological order).
    pub fn node(
        &mut self,
        op_type: &str,
        inputs: &[&str],
        outputs: &[&str],
        attributes: Vec<Attribute>,
    ) -> &mut Self {
        self.nodes.push(Node {
            op_type: op_type.to_string(),
            inputs: inputs.iter().map(|s| s.to_string()).collect(),
            outputs: outputs.iter().map(|s| s.to_string()).collect(),
            attributes,
        });
        self
    }

    /// Serialised `ModelProto` bytes (IR version 8, default domain at `opset`).
    pub fn to_model_bytes(&self, opset: i64) -> Vec<u8> {
        let mut graph = Vec::new();
        for (i, node) in self.nodes.iter().enumerate() {
            message(&mut graph, 1, &encode_node(node, i));
        }
        string(&mut graph, 2, &self.name);
        for init in &self.initializers {
            message(&mut graph, 5, &encode_initializer(init));
        }
        for value in &self.inputs {
            message(&mut graph, 11, &encode_value_info(value));
        }
        for value in &self.outputs {
            message(&mut graph, 12, &encode_value_info(value));
        }

        let mut model = Vec::new();
        int(&mut model, 1, IR_VERSION as u64);
        string(&mut model, 2, "spatialmind-sm-onnx");
        message(&mut model, 7, &graph);
        let mut opset_id = Vec::new();
        string(&mut opset_id, 1, "");
        int(&mut opset_id, 2, opset as u64);
        message(&mut model, 8, &opset_id);
        model
    }
}

fn dtype_code(dtype: DType) -> u64 {
    match dtype {
        DType::Float32 => 1,
        DType::Int64 => 7,
    }
}

fn encode_node(node: &Node, index: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for input in &node.inputs {
        string(&mut out, 1, input);
    }
    for output in &node.outputs {
        string(&mut out, 2, output);
    }
    string(&mut out, 3, &format!("{}_{index}", node.op_type));
    string(&mut out, 4, &node.op_type);
    for attribute in &node.attributes {
        message(&mut out, 5, &encode_attribute(attribute));
    }
    out
}

fn encode_attribute(attribute: &Attribute) -> Vec<u8> {
    // AttributeProto.AttributeType: FLOAT 1, INT 2, STRING 3, FLOATS 6, INTS 7.
    let mut out = Vec::new();
    match attribute {
        Attribute::Float(name, v) => {
            string(&mut out, 1, name);
            fixed32(&mut out, 2, v.to_bits());
            int(&mut out, 20, 1);
        }
        Attribute::Int(name, v) => {
            string(&mut out, 1, name);
            int(&mut out, 3, *v as u64);
            int(&mut out, 20, 2);
        }
        Attribute::Str(name, v) => {
            string(&mut out, 1, name);
            bytes(&mut out, 4, v.as_bytes());
            int(&mut out, 20, 3);
        }
        Attribute::Floats(name, v) => {
            string(&mut out, 1, name);
            let packed: Vec<u8> = v.iter().flat_map(|f| f.to_le_bytes()).collect();
            bytes(&mut out, 7, &packed);
            int(&mut out, 20, 6);
        }
        Attribute::Ints(name, v) => {
            string(&mut out, 1, name);
            let mut packed = Vec::new();
            for &i in v {
                varint(&mut packed, i as u64);
            }
            bytes(&mut out, 8, &packed);
            int(&mut out, 20, 7);
        }
    }
    out
}

fn encode_initializer(init: &Initializer) -> Vec<u8> {
    let mut out = Vec::new();
    let mut dims = Vec::new();
    for &d in &init.dims {
        varint(&mut dims, d as u64);
    }
    bytes(&mut out, 1, &dims);
    let (code, raw): (u64, Vec<u8>) = match &init.data {
        InitData::F32(v) => (1, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        InitData::I64(v) => (7, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
    };
    int(&mut out, 2, code);
    string(&mut out, 8, &init.name);
    bytes(&mut out, 9, &raw);
    out
}

fn encode_value_info(value: &ValueInfo) -> Vec<u8> {
    let mut shape = Vec::new();
    for (i, &d) in value.dims.iter().enumerate() {
        let mut dim = Vec::new();
        if d >= 0 {
            int(&mut dim, 1, d as u64);
        } else {
            string(&mut dim, 2, &format!("{}_d{i}", value.name));
        }
        message(&mut shape, 1, &dim);
    }
    let mut tensor = Vec::new();
    int(&mut tensor, 1, dtype_code(value.dtype));
    message(&mut tensor, 2, &shape);
    let mut type_proto = Vec::new();
    message(&mut type_proto, 1, &tensor);
    let mut out = Vec::new();
    string(&mut out, 1, &value.name);
    message(&mut out, 2, &type_proto);
    out
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn key(out: &mut Vec<u8>, field: u32, wire: u8) {
    varint(out, (u64::from(field) << 3) | u64::from(wire));
}

fn int(out: &mut Vec<u8>, field: u32, v: u64) {
    key(out, field, 0);
    varint(out, v);
}

fn fixed32(out: &mut Vec<u8>, field: u32, v: u32) {
    key(out, field, 5);
    out.extend_from_slice(&v.to_le_bytes());
}

fn bytes(out: &mut Vec<u8>, field: u32, v: &[u8]) {
    key(out, field, 2);
    varint(out, v.len() as u64);
    out.extend_from_slice(v);
}

fn string(out: &mut Vec<u8>, field: u32, v: &str) {
    bytes(out, field, v.as_bytes());
}

fn message(out: &mut Vec<u8>, field: u32, v: &[u8]) {
    bytes(out, field, v);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varint_matches_protobuf_examples() {
        let mut out = Vec::new();
        varint(&mut out, 300);
        assert_eq!(out, vec![0xac, 0x02]);
        let mut neg = Vec::new();
        varint(&mut neg, (-1i64) as u64);
        assert_eq!(neg.len(), 10);
    }

    #[test]
    fn model_starts_with_ir_version_field() {
        let mut g = GraphBuilder::new("g");
        g.input("x", DType::Float32, &[1])
            .output("y", DType::Float32, &[1]);
        g.node("Identity", &["x"], &["y"], vec![]);
        let bytes = g.to_model_bytes(17);
        assert_eq!(&bytes[..2], &[0x08, 0x08]);
    }
}
