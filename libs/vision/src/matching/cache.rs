//! XFeat matches between frames with each frame's features computed once: alignment tries
//! many pairs per frame (the tree's candidates, the odometry chains, refinement), and the
//! pairs' matching is what a caller pays for, so both the features and the matches are kept.

use std::collections::HashMap;

use super::xfeat::{pixel_matches, Features, XFeat, XFeatConfig};
use crate::error::{Result, VisionError};
use crate::RgbImage;

pub use sm_messages::PixelMatch;

/// XFeat with a per-frame feature cache keyed by frame index.
pub struct FeatureCache {
    xfeat: XFeat,
    features: HashMap<u64, Features>,
    /// Backbone runs so far (one per distinct frame).
    pub extractions: usize,
}

impl FeatureCache {
    /// Loads `match.xfeat` from the project's model manifest.
    pub fn load(config: XFeatConfig) -> Result<Self> {
        Ok(Self::new(XFeat::load(config)?))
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
    pub fn ensure<E, I>(&mut self, index: u64, image: I) -> Result<(), E>
    where
        E: From<VisionError>,
        I: FnOnce() -> Result<RgbImage, E>,
    {
        if self.features.contains_key(&index) {
            return Ok(());
        }
        let img = image()?;
        let f = self
            .xfeat
            .features(&[&img], None)?
            .pop()
            .ok_or_else(|| VisionError::Input("XFeat returned no features".into()))?;
        self.features.insert(index, f);
        self.extractions += 1;
        Ok(())
    }

    /// Mutual-nearest-neighbour matches `(pixel in a, pixel in b, cosine)` between frames
    /// `a` and `b`, computing their features on demand with `image_of`.
    pub fn match_pair<E, I>(&mut self, a: u64, b: u64, image_of: I) -> Result<Vec<PixelMatch>, E>
    where
        E: From<VisionError>,
        I: Fn(u64) -> Result<RgbImage, E>,
    {
        self.ensure(a, || image_of(a))?;
        self.ensure(b, || image_of(b))?;
        let (Some(fa), Some(fb)) = (self.features.get(&a), self.features.get(&b)) else {
            return Err(VisionError::Input("features missing after extraction".into()).into());
        };
        let m = self.xfeat.match_features(fa, fb)?;
        Ok(pixel_matches(fa, fb, &m))
    }
}

/// Caches the matches of unordered pairs, so that every caller shares the matching work;
/// `(b, a)` is served by swapping `(a, b)`.
#[derive(Debug, Default)]
pub struct MatchCache {
    pairs: HashMap<(u64, u64), Vec<PixelMatch>>,
}

impl MatchCache {
    /// Matches between `a` (first pixel) and `b` (second pixel), from `compute(lo, hi)` on
    /// a miss; a failed computation is not cached.
    pub fn get<E, F>(&mut self, a: u64, b: u64, compute: F) -> Result<Vec<PixelMatch>, E>
    where
        F: FnOnce(u64, u64) -> Result<Vec<PixelMatch>, E>,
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
            .get::<VisionError, _>(5, 2, |lo, hi| {
                calls += 1;
                assert_eq!((lo, hi), (2, 5));
                Ok(m.clone())
            })
            .unwrap();
        assert_eq!(got, swap_matches(m.clone()));
        let again = c
            .get::<VisionError, _>(2, 5, |_, _| {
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
            .get(0, 1, |_, _| Err(VisionError::Input("x".into())))
            .is_err());
        assert!(c.is_empty());
    }
}
