//! sm-onnx
