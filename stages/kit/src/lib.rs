//! What the alignment and refinement stages share as processes (a library, not a stage):
//! the pixel matcher a stage asks ([`matcher`]: the `match.xfeat` service, XFeat in the
//! process, or a rendered scene's ground truth), frame-store messages read in place
//! ([`held`]), and the matcher's declarations ([`descriptors`]).

pub mod descriptors;
pub mod held;
pub mod matcher;

pub use matcher::{oracle_provenance, MatcherParams, StageMatcher, ORACLE_KIND};
