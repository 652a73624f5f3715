//! `match.xfeat`: XFeat keypoints and descriptors, mutual-nearest-neighbour matching with a
//! cosine threshold, optionally only inside given boxes (the paper matches inside the boxes
//! of task-relevant objects), and the stereo benchmark.

mod bench;
mod best;
mod cache;
mod mutual;
mod npz;
mod tiled;
mod xfeat;

pub use bench::{bench_match, BenchMatch};
pub use cache::{swap_matches, FeatureCache, MatchCache, PixelMatch};
pub use mutual::MutualMatcher;
pub use npz::{read_npz_f32, NpyArray};
pub use xfeat::{pixel_matches, BoxPair, Features, Match, XFeat, XFeatConfig, KIND};
