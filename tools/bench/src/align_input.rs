//! Benchmark inputs from a rendered scene directory (`sm-scene`), for `smrun bench align`.
//! Detections come from the instance masks (`detect.oracle`), poses for ATE from
//! `gt/poses.json`; depth is the simulated sensor depth unless asked otherwise.

use std::collections::{BTreeMap, BTreeSet};

use sm_memory::{MemoryObject, OrientedBox};
use sm_messages::CameraIntrinsics;
use sm_scene_format::{FramePose, SceneDir};

use crate::align::{BenchFrame, BenchScene};
use sm_align::camera::DepthView;
use sm_align::error::AlignError;
use sm_align::kabsch::from_mat4;
use sm_align::oracle::{covisibility_similarity, objects_from_instance_mask, OracleFrame};

/// Which depth the frames carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthChoice {
    /// `depth/`: the simulated sensor (noise, dropout, edge artefacts).
    Sensor,
    /// `gt/depth/`: exact depth (an oracle).
    Exact,
}

/// Options of [`load_bench_scene`].
#[derive(Debug, Clone, PartialEq)]
pub struct SceneInputOptions {
    pub depth: DepthChoice,
    /// Instances with fewer pixels in a frame are not detected there; ground-truth objects
    /// never detected in any key frame are left out of the counts.
    pub min_object_pixels: usize,
    /// Pixel stride of the co-visibility similarity oracle.
    pub similarity_stride_px: usize,
}

impl Default for SceneInputOptions {
    fn default() -> Self {
        Self {
            depth: DepthChoice::Sensor,
            min_object_pixels: 40,
            similarity_stride_px: 8,
        }
    }
}

fn scene_err(e: impl std::fmt::Display) -> AlignError {
    AlignError::InvalidInput(format!("scene: {e}"))
}

/// Loads the key frames `key_frames` (input-video indices) of a scene. `similarity` is the
/// key frames' embedding cosine matrix (row-major, in `key_frames` order); when `None`, the
/// co-visibility oracle (`similarity.oracle`) stands in for it.
pub fn load_bench_scene(
    dir: &SceneDir,
    key_frames: &[usize],
    similarity: Option<Vec<f64>>,
    opts: &SceneInputOptions,
) -> Result<BenchScene, AlignError> {
    let k = dir.camera().intrinsics();
    let poses = gt_poses(dir)?;
    let gt = dir
        .objects()
        .map_err(scene_err)?
        .ok_or_else(|| scene_err("no gt/objects.json"))?;
    let labels: BTreeMap<u32, String> = gt.iter().map(|o| (o.id, o.label.clone())).collect();
    let mut frames = Vec::with_capacity(key_frames.len());
    let mut seen: BTreeSet<u32> = BTreeSet::new();
    for &i in key_frames {
        let mut frame = load_frame(dir, i, &k, &poses, opts)?;
        let ids: Vec<u32> = dir
            .instances(i)
            .map_err(scene_err)?
            .ok_or_else(|| scene_err(format!("no gt/instances for frame {i}")))?
            .into_iter()
            .map(u32::from)
            .collect();
        let view = DepthView::new(k.width, k.height, &frame.depth)?;
        frame.objects = objects_from_instance_mask(&ids, &view, &k, opts.min_object_pixels, |id| {
            labels.get(&id).cloned()
        });
        let mut counts: BTreeMap<u32, usize> = BTreeMap::new();
        for &id in &ids {
            *counts.entry(id).or_default() += 1;
        }
        seen.extend(
            counts
                .into_iter()
                .filter(|(id, n)| *id != 0 && *n >= opts.min_object_pixels)
                .map(|(id, _)| id),
        );
        frames.push(frame);
    }
    let similarity = match similarity {
        Some(s) => s,
        None => {
            let oracle: Vec<OracleFrame> = frames
                .iter()
                .map(|f| {
                    Ok(OracleFrame {
                        intrinsics: k,
                        depth: DepthView::new(
                            k.width,
                            k.height,
                            f.gt_depth.as_deref().unwrap_or(&f.depth),
                        )?,
                        world_from_camera: f.gt_world_from_camera,
                    })
                })
                .collect::<Result<_, AlignError>>()?;
            covisibility_similarity(&oracle, opts.similarity_stride_px)
        }
    };
    let gt_objects = gt
        .iter()
        .filter(|o| seen.contains(&o.id))
        .map(|o| MemoryObject {
            id: o.id,
            label: o.label.clone(),
            colour: [0, 0, 0],
            bbox: OrientedBox {
                centre: o.centre,
                size: o.size,
                yaw: o.yaw,
            },
            point_count: 0,
            frames_seen: Vec::new(),
            first_seen_frame: None,
        })
        .collect();
    Ok(BenchScene {
        name: dir.name(),
        frames,
        similarity,
        gt_objects,
        bridge_frames: Vec::new(),
        gt_floor_area_m2: dir
            .gt_memory()
            .map_err(scene_err)?
            .and_then(|m| m.room)
            .and_then(|r| r.floor_area_m2),
    })
}

/// Loads the ordinary frames `indices` that bridges may pass through: pixels, depth and the
/// ground-truth pose (for the oracle matcher), no objects.
pub fn load_bridge_frames(
    dir: &SceneDir,
    indices: &[usize],
    opts: &SceneInputOptions,
) -> Result<Vec<BenchFrame>, AlignError> {
    let k = dir.camera().intrinsics();
    let poses = gt_poses(dir)?;
    indices
        .iter()
        .map(|&i| load_frame(dir, i, &k, &poses, opts))
        .collect()
}

fn gt_poses(dir: &SceneDir) -> Result<Vec<FramePose>, AlignError> {
    dir.poses()
        .map_err(scene_err)?
        .ok_or_else(|| scene_err("no gt/poses.json"))
}

/// Frame `i`'s pixels, depth (sensor or exact, as asked), exact depth and ground-truth pose;
/// no objects.
fn load_frame(
    dir: &SceneDir,
    i: usize,
    k: &CameraIntrinsics,
    poses: &[FramePose],
    opts: &SceneInputOptions,
) -> Result<BenchFrame, AlignError> {
    let pose = poses
        .get(i)
        .ok_or_else(|| scene_err(format!("no pose for frame {i}")))?;
    let exact = dir
        .gt_depth(i)
        .map_err(scene_err)?
        .ok_or_else(|| scene_err(format!("no gt/depth for frame {i}")))?;
    let depth = match opts.depth {
        DepthChoice::Exact => exact.clone(),
        DepthChoice::Sensor => dir
            .depth(i)
            .map_err(scene_err)?
            .ok_or_else(|| scene_err(format!("no sensor depth for frame {i}")))?,
    };
    Ok(BenchFrame {
        index: i as u64,
        rgb: Some(dir.frame(i).map_err(scene_err)?.into_raw()),
        intrinsics: *k,
        depth,
        gt_depth: Some(exact),
        objects: Vec::new(),
        gt_world_from_camera: from_mat4(&pose.world_from_camera)?,
    })
}
