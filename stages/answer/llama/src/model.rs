//! The process-wide llama.cpp backend and loading model files with errors that name them.

use std::io::Read;
use std::path::Path;
use std::sync::OnceLock;

use llama_cpp_2::llama_backend::LlamaBackend;
use llama_cpp_2::model::params::LlamaModelParams;
use llama_cpp_2::model::LlamaModel;
use llama_cpp_2::{send_logs_to_tracing, LogOptions};

use crate::LlamaError;

/// Environment variable that lets llama.cpp's own log lines through to `tracing`.
pub const LOG_ENV: &str = "SM_LLAMA_LOG";

/// llama.cpp may be initialised once per process; every answerer shares this.
static BACKEND: OnceLock<Result<LlamaBackend, String>> = OnceLock::new();

/// The llama.cpp backend, initialised on first use. llama.cpp prints every model key to
/// stderr while loading; that is silenced unless `SM_LLAMA_LOG` is set (then it goes to
/// `tracing`), so a stage's log stays readable.
pub fn backend() -> Result<&'static LlamaBackend, LlamaError> {
    BACKEND
        .get_or_init(|| {
            let verbose = std::env::var_os(LOG_ENV).is_some_and(|v| !v.is_empty() && v != "0");
            send_logs_to_tracing(LogOptions::default().with_logs_enabled(verbose));
            LlamaBackend::init().map_err(|e| e.to_string())
        })
        .as_ref()
        .map_err(|e| LlamaError::Backend(e.clone()))
}

/// Checks that `path` is a readable GGUF file (its first four bytes are `GGUF`) before
/// llama.cpp sees it: llama.cpp only says "failed to load", without the reason.
pub fn check_gguf(path: &Path) -> Result<(), LlamaError> {
    let mut file = std::fs::File::open(path).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            LlamaError::ModelMissing {
                path: path.to_path_buf(),
            }
        } else {
            LlamaError::ModelUnreadable {
                path: path.to_path_buf(),
                source,
            }
        }
    })?;
    let unreadable = |source| LlamaError::ModelUnreadable {
        path: path.to_path_buf(),
        source,
    };
    if file.metadata().map_err(unreadable)?.is_dir() {
        return Err(LlamaError::ModelUnreadable {
            path: path.to_path_buf(),
            source: std::io::Error::other("is a directory"),
        });
    }
    let mut magic = Vec::with_capacity(4);
    file.by_ref()
        .take(4)
        .read_to_end(&mut magic)
        .map_err(unreadable)?;
    if magic != b"GGUF" {
        return Err(LlamaError::NotGguf {
            path: path.to_path_buf(),
            magic,
        });
    }
    Ok(())
}

/// Load a GGUF model for CPU inference (memory-mapped).
pub fn load_model(path: &Path) -> Result<LlamaModel, LlamaError> {
    check_gguf(path)?;
    let backend = backend()?;
    LlamaModel::load_from_file(backend, path, &LlamaModelParams::default()).map_err(|e| {
        LlamaError::ModelLoad {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gguf_check_names_the_file() {
        let dir = std::env::temp_dir().join(format!("sm-vlm-llama-gguf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("nope.gguf");
        let e = check_gguf(&missing).unwrap_err();
        assert!(matches!(e, LlamaError::ModelMissing { ref path } if path == &missing));
        assert!(e.to_string().contains("nope.gguf"), "{e}");

        let not_gguf = dir.join("model.onnx");
        std::fs::write(&not_gguf, b"\x08\x07onnx").unwrap();
        let e = check_gguf(&not_gguf).unwrap_err();
        assert!(matches!(e, LlamaError::NotGguf { .. }), "{e}");
        assert!(e.to_string().contains("model.onnx"), "{e}");

        let short = dir.join("short.gguf");
        std::fs::write(&short, b"GG").unwrap();
        assert!(matches!(
            check_gguf(&short),
            Err(LlamaError::NotGguf { .. })
        ));

        let e = check_gguf(&dir).unwrap_err();
        assert!(matches!(e, LlamaError::ModelUnreadable { .. }), "{e}");

        let ok = dir.join("ok.gguf");
        std::fs::write(&ok, b"GGUF\x03\x00\x00\x00").unwrap();
        check_gguf(&ok).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
