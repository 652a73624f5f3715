//! Finding repository-relative files (the ONNX Runtime library in `.cache/`, the `models/`
//! folder) without the user exporting anything: walk up from the running executable (stage
//! binaries live in `<repo>/target/<profile>/`) and from the crate's source folder (tests,
//! `cargo run`).

use std::path::{Path, PathBuf};

/// Directories to search, nearest first: the executable's ancestors, then this crate's
/// compile-time manifest directory's ancestors. Duplicates are removed.
pub fn search_roots() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = Vec::new();
    let mut push_ancestors = |start: &Path| {
        for dir in start.ancestors() {
            if !roots.iter().any(|r| r == dir) {
                roots.push(dir.to_path_buf());
            }
        }
    };
    if let Ok(exe) = std::env::current_exe() {
        if let Some(dir) = exe.parent() {
            push_ancestors(dir);
        }
    }
    push_ancestors(Path::new(env!("CARGO_MANIFEST_DIR")));
    roots
}

/// The first `root.join(relative)` that exists, plus the list of places tried (for errors).
pub fn find_upwards(relative: &Path) -> (Option<PathBuf>, Vec<PathBuf>) {
    let mut tried = Vec::new();
    for root in search_roots() {
        let candidate = root.join(relative);
        if candidate.is_file() {
            return (Some(candidate), tried);
        }
        tried.push(candidate);
    }
    (None, tried)
}

/// Short human-readable list of searched paths for error messages.
pub fn describe(tried: &[PathBuf]) -> String {
    const SHOWN: usize = 4;
    let mut parts: Vec<String> = tried
        .iter()
        .take(SHOWN)
        .map(|p| p.display().to_string())
        .collect();
    if tried.len() > SHOWN {
        parts.push(format!("... {} more parent folders", tried.len() - SHOWN));
    }
    parts.join(", ")
}
