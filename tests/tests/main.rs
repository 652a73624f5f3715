//! The crate's integration tests, one module per file, built as one test binary (one
//! link instead of one per file).

mod align_graph;
mod cli;
mod common;
mod corpus;
mod demo_graph;
mod graphs;
mod hosts;
mod long_walks;
mod perceive_graph;
mod real_walks;
mod record_replay;
mod rerun_sink;
mod sampler_graph;
