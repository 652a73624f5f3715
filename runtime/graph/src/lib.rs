//! Graph files: stage descriptors, TOML parsing and validation, and the resolved per-node
//! configuration handed to stage processes. Pure: no processes, no shared memory.

pub mod descriptor;
pub mod node_config;

pub use descriptor::{ParamDecl, ParamType, PortDecl, PortKind, StageDescriptor};
pub use node_config::{InputWire, NodeConfig, OutputWire};
