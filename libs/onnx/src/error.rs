//! Typed errors of the ONNX layer. Every message names the file involved and, where the
//! user can fix it, says how.

use std::path::PathBuf;

/// Failure to find or start ONNX Runtime. `Clone` because the process-wide environment
/// remembers its first failure and reports it to every later caller.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RuntimeError {
    #[error(
        "ONNX Runtime shared library not found (searched: {searched}); run \
         tools/fetch-onnxruntime.sh from the repository root, or set ORT_DYLIB_PATH to a \
         libonnxruntime.so.1.32.0"
    )]
    LibraryNotFound { searched: String },
    #[error(
        "failed to load ONNX Runtime from {path}: {message} (re-run tools/fetch-onnxruntime.sh \
         or point ORT_DYLIB_PATH at a working libonnxruntime.so.1.32.0)"
    )]
    LibraryLoad { path: PathBuf, message: String },
    #[error("failed to create the ONNX Runtime environment: {0}")]
    Environment(String),
}

/// Any failure of the ONNX layer.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(
        "model manifest not found (searched: {searched}); set SM_MODELS_DIR to the folder \
         holding manifest.toml"
    )]
    ManifestNotFound { searched: String },
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid model manifest {path}: {message}")]
    ManifestParse { path: PathBuf, message: String },
    #[error("model `{name}` is not listed in {manifest}")]
    UnknownModel { name: String, manifest: PathBuf },
    #[error("model file {path} is missing (listed in the manifest; restore it from models/)")]
    ModelMissing { path: PathBuf },
    #[error(
        "model file {path} has sha256 {actual}, the manifest expects {expected} (corrupt or \
         replaced file)"
    )]
    ChecksumMismatch {
        path: PathBuf,
        expected: String,
        actual: String,
    },
    #[error("ONNX Runtime rejected the model file {path}: {message}")]
    Session { path: PathBuf, message: String },
    #[error("model `{model}` does not have the signature its manifest entry declares: {message}")]
    Signature { model: String, message: String },
    #[error(
        "model `{model}` is unusable for this stage: its manifest entry has no [preprocessing]"
    )]
    NoPreprocessing { model: String },
    #[error("bad input for model `{model}`: {message}")]
    Input { model: String, message: String },
    #[error("running model `{model}` failed: {message}")]
    Run { model: String, message: String },
    #[error("model `{model}` produced no output `{name}`")]
    MissingOutput { model: String, name: String },
    #[error("output `{name}` of model `{model}`: {message}")]
    Output {
        model: String,
        name: String,
        message: String,
    },
}

pub type Result<T, E = OnnxError> = std::result::Result<T, E>;
