//! `smrun bench align`: per-scene alignment, refinement and fusion against ground truth.
//! The verb loads scenes and supplies a matcher; this module does the rest and returns the
//! JSON report.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::time::Instant;

use nalgebra::Isometry3;
use serde::Serialize;
use sm_memory::MemoryObject;
use sm_messages::CameraIntrinsics;

use sm_align::bridge::{bridge_unaligned, Bridge, BridgeParams, Bridging};
use sm_align::camera::DepthView;
use sm_align::error::{AlignError, PairFailure};
use sm_align::keyframes::{align_keyframes, symmetric, AlignSettings, KeyFrameSet, Method};
use sm_align::metrics::{align_poses, camera_centre_ate, count_accuracy, match_objects, median};
use sm_align::objects::{FrameObjects, ObservedObject};
use sm_align::oracle::{oracle_matches, OracleFrame};
use sm_align::pairwise::{align_pair, FrameView, PairAlignment, PairParams, PixelMatch};
use sm_align::pose_graph::{PoseGraphParams, PoseGraphReport};
use sm_align::tree::{align_sequential, Alignment, MstParams};
use sm_align::view_check::ViewCheckParams;
use sm_refine::fusion::{fuse_objects, FusionParams};
use sm_refine::refine::{refine_geometry, RefineParams};

/// One key frame of a benchmark scene.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchFrame {
    pub index: u64,
    pub intrinsics: CameraIntrinsics,
    /// Row-major metres, `intrinsics.width * intrinsics.height` values.
    pub depth: Vec<f32>,
    /// RGB8 pixels, when loaded (the colour consistency check).
    pub rgb: Option<Vec<u8>>,
    /// Exact depth when the scene has it: only oracles read it (true correspondences do
    /// not depend on the sensor's noise).
    pub gt_depth: Option<Vec<f32>>,
    /// Detected objects with points in this camera.
    pub objects: Vec<ObservedObject>,
    /// Ground truth, in the same world frame as `BenchScene::gt_objects`.
    pub gt_world_from_camera: Isometry3<f64>,
}

/// One scene of the benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchScene {
    pub name: String,
    pub frames: Vec<BenchFrame>,
    /// Row-major `n x n` image-embedding cosine similarity of the key frames.
    pub similarity: Vec<f64>,
    pub gt_objects: Vec<MemoryObject>,
    /// Ordinary (non-key) frames that bridges may pass through, without objects; position
    /// `frames.len() + k` is `bridge_frames[k]`.
    pub bridge_frames: Vec<BenchFrame>,
    /// Ground-truth floor area (the room-size questions' answer), when the scene has it.
    pub gt_floor_area_m2: Option<f64>,
}

impl BenchScene {
    /// The frame at `position`: a key frame, then the bridge frames.
    pub fn frame(&self, position: usize) -> Option<&BenchFrame> {
        self.frames.get(position).or_else(|| {
            self.bridge_frames
                .get(position.checked_sub(self.frames.len())?)
        })
    }
}

/// Supplies pixel matches between two key frames of a scene (XFeat in the pipeline).
pub trait PairMatcher {
    /// Stage kind, e.g. `match.xfeat` or `matches.oracle`.
    fn name(&self) -> String;
    /// Matches between positions `a` (first pixel) and `b` (second pixel).
    fn matches(
        &mut self,
        scene: &BenchScene,
        a: usize,
        b: usize,
    ) -> Result<Vec<PixelMatch>, String>;
}

/// `matches.oracle`: correspondences from ground-truth poses and depth (see
/// [`sm_align::oracle::oracle_matches`]).
#[derive(Debug, Clone, PartialEq)]
pub struct OracleMatcher {
    pub stride_px: usize,
    pub noise_px: f64,
    pub seed: u64,
}

impl PairMatcher for OracleMatcher {
    fn name(&self) -> String {
        "matches.oracle".into()
    }

    fn matches(
        &mut self,
        scene: &BenchScene,
        a: usize,
        b: usize,
    ) -> Result<Vec<PixelMatch>, String> {
        let frame = |i: usize| -> Result<OracleFrame<'_>, String> {
            let f = scene.frame(i).ok_or_else(|| format!("no frame {i}"))?;
            Ok(OracleFrame {
                intrinsics: f.intrinsics,
                depth: DepthView::new(
                    f.intrinsics.width,
                    f.intrinsics.height,
                    f.gt_depth.as_deref().unwrap_or(&f.depth),
                )
                .map_err(|e| e.to_string())?,
                world_from_camera: f.gt_world_from_camera,
            })
        };
        let seed = self.seed ^ ((a as u64) << 32) ^ b as u64;
        Ok(oracle_matches(
            &frame(a)?,
            &frame(b)?,
            self.stride_px,
            self.noise_px,
            seed,
        ))
    }
}

/// Tuning and labels of a benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchParams {
    pub pair: PairParams,
    pub mst: MstParams,
    pub refine: Option<RefineParams>,
    pub fusion: FusionParams,
    /// Bridges for key frames the tree leaves out (needs `BenchScene::bridge_frames`).
    pub bridge: BridgeParams,
    /// Tree edges checked against the views they connect (`pairs_per_edge = 0`: off).
    pub view_check: ViewCheckParams,
    pub view_check_rounds: usize,
    /// Pose-graph refinement (`align.mst` `pose_graph = true`), run beside the stage's
    /// default (off) and reported as `mst_pose_graph_ate_m` (`iterations = 0`: not run).
    pub pose_graph: PoseGraphParams,
    /// What stood in for models, reported in the JSON (e.g. `["depth:sensor",
    /// "detect.oracle"]`).
    pub oracle: Vec<String>,
}

impl Default for BenchParams {
    fn default() -> Self {
        Self {
            pair: PairParams::default(),
            mst: MstParams::default(),
            refine: Some(RefineParams::default()),
            fusion: FusionParams::default(),
            bridge: BridgeParams::default(),
            view_check: ViewCheckParams::default(),
            view_check_rounds: sm_align::view_check::VIEW_CHECK_ROUNDS,
            pose_graph: PoseGraphParams::default(),
            oracle: Vec::new(),
        }
    }
}

/// Figures of one scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneReport {
    pub name: String,
    pub key_frames: usize,
    pub mst_ate_m: Option<f64>,
    /// The same tree refined by the pose graph before the same bridging
    /// (`pose_graph = true`; `None` when not run).
    pub mst_pose_graph_ate_m: Option<f64>,
    pub pose_graph: PoseGraphReport,
    pub sequential_ate_m: Option<f64>,
    pub mst_unaligned: Vec<u64>,
    pub sequential_unaligned: Vec<u64>,
    /// The sequential chain with the same bridges through ordinary frames as the MST (a
    /// failed consecutive pair no longer ends the chain), so that the two are compared over
    /// about the same frames.
    pub sequential_bridged_ate_m: Option<f64>,
    pub sequential_bridged_unaligned: Vec<u64>,
    /// The MST's and the bridged chain's ATE over only the key frames both aligned (and how
    /// many): each ATE above is over its own aligned frames, and a chain that left most
    /// frames out scores its few neighbours, which is no comparison.
    pub mst_ate_common_m: Option<f64>,
    pub sequential_bridged_ate_common_m: Option<f64>,
    /// The pose graph's variant on the same frames (when it ran; its frames count too).
    pub mst_pose_graph_ate_common_m: Option<f64>,
    pub common_key_frames: usize,
    /// Bridges made and the key frames they aligned (MST only).
    pub bridges: usize,
    pub bridged_key_frames: usize,
    /// Unaligned groups two bridges placed differently (left unaligned).
    pub bridges_refused: usize,
    /// Bridge hops that failed: `(frame a, frame b, reason)`.
    pub bridge_failed_hops: Vec<(u64, u64, String)>,
    /// Tree edges (frame indices) that alone joined two sub-trees and that a bridge through
    /// the ordinary frames replaced ([`sm_align::bridge::BridgeParams::check_joins`]).
    pub joins_replaced: Vec<(u64, u64)>,
    /// Each bridge hop against the ground-truth relative pose.
    pub bridge_hops: Vec<HopReport>,
    pub mst_root: u64,
    /// Distinct pairs aligned (MST and sequential together) and how many failed.
    pub pairs_aligned: usize,
    pub pairs_failed: usize,
    /// Failed pairs by reason (`too_few_matches`, `too_few_inliers`, `degenerate`,
    /// `invalid_input`).
    pub failures: BTreeMap<String, usize>,
    /// Mean pairwise alignment time (lift + RANSAC + refit), excluding matching.
    pub ms_per_pair: f64,
    pub ms_matching_per_pair: f64,
    pub recovered_objects: usize,
    pub fused_objects: usize,
    pub gt_objects: usize,
    pub object_centre_error_m: Option<f64>,
    pub objects_matched: usize,
    pub count_accuracy: f64,
    pub count_exact: usize,
    pub count_categories: usize,
    /// label -> [fused count, ground-truth count].
    pub counts: BTreeMap<String, (usize, usize)>,
    pub up_source: String,
    /// The memory's floor area against the ground truth's.
    pub floor_area_m2: Option<f64>,
    pub gt_floor_area_m2: Option<f64>,
    /// Each MST edge's measured transform against ground truth.
    pub mst_edges: Vec<EdgeReport>,
    /// MST pairs that failed: `(frame a, frame b, reason)`.
    pub mst_failed: Vec<(u64, u64, String)>,
    /// Each fused object paired with its ground truth.
    pub objects: Vec<sm_align::metrics::ObjectMatch>,
    /// Object-centre errors of matched objects, for the median over all scenes.
    #[serde(skip)]
    pub object_errors: Vec<f64>,
}

/// One bridge hop against the ground-truth relative pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HopReport {
    /// Key frame the bridge starts at, and the hop's video frames.
    pub bridge_from: u64,
    pub from: u64,
    pub to: u64,
    pub inliers: u32,
    pub rmse_m: f64,
    pub rotation_error_deg: f64,
    pub translation_error_m: f64,
}

fn hop_reports(bridges: &[Bridge], all: &[&BenchFrame], indices: &[u64]) -> Vec<HopReport> {
    let gt = |i: u64| {
        all.iter()
            .find(|f| f.index == i)
            .map(|f| f.gt_world_from_camera)
    };
    let mut out = Vec::new();
    for b in bridges {
        for h in &b.hops {
            let (Some(to), Some(from)) = (gt(h.to), gt(h.from)) else {
                continue;
            };
            let d = (to.inverse() * from).inverse() * h.to_from_from;
            out.push(HopReport {
                bridge_from: indices[b.from],
                from: h.from,
                to: h.to,
                inliers: h.inliers,
                rmse_m: h.rmse_m,
                rotation_error_deg: d.rotation.angle().to_degrees(),
                translation_error_m: d.translation.vector.norm(),
            });
        }
    }
    out
}

/// One tree edge against the ground-truth relative pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EdgeReport {
    pub a: u64,
    pub b: u64,
    pub weight: f64,
    pub inliers: u32,
    pub rmse_m: f64,
    pub rotation_error_deg: f64,
    pub translation_error_m: f64,
    /// [`sm_align::consistency::depth_consistency`] of the measured transform.
    pub depth_consistency: f64,
    pub colour_consistency: f64,
    /// What the depth ICP did to this pair (`off` when it was not asked for).
    pub icp: String,
    /// The pair's [`sm_align::pairwise::FitQuality`] and candidate count.
    pub candidates: u32,
    pub mean_chi2: f64,
    pub rotation_sigma_deg: f64,
    pub translation_sigma_m: f64,
}

fn edge_reports(
    alignment: &Alignment,
    gt: &[(u64, Isometry3<f64>)],
    views: &[FrameView],
    params: &PairParams,
    pairs: &HashMap<(usize, usize), Result<PairAlignment, PairFailure>>,
) -> Vec<EdgeReport> {
    let pose = |p: usize| gt.get(p).map(|(_, t)| *t);
    alignment
        .edges
        .iter()
        .filter_map(|e| {
            let gt_b_from_a = pose(e.b)?.inverse() * pose(e.a)?;
            let d = gt_b_from_a.inverse() * e.b_from_a;
            let c = sm_align::consistency::depth_consistency(
                views.get(e.a)?,
                views.get(e.b)?,
                &e.b_from_a,
                &params.depth_noise,
                params.consistency_stride_px,
            );
            let pair = match pairs.get(&(e.a, e.b)).or_else(|| pairs.get(&(e.b, e.a))) {
                Some(Ok(p)) => Some(p),
                _ => None,
            };
            Some(EdgeReport {
                a: alignment.frames[e.a],
                b: alignment.frames[e.b],
                weight: e.weight,
                inliers: e.inliers,
                rmse_m: e.rmse_m,
                rotation_error_deg: d.rotation.angle().to_degrees(),
                translation_error_m: d.translation.vector.norm(),
                depth_consistency: c.ratio(),
                colour_consistency: c.colour_ratio(),
                icp: pair.map_or_else(|| "unknown".into(), |p| p.icp.to_string()),
                candidates: pair.map_or(0, |p| p.candidates),
                mean_chi2: pair.map_or(f64::NAN, |p| p.fit.mean_chi2),
                rotation_sigma_deg: pair.map_or(f64::NAN, |p| p.fit.rotation_sigma_deg),
                translation_sigma_m: pair.map_or(f64::NAN, |p| p.fit.translation_sigma_m),
            })
        })
        .collect()
}

/// The `smrun bench align --json` report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlignBenchReport {
    /// Mean over scenes.
    pub mst_ate_m: Option<f64>,
    /// Mean over scenes of the tree refined by the pose graph.
    pub mst_pose_graph_ate_m: Option<f64>,
    pub sequential_ate_m: Option<f64>,
    /// Median over all matched objects of all scenes.
    pub object_centre_error_m: Option<f64>,
    /// Exact categories / categories, over all scenes.
    pub count_accuracy: Option<f64>,
    pub ms_per_pair: Option<f64>,
    /// Fraction of key frames each method aligned (each ATE is over its aligned frames
    /// only, so read the two together).
    pub mst_aligned_fraction: Option<f64>,
    /// Mean of |area - gt| / gt over scenes with both (the room-size questions' error).
    pub floor_area_rel_error: Option<f64>,
    pub sequential_aligned_fraction: Option<f64>,
    /// The sequential chain with bridges (see [`SceneReport::sequential_bridged_ate_m`]).
    pub sequential_bridged_ate_m: Option<f64>,
    pub sequential_bridged_aligned_fraction: Option<f64>,
    /// Means over the scenes with both of [`SceneReport::mst_ate_common_m`] and
    /// [`SceneReport::sequential_bridged_ate_common_m`], and the first over the second:
    /// the two methods on the same key frames.
    pub mst_ate_common_m: Option<f64>,
    pub sequential_bridged_ate_common_m: Option<f64>,
    pub mst_over_sequential_bridged_common: Option<f64>,
    /// The same for the pose graph's variant (over the scenes where it ran).
    pub mst_pose_graph_ate_common_m: Option<f64>,
    pub mst_pose_graph_over_sequential_bridged_common: Option<f64>,
    pub matcher: String,
    pub oracle: Vec<String>,
    pub scenes: Vec<SceneReport>,
}

impl AlignBenchReport {
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }
}

struct PairCache {
    results: HashMap<(usize, usize), Result<PairAlignment, PairFailure>>,
    matches: HashMap<(usize, usize), Result<Vec<PixelMatch>, String>>,
    align_s: f64,
    match_s: f64,
    computed: usize,
}

impl PairCache {
    fn matches(
        &mut self,
        scene: &BenchScene,
        m: &mut dyn PairMatcher,
        a: usize,
        b: usize,
    ) -> Result<Vec<PixelMatch>, String> {
        let (lo, hi) = (a.min(b), a.max(b));
        let t = Instant::now();
        let mut fresh = false;
        let got = self.matches.entry((lo, hi)).or_insert_with(|| {
            fresh = true;
            m.matches(scene, lo, hi)
        });
        let got = got.clone();
        if fresh {
            self.match_s += t.elapsed().as_secs_f64();
        }
        got.map(|v| {
            if a == lo {
                v
            } else {
                v.into_iter().map(|(p, q, s)| (q, p, s)).collect()
            }
        })
    }

    fn align(
        &mut self,
        scene: &BenchScene,
        m: &mut dyn PairMatcher,
        views: &[FrameView],
        params: &PairParams,
        a: usize,
        b: usize,
    ) -> Result<PairAlignment, PairFailure> {
        let (lo, hi) = (a.min(b), a.max(b));
        if !self.results.contains_key(&(lo, hi)) {
            let r = match self.matches(scene, m, lo, hi) {
                Ok(ms) => {
                    let t = Instant::now();
                    let r = align_pair(&views[lo], &views[hi], &ms, params);
                    self.align_s += t.elapsed().as_secs_f64();
                    self.computed += 1;
                    r
                }
                Err(e) => Err(PairFailure::InvalidInput(format!("matcher: {e}"))),
            };
            self.results.insert((lo, hi), r);
        }
        let r = self
            .results
            .get(&(lo, hi))
            .cloned()
            .unwrap_or_else(|| Err(PairFailure::InvalidInput("pair cache miss".into())))?;
        Ok(if a == lo {
            r
        } else {
            PairAlignment {
                b_from_a: r.b_from_a.inverse(),
                ..r
            }
        })
    }
}

/// ATE over the aligned frames; `None` when fewer than two frames were aligned (a lone
/// root would score a meaningless 0).
fn ate_of(alignment: &Alignment, gt: &[(u64, Isometry3<f64>)]) -> Option<sm_align::metrics::Ate> {
    camera_centre_ate(&alignment.aligned(), gt)
        .ok()
        .filter(|a| a.matched >= 2 || gt.len() < 2)
}

/// The ATE of each alignment over the key frames all of them aligned, and how many those
/// are (`None` when fewer than two).
fn ates_on_common(
    alignments: &[&Alignment],
    gt: &[(u64, Isometry3<f64>)],
) -> Option<(Vec<f64>, usize)> {
    let sets: Vec<HashSet<u64>> = alignments
        .iter()
        .map(|a| a.aligned().iter().map(|(f, _)| *f).collect())
        .collect();
    let first = sets.first()?;
    let common: HashSet<u64> = first
        .iter()
        .copied()
        .filter(|f| sets.iter().all(|s| s.contains(f)))
        .collect();
    let ates = alignments
        .iter()
        .map(|a| {
            let on: Vec<(u64, Isometry3<f64>)> = a
                .aligned()
                .into_iter()
                .filter(|(f, _)| common.contains(f))
                .collect();
            camera_centre_ate(&on, gt)
                .ok()
                .filter(|x| x.matched >= 2)
                .map(|x| x.rmse_m)
        })
        .collect::<Option<Vec<f64>>>()?;
    Some((ates, common.len()))
}

/// Runs one scene: MST and sequential alignment on the same key frames, refinement and
/// fusion on the MST poses, and the metrics.
pub fn run_scene(
    scene: &BenchScene,
    matcher: &mut dyn PairMatcher,
    params: &BenchParams,
) -> Result<SceneReport, AlignError> {
    let n = scene.frames.len();
    if n == 0 {
        return Err(AlignError::Empty(format!(
            "scene {} has no frames",
            scene.name
        )));
    }
    let all: Vec<&BenchFrame> = scene.frames.iter().chain(&scene.bridge_frames).collect();
    let depths: Vec<DepthView> = all
        .iter()
        .map(|f| DepthView::new(f.intrinsics.width, f.intrinsics.height, &f.depth))
        .collect::<Result<_, _>>()?;
    let boxes: Vec<Vec<[f32; 4]>> = all
        .iter()
        .map(|f| f.objects.iter().map(|o| o.bbox).collect())
        .collect();
    let labelled: Vec<Vec<([f32; 4], String)>> = all
        .iter()
        .map(|f| {
            f.objects
                .iter()
                .map(|o| (o.bbox, o.label.clone()))
                .collect()
        })
        .collect();
    let views: Vec<FrameView> = (0..all.len())
        .map(|i| FrameView {
            intrinsics: all[i].intrinsics,
            depth: depths[i],
            boxes: &boxes[i],
            rgb: all[i].rgb.as_deref(),
            labelled: &labelled[i],
        })
        .collect();
    let indices: Vec<u64> = scene.frames.iter().map(|f| f.index).collect();
    let gt: Vec<(u64, Isometry3<f64>)> = scene
        .frames
        .iter()
        .map(|f| (f.index, f.gt_world_from_camera))
        .collect();
    let mut cache = PairCache {
        results: HashMap::new(),
        matches: HashMap::new(),
        align_s: 0.0,
        match_s: 0.0,
        computed: 0,
    };
    let position: HashMap<u64, usize> = all.iter().enumerate().map(|(p, f)| (f.index, p)).collect();
    let mut available: Vec<u64> = position.keys().copied().collect();
    available.sort_unstable();
    // Aligns video frame `x` to `y` (bridges and odometry chains are in video frames).
    let align_frames = |cache: &mut PairCache, matcher: &mut dyn PairMatcher, x: u64, y: u64| match (
        position.get(&x),
        position.get(&y),
    ) {
        (Some(&a), Some(&b)) => cache.align(scene, matcher, &views, &params.pair, a, b),
        _ => Err(PairFailure::InvalidInput(format!("no frame {x} or {y}"))),
    };
    // What the `align.mst` stage runs.
    let settings = AlignSettings {
        method: Method::Mst,
        mst: params.mst.clone(),
        view_check: params.view_check.clone(),
        view_check_rounds: params.view_check_rounds,
        pose_graph: params.pose_graph.clone(),
        bridge: params.bridge.clone(),
    };
    let keys = KeyFrameSet {
        frames: &indices,
        views: &views[..n],
        similarity: &scene.similarity,
        depth_noise: &params.pair.depth_noise,
        through: &available,
    };
    let outcome = align_keyframes(&keys, &settings, |x, y| {
        Ok(align_frames(&mut cache, matcher, x, y))
    })?;
    let pose_graph = outcome.pose_graph.unwrap_or_default();
    // Bridges through the ordinary frames, for the comparisons: the tree without the pose
    // graph and the sequential chain.
    let bridge = |alignment: &mut Alignment,
                  cache: &mut PairCache,
                  matcher: &mut dyn PairMatcher|
     -> Bridging {
        bridge_unaligned(
            alignment,
            &available,
            &params.bridge,
            |a, b| symmetric(&scene.similarity, n, a, b),
            |x, y| align_frames(cache, matcher, x, y),
        )
    };
    let mut mst = outcome.tree;
    let bridging = bridge(&mut mst, &mut cache, matcher);
    let refined = outcome.alignment;
    let refined_ate = if params.pose_graph.iterations > 0 {
        ate_of(&refined, &gt)
    } else {
        None
    };
    let bridges = bridging.bridges;
    let seq = align_sequential(&indices, &scene.similarity, |a, b| {
        cache.align(scene, matcher, &views, &params.pair, a, b)
    })?;
    let mst_ate = ate_of(&mst, &gt);
    let seq_ate = ate_of(&seq, &gt);
    let mut seq_bridged = seq.clone();
    bridge(&mut seq_bridged, &mut cache, matcher);
    let seq_bridged_ate = ate_of(&seq_bridged, &gt);
    // Refinement, fusion and the object figures take the poses the stage would output: the
    // pose graph's when it ran (`align.mst` `pose_graph`), else the tree's. The pose graph's
    // variant also joins the same-frames comparison then.
    let (output, output_ate, compared): (&Alignment, _, Vec<&Alignment>) = match refined_ate {
        Some(ate) => (&refined, Some(ate), vec![&mst, &seq_bridged, &refined]),
        None => (&mst, mst_ate, vec![&mst, &seq_bridged]),
    };
    let common = ates_on_common(&compared, &gt);

    let mut frames: Vec<FrameObjects> = (0..n)
        .map(|i| FrameObjects {
            index: indices[i],
            intrinsics: scene.frames[i].intrinsics,
            depth: depths[i],
            root_from_camera: output.root_from_camera[i],
            objects: scene.frames[i].objects.clone(),
        })
        .collect();
    let recoveries = match &params.refine {
        Some(rp) => refine_geometry(&mut frames, rp, |s, t| {
            cache.matches(scene, matcher, s, t).ok()
        }),
        None => Vec::new(),
    };
    let fusion = fuse_objects(&frames, &params.fusion)?;
    let memory = fusion.to_memory(indices[mst.root], "bench.align");
    let map_alignment = output_ate.and_then(|_| align_poses(&output.aligned(), &gt).ok());
    let (errors, matched) = match map_alignment {
        Some(gt_from_root) => {
            let gt_from_memory = gt_from_root * fusion.levelling.world_from_root.inverse();
            let m = match_objects(&memory.objects, &scene.gt_objects, &gt_from_memory);
            (m.iter().map(|x| x.error_m).collect::<Vec<_>>(), m)
        }
        None => (Vec::new(), Vec::new()),
    };
    let counts = count_accuracy(&memory.objects, &scene.gt_objects);
    let failed = cache.results.values().filter(|r| r.is_err()).count();
    let mut failures: BTreeMap<String, usize> = BTreeMap::new();
    for r in cache.results.values() {
        if let Err(f) = r {
            *failures.entry(f.kind().to_string()).or_default() += 1;
        }
    }
    Ok(SceneReport {
        name: scene.name.clone(),
        key_frames: n,
        mst_ate_m: mst_ate.map(|a| a.rmse_m),
        mst_pose_graph_ate_m: refined_ate.map(|a| a.rmse_m),
        pose_graph,
        sequential_ate_m: seq_ate.map(|a| a.rmse_m),
        mst_unaligned: mst.poses().unaligned,
        sequential_unaligned: seq.poses().unaligned,
        sequential_bridged_ate_m: seq_bridged_ate.map(|a| a.rmse_m),
        sequential_bridged_unaligned: seq_bridged.poses().unaligned,
        mst_ate_common_m: common.as_ref().map(|c| c.0[0]),
        sequential_bridged_ate_common_m: common.as_ref().map(|c| c.0[1]),
        mst_pose_graph_ate_common_m: common.as_ref().and_then(|c| c.0.get(2).copied()),
        common_key_frames: common.as_ref().map_or(0, |c| c.1),
        bridges: bridges.len(),
        bridged_key_frames: bridges.iter().map(|b| b.aligned.len()).sum(),
        bridges_refused: bridging.refused,
        bridge_failed_hops: bridging
            .failed_hops
            .iter()
            .map(|(a, b, f)| (*a, *b, f.to_string()))
            .collect(),
        joins_replaced: bridging
            .joins_replaced
            .iter()
            .map(|&(a, b)| (indices[a], indices[b]))
            .collect(),
        bridge_hops: hop_reports(&bridges, &all, &indices),
        mst_root: indices[mst.root],
        pairs_aligned: cache.results.len(),
        pairs_failed: failed,
        failures,
        ms_per_pair: if cache.computed == 0 {
            0.0
        } else {
            1e3 * cache.align_s / cache.computed as f64
        },
        ms_matching_per_pair: if cache.matches.is_empty() {
            0.0
        } else {
            1e3 * cache.match_s / cache.matches.len() as f64
        },
        recovered_objects: recoveries.len(),
        fused_objects: memory.objects.len(),
        gt_objects: scene.gt_objects.len(),
        object_centre_error_m: median(&errors),
        objects_matched: matched.len(),
        count_accuracy: counts.accuracy,
        count_exact: counts.exact,
        count_categories: counts.categories,
        counts: counts.per_label.clone(),
        up_source: fusion.levelling.source.to_string(),
        floor_area_m2: memory.room.as_ref().and_then(|r| r.floor_area_m2),
        gt_floor_area_m2: scene.gt_floor_area_m2,
        mst_edges: edge_reports(&mst, &gt, &views, &params.pair, &cache.results),
        mst_failed: mst
            .attempts
            .iter()
            .filter_map(|t| {
                let f = t.failure.as_ref()?;
                Some((indices[t.a], indices[t.b], f.to_string()))
            })
            .collect(),
        object_errors: errors,
        objects: matched,
    })
}

fn aligned_fraction<F: Fn(&SceneReport) -> usize>(
    reports: &[SceneReport],
    unaligned: F,
) -> Option<f64> {
    let total: usize = reports.iter().map(|r| r.key_frames).sum();
    let missing: usize = reports.iter().map(unaligned).sum();
    (total > 0).then(|| (total - missing.min(total)) as f64 / total as f64)
}

/// Runs every scene and aggregates.
pub fn run_align_bench(
    scenes: &[BenchScene],
    matcher: &mut dyn PairMatcher,
    params: &BenchParams,
) -> Result<AlignBenchReport, AlignError> {
    let mut reports = Vec::with_capacity(scenes.len());
    for s in scenes {
        reports.push(run_scene(s, matcher, params)?);
    }
    Ok(aggregate(reports, matcher.name(), params.oracle.clone()))
}

/// The report over per-scene figures (means of ATE, median of all object errors, exact
/// categories over all categories).
pub fn aggregate(
    reports: Vec<SceneReport>,
    matcher: String,
    oracle: Vec<String>,
) -> AlignBenchReport {
    let mean = |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let all_errors: Vec<f64> = reports
        .iter()
        .flat_map(|r| r.object_errors.iter().copied())
        .collect();
    let exact: usize = reports.iter().map(|r| r.count_exact).sum();
    let cats: usize = reports.iter().map(|r| r.count_categories).sum();
    let both: Vec<(f64, f64)> = reports
        .iter()
        .filter_map(|r| Some((r.mst_ate_common_m?, r.sequential_bridged_ate_common_m?)))
        .collect();
    let common_mst = mean(both.iter().map(|b| b.0).collect());
    let common_seq = mean(both.iter().map(|b| b.1).collect());
    let with_graph: Vec<(f64, f64)> = reports
        .iter()
        .filter_map(|r| {
            Some((
                r.mst_pose_graph_ate_common_m?,
                r.sequential_bridged_ate_common_m?,
            ))
        })
        .collect();
    let common_graph = mean(with_graph.iter().map(|b| b.0).collect());
    let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    AlignBenchReport {
        mst_ate_m: mean(reports.iter().filter_map(|r| r.mst_ate_m).collect()),
        mst_pose_graph_ate_m: mean(
            reports
                .iter()
                .filter_map(|r| r.mst_pose_graph_ate_m)
                .collect(),
        ),
        sequential_ate_m: mean(reports.iter().filter_map(|r| r.sequential_ate_m).collect()),
        object_centre_error_m: median(&all_errors),
        count_accuracy: (cats > 0).then(|| exact as f64 / cats as f64),
        ms_per_pair: mean(reports.iter().map(|r| r.ms_per_pair).collect()),
        mst_aligned_fraction: aligned_fraction(&reports, |r| r.mst_unaligned.len()),
        floor_area_rel_error: mean(
            reports
                .iter()
                .filter_map(|r| {
                    Some((r.floor_area_m2? - r.gt_floor_area_m2?).abs() / r.gt_floor_area_m2?)
                })
                .collect(),
        ),
        sequential_aligned_fraction: aligned_fraction(&reports, |r| r.sequential_unaligned.len()),
        sequential_bridged_ate_m: mean(
            reports
                .iter()
                .filter_map(|r| r.sequential_bridged_ate_m)
                .collect(),
        ),
        sequential_bridged_aligned_fraction: aligned_fraction(&reports, |r| {
            r.sequential_bridged_unaligned.len()
        }),
        mst_ate_common_m: common_mst,
        sequential_bridged_ate_common_m: common_seq,
        mst_over_sequential_bridged_common: ratio(common_mst, common_seq),
        mst_pose_graph_ate_common_m: common_graph,
        mst_pose_graph_over_sequential_bridged_common: ratio(
            common_graph,
            mean(with_graph.iter().map(|b| b.1).collect()),
        ),
        matcher,
        oracle,
        scenes: reports,
    }
}
