//! `segment.depth`, `segment.sam` and `segment.oracle` as stages: per-object
//! `points_in_camera` for every incoming `Detections`, in arrival order. Each
//! `<id>.points.jsonl` line names its `segmenter` (so `segment.oracle` is flagged as ORACLE).
//!
//! All inputs are received together (one wait set), so neither store's queue fills up while
//! the other is waited on; a `Detections` is processed as soon as its frame's depth (and,
//! for SAM, pixels) and the camera are there, and those frames are released right after.

use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;

use anyhow::Context;
use serde::Deserialize;
use sm_graph::NodeConfig;
use sm_messages::{CameraIntrinsics, Detections, ObjectPoints};
use sm_onnx::Manifest;
use sm_runtime::{Event, Held, OutputOptions, OutputPort, PortOptions, Stage, StageContext};
use sm_scene_format::SceneDir;

use super::artefacts::{summarise_points, write_jsonl};
use super::descriptors::{SEGMENT_DEPTH, SEGMENT_ORACLE, SEGMENT_SAM};
use super::held::{depth_map, rgb_view};
use super::service::positive;
use crate::depth::OutputKind;
use crate::objects::{
    points_in_camera_for_frame, BoxMask, MaskParams, ObjectParams, StructureParams,
};
use crate::segment::{oracle_masks, Sam, SamConfig, ORACLE_KIND};

/// Initial size of an `ObjectPoints` message (grows on demand).
const POINTS_BYTES: usize = 1 << 20;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthClusterParams {
    pub min_gap_m: f64,
    pub relative_gap: f64,
    pub border_weight: f64,
    pub floor_fraction: f64,
    pub near_layer_share: f64,
    pub background_planes: bool,
    pub outlier_k: f64,
    pub stride: i64,
    pub min_points: i64,
    pub smooth_px: i64,
    pub exclusive: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SamParams {
    pub encoder: String,
    pub decoder: String,
    pub mask_threshold: f64,
    pub batch: i64,
    pub outlier_k: f64,
    pub stride: i64,
    pub min_points: i64,
    pub smooth_px: i64,
    pub exclusive: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OracleSegmentParams {
    pub scene: PathBuf,
    pub min_iou: f64,
    pub outlier_k: f64,
    pub stride: i64,
    pub min_points: i64,
    pub smooth_px: i64,
    pub exclusive: bool,
}

/// `segment.depth`: the dominant depth cluster in each box.
pub struct SegmentDepth {
    params: ObjectParams,
}

/// `segment.sam`: SAM masks from box prompts.
pub struct SegmentSam {
    params: ObjectParams,
    sam: Sam,
    batch: usize,
}

/// `segment.oracle` (ORACLE): the ground-truth instance mask of each box.
pub struct SegmentOracle {
    params: ObjectParams,
    gt: GtInstances,
}

/// The scene's instance images and labels, and how many detections matched none.
struct GtInstances {
    scene: SceneDir,
    labels: BTreeMap<u32, String>,
    min_iou: f32,
    detections: usize,
    unmatched: usize,
}

/// The shared point parameters of any segmenter's `Params`.
macro_rules! point_params {
    ($p:expr) => {
        PointParams {
            outlier_k: $p.outlier_k,
            stride: $p.stride,
            min_points: $p.min_points,
            smooth_px: $p.smooth_px,
            exclusive: $p.exclusive,
        }
    };
}

/// The point parameters every segmenter shares, as the graph gave them.
struct PointParams {
    outlier_k: f64,
    stride: i64,
    min_points: i64,
    smooth_px: i64,
    exclusive: bool,
}

fn object_params(p: PointParams, mask: MaskParams) -> anyhow::Result<ObjectParams> {
    let PointParams {
        outlier_k,
        stride,
        min_points,
        smooth_px,
        exclusive,
    } = p;
    anyhow::ensure!(
        (0..=16).contains(&smooth_px),
        "parameter smooth_px must lie in [0, 16], got {smooth_px}"
    );
    anyhow::ensure!(
        outlier_k > 0.0,
        "parameter outlier_k must be > 0, got {outlier_k}"
    );
    Ok(ObjectParams {
        mask,
        outlier_k: outlier_k as f32,
        stride: u32::try_from(positive("stride", stride)?)
            .context("parameter stride is too large")?,
        min_points: positive("min_points", min_points)?,
        smooth_px: smooth_px as u32,
        exclusive,
    })
}

impl Stage for SegmentDepth {
    type Params = DepthClusterParams;

    fn new(p: DepthClusterParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        for (name, v) in [
            ("min_gap_m", p.min_gap_m),
            ("relative_gap", p.relative_gap),
            ("border_weight", p.border_weight),
            ("floor_fraction", p.floor_fraction),
            ("near_layer_share", p.near_layer_share),
        ] {
            anyhow::ensure!(
                v.is_finite() && v >= 0.0,
                "parameter {name} must be >= 0, got {v}"
            );
        }
        let mask = MaskParams {
            min_gap_m: p.min_gap_m as f32,
            relative_gap: p.relative_gap as f32,
            border_weight: p.border_weight as f32,
            floor_fraction: p.floor_fraction as f32,
            near_layer_share: p.near_layer_share as f32,
            structure: p.background_planes.then(StructureParams::default),
        };
        Ok(SegmentDepth {
            params: object_params(point_params!(p), mask)?,
        })
    }

    fn port_options(&self) -> PortOptions {
        points_options()
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        run_segment(ctx, &mut Masker::DepthCluster, &self.params)
    }
}

impl Stage for SegmentSam {
    type Params = SamParams;

    fn new(p: SamParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        let batch = positive("batch", p.batch)?;
        let manifest = Manifest::discover()?;
        let config = SamConfig {
            encoder: p.encoder.clone(),
            decoder: p.decoder.clone(),
            mask_threshold: p.mask_threshold as f32,
            batch_size: batch,
        };
        let sam = Sam::load(&manifest, config).with_context(|| {
            format!(
                "segment.sam needs a user-supplied SAM/MobileSAM export: add manifest entries `{}` \
                 (image encoder) and `{}` (box-prompt decoder) to {}",
                p.encoder,
                p.decoder,
                manifest.dir.join("manifest.toml").display()
            )
        })?;
        Ok(SegmentSam {
            params: object_params(point_params!(p), MaskParams::default())?,
            sam,
            batch,
        })
    }

    fn port_options(&self) -> PortOptions {
        points_options()
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut masker = Masker::Sam {
            sam: &mut self.sam,
            batch: self.batch,
        };
        run_segment(ctx, &mut masker, &self.params)
    }
}

impl Stage for SegmentOracle {
    type Params = OracleSegmentParams;

    fn new(p: OracleSegmentParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(
            p.min_iou > 0.0 && p.min_iou <= 1.0,
            "parameter min_iou must lie in (0, 1], got {}",
            p.min_iou
        );
        let scene = SceneDir::open(&p.scene)
            .with_context(|| format!("opening scene {}", p.scene.display()))?;
        let objects = scene.objects()?.with_context(|| {
            format!(
                "scene {} has no gt/objects.json: {ORACLE_KIND} needs a rendered scene",
                p.scene.display()
            )
        })?;
        let labels = objects.iter().map(|o| (o.id, o.label.clone())).collect();
        tracing::warn!(
            "ORACLE segmenter: masks come from the ground-truth instance masks of {} ({ORACLE_KIND})",
            p.scene.display()
        );
        Ok(SegmentOracle {
            params: object_params(point_params!(p), MaskParams::default())?,
            gt: GtInstances {
                scene,
                labels,
                min_iou: p.min_iou as f32,
                detections: 0,
                unmatched: 0,
            },
        })
    }

    fn port_options(&self) -> PortOptions {
        points_options()
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        run_segment(ctx, &mut Masker::Oracle(&mut self.gt), &self.params)?;
        tracing::info!(
            "{} of {} detections matched no ground-truth instance (IoU < {}) and got no points",
            self.gt.unmatched,
            self.gt.detections,
            self.gt.min_iou
        );
        Ok(())
    }
}

impl GtInstances {
    /// The ground-truth masks of one frame's detections, in detection order (empty for a
    /// detection that matches no instance). `depth_size` is the frame's depth resolution,
    /// which the instance image must share for its pixels to name the same rays.
    fn masks(
        &mut self,
        d: &Detections,
        depth_size: Option<(u32, u32)>,
    ) -> anyhow::Result<Vec<BoxMask>> {
        if d.detections.is_empty() {
            return Ok(Vec::new());
        }
        let cam = self.scene.camera();
        let (width, height) = (cam.width, cam.height);
        if let Some((w, h)) = depth_size {
            anyhow::ensure!(
                (w, h) == (width, height),
                "depth of frame {} is {w}x{h} but the scene's instance images are {width}x{height}: \
                 is `scene` the scene the frames come from?",
                d.index
            );
        }
        let index = usize::try_from(d.index).context("frame index out of range")?;
        let ids = self
            .scene
            .instances(index)?
            .with_context(|| format!("the scene has no gt/instances/{index:06}.png"))?;
        let found = oracle_masks(
            &ids,
            width,
            height,
            &self.labels,
            &d.detections,
            self.min_iou,
        )
        .with_context(|| format!("ground-truth masks of frame {}", d.index))?;
        let unmatched = found.iter().filter(|m| m.instance.is_none()).count();
        if unmatched > 0 {
            tracing::debug!(
                "frame {}: {unmatched} of {} detections match no ground-truth instance",
                d.index,
                d.detections.len()
            );
        }
        self.detections += d.detections.len();
        self.unmatched += unmatched;
        Ok(found.into_iter().map(|m| m.mask).collect())
    }
}

fn points_options() -> PortOptions {
    PortOptions::default().output(
        "points",
        OutputOptions {
            initial_max_len: POINTS_BYTES,
            ..Default::default()
        },
    )
}

/// Where the masks come from.
enum Masker<'a> {
    DepthCluster,
    Sam { sam: &'a mut Sam, batch: usize },
    Oracle(&'a mut GtInstances),
}

impl Masker<'_> {
    fn needs_pixels(&self) -> bool {
        matches!(self, Masker::Sam { .. })
    }

    fn batch(&self) -> usize {
        match self {
            Masker::DepthCluster | Masker::Oracle(_) => 1,
            Masker::Sam { batch, .. } => *batch,
        }
    }

    /// The stage kind, written into every points summary.
    fn kind(&self) -> &'static str {
        match self {
            Masker::DepthCluster => SEGMENT_DEPTH.kind,
            Masker::Sam { .. } => SEGMENT_SAM.kind,
            Masker::Oracle(_) => SEGMENT_ORACLE.kind,
        }
    }
}

/// What the stage has received and not processed yet.
struct State {
    camera: Option<CameraIntrinsics>,
    pending: VecDeque<Detections>,
    depth: Held,
    frames: Held,
    summaries: Vec<serde_json::Value>,
}

/// Which stores have ended.
#[derive(Clone, Copy)]
struct Ended {
    depth: bool,
    frames: bool,
}

fn run_segment(
    ctx: &mut StageContext,
    masker: &mut Masker<'_>,
    params: &ObjectParams,
) -> anyhow::Result<()> {
    if masker.needs_pixels() && !ctx.has_input("frames") {
        // The error a required input gives.
        ctx.input("frames")?;
    }
    // The camera first, to its end: it is one message that its producer sends (and may
    // wait to see consumed) before anything else.
    let mut camera_in = ctx.input("camera")?;
    let mut camera = None;
    while let Some(m) = camera_in.recv()? {
        camera = Some(m.meta().context("decoding the camera")?);
    }
    drop(camera_in);
    // Frames, when wired but unused, are dropped as they arrive so the source never waits.
    let mut events = ctx.events(&["detections", "depth", "frames"])?;
    let mut out = ctx.output("points")?;
    let mut state = State {
        camera,
        pending: VecDeque::new(),
        depth: ctx.held("depth"),
        frames: ctx.held("frames"),
        summaries: Vec::new(),
    };
    while let Some(event) = events.recv()? {
        if let Event::Input { port, message: m } = event {
            match port {
                "detections" => state
                    .pending
                    .push_back(m.meta().context("decoding Detections")?),
                "depth" => {
                    state.depth.insert(m);
                }
                _ => {
                    if masker.needs_pixels() && state.frames.insert_frame(m) {
                        events.close("frames");
                    }
                }
            }
        }
        let ended = Ended {
            depth: !events.is_open("depth"),
            frames: !events.is_open("frames"),
        };
        process_ready(&mut state, ended, false, masker, params, &mut out)?;
    }
    let ended = Ended {
        depth: true,
        frames: true,
    };
    process_ready(&mut state, ended, true, masker, params, &mut out)?;
    drop(state.depth);
    drop(state.frames);
    out.close()?;
    let n = state.summaries.len();
    let path = write_jsonl(
        ctx.out_dir(),
        &format!("{}.points.jsonl", ctx.id()),
        &state.summaries,
    )?;
    tracing::info!("object points of {n} frames -> {}", path.display());
    Ok(())
}

/// True when everything `d` needs has arrived (or can no longer arrive).
fn is_ready(state: &State, d: &Detections, ended: Ended, pixels: bool) -> bool {
    (state.depth.contains(d.index) || ended.depth || state.depth.was_released(d.index))
        && (!pixels
            || state.frames.contains(d.index)
            || ended.frames
            || state.frames.was_released(d.index))
}

/// Processes pending detections from the front while they are ready, `batch` at a time
/// (fewer only at the end).
fn process_ready(
    state: &mut State,
    ended: Ended,
    last: bool,
    masker: &mut Masker<'_>,
    params: &ObjectParams,
    out: &mut OutputPort,
) -> anyhow::Result<()> {
    loop {
        let ready = state
            .pending
            .iter()
            .take_while(|d| is_ready(state, d, ended, masker.needs_pixels()))
            .count();
        let batch = masker.batch();
        if ready == 0 || (ready < batch && !last) {
            return Ok(());
        }
        let take: Vec<Detections> = state.pending.drain(..ready.min(batch)).collect();
        // A bounded store may have let them go: bring them back.
        for d in &take {
            state.depth.fetch(d.index)?;
            if masker.needs_pixels() {
                state.frames.fetch(d.index)?;
            }
        }
        let camera = state
            .camera
            .context("the camera input ended without intrinsics")?;
        let masks = masks_for(state, &take, masker)?;
        for (i, d) in take.iter().enumerate() {
            let (mut meta, points) = points_of(
                state,
                d,
                masks.as_ref().map(|m| m[i].as_slice()),
                &camera,
                params,
            )?;
            meta.source = masker.kind().to_string();
            out.send_with_f32(&meta, points.len() * 3, |buf| {
                for (dst, p) in buf.chunks_exact_mut(3).zip(&points) {
                    dst.copy_from_slice(p);
                }
            })?;
            let summary = summarise_points(&meta, &points, &d.source, d.detections.len());
            let mut line = serde_json::to_value(summary)?;
            line["segmenter"] = masker.kind().into();
            state.summaries.push(line);
            state.depth.release(d.index);
            state.frames.release(d.index);
        }
    }
}

/// SAM or ground-truth masks of a batch (`None` for the depth cluster, which works per box
/// later).
fn masks_for(
    state: &State,
    batch: &[Detections],
    masker: &mut Masker<'_>,
) -> anyhow::Result<Option<Vec<Vec<BoxMask>>>> {
    let sam = match masker {
        Masker::DepthCluster => return Ok(None),
        Masker::Oracle(gt) => {
            let masks = batch
                .iter()
                .map(|d| {
                    let size = match state.depth.get(d.index) {
                        Some(m) => {
                            let h: sm_messages::Depth =
                                m.meta().context("decoding a Depth header")?;
                            Some((h.width, h.height))
                        }
                        None => None,
                    };
                    gt.masks(d, size)
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            return Ok(Some(masks));
        }
        Masker::Sam { sam, .. } => sam,
    };
    let views = batch
        .iter()
        .map(|d| {
            state
                .frames
                .get(d.index)
                .with_context(|| {
                    frame_missing("pixels", d.index, state.frames.was_released(d.index))
                })
                .and_then(rgb_view)
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let boxes: Vec<Vec<[f32; 4]>> = batch
        .iter()
        .map(|d| d.detections.iter().map(|x| x.bbox).collect())
        .collect();
    Ok(Some(sam.segment(&views, &boxes)?))
}

fn frame_missing(what: &str, index: u64, released: bool) -> String {
    if released {
        format!("{what} of frame {index} were already used: Detections for one frame arrived twice")
    } else {
        format!("no {what} for frame {index} arrived")
    }
}

fn points_of(
    state: &State,
    d: &Detections,
    masks: Option<&[BoxMask]>,
    camera: &CameraIntrinsics,
    params: &ObjectParams,
) -> anyhow::Result<(ObjectPoints, Vec<[f32; 3]>)> {
    let Some(m) = state.depth.get(d.index) else {
        anyhow::ensure!(
            !state.depth.was_released(d.index),
            frame_missing("depth", d.index, true)
        );
        tracing::warn!(
            "no depth for frame {}: publishing it without object points",
            d.index
        );
        return Ok((
            ObjectPoints {
                source: String::new(),
                index: d.index,
                objects: Vec::new(),
            },
            Vec::new(),
        ));
    };
    let map = depth_map(m)?;
    anyhow::ensure!(
        map.kind == OutputKind::Metric,
        "depth of frame {} is not metric: wire a metric depth (the sensor, or depth.model with a metric cue)",
        d.index
    );
    Ok(points_in_camera_for_frame(
        d.index,
        &d.detections,
        masks,
        &map,
        camera,
        params,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `SEGMENT_ORACLE`'s defaults as smrun hands them to the stage, plus `extra`.
    fn oracle_params(extra: &[(&str, serde_json::Value)]) -> serde_json::Value {
        super::super::test_defaults(&SEGMENT_ORACLE, extra)
    }

    fn node_config() -> NodeConfig {
        serde_json::from_value(serde_json::json!({
            "run_id": "t", "graph": "g", "id": "segment", "kind": SEGMENT_ORACLE.kind,
            "params": {}, "inputs": {}, "outputs": {}, "out_dir": "/tmp",
            "iceoryx_prefix": "iox2_t_",
        }))
        .expect("node config")
    }

    #[test]
    fn the_oracle_segmenter_is_labelled_and_its_defaults_decode() {
        assert!(SEGMENT_ORACLE.kind.ends_with(".oracle"));
        assert_eq!(SEGMENT_ORACLE.kind, ORACLE_KIND);
        assert!(SEGMENT_ORACLE.doc.starts_with("ORACLE"));
        // `scene` has no default: the graph (or `--input`) must name the rendered scene.
        assert!(serde_json::from_value::<OracleSegmentParams>(oracle_params(&[])).is_err());
        let p: OracleSegmentParams =
            serde_json::from_value(oracle_params(&[("scene", "/s".into())])).expect("decode");
        let lib = ObjectParams::default();
        assert_eq!(p.scene.to_str(), Some("/s"));
        assert_eq!(p.min_iou, 0.5);
        assert_eq!(p.outlier_k as f32, lib.outlier_k);
        assert_eq!(p.stride as u32, lib.stride);
        assert_eq!(p.min_points as usize, lib.min_points);
        assert_eq!(p.smooth_px as u32, lib.smooth_px);
        assert_eq!(p.exclusive, lib.exclusive);
    }

    #[test]
    fn a_bad_min_iou_or_a_scene_without_ground_truth_is_refused() {
        let new = |extra: &[(&str, serde_json::Value)]| {
            let p: OracleSegmentParams =
                serde_json::from_value(oracle_params(extra)).expect("decode");
            match <SegmentOracle as Stage>::new(p, &node_config()) {
                Ok(_) => panic!("segment.oracle started"),
                Err(e) => format!("{e:#}"),
            }
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let scene = dir.path().to_string_lossy().into_owned();
        let err = new(&[("scene", scene.clone().into()), ("min_iou", 0.0.into())]);
        assert!(err.contains("min_iou"), "{err}");
        let err = new(&[("scene", scene.into())]);
        assert!(err.contains("scene"), "{err}");
    }

    #[test]
    fn a_smoothing_radius_out_of_range_is_refused_by_its_exact_text() {
        let new = |v: i64| {
            let raw = super::super::test_defaults(&SEGMENT_DEPTH, &[("smooth_px", v.into())]);
            let p: DepthClusterParams = serde_json::from_value(raw).expect("decode");
            <SegmentDepth as Stage>::new(p, &node_config()).map(|s| s.params.smooth_px)
        };
        assert_eq!(new(0).expect("0 is raw depth"), 0);
        assert_eq!(new(16).expect("16 is the largest"), 16);
        for bad in [-1, 17] {
            let err = new(bad).err().map(|e| format!("{e:#}"));
            assert_eq!(
                err.as_deref(),
                Some(format!("parameter smooth_px must lie in [0, 16], got {bad}").as_str())
            );
        }
    }
}
