//! A process whose ONNX Runtime library cannot be found gets a clear error that says how to
//! fetch it, at every model load, and no panic. (Its own test binary: the environment
//! variable and the process-wide environment are per process.)

use sm_onnx::{Model, OnnxError, RuntimeError};

#[test]
fn missing_library_says_to_run_the_fetch_script() {
    // Only test in this binary, so no other thread reads the environment concurrently.
    std::env::set_var(
        sm_onnx::LIBRARY_ENV,
        "/nonexistent/libonnxruntime.so.1.32.0",
    );
    let err = sm_onnx::environment().expect_err("must fail");
    assert!(matches!(err, RuntimeError::LibraryNotFound { .. }), "{err}");
    assert!(
        err.to_string().contains("tools/fetch-onnxruntime.sh"),
        "{err}"
    );
    // Loading a real model reports the same, after the file checks passed.
    let err = Model::load("embed.mobilenetv2").expect_err("must fail");
    assert!(
        matches!(
            err,
            OnnxError::Runtime(RuntimeError::LibraryNotFound { .. })
        ),
        "{err}"
    );
}
