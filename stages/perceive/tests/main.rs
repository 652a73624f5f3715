//! The crate's integration tests, one module per file, built as one test binary (one
//! link instead of one per file).

mod common;
mod detectors;
mod embeddings;
mod generated_models;
mod matching;
mod real_boxes;
mod rgbd;
mod segment_oracle;
