//! sm-bench: the benches that run stage libraries in-process on rendered scene folders and
//! score them against the ground truth, kept out of the stages themselves.
//!
//! - [`align`]: per-scene alignment (the `align.mst` stage's [`sm_align::align_keyframes`],
//!   the sequential baseline), refinement and fusion, and the JSON report of
//!   `smrun bench align`;
//! - [`align_dirs`]: that bench over scene directories, with the matcher and similarity
//!   chosen (XFeat or the oracle's correspondences, embeddings or co-visibility);
//! - [`align_input`]: a bench scene read from a scene directory;
//! - [`sampler_dirs`]: `smrun bench sampler`: every question of every rendered scene
//!   grounded as `grounding.lexical` does, then every sampler on that grounding.

pub mod align;
pub mod align_dirs;
pub mod align_input;
pub mod sampler_dirs;

pub use align::{
    run_align_bench, AlignBenchReport, BenchFrame, BenchParams, BenchScene, PairMatcher,
};
