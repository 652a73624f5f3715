//! Key frame selection for SpatialMind (Sections 3.2 and 4, Algorithm 1, Appendix C).
//!
//! - [`IterativeSearch`] / [`IterativeSampler`]: Algorithm 1 (`sampler.iterative`).
//! - [`UniformSampler`], [`AllSampler`], [`ExhaustiveSampler`]: the baselines, same
//!   [`Sampler`] interface.
//! - [`KeyFrameSelector`]: the run-time budget `B_t` with warm transitions (Eq. 2),
//!   hysteresis and optional temporal non-maximum suppression.
//! - [`SamplerSession`]: what a sampler stage keeps between a query and later budget changes.
//! - [`bench_sampler`]: precision/recall/F1 against rendered ground truth ([`load_scene`]
//!   reads the scene tool's folders), plus target instance and occurrence coverage.
//!
//! Everything works on positions `0..len` of the video the sampler is given (after the
//! redundancy filter); [`KeyFrameSelector::key_frames`] maps them back to frame indices.
//!
//! # Departures from the paper's rule
//!
//! [`IterativeParams::paper`] is Algorithm 1 exactly (window r = 3, k = 2, γ = 1.5, 20
//! iterations, P = NORMALIZE(S ⊙ N), keep S ≥ γ; the budget ranks by utility).
//! [`IterativeParams::default`] and the stage defaults keep all of that and add what
//! `smrun bench sampler` measured to help (22 rendered scenes, 268 questions,
//! `detect.oracle`, 30 % of the frames scored):
//!
//! - [`IterativeParams::mask_selected`] (on): frames already at S ≥ γ leave P as well.
//!   With the paper's P most draws land on neighbours of earlier hits, which the kernels
//!   have already selected (33 of 60 detector calls per question on the scenes), and 4.4 of
//!   the ~7 relevant segments per question are never reached.
//! - [`IterativeParams::min_gap`] (3): no frame is drawn within 2 positions of a scored or
//!   already drawn one, and a frame's sampling weight is the best utility within the gap
//!   of it (`max_{|x−j|<gap} S[x]`), so the search still extends a found segment, one gap
//!   further out. Under P ∝ S the next draw is the frame 2 past the last hit (S ≈ 1.2 there
//!   against 0.4 at 3), so every hit added 1.75 selected frames; 3 apart, the two kernels'
//!   overlap lifts every frame between them past γ (2.5 selected frames per hit, target-frame
//!   recall 0.66 → 0.95).
//! - [`IterativeParams::promote_cues`] (on): a grounding without targets (room size) has
//!   its cues weighted `w_T`; cue weights are ≤ 0.7 × relevance, so with `w_C` such a
//!   question selected almost nothing.
//! - [`KeyFrameSelector::with_nms_radius`] (4, stage parameter `nms_radius`): the budgeted
//!   key frames maximise the utility they *cover* within the radius instead of their own,
//!   so the budget spreads over separate occurrences of the targets rather than piling up
//!   at the best-scored one (occurrence coverage at B = 24: 0.96 against 0.74).
//!
//! Measured and left off (no gain on the scenes): [`IterativeParams::explore`] (a uniform
//! share of SAMPLE) and [`IterativeParams::drop_scored_misses`] (do not select frames the
//! detector found empty). `smrun bench sampler --ablation` reports the paper's rule and
//! each default departure added one at a time (`iterative.paper`, `.mask_selected`,
//! `.min_gap`; `iterative` = the defaults), then `.explore` and `.drop_misses` on top of
//! the defaults, each with a `uniform.*` of the same size. `examples/diagnose.rs` prints
//! the per-question figures behind this list.
//!
//! What limits recall on the scenes is cue-only frames: 25 % of the relevant frames show a
//! cue but no target, and a cue's α (w_C × its grounding weight 0.16–0.46) is far below
//! γ, so they are selected only where kernels overlap (recall 0.19 there against 0.95 on
//! target frames).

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

pub use budget::KeyFrameSelector;
pub use detect::{Detector, OracleDetector, TimedDetector, Utility};
pub use eval::{
    bench_sampler, occurrence_coverage, precision_recall_f1, relevant_frames, target_coverage,
    BenchConfig, BenchReport, BenchScene, SamplerFigures, TransitionFigures, VisibleInstance,
    DEFAULT_NMS_RADIUS,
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
