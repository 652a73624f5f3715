//! Typed failures. A pair that cannot be aligned is an expected outcome (the tree simply
//! drops it), so it has its own type, separate from errors in the caller's input.

use thiserror::Error;

/// Why a pairwise alignment was refused instead of returning a transform.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PairFailure {
    /// Not enough matches survived the box filter and the depth lift.
    #[error("too few matches: {kept} usable of {total} (need {needed})")]
    TooFewMatches {
        total: usize,
        kept: usize,
        needed: usize,
    },
    /// RANSAC found no model with enough support.
    #[error("too few inliers: {inliers} of {candidates} (need {needed}, ratio {min_ratio})")]
    TooFewInliers {
        inliers: usize,
        candidates: usize,
        needed: usize,
        min_ratio: f64,
    },
    /// The transform puts too much of one frame's depth in front of the other's surface: the
    /// matches that support it are on repeated texture, not the same geometry.
    #[error(
        "inconsistent views: {ratio:.3} of {checked} depth points agree, {colour_ratio:.3} of those in colour, {labels_agree} of {labels_checked} objects land on their label"
    )]
    DepthInconsistent {
        ratio: f64,
        colour_ratio: f64,
        checked: usize,
        labels_agree: usize,
        labels_checked: usize,
    },
    /// The inliers do not pin down a rotation (collinear or clustered points).
    #[error("degenerate geometry: {0}")]
    Degenerate(String),
    /// The pair aligned, but every triangle it was checked in through a third key frame
    /// disagrees with it: look-alike surfaces (a symmetric room) support a wrong transform
    /// that the other frames' transforms do not compose to.
    #[error("cycle inconsistent: {inconsistent} triangle(s) disagree by up to {rotation_deg:.1} deg / {translation_m:.2} m")]
    CycleInconsistent {
        inconsistent: usize,
        rotation_deg: f64,
        translation_m: f64,
    },
    /// The pair would join two sub-trees, but most of the other aligned pairs between them,
    /// composed through the sub-trees, put them elsewhere: one wrong pair there would move
    /// every frame of one side.
    #[error("links inconsistent: {disagreed} other pair(s) between the two sub-trees disagree by up to {rotation_deg:.1} deg / {translation_m:.2} m, {agreed} agree")]
    LinksInconsistent {
        disagreed: usize,
        agreed: usize,
        rotation_deg: f64,
        translation_m: f64,
    },
    /// The pair was the only one joining two sub-trees, and a chain through the ordinary
    /// frames between them places one side elsewhere: the chain's short hops are trusted
    /// over one wide-baseline pair that nothing else confirms.
    #[error("bridge inconsistent: a chain through the ordinary frames places the other side {rotation_deg:.1} deg / {translation_m:.2} m from this pair")]
    BridgeInconsistent {
        rotation_deg: f64,
        translation_m: f64,
    },
    /// The two hops of a bridge chain through frame `via`, composed, and the direct pair
    /// between their ends (reported as this pair) disagree: one of them rests on look-alike
    /// texture, and the chain is not used.
    #[error("hops inconsistent: the two hops through frame {via} and this pair disagree by {rotation_deg:.1} deg / {translation_m:.2} m")]
    HopsInconsistent {
        via: u64,
        rotation_deg: f64,
        translation_m: f64,
    },
    /// The pair joined the tree, but the views it put side by side contradict it (points
    /// of one side in front of the other side's surfaces, or on other colours).
    #[error("views inconsistent: {disagreed} pairs of views through it disagree, {agreed} agree (worst depth agreement {worst_depth_ratio:.2})")]
    ViewsInconsistent {
        disagreed: usize,
        agreed: usize,
        worst_depth_ratio: f64,
    },
    /// The depth maps' own fit (ICP from the matches' transform) converged to a transform
    /// that keeps almost none of the matches' inliers: the two kinds of evidence point at
    /// different poses, so neither is trusted.
    #[error("depth and matches disagree: the depth fit keeps {kept} of {had} match inliers")]
    DepthMatchConflict { kept: u32, had: u32 },
    /// The inputs are malformed (sizes disagree, NaN, ...).
    #[error("invalid pair input: {0}")]
    InvalidInput(String),
}

impl PairFailure {
    /// Short machine-readable name of the reason.
    pub fn kind(&self) -> &'static str {
        match self {
            PairFailure::TooFewMatches { .. } => "too_few_matches",
            PairFailure::TooFewInliers { .. } => "too_few_inliers",
            PairFailure::DepthInconsistent { .. } => "depth_inconsistent",
            PairFailure::Degenerate(_) => "degenerate",
            PairFailure::CycleInconsistent { .. } => "cycle_inconsistent",
            PairFailure::LinksInconsistent { .. } => "links_inconsistent",
            PairFailure::BridgeInconsistent { .. } => "bridge_inconsistent",
            PairFailure::HopsInconsistent { .. } => "hops_inconsistent",
            PairFailure::ViewsInconsistent { .. } => "views_inconsistent",
            PairFailure::DepthMatchConflict { .. } => "depth_match_conflict",
            PairFailure::InvalidInput(_) => "invalid_input",
        }
    }
}

pub use sm_geometry::AlignError;
