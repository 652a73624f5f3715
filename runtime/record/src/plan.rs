//! How recording and replaying change the set of processes a run starts: pure functions
//! from the graph's resolved node configurations to the ones launched.
//!
//! - Recording adds one hidden node, [`RECORDER_ID`], that subscribes to every stream
//!   output as one more consumer (so each output's consumer count grows by one and a
//!   frame-store frame reaches it once, however many stages read it).
//!   A server's exchanges (request and response) reach it on the server's tap
//!   (`sm_runtime::answers`).
//! - Replaying removes the replayed nodes and adds one hidden node, [`REPLAYER_ID`], that
//!   publishes their recorded outputs on the same services; the live producers that fed the
//!   replayed nodes lose those consumers. A replayed node that serves requests to a live
//!   node runs after all, and answers the requests its recording holds from the recording
//!   ([`ReplayPlan::answers`]), so that only new requests cost it work. Everything is
//!   checked against the recording before any process starts.
//!
//! The hidden ids start with `_`, which a graph's node id cannot.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sm_graph::{InputWire, NodeConfig, OutputWire};

use crate::error::{PlanError, RecordError};
use crate::format::{topic, ChannelStats, NodeInfo, RunInfo};
use crate::read::Recording;

/// Node id of the recorder.
pub const RECORDER_ID: &str = "_record";
/// Node id of the replayer.
pub const REPLAYER_ID: &str = "_replay";
/// Stage kind of the recorder.
pub const RECORDER_KIND: &str = "record.mcap";
/// Stage kind of the replayer.
pub const REPLAYER_KIND: &str = "record.replay";
/// The binary hosting both.
pub const BINARY: &str = "sm-record";

/// Parameters of [`RECORDER_KIND`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecorderParams {
    /// The MCAP file to write.
    pub path: PathBuf,
    /// `none` or `lz4`.
    pub compression: String,
    pub run: RunInfo,
}

/// Parameters of [`REPLAYER_KIND`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayerParams {
    /// The recording to read.
    pub recording: PathBuf,
    /// Topics to publish (the replayer's output ports are named by topic) and their
    /// recorded figures, which size the ports.
    pub outputs: BTreeMap<String, ChannelStats>,
}

/// The `node/port` topic of output `port` of `config`: the replayer names its outputs by
/// topic already (graph port names never hold a `/`).
pub fn output_topic(config: &NodeConfig, port: &str) -> String {
    if port.contains('/') {
        port.to_string()
    } else {
        topic(&config.id, port)
    }
}

/// What a recording says about its graph: every node's kind, parameters and wiring.
pub fn run_info(
    graph: &str,
    graph_path: &Path,
    graph_sha256: &str,
    configs: &[NodeConfig],
) -> RunInfo {
    let nodes = configs
        .iter()
        .filter(|c| !c.id.starts_with('_'))
        .map(|c| {
            (
                c.id.clone(),
                NodeInfo {
                    kind: c.kind.clone(),
                    params: c.params.clone(),
                    inputs: wiring(c),
                },
            )
        })
        .collect();
    RunInfo {
        graph: graph.to_string(),
        graph_path: graph_path.display().to_string(),
        graph_sha256: graph_sha256.to_string(),
        run_id: configs
            .first()
            .map(|c| c.run_id.clone())
            .unwrap_or_default(),
        nodes,
    }
}

fn wiring(c: &NodeConfig) -> BTreeMap<String, String> {
    c.inputs
        .iter()
        .map(|(port, w)| (port.clone(), topic(&w.from_node, &w.from_port)))
        .collect()
}

/// Adds the recorder to `configs`: one input per stream output of every node (the
/// replayer's included), each output counting it as one more consumer. Returns the
/// recorder's configuration; `params.run` should describe the graph's nodes.
pub fn add_recorder(
    configs: &mut [NodeConfig],
    params: &RecorderParams,
) -> Result<NodeConfig, RecordError> {
    let encoded = serde_json::to_value(params).map_err(RecordError::Encode)?;
    let mut inputs = BTreeMap::new();
    for c in configs.iter_mut() {
        let id = c.id.clone();
        for (port, wire) in c.outputs.iter_mut() {
            let service = if wire.service_port {
                wire.tap = true;
                sm_runtime::answers::tap_service(&wire.service)
            } else {
                wire.consumers += 1;
                wire.service.clone()
            };
            let topic = if port.contains('/') {
                port.clone()
            } else {
                topic(&id, port)
            };
            let (from_node, from_port) = topic
                .split_once('/')
                .map(|(n, p)| (n.to_string(), p.to_string()))
                .unwrap_or_default();
            inputs.insert(
                topic,
                InputWire {
                    service,
                    ty: wire.ty.clone(),
                    service_port: false,
                    from_node,
                    from_port,
                },
            );
        }
    }
    let template = configs.first();
    Ok(NodeConfig {
        run_id: template.map(|c| c.run_id.clone()).unwrap_or_default(),
        graph: template.map(|c| c.graph.clone()).unwrap_or_default(),
        id: RECORDER_ID.to_string(),
        kind: RECORDER_KIND.to_string(),
        params: encoded,
        inputs,
        outputs: BTreeMap::new(),
        out_dir: template.map(|c| c.out_dir.clone()).unwrap_or_default(),
        iceoryx_prefix: template
            .map(|c| c.iceoryx_prefix.clone())
            .unwrap_or_default(),
    })
}

/// What a replay launches.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayPlan {
    /// The live nodes, their consumer counts without the replayed nodes, then the replayer
    /// (absent when no live node reads a replayed output).
    pub configs: Vec<NodeConfig>,
    /// Things the user should know that do not stop the replay.
    pub warnings: Vec<String>,
    /// The recorded exchanges to write before the run starts: `(topic, file)`, the file
    /// named by the serving node's output wire (`OutputWire::answers`).
    pub answers: Vec<(String, PathBuf)>,
}

/// The service outputs of `c` that a node of `live` calls, with the first caller.
fn served_to_live(c: &NodeConfig, live: &[NodeConfig]) -> Vec<(String, String)> {
    c.outputs
        .iter()
        .filter(|(_, w)| w.service_port)
        .filter_map(|(port, _)| {
            live.iter()
                .find(|l| {
                    l.inputs
                        .values()
                        .any(|w| w.from_node == c.id && &w.from_port == port)
                })
                .map(|l| (port.clone(), l.id.clone()))
        })
        .collect()
}

/// Why the recording cannot answer `c`'s requests (`None`: it can).
fn stale_answers(c: &NodeConfig, recording: &Recording) -> Option<String> {
    let Some(recorded) = recording.run.nodes.get(&c.id) else {
        return Some(String::from("the recording has no such node"));
    };
    if recorded.kind != c.kind {
        return Some(format!("it was recorded as {}", recorded.kind));
    }
    if recorded.inputs != wiring(c) {
        return Some(String::from("its wiring changed"));
    }
    let changed = changed_params(&recorded.params, &c.params);
    (!changed.is_empty()).then(|| format!("its parameters changed ({})", changed.join(", ")))
}

/// Moves every node of `replay` that serves a live node into `live` (repeatedly: a moved
/// node may call another server), pointing its served outputs at the recorded exchanges
/// where the recording still answers for it.
fn run_servers_live(
    replay: &mut Vec<NodeConfig>,
    live: &mut Vec<NodeConfig>,
    recording: &Recording,
    warnings: &mut Vec<String>,
) -> Vec<(String, PathBuf)> {
    let file = recording.path.display().to_string();
    let mut answers = Vec::new();
    while let Some(at) = replay
        .iter()
        .position(|c| !served_to_live(c, live).is_empty())
    {
        let mut c = replay.remove(at);
        let stale = stale_answers(&c, recording);
        for (port, caller) in served_to_live(&c, live) {
            let t = topic(&c.id, &port);
            let head = format!(
                "node \"{}\" serves {t} to node \"{caller}\", which runs live, so it runs too",
                c.id
            );
            let channel = recording.channels.get(&t);
            match (&stale, channel) {
                (Some(why), _) => warnings.push(format!(
                    "{head}, and computes every request: {why} since {file}"
                )),
                (None, None) => warnings.push(format!(
                    "{head}, and computes every request: {file} holds no exchanges of {t}"
                )),
                (None, Some(ch)) => {
                    let path = c
                        .out_dir
                        .join("replay")
                        .join(format!("{}.{port}.answers", c.id));
                    warnings.push(format!(
                        "{head}: it answers the {} requests recorded in {file} from there and computes only new ones",
                        ch.stats.messages
                    ));
                    if let Some(w) = c.outputs.get_mut(&port) {
                        w.answers = Some(path.clone());
                    }
                    answers.push((t, path));
                }
            }
        }
        live.push(c);
    }
    answers
}

/// Replaces the nodes in `replayed` by the recording's messages. `graph_path` names the
/// graph in messages. Every problem is collected, each naming the recording and the
/// channel, before the first one stops the replay.
pub fn plan_replay(
    configs: Vec<NodeConfig>,
    graph_path: &Path,
    recording: &Recording,
    replayed: &BTreeSet<String>,
) -> Result<ReplayPlan, PlanError> {
    let file = recording.path.display().to_string();
    let graph = graph_path.display().to_string();
    let mut problems = Vec::new();
    let mut warnings = Vec::new();
    if !recording.complete {
        problems.push(format!(
            "{file}: the recorded run was stopped before its streams ended; a replay needs a complete recording (`smrun log {file}` lists what it holds)"
        ));
    }
    let order: BTreeMap<String, usize> = configs
        .iter()
        .enumerate()
        .map(|(i, c)| (c.id.clone(), i))
        .collect();
    let (mut replay, mut live): (Vec<NodeConfig>, Vec<NodeConfig>) =
        configs.into_iter().partition(|c| replayed.contains(&c.id));
    if live.is_empty() {
        problems.push(format!(
            "every node of graph {graph} is replayed from {file}: nothing would run"
        ));
    }
    let answers = run_servers_live(&mut replay, &mut live, recording, &mut warnings);
    live.sort_by_key(|c| order.get(&c.id).copied());
    // Who reads each output among the live nodes (streams and services alike).
    let mut readers: BTreeMap<(String, String), Vec<String>> = BTreeMap::new();
    for c in &live {
        for w in c.inputs.values() {
            readers
                .entry((w.from_node.clone(), w.from_port.clone()))
                .or_default()
                .push(c.id.clone());
        }
    }
    let mut outputs = BTreeMap::new();
    let mut sizes = BTreeMap::new();
    for c in &replay {
        let needed: Vec<(&String, &OutputWire, &Vec<String>)> = c
            .outputs
            .iter()
            .filter_map(|(port, w)| {
                readers
                    .get(&(c.id.clone(), port.clone()))
                    .map(|r| (port, w, r))
            })
            .collect();
        let named = needed
            .first()
            .map(|(p, _, _)| *p)
            .or_else(|| c.outputs.keys().next())
            .map(|p| topic(&c.id, p))
            .unwrap_or_else(|| c.id.clone());
        let Some(recorded) = recording.run.nodes.get(&c.id) else {
            problems.push(format!(
                "{file}: no channel \"{named}\": the recording is of graph \"{}\", which has no node \"{}\"",
                recording.run.graph, c.id
            ));
            continue;
        };
        if recorded.kind != c.kind {
            problems.push(format!(
                "{file}: channel \"{named}\" was recorded from node \"{}\" of kind {}, but graph {graph} runs {} there",
                c.id, recorded.kind, c.kind
            ));
            continue;
        }
        let now = wiring(c);
        if recorded.inputs != now {
            problems.push(format!(
                "{file}: channel \"{named}\" was recorded from node \"{}\" reading {}, but graph {graph} wires it to {}",
                c.id,
                describe_wiring(&recorded.inputs),
                describe_wiring(&now)
            ));
            continue;
        }
        let changed = changed_params(&recorded.params, &c.params);
        if !changed.is_empty() {
            warnings.push(format!(
                "node \"{}\" is replayed from {file}, so its parameters as recorded apply, not these: {}",
                c.id,
                changed.join(", ")
            ));
        }
        for (port, wire, readers) in needed {
            let t = topic(&c.id, port);
            let reader = readers.first().map(String::as_str).unwrap_or_default();
            if wire.service_port {
                // Unreachable: `run_servers_live` moved every such node to the live ones.
                continue;
            }
            let Some(channel) = recording.channels.get(&t) else {
                problems.push(format!(
                    "{file}: no channel \"{t}\" ({}), which node \"{reader}\" reads",
                    wire.ty
                ));
                continue;
            };
            if channel.ty != wire.ty {
                problems.push(format!(
                    "{file}: channel \"{t}\" carries {}, but graph {graph} declares {t} as {}",
                    channel.ty, wire.ty
                ));
                continue;
            }
            outputs.insert(
                t.clone(),
                OutputWire {
                    service: wire.service.clone(),
                    ty: wire.ty.clone(),
                    service_port: false,
                    consumers: u32::try_from(readers.len()).unwrap_or(u32::MAX),
                    tap: false,
                    answers: None,
                },
            );
            sizes.insert(t, channel.stats);
        }
    }
    if !problems.is_empty() {
        return Err(PlanError { problems });
    }
    for c in &mut live {
        let id = c.id.clone();
        for (port, wire) in c.outputs.iter_mut() {
            let n = readers.get(&(id.clone(), port.clone())).map_or(0, Vec::len);
            wire.consumers = u32::try_from(n).unwrap_or(u32::MAX);
        }
    }
    if !outputs.is_empty() {
        let template = &live[0];
        let params = ReplayerParams {
            recording: recording.path.clone(),
            outputs: sizes,
        };
        let params = serde_json::to_value(&params).map_err(|e| PlanError {
            problems: vec![format!("{file}: encoding the replayer's parameters: {e}")],
        })?;
        live.push(NodeConfig {
            run_id: template.run_id.clone(),
            graph: template.graph.clone(),
            id: REPLAYER_ID.to_string(),
            kind: REPLAYER_KIND.to_string(),
            params,
            inputs: BTreeMap::new(),
            outputs,
            out_dir: template.out_dir.clone(),
            iceoryx_prefix: template.iceoryx_prefix.clone(),
        });
    }
    Ok(ReplayPlan {
        configs: live,
        warnings,
        answers,
    })
}

fn describe_wiring(w: &BTreeMap<String, String>) -> String {
    if w.is_empty() {
        return "nothing".to_string();
    }
    w.iter()
        .map(|(port, from)| format!("{port} = {from}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `name: recorded -> now` for every parameter that differs.
fn changed_params(recorded: &serde_json::Value, now: &serde_json::Value) -> Vec<String> {
    let empty = serde_json::Map::new();
    let a = recorded.as_object().unwrap_or(&empty);
    let b = now.as_object().unwrap_or(&empty);
    let names: BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    names
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| {
            let show =
                |v: Option<&serde_json::Value>| v.map_or("(none)".to_string(), |v| v.to_string());
            format!("{k}: {} -> {}", show(a.get(k)), show(b.get(k)))
        })
        .collect()
}

/// Every node `target` depends on, directly or through others (its inputs' producers, and
/// theirs), in the order of `nodes`; `None` when `target` is not one of them. `nodes`: each
/// node's id with the ids of the nodes its inputs read.
pub fn upstream_of(nodes: &[(String, Vec<String>)], target: &str) -> Option<Vec<String>> {
    let by_id: BTreeMap<&str, &Vec<String>> =
        nodes.iter().map(|(id, from)| (id.as_str(), from)).collect();
    let start = by_id.get(target)?;
    let mut seen: BTreeSet<&str> = BTreeSet::new();
    let mut stack: Vec<&str> = start.iter().map(String::as_str).collect();
    while let Some(id) = stack.pop() {
        if id == target || !seen.insert(id) {
            continue;
        }
        if let Some(from) = by_id.get(id) {
            stack.extend(from.iter().map(String::as_str));
        }
    }
    Some(
        nodes
            .iter()
            .filter(|(id, _)| seen.contains(id.as_str()))
            .map(|(id, _)| id.clone())
            .collect(),
    )
}

/// Every node that reads one of `targets`, directly or through others, in the order of
/// `nodes` (see [`upstream_of`]); `targets` themselves are left out.
pub fn downstream_of(nodes: &[(String, Vec<String>)], targets: &BTreeSet<String>) -> Vec<String> {
    let mut reached: BTreeSet<&str> = targets.iter().map(String::as_str).collect();
    // Graph order is not topological, so repeat until nothing new is reached.
    loop {
        let before = reached.len();
        for (id, from) in nodes {
            if from.iter().any(|f| reached.contains(f.as_str())) {
                reached.insert(id);
            }
        }
        if reached.len() == before {
            break;
        }
    }
    nodes
        .iter()
        .filter(|(id, _)| reached.contains(id.as_str()) && !targets.contains(id))
        .map(|(id, _)| id.clone())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::ChannelStats;
    use crate::read::ChannelInfo;

    fn node(
        id: &str,
        kind: &str,
        inputs: &[(&str, &str, &str)],
        outputs: &[(&str, bool)],
    ) -> NodeConfig {
        NodeConfig {
            run_id: "r".into(),
            graph: "g".into(),
            id: id.into(),
            kind: kind.into(),
            params: serde_json::json!({"n": 1}),
            inputs: inputs
                .iter()
                .map(|(port, from, from_port)| {
                    (
                        port.to_string(),
                        InputWire {
                            service: format!("sm/r/{from}/{from_port}"),
                            ty: "Frame".into(),
                            service_port: false,
                            from_node: from.to_string(),
                            from_port: from_port.to_string(),
                        },
                    )
                })
                .collect(),
            outputs: outputs
                .iter()
                .map(|(port, service)| {
                    (
                        port.to_string(),
                        OutputWire {
                            service: format!("sm/r/{id}/{port}"),
                            ty: "Frame".into(),
                            service_port: *service,
                            consumers: 0,
                            tap: false,
                            answers: None,
                        },
                    )
                })
                .collect(),
            out_dir: "/out".into(),
            iceoryx_prefix: "p_".into(),
        }
    }

    /// source -> relay -> sink, relay also read by tap; consumer counts as node_configs sets them.
    fn graph() -> Vec<NodeConfig> {
        let mut v = vec![
            node("source", "test.source", &[], &[("frames", false)]),
            node(
                "relay",
                "test.passthrough",
                &[("in", "source", "frames")],
                &[("out", false)],
            ),
            node("sink", "test.checksum_sink", &[("in", "relay", "out")], &[]),
            node("tap", "test.checksum_sink", &[("in", "relay", "out")], &[]),
        ];
        v[0].outputs.get_mut("frames").unwrap().consumers = 1;
        v[1].outputs.get_mut("out").unwrap().consumers = 2;
        v
    }

    fn recording_of(configs: &[NodeConfig]) -> Recording {
        let run = run_info("pipe", Path::new("pipe.toml"), "00", configs);
        let channels = configs
            .iter()
            .flat_map(|c| {
                c.outputs.keys().map(move |p| {
                    let t = topic(&c.id, p);
                    (
                        t.clone(),
                        ChannelInfo {
                            topic: t,
                            node: c.id.clone(),
                            port: p.clone(),
                            ty: "Frame".into(),
                            stats: ChannelStats {
                                messages: 3,
                                bytes: 30,
                                max_message_bytes: 10,
                            },
                        },
                    )
                })
            })
            .collect();
        Recording {
            path: "run.mcap".into(),
            run,
            complete: true,
            channels,
            file_bytes: 100,
        }
    }

    #[test]
    fn the_recorder_is_one_more_consumer_of_every_stream_output() {
        let mut configs = graph();
        configs[1].outputs.insert(
            "score".into(),
            OutputWire {
                service: "sm/r/relay/score".into(),
                ty: "Bytes".into(),
                service_port: true,
                consumers: 1,
                tap: false,
                answers: None,
            },
        );
        let params = RecorderParams {
            path: "/out/run.mcap".into(),
            compression: "none".into(),
            run: run_info("pipe", Path::new("pipe.toml"), "00", &configs),
        };
        let rec = add_recorder(&mut configs, &params).unwrap();
        assert_eq!(configs[0].outputs["frames"].consumers, 2);
        assert_eq!(configs[1].outputs["out"].consumers, 3);
        assert_eq!(
            configs[1].outputs["score"].consumers, 1,
            "a service's exchanges come on its tap, not on the service"
        );
        assert!(configs[1].outputs["score"].tap);
        assert!(!configs[1].outputs["out"].tap);
        assert_eq!(
            rec.inputs.keys().collect::<Vec<_>>(),
            ["relay/out", "relay/score", "source/frames"]
        );
        assert_eq!(rec.inputs["relay/score"].service, "sm/r/relay/score/tap");
        assert!(!rec.inputs["relay/score"].service_port);
        assert_eq!(rec.inputs["relay/out"].from_node, "relay");
        assert_eq!(rec.inputs["relay/out"].service, "sm/r/relay/out");
        assert_eq!(rec.id, RECORDER_ID);
        assert_eq!(params.run.nodes["relay"].inputs["in"], "source/frames");
    }

    #[test]
    fn a_replay_drops_the_replayed_nodes_and_publishes_what_live_ones_read() {
        let configs = graph();
        let recording = recording_of(&configs);
        let replayed = BTreeSet::from(["source".to_string(), "relay".to_string()]);
        let plan = plan_replay(configs, Path::new("pipe.toml"), &recording, &replayed).unwrap();
        let ids: Vec<&str> = plan.configs.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids, ["sink", "tap", REPLAYER_ID]);
        let replayer = &plan.configs[2];
        // source/frames was read by relay only, which is replayed: not published.
        assert_eq!(replayer.outputs.keys().collect::<Vec<_>>(), ["relay/out"]);
        assert_eq!(replayer.outputs["relay/out"].consumers, 2);
        assert_eq!(replayer.outputs["relay/out"].service, "sm/r/relay/out");
        let p: ReplayerParams = serde_json::from_value(replayer.params.clone()).unwrap();
        assert_eq!(p.outputs["relay/out"].messages, 3);
        assert!(plan.warnings.is_empty());

        // Replaying the relay alone: the source keeps running without its consumer.
        let configs = graph();
        let replayed = BTreeSet::from(["relay".to_string()]);
        let plan = plan_replay(configs, Path::new("pipe.toml"), &recording, &replayed).unwrap();
        assert_eq!(plan.configs[0].id, "source");
        assert_eq!(plan.configs[0].outputs["frames"].consumers, 0);
    }

    #[test]
    fn every_problem_names_the_recording_and_the_channel() {
        let configs = graph();
        let mut recording = recording_of(&configs);
        recording.channels.get_mut("relay/out").unwrap().ty = "Poses".into();
        recording.run.nodes.remove("source");
        let mut changed = graph();
        changed[1].params = serde_json::json!({"n": 2});
        let replayed = BTreeSet::from(["source".to_string(), "relay".to_string()]);
        let e = plan_replay(changed, Path::new("pipe.toml"), &recording, &replayed).unwrap_err();
        assert_eq!(
            e.problems,
            [
                "run.mcap: no channel \"source/frames\": the recording is of graph \"pipe\", which has no node \"source\"",
                "run.mcap: channel \"relay/out\" carries Poses, but graph pipe.toml declares relay/out as Frame",
            ]
        );
        let mut recording = recording_of(&configs);
        recording.channels.remove("relay/out");
        recording.run.nodes.get_mut("relay").unwrap().kind = "test.crash".into();
        recording.complete = false;
        let e = plan_replay(graph(), Path::new("pipe.toml"), &recording, &replayed).unwrap_err();
        assert_eq!(
            e.problems,
            [
                "run.mcap: the recorded run was stopped before its streams ended; a replay needs a complete recording (`smrun log run.mcap` lists what it holds)",
                "run.mcap: channel \"relay/out\" was recorded from node \"relay\" of kind test.crash, but graph pipe.toml runs test.passthrough there",
            ]
        );
        let mut recording = recording_of(&configs);
        recording.channels.remove("relay/out");
        let e = plan_replay(graph(), Path::new("pipe.toml"), &recording, &replayed).unwrap_err();
        assert_eq!(
            e.problems,
            ["run.mcap: no channel \"relay/out\" (Frame), which node \"sink\" reads"]
        );
    }

    #[test]
    fn a_changed_parameter_of_a_replayed_node_is_a_warning() {
        let configs = graph();
        let recording = recording_of(&configs);
        let mut changed = graph();
        changed[1].params = serde_json::json!({"n": 2});
        let plan = plan_replay(
            changed,
            Path::new("pipe.toml"),
            &recording,
            &BTreeSet::from(["relay".to_string()]),
        )
        .unwrap();
        assert_eq!(
            plan.warnings,
            ["node \"relay\" is replayed from run.mcap, so its parameters as recorded apply, not these: n: 1 -> 2"]
        );
    }

    /// The graph with a service `relay/score` that `tap` calls.
    fn served_graph() -> Vec<NodeConfig> {
        let mut configs = graph();
        configs[1].outputs.insert(
            "score".into(),
            OutputWire {
                service: "sm/r/relay/score".into(),
                ty: "Frame".into(),
                service_port: true,
                consumers: 1,
                tap: false,
                answers: None,
            },
        );
        configs[3].inputs.insert(
            "score".into(),
            InputWire {
                service: "sm/r/relay/score".into(),
                ty: "Frame".into(),
                service_port: true,
                from_node: "relay".into(),
                from_port: "score".into(),
            },
        );
        configs
    }

    #[test]
    fn a_server_a_live_node_calls_runs_and_answers_from_the_recording() {
        let recording = recording_of(&served_graph());
        let replayed = BTreeSet::from(["source".to_string(), "relay".to_string()]);
        let plan = plan_replay(
            served_graph(),
            Path::new("pipe.toml"),
            &recording,
            &replayed,
        )
        .unwrap();
        let ids: Vec<&str> = plan.configs.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids, ["relay", "sink", "tap", REPLAYER_ID], "graph order");
        let relay = &plan.configs[0];
        let file = PathBuf::from("/out/replay/relay.score.answers");
        assert_eq!(relay.outputs["score"].answers.as_ref(), Some(&file));
        assert_eq!(relay.outputs["out"].consumers, 2);
        assert_eq!(plan.answers, [("relay/score".to_string(), file)]);
        // The relay runs, so the replayer publishes what it reads, and not its output.
        let replayer = &plan.configs[3];
        assert_eq!(
            replayer.outputs.keys().collect::<Vec<_>>(),
            ["source/frames"]
        );
        assert_eq!(
            plan.warnings,
            ["node \"relay\" serves relay/score to node \"tap\", which runs live, so it runs too: it answers the 3 requests recorded in run.mcap from there and computes only new ones"]
        );
    }

    #[test]
    fn a_changed_server_computes_every_request() {
        let recording = recording_of(&served_graph());
        let mut changed = served_graph();
        changed[1].params = serde_json::json!({"n": 2});
        let replayed = BTreeSet::from(["relay".to_string()]);
        let plan = plan_replay(changed, Path::new("pipe.toml"), &recording, &replayed).unwrap();
        assert!(plan.answers.is_empty());
        assert_eq!(plan.configs[1].id, "relay");
        assert_eq!(plan.configs[1].outputs["score"].answers, None);
        assert_eq!(
            plan.warnings,
            ["node \"relay\" serves relay/score to node \"tap\", which runs live, so it runs too, and computes every request: its parameters changed (n: 1 -> 2) since run.mcap"]
        );
        let mut recording = recording_of(&served_graph());
        recording.channels.remove("relay/score");
        let plan = plan_replay(
            served_graph(),
            Path::new("pipe.toml"),
            &recording,
            &replayed,
        )
        .unwrap();
        assert!(plan.answers.is_empty());
        assert_eq!(
            plan.warnings,
            ["node \"relay\" serves relay/score to node \"tap\", which runs live, so it runs too, and computes every request: run.mcap holds no exchanges of relay/score"]
        );
    }

    #[test]
    fn upstream_follows_inputs_transitively() {
        let nodes: Vec<(String, Vec<String>)> = graph()
            .iter()
            .map(|c| {
                (
                    c.id.clone(),
                    c.inputs.values().map(|w| w.from_node.clone()).collect(),
                )
            })
            .collect();
        assert_eq!(upstream_of(&nodes, "sink").unwrap(), ["source", "relay"]);
        assert_eq!(upstream_of(&nodes, "source").unwrap(), Vec::<String>::new());
        assert!(upstream_of(&nodes, "nope").is_none());
        let relay = BTreeSet::from(["relay".to_string()]);
        assert_eq!(downstream_of(&nodes, &relay), ["sink", "tap"]);
        let sink = BTreeSet::from(["sink".to_string()]);
        assert!(downstream_of(&nodes, &sink).is_empty());
    }
}
