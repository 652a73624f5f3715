//! The ideal spatial memory of a rendered scene, from its `gt/` files.

use std::path::Path;

use sm_memory::{Memory, MemoryObject, RoomExtent};

use crate::error::{Result, SceneError};
use crate::format::{GtObject, VisibilityFile};
use crate::reader::SceneDir;

/// Provenance of memories built from a rendered scene's ground truth.
pub const PROVENANCE: &str = "ground_truth:rendered";

/// An object counts as appearing in a frame when it covers at least this fraction of the
/// image (0.2%: about 600 pixels at 640x480), so that a few-pixel sliver at the image border
/// does not set the first-appearance order.
pub const APPEARANCE_MIN_FRACTION: f64 = 0.002;

/// The ground-truth memory of the scene at `scene_dir` (needs `gt/objects.json`,
/// `gt/visibility.json` and `gt/scene.json`).
pub fn memory_from_scene_gt(scene_dir: &Path) -> Result<Memory> {
    let scene = SceneDir::open(scene_dir)?;
    let missing = |f: &str| SceneError::Missing {
        path: scene_dir.join(f),
        reason: "required for the ground-truth memory".into(),
    };
    let objects = scene.objects()?.ok_or_else(|| missing("gt/objects.json"))?;
    let vis = scene
        .visibility()?
        .ok_or_else(|| missing("gt/visibility.json"))?;
    let info = scene.info()?.ok_or_else(|| missing("gt/scene.json"))?;
    let cam = scene.camera();
    let min_pixels = appearance_min_pixels(cam.width, cam.height);
    Ok(memory_from_parts(
        &objects,
        &vis,
        info.room_min,
        info.room_max,
        info.floor_area_m2,
        min_pixels,
    ))
}

/// Minimum pixel count for an appearance at this image size.
pub fn appearance_min_pixels(width: u32, height: u32) -> u64 {
    ((width as f64 * height as f64 * APPEARANCE_MIN_FRACTION).round() as u64).max(1)
}

/// The memory from already-loaded ground truth: boxes and labels from `objects`, frames in
/// which each object covers at least `min_pixels`, the rendered room.
pub fn memory_from_parts(
    objects: &[GtObject],
    vis: &VisibilityFile,
    room_min: [f64; 3],
    room_max: [f64; 3],
    floor_area_m2: f64,
    min_pixels: u64,
) -> Memory {
    let colours = sm_memory::colour::palette(objects.len());
    let mut memory = Memory::new(PROVENANCE);
    memory.objects = objects
        .iter()
        .zip(colours)
        .map(|(o, colour)| {
            let frames_seen: Vec<u64> = vis
                .frames
                .iter()
                .filter(|f| {
                    f.visible
                        .iter()
                        .any(|v| v.id == o.id && v.pixels >= min_pixels)
                })
                .map(|f| f.index)
                .collect();
            MemoryObject {
                id: o.id,
                label: o.label.clone(),
                colour,
                bbox: o.oriented_box(),
                point_count: 0,
                first_seen_frame: frames_seen.first().copied(),
                frames_seen,
            }
        })
        .collect();
    memory.room = Some(RoomExtent {
        min: room_min,
        max: room_max,
        floor_area_m2: Some(floor_area_m2),
    });
    memory
}
