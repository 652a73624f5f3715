//! The process-wide ONNX Runtime environment. `ort` allows one environment per process and
//! loads the shared library once, so both live in a `OnceLock` here and every model of the
//! process shares them.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;

use crate::error::RuntimeError;
use crate::locate;

/// The library file that `tools/fetch-onnxruntime.sh` unpacks from the PyPI wheel.
pub const LIBRARY_FILE: &str = "libonnxruntime.so.1.32.0";
/// Where that script puts it, relative to the repository root.
pub const LIBRARY_DIR: &str = ".cache/onnxruntime";
/// Environment variable that overrides the search.
pub const LIBRARY_ENV: &str = "ORT_DYLIB_PATH";

static ENVIRONMENT: OnceLock<Result<Environment, RuntimeError>> = OnceLock::new();

/// Where the ONNX Runtime library is: `ORT_DYLIB_PATH` when set (it must exist), else
/// `.cache/onnxruntime/libonnxruntime.so.1.32.0` in the nearest ancestor of the executable
/// or of this crate's source folder.
pub fn find_library() -> Result<PathBuf, RuntimeError> {
    if let Some(value) = std::env::var_os(LIBRARY_ENV).filter(|v| !v.is_empty()) {
        let path = PathBuf::from(value);
        return if path.is_file() {
            Ok(path)
        } else {
            Err(RuntimeError::LibraryNotFound {
                searched: format!("{LIBRARY_ENV}={}", path.display()),
            })
        };
    }
    let (found, tried) = locate::find_upwards(&Path::new(LIBRARY_DIR).join(LIBRARY_FILE));
    found.ok_or_else(|| RuntimeError::LibraryNotFound {
        searched: locate::describe(&tried),
    })
}

/// The shared environment, created on first use. The first failure is remembered: a process
/// without a usable library keeps reporting the same clear error instead of retrying.
pub fn environment() -> Result<&'static Environment, RuntimeError> {
    ENVIRONMENT
        .get_or_init(create_environment)
        .as_ref()
        .map_err(Clone::clone)
}

fn create_environment() -> Result<Environment, RuntimeError> {
    let path = find_library()?;
    let builder = ort::init_from(&path).map_err(|e| RuntimeError::LibraryLoad {
        path: path.clone(),
        message: e.to_string(),
    })?;
    builder
        .with_name("spatialmind")
        .with_telemetry(false)
        .build()
        .map_err(|e| RuntimeError::Environment(e.to_string()))
}
