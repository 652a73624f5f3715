//! Key frame selection for SpatialMind (Sections 3.2 and 4, Algorithm 1, Appendix C).
//!
//! - [`IterativeSearch`] / [`IterativeSampler`]: Algorithm 1 (`sampler.iterative`).
//! - [`UniformSampler`], [`AllSampler`], [`ExhaustiveSampler`]: the baselines, same
//!   [`Sampler`] interface.
//! - [`KeyFrameSelector`]: the run-time budget `B_t` with warm transitions (Eq. 2).
//! - [`SamplerSession`]: what a sampler stage keeps between a query and later budget changes.
//! - [`bench_sampler`]: precision/recall/F1 against rendered ground truth ([`load_scene`]
//!   reads the scene tool's folders).
//!
//! [`IterativeParams::mask_selected`] (off by default, i.e. the paper's rule) also masks
//! frames already at `S ≥ γ` out of the sampling distribution; the benchmark reports both.
//!
//! Everything works on positions `0..len` of the video the sampler is given (after the
//! redundancy filter); [`KeyFrameSelector::key_frames`] maps them back to frame indices.

pub mod bench_dirs;
pub mod budget;
pub mod detect;
pub mod eval;
pub mod iterative;
pub mod kernel;
pub mod samplers;
pub mod scene_dir;
pub mod session;
pub mod similarity;
pub mod stage;

pub use bench_dirs::{bench_scene_dirs, SceneBenchOptions, SceneBenchReport};
pub use budget::KeyFrameSelector;
pub use detect::{Detector, OracleDetector, TimedDetector, Utility};
pub use eval::{
    bench_sampler, precision_recall_f1, relevant_frames, BenchConfig, BenchReport, BenchScene,
    SamplerFigures, TransitionFigures,
};
pub use iterative::{select_above, IterativeParams, IterativeSearch, SearchOutcome};
pub use kernel::{gaussian_kernel, k_from_mass, SigmaBounds};
pub use samplers::{
    sampler_by_name, uniform_positions, AllSampler, ExhaustiveSampler, IterativeSampler, Sampler,
    Selection, UniformSampler,
};
pub use scene_dir::{load_scene, SceneData, SceneQuestion};
pub use session::SamplerSession;
pub use similarity::{
    ColourHistogram, FrameSource, HistogramSimilarity, HistogramWindows, MemoryFrames,
    PrecomputedSimilarity, WindowSimilarity,
};

/// Errors of the sampler library.
#[derive(Debug, thiserror::Error)]
pub enum SamplerError {
    #[error("frame position {position} out of range (video has {len} frames)")]
    FrameOutOfRange { position: usize, len: usize },
    #[error("bad frame {width}x{height} with {bytes} bytes of RGB8")]
    BadFrame {
        width: u32,
        height: u32,
        bytes: usize,
    },
    #[error("invalid sampler parameters: {0}")]
    BadParams(String),
    #[error("detector failed: {0}")]
    Detector(String),
    #[error("frame source failed: {0}")]
    Frames(String),
    #[error("grounding failed: {0}")]
    Grounding(String),
    #[error("unknown sampler kind {0:?} (sampler.iterative, sampler.uniform, sampler.all, sampler.exhaustive)")]
    UnknownSampler(String),
}
