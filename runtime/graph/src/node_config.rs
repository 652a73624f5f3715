//! The resolved configuration that `smrun` hands to each node's process.
//!
//! It is the whole contract between the launcher and a stage process: the process needs
//! nothing else (no graph file, no registry) to bind its ports and read its parameters.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Configuration of one node, serialised as JSON and passed to the stage binary as
/// `<binary> --node <path-to-this-json>`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeConfig {
    /// Unique per `smrun` invocation; part of every service name.
    pub run_id: String,
    /// Graph name (from the graph file).
    pub graph: String,
    /// Node id from the graph file.
    pub id: String,
    /// Stage kind, e.g. `sampler.iterative`.
    pub kind: String,
    /// Validated parameters with defaults filled in (a JSON object).
    pub params: serde_json::Value,
    /// Wired inputs by port name (unwired optional inputs are absent).
    pub inputs: BTreeMap<String, InputWire>,
    /// Outputs by port name (every declared output is present, wired or not).
    pub outputs: BTreeMap<String, OutputWire>,
    /// The run's output folder (`OUT`); stages write their artefacts here.
    pub out_dir: PathBuf,
    /// iceoryx2 resource prefix of this run, so that its shared-memory files can be found and
    /// removed after a crash.
    pub iceoryx_prefix: String,
}

/// Where an input reads from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputWire {
    /// iceoryx2 service name.
    pub service: String,
    /// Message type name.
    pub ty: String,
    /// `true` for a request/response (client) port.
    pub service_port: bool,
    /// Producing node and port, for messages and stats.
    pub from_node: String,
    pub from_port: String,
}

/// Where an output writes to.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputWire {
    /// iceoryx2 service name.
    pub service: String,
    /// Message type name.
    pub ty: String,
    /// `true` for a request/response (server) port.
    pub service_port: bool,
    /// Number of consumers wired to this output (subscribers or clients); a publisher waits
    /// for this many before its first send so that nothing is lost at start-up.
    pub consumers: u32,
    /// Servers only: publish every exchange on `<service>/tap` for the recorder.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub tap: bool,
    /// Servers only: recorded exchanges (a file of `sm_runtime::answers`) answered again
    /// without the stage; requests not among them reach the stage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub answers: Option<std::path::PathBuf>,
}

impl NodeConfig {
    /// Where the supervisor of a failed run writes why it stops the nodes (one line of
    /// text), before it signals them: a node told to stop can then say why, e.g. a bridge
    /// telling the other hosts that this host's graph failed. Absent while the run is fine.
    pub fn stop_note_path(&self) -> PathBuf {
        stop_note_path(&self.out_dir)
    }

    /// Service name of a node's port within a run: `sm/<run_id>/<node>/<port>`.
    pub fn service_name(run_id: &str, node: &str, port: &str) -> String {
        format!("sm/{run_id}/{node}/{port}")
    }
}

/// [`NodeConfig::stop_note_path`] of a run whose output folder is `out_dir`.
pub fn stop_note_path(out_dir: &std::path::Path) -> PathBuf {
    out_dir.join("nodes").join("stopping.txt")
}
