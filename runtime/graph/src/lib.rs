//! Graph files: stage descriptors, TOML parsing and validation, and the resolved per-node
//! configuration handed to stage processes. Pure: no processes, no shared memory.

pub mod descriptor;
mod diagnose;
pub mod error;
pub mod graph;
pub mod hosts;
pub mod node_config;
pub mod placement;
pub mod registry;
pub mod render;

pub use descriptor::{ParamDecl, ParamType, PortDecl, PortKind, StageDescriptor};
pub use error::{Diagnostic, GraphError, Location};
pub use graph::{
    default_params, default_value, load_graph, parse_graph, type_name, Graph, Node, Override,
};
pub use hosts::{Host, LOCAL_HOST};
pub use node_config::{stop_note_path, InputWire, NodeConfig, OutputWire};
pub use placement::{host_configs, hosts_with_nodes, node_configs, BridgeParams, BRIDGE_KIND};
pub use registry::Registry;
pub use render::{describe_stages, describe_stages_markdown, mermaid};
