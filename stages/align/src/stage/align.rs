//! `align.mst` and `align.sequential`: every input is gathered to end-of-stream, the key
//! frames of the last revision are aligned (pairs matched lazily, each frame's features
//! once), and `Poses` and `Tree` are published and written to `poses.json`, `tree.json`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use serde::Deserialize;
use serde_json::json;
use sm_graph::NodeConfig;
use sm_messages::{CameraIntrinsics, Detections, Frame, Grounding, KeyFrames, Similarity};
use sm_runtime::{Event, Held, Stage, StageContext};

use crate::bridge::BridgeParams;
use crate::error::{AlignError, PairFailure};
use crate::icp::IcpParams;
use crate::kabsch::to_mat4;
use crate::keyframes::{align_keyframes, AlignSettings, KeyFrameSet, Method};
use crate::pairwise::{align_pair, task_boxes, DepthNoise, FrameView, MatchRegion, PairParams};
use crate::pose_graph::PoseGraphParams;
use crate::reprojection::ReprojectionParams;
use crate::tree::{Alignment, MstParams};
use crate::view_check::{ViewCheckParams, VIEW_CHECK_ROUNDS};
use sm_stage_kit::held::{depth_header, depth_view, rgb_image};
use sm_stage_kit::matcher::{MatcherParams, StageMatcher};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignParams {
    pub matcher: String,
    pub scene: PathBuf,
    pub top_k: i64,
    pub min_cosine: f64,
    pub detection_threshold: f64,
    pub min_matches: i64,
    pub min_inliers: i64,
    pub min_inlier_ratio: f64,
    pub inlier_sigmas: f64,
    pub pixel_sigma_px: f64,
    pub max_iterations: i64,
    pub match_region: String,
    pub require_both_in_boxes: bool,
    pub fallback_to_all_matches: bool,
    pub box_margin_px: f64,
    pub reprojection: bool,
    pub icp: bool,
    pub icp_refuse_below: f64,
    pub depth_window: i64,
    pub depth_window_noise: f64,
    pub min_depth_consistency: f64,
    pub min_colour_consistency: f64,
    pub min_label_consistency: f64,
    /// `align.mst` only.
    pub min_similarity: Option<f64>,
    /// `align.mst` only.
    pub verify_triangles: Option<i64>,
    /// `align.mst` only.
    pub verify_links: Option<i64>,
    /// `align.mst` only.
    pub defer_rotation_sigma: Option<f64>,
    /// `align.mst` only.
    pub bridge_gap_s: Option<f64>,
    /// `align.mst` only.
    pub odometry_span_s: Option<f64>,
    /// `align.mst` only.
    pub bridge_verify_hops: Option<bool>,
    /// `align.mst` only.
    pub view_check: Option<i64>,
    /// `align.mst` only.
    pub view_check_colour: Option<f64>,
    /// `align.mst` only.
    pub view_check_share: Option<f64>,
    /// `align.mst` only.
    pub view_check_rounds: Option<i64>,
    /// `align.mst` only.
    pub view_check_lookahead: Option<i64>,
    /// `align.mst` only.
    pub pose_graph: Option<bool>,
    /// `align.mst` only.
    pub odometry: Option<bool>,
    /// `align.mst` only.
    pub chain_rotation_sigma: Option<f64>,
}

struct Aligner {
    matcher: StageMatcher,
    pair: PairParams,
    /// Bridges and odometry chains in `settings.bridge` are in frames, set from
    /// `bridge_gap_s` and `odometry_span_s` once the frame rate is known.
    settings: AlignSettings,
    /// How far in time a bridge (and an odometry chain) may reach; turned into
    /// `bridge.max_gap_frames` at the video's frame rate once the frames arrive.
    bridge_gap_s: f64,
    /// How far in time an odometry chain may reach; `bridge.max_odometry_frames` likewise.
    odometry_span_s: f64,
}

pub struct AlignMst(Aligner);
pub struct AlignSequential(Aligner);

fn count(name: &str, v: i64) -> anyhow::Result<usize> {
    anyhow::ensure!(v >= 1, "parameter {name} must be >= 1, got {v}");
    usize::try_from(v).with_context(|| format!("parameter {name} is too large"))
}

/// The library's pair parameters from the stage's (range-checked).
fn pair_params(p: &AlignParams) -> anyhow::Result<PairParams> {
    for (name, v) in [
        ("min_inlier_ratio", p.min_inlier_ratio),
        ("inlier_sigmas", p.inlier_sigmas),
        ("pixel_sigma_px", p.pixel_sigma_px),
        ("box_margin_px", p.box_margin_px),
        ("min_depth_consistency", p.min_depth_consistency),
        ("min_colour_consistency", p.min_colour_consistency),
        ("min_label_consistency", p.min_label_consistency),
        ("icp_refuse_below", p.icp_refuse_below),
    ] {
        anyhow::ensure!(
            v.is_finite() && v >= 0.0,
            "parameter {name} must be >= 0, got {v}"
        );
    }
    anyhow::ensure!(
        (0..=16).contains(&p.depth_window),
        "parameter depth_window must be 0 to 16 pixels, got {}",
        p.depth_window
    );
    anyhow::ensure!(
        p.depth_window_noise.is_finite()
            && p.depth_window_noise > 0.0
            && p.depth_window_noise <= 1.0,
        "parameter depth_window_noise must be in (0, 1], got {}",
        p.depth_window_noise
    );
    Ok(PairParams {
        min_matches: count("min_matches", p.min_matches)?,
        depth_window_px: p.depth_window as usize,
        depth_window_noise: p.depth_window_noise,
        min_inliers: count("min_inliers", p.min_inliers)?,
        min_inlier_ratio: p.min_inlier_ratio,
        inlier_sigmas: p.inlier_sigmas,
        pixel_sigma_px: (p.pixel_sigma_px > 0.0).then_some(p.pixel_sigma_px),
        max_iterations: count("max_iterations", p.max_iterations)?,
        match_region: MatchRegion::parse(&p.match_region).ok_or_else(|| {
            anyhow::anyhow!(
                "parameter match_region must be \"boxes\" or \"image\", got {:?}",
                p.match_region
            )
        })?,
        require_both_in_boxes: p.require_both_in_boxes,
        fallback_to_all_matches: p.fallback_to_all_matches,
        box_margin_px: p.box_margin_px as f32,
        reprojection: p.reprojection.then(ReprojectionParams::default),
        icp: p.icp.then(|| IcpParams {
            refuse_below_support: p.icp_refuse_below,
            ..IcpParams::default()
        }),
        min_depth_consistency: p.min_depth_consistency,
        min_colour_consistency: p.min_colour_consistency,
        min_label_consistency: p.min_label_consistency,
        ..PairParams::default()
    })
}

/// The view check's parameters and rounds (`align.mst`; off when `view_check` is absent).
fn view_check_params(p: &AlignParams) -> anyhow::Result<(ViewCheckParams, usize)> {
    let d = ViewCheckParams::default();
    let count = |name: &str, v: Option<i64>, default: usize| match v {
        Some(v) => usize::try_from(v)
            .map_err(|_| anyhow::anyhow!("parameter {name} must be >= 0, got {v}")),
        None => Ok(default),
    };
    let share = |name: &str, v: Option<f64>, default: f64| match v {
        Some(v) if (0.0..=1.0).contains(&v) => Ok(v),
        Some(v) => Err(anyhow::anyhow!(
            "parameter {name} must lie in [0, 1], got {v}"
        )),
        None => Ok(default),
    };
    let check = ViewCheckParams {
        pairs_per_edge: count("view_check", p.view_check, 0)?,
        min_colour_ratio: share("view_check_colour", p.view_check_colour, d.min_colour_ratio)?,
        min_disagreeing_share: share(
            "view_check_share",
            p.view_check_share,
            d.min_disagreeing_share,
        )?,
        lookahead: count("view_check_lookahead", p.view_check_lookahead, d.lookahead)?,
        ..d
    };
    let rounds = count("view_check_rounds", p.view_check_rounds, VIEW_CHECK_ROUNDS)?;
    Ok((check, rounds))
}

impl Aligner {
    /// `service`: input `matches` is wired.
    fn new(p: AlignParams, method: Method, service: bool) -> anyhow::Result<Self> {
        let pair = pair_params(&p)?;
        let verify_triangles = match p.verify_triangles {
            Some(v) => usize::try_from(v)
                .map_err(|_| anyhow::anyhow!("parameter verify_triangles must be >= 0, got {v}"))?,
            None => 0,
        };
        let verify_links = match p.verify_links {
            Some(v) => usize::try_from(v)
                .map_err(|_| anyhow::anyhow!("parameter verify_links must be >= 0, got {v}"))?,
            None => 0,
        };
        let defer_rotation_sigma_deg = match p.defer_rotation_sigma {
            Some(v) => crate::tree::defer_rotation_sigma_from_deg(v).ok_or_else(|| {
                anyhow::anyhow!("parameter defer_rotation_sigma must be >= 0 degrees, got {v}")
            })?,
            None => f64::INFINITY,
        };
        let mst = MstParams {
            min_similarity: p.min_similarity.unwrap_or(f64::NEG_INFINITY),
            verify_triangles,
            verify_links,
            defer_rotation_sigma_deg,
            ..MstParams::default()
        };
        let bridge_gap_s = p.bridge_gap_s.unwrap_or(0.0);
        anyhow::ensure!(
            bridge_gap_s.is_finite() && bridge_gap_s >= 0.0,
            "parameter bridge_gap_s must be >= 0 seconds, got {bridge_gap_s}"
        );
        let odometry_span_s = p.odometry_span_s.unwrap_or(0.0);
        anyhow::ensure!(
            odometry_span_s.is_finite() && odometry_span_s >= 0.0,
            "parameter odometry_span_s must be >= 0 seconds, got {odometry_span_s}"
        );
        let bridge = match p.bridge_gap_s {
            Some(_) => BridgeParams {
                verify_hops: p
                    .bridge_verify_hops
                    .unwrap_or(BridgeParams::default().verify_hops),
                ..BridgeParams::default()
            },
            None => BridgeParams::off(),
        };
        let (view_check, view_check_rounds) = view_check_params(&p)?;
        let pose_graph = PoseGraphParams {
            iterations: if p.pose_graph.unwrap_or(false) {
                PoseGraphParams::default().iterations
            } else {
                0
            },
            odometry: p.odometry.unwrap_or(false),
            chain_rotation_sigma_factor: match p.chain_rotation_sigma {
                Some(k) if !(k.is_finite() && k >= 0.0) => {
                    anyhow::bail!("parameter chain_rotation_sigma must be >= 0, got {k}")
                }
                Some(k) => k,
                None => PoseGraphParams::default().chain_rotation_sigma_factor,
            },
            ..PoseGraphParams::default()
        };
        let matcher = StageMatcher::load(&MatcherParams {
            service,
            matcher: p.matcher,
            scene: p.scene,
            top_k: p.top_k,
            min_cosine: p.min_cosine,
            detection_threshold: p.detection_threshold,
        })?;
        Ok(Self {
            matcher,
            pair,
            settings: AlignSettings {
                method,
                mst,
                view_check,
                view_check_rounds,
                pose_graph,
                bridge,
            },
            bridge_gap_s,
            odometry_span_s,
        })
    }

    fn kind(&self) -> &'static str {
        match self.settings.method {
            Method::Mst => "align.mst",
            Method::Sequential => "align.sequential",
        }
    }
}

impl Stage for AlignMst {
    type Params = AlignParams;
    fn new(p: AlignParams, config: &NodeConfig) -> anyhow::Result<Self> {
        let service = config.inputs.contains_key("matches");
        Ok(AlignMst(Aligner::new(p, Method::Mst, service)?))
    }
    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        run_align(ctx, &mut self.0)
    }
}

impl Stage for AlignSequential {
    type Params = AlignParams;
    fn new(p: AlignParams, config: &NodeConfig) -> anyhow::Result<Self> {
        let service = config.inputs.contains_key("matches");
        Ok(AlignSequential(Aligner::new(
            p,
            Method::Sequential,
            service,
        )?))
    }
    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        run_align(ctx, &mut self.0)
    }
}

/// Everything the inputs delivered.
#[derive(Default)]
struct Gathered {
    frames: Held,
    depth: Held,
    camera: Option<CameraIntrinsics>,
    keyframes: Option<KeyFrames>,
    detections: BTreeMap<u64, Detections>,
    similarity: Option<Similarity>,
    grounding: Option<Grounding>,
}

fn gather(ctx: &mut StageContext) -> anyhow::Result<Gathered> {
    let mut events = ctx.events(&[
        "frames",
        "depth",
        "camera",
        "keyframes",
        "detections",
        "similarity",
        "grounding",
    ])?;
    let mut g = Gathered {
        frames: ctx.held("frames"),
        depth: ctx.held("depth"),
        ..Gathered::default()
    };
    while let Some(event) = events.recv()? {
        let Event::Input { port, message: m } = event else {
            continue;
        };
        match port {
            "frames" => {
                g.frames.insert(m);
            }
            "depth" => {
                g.depth.insert(m);
            }
            "camera" => g.camera = Some(m.meta().context("decoding the camera")?),
            "keyframes" => g.keyframes = Some(m.meta().context("decoding KeyFrames")?),
            "detections" => {
                let d: Detections = m.meta().context("decoding Detections")?;
                g.detections.insert(d.index, d);
            }
            "similarity" => g.similarity = Some(m.meta().context("decoding Similarity")?),
            _ => g.grounding = Some(m.meta().context("decoding Grounding")?),
        }
    }
    Ok(g)
}

/// The similarity of `frames` (in that order) taken out of a `Similarity` message.
fn similarity_of(s: &Similarity, frames: &[u64]) -> anyhow::Result<Vec<f64>> {
    let n = s.indices.len();
    anyhow::ensure!(
        s.matrix.len() == n * n,
        "similarity matrix has {} values for {n} frames",
        s.matrix.len()
    );
    let pos: BTreeMap<u64, usize> = s.indices.iter().enumerate().map(|(p, &i)| (i, p)).collect();
    let at: Vec<usize> = frames
        .iter()
        .map(|i| {
            pos.get(i)
                .copied()
                .with_context(|| format!("the similarity has no row for key frame {i}"))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut out = Vec::with_capacity(frames.len() * frames.len());
    for &r in &at {
        for &c in &at {
            out.push(s.matrix[r * n + c]);
        }
    }
    Ok(out)
}

/// `bridge_gap_s`'s default: 40 frames of a rendered walk at its usual 5 fps (one frame
/// per 20 cm of walking), the reach the bridges were measured with.
#[cfg(test)]
const BRIDGE_GAP_S: f64 = 8.0;

/// The video's frame rate from the held frames' timestamps: the median of index steps per
/// second between consecutive held frames (`None` with fewer than two, or a clock that
/// does not advance).
fn frame_rate(frames: &Held) -> anyhow::Result<Option<f64>> {
    let mut stamps = Vec::new();
    for i in frames.indices() {
        if let Some(m) = frames.get(i) {
            let f: Frame = m.meta().context("decoding a Frame header")?;
            stamps.push((f.index, f.timestamp_ns));
        }
    }
    Ok(median_rate(&stamps))
}

/// Frames per second from `(index, timestamp_ns)` pairs in index order.
pub(crate) fn median_rate(stamps: &[(u64, u64)]) -> Option<f64> {
    let mut rates: Vec<f64> = stamps
        .windows(2)
        .filter(|w| w[1].1 > w[0].1 && w[1].0 > w[0].0)
        .map(|w| (w[1].0 - w[0].0) as f64 / ((w[1].1 - w[0].1) as f64 * 1e-9))
        .collect();
    rates.sort_by(f64::total_cmp);
    rates.get(rates.len() / 2).copied()
}

/// A reach in seconds as a number of frames at `fps` (at least one when the reach is on).
pub(crate) fn gap_frames(seconds: f64, fps: f64) -> u64 {
    if seconds <= 0.0 {
        return 0;
    }
    ((seconds * fps).round() as u64).max(1)
}

fn run_align(ctx: &mut StageContext, a: &mut Aligner) -> anyhow::Result<()> {
    let mut poses_out = ctx.output("poses")?;
    let mut tree_out = ctx.output("tree")?;
    a.matcher.connect(ctx)?;
    let mut g = gather(ctx)?;
    let camera = g.camera.context("no camera arrived on input `camera`")?;
    let keyframes = g
        .keyframes
        .as_ref()
        .context("no key frames arrived on input `keyframes`")?;
    let targets: BTreeSet<u64> = keyframes.indices.iter().copied().collect();
    // A bounded store: the key frames come back and stay, copied out of its window; bridges
    // and odometry chains use the ordinary frames still held.
    g.frames.pin(&targets)?;
    g.depth.pin(&targets)?;
    if g.frames.is_bounded() {
        tracing::info!(
            "bounded frame store: {} key frames copied, {} ordinary frames held for bridges",
            g.frames.pinned(),
            g.depth.count().saturating_sub(g.depth.pinned())
        );
    }
    if a.bridge_gap_s > 0.0 || a.odometry_span_s > 0.0 {
        let fps = frame_rate(&g.frames)?;
        a.settings.bridge.max_gap_frames = fps.map_or(0, |f| gap_frames(a.bridge_gap_s, f));
        a.settings.bridge.max_odometry_frames = fps.map_or(0, |f| gap_frames(a.odometry_span_s, f));
        tracing::debug!(
            "bridges reach {} frames ({} s), odometry chains {} frames ({} s), at {fps:?} fps",
            a.settings.bridge.max_gap_frames,
            a.bridge_gap_s,
            a.settings.bridge.max_odometry_frames,
            a.odometry_span_s
        );
    } else {
        a.settings.bridge.max_gap_frames = 0;
        a.settings.bridge.max_odometry_frames = 0;
    }
    // Ordinary frames stay held (in shared memory, not copied) until bridging and the
    // odometry chains are done.
    if a.settings.bridge.max_gap_frames == 0 && a.settings.bridge.max_odometry_frames == 0 {
        g.frames.release_all_but(&targets);
        g.depth.release_all_but(&targets);
    }
    // Key frames without depth cannot be lifted to 3D: reported, never guessed.
    let (frames, missing): (Vec<u64>, Vec<u64>) = targets
        .iter()
        .partition(|i| g.depth.get(**i).is_some() && g.frames.get(**i).is_some());
    if !missing.is_empty() {
        tracing::warn!("key frames without depth or pixels, left out: {missing:?}");
    }
    anyhow::ensure!(
        !targets.is_empty(),
        "the key frame selection arrived empty (the sampler chose no key frame: did the detector find no target object?); nothing to align"
    );
    anyhow::ensure!(
        !frames.is_empty(),
        "none of the {} key frames ({:?}) has both pixels and depth in the stores: the source sent no depth for them (an RGB-only input needs a depth model, graphs/paper-rgb.toml)",
        targets.len(),
        targets
    );
    let similarity = similarity_of(
        g.similarity
            .as_ref()
            .context("no similarity arrived on input `similarity`")?,
        &frames,
    )?;
    let grounding = g.grounding.clone().unwrap_or(Grounding {
        targets: Vec::new(),
        cues: Vec::new(),
    });
    let boxes: Vec<Vec<[f32; 4]>> = frames
        .iter()
        .map(|i| {
            g.detections
                .get(i)
                .map(|d| task_boxes(d, &grounding))
                .unwrap_or_default()
        })
        .collect();
    let labelled: Vec<Vec<([f32; 4], String)>> = frames
        .iter()
        .map(|i| {
            g.detections
                .get(i)
                .map(|d| {
                    d.detections
                        .iter()
                        .map(|x| (x.bbox, x.label.clone()))
                        .collect()
                })
                .unwrap_or_default()
        })
        .collect();
    let mut depth_sources = BTreeSet::new();
    let mut views = Vec::with_capacity(frames.len());
    for (k, &i) in frames.iter().enumerate() {
        let m = g.depth.get(i).context("depth vanished")?;
        depth_sources.insert(depth_header(m)?.source);
        views.push(FrameView {
            intrinsics: camera,
            depth: depth_view(m, &camera)?,
            boxes: &boxes[k],
            rgb: g.frames.get(i).map(|m| m.blob()),
            labelled: &labelled[k],
        });
    }
    let frames_held = &g.frames;
    let mut pair = a.pair.clone();
    // The most cautious error model among the depth sources present.
    pair.depth_noise = depth_sources
        .iter()
        .map(|s| DepthNoise::for_source(s))
        .max_by(|x, y| x.sigma(3.0).total_cmp(&y.sigma(3.0)))
        .unwrap_or(DepthNoise::MONOCULAR);
    let mut align_s = 0.0;
    let mut match_s = 0.0;
    let mut pairs = 0usize;
    let image_of = |i: u64| -> Result<sm_vision::RgbImage, AlignError> {
        let m = frames_held
            .get(i)
            .ok_or_else(|| AlignError::InvalidInput(format!("frame {i} is not held")))?;
        rgb_image(m).map_err(|e| AlignError::InvalidInput(format!("{e:#}")))
    };
    let matcher = &mut a.matcher;
    let key_position: BTreeMap<u64, usize> =
        frames.iter().enumerate().map(|(p, &i)| (i, p)).collect();
    let no_boxes: Vec<[f32; 4]> = Vec::new();
    let no_labels: Vec<([f32; 4], String)> = Vec::new();
    let depth_held = &g.depth;
    // A key frame's view, or an ordinary frame's (no boxes: a bridge hop uses all matches).
    let view_of = |i: u64| -> Result<FrameView, PairFailure> {
        if let Some(&p) = key_position.get(&i) {
            return Ok(views[p]);
        }
        let m = depth_held
            .get(i)
            .ok_or_else(|| PairFailure::InvalidInput(format!("frame {i} has no depth")))?;
        Ok(FrameView {
            intrinsics: camera,
            depth: depth_view(m, &camera)
                .map_err(|e| PairFailure::InvalidInput(format!("{e:#}")))?,
            boxes: &no_boxes,
            rgb: frames_held.get(i).map(|m| m.blob()),
            labelled: &no_labels,
        })
    };
    // Ordinary frames with both pixels and depth can carry a bridge or an odometry chain.
    let mut through: Vec<u64> = g
        .depth
        .indices()
        .filter(|&i| g.frames.get(i).is_some())
        .collect();
    through.sort_unstable();
    let keys = KeyFrameSet {
        frames: &frames,
        views: &views,
        similarity: &similarity,
        depth_noise: &pair.depth_noise,
        through: &through,
    };
    // `y_from_x` of video frames x and y; a matcher error is fatal, a pair that does not
    // align is not.
    let outcome = align_keyframes(&keys, &a.settings, |x, y| {
        let t = Instant::now();
        let m = matcher.matches(x, y, &camera, image_of)?;
        match_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let r = view_of(x).and_then(|vx| align_pair(&vx, &view_of(y)?, &m, &pair));
        align_s += t.elapsed().as_secs_f64();
        pairs += 1;
        Ok(r)
    })
    .context("matching key frames")?;
    a.matcher.disconnect();
    let (alignment, pose_graph, bridging) =
        (outcome.alignment, outcome.pose_graph, outcome.bridging);
    let bridges = bridging.bridges;
    let mut poses = alignment.poses();
    poses.unaligned.extend(&missing);
    poses.unaligned.sort_unstable();
    let tree = alignment.tree();
    poses_out.send(&poses)?;
    poses_out.close()?;
    tree_out.send(&tree)?;
    tree_out.close()?;
    drop(g);
    let matcher_kind = a.matcher.kind();
    let oracle: Vec<&str> = a
        .matcher
        .is_oracle()
        .then_some(matcher_kind)
        .into_iter()
        .collect();
    let timing = json!({
        "pose_graph": pose_graph,
        "pairs": pairs,
        "ms_matching_per_pair": if pairs == 0 { 0.0 } else { 1e3 * match_s / pairs as f64 },
        "ms_align_per_pair": if pairs == 0 { 0.0 } else { 1e3 * align_s / pairs as f64 },
    });
    let f = |p: usize| alignment.frames[p];
    let bridges_json: Vec<serde_json::Value> = bridges
        .iter()
        .map(|b| {
            json!({
                "from": f(b.from), "to": f(b.to), "chain": b.chain,
                "min_inliers": b.min_inliers, "max_rmse_m": b.max_rmse_m,
                "aligned": b.aligned.iter().map(|&p| f(p)).collect::<Vec<_>>(),
            })
        })
        .collect();
    write_artefacts(
        ctx,
        a.kind(),
        matcher_kind,
        &oracle,
        &alignment,
        &poses,
        &depth_sources,
        timing,
        (
            bridges_json,
            bridging.refused,
            bridging
                .failed_hops
                .iter()
                .map(|(a, b, f)| json!({ "a": a, "b": b, "failure": f.kind(), "reason": f.to_string() }))
                .collect(),
        ),
    )?;
    tracing::info!(
        "{}: {} of {} key frames aligned to root {} ({} pairs, {} bridges, matcher {})",
        a.kind(),
        poses.poses.len(),
        targets.len(),
        poses.root,
        pairs,
        bridges.len(),
        matcher_kind
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn write_artefacts(
    ctx: &StageContext,
    method: &str,
    matcher: &str,
    oracle: &[&str],
    alignment: &Alignment,
    poses: &sm_messages::Poses,
    depth_sources: &BTreeSet<String>,
    timing: serde_json::Value,
    (bridges, bridges_refused, failed_hops): (
        Vec<serde_json::Value>,
        usize,
        Vec<serde_json::Value>,
    ),
) -> anyhow::Result<()> {
    let poses_json = json!({
        "method": method,
        "matcher": matcher,
        "oracle": oracle,
        "depth": depth_sources,
        "root": poses.root,
        "poses": alignment
            .aligned()
            .iter()
            .map(|(i, t)| json!({ "frame": i, "root_from_camera": to_mat4(t) }))
            .collect::<Vec<_>>(),
        "unaligned": poses.unaligned,
    });
    let f = |p: usize| alignment.frames[p];
    let tree_json = json!({
        "method": method,
        "matcher": matcher,
        "oracle": oracle,
        "root": f(alignment.root),
        "edges": alignment.edges.iter().map(|e| json!({
            "a": f(e.a), "b": f(e.b), "weight": e.weight,
            "inliers": e.inliers, "rmse_m": e.rmse_m,
            "b_from_a": to_mat4(&e.b_from_a),
        })).collect::<Vec<_>>(),
        "attempts": alignment.attempts.iter().map(|t| json!({
            "a": f(t.a), "b": f(t.b), "weight": t.weight,
            "ok": t.failure.is_none(),
            "failure": t.failure.as_ref().map(|x| x.kind()),
            "reason": t.failure.as_ref().map(|x| x.to_string()),
        })).collect::<Vec<_>>(),
        "bridges": bridges,
        "bridges_refused": bridges_refused,
        "bridge_failed_hops": failed_hops,
        "timing": timing,
    });
    for (name, v) in [("poses.json", poses_json), ("tree.json", tree_json)] {
        let path = ctx.out_dir().join(name);
        std::fs::write(&path, serde_json::to_vec_pretty(&v)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage::descriptors::{defaults, ALIGN_MST, ALIGN_SEQUENTIAL};

    #[test]
    fn the_bridge_reach_in_seconds_is_the_same_walk_at_any_frame_rate() {
        let at = |fps: f64| -> Vec<(u64, u64)> {
            (0..10)
                .map(|i| (i, (i as f64 / fps * 1e9) as u64))
                .collect()
        };
        for fps in [10.0, 15.0, 30.0] {
            let rate = median_rate(&at(fps)).unwrap();
            assert!((rate - fps).abs() < 1e-6, "{rate} vs {fps}");
            assert_eq!(gap_frames(2.0, rate), (2.0 * fps) as u64);
        }
        // A stride of 3 keeps the original indices and timestamps: still 30 fps.
        let strided: Vec<_> = at(30.0).into_iter().step_by(3).collect();
        assert!((median_rate(&strided).unwrap() - 30.0).abs() < 1e-6);
        // A jump between two fragments of a walk does not move the median.
        let mut jump = at(30.0);
        jump.push((10, 80_000_000_000));
        assert!((median_rate(&jump).unwrap() - 30.0).abs() < 1e-6);
        assert_eq!(median_rate(&at(30.0)[..1]), None);
        assert_eq!(gap_frames(0.0, 30.0), 0);
        assert_eq!(gap_frames(0.01, 30.0), 1);
    }

    #[test]
    fn descriptor_defaults_are_the_library_defaults() {
        for d in [ALIGN_MST, ALIGN_SEQUENTIAL] {
            let p: AlignParams = serde_json::from_value(defaults(&d)).unwrap();
            assert_eq!(
                pair_params(&p).unwrap(),
                PairParams::default(),
                "{}",
                d.kind
            );
            assert_eq!(p.matcher, "xfeat");
        }
        let p: AlignParams = serde_json::from_value(defaults(&ALIGN_MST)).unwrap();
        assert_eq!(p.min_similarity, Some(-1.0));
        assert_eq!(p.bridge_gap_s, Some(BRIDGE_GAP_S));
        assert_eq!(
            p.view_check,
            Some(ViewCheckParams::default().pairs_per_edge as i64)
        );
        // On by default, with the odometry chains (docs/RESULTS.md: alignment).
        assert_eq!(p.pose_graph, Some(true));
        assert_eq!(p.odometry, Some(true));
        assert_eq!(
            p.chain_rotation_sigma,
            Some(PoseGraphParams::default().chain_rotation_sigma_factor)
        );
        assert_eq!(
            p.defer_rotation_sigma,
            Some(MstParams::default().defer_rotation_sigma_deg)
        );
        for (key, text) in [
            (
                "chain_rotation_sigma",
                "parameter chain_rotation_sigma must be >= 0, got -1",
            ),
            (
                "defer_rotation_sigma",
                "parameter defer_rotation_sigma must be >= 0 degrees, got -1",
            ),
            (
                "odometry_span_s",
                "parameter odometry_span_s must be >= 0 seconds, got -1",
            ),
        ] {
            let mut v = defaults(&ALIGN_MST);
            v[key] = (-1.0).into();
            let bad: AlignParams = serde_json::from_value(v).unwrap();
            assert_eq!(
                Aligner::new(bad, Method::Mst, false)
                    .err()
                    .map(|e| e.to_string()),
                Some(text.into())
            );
        }
        let mut v = defaults(&ALIGN_MST);
        v["icp_refuse_below"] = (-0.5).into();
        let p: AlignParams = serde_json::from_value(v).unwrap();
        assert_eq!(
            pair_params(&p).unwrap_err().to_string(),
            "parameter icp_refuse_below must be >= 0, got -0.5"
        );
        for (key, value, text) in [
            (
                "depth_window",
                serde_json::json!(17),
                "parameter depth_window must be 0 to 16 pixels, got 17",
            ),
            (
                "depth_window_noise",
                serde_json::json!(0.0),
                "parameter depth_window_noise must be in (0, 1], got 0",
            ),
            (
                "match_region",
                serde_json::json!("walls"),
                "parameter match_region must be \"boxes\" or \"image\", got \"walls\"",
            ),
        ] {
            let mut v = defaults(&ALIGN_MST);
            v[key] = value;
            let p: AlignParams = serde_json::from_value(v).unwrap();
            assert_eq!(pair_params(&p).unwrap_err().to_string(), text);
        }
        let p: AlignParams = serde_json::from_value(defaults(&ALIGN_SEQUENTIAL)).unwrap();
        assert_eq!(p.min_similarity, None);
        assert_eq!(p.bridge_gap_s, None);
        assert_eq!(p.view_check, None);
        assert_eq!(p.pose_graph, None);
        assert_eq!(p.odometry, None);
    }

    #[test]
    fn view_check_parameters_are_the_library_defaults_and_refused_out_of_range_by_name() {
        let (check, rounds) = view_check_params(
            &serde_json::from_value::<AlignParams>(defaults(&ALIGN_MST)).unwrap(),
        )
        .unwrap();
        assert_eq!(check, ViewCheckParams::default());
        assert_eq!(rounds, VIEW_CHECK_ROUNDS);
        let with = |key: &str, value: serde_json::Value| {
            let mut v = defaults(&ALIGN_MST);
            v[key] = value;
            let p: AlignParams = serde_json::from_value(v).unwrap();
            view_check_params(&p).map(|_| ()).unwrap_err().to_string()
        };
        assert_eq!(
            with("view_check_colour", 1.2.into()),
            "parameter view_check_colour must lie in [0, 1], got 1.2"
        );
        assert_eq!(
            with("view_check_share", (-0.5).into()),
            "parameter view_check_share must lie in [0, 1], got -0.5"
        );
        assert_eq!(
            with("view_check_lookahead", (-1).into()),
            "parameter view_check_lookahead must be >= 0, got -1"
        );
        assert_eq!(
            with("view_check_rounds", (-1).into()),
            "parameter view_check_rounds must be >= 0, got -1"
        );
    }

    #[test]
    fn bad_pair_params_are_rejected() {
        let mut v = defaults(&ALIGN_MST);
        v["min_inliers"] = serde_json::json!(0);
        let p: AlignParams = serde_json::from_value(v).unwrap();
        assert!(pair_params(&p)
            .unwrap_err()
            .to_string()
            .contains("min_inliers"));
    }

    #[test]
    fn similarity_is_reordered_to_the_key_frames() {
        let s = Similarity {
            indices: vec![10, 20, 30],
            matrix: vec![1.0, 0.2, 0.3, 0.2, 1.0, 0.6, 0.3, 0.6, 1.0],
        };
        assert_eq!(
            similarity_of(&s, &[30, 10]).unwrap(),
            vec![1.0, 0.3, 0.3, 1.0]
        );
        assert!(similarity_of(&s, &[40]).is_err());
    }
}
