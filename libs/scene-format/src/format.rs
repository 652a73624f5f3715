//! The on-disk types of a scene directory (see docs/SCENE_FORMAT.md).

use serde::{Deserialize, Serialize};

/// `camera.json`: pinhole intrinsics in pixels and the depth encodings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
    /// `depth/` PNG value per metre (TUM RGB-D: 5000). Required when `depth/` exists.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_scale: Option<f64>,
    /// `gt/depth/` PNG value per metre; defaults to [`DEFAULT_GT_DEPTH_SCALE`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_depth_scale: Option<f64>,
    /// Frames per second of the recording. Stages count time in seconds (bridge reach,
    /// windows), so the same walk at another frame rate behaves the same; without it the
    /// rate comes from `gt/scene.json`, then `gt/poses.json`'s timestamps, else 30.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f64>,
}

/// `gt/depth` stores metres * 4000 (0.25 mm steps, up to 16.38 m).
pub const DEFAULT_GT_DEPTH_SCALE: f64 = 4000.0;

/// Frame rate of a scene that states none and has no timestamps.
pub const DEFAULT_FPS: f64 = 30.0;

impl Camera {
    /// The pinhole intrinsics, as the stages exchange them.
    pub fn intrinsics(&self) -> sm_messages::CameraIntrinsics {
        sm_messages::CameraIntrinsics {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            width: self.width,
            height: self.height,
        }
    }

    /// The renderer's camera: a PrimeSense-like 525 px focal length at 640x480, scaled to
    /// other resolutions so the field of view stays the same (about 63 x 49 degrees).
    pub fn default_for(width: u32, height: u32) -> Camera {
        let f = 525.0 * width as f64 / 640.0;
        Camera {
            fx: f,
            fy: f,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            width,
            height,
            depth_scale: Some(5000.0),
            gt_depth_scale: Some(DEFAULT_GT_DEPTH_SCALE),
            fps: None,
        }
    }
}

/// `gt/poses.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PosesFile {
    /// Human-readable reminder of the convention.
    #[serde(default)]
    pub convention: String,
    pub frames: Vec<FramePose>,
}

pub const POSE_CONVENTION: &str =
    "world_from_camera, row-major 4x4, metres; camera x right, y down, z forward; world z up";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FramePose {
    pub index: u64,
    /// Seconds since the first frame.
    pub timestamp_s: f64,
    pub world_from_camera: [[f64; 4]; 4],
}

/// `gt/objects.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectsFile {
    pub objects: Vec<GtObject>,
}

/// One ground-truth object: an oriented box rotated about world z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtObject {
    /// Instance id as stored in `gt/instances/` (1-based; 0 is the room).
    pub id: u32,
    pub label: String,
    pub centre: [f64; 3],
    /// Full extents along the box's local x, y, z, metres.
    pub size: [f64; 3],
    /// Rotation about world z, radians: local x = (cos yaw, sin yaw, 0).
    pub yaw: f64,
    /// Id of the object in the layout this scene was rendered from, when there was one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_id: Option<u32>,
}

impl GtObject {
    /// The box in sm-memory's type (one geometry implementation).
    pub fn oriented_box(&self) -> sm_memory::OrientedBox {
        sm_memory::OrientedBox {
            centre: self.centre,
            size: self.size,
            yaw: self.yaw,
        }
    }
}

/// `gt/visibility.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VisibilityFile {
    pub frames: Vec<FrameVisibility>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameVisibility {
    pub index: u64,
    /// Visible objects in ascending id order (only those with at least one pixel).
    pub visible: Vec<VisibleObject>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VisibleObject {
    pub id: u32,
    pub pixels: u64,
}

/// `gt/scene.json`: how the scene was made and the room it shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneInfo {
    /// Scene name (e.g. the VSI-Bench scene id, or `random-<seed>`).
    pub name: String,
    /// Where the layout came from.
    pub source: String,
    pub seed: u64,
    pub frames: u64,
    /// Frames per second of the simulated video (poses' timestamps use it).
    pub fps: f64,
    /// Rigid transform (row-major 4x4) from the layout's frame to this scene's world frame:
    /// the world is the layout turned about z so that walls are axis-aligned, with the floor
    /// at z = 0.
    pub world_from_layout: [[f64; 4]; 4],
    /// Room box in world coordinates (floor at z = 0).
    pub room_min: [f64; 3],
    pub room_max: [f64; 3],
    /// Floor area of the rendered room, m².
    pub floor_area_m2: f64,
}

/// One line of `questions.jsonl`, in VSI-Bench's fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Question {
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_name: Option<String>,
    pub question_type: String,
    pub question: String,
    /// `["A. chair", "B. table", ...]` for multiple choice; absent (or null) for numeric.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub options: Option<Vec<String>>,
    /// Option letter for multiple choice; the number as text for numeric answers.
    pub ground_truth: String,
}

impl Question {
    pub fn is_multiple_choice(&self) -> bool {
        self.options.as_ref().is_some_and(|o| !o.is_empty())
    }
}
