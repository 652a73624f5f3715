//! The allocentric spatial memory: the contract between the pipeline and every answerer.
//!
//! `memory.json` is written by the fusion/rasterise stages, by the ground-truth builders
//! (`smrun memory from-vsibench`, rendered scenes' `gt/`), and read by the rasteriser, the
//! answerers and the Rerun sink. It is versioned so that a saved memory can be reloaded and
//! queried again without recomputation.
//!
//! Coordinates: right-handed, metres, gravity-aligned world frame with `up_axis` = +z after
//! levelling. For pipeline memories the world frame is the root key frame's camera, levelled
//! (`world_from_root_camera` says how); for ground-truth memories it is the layout's frame.
//!
//! The geometry ([`geometry`]) and the VSI-Bench relations ([`relations`]) live here so that
//! the question generator and the answerers share one definition of every convention; see
//! `docs/MEMORY_FORMAT.md`.

use serde::{Deserialize, Serialize};

pub mod colour;
pub mod geometry;
pub mod io;
pub mod labels;
pub mod relations;
pub mod vsibench;

pub use io::MemoryError;

/// Current version of the `memory.json` format. Bump on any incompatible change.
pub const MEMORY_VERSION: u32 = 1;

/// The whole spatial memory of one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Memory {
    /// Format version, [`MEMORY_VERSION`].
    pub version: u32,
    /// Where the memory came from: `"pipeline"`, `"ground_truth"`, or a stage kind. A memory
    /// built from any `*.oracle` stage must say so here (e.g. `"pipeline+detect.oracle"`).
    pub provenance: String,
    /// Key frame index (in the input video) whose camera anchors the memory, when there is one.
    pub root_frame: Option<u64>,
    /// Unit up vector in memory coordinates (always `[0, 0, 1]` for levelled memories).
    pub up_axis: [f64; 3],
    /// Pose of the root camera in memory coordinates (row-major 4x4), for drawing the root
    /// camera and its heading; `None` for layouts that have no camera.
    pub world_from_root_camera: Option<[[f64; 4]; 4]>,
    /// The objects.
    pub objects: Vec<MemoryObject>,
    /// Extent of the observed space.
    pub room: Option<RoomExtent>,
    /// How the memory was levelled, so a reader knows what z = 0 means: `"floor_plane"` (a
    /// fitted floor), `"lowest_points"` (no floor plane was found: z = 0 at the lowest depth
    /// points seen, up from the cameras), `"camera_mean"` (no depth points: z = 0 at the
    /// root camera), `"given"`; `None` for layouts (ground truth: z = 0 is the floor).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up_source: Option<String>,
    /// Key frames (input-video indices) that the alignment could not place: their views are
    /// not in the memory, so what only they saw is missing from it (a count may be low).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unplaced_frames: Vec<u64>,
}

/// One fused object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryObject {
    /// Unique within the memory.
    pub id: u32,
    /// Category label in the detector's vocabulary (e.g. `"chair"`).
    pub label: String,
    /// Unique RGB colour used for this object in the BEV image and the Rerun view.
    pub colour: [u8; 3],
    /// Oriented box.
    pub bbox: OrientedBox,
    /// Number of 3D points fused into this object (0 for ground truth).
    pub point_count: u64,
    /// Input-video frame indices in which the object was seen.
    pub frames_seen: Vec<u64>,
    /// First input-video frame index in which the object was seen.
    pub first_seen_frame: Option<u64>,
}

/// A box rotated about the up axis: local x = (cos yaw, sin yaw, 0), local z = up.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrientedBox {
    /// Centre in memory coordinates, metres.
    pub centre: [f64; 3],
    /// Full extents along the box's local x, y, z axes, metres.
    pub size: [f64; 3],
    /// Rotation about the up axis, radians.
    pub yaw: f64,
}

/// Observed extent of the room.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomExtent {
    /// Axis-aligned bounds in memory coordinates.
    pub min: [f64; 3],
    pub max: [f64; 3],
    /// Floor area in square metres, when known (ground truth) or estimated.
    pub floor_area_m2: Option<f64>,
}

impl Memory {
    /// An empty memory of the current version with the z-up convention.
    pub fn new(provenance: impl Into<String>) -> Self {
        Memory {
            version: MEMORY_VERSION,
            provenance: provenance.into(),
            root_frame: None,
            up_axis: [0.0, 0.0, 1.0],
            world_from_root_camera: None,
            objects: Vec::new(),
            room: None,
            up_source: None,
            unplaced_frames: Vec::new(),
        }
    }

    /// The object with this id.
    pub fn object(&self, id: u32) -> Option<&MemoryObject> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// All objects whose label names `category` (plural and case tolerant, see
    /// [`labels::same_category`]).
    pub fn objects_of<'a>(&'a self, category: &'a str) -> impl Iterator<Item = &'a MemoryObject> {
        self.objects
            .iter()
            .filter(move |o| labels::same_category(&o.label, category))
    }

    /// Number of objects of `category`.
    pub fn count(&self, category: &str) -> usize {
        self.objects_of(category).count()
    }

    /// The distinct labels, in first-occurrence order.
    pub fn categories(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for o in &self.objects {
            let n = labels::normalise(&o.label);
            if !out.contains(&n) {
                out.push(n);
            }
        }
        out
    }
}
