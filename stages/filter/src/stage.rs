//! `filter.redundant` as a stage: frames in stream order through [`RedundancyFilter`], the
//! kept set out as one `FrameSet`, and `OUT/filter.json`.
//!
//! Frames are read from the frame store one at a time and released right after their
//! features are taken, so the filter never pins more than one frame of the producer's pool.

use std::time::Instant;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use sm_graph::{NodeConfig, ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_messages::Frame;
use sm_runtime::{Stage, StageContext};

use crate::{FilterParams, FilterStats, RedundancyFilter};

pub const DESCRIPTOR: StageDescriptor = StageDescriptor {
    kind: "filter.redundant",
    binary: "sm-filter",
    doc: "Drops near-duplicate frames: FAST/BRIEF keypoint motion proposes scene changes, SSIM confirms",
    inputs: &[PortDecl::input("frames", "Frame", "the video (frame store), read in order")],
    outputs: &[PortDecl::output(
        "kept",
        "FrameSet",
        "indices of the frames kept, ascending",
    )],
    params: &[
        ParamDecl::new("max_side", ParamType::Int, Some("160"), "longer side of the working greyscale image").range(16.0, 4096.0),
        ParamDecl::new("fast_threshold", ParamType::Int, Some("20"), "FAST intensity threshold (0-255)").range(1.0, 255.0),
        ParamDecl::new("max_keypoints", ParamType::Int, Some("300"), "keypoints kept per frame").range(1.0, 100_000.0),
        ParamDecl::new("max_hamming", ParamType::Int, Some("60"), "BRIEF matches farther than this (of 256 bits) are rejected").range(0.0, 256.0),
        ParamDecl::new("min_tracked_fraction", ParamType::Float, Some("0.35"), "fewer tracked keypoints than this fraction: candidate scene change").range(0.0, 1.0),
        ParamDecl::new("motion_px", ParamType::Float, Some("4.0"), "median motion since the last kept frame (working pixels) that makes a candidate").min(0.0),
        ParamDecl::new("min_keypoints", ParamType::Int, Some("12"), "frames with fewer keypoints go straight to SSIM").range(0.0, 100_000.0),
        ParamDecl::new("ssim_side", ParamType::Int, Some("160"), "longer side of the image SSIM compares").range(8.0, 4096.0),
        ParamDecl::new("ssim_keep_below", ParamType::Float, Some("0.7"), "candidates with SSIM to the last kept frame below this are kept"),
    ],
};

pub const DESCRIPTORS: &[StageDescriptor] = &[DESCRIPTOR];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub max_side: i64,
    pub fast_threshold: i64,
    pub max_keypoints: i64,
    pub max_hamming: i64,
    pub min_tracked_fraction: f64,
    pub motion_px: f64,
    pub min_keypoints: i64,
    pub ssim_side: i64,
    pub ssim_keep_below: f64,
}

fn in_range(name: &str, v: i64, lo: i64, hi: i64) -> anyhow::Result<i64> {
    anyhow::ensure!(
        (lo..=hi).contains(&v),
        "parameter {name} must be in {lo}..={hi}, got {v}"
    );
    Ok(v)
}

impl Params {
    /// The library's thresholds, range-checked.
    pub fn filter_params(&self) -> anyhow::Result<FilterParams> {
        anyhow::ensure!(
            self.min_tracked_fraction.is_finite()
                && (0.0..=1.0).contains(&self.min_tracked_fraction),
            "parameter min_tracked_fraction must be in [0, 1], got {}",
            self.min_tracked_fraction
        );
        anyhow::ensure!(
            self.motion_px.is_finite() && self.motion_px >= 0.0,
            "parameter motion_px must be >= 0, got {}",
            self.motion_px
        );
        anyhow::ensure!(
            self.ssim_keep_below.is_finite(),
            "parameter ssim_keep_below must be finite"
        );
        Ok(FilterParams {
            max_side: in_range("max_side", self.max_side, 16, 4096)? as u32,
            fast_threshold: in_range("fast_threshold", self.fast_threshold, 1, 255)? as u8,
            max_keypoints: in_range("max_keypoints", self.max_keypoints, 1, 100_000)? as usize,
            max_hamming: in_range("max_hamming", self.max_hamming, 0, 256)? as u32,
            min_tracked_fraction: self.min_tracked_fraction,
            motion_px: self.motion_px,
            min_keypoints: in_range("min_keypoints", self.min_keypoints, 0, 100_000)? as usize,
            ssim_side: in_range("ssim_side", self.ssim_side, 8, 4096)? as u32,
            ssim_keep_below: self.ssim_keep_below,
        })
    }
}

/// `OUT/filter.json`.
#[derive(Debug, Serialize)]
pub struct FilterReport {
    pub frames: usize,
    pub kept: usize,
    pub kept_fraction: f64,
    pub candidates: usize,
    pub ssim_calls: usize,
    /// Feature extraction and matching on every frame.
    pub feature_ms: f64,
    /// SSIM on the candidates only.
    pub ssim_ms: f64,
    /// Wall time of the whole filter, waiting for frames included.
    pub wall_ms: f64,
    /// SSIM's cost had it run on every frame after the first: the measured mean SSIM call
    /// times `frames − 1` (an estimate; `examples/bench_filter.rs` measures it for real).
    pub ssim_every_frame_ms_estimate: f64,
    pub kept_indices: Vec<u64>,
    pub stats: FilterStats,
}

impl FilterReport {
    fn new(stats: FilterStats, kept_indices: Vec<u64>, wall_ms: f64) -> Self {
        let per_call = if stats.ssim_calls > 0 {
            stats.ssim_ms / stats.ssim_calls as f64
        } else {
            0.0
        };
        FilterReport {
            frames: stats.frames,
            kept: stats.kept,
            kept_fraction: stats.kept_fraction(),
            candidates: stats.candidates,
            ssim_calls: stats.ssim_calls,
            feature_ms: stats.feature_ms,
            ssim_ms: stats.ssim_ms,
            wall_ms,
            ssim_every_frame_ms_estimate: per_call * stats.frames.saturating_sub(1) as f64,
            kept_indices,
            stats,
        }
    }
}

/// `filter.redundant`.
pub struct Redundant {
    params: FilterParams,
}

impl Stage for Redundant {
    type Params = Params;

    fn new(p: Params, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(Redundant {
            params: p.filter_params()?,
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let start = Instant::now();
        let mut frames = ctx.frame_store_reader("frames")?;
        let mut out = ctx.output("kept")?;
        let mut filter = RedundancyFilter::new(self.params.clone());
        while let Some(index) = frames.next_index()? {
            if let Some(msg) = frames.get(index)? {
                let meta: Frame = msg
                    .meta()
                    .with_context(|| format!("frame {index}: bad Frame header"))?;
                filter
                    .push(index, meta.width, meta.height, msg.blob())
                    .with_context(|| format!("frame {index}"))?;
            }
            frames.release(index);
        }
        // The source's store waits for every reader to let go before it ends.
        drop(frames);
        let set = filter.frame_set();
        let report = FilterReport::new(
            filter.stats(),
            set.indices.clone(),
            start.elapsed().as_secs_f64() * 1e3,
        );
        let path = ctx.out_dir().join("filter.json");
        std::fs::write(&path, serde_json::to_vec_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
        tracing::info!(
            "kept {} of {} frames ({} SSIM calls)",
            report.kept,
            report.frames,
            report.ssim_calls
        );
        out.send(&set)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn defaults() -> serde_json::Value {
        sm_graph::default_params(&DESCRIPTOR).expect("descriptor defaults")
    }

    #[test]
    fn descriptor_defaults_are_the_library_defaults() {
        let p: Params = serde_json::from_value(defaults()).unwrap();
        assert_eq!(p.filter_params().unwrap(), FilterParams::default());
    }

    #[test]
    fn out_of_range_params_are_rejected() {
        let mut v = defaults();
        v["fast_threshold"] = serde_json::json!(300);
        let p: Params = serde_json::from_value(v).unwrap();
        let e = p.filter_params().unwrap_err().to_string();
        assert!(e.contains("fast_threshold"), "{e}");
    }

    #[test]
    fn report_estimates_every_frame_ssim_from_the_mean_call() {
        let stats = FilterStats {
            frames: 11,
            kept: 3,
            candidates: 4,
            ssim_calls: 4,
            feature_ms: 5.0,
            ssim_ms: 8.0,
        };
        let r = FilterReport::new(stats, vec![0, 4, 9], 20.0);
        assert!((r.ssim_every_frame_ms_estimate - 20.0).abs() < 1e-12);
        assert!((r.kept_fraction - 3.0 / 11.0).abs() < 1e-12);
    }
}
