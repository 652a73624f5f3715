//! Removal of a run's leftover iceoryx2 files.
//!
//! iceoryx2 names every file it creates `<prefix>…` (its `global.prefix` setting). Each run
//! uses its own prefix (`NodeConfig::iceoryx_prefix`), so once all of a run's nodes are dead,
//! every file or folder whose name starts with that prefix in `/dev/shm` (shared memory
//! segments) and under `/tmp/iceoryx2` (service and node descriptors) is garbage of this run
//! and nothing else's.

use std::fs;
use std::path::{Path, PathBuf};

/// Folders searched by default: where iceoryx2 0.10 keeps shared memory and descriptors.
pub fn default_shm_dirs() -> Vec<PathBuf> {
    vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")]
}

/// How deep below each folder names are matched (iceoryx2 nests at most a few levels).
const MAX_DEPTH: usize = 4;

/// Removes every file and folder whose name starts with `prefix` in `dirs` (recursively,
/// without following symbolic links). Returns what was removed. Missing folders are fine.
/// An empty prefix matches nothing: it would name every file of every run.
pub fn remove_prefixed_files(dirs: &[PathBuf], prefix: &str) -> Vec<PathBuf> {
    let mut removed = Vec::new();
    if prefix.is_empty() {
        return removed;
    }
    for dir in dirs {
        remove_in(dir, prefix, 0, &mut removed);
    }
    removed
}

fn remove_in(dir: &Path, prefix: &str, depth: usize, removed: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let Ok(meta) = fs::symlink_metadata(&path) else {
            continue;
        };
        let matches = entry.file_name().to_string_lossy().starts_with(prefix);
        if matches {
            let result = if meta.is_dir() {
                fs::remove_dir_all(&path)
            } else {
                fs::remove_file(&path)
            };
            match result {
                Ok(()) => removed.push(path),
                Err(err) => {
                    tracing::warn!(path = %path.display(), %err, "cannot remove stale iceoryx2 file")
                }
            }
        } else if meta.is_dir() && depth < MAX_DEPTH {
            remove_in(&path, prefix, depth + 1, removed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removes_only_names_with_the_prefix() {
        let shm = tempfile::tempdir().unwrap();
        let root = tempfile::tempdir().unwrap();
        let services = root.path().join("services");
        fs::create_dir_all(&services).unwrap();
        fs::write(shm.path().join("smrun_abc_1.data"), b"x").unwrap();
        fs::write(shm.path().join("iox2_other"), b"x").unwrap();
        fs::write(services.join("smrun_abc_svc.service"), b"x").unwrap();
        fs::create_dir_all(root.path().join("nodes/smrun_abc_node7")).unwrap();
        fs::write(root.path().join("nodes/smrun_abc_node7/details"), b"x").unwrap();
        fs::write(services.join("smrun_abd_svc.service"), b"x").unwrap();
        let dirs = vec![shm.path().to_path_buf(), root.path().to_path_buf()];

        let mut removed = remove_prefixed_files(&dirs, "smrun_abc_");
        removed.sort();
        assert_eq!(removed.len(), 3, "{removed:?}");
        assert!(shm.path().join("iox2_other").exists());
        assert!(services.join("smrun_abd_svc.service").exists());
        assert!(!services.join("smrun_abc_svc.service").exists());
        assert!(!root.path().join("nodes/smrun_abc_node7").exists());
        assert!(remove_prefixed_files(&dirs, "").is_empty());
        assert!(shm.path().join("iox2_other").exists());
    }
}
