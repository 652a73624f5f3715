//! Ports and parameters of `refine.geometry` (docs/PIPELINE.md).

use sm_graph::{ParamDecl, ParamType, PortDecl, StageDescriptor};
use sm_stage_kit::descriptors::{concat, MATCHER_PARAMS, MATCHES};

const BINARY: &str = "sm-refine";

const REFINE_ONLY: [ParamDecl; 20] = [
    ParamDecl::new(
        "refine",
        ParamType::Bool,
        Some("true"),
        "recover objects a frame's detector missed (false: fusion only)",
    ),
    ParamDecl::new(
        "min_inside_fraction",
        ParamType::Float,
        Some("0.6"),
        "share of an object's projection inside the image to expect it there",
    )
    .min(0.0),
    ParamDecl::new(
        "min_visible_fraction",
        ParamType::Float,
        Some("0.25"),
        "share of the projection not occluded by the depth map",
    )
    .min(0.0),
    ParamDecl::new(
        "min_refine_matches",
        ParamType::Int,
        Some("4"),
        "consistent matches needed to place the candidate box by matches",
    )
    .min(1.0),
    ParamDecl::new(
        "min_surface_agreement",
        ParamType::Float,
        Some("0.5"),
        "a recovered mask is kept only when this share of its points lies within a 5 cm cell of the guiding view's points (0 = off)",
    )
    .range(0.0, 1.0),
    ParamDecl::new(
        "guide_border_px",
        ParamType::Float,
        Some("-1.0"),
        "objects whose box comes within this many pixels of the image border guide no recovery (the border cuts them); negative = off",
    ),
    ParamDecl::new(
        "guide_miss_margin",
        ParamType::Int,
        Some("1"),
        "an object guides no recovery when the key frames that should see it but detected no such object outnumber those that did by more than this; negative = off",
    ),
    ParamDecl::new(
        "min_overlap",
        ParamType::Float,
        Some("0.2"),
        "same-label extents overlapping this much (of the smaller) fuse",
    )
    .min(0.0),
    ParamDecl::new(
        "merge_margin_m",
        ParamType::Float,
        Some("0.3"),
        "extents are grown by this per side before the overlap test",
    )
    .min(0.0),
    ParamDecl::new(
        "up",
        ParamType::Enum(&["auto", "camera_mean"]),
        Some("\"auto\""),
        "up axis: floor plane when found (auto), or the cameras' mean up",
    ),
    ParamDecl::new(
        "min_views",
        ParamType::Int,
        Some("2"),
        "an object the detector saw in fewer key frames (recovered views not counted) is dropped when objects of its label it saw in this many exist (1 = keep all)",
    )
    .min(1.0),
    ParamDecl::new(
        "copy_fraction",
        ParamType::Float,
        Some("0.75"),
        "drop an object with this share of its points on another label's object that shares 0.8 of it back, when its label has another object (0 = off)",
    )
    .range(0.0, 1.0),
    ParamDecl::new(
        "drop_mostly_recovered",
        ParamType::Bool,
        Some("true"),
        "drop an object with more recovered than detected views, when its label has another object",
    ),
    ParamDecl::new(
        "recoveries_share_frames",
        ParamType::Bool,
        Some("false"),
        "a frame keeps two same-label objects apart only when the detector saw both in it (a recovered view does not)",
    ),
    ParamDecl::new(
        "carve_share",
        ParamType::Float,
        Some("0"),
        "keep an object's point only when this share of its views that see it have it inside their detection box (0 = off)",
    )
    .range(0.0, 1.0),
    ParamDecl::new(
        "box_yaw",
        ParamType::Enum(&["edges", "area", "hull"]),
        Some("\"edges\""),
        "an object box's yaw: the rectangle whose edges its points lie on (edges), the smallest rectangle holding them (area), both between the box_yaw_trim quantiles, or the hull's minimum-area rectangle",
    ),
    ParamDecl::new(
        "box_yaw_trim",
        ParamType::Float,
        Some("0.05"),
        "box_yaw edges and area consider an object's points between this quantile and its complement on both axes",
    )
    .min(0.0),
    ParamDecl::new(
        "box_trim",
        ParamType::Float,
        Some("0.02"),
        "an object box's sides lie at this quantile of its points (and its complement) along each box axis",
    )
    .min(0.0),
    ParamDecl::new(
        "box_body_voxel",
        ParamType::Float,
        Some("0.06"),
        "points beyond an object box's distance cut come back when they connect to its body through voxels of this size in metres (a long object's far end seen by few views; 0 = distance cut only)",
    )
    .range(0.0, 0.5),
    ParamDecl::new(
        "footprint_merge",
        ParamType::Float,
        Some("0.5"),
        "two same-label objects whose boxes overlap by this share of the smaller footprint (and half the smaller height) become one, even when a key frame saw both (0 = off)",
    )
    .range(0.0, 1.0),
];

const REFINE_PARAMS: [ParamDecl; 25] = concat(MATCHER_PARAMS, REFINE_ONLY);

pub const REFINE_GEOMETRY: StageDescriptor = StageDescriptor {
    kind: "refine.geometry",
    binary: BINARY,
    doc: "Recovers missed objects with matches from a view that segmented them, fuses objects across views into the levelled memory",
    inputs: &[
        PortDecl::input("frames", "Frame", "the frame store (pixels for matching)"),
        PortDecl::input("depth", "Depth", "metric depth per frame (frame store)"),
        PortDecl::input("camera", "Camera", "pinhole intrinsics"),
        PortDecl::input("poses", "Poses", "root_from_camera per key frame"),
        PortDecl::input("detections", "Detections", "detections per key frame (their sources go into the provenance)"),
        PortDecl::input("points", "ObjectPoints", "per key frame, each object's points_in_camera"),
        MATCHES,
    ],
    outputs: &[
        PortDecl::output("memory", "Memory", "the fused, levelled spatial memory"),
        PortDecl::output(
            "objects",
            "ObjectPoints",
            "fused objects' points in the memory frame (entry.detection = memory object id)",
        ),
    ],
    params: &REFINE_PARAMS,
};

pub const DESCRIPTORS: &[StageDescriptor] = &[REFINE_GEOMETRY];

/// The declared defaults as the JSON object smrun hands a node.
#[cfg(test)]
pub(crate) fn defaults(d: &StageDescriptor) -> serde_json::Value {
    sm_graph::default_params(d).expect("descriptor defaults")
}
