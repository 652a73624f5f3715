//! Views of a validated graph: Mermaid flowcharts, the stage catalogue, per-node configs.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use crate::descriptor::PortKind;
use crate::graph::{type_name, Graph};
use crate::node_config::{InputWire, NodeConfig, OutputWire};
use crate::registry::Registry;

/// A Mermaid flowchart of the graph: one box per node, one labelled arrow per wire.
pub fn mermaid(graph: &Graph) -> String {
    let mut s = String::from("flowchart LR\n");
    for n in &graph.nodes {
        let _ = writeln!(
            s,
            "    {}[\"{}<br/><i>{}</i>\"]",
            mermaid_id(&n.id),
            n.id,
            n.kind
        );
    }
    for n in &graph.nodes {
        for (port, (src, src_port)) in &n.inputs {
            let label = if src_port == port {
                port.clone()
            } else {
                format!("{src_port} → {port}")
            };
            let _ = writeln!(
                s,
                "    {} -- \"{}\" --> {}",
                mermaid_id(src),
                label,
                mermaid_id(&n.id)
            );
        }
    }
    s
}

fn mermaid_id(id: &str) -> String {
    id.replace('-', "_")
}

/// Every stage kind as Markdown (`smrun stages --markdown`): its ports and every parameter
/// with type, default and range, straight from the descriptors. `docs/PIPELINE.md` holds
/// this between markers, and a test keeps the two equal.
pub fn describe_stages_markdown(registry: &Registry) -> String {
    let cell = |t: &str| t.replace('|', "\\|");
    let mut s = String::new();
    // The `test.*` kinds exist for the project's own tests.
    for d in registry
        .stages()
        .iter()
        .filter(|d| !d.kind.starts_with("test."))
    {
        let _ = writeln!(
            s,
            "### `{}`\n\n{} (binary `{}`)\n",
            d.kind,
            cell(d.doc),
            d.binary
        );
        if !d.inputs.is_empty() || !d.outputs.is_empty() {
            let _ = writeln!(s, "| port | type | | what |\n|---|---|---|---|");
            for p in d.inputs {
                let mut how = vec![if p.required { "in" } else { "in, optional" }];
                if p.feedback {
                    how.push("feedback");
                }
                let ty = match p.kind {
                    PortKind::Stream => p.ty.to_string(),
                    PortKind::Service => format!("service {}", p.ty),
                };
                let _ = writeln!(
                    s,
                    "| `{}` | {ty} | {} | {} |",
                    p.name,
                    how.join(", "),
                    cell(p.doc)
                );
            }
            for p in d.outputs {
                let ty = match p.kind {
                    PortKind::Stream => p.ty.to_string(),
                    PortKind::Service => format!("service {}", p.ty),
                };
                let _ = writeln!(s, "| `{}` | {ty} | out | {} |", p.name, cell(p.doc));
            }
            s.push('\n');
        }
        if !d.params.is_empty() {
            let _ = writeln!(
                s,
                "| parameter | type | default | range | what |\n|---|---|---|---|---|"
            );
            for p in d.params {
                let default = p
                    .default
                    .map_or("required".to_string(), |v| format!("`{v}`"));
                let range = p.range_text();
                let range = range.trim_start_matches(", ");
                let _ = writeln!(
                    s,
                    "| `{}` | {} | {} | {} | {} |",
                    p.name,
                    cell(&type_name(p.ty)),
                    cell(&default),
                    range,
                    cell(p.doc)
                );
            }
            s.push('\n');
        }
    }
    s
}

/// Every stage kind with its ports and parameters, for `smrun stages`.
pub fn describe_stages(registry: &Registry) -> String {
    let mut s = String::new();
    for d in registry.stages() {
        let _ = writeln!(s, "{}  ({})\n    {}", d.kind, d.binary, d.doc);
        for p in d.inputs {
            let req = if p.required { "required" } else { "optional" };
            let kind = match p.kind {
                PortKind::Stream => "",
                PortKind::Service => "service ",
            };
            let fb = if p.feedback { ", feedback" } else { "" };
            let _ = writeln!(
                s,
                "    in   {:<14} {kind}{} ({req}{fb}) — {}",
                p.name, p.ty, p.doc
            );
        }
        for p in d.outputs {
            let kind = match p.kind {
                PortKind::Stream => "",
                PortKind::Service => "service ",
            };
            let _ = writeln!(s, "    out  {:<14} {kind}{} — {}", p.name, p.ty, p.doc);
        }
        for p in d.params {
            let default = p
                .default
                .map(|d| format!(" = {d}"))
                .unwrap_or_else(|| " (required)".to_string());
            let _ = writeln!(
                s,
                "    param {:<13} {}{default}{} — {}",
                p.name,
                type_name(p.ty),
                p.range_text(),
                p.doc
            );
        }
        s.push('\n');
    }
    s
}

/// Resolves a validated graph into one [`NodeConfig`] per node, in graph order.
pub fn node_configs(
    graph: &Graph,
    registry: &Registry,
    run_id: &str,
    out_dir: &Path,
    iceoryx_prefix: &str,
) -> Vec<NodeConfig> {
    let mut consumers: BTreeMap<(&str, &str), u32> = BTreeMap::new();
    for n in &graph.nodes {
        for (src, port) in n.inputs.values() {
            *consumers.entry((src.as_str(), port.as_str())).or_default() += 1;
        }
    }
    let mut out = Vec::new();
    for n in &graph.nodes {
        let Some(desc) = registry.get(&n.kind) else {
            continue;
        };
        let inputs = n
            .inputs
            .iter()
            .filter_map(|(port, (src, src_port))| {
                let decl = desc.inputs.iter().find(|p| p.name == port)?;
                Some((
                    port.clone(),
                    InputWire {
                        service: NodeConfig::service_name(run_id, src, src_port),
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
                (
                    p.name.to_string(),
                    OutputWire {
                        service: NodeConfig::service_name(run_id, &n.id, p.name),
                        ty: p.ty.to_string(),
                        service_port: p.kind == PortKind::Service,
                        consumers: consumers
                            .get(&(n.id.as_str(), p.name))
                            .copied()
                            .unwrap_or(0),
                        tap: false,
                        answers: None,
                    },
                )
            })
            .collect();
        out.push(NodeConfig {
            run_id: run_id.to_string(),
            graph: graph.name.clone(),
            id: n.id.clone(),
            kind: n.kind.clone(),
            params: n.params.clone(),
            inputs,
            outputs,
            out_dir: out_dir.to_path_buf(),
            iceoryx_prefix: iceoryx_prefix.to_string(),
        });
    }
    out
}
