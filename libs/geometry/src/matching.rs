//! XFeat matches for alignment: the per-frame feature cache and the per-pair match cache of
//! `sm-vision`, with alignment's error type.

pub use sm_vision::matching::{swap_matches, FeatureCache, MatchCache, KIND as XFEAT_KIND};

use crate::error::AlignError;
use sm_vision::matching::PixelMatch;

/// Pixel matches between frame positions of a scene, whatever produces them.
pub type MatchResult = Result<Vec<PixelMatch>, AlignError>;
