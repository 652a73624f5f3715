//! Views of a validated graph: Mermaid flowcharts and the stage catalogue.

use std::fmt::Write;

use crate::descriptor::PortKind;
use crate::graph::{type_name, Graph};
use crate::registry::Registry;

/// A Mermaid flowchart of the graph: one box per node, one labelled arrow per wire; a
/// graph placed on several hosts draws each host's nodes in a box of its own.
pub fn mermaid(graph: &Graph) -> String {
    let mut s = String::from("flowchart LR\n");
    let hosts = crate::placement::hosts_with_nodes(graph);
    for host in &hosts {
        let indent = if hosts.len() > 1 {
            let _ = writeln!(s, "    subgraph host_{}[\"host {host}\"]", mermaid_id(host));
            "        "
        } else {
            "    "
        };
        for n in graph.nodes.iter().filter(|n| n.host == *host) {
            let _ = writeln!(
                s,
                "{indent}{}[\"{}<br/><i>{}</i>\"]",
                mermaid_id(&n.id),
                n.id,
                n.kind
            );
        }
        if hosts.len() > 1 {
            let _ = writeln!(s, "    end");
        }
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
