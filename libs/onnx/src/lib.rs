//! sm-onnx: the ONNX Runtime layer every SpatialMind model stage shares.
//!
//! - finds the ONNX Runtime shared library without the user exporting anything
//!   (`ORT_DYLIB_PATH`, else `.cache/onnxruntime/` from `tools/fetch-onnxruntime.sh`);
//! - reads `models/manifest.toml` (file, sha256, source, licence, tensors, preprocessing);
//! - loads a [`Model`] once: sha256 verified, session created, tensors checked against the
//!   manifest, then reused for every batch;
//! - turns RGB8 frames into batched float inputs as the manifest describes.

mod checksum;
mod error;
mod locate;
mod manifest;
mod model;
mod preprocess;
mod runtime;

pub use checksum::{sha256_bytes, sha256_file};
pub use error::{OnnxError, Result, RuntimeError};
pub use locate::search_roots;
pub use manifest::{
    discover_manifest_path, ChannelOrder, DType, Layout, Manifest, ModelEntry, Preprocessing,
    TensorSpec, MANIFEST_FILE, MODELS_DIR_ENV,
};
pub use model::{
    batches, shared, Input, InputData, LoadOptions, Model, Outputs, Tensor, TensorData,
};
pub use preprocess::{resize_plane, sample_axis, ImageRef};
pub use runtime::{environment, find_library, LIBRARY_DIR, LIBRARY_ENV, LIBRARY_FILE};

/// Writing small ONNX models (tests, tools).
pub mod writer;
