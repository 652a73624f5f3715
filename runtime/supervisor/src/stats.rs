//! `OUT/stats.json`: what the supervisor measured about each node (exit status, wall time,
//! peak RSS, CPU time) merged with the counters the node wrote itself to `OUT/nodes/<id>.json`.
//!
//! Counter convention for nodes: a JSON object whose top-level numeric fields
//! `messages_in`, `messages_out`, `bytes_in`, `bytes_out`, `busy_s` and `shm_bytes` are
//! lifted into the node's entry and summed into the run totals; the whole object is kept
//! verbatim under `counters`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::status::ExitStatus;

/// What a finished run leaves behind (also carried by the errors that follow a start).
#[derive(Debug, Clone)]
pub struct RunReport {
    pub stats: RunStats,
    /// Where `stats` was written (`OUT/stats.json`).
    pub stats_path: PathBuf,
    /// Files named with the run's iceoryx2 prefix that were removed, before start and after
    /// stop together.
    pub removed_files: Vec<PathBuf>,
}

/// Why the run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Outcome {
    /// Every node exited 0.
    Success,
    /// A node exited non-zero or was killed; the others were stopped.
    NodeFailed { node: String },
    /// A node could not be started; the others were stopped.
    SpawnFailed { node: String },
    /// The supervisor got SIGINT or SIGTERM and stopped every node.
    Interrupted { signal: String },
    /// `RunOptions::timeout` elapsed.
    TimedOut,
    /// A node stayed stopped (SIGSTOP), or no node used CPU for the liveness window
    /// (`node` is then `None`); every node was stopped.
    Stalled {
        node: Option<String>,
        reason: String,
    },
}

/// One node's entry in `stats.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeStats {
    pub kind: String,
    pub program: PathBuf,
    /// `None` when the node never started.
    pub pid: Option<i32>,
    /// `None` when the node never started (or could not be waited for).
    pub exit: Option<ExitStatus>,
    /// Whether the supervisor had signalled it to stop before it ended.
    pub stopped_by_supervisor: bool,
    pub wall_s: f64,
    /// `ru_maxrss` of the process, in bytes.
    pub peak_rss_bytes: u64,
    pub user_cpu_s: f64,
    pub sys_cpu_s: f64,
    pub messages_in: Option<u64>,
    pub messages_out: Option<u64>,
    pub bytes_in: Option<u64>,
    pub bytes_out: Option<u64>,
    pub busy_s: Option<f64>,
    /// Time in the runtime's transport calls (waits excluded), when the node reported it.
    #[serde(default)]
    pub transport_s: Option<f64>,
    /// CPU time of those calls (the node's thread clock), when the node reported it.
    #[serde(default)]
    pub transport_cpu_s: Option<f64>,
    /// Shared memory this node owns (e.g. the frame store), counted once, by its owner.
    pub shm_bytes: Option<u64>,
    /// The node's own `OUT/nodes/<id>.json`, verbatim (`None` when it wrote none or it was
    /// not valid JSON).
    pub counters: Option<serde_json::Value>,
}

/// Sums over all nodes (of the counters the nodes reported).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    pub nodes: usize,
    pub messages_in: u64,
    pub messages_out: u64,
    pub bytes_in: u64,
    pub bytes_out: u64,
    pub busy_s: f64,
    #[serde(default)]
    pub transport_s: f64,
    #[serde(default)]
    pub transport_cpu_s: f64,
    pub shm_bytes: u64,
    pub cpu_s: f64,
    /// Sum of the nodes' peak RSS (an upper bound of the run's peak, as peaks need not
    /// coincide; shared memory mapped by several nodes is counted in each one's RSS).
    pub peak_rss_bytes_sum: u64,
    pub peak_rss_bytes_max: u64,
    /// Most shared memory the run's files held at once, sampled every 200 ms while it ran
    /// (touched pages: what the machine really gave the run).
    #[serde(default)]
    pub shm_peak_bytes: u64,
}

/// The whole `stats.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStats {
    pub run_id: String,
    pub graph: String,
    pub outcome: Outcome,
    pub wall_s: f64,
    pub totals: Totals,
    /// By node id.
    pub nodes: BTreeMap<String, NodeStats>,
}

impl RunStats {
    /// Reads a `stats.json` back.
    pub fn read(path: &Path) -> Result<RunStats, StatsReadError> {
        let text = std::fs::read_to_string(path).map_err(|source| StatsReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|source| StatsReadError::Json {
            path: path.to_path_buf(),
            source,
        })
    }

    pub(crate) fn compute_totals(&mut self) {
        let mut t = Totals {
            nodes: self.nodes.len(),
            ..Totals::default()
        };
        for n in self.nodes.values() {
            t.messages_in += n.messages_in.unwrap_or(0);
            t.messages_out += n.messages_out.unwrap_or(0);
            t.bytes_in += n.bytes_in.unwrap_or(0);
            t.bytes_out += n.bytes_out.unwrap_or(0);
            t.busy_s += n.busy_s.unwrap_or(0.0);
            t.transport_s += n.transport_s.unwrap_or(0.0);
            t.transport_cpu_s += n.transport_cpu_s.unwrap_or(0.0);
            t.shm_bytes += n.shm_bytes.unwrap_or(0);
            t.cpu_s += n.user_cpu_s + n.sys_cpu_s;
            t.peak_rss_bytes_sum += n.peak_rss_bytes;
            t.peak_rss_bytes_max = t.peak_rss_bytes_max.max(n.peak_rss_bytes);
        }
        self.totals = t;
    }
}

#[derive(Debug, thiserror::Error)]
pub enum StatsReadError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a valid stats.json: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
}

/// The counters a node reported, parsed; missing or malformed files give `None`.
pub(crate) fn read_counters(path: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(path).ok()?;
    match serde_json::from_str(&text) {
        Ok(value) => Some(value),
        Err(err) => {
            tracing::warn!(path = %path.display(), %err, "node counters are not valid JSON");
            None
        }
    }
}

/// Lifts the conventional counter fields into `stats`.
pub(crate) fn apply_counters(stats: &mut NodeStats, counters: Option<serde_json::Value>) {
    if let Some(obj) = counters.as_ref().and_then(|c| c.as_object()) {
        let int = |key: &str| obj.get(key).and_then(serde_json::Value::as_u64);
        stats.messages_in = int("messages_in");
        stats.messages_out = int("messages_out");
        stats.bytes_in = int("bytes_in");
        stats.bytes_out = int("bytes_out");
        // sm-runtime reports shared memory per port (the frame store's owner carries it)
        // and busy time in milliseconds; a flat `shm_bytes` / `busy_s` wins when present.
        let port_shm: Option<u64> = obj.get("ports").and_then(|p| p.as_array()).map(|ports| {
            ports
                .iter()
                .filter_map(|p| p.get("shm_bytes").and_then(serde_json::Value::as_u64))
                .sum()
        });
        stats.shm_bytes = int("shm_bytes").or(port_shm.filter(|b| *b > 0));
        let f = |key: &str| obj.get(key).and_then(serde_json::Value::as_f64);
        stats.busy_s = f("busy_s").or_else(|| f("busy_ms").map(|ms| ms / 1e3));
        stats.transport_s = f("transport_s").or_else(|| f("transport_ms").map(|ms| ms / 1e3));
        stats.transport_cpu_s =
            f("transport_cpu_s").or_else(|| f("transport_cpu_ms").map(|ms| ms / 1e3));
    }
    stats.counters = counters;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(rss: u64) -> NodeStats {
        NodeStats {
            kind: "k".into(),
            program: "p".into(),
            pid: Some(1),
            exit: Some(ExitStatus::Exited { code: 0 }),
            stopped_by_supervisor: false,
            wall_s: 1.0,
            peak_rss_bytes: rss,
            user_cpu_s: 0.5,
            sys_cpu_s: 0.25,
            messages_in: None,
            messages_out: None,
            bytes_in: None,
            bytes_out: None,
            busy_s: None,
            transport_s: None,
            transport_cpu_s: None,
            shm_bytes: None,
            counters: None,
        }
    }

    #[test]
    fn counters_are_lifted_and_summed() {
        let mut a = node(100);
        apply_counters(
            &mut a,
            Some(
                serde_json::json!({"messages_out": 200, "bytes_out": 1000, "busy_s": 0.5,
                "ports": {"frames": 200}}),
            ),
        );
        let mut b = node(300);
        apply_counters(
            &mut b,
            Some(serde_json::json!({"messages_in": 199, "busy_s": 0.25})),
        );
        let c = node(50);
        let mut stats = RunStats {
            run_id: "r".into(),
            graph: "g".into(),
            outcome: Outcome::Success,
            wall_s: 2.0,
            totals: Totals::default(),
            nodes: [("a", a), ("b", b), ("c", c)]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        };
        stats.compute_totals();
        assert_eq!(stats.totals.nodes, 3);
        assert_eq!(stats.totals.messages_out, 200);
        assert_eq!(stats.totals.messages_in, 199);
        assert_eq!(stats.totals.bytes_out, 1000);
        assert!((stats.totals.busy_s - 0.75).abs() < 1e-12);
        assert!((stats.totals.cpu_s - 2.25).abs() < 1e-12);
        assert_eq!(stats.totals.peak_rss_bytes_sum, 450);
        assert_eq!(stats.totals.peak_rss_bytes_max, 300);
        assert_eq!(
            stats.nodes["a"].counters.as_ref().unwrap()["ports"]["frames"],
            200
        );
        let text = serde_json::to_string(&stats).unwrap();
        let back: RunStats = serde_json::from_str(&text).unwrap();
        assert_eq!(back, stats);
    }
}
