//! XFeat matches between key frames with each frame's features computed once: alignment
//! tries many pairs per frame (the tree's candidates, the chain, refinement), and the
//! backbone dominates the cost of a pair, while mutual nearest-neighbour matching is cheap.

use std::collections::HashMap;

use sm_vision::matching::{pixel_matches, Features, XFeat, XFeatConfig};
use sm_vision::RgbImage;

use crate::error::AlignError;
use crate::pairwise::PixelMatch;

/// Stage kind name of the matcher, as reported in outputs.
pub const XFEAT_KIND: &str = "match.xfeat";

fn model_err(e: impl std::fmt::Display) -> AlignError {
    AlignError::Model(e.to_string())
}

/// XFeat with a per-frame feature cache keyed by frame index.
pub struct FeatureCache {
    xfeat: XFeat,
    features: HashMap<u64, Features>,
    /// Backbone runs so far (one per distinct frame).
    pub extractions: usize,
}

impl FeatureCache {
    /// Loads `match.xfeat` from the project's model manifest.
    pub fn load(config: XFeatConfig) -> Result<Self, AlignError> {
        Ok(Self::new(XFeat::load(config).map_err(model_err)?))
    }

    pub fn new(xfeat: XFeat) -> Self {
        Self {
            xfeat,
            features: HashMap::new(),
            extractions: 0,
        }
    }

    /// Forgets every frame's features (a new scene reuses frame indices).
    pub fn clear(&mut self) {
        self.features.clear();
    }

    /// Computes the features of frame `index` unless they are cached; `image` is called
    /// only on a miss.
    pub fn ensure<I>(&mut self, index: u64, image: I) -> Result<(), AlignError>
    where
        I: FnOnce() -> Result<RgbImage, AlignError>,
    {
        if self.features.contains_key(&index) {
            return Ok(());
        }
        let img = image()?;
        let mut f = self.xfeat.features(&[&img], None).map_err(model_err)?;
        let f = f
            .pop()
            .ok_or_else(|| AlignError::Model("XFeat returned no features".into()))?;
        self.features.insert(index, f);
        self.extractions += 1;
        Ok(())
    }

    /// Mutual-nearest-neighbour matches `(pixel in a, pixel in b, cosine)` between frames
    /// `a` and `b`, computing their features on demand with `image_of`.
    pub fn match_pair<I>(
        &mut self,
        a: u64,
        b: u64,
        image_of: I,
    ) -> Result<Vec<PixelMatch>, AlignError>
    where
        I: Fn(u64) -> Result<RgbImage, AlignError>,
    {
        self.ensure(a, || image_of(a))?;
        self.ensure(b, || image_of(b))?;
        let (Some(fa), Some(fb)) = (self.features.get(&a), self.features.get(&b)) else {
            return Err(AlignError::Model(
                "features missing after extraction".into(),
            ));
        };
        let m = self.xfeat.match_features(fa, fb).map_err(model_err)?;
        Ok(pixel_matches(fa, fb, &m))
    }
}

/// Pixel matches between frame positions of a scene, whatever produces them.
pub type MatchResult = Result<Vec<PixelMatch>, AlignError>;

/// Caches the matches of unordered pairs, so that alignment and refinement (and MST and
/// sequential) share the matching work; `(b, a)` is served by swapping `(a, b)`.
#[derive(Debug, Default)]
pub struct MatchCache {
    pairs: HashMap<(u64, u64), Vec<PixelMatch>>,
}

impl MatchCache {
    /// Matches between `a` (first pixel) and `b` (second pixel), from `compute(lo, hi)` on
    /// a miss.
    pub fn get<F>(&mut self, a: u64, b: u64, compute: F) -> MatchResult
    where
        F: FnOnce(u64, u64) -> MatchResult,
    {
        let (lo, hi) = (a.min(b), a.max(b));
        let m = match self.pairs.entry((lo, hi)) {
            std::collections::hash_map::Entry::Occupied(e) => e.get().clone(),
            std::collections::hash_map::Entry::Vacant(e) => e.insert(compute(lo, hi)?).clone(),
        };
        Ok(if a == lo { m } else { swap_matches(m) })
    }

    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }
}

/// The same correspondences seen from the other frame.
pub fn swap_matches(m: Vec<PixelMatch>) -> Vec<PixelMatch> {
    m.into_iter().map(|(p, q, s)| (q, p, s)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cache_computes_once_and_swaps_for_the_reverse_pair() {
        let mut c = MatchCache::default();
        let mut calls = 0;
        let m = vec![([1.0, 2.0], [3.0, 4.0], 0.9)];
        let got = c
            .get(5, 2, |lo, hi| {
                calls += 1;
                assert_eq!((lo, hi), (2, 5));
                Ok(m.clone())
            })
            .unwrap();
        assert_eq!(got, swap_matches(m.clone()));
        let again = c
            .get(2, 5, |_, _| {
                calls += 1;
                Ok(Vec::new())
            })
            .unwrap();
        assert_eq!(again, m);
        assert_eq!(calls, 1);
        assert_eq!(c.len(), 1);
    }

    #[test]
    fn failed_computation_is_not_cached() {
        let mut c = MatchCache::default();
        assert!(c
            .get(0, 1, |_, _| Err(AlignError::Model("x".into())))
            .is_err());
        assert!(c.is_empty());
    }
}
