//! Removal of a run's leftover iceoryx2 files.
//!
//! iceoryx2 names every file it creates `<prefix>…` (its `global.prefix` setting). Each run
//! uses its own prefix (`NodeConfig::iceoryx_prefix`), so once all of a run's nodes are dead,
//! every file or folder whose name starts with that prefix in `/dev/shm` (shared memory
//! segments) and under `/tmp/iceoryx2` (service and node descriptors) is garbage of this run
//! and nothing else's.
//!
//! A run's prefix also names the process that owns it (`sm<run id>p<pid>_`, see
//! [`run_prefix`]). A run whose `smrun` was killed with SIGKILL cannot clean up after
//! itself; its nodes die with it (parent-death signal), but its files stay. Any later start,
//! and `smrun clean`, finds them by their owner's PID being gone ([`stale_runs`]).

use std::collections::BTreeMap;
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

/// Bytes the files named `prefix…` in `dirs` occupy now (blocks allocated, so a sparse
/// shared-memory segment counts only its touched pages).
pub fn resident_bytes(dirs: &[PathBuf], prefix: &str) -> u64 {
    use std::os::unix::fs::MetadataExt;
    let mut total = 0;
    if prefix.is_empty() {
        return total;
    }
    let matches = |name: &str| name.starts_with(prefix);
    for dir in dirs {
        walk(dir, 0, &matches, &mut |_, meta| {
            if meta.is_file() {
                total += meta.blocks() * 512;
            }
        });
    }
    total
}

fn remove_in(dir: &Path, prefix: &str, depth: usize, removed: &mut Vec<PathBuf>) {
    let matches = |name: &str| name.starts_with(prefix);
    walk(dir, depth, &matches, &mut |path, meta| {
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
    });
}

/// Calls `found` for every entry below `dir` whose name `matches` (not descending into
/// it), descending at most [`MAX_DEPTH`] levels into the others; symbolic links are not
/// followed and unreadable entries are skipped.
fn walk(
    dir: &Path,
    depth: usize,
    matches: &dyn Fn(&str) -> bool,
    found: &mut dyn FnMut(PathBuf, fs::Metadata),
) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let Ok(meta) = fs::symlink_metadata(&path) else {
            continue;
        };
        if matches(&entry.file_name().to_string_lossy()) {
            found(path, meta);
        } else if meta.is_dir() && depth < MAX_DEPTH {
            walk(&path, depth + 1, matches, found);
        }
    }
}

/// The resource prefix of run `run_id` owned by process `owner_pid`.
pub fn run_prefix(run_id: &str, owner_pid: u32) -> String {
    format!("sm{run_id}p{owner_pid}_")
}

/// The prefix and owner PID a file name starts with, if it is a run's
/// ([`run_prefix`]: `sm`, a lowercase alphanumeric run id, `p`, the PID, `_`).
pub fn run_owner(name: &str) -> Option<(&str, u32)> {
    let rest = name.strip_prefix("sm")?;
    let end = rest.find('_')?;
    let (id, pid) = rest[..end].rsplit_once('p')?;
    let id_ok = !id.is_empty()
        && id
            .bytes()
            .all(|b| b.is_ascii_digit() || b.is_ascii_lowercase());
    if !id_ok || pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let pid = pid.parse().ok()?;
    Some((&name[..end + 3], pid))
}

/// Whether process `pid` exists (Linux: `/proc/<pid>`).
pub fn process_alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

/// Files and folders of one run whose owner is gone.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StaleRun {
    pub prefix: String,
    pub owner_pid: u32,
    pub paths: Vec<PathBuf>,
    /// Bytes of the plain files among `paths` (not counting what folders hold).
    pub bytes: u64,
}

/// Runs with files in `dirs` whose owner process `alive` says is gone, by prefix.
pub fn stale_runs(dirs: &[PathBuf], alive: impl Fn(u32) -> bool) -> Vec<StaleRun> {
    let mut runs: BTreeMap<String, StaleRun> = BTreeMap::new();
    for dir in dirs {
        collect_stale(dir, 0, &alive, &mut runs);
    }
    runs.into_values().collect()
}

fn collect_stale(
    dir: &Path,
    depth: usize,
    alive: &impl Fn(u32) -> bool,
    runs: &mut BTreeMap<String, StaleRun>,
) {
    let stale = |name: &str| run_owner(name).is_some_and(|(_, pid)| !alive(pid));
    walk(dir, depth, &stale, &mut |path, meta| {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let Some((prefix, pid)) = run_owner(&name) else {
            return;
        };
        let run = runs.entry(prefix.to_string()).or_insert_with(|| StaleRun {
            prefix: prefix.to_string(),
            owner_pid: pid,
            paths: Vec::new(),
            bytes: 0,
        });
        run.bytes += if meta.is_file() { meta.len() } else { 0 };
        run.paths.push(path);
    });
}

/// Removes the files of every run in `dirs` whose owner is gone; returns those runs.
pub fn remove_stale_runs(dirs: &[PathBuf], alive: impl Fn(u32) -> bool) -> Vec<StaleRun> {
    let runs = stale_runs(dirs, alive);
    for run in &runs {
        remove_prefixed_files(dirs, &run.prefix);
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_prefix_names_its_owner() {
        let p = run_prefix("1a2b3c4d", 4242);
        assert_eq!(p, "sm1a2b3c4dp4242_");
        assert_eq!(
            run_owner("sm1a2b3c4dp4242_svc.service"),
            Some((p.as_str(), 4242))
        );
        assert_eq!(run_owner("sm1a2b3c4d_svc"), None, "no owner in the name");
        assert_eq!(run_owner("smp42_x"), None, "no run id");
        assert_eq!(run_owner("sm1a2Bp42_x"), None);
        assert_eq!(run_owner("sm1a2bp_x"), None);
        assert_eq!(run_owner("iox2_other"), None);
    }

    #[test]
    fn only_runs_whose_owner_is_gone_are_stale_and_removed() {
        let shm = tempfile::tempdir().unwrap();
        let root = tempfile::tempdir().unwrap();
        let services = root.path().join("services");
        fs::create_dir_all(&services).unwrap();
        fs::write(shm.path().join("smdeadp11_a.data"), b"abcd").unwrap();
        fs::write(services.join("smdeadp11_svc.service"), b"xy").unwrap();
        fs::write(shm.path().join("smlivep22_a.data"), b"x").unwrap();
        fs::write(shm.path().join("sm0ldrun_a.data"), b"x").unwrap();
        fs::write(shm.path().join("iox2_other"), b"x").unwrap();
        let dirs = vec![shm.path().to_path_buf(), root.path().to_path_buf()];
        let alive = |pid: u32| pid == 22;

        let stale = stale_runs(&dirs, alive);
        assert_eq!(stale.len(), 1, "{stale:?}");
        assert_eq!(stale[0].prefix, "smdeadp11_");
        assert_eq!(stale[0].owner_pid, 11);
        assert_eq!(stale[0].paths.len(), 2);
        assert_eq!(stale[0].bytes, 6);

        assert_eq!(remove_stale_runs(&dirs, alive), stale);
        assert!(!shm.path().join("smdeadp11_a.data").exists());
        assert!(!services.join("smdeadp11_svc.service").exists());
        for kept in ["smlivep22_a.data", "sm0ldrun_a.data", "iox2_other"] {
            assert!(shm.path().join(kept).exists(), "{kept}");
        }
        assert!(stale_runs(&dirs, alive).is_empty());
    }

    #[test]
    fn this_process_is_alive() {
        assert!(process_alive(std::process::id()));
        assert!(!process_alive(u32::MAX));
    }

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
