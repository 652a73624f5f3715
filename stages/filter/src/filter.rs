//! `filter.redundant`: the hierarchical near-duplicate filter of Section 3.1.
//!
//! Per frame: FAST corners + BRIEF descriptors (cheap) matched against the previous frame give
//! the keypoint motion; a frame is a *candidate scene change* when too few keypoints track
//! (a cut, a new view) or the motion accumulated since the last kept frame exceeds a
//! threshold. Only candidates pay for SSIM against the last kept frame; a candidate is kept
//! when that SSIM is below the duplicate threshold. Everything else is a near-duplicate.

use std::time::Instant;

use serde::Serialize;
use sm_messages::FrameSet;

use crate::features::{brief, fast_corners, match_mutual, Descriptor, Keypoint, PATCH_RADIUS};
use crate::gray::Gray;
use crate::ssim::ssim;
use crate::FilterError;

/// Thresholds of the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterParams {
    /// Longer side of the working greyscale image.
    pub max_side: u32,
    /// FAST intensity threshold.
    pub fast_threshold: u8,
    pub max_keypoints: usize,
    /// BRIEF matches farther than this (of 256 bits) are rejected.
    pub max_hamming: u32,
    /// Fewer tracked keypoints than this fraction of the previous frame's: candidate.
    pub min_tracked_fraction: f64,
    /// Median keypoint motion accumulated since the last kept frame, in working-image pixels,
    /// above which the frame is a candidate.
    pub motion_px: f64,
    /// A frame with fewer keypoints than this cannot be tracked: candidate.
    pub min_keypoints: usize,
    /// Longer side of the image SSIM compares. SSIM punishes misalignment hard (a 1 px shift
    /// of a 320 px photo already gives 0.78-0.83), so it runs on a smaller image where a few
    /// pixels of camera motion stay "similar" (1 px: 0.96-0.98, 3 px: 0.75-0.89, 8 px:
    /// 0.38-0.55 at 80 px, measured on data/images).
    pub ssim_side: u32,
    /// Candidates whose SSIM to the last kept frame is below this are kept.
    pub ssim_keep_below: f64,
}

impl Default for FilterParams {
    fn default() -> Self {
        Self {
            max_side: 160,
            fast_threshold: 20,
            max_keypoints: 300,
            max_hamming: 60,
            min_tracked_fraction: 0.35,
            motion_px: 4.0,
            min_keypoints: 12,
            ssim_side: 160,
            ssim_keep_below: 0.7,
        }
    }
}

/// Keypoint motion between two frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Motion {
    pub keypoints: usize,
    pub matches: usize,
    /// Matches / keypoints of the earlier frame.
    pub tracked_fraction: f64,
    /// Median displacement of matched keypoints, working-image pixels.
    pub median_px: f64,
}

/// What the filter decided for one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Decision {
    pub index: u64,
    pub kept: bool,
    /// The motion check flagged a possible scene change.
    pub candidate: bool,
    /// SSIM to the last kept frame, when it was computed.
    pub ssim: Option<f64>,
    /// Motion from the previous frame (None for the first frame).
    pub motion: Option<Motion>,
    /// Motion accumulated since the last kept frame.
    pub accumulated_px: f64,
}

/// One frame's cheap features.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub gray: Gray,
    /// The image SSIM compares.
    pub small: Gray,
    pub keypoints: Vec<Keypoint>,
    pub descriptors: Vec<Descriptor>,
}

impl Prepared {
    pub fn new(width: u32, height: u32, rgb: &[u8], p: &FilterParams) -> Result<Self, FilterError> {
        let gray = Gray::from_rgb(width, height, rgb, p.max_side)?;
        let keypoints = fast_corners(
            &gray,
            p.fast_threshold,
            PATCH_RADIUS as usize + 1,
            p.max_keypoints,
        );
        let descriptors = brief(&gray.box_blur(2), &keypoints);
        Ok(Self {
            small: gray.shrink_to(p.ssim_side as usize),
            gray,
            keypoints,
            descriptors,
        })
    }
}

/// Keypoint motion from `a` to `b`.
pub fn motion(a: &Prepared, b: &Prepared, max_hamming: u32) -> Motion {
    let matches = match_mutual(&a.descriptors, &b.descriptors, max_hamming);
    let mut d: Vec<f64> = matches
        .iter()
        .map(|&(i, j)| {
            let (p, q) = (a.keypoints[i], b.keypoints[j]);
            ((p.x as f64 - q.x as f64).powi(2) + (p.y as f64 - q.y as f64).powi(2)).sqrt()
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let median_px = if d.is_empty() {
        f64::INFINITY
    } else {
        d[d.len() / 2]
    };
    Motion {
        keypoints: a.keypoints.len(),
        matches: matches.len(),
        tracked_fraction: if a.keypoints.is_empty() {
            0.0
        } else {
            matches.len() as f64 / a.keypoints.len() as f64
        },
        median_px,
    }
}

/// Running totals of a filter.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct FilterStats {
    pub frames: usize,
    pub kept: usize,
    pub candidates: usize,
    pub ssim_calls: usize,
    pub feature_ms: f64,
    pub ssim_ms: f64,
}

impl FilterStats {
    pub fn kept_fraction(&self) -> f64 {
        if self.frames == 0 {
            0.0
        } else {
            self.kept as f64 / self.frames as f64
        }
    }
}

/// The streaming filter: push frames in order, read the kept set.
#[derive(Debug, Clone)]
pub struct RedundancyFilter {
    pub params: FilterParams,
    previous: Option<Prepared>,
    last_kept: Option<Prepared>,
    accumulated_px: f64,
    kept: Vec<u64>,
    stats: FilterStats,
}

impl RedundancyFilter {
    pub fn new(params: FilterParams) -> Self {
        Self {
            params,
            previous: None,
            last_kept: None,
            accumulated_px: 0.0,
            kept: Vec::new(),
            stats: FilterStats::default(),
        }
    }

    /// Decides one RGB8 frame. The first frame is always kept.
    pub fn push(
        &mut self,
        index: u64,
        width: u32,
        height: u32,
        rgb: &[u8],
    ) -> Result<Decision, FilterError> {
        let t0 = Instant::now();
        let frame = Prepared::new(width, height, rgb, &self.params)?;
        let m = self
            .previous
            .as_ref()
            .map(|prev| motion(prev, &frame, self.params.max_hamming));
        self.stats.feature_ms += t0.elapsed().as_secs_f64() * 1e3;
        self.stats.frames += 1;

        let Some(kept_frame) = self.last_kept.as_ref() else {
            return Ok(self.keep(index, frame, None, m, true));
        };
        let p = &self.params;
        let (candidate, step) = match m {
            Some(m)
                if m.keypoints >= p.min_keypoints && frame.keypoints.len() >= p.min_keypoints =>
            {
                let lost = m.tracked_fraction < p.min_tracked_fraction;
                let step = if m.median_px.is_finite() {
                    m.median_px
                } else {
                    0.0
                };
                (lost || self.accumulated_px + step > p.motion_px, step)
            }
            // Too little texture to track: let SSIM decide.
            _ => (true, 0.0),
        };
        self.accumulated_px += step;
        if !candidate {
            self.previous = Some(frame);
            return Ok(Decision {
                index,
                kept: false,
                candidate: false,
                ssim: None,
                motion: m,
                accumulated_px: self.accumulated_px,
            });
        }
        self.stats.candidates += 1;
        let t1 = Instant::now();
        let s = ssim(&kept_frame.small, &frame.small)?;
        self.stats.ssim_ms += t1.elapsed().as_secs_f64() * 1e3;
        self.stats.ssim_calls += 1;
        if s < self.params.ssim_keep_below {
            Ok(self.keep(index, frame, Some(s), m, true))
        } else {
            let acc = self.accumulated_px;
            self.previous = Some(frame);
            Ok(Decision {
                index,
                kept: false,
                candidate: true,
                ssim: Some(s),
                motion: m,
                accumulated_px: acc,
            })
        }
    }

    fn keep(
        &mut self,
        index: u64,
        frame: Prepared,
        s: Option<f64>,
        m: Option<Motion>,
        candidate: bool,
    ) -> Decision {
        let acc = self.accumulated_px;
        self.accumulated_px = 0.0;
        self.kept.push(index);
        self.stats.kept += 1;
        self.last_kept = Some(frame.clone());
        self.previous = Some(frame);
        Decision {
            index,
            kept: true,
            candidate,
            ssim: s,
            motion: m,
            accumulated_px: acc,
        }
    }

    /// Indices kept so far.
    pub fn frame_set(&self) -> FrameSet {
        FrameSet {
            indices: self.kept.clone(),
            total: self.stats.frames as u64,
        }
    }

    pub fn stats(&self) -> FilterStats {
        self.stats
    }
}

/// The baseline: SSIM of every frame against the last kept one (same threshold).
pub fn ssim_every_frame(
    frames: &[(u32, u32, &[u8])],
    params: &FilterParams,
) -> Result<(Vec<u64>, f64), FilterError> {
    let t0 = Instant::now();
    let mut kept = Vec::new();
    let mut last: Option<Gray> = None;
    for (i, (w, h, rgb)) in frames.iter().enumerate() {
        let g = Gray::from_rgb(*w, *h, rgb, params.max_side)?.shrink_to(params.ssim_side as usize);
        let keep = match &last {
            None => true,
            Some(l) => ssim(l, &g)? < params.ssim_keep_below,
        };
        if keep {
            kept.push(i as u64);
            last = Some(g);
        }
    }
    Ok((kept, t0.elapsed().as_secs_f64() * 1e3))
}

/// Kept fraction and time of the hierarchical filter against SSIM on every frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FilterTimings {
    pub frames: usize,
    pub hierarchical_ms: f64,
    pub ssim_every_frame_ms: f64,
    /// `1 − hierarchical / every-frame`.
    pub time_saved_fraction: f64,
    pub hierarchical_kept_fraction: f64,
    pub ssim_every_frame_kept_fraction: f64,
    pub ssim_calls: usize,
    pub stats: FilterStats,
}

/// Runs both on the same frames (positions are the indices).
pub fn compare_timings(
    frames: &[(u32, u32, &[u8])],
    params: &FilterParams,
) -> Result<FilterTimings, FilterError> {
    let t0 = Instant::now();
    let mut f = RedundancyFilter::new(params.clone());
    for (i, (w, h, rgb)) in frames.iter().enumerate() {
        f.push(i as u64, *w, *h, rgb)?;
    }
    let hierarchical_ms = t0.elapsed().as_secs_f64() * 1e3;
    let (kept, every_ms) = ssim_every_frame(frames, params)?;
    let n = frames.len().max(1) as f64;
    let stats = f.stats();
    Ok(FilterTimings {
        frames: frames.len(),
        hierarchical_ms,
        ssim_every_frame_ms: every_ms,
        time_saved_fraction: if every_ms > 0.0 {
            1.0 - hierarchical_ms / every_ms
        } else {
            0.0
        },
        hierarchical_kept_fraction: stats.kept as f64 / n,
        ssim_every_frame_kept_fraction: kept.len() as f64 / n,
        ssim_calls: stats.ssim_calls,
        stats,
    })
}
