//! Resolving a graph into the processes one `smrun` starts: every node of a one-host graph,
//! or the nodes placed on one host plus the bridge that carries that host's edges to the
//! others.
//!
//! A bridge is an ordinary node of this host's run, of kind [`BRIDGE_KIND`]: each local
//! output read on another host is one of its inputs (it forwards the stream over the
//! network, or asks the local server on behalf of the remote clients), and each remote
//! output read here is one of its outputs (it republishes that stream under the producer's
//! service name, or serves the local clients by asking the remote server, so the local
//! consumers read it as if the producer ran here). Every port of the bridge is named
//! `NODE/PORT` after the producer.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::descriptor::PortKind;
use crate::graph::Graph;
use crate::node_config::{InputWire, NodeConfig, OutputWire};
use crate::registry::Registry;

/// Stage kind of the bridge between hosts.
pub const BRIDGE_KIND: &str = "bridge.zenoh";

/// Parameters of a bridge node (its `NodeConfig.params`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeParams {
    /// The host this bridge runs on.
    pub host: String,
    /// The other hosts of the graph that run nodes: the bridge waits for each to join and
    /// watches it until it has finished.
    pub peers: Vec<String>,
    /// This host's Zenoh endpoints (`[hosts.NAME]`).
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Zenoh key prefix of this graph's streams and hosts: `sm/<graph>`.
    pub key_prefix: String,
    /// Per bridge input `NODE/PORT` (a local output): the hosts that read or call it.
    pub readers: BTreeMap<String, Vec<String>>,
    /// Per bridge output `NODE/PORT` (a remote output): the host that produces or serves it.
    pub writers: BTreeMap<String, String>,
}

/// Resolves a validated graph into one [`NodeConfig`] per node, in graph order (every
/// node, wherever the graph places it).
pub fn node_configs(
    graph: &Graph,
    registry: &Registry,
    run_id: &str,
    out_dir: &Path,
    iceoryx_prefix: &str,
) -> Vec<NodeConfig> {
    let run = RunIds {
        run_id,
        out_dir,
        iceoryx_prefix,
    };
    let consumers = consumer_counts(graph, |_| true);
    graph
        .nodes
        .iter()
        .filter_map(|n| node_config(graph, registry, n, &consumers, &run))
        .collect()
}

/// The hosts that run at least one node of `graph`.
pub fn hosts_with_nodes(graph: &Graph) -> BTreeSet<&str> {
    graph.nodes.iter().map(|n| n.host.as_str()).collect()
}

/// The configurations one host's `smrun` starts: the nodes placed on `host`, in graph
/// order, then the bridge when the graph runs nodes on other hosts too. An output read on
/// another host counts the bridge as one more consumer.
pub fn host_configs(
    graph: &Graph,
    registry: &Registry,
    host: &str,
    run_id: &str,
    out_dir: &Path,
    iceoryx_prefix: &str,
) -> Vec<NodeConfig> {
    let run = RunIds {
        run_id,
        out_dir,
        iceoryx_prefix,
    };
    let host_of: BTreeMap<&str, &str> = graph
        .nodes
        .iter()
        .map(|n| (n.id.as_str(), n.host.as_str()))
        .collect();
    let mut consumers = consumer_counts(graph, |consumer| host_of.get(consumer) == Some(&host));
    let bridge = bridge_config(graph, registry, host, &host_of, &run);
    if let Some(b) = &bridge {
        for wire in b.inputs.values() {
            *consumers
                .entry((wire.from_node.clone(), wire.from_port.clone()))
                .or_default() += 1;
        }
    }
    let mut out: Vec<NodeConfig> = graph
        .nodes
        .iter()
        .filter(|n| n.host == host)
        .filter_map(|n| node_config(graph, registry, n, &consumers, &run))
        .collect();
    out.extend(bridge);
    out
}

/// The run-wide names every node configuration carries.
struct RunIds<'a> {
    run_id: &'a str,
    out_dir: &'a Path,
    iceoryx_prefix: &'a str,
}

type Counts = BTreeMap<(String, String), u32>;

/// Per (producer, output port): how many wired inputs of the counted consumers read it.
fn consumer_counts(graph: &Graph, counted: impl Fn(&str) -> bool) -> Counts {
    let mut consumers = Counts::new();
    for n in graph.nodes.iter().filter(|n| counted(&n.id)) {
        for (src, port) in n.inputs.values() {
            *consumers.entry((src.clone(), port.clone())).or_default() += 1;
        }
    }
    consumers
}

fn node_config(
    graph: &Graph,
    registry: &Registry,
    n: &crate::graph::Node,
    consumers: &Counts,
    run: &RunIds<'_>,
) -> Option<NodeConfig> {
    let desc = registry.get(&n.kind)?;
    let inputs = n
        .inputs
        .iter()
        .filter_map(|(port, (src, src_port))| {
            let decl = desc.inputs.iter().find(|p| p.name == port)?;
            Some((
                port.clone(),
                InputWire {
                    service: NodeConfig::service_name(run.run_id, src, src_port),
                    ty: decl.ty.to_string(),
                    service_port: decl.kind == PortKind::Service,
                    from_node: src.clone(),
                    from_port: src_port.clone(),
                },
            ))
        })
        .collect();
    let outputs = desc
        .outputs
        .iter()
        .map(|p| {
            let count = consumers
                .get(&(n.id.clone(), p.name.to_string()))
                .copied()
                .unwrap_or(0);
            (
                p.name.to_string(),
                OutputWire {
                    service: NodeConfig::service_name(run.run_id, &n.id, p.name),
                    ty: p.ty.to_string(),
                    service_port: p.kind == PortKind::Service,
                    consumers: count,
                    tap: false,
                    answers: None,
                },
            )
        })
        .collect();
    Some(NodeConfig {
        run_id: run.run_id.to_string(),
        graph: graph.name.clone(),
        id: n.id.clone(),
        kind: n.kind.clone(),
        params: n.params.clone(),
        inputs,
        outputs,
        out_dir: run.out_dir.to_path_buf(),
        iceoryx_prefix: run.iceoryx_prefix.to_string(),
    })
}

/// An id for the bridge that no node of the graph has.
fn bridge_id(graph: &Graph) -> String {
    let taken = |id: &str| graph.nodes.iter().any(|n| n.id == id);
    let mut id = "bridge".to_string();
    let mut k = 1;
    while taken(&id) {
        id = format!("bridge-{k}");
        k += 1;
    }
    id
}

/// The bridge of `host`, or `None` when every node runs on it.
fn bridge_config(
    graph: &Graph,
    registry: &Registry,
    host: &str,
    host_of: &BTreeMap<&str, &str>,
    run: &RunIds<'_>,
) -> Option<NodeConfig> {
    let hosts = hosts_with_nodes(graph);
    if hosts.len() < 2 || !hosts.contains(host) {
        return None;
    }
    let mut inputs = BTreeMap::new();
    let mut outputs = BTreeMap::new();
    let mut readers: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut writers = BTreeMap::new();
    let mut local_readers: Counts = Counts::new();
    for consumer in &graph.nodes {
        for (src, src_port) in consumer.inputs.values() {
            let Some(&src_host) = host_of.get(src.as_str()) else {
                continue;
            };
            let name = format!("{src}/{src_port}");
            let (ty, service_port) = output_type(graph, registry, src, src_port);
            if src_host == host && consumer.host != host {
                let hosts = readers.entry(name.clone()).or_default();
                if !hosts.contains(&consumer.host) {
                    hosts.push(consumer.host.clone());
                }
                inputs.insert(
                    name,
                    InputWire {
                        service: NodeConfig::service_name(run.run_id, src, src_port),
                        ty,
                        service_port,
                        from_node: src.clone(),
                        from_port: src_port.clone(),
                    },
                );
            } else if src_host != host && consumer.host == host {
                writers.insert(name.clone(), src_host.to_string());
                *local_readers
                    .entry((src.clone(), src_port.clone()))
                    .or_default() += 1;
                outputs.insert(
                    name,
                    OutputWire {
                        service: NodeConfig::service_name(run.run_id, src, src_port),
                        ty,
                        service_port,
                        consumers: 0,
                        tap: false,
                        answers: None,
                    },
                );
            }
        }
    }
    for ((src, port), count) in local_readers {
        if let Some(out) = outputs.get_mut(&format!("{src}/{port}")) {
            out.consumers = count;
        }
    }
    let endpoints = graph.hosts.get(host).cloned().unwrap_or_default();
    let params = BridgeParams {
        host: host.to_string(),
        peers: hosts
            .iter()
            .filter(|h| **h != host)
            .map(|h| h.to_string())
            .collect(),
        listen: endpoints.listen,
        connect: endpoints.connect,
        key_prefix: format!("sm/{}", graph.name),
        readers,
        writers,
    };
    Some(NodeConfig {
        run_id: run.run_id.to_string(),
        graph: graph.name.clone(),
        id: bridge_id(graph),
        kind: BRIDGE_KIND.to_string(),
        params: serde_json::to_value(&params).unwrap_or_default(),
        inputs,
        outputs,
        out_dir: run.out_dir.to_path_buf(),
        iceoryx_prefix: run.iceoryx_prefix.to_string(),
    })
}

/// The message type of output `node/port`, and whether it is a request/response service.
fn output_type(graph: &Graph, registry: &Registry, node: &str, port: &str) -> (String, bool) {
    graph
        .nodes
        .iter()
        .find(|n| n.id == node)
        .and_then(|n| registry.get(&n.kind))
        .and_then(|d| d.outputs.iter().find(|p| p.name == port))
        .map(|p| (p.ty.to_string(), p.kind == PortKind::Service))
        .unwrap_or_default()
}
