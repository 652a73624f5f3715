//! SIMILARITY(V, i, r) of Algorithm 1: the average colour-histogram similarity between frame
//! `i` and the frames within `r` of it, in `[0, 1]` (Appendix A's locality measure).
//!
//! Frames come through [`FrameSource`] so the sampler never owns the video: the stage reads
//! them from shared memory, tests build them in memory. Histograms are computed lazily and
//! cached, because Algorithm 1 only asks for the windows of frames that hit.

use crate::SamplerError;

/// Access to RGB8 frames by position in the sampled video.
pub trait FrameSource {
    /// Number of frames.
    fn len(&self) -> usize;
    /// True when there are no frames.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `(width, height, rgb8 row-major)` of the frame at `position`.
    fn rgb(&mut self, position: usize) -> Result<(u32, u32, &[u8]), SamplerError>;
}

/// Anything that answers Algorithm 1's SIMILARITY.
pub trait WindowSimilarity {
    /// Mean similarity in `[0, 1]` between `position` and the frames within `window` of it.
    fn window_similarity(&mut self, position: usize, window: usize) -> Result<f64, SamplerError>;
}

/// Similarities given up front, one per frame (already windowed and in `[0, 1]`).
#[derive(Debug, Clone, PartialEq)]
pub struct PrecomputedSimilarity(pub Vec<f64>);

impl WindowSimilarity for PrecomputedSimilarity {
    fn window_similarity(&mut self, position: usize, _window: usize) -> Result<f64, SamplerError> {
        self.0
            .get(position)
            .map(|s| s.clamp(0.0, 1.0))
            .ok_or(SamplerError::FrameOutOfRange {
                position,
                len: self.0.len(),
            })
    }
}

/// A normalised joint RGB histogram with `bins³` cells.
#[derive(Debug, Clone, PartialEq)]
pub struct ColourHistogram {
    pub bins: usize,
    pub cells: Vec<f64>,
}

impl ColourHistogram {
    /// Histogram of an RGB8 image; `bins` per channel (clamped to 1..=64).
    pub fn from_rgb(
        width: u32,
        height: u32,
        rgb: &[u8],
        bins: usize,
    ) -> Result<Self, SamplerError> {
        let bins = bins.clamp(1, 64);
        let pixels = width as usize * height as usize;
        if pixels == 0 || rgb.len() < pixels * 3 {
            return Err(SamplerError::BadFrame {
                width,
                height,
                bytes: rgb.len(),
            });
        }
        let mut cells = vec![0.0; bins * bins * bins];
        let q = |v: u8| (v as usize * bins) >> 8;
        for p in rgb[..pixels * 3].chunks_exact(3) {
            cells[(q(p[0]) * bins + q(p[1])) * bins + q(p[2])] += 1.0;
        }
        let n = pixels as f64;
        cells.iter_mut().for_each(|c| *c /= n);
        Ok(Self { bins, cells })
    }

    /// Histogram intersection `Σ min(a, b)`: 1 for identical colour distributions, 0 for
    /// disjoint ones, so it is already normalised to `[0, 1]`.
    pub fn intersection(&self, other: &Self) -> f64 {
        self.cells
            .iter()
            .zip(&other.cells)
            .map(|(a, b)| a.min(*b))
            .sum::<f64>()
            .clamp(0.0, 1.0)
    }
}

/// Windowed histogram similarity over a [`FrameSource`], with a histogram cache.
pub struct HistogramSimilarity<F: FrameSource> {
    source: F,
    bins: usize,
    cache: Vec<Option<ColourHistogram>>,
}

impl<F: FrameSource> HistogramSimilarity<F> {
    /// `bins` per channel; 8 (512 cells) is the usual choice for frame-to-frame similarity.
    pub fn new(source: F, bins: usize) -> Self {
        let len = source.len();
        Self {
            source,
            bins,
            cache: vec![None; len],
        }
    }

    /// The histogram of one frame (cached).
    pub fn histogram(&mut self, position: usize) -> Result<&ColourHistogram, SamplerError> {
        let len = self.cache.len();
        let slot = self
            .cache
            .get(position)
            .ok_or(SamplerError::FrameOutOfRange { position, len })?;
        if slot.is_none() {
            let (w, h, rgb) = self.source.rgb(position)?;
            let hist = ColourHistogram::from_rgb(w, h, rgb, self.bins)?;
            self.cache[position] = Some(hist);
        }
        self.cache[position]
            .as_ref()
            .ok_or(SamplerError::FrameOutOfRange { position, len })
    }

    /// Per-frame windowed similarity of every frame (what the exhaustive baseline and the
    /// benchmark precompute).
    pub fn all(&mut self, window: usize) -> Result<Vec<f64>, SamplerError> {
        (0..self.cache.len())
            .map(|i| self.window_similarity(i, window))
            .collect()
    }
}

impl<F: FrameSource> WindowSimilarity for HistogramSimilarity<F> {
    fn window_similarity(&mut self, position: usize, window: usize) -> Result<f64, SamplerError> {
        let len = self.cache.len();
        if position >= len {
            return Err(SamplerError::FrameOutOfRange { position, len });
        }
        let first = position.saturating_sub(window);
        let last = (position + window).min(len - 1);
        let centre = self.histogram(position)?.clone();
        let mut sum = 0.0;
        let mut n = 0usize;
        for j in (first..=last).filter(|&j| j != position) {
            sum += centre.intersection(self.histogram(j)?);
            n += 1;
        }
        // A one-frame video has no neighbours: treat it as dissimilar (narrowest kernel).
        Ok(if n == 0 { 0.0 } else { sum / n as f64 })
    }
}

/// Windowed similarity over histograms computed up front, one per position. The sampler stage
/// takes each frame's histogram as the frame streams past and releases the pixels, so the
/// frame store never has to hold the whole video for SIMILARITY.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HistogramWindows(pub Vec<ColourHistogram>);

impl WindowSimilarity for HistogramWindows {
    fn window_similarity(&mut self, position: usize, window: usize) -> Result<f64, SamplerError> {
        let len = self.0.len();
        let centre = self
            .0
            .get(position)
            .ok_or(SamplerError::FrameOutOfRange { position, len })?;
        let first = position.saturating_sub(window);
        let last = (position + window).min(len - 1);
        let neighbours: Vec<f64> = (first..=last)
            .filter(|&j| j != position)
            .map(|j| centre.intersection(&self.0[j]))
            .collect();
        // Same convention as [`HistogramSimilarity`]: no neighbours = dissimilar.
        Ok(if neighbours.is_empty() {
            0.0
        } else {
            neighbours.iter().sum::<f64>() / neighbours.len() as f64
        })
    }
}

/// Frames held in memory (tests, benchmarks on decoded images).
#[derive(Debug, Clone, Default)]
pub struct MemoryFrames {
    pub frames: Vec<(u32, u32, Vec<u8>)>,
}

impl FrameSource for MemoryFrames {
    fn len(&self) -> usize {
        self.frames.len()
    }
    fn rgb(&mut self, position: usize) -> Result<(u32, u32, &[u8]), SamplerError> {
        let len = self.frames.len();
        self.frames
            .get(position)
            .map(|(w, h, d)| (*w, *h, d.as_slice()))
            .ok_or(SamplerError::FrameOutOfRange { position, len })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(rgb: [u8; 3]) -> (u32, u32, Vec<u8>) {
        (4, 4, rgb.iter().copied().cycle().take(48).collect())
    }

    #[test]
    fn intersection_bounds() {
        let a = ColourHistogram::from_rgb(4, 4, &solid([200, 10, 10]).2, 8).unwrap();
        let b = ColourHistogram::from_rgb(4, 4, &solid([10, 200, 10]).2, 8).unwrap();
        assert!((a.intersection(&a) - 1.0).abs() < 1e-12);
        assert!(a.intersection(&b).abs() < 1e-12);
    }

    #[test]
    fn window_similarity_averages_neighbours() {
        let red = solid([200, 10, 10]);
        let green = solid([10, 200, 10]);
        let frames = MemoryFrames {
            frames: vec![red.clone(), red.clone(), green.clone(), red.clone(), red],
        };
        let mut sim = HistogramSimilarity::new(frames, 8);
        // Frame 1, r = 1: neighbours 0 (same) and 2 (different) -> 0.5.
        assert!((sim.window_similarity(1, 1).unwrap() - 0.5).abs() < 1e-12);
        // Frame 2 differs from all of its neighbours.
        assert!(sim.window_similarity(2, 3).unwrap().abs() < 1e-12);
        // Frame 0, r = 3: neighbours 1, 2, 3 -> 2/3.
        assert!((sim.window_similarity(0, 3).unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert!(sim.window_similarity(5, 3).is_err());
    }

    #[test]
    fn precomputed_histograms_match_lazy_ones() {
        let frames = vec![
            solid([200, 10, 10]),
            solid([200, 10, 10]),
            solid([10, 200, 10]),
            solid([200, 10, 10]),
        ];
        let hists: Vec<ColourHistogram> = frames
            .iter()
            .map(|(w, h, d)| ColourHistogram::from_rgb(*w, *h, d, 8).unwrap())
            .collect();
        let mut lazy = HistogramSimilarity::new(MemoryFrames { frames }, 8);
        let mut pre = HistogramWindows(hists);
        for i in 0..4 {
            for r in [1, 3] {
                let a = lazy.window_similarity(i, r).unwrap();
                let b = pre.window_similarity(i, r).unwrap();
                assert!((a - b).abs() < 1e-12, "{i} {r}: {a} vs {b}");
            }
        }
        assert!(pre.window_similarity(4, 3).is_err());
        assert_eq!(
            HistogramWindows(vec![pre.0[0].clone()])
                .window_similarity(0, 3)
                .unwrap(),
            0.0
        );
    }

    #[test]
    fn bad_frames_are_errors() {
        assert!(ColourHistogram::from_rgb(4, 4, &[0; 10], 8).is_err());
        assert!(ColourHistogram::from_rgb(0, 4, &[], 8).is_err());
    }
}
