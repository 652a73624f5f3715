//! The iceoryx2 node of a process, its configuration, and clean-up of leftovers.
//!
//! Every process of a run builds the same [`Config`] from the run's resource prefix, so the
//! processes see each other and nothing else, no config file is searched for (no warning),
//! and a crashed run's files can be found by prefix and removed.

use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use crate::error::TransportError;

/// Directories where iceoryx2 keeps a run's resources.
pub const SHM_DIR: &str = "/dev/shm";
pub const IOX_ROOT: &str = "/tmp/iceoryx2";

/// How long a port waits for its peer (service creation, consumers connecting) before it
/// reports a timeout. Overridable with `SM_CONNECT_TIMEOUT_S`.
pub fn connect_timeout() -> Duration {
    std::env::var("SM_CONNECT_TIMEOUT_S")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| *v > 0.0)
        .map(Duration::from_secs_f64)
        .unwrap_or(Duration::from_secs(60))
}

/// The pause between two polls of a wait that began `waited` ago: `first` for the first
/// second, then 40 ms, so that a node waiting long (on a peer that is slow, stopped or
/// deadlocked) uses next to no CPU and looks idle to the supervisor's stall check.
pub fn poll_pause(waited: Duration, first: Duration) -> Duration {
    if waited < Duration::from_secs(1) {
        first
    } else {
        Duration::from_millis(40)
    }
}

/// Sets iceoryx2's own log level: `IOX2_LOG_LEVEL` when set, otherwise errors only.
pub fn init_iceoryx_logging() {
    set_log_level_from_env_or(LogLevel::Error);
}

/// The iceoryx2 configuration of a run with resource prefix `prefix`.
pub fn config_for_prefix(prefix: &str) -> Result<Config, TransportError> {
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| TransportError::InvalidName {
            name: prefix.to_string(),
            detail: format!("{e:?}"),
        })?;
    Ok(config)
}

/// A process's connection to iceoryx2: one node, shared by all its ports.
pub struct Transport {
    node: Node<ipc::Service>,
    prefix: String,
}

impl std::fmt::Debug for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Transport")
            .field("prefix", &self.prefix)
            .finish()
    }
}

impl Transport {
    /// Creates the node `name` under resource prefix `prefix`. Signal handling stays with the
    /// runtime ([`crate::signal`]), not iceoryx2.
    pub fn new(prefix: &str, name: &str) -> Result<Self, TransportError> {
        init_iceoryx_logging();
        let config = config_for_prefix(prefix)?;
        let node_name = NodeName::new(name).map_err(|e| TransportError::InvalidName {
            name: name.to_string(),
            detail: format!("{e:?}"),
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| TransportError::iox("node creation", name, e))?;
        Ok(Transport {
            node,
            prefix: prefix.to_string(),
        })
    }

    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }
}

/// Converts a string into an iceoryx2 service name.
pub(crate) fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::InvalidName {
        name: name.to_string(),
        detail: format!("{e:?}"),
    })
}

/// What [`remove_stale_nodes`] found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StaleCleanup {
    pub alive: usize,
    pub dead_removed: usize,
    pub dead_failed: usize,
}

/// Removes the resources of dead iceoryx2 nodes (crashed or killed processes) under `prefix`
/// and unregisters them from their services. Live nodes are left alone.
pub fn remove_stale_nodes(prefix: &str) -> Result<StaleCleanup, TransportError> {
    init_iceoryx_logging();
    let config = config_for_prefix(prefix)?;
    let mut report = StaleCleanup::default();
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => dead.push(view),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::iox("node list", prefix, e))?;
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(_) => report.dead_removed += 1,
            Err(_) => report.dead_failed += 1,
        }
    }
    Ok(report)
}

/// Files that belong to runs with resource prefix `prefix`: shared memory segments in
/// `/dev/shm` and iceoryx2's bookkeeping under `/tmp/iceoryx2`.
pub fn list_prefix_files(prefix: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for root in [SHM_DIR, IOX_ROOT] {
        collect_prefixed(Path::new(root), prefix, &mut found, 0);
    }
    found.sort();
    found
}

fn collect_prefixed(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>, depth: usize) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let matches = name.to_string_lossy().starts_with(prefix);
        let is_dir = entry.file_type().map(|t| t.is_dir()).unwrap_or(false);
        if matches {
            found.push(path);
        } else if is_dir && depth < 4 {
            collect_prefixed(&path, prefix, found, depth + 1);
        }
    }
}

/// Removes every file [`list_prefix_files`] finds (call only when no process of that run is
/// alive). Returns the removed paths.
pub fn remove_prefix_files(prefix: &str) -> Result<Vec<PathBuf>, TransportError> {
    let files = list_prefix_files(prefix);
    for path in &files {
        let result = if path.is_dir() {
            std::fs::remove_dir_all(path)
        } else {
            std::fs::remove_file(path)
        };
        match result {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(TransportError::Io {
                    path: path.display().to_string(),
                    source: e,
                })
            }
        }
    }
    Ok(files)
}

/// Shared memory held by segments of `prefix` in `/dev/shm`: `(apparent_bytes,
/// resident_bytes)`. The segments are sparse tmpfs files, so the resident figure (allocated
/// blocks) is what the run really costs.
pub fn shm_usage(prefix: &str) -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    let mut apparent = 0;
    let mut resident = 0;
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return (0, 0);
    };
    for entry in entries.flatten() {
        if !entry.file_name().to_string_lossy().starts_with(prefix) {
            continue;
        }
        if let Ok(meta) = entry.metadata() {
            apparent += meta.len();
            resident += meta.blocks() * 512;
        }
    }
    (apparent, resident)
}
