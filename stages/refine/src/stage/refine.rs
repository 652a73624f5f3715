//! `refine.geometry`: gathers poses, per-frame object points and depth, recovers objects a
//! frame's detector missed (matches from a frame that segmented them, computed lazily),
//! fuses objects across frames into the levelled memory, and publishes the memory and the
//! fused objects' points (`objects.json` in `OUT/`).

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use anyhow::Context;
use nalgebra::Point3;
use serde::Deserialize;
use serde_json::json;
use sm_graph::NodeConfig;
use sm_messages::{CameraIntrinsics, Detections, ObjectPoints, ObjectPointsEntry, Poses};
use sm_runtime::{Event, Held, OutputOptions, PortOptions, Stage, StageContext};

use crate::carve::CarveParams;
use crate::error::AlignError;
use crate::footprint::YawFit;
use crate::fusion::{fuse_objects, Fusion, FusionParams};
use crate::kabsch::from_mat4;
use crate::level::UpSource;
use crate::objects::{FrameObjects, ObservedObject};
use crate::refine::{refine_geometry, BoxSource, Recovery, RefineParams};
use sm_geometry::DepthNoise;
use sm_stage_kit::held::{depth_header, depth_view, rgb_image};
use sm_stage_kit::matcher::{oracle_provenance, MatcherParams, StageMatcher};

/// Initial size of the fused objects' points message (grows on demand).
const OBJECTS_BYTES: usize = 4 << 20;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefineStageParams {
    pub matcher: String,
    pub scene: PathBuf,
    pub top_k: i64,
    pub min_cosine: f64,
    pub detection_threshold: f64,
    pub refine: bool,
    pub min_inside_fraction: f64,
    pub min_visible_fraction: f64,
    pub min_refine_matches: i64,
    pub min_surface_agreement: f64,
    pub guide_border_px: f64,
    pub guide_miss_margin: i64,
    pub min_overlap: f64,
    pub merge_margin_m: f64,
    pub up: String,
    pub min_views: i64,
    pub copy_fraction: f64,
    pub drop_mostly_recovered: bool,
    pub recoveries_share_frames: bool,
    pub carve_share: f64,
    pub box_yaw: String,
    pub box_yaw_trim: f64,
    pub box_trim: f64,
    pub box_body_voxel: f64,
    pub footprint_merge: f64,
}

pub struct RefineGeometry {
    /// `None` when refinement is off (fusion needs no matches).
    matcher: Option<StageMatcher>,
    refine: Option<RefineParams>,
    fusion: FusionParams,
}

/// The library's refinement and fusion parameters from the stage's.
fn algorithm_params(p: &RefineStageParams) -> anyhow::Result<(Option<RefineParams>, FusionParams)> {
    let up = match p.up.as_str() {
        "auto" => UpSource::Auto,
        "camera_mean" => UpSource::CameraMean,
        other => anyhow::bail!("parameter up must be auto or camera_mean, got {other:?}"),
    };
    anyhow::ensure!(
        (0.0..=1.0).contains(&p.min_surface_agreement),
        "parameter min_surface_agreement must lie in [0, 1], got {}",
        p.min_surface_agreement
    );
    let refine = p.refine.then(|| RefineParams {
        min_inside_fraction: p.min_inside_fraction,
        min_visible_fraction: p.min_visible_fraction,
        min_matches: p.min_refine_matches as usize,
        min_surface_agreement: p.min_surface_agreement,
        guide_border_px: p.guide_border_px as f32,
        guide_miss_margin: p.guide_miss_margin,
        ..RefineParams::default()
    });
    anyhow::ensure!(
        p.min_views >= 1,
        "parameter min_views must be >= 1, got {}",
        p.min_views
    );
    anyhow::ensure!(
        (0.0..=1.0).contains(&p.copy_fraction),
        "parameter copy_fraction must lie in [0, 1], got {}",
        p.copy_fraction
    );
    anyhow::ensure!(
        (0.0..=1.0).contains(&p.carve_share),
        "parameter carve_share must lie in [0, 1], got {}",
        p.carve_share
    );
    anyhow::ensure!(
        (0.0..0.5).contains(&p.box_yaw_trim),
        "parameter box_yaw_trim must lie in [0, 0.5), got {}",
        p.box_yaw_trim
    );
    anyhow::ensure!(
        (0.0..0.5).contains(&p.box_trim),
        "parameter box_trim must lie in [0, 0.5), got {}",
        p.box_trim
    );
    anyhow::ensure!(
        (0.0..=0.5).contains(&p.box_body_voxel),
        "parameter box_body_voxel must lie in [0, 0.5] metres, got {}",
        p.box_body_voxel
    );
    anyhow::ensure!(
        (0.0..=1.0).contains(&p.footprint_merge),
        "parameter footprint_merge must lie in [0, 1], got {}",
        p.footprint_merge
    );
    let box_yaw = match p.box_yaw.as_str() {
        "edges" => YawFit::Edges {
            trim: p.box_yaw_trim,
        },
        "area" => YawFit::Area {
            trim: p.box_yaw_trim,
        },
        "hull" => YawFit::Hull,
        other => anyhow::bail!("parameter box_yaw must be edges, area or hull, got {other:?}"),
    };
    let fusion = FusionParams {
        footprint_merge: p.footprint_merge,
        box_yaw,
        box_trim: p.box_trim,
        box_body_voxel_m: p.box_body_voxel,
        carve: CarveParams {
            min_share: p.carve_share,
            ..CarveParams::default()
        },
        copy_fraction: p.copy_fraction,
        drop_mostly_recovered: p.drop_mostly_recovered,
        recoveries_share_frames: p.recoveries_share_frames,
        min_overlap: p.min_overlap,
        merge_margin_m: p.merge_margin_m,
        up,
        min_views: usize::try_from(p.min_views)?,
        ..FusionParams::default()
    };
    Ok((refine, fusion))
}

impl Stage for RefineGeometry {
    type Params = RefineStageParams;

    fn new(p: RefineStageParams, config: &NodeConfig) -> anyhow::Result<Self> {
        for (name, v) in [
            ("min_inside_fraction", p.min_inside_fraction),
            ("min_visible_fraction", p.min_visible_fraction),
            ("min_overlap", p.min_overlap),
            ("merge_margin_m", p.merge_margin_m),
        ] {
            anyhow::ensure!(
                v.is_finite() && v >= 0.0,
                "parameter {name} must be >= 0, got {v}"
            );
        }
        anyhow::ensure!(
            p.min_refine_matches >= 1,
            "parameter min_refine_matches must be >= 1, got {}",
            p.min_refine_matches
        );
        let (refine, fusion) = algorithm_params(&p)?;
        // Matching is only needed to refine; fusion alone never loads the model.
        let matcher = if p.refine {
            Some(StageMatcher::load(&MatcherParams {
                service: config.inputs.contains_key("matches"),
                matcher: p.matcher,
                scene: p.scene,
                top_k: p.top_k,
                min_cosine: p.min_cosine,
                detection_threshold: p.detection_threshold,
            })?)
        } else {
            None
        };
        Ok(RefineGeometry {
            matcher,
            refine,
            fusion,
        })
    }

    fn port_options(&self) -> PortOptions {
        PortOptions::default().output(
            "objects",
            OutputOptions {
                initial_max_len: OBJECTS_BYTES,
                ..Default::default()
            },
        )
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        run_refine(ctx, self)
    }
}

/// One frame's object points, copied out of the message.
struct FramePoints {
    objects: Vec<ObservedObject>,
}

#[derive(Default)]
struct Gathered {
    frames: Held,
    depth: Held,
    camera: Option<CameraIntrinsics>,
    poses: Option<Poses>,
    /// Detection sources and segmenter kinds (for the provenance).
    detection_sources: BTreeSet<String>,
    points: BTreeMap<u64, FramePoints>,
}

fn gather(ctx: &mut StageContext) -> anyhow::Result<Gathered> {
    let mut events = ctx.events(&["frames", "depth", "camera", "poses", "detections", "points"])?;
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
            "poses" => g.poses = Some(m.meta().context("decoding Poses")?),
            "detections" => {
                let d: Detections = m.meta().context("decoding Detections")?;
                g.detection_sources.insert(d.source);
            }
            _ => {
                let meta: ObjectPoints = m.meta().context("decoding ObjectPoints")?;
                if !meta.source.is_empty() {
                    // The segmenter's kind joins the provenance (an oracle must show).
                    g.detection_sources.insert(meta.source.clone());
                }
                let xyz = m.blob_f32().context("ObjectPoints points")?;
                let objects = meta
                    .objects
                    .iter()
                    .map(|e| ObservedObject::from_entry(e, xyz))
                    .collect::<Result<_, _>>()
                    .with_context(|| format!("object points of frame {}", meta.index))?;
                g.points.insert(meta.index, FramePoints { objects });
            }
        }
    }
    Ok(g)
}

fn run_refine(ctx: &mut StageContext, s: &mut RefineGeometry) -> anyhow::Result<()> {
    let mut memory_out = ctx.output("memory")?;
    let mut objects_out = ctx.output("objects")?;
    if let Some(m) = s.matcher.as_mut() {
        m.connect(ctx)?;
    }
    let mut g = gather(ctx)?;
    let camera = g.camera.context("no camera arrived on input `camera`")?;
    let poses = g
        .poses
        .take()
        .context("no poses arrived on input `poses`")?;
    let mut root_from_camera = BTreeMap::new();
    for (i, m) in &poses.poses {
        root_from_camera.insert(
            *i,
            from_mat4(m).with_context(|| format!("pose of frame {i}"))?,
        );
    }
    // The key frames: every frame with object points, posed or not (unposed ones are
    // skipped by refinement and fusion but stay visible in the artefact).
    let keys: BTreeSet<u64> = g.points.keys().copied().collect();
    g.frames.release_all_but(&keys);
    g.depth.release_all_but(&keys);
    // A bounded store: the key frames come back, copied out of its window.
    g.frames.pin(&keys)?;
    g.depth.pin(&keys)?;
    let mut depth_sources = BTreeSet::new();
    let mut frames: Vec<FrameObjects> = Vec::with_capacity(keys.len());
    let mut no_depth = Vec::new();
    for &i in &keys {
        let Some(dm) = g.depth.get(i) else {
            no_depth.push(i);
            continue;
        };
        depth_sources.insert(depth_header(dm)?.source);
        frames.push(FrameObjects {
            index: i,
            intrinsics: camera,
            depth: depth_view(dm, &camera)?,
            root_from_camera: root_from_camera.get(&i).copied(),
            objects: g
                .points
                .get(&i)
                .map(|p| p.objects.clone())
                .unwrap_or_default(),
        });
    }
    if !no_depth.is_empty() {
        tracing::warn!("key frames without depth, left out of the memory: {no_depth:?}");
    }
    anyhow::ensure!(
        frames.iter().any(|f| f.root_from_camera.is_some()),
        "no key frame with object points has a pose"
    );
    let noise = depth_sources
        .iter()
        .map(|s| DepthNoise::for_source(s))
        .max_by(|x, y| x.sigma(3.0).total_cmp(&y.sigma(3.0)))
        .unwrap_or(DepthNoise::MONOCULAR);
    let recoveries = match (&s.refine, s.matcher.as_mut()) {
        (Some(rp), Some(matcher)) => {
            let rp = RefineParams {
                depth_noise: noise,
                ..rp.clone()
            };
            let index: Vec<u64> = frames.iter().map(|f| f.index).collect();
            let fatal: RefCell<Option<AlignError>> = RefCell::new(None);
            let frames_held = &g.frames;
            let image_of = |i: u64| -> Result<sm_vision::RgbImage, AlignError> {
                let m = frames_held
                    .get(i)
                    .ok_or_else(|| AlignError::InvalidInput(format!("frame {i} is not held")))?;
                rgb_image(m).map_err(|e| AlignError::InvalidInput(format!("{e:#}")))
            };
            let r = refine_geometry(&mut frames, &rp, |a, b| {
                match matcher.matches(index[a], index[b], &camera, image_of) {
                    Ok(m) => Some(m),
                    Err(e) => {
                        fatal.borrow_mut().get_or_insert(e);
                        None
                    }
                }
            });
            if let Some(e) = fatal.into_inner() {
                return Err(anyhow::Error::new(e).context("matching key frames for refinement"));
            }
            r
        }
        _ => Vec::new(),
    };
    if let Some(m) = s.matcher.as_mut() {
        m.disconnect();
    }
    let matcher_kind = s.matcher.as_ref().map(StageMatcher::kind);
    let fusion = fuse_objects(&frames, &s.fusion).context("fusing objects")?;
    let depth_labels: Vec<String> = depth_sources.iter().map(|d| format!("depth:{d}")).collect();
    let provenance = oracle_provenance(
        g.detection_sources
            .iter()
            .map(String::as_str)
            .chain(depth_labels.iter().map(String::as_str))
            .chain(matcher_kind),
    );
    let mut memory = fusion.to_memory(poses.root, &provenance);
    memory.unplaced_frames = poses.unaligned.clone();
    memory.unplaced_frames.sort_unstable();
    let (meta, xyz) = fused_points(&fusion, &frames, poses.root);
    objects_out.send_with_f32(&meta, xyz.len(), |buf| buf.copy_from_slice(&xyz))?;
    objects_out.close()?;
    memory_out.send(&memory)?;
    memory_out.close()?;
    write_objects_json(ctx, &memory, &fusion, &recoveries, matcher_kind, &no_depth)?;
    tracing::info!(
        "{} fused objects from {} key frames ({} recovered detections), provenance {}",
        memory.objects.len(),
        frames.len(),
        recoveries.len(),
        provenance
    );
    drop(frames);
    drop(g);
    Ok(())
}

/// The fused objects' points in the memory frame as one `ObjectPoints` message; each
/// entry's `detection` is the memory object id, `bbox` the pixel box of its first-seen
/// member and `score` the mean score of its members.
fn fused_points(fusion: &Fusion, frames: &[FrameObjects], root: u64) -> (ObjectPoints, Vec<f32>) {
    let by_index: BTreeMap<u64, &FrameObjects> = frames.iter().map(|f| (f.index, f)).collect();
    let member = |(fi, oi): &(u64, usize)| by_index.get(fi).and_then(|f| f.objects.get(*oi));
    let mut entries = Vec::with_capacity(fusion.objects.len());
    let mut xyz = Vec::new();
    for (id, o) in fusion.objects.iter().enumerate() {
        let offset = (xyz.len() / 3) as u64;
        for p in &o.points_in_root {
            let q: Point3<f64> = fusion.levelling.world_from_root * p;
            xyz.extend([q.x as f32, q.y as f32, q.z as f32]);
        }
        let scores: Vec<f32> = o
            .members
            .iter()
            .filter_map(member)
            .map(|m| m.score)
            .collect();
        let score = if scores.is_empty() {
            0.0
        } else {
            scores.iter().sum::<f32>() / scores.len() as f32
        };
        let bbox = o
            .members
            .iter()
            .filter(|(fi, _)| *fi == o.first_seen_frame)
            .find_map(member)
            .map(|m| m.bbox)
            .unwrap_or([0.0; 4]);
        entries.push(ObjectPointsEntry {
            detection: id as u32,
            label: o.label.clone(),
            score,
            bbox,
            offset,
            count: o.points_in_root.len() as u64,
        });
    }
    (
        ObjectPoints {
            source: String::new(),
            index: root,
            objects: entries,
        },
        xyz,
    )
}

fn write_objects_json(
    ctx: &StageContext,
    memory: &sm_memory::Memory,
    fusion: &Fusion,
    recoveries: &[Recovery],
    matcher: Option<&str>,
    no_depth: &[u64],
) -> anyhow::Result<()> {
    let objects: Vec<_> = memory
        .objects
        .iter()
        .zip(&fusion.objects)
        .map(|(m, f)| {
            json!({
                "id": m.id,
                "label": m.label,
                "bbox": m.bbox,
                "point_count": m.point_count,
                "frames_seen": m.frames_seen,
                "first_seen_frame": m.first_seen_frame,
                "members": f.members,
                "recovered_members": f.recovered_members,
            })
        })
        .collect();
    let recovered: Vec<_> = recoveries
        .iter()
        .map(|r| {
            json!({
                "frame": r.frame,
                "from_frame": r.from_frame,
                "label": r.label,
                "bbox": r.bbox,
                "box_source": match r.box_source {
                    BoxSource::Matches => "matches",
                    BoxSource::Projection => "projection",
                },
                "mask_pixels": r.mask.len(),
            })
        })
        .collect();
    let v = json!({
        "provenance": memory.provenance,
        "matcher": matcher,
        "root_frame": memory.root_frame,
        "up_source": fusion.levelling.source,
        "world_from_root_camera": memory.world_from_root_camera,
        "objects": objects,
        "recoveries": recovered,
        "frames_without_depth": no_depth,
    });
    let path = ctx.out_dir().join("objects.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&v)?)
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage::descriptors::{defaults, REFINE_GEOMETRY};

    #[test]
    fn descriptor_defaults_are_the_library_defaults() {
        let p: RefineStageParams = serde_json::from_value(defaults(&REFINE_GEOMETRY)).unwrap();
        let (refine, fusion) = algorithm_params(&p).unwrap();
        assert_eq!(refine, Some(RefineParams::default()));
        assert_eq!(fusion, FusionParams::default());
    }

    #[test]
    fn out_of_range_fusion_parameters_are_refused_by_name() {
        let with = |key: &str, value: serde_json::Value| {
            let mut v = defaults(&REFINE_GEOMETRY);
            v[key] = value;
            let p: RefineStageParams = serde_json::from_value(v).unwrap();
            algorithm_params(&p).map(|_| ()).unwrap_err().to_string()
        };
        assert_eq!(
            with("copy_fraction", 1.5.into()),
            "parameter copy_fraction must lie in [0, 1], got 1.5"
        );
        assert_eq!(
            with("min_surface_agreement", (-0.1).into()),
            "parameter min_surface_agreement must lie in [0, 1], got -0.1"
        );
        assert_eq!(
            with("box_yaw", "diagonal".into()),
            "parameter box_yaw must be edges, area or hull, got \"diagonal\""
        );
        assert_eq!(
            with("min_views", 0.into()),
            "parameter min_views must be >= 1, got 0"
        );
        assert_eq!(
            with("carve_share", 1.2.into()),
            "parameter carve_share must lie in [0, 1], got 1.2"
        );
        assert_eq!(
            with("box_yaw_trim", 0.5.into()),
            "parameter box_yaw_trim must lie in [0, 0.5), got 0.5"
        );
        assert_eq!(
            with("box_trim", (-0.01).into()),
            "parameter box_trim must lie in [0, 0.5), got -0.01"
        );
        assert_eq!(
            with("box_body_voxel", 0.8.into()),
            "parameter box_body_voxel must lie in [0, 0.5] metres, got 0.8"
        );
        assert_eq!(
            with("footprint_merge", 1.5.into()),
            "parameter footprint_merge must lie in [0, 1], got 1.5"
        );
    }
}
