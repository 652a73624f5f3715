//! The entity paths of a SpatialMind recording, in one place so that the README, the
//! blueprint and the tests cannot drift apart.
//!
//! | path | archetype | time |
//! |---|---|---|
//! | `frames/image` | `Image` (RGB8) | `frame` = frame index, `video_time`, `wall_time` |
//! | `frames/depth` | `DepthImage` (f32 metres, meter = 1) | `frame` |
//! | `frames/detections` | `Boxes2D` + labels `"label 0.87"` | `frame` |
//! | `world` | `ViewCoordinates` RIGHT_HAND_Z_UP (static) | memory frame, gravity up |
//! | `world/root` | `Transform3D` `world_from_root_camera` (static, from the memory) | |
//! | `world/root/cameras/<frame>` | `Transform3D` `root_from_camera` + `Pinhole` | `frame` = that key frame |
//! | `world/root/objects/<id>_<label>/points/<frame>` | `Points3D` in the memory colour | `frame` = the observing key frame |
//! | `world/root/objects/<id>_<label>/fused` | `Points3D` of the fused object (root frame), memory colour | latest frame |
//! | `world/root/unassigned/<frame>_<det>` | `Points3D` grey (no memory object matched) | `frame` |
//! | `world/root/tree` | `LineStrips3D`, one strip per MST edge, label = weight | latest frame |
//! | `world/root/chain` | `LineStrips3D`, chronological key frame chain (hidden in the main view) | latest frame |
//! | `world/boxes` | `Boxes3D` fused objects, yaw rotation, memory colours | latest frame |
//! | `memory/bev` | `Image` (RGB8), the rendered BEV memory | latest frame |
//! | `memory/text` | `TextDocument`, the box list sent with the BEV image | latest frame |
//! | `qa/question` | `TextDocument` (markdown) | latest frame |
//! | `qa/answer` | `TextDocument` (markdown) | latest frame |
//!
//! `world/root` is the root key frame's camera (x right, y down, z forward); everything the
//! alignment produces lives there, and the static `world_from_root_camera` of the memory
//! levels it, so the 3D view shows the room upright with the fused boxes on top.

/// Sequence timeline of input frame indices.
pub const FRAME_TIMELINE: &str = "frame";
/// Timestamp timeline of the moment something was logged.
pub const WALL_TIMELINE: &str = "wall_time";
/// Duration timeline of a frame's capture time within the video.
pub const VIDEO_TIMELINE: &str = "video_time";

/// Input frames (RGB).
pub const FRAME_IMAGE: &str = "frames/image";
/// Depth maps.
pub const FRAME_DEPTH: &str = "frames/depth";
/// 2D detections drawn over the input frame.
pub const DETECTIONS: &str = "frames/detections";
/// The 2D space holding image, depth and detections.
pub const FRAMES: &str = "frames";
/// Memory frame (levelled, z up).
pub const WORLD: &str = "world";
/// The root key frame's camera frame.
pub const ROOT: &str = "world/root";
/// Parent of all key frame cameras.
pub const CAMERAS: &str = "world/root/cameras";
/// Parent of all per-object point clouds.
pub const OBJECTS: &str = "world/root/objects";
/// Parent of clouds that matched no memory object.
pub const UNASSIGNED: &str = "world/root/unassigned";
/// Maximum spanning tree.
pub const TREE: &str = "world/root/tree";
/// Chronological chain of key frames.
pub const CHAIN: &str = "world/root/chain";
/// Fused 3D object boxes.
pub const BOXES: &str = "world/boxes";
/// 2D space of the BEV memory.
pub const MEMORY: &str = "memory";
/// Rendered BEV memory.
pub const MEMORY_BEV: &str = "memory/bev";
/// Text block of the memory prompt.
pub const MEMORY_TEXT: &str = "memory/text";
/// The question.
pub const QUESTION: &str = "qa/question";
/// The answer.
pub const ANSWER: &str = "qa/answer";

/// `world/root/cameras/<frame>`.
pub fn camera(frame: u64) -> String {
    format!("{CAMERAS}/{frame}")
}

/// `world/root/objects/<id>_<label>`: the label is kept for readability in the viewer's
/// tree, made path-safe (anything but ASCII letters/digits becomes `_`).
pub fn object(id: u32, label: &str) -> String {
    format!("{OBJECTS}/{id}_{}", path_safe(label))
}

/// `world/root/objects/<id>_<label>/points/<frame>`: one child per observing frame, so the
/// cloud grows as the `frame` timeline is scrubbed without re-sending earlier points.
pub fn object_points(id: u32, label: &str, frame: u64) -> String {
    format!("{}/points/{frame}", object(id, label))
}

/// `world/root/objects/<id>_<label>/fused`: the fused object's own points (from the
/// refinement), beside the per-frame clouds it was fused from.
pub fn object_fused(id: u32, label: &str) -> String {
    format!("{}/fused", object(id, label))
}

/// `world/root/unassigned/<frame>_<detection>`.
pub fn unassigned(frame: u64, detection: u32) -> String {
    format!("{UNASSIGNED}/{frame}_{detection}")
}

/// Replaces every character that is not an ASCII letter or digit by `_` (labels such as
/// `"dining table"` or `"tv/monitor"` would otherwise split or need escaping).
pub fn path_safe(label: &str) -> String {
    let s: String = label
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if s.is_empty() {
        "_".to_owned()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_paths_are_single_parts() {
        assert_eq!(
            object(3, "dining table"),
            "world/root/objects/3_dining_table"
        );
        assert_eq!(
            object_points(3, "tv/monitor", 12),
            "world/root/objects/3_tv_monitor/points/12"
        );
        assert_eq!(path_safe(""), "_");
        assert_eq!(camera(7), "world/root/cameras/7");
    }
}
