//! `smrun bench align --scenes DIR...`: key frames spread evenly over each rendered scene,
//! XFeat matches (or the `matches.oracle`), MobileNetV2 embedding similarity (or the
//! co-visibility oracle), sensor depth and `detect.oracle` detections, then
//! [`crate::align::run_scene`] per scene and one aggregate report. Every stand-in for a model
//! is listed in the report's `oracle` field.

use std::path::PathBuf;

use sm_scene_format::SceneDir;
use sm_vision::embed::{similarity_matrix, Embedder};
use sm_vision::matching::XFeatConfig;
use sm_vision::RgbImage;

use crate::align::{
    aggregate, run_scene, AlignBenchReport, BenchParams, BenchScene, OracleMatcher, PairMatcher,
};
use crate::align_input::{load_bench_scene, load_bridge_frames, DepthChoice, SceneInputOptions};
use sm_align::error::AlignError;
use sm_align::matching::{FeatureCache, XFEAT_KIND};
use sm_align::pairwise::{DepthNoise, PixelMatch};

/// Which matcher the benchmark uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchMatcher {
    XFeat,
    Oracle,
}

/// Where the key frames' similarity comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchSimilarity {
    /// `embed.mobilenetv2` cosine, as in the pipeline.
    Embedding,
    /// `similarity.oracle`: co-visible pixel fraction from ground truth.
    Oracle,
}

/// Options of [`bench_scene_dirs`].
#[derive(Debug, Clone, PartialEq)]
pub struct DirBenchOptions {
    pub key_frames: usize,
    /// Explicit key frames (e.g. a pipeline run's `keyframes.json`) instead of even spacing.
    pub key_frame_list: Option<Vec<usize>>,
    pub matcher: BenchMatcher,
    pub similarity: BenchSimilarity,
    pub depth: DepthChoice,
    pub xfeat: XFeatConfig,
    /// `align.mst`'s triangle check ([`sm_align::tree::MstParams::verify_triangles`]).
    pub verify_triangles: usize,
    /// [`sm_align::tree::MstParams::verify_links`].
    pub verify_links: usize,
    /// [`sm_align::tree::MstParams::defer_rotation_sigma_deg`].
    pub defer_rotation_sigma_deg: f64,
    pub bridge: sm_align::bridge::BridgeParams,
    /// The view check of tree edges (`pairs_per_edge` 0 = off) and its rounds.
    pub view_check: sm_align::view_check::ViewCheckParams,
    pub view_check_rounds: usize,
    /// Dense depth refinement of each pair ([`crate::icp`]; `None`: matches only).
    pub icp: Option<sm_align::icp::IcpParams>,
    /// Pose-graph iterations (0: the tree alone).
    pub pose_graph_iterations: usize,
    /// Loop pairs aligned per key frame for the pose graph.
    pub loop_pairs_per_frame: usize,
    /// [`sm_align::pose_graph::PoseGraphParams::odometry`].
    pub odometry: bool,
    /// [`sm_align::pose_graph::PoseGraphParams::chain_rotation_sigma_factor`].
    pub chain_rotation_sigma_factor: f64,
    /// [`sm_align::pairwise::PairParams::depth_window_px`].
    pub depth_window_px: usize,
    /// [`sm_align::pairwise::PairParams::depth_window_noise`].
    pub depth_window_noise: f64,
    /// [`sm_align::pairwise::PairParams::match_region`].
    pub match_region: sm_align::pairwise::MatchRegion,
}

impl Default for DirBenchOptions {
    fn default() -> Self {
        Self {
            key_frames: 16,
            key_frame_list: None,
            matcher: BenchMatcher::XFeat,
            similarity: BenchSimilarity::Embedding,
            depth: DepthChoice::Sensor,
            xfeat: XFeatConfig::default(),
            verify_triangles: sm_align::tree::MstParams::default().verify_triangles,
            verify_links: sm_align::tree::MstParams::default().verify_links,
            defer_rotation_sigma_deg: sm_align::tree::MstParams::default().defer_rotation_sigma_deg,
            bridge: sm_align::bridge::BridgeParams::default(),
            view_check: sm_align::view_check::ViewCheckParams::default(),
            view_check_rounds: sm_align::view_check::VIEW_CHECK_ROUNDS,
            icp: sm_align::pairwise::PairParams::default().icp,
            pose_graph_iterations: sm_align::pose_graph::PoseGraphParams::default().iterations,
            loop_pairs_per_frame: sm_align::pose_graph::PoseGraphParams::default()
                .extra_pairs_per_frame,
            odometry: sm_align::pose_graph::PoseGraphParams::default().odometry,
            chain_rotation_sigma_factor: sm_align::pose_graph::PoseGraphParams::default()
                .chain_rotation_sigma_factor,
            depth_window_px: sm_align::pairwise::PairParams::default().depth_window_px,
            depth_window_noise: sm_align::pairwise::PairParams::default().depth_window_noise,
            match_region: sm_align::pairwise::PairParams::default().match_region,
        }
    }
}

/// `n` frame indices spread evenly over `len` frames, first and last included (the walks
/// end where they started, so the ends are the revisit).
pub fn uniform_key_frames(len: usize, n: usize) -> Vec<usize> {
    if len == 0 || n == 0 {
        return Vec::new();
    }
    if n == 1 {
        return vec![0];
    }
    let n = n.min(len);
    let mut v: Vec<usize> = (0..n)
        .map(|k| ((k as f64) * (len - 1) as f64 / (n - 1) as f64).round() as usize)
        .collect();
    v.dedup();
    v
}

fn scene_err(e: impl std::fmt::Display) -> AlignError {
    AlignError::InvalidInput(format!("scene: {e}"))
}

fn frame_image(dir: &SceneDir, index: u64) -> Result<RgbImage, AlignError> {
    let i = usize::try_from(index).map_err(scene_err)?;
    let img = dir.frame(i).map_err(scene_err)?;
    let (w, h) = (img.width(), img.height());
    RgbImage::new(w, h, img.into_raw()).map_err(|e| AlignError::Model(e.to_string()))
}

/// XFeat on a scene directory's frames (features once per frame).
struct XFeatScene<'a> {
    cache: &'a mut FeatureCache,
    dir: &'a SceneDir,
}

impl PairMatcher for XFeatScene<'_> {
    fn name(&self) -> String {
        XFEAT_KIND.into()
    }

    fn matches(
        &mut self,
        scene: &BenchScene,
        a: usize,
        b: usize,
    ) -> Result<Vec<PixelMatch>, String> {
        let index = |p: usize| {
            scene
                .frame(p)
                .map(|f| f.index)
                .ok_or(format!("no frame {p}"))
        };
        let (ia, ib) = (index(a)?, index(b)?);
        let dir = self.dir;
        self.cache
            .match_pair(ia, ib, |i| frame_image(dir, i))
            .map_err(|e| e.to_string())
    }
}

fn embedding_similarity(
    embedder: &mut Embedder,
    dir: &SceneDir,
    key: &[usize],
) -> Result<Vec<f64>, AlignError> {
    let images: Vec<RgbImage> = key
        .iter()
        .map(|&i| frame_image(dir, i as u64))
        .collect::<Result<_, _>>()?;
    let views: Vec<_> = images.iter().map(RgbImage::view).collect();
    let e = embedder
        .embed(&views)
        .map_err(|e| AlignError::Model(e.to_string()))?;
    let idx: Vec<u64> = key.iter().map(|&i| i as u64).collect();
    Ok(similarity_matrix(&idx, &e)
        .map_err(|e| AlignError::Model(e.to_string()))?
        .matrix)
}

/// Runs the benchmark on rendered scene directories.
pub fn bench_scene_dirs(
    dirs: &[PathBuf],
    opts: &DirBenchOptions,
) -> Result<AlignBenchReport, AlignError> {
    let mut oracle = vec![
        match opts.depth {
            DepthChoice::Sensor => "depth:sensor".to_string(),
            DepthChoice::Exact => "depth:oracle".to_string(),
        },
        "detect.oracle".to_string(),
    ];
    if opts.matcher == BenchMatcher::Oracle {
        oracle.push("matches.oracle".into());
    }
    if opts.similarity == BenchSimilarity::Oracle {
        oracle.push("similarity.oracle".into());
    }
    let mut params = BenchParams {
        oracle: oracle.clone(),
        ..BenchParams::default()
    };
    params.mst.verify_triangles = opts.verify_triangles;
    params.mst.verify_links = opts.verify_links;
    params.mst.defer_rotation_sigma_deg = opts.defer_rotation_sigma_deg;
    params.bridge = opts.bridge.clone();
    params.view_check = opts.view_check.clone();
    params.view_check_rounds = opts.view_check_rounds;
    params.pose_graph.iterations = opts.pose_graph_iterations;
    params.pose_graph.extra_pairs_per_frame = opts.loop_pairs_per_frame;
    params.pose_graph.odometry = opts.odometry;
    params.pose_graph.chain_rotation_sigma_factor = opts.chain_rotation_sigma_factor;
    let noise = match opts.depth {
        DepthChoice::Sensor => DepthNoise::for_source("sensor"),
        DepthChoice::Exact => DepthNoise::EXACT,
    };
    params.pair.depth_noise = noise;
    params.pair.icp = opts.icp.clone();
    params.pair.depth_window_px = opts.depth_window_px;
    params.pair.depth_window_noise = opts.depth_window_noise;
    params.pair.match_region = opts.match_region;
    if let Some(r) = params.refine.as_mut() {
        r.depth_noise = noise;
    }
    let mut cache = match opts.matcher {
        BenchMatcher::XFeat => Some(FeatureCache::load(opts.xfeat.clone())?),
        BenchMatcher::Oracle => None,
    };
    let mut embedder = match opts.similarity {
        BenchSimilarity::Embedding => {
            Some(Embedder::load(4).map_err(|e| AlignError::Model(e.to_string()))?)
        }
        BenchSimilarity::Oracle => None,
    };
    let input = SceneInputOptions {
        depth: opts.depth,
        ..SceneInputOptions::default()
    };
    let mut reports = Vec::with_capacity(dirs.len());
    let mut matcher_name = String::from("matches.oracle");
    for d in dirs {
        let dir = SceneDir::open(d).map_err(scene_err)?;
        let key = match &opts.key_frame_list {
            Some(list) => list.clone(),
            None => uniform_key_frames(dir.len(), opts.key_frames),
        };
        let similarity = match embedder.as_mut() {
            Some(e) => Some(embedding_similarity(e, &dir, &key)?),
            None => None,
        };
        let mut scene = load_bench_scene(&dir, &key, similarity, &input)?;
        if opts.bridge.max_gap_frames > 0 || opts.bridge.max_odometry_frames > 0 {
            let others: Vec<usize> = (0..dir.len()).filter(|i| !key.contains(i)).collect();
            scene.bridge_frames = load_bridge_frames(&dir, &others, &input)?;
        }
        let report = match cache.as_mut() {
            Some(c) => {
                c.clear();
                let mut m = XFeatScene {
                    cache: c,
                    dir: &dir,
                };
                matcher_name = m.name();
                run_scene(&scene, &mut m, &params)?
            }
            None => {
                let mut m = OracleMatcher {
                    stride_px: 8,
                    noise_px: 0.5,
                    seed: 1,
                };
                run_scene(&scene, &mut m, &params)?
            }
        };
        reports.push(report);
    }
    Ok(aggregate(reports, matcher_name, oracle))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_key_frames_include_both_ends() {
        assert_eq!(uniform_key_frames(200, 5), vec![0, 50, 100, 149, 199]);
        assert_eq!(uniform_key_frames(3, 10), vec![0, 1, 2]);
        assert_eq!(uniform_key_frames(10, 1), vec![0]);
        assert!(uniform_key_frames(0, 4).is_empty());
    }
}
