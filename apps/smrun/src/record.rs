//! `smrun replay`, and what `--record` and a replay add to a run: the hidden recorder and
//! replayer nodes of sm-record, checked before anything starts.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use sm_graph::{Graph, NodeConfig};
use sm_record::{Compression, RecorderParams, Recording, RunInfo};

use crate::Exit;

/// A recording as `--record [FILE]` asks for it.
#[derive(Debug, Clone, Default)]
pub struct RecordRequest {
    /// Where to write; empty: `OUT/run.mcap`.
    pub file: PathBuf,
    pub compression: Compression,
}

/// Which nodes a replay takes from the recording.
#[derive(Debug, Clone)]
pub enum Selection {
    /// `--from A,B`.
    Listed(Vec<String>),
    /// `--upstream-of NODE`: everything NODE depends on.
    UpstreamOf(String),
    /// `--changed A,B`: everything but these and what reads them.
    Changed(Vec<String>),
}

impl Selection {
    /// From the `--from` / `--upstream-of` / `--changed` arguments (clap lets at most one
    /// through).
    pub fn from_args(
        from: &[String],
        upstream_of: Option<&str>,
        changed: &[String],
    ) -> Result<Self, Exit> {
        let list = |v: &[String]| -> Vec<String> {
            v.iter()
                .map(|n| n.trim().to_string())
                .filter(|n| !n.is_empty())
                .collect()
        };
        if let Some(n) = upstream_of {
            return Ok(Selection::UpstreamOf(n.to_string()));
        }
        if !list(changed).is_empty() {
            return Ok(Selection::Changed(list(changed)));
        }
        if !list(from).is_empty() {
            return Ok(Selection::Listed(list(from)));
        }
        Err(Exit::usage(
            "name the nodes to replay: --from NODE[,NODE...], --upstream-of NODE or --changed NODE[,NODE...]",
        ))
    }
}

/// A replay as `smrun replay` or `smrun eval --replay-from` asks for it.
#[derive(Debug, Clone)]
pub struct ReplayRequest {
    pub recording: PathBuf,
    pub selection: Selection,
}

/// A replay whose recording is open and whose nodes are known.
#[derive(Debug)]
pub struct PreparedReplay {
    pub recording: Recording,
    pub nodes: BTreeSet<String>,
}

/// Opens the recording and resolves the replayed nodes against `graph`.
pub fn prepare_replay(r: &ReplayRequest, graph: &Graph) -> Result<PreparedReplay, Exit> {
    let recording = Recording::open(&r.recording).map_err(|e| Exit::usage(e.to_string()))?;
    let nodes = select(graph, &r.selection)?;
    Ok(PreparedReplay { recording, nodes })
}

fn select(graph: &Graph, selection: &Selection) -> Result<BTreeSet<String>, Exit> {
    let unknown = |flag: &str, id: &str| {
        Exit::usage(format!(
            "{flag}: graph {} has no node \"{id}\" (its nodes: {})",
            graph.path.display(),
            graph
                .nodes
                .iter()
                .map(|n| n.id.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    };
    let check = |flag: &str, ids: &[String]| match ids
        .iter()
        .find(|id| !graph.nodes.iter().any(|n| &n.id == *id))
    {
        Some(bad) => Err(unknown(flag, bad)),
        None => Ok(()),
    };
    let edges: Vec<(String, Vec<String>)> = graph
        .nodes
        .iter()
        .map(|n| {
            (
                n.id.clone(),
                n.inputs.values().map(|(from, _)| from.clone()).collect(),
            )
        })
        .collect();
    match selection {
        Selection::Listed(ids) => {
            check("--from", ids)?;
            Ok(ids.iter().cloned().collect())
        }
        Selection::UpstreamOf(target) => {
            let up = sm_record::upstream_of(&edges, target)
                .ok_or_else(|| unknown("--upstream-of", target))?;
            if up.is_empty() {
                return Err(Exit::usage(format!(
                    "--upstream-of {target}: node \"{target}\" reads no other node, so nothing is replayed"
                )));
            }
            Ok(up.into_iter().collect())
        }
        Selection::Changed(ids) => {
            check("--changed", ids)?;
            let changed: BTreeSet<String> = ids.iter().cloned().collect();
            let live: BTreeSet<String> = sm_record::downstream_of(&edges, &changed)
                .into_iter()
                .chain(changed.iter().cloned())
                .collect();
            Ok(graph
                .nodes
                .iter()
                .filter(|n| !live.contains(&n.id))
                .map(|n| n.id.clone())
                .collect())
        }
    }
}

/// `graph` without `nodes` (what runs live, for the checks of its inputs).
pub fn without(graph: &Graph, nodes: &BTreeSet<String>) -> Graph {
    let mut g = graph.clone();
    g.nodes.retain(|n| !nodes.contains(&n.id));
    g
}

/// What a run launches: the graph's nodes (`configs`), less those a replay stands in for,
/// plus the replayer, plus the recorder when `record` names its file and compression.
pub fn launch_configs(
    mut configs: Vec<NodeConfig>,
    graph: &Graph,
    graph_path: &Path,
    replay: Option<&PreparedReplay>,
    record: Option<(&Path, Compression)>,
    quiet: bool,
) -> Result<Vec<NodeConfig>, Exit> {
    // Described before a replay takes nodes out: the recording is of the whole graph.
    let run = match record {
        Some((path, _)) => {
            if let Some(r) = replay {
                check_not_replayed(path, r)?;
            }
            Some(run_info(&configs, graph, graph_path, replay)?)
        }
        None => None,
    };
    if let Some(r) = replay {
        configs = apply_replay(configs, r, graph_path, quiet)?;
    }
    if let (Some((path, compression)), Some(run)) = (record, run) {
        let recorder = recorder(&mut configs, run, path, compression)?;
        configs.push(recorder);
    }
    Ok(configs)
}

/// Replaces the replayed nodes of `configs` by the replayer; a recording that does not fit
/// the graph is a usage error listing every problem.
fn apply_replay(
    configs: Vec<NodeConfig>,
    replay: &PreparedReplay,
    graph_path: &Path,
    quiet: bool,
) -> Result<Vec<NodeConfig>, Exit> {
    let plan = sm_record::plan_replay(configs, graph_path, &replay.recording, &replay.nodes)
        .map_err(|e| Exit::usage(e.to_string()))?;
    sm_record::extract_answers(&replay.recording, &plan.answers)
        .map_err(|e| Exit::usage(e.to_string()))?;
    if !quiet {
        for w in &plan.warnings {
            eprintln!("smrun: {w}");
        }
        let running: BTreeSet<&str> = plan.configs.iter().map(|c| c.id.as_str()).collect();
        eprintln!(
            "smrun: replaying {} from {}",
            replay
                .nodes
                .iter()
                .map(String::as_str)
                .filter(|id| !running.contains(id))
                .collect::<Vec<_>>()
                .join(", "),
            replay.recording.path.display()
        );
    }
    Ok(plan.configs)
}

/// Where `--record FILE` writes (`None`: `OUT/run.mcap`), checked before anything starts.
pub fn record_target(file: &Path) -> Result<Option<PathBuf>, Exit> {
    if file.as_os_str().is_empty() {
        return Ok(None);
    }
    let abs = std::path::absolute(file).unwrap_or_else(|_| file.to_path_buf());
    let parent = abs.parent().unwrap_or(Path::new("/"));
    if !parent.is_dir() {
        return Err(Exit::usage(format!(
            "--record {}: folder {} does not exist",
            file.display(),
            parent.display()
        )));
    }
    Ok(Some(abs))
}

/// What a recording of this run says about its graph: every node of `configs` (the
/// graph's, before a replay took any out), a replayed node as its own recording had it,
/// since that is what produced its messages.
fn run_info(
    configs: &[NodeConfig],
    graph: &Graph,
    graph_path: &Path,
    replay: Option<&PreparedReplay>,
) -> Result<RunInfo, Exit> {
    let bytes = std::fs::read(graph_path)
        .map_err(|e| Exit::usage(format!("{}: {e}", graph_path.display())))?;
    let mut run = sm_record::run_info(
        &graph.name,
        graph_path,
        &sm_record::format::sha256_hex(&bytes),
        configs,
    );
    if let Some(r) = replay {
        for id in &r.nodes {
            if let Some(recorded) = r.recording.run.nodes.get(id) {
                run.nodes.insert(id.clone(), recorded.clone());
            }
        }
    }
    Ok(run)
}

/// A run may not record over the recording it replays.
fn check_not_replayed(path: &Path, replay: &PreparedReplay) -> Result<(), Exit> {
    let same = path.exists()
        && std::fs::canonicalize(&replay.recording.path).ok() == std::fs::canonicalize(path).ok();
    if same {
        return Err(Exit::usage(format!(
            "--record {}: that is the recording being replayed",
            path.display()
        )));
    }
    Ok(())
}

/// The recorder of a run writing `path`; `configs` gain it as a consumer of every stream.
fn recorder(
    configs: &mut [NodeConfig],
    run: RunInfo,
    path: &Path,
    compression: Compression,
) -> Result<NodeConfig, Exit> {
    let params = RecorderParams {
        path: path.to_path_buf(),
        compression: compression.name().to_string(),
        run,
    };
    sm_record::add_recorder(configs, &params).map_err(|e| Exit::failure(e.to_string()))
}
