//! Checks of a resolved graph's input before any process starts: a scene directory that a
//! run would reject (frame sizes, numbering, unreadable first images) or that lacks the
//! depth the graph needs is a usage error naming the file and field, not a failed run.

use sm_graph::{Graph, ParamType, Registry};
use sm_scene::SceneDir;

use crate::Exit;

/// Every `source.scene` node's directory is opened and its files checked; without `depth/`,
/// no node may need the source's depth.
pub fn check_scene_inputs(graph: &Graph, registry: &Registry) -> Result<(), Exit> {
    for source in graph.nodes.iter().filter(|n| n.kind == "source.scene") {
        let Some(path) = source.params.get("path").and_then(|v| v.as_str()) else {
            continue;
        };
        let fail = |e: sm_scene::SceneError| {
            Exit::usage(format!("node \"{}\" (source.scene): {e}", source.id))
        };
        let scene = SceneDir::open(path).map_err(fail)?;
        scene.check_files().map_err(fail)?;
        if scene.has_depth() {
            continue;
        }
        let needs: Vec<String> = graph
            .nodes
            .iter()
            .filter(|n| {
                n.inputs.iter().any(|(port, (from, out))| {
                    from == &source.id && out == "depth" && required(registry, &n.kind, port)
                })
            })
            .map(|n| format!("\"{}\" ({})", n.id, n.kind))
            .collect();
        if !needs.is_empty() {
            return Err(Exit::usage(format!(
                "{path}: no depth/ folder, but {} need{} {}/depth; for frames only, run graphs/paper-rgb.toml (depth from a model)",
                needs.join(", "),
                if needs.len() == 1 { "s" } else { "" },
                source.id
            )));
        }
    }
    Ok(())
}

/// Every non-empty `path` parameter names something that exists. A graph's declared input
/// parameters are left out when `inputs_given` is false: in a graph file they are
/// placeholders that `--input` replaces.
pub fn check_paths(graph: &Graph, registry: &Registry, inputs_given: bool) -> Result<(), Exit> {
    for node in &graph.nodes {
        let Some(desc) = registry.get(&node.kind) else {
            continue;
        };
        for p in desc.params.iter().filter(|p| p.ty == ParamType::Path) {
            let target = format!("{}.{}", node.id, p.name);
            if !inputs_given && graph.input_params.contains(&target) {
                continue;
            }
            let Some(path) = node.params.get(p.name).and_then(|v| v.as_str()) else {
                continue;
            };
            if !path.is_empty() && !std::path::Path::new(path).exists() {
                return Err(Exit::usage(format!(
                    "parameter \"{}\" of node \"{}\" ({}): {path}: no such file or directory",
                    p.name, node.id, node.kind
                )));
            }
        }
    }
    Ok(())
}

fn required(registry: &Registry, kind: &str, port: &str) -> bool {
    registry
        .get(kind)
        .and_then(|d| d.inputs.iter().find(|p| p.name == port))
        .is_some_and(|p| p.required)
}

/// Which host this `smrun` starts: `None` for a graph that runs on one host (every node),
/// else the `--host` it was given, which must be one of the graph's hosts with nodes. A
/// graph placed on several hosts needs one `smrun --host NAME` per host; recording and
/// replay read every stream in one place, so they stay on one host.
pub fn host_to_start(
    graph: &Graph,
    host: Option<&str>,
    records: bool,
) -> Result<Option<String>, Exit> {
    let hosts = sm_graph::hosts_with_nodes(graph);
    let names = || {
        hosts
            .iter()
            .map(|h| format!("\"{h}\""))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(h) = host {
        if !hosts.contains(h) {
            return Err(Exit::usage(format!(
                "--host \"{h}\": {} places no node on it; its hosts with nodes: {}",
                graph.path.display(),
                names()
            )));
        }
    }
    if hosts.len() < 2 {
        return Ok(None);
    }
    let Some(h) = host else {
        return Err(Exit::usage(format!(
            "{}: places nodes on hosts {}; start one smrun per host, each with --host NAME",
            graph.path.display(),
            names()
        )));
    };
    if records {
        return Err(Exit::usage(format!(
            "--host \"{h}\": recording and replay need every node on one host; {} places nodes on {}",
            graph.path.display(),
            names()
        )));
    }
    Ok(Some(h.to_string()))
}
