//! Ports and parameters of the perception stage kinds (docs/PIPELINE.md), all in binary
//! `sm-perceive`. A `keyframes` input left unwired means "every frame of the store".

use sm_graph::{ParamDecl, ParamType, PortDecl, StageDescriptor};

const BINARY: &str = "sm-perceive";

const FRAMES: PortDecl = PortDecl::input("frames", "Frame", "the video buffer (frame store)");
const KEYFRAMES: PortDecl = PortDecl::optional(
    "keyframes",
    "KeyFrames",
    "key frame revisions; the last one before end-of-stream is used (unwired = every frame)",
);

const DETECT_INPUTS: &[PortDecl] = &[FRAMES, KEYFRAMES];
const DETECT_OUTPUTS: &[PortDecl] = &[
    PortDecl::server(
        "score",
        "DetectService",
        "{\"indices\":[..]} -> {\"detections\":[..],\"vocabulary\":[..]} (no indices = vocabulary)",
    ),
    PortDecl::output(
        "detections",
        "Detections",
        "one message per final key frame, ascending",
    ),
];

const MODEL_DETECT_PARAMS: &[ParamDecl] = &[
    ParamDecl::new("batch", ParamType::Int, Some("4"), "frames per model call").min(1.0),
    ParamDecl::new(
        "score_threshold",
        ParamType::Float,
        Some("0.3"),
        "detections below this score are dropped",
    )
    .range(0.0, 1.0),
    ParamDecl::new(
        "iou_threshold",
        ParamType::Float,
        Some("0.6"),
        "same-class boxes overlapping more are suppressed",
    )
    .range(0.0, 1.0),
    ParamDecl::new(
        "max_detections",
        ParamType::Int,
        Some("100"),
        "at most this many detections per frame",
    )
    .min(1.0),
];

pub const CENTERNET: StageDescriptor = StageDescriptor {
    kind: "detect.centernet",
    binary: BINARY,
    doc: "CenterNet MobileNetV3 (COCO-80) on ONNX Runtime: detector service + detections of the key frames",
    inputs: DETECT_INPUTS,
    outputs: DETECT_OUTPUTS,
    params: MODEL_DETECT_PARAMS,
};

pub const NANODET: StageDescriptor = StageDescriptor {
    kind: "detect.nanodet",
    binary: BINARY,
    doc: "NanoDet-m 416 (COCO-80, GFL decode + NMS) on ONNX Runtime: detector service + detections",
    inputs: DETECT_INPUTS,
    outputs: DETECT_OUTPUTS,
    params: MODEL_DETECT_PARAMS,
};

pub const ORACLE: StageDescriptor = StageDescriptor {
    kind: "detect.oracle",
    binary: BINARY,
    doc: "ORACLE: boxes from a rendered scene's ground-truth instance masks (source detect.oracle)",
    inputs: DETECT_INPUTS,
    outputs: DETECT_OUTPUTS,
    params: &[
        ParamDecl::new(
            "scene",
            ParamType::Path,
            None,
            "rendered scene directory (gt/instances/, gt/objects.json)",
        ),
        ParamDecl::new(
            "min_pixels",
            ParamType::Int,
            Some("100"),
            "an object needs this many visible pixels to be detected",
        )
        .min(1.0),
    ],
};

const SEGMENT_OUTPUTS: &[PortDecl] = &[PortDecl::output(
    "points",
    "ObjectPoints",
    "per-object points_in_camera, one message per incoming Detections",
)];

const POINT_PARAMS: [ParamDecl; 5] = [
    ParamDecl::new(
        "outlier_k",
        ParamType::Float,
        Some("3.0"),
        "outlier cut in median absolute deviations",
    ),
    ParamDecl::new(
        "stride",
        ParamType::Int,
        Some("2"),
        "back-project every n-th mask pixel each way",
    )
    .range(1.0, u32::MAX as f64),
    ParamDecl::new(
        "min_points",
        ParamType::Int,
        Some("20"),
        "objects with fewer points are dropped",
    )
    .min(1.0),
    ParamDecl::new(
        "smooth_px",
        ParamType::Int,
        Some("2"),
        "depth = median of the mask's pixels within this radius (0 = raw): sensor noise pulls a box's near face toward the camera",
    )
    .range(0.0, 16.0),
    ParamDecl::new(
        "exclusive",
        ParamType::Bool,
        Some("true"),
        "a pixel two masks of a frame hold goes only to the one whose median depth it is nearer",
    ),
];

/// Inputs of the segmenters that need no pixels (`segment.depth`, `segment.oracle`).
const PIXEL_FREE_SEGMENT_INPUTS: &[PortDecl] = &[
    PortDecl::input("detections", "Detections", "detections per key frame"),
    PortDecl::input("depth", "Depth", "metric depth (frame store)"),
    PortDecl::input("camera", "Camera", "pinhole intrinsics"),
    PortDecl::optional("frames", "Frame", "unused by this backend (frame store)"),
];

pub const SEGMENT_DEPTH: StageDescriptor = StageDescriptor {
    kind: "segment.depth",
    binary: BINARY,
    doc: "Mask per detection = dominant depth cluster in its box; back-projected object points",
    inputs: PIXEL_FREE_SEGMENT_INPUTS,
    outputs: SEGMENT_OUTPUTS,
    params: &[
        ParamDecl::new(
            "min_gap_m",
            ParamType::Float,
            Some("0.08"),
            "depth gap that ends the cluster, metres",
        )
        .min(0.0),
        ParamDecl::new(
            "relative_gap",
            ParamType::Float,
            Some("0.04"),
            "depth gap that ends the cluster, fraction of its depth",
        )
        .min(0.0),
        ParamDecl::new(
            "border_weight",
            ParamType::Float,
            Some("0.15"),
            "histogram weight of box-border pixels (centre = 1)",
        )
        .min(0.0),
        ParamDecl::new(
            "floor_fraction",
            ParamType::Float,
            Some("0.1"),
            "the cluster grows while density >= this fraction of the peak",
        )
        .min(0.0),
        ParamDecl::new(
            "near_layer_share",
            ParamType::Float,
            Some("1.0"),
            "the cluster starts at the nearest histogram peak at least this share of the highest (1 = the highest): what a box frames stands in front of what it overlaps",
        )
        .min(0.0),
        ParamDecl::new(
            "background_planes",
            ParamType::Bool,
            Some("true"),
            "leave out planes that go on past the box (floor, walls)",
        ),
        POINT_PARAMS[0],
        POINT_PARAMS[1],
        POINT_PARAMS[2],
        POINT_PARAMS[3],
        POINT_PARAMS[4],
    ],
};

pub const SEGMENT_SAM: StageDescriptor = StageDescriptor {
    kind: "segment.sam",
    binary: BINARY,
    doc: "SAM/MobileSAM encoder+decoder ONNX with box prompts (user-supplied manifest entries)",
    inputs: &[
        PortDecl::input("detections", "Detections", "detections per key frame"),
        PortDecl::input("depth", "Depth", "metric depth (frame store)"),
        PortDecl::input("camera", "Camera", "pinhole intrinsics"),
        PortDecl::input("frames", "Frame", "the video buffer (frame store)"),
    ],
    outputs: SEGMENT_OUTPUTS,
    params: &[
        ParamDecl::new(
            "encoder",
            ParamType::String,
            Some("\"segment.sam.encoder\""),
            "manifest entry of the image encoder",
        ),
        ParamDecl::new(
            "decoder",
            ParamType::String,
            Some("\"segment.sam.decoder\""),
            "manifest entry of the prompt decoder",
        ),
        ParamDecl::new(
            "mask_threshold",
            ParamType::Float,
            Some("0.0"),
            "mask logit threshold",
        ),
        ParamDecl::new(
            "batch",
            ParamType::Int,
            Some("1"),
            "frames per encoder call",
        )
        .min(1.0),
        POINT_PARAMS[0],
        POINT_PARAMS[1],
        POINT_PARAMS[2],
        POINT_PARAMS[3],
        POINT_PARAMS[4],
    ],
};

pub const SEGMENT_ORACLE: StageDescriptor = StageDescriptor {
    kind: "segment.oracle",
    binary: BINARY,
    doc: "ORACLE: mask per detection = its ground-truth instance's visible pixels in a rendered scene; back-projected object points (segmenter segment.oracle)",
    inputs: PIXEL_FREE_SEGMENT_INPUTS,
    outputs: SEGMENT_OUTPUTS,
    params: &[
        ParamDecl::new(
            "scene",
            ParamType::Path,
            None,
            "rendered scene directory (gt/instances/, gt/objects.json)",
        ),
        // The stage takes (0, 1]: only the upper bound is inclusive.
        ParamDecl::new(
            "min_iou",
            ParamType::Float,
            Some("0.5"),
            "a detection takes the same-label instance whose box overlaps it most, if by this IoU",
        )
        .max(1.0),
        POINT_PARAMS[0],
        POINT_PARAMS[1],
        POINT_PARAMS[2],
        POINT_PARAMS[3],
        POINT_PARAMS[4],
    ],
};

pub const EMBED: StageDescriptor = StageDescriptor {
    kind: "embed.mobilenetv2",
    binary: BINARY,
    doc: "MobileNetV2 1280-d image embeddings; cosine similarity matrix of the final key frames",
    inputs: &[FRAMES, KEYFRAMES],
    outputs: &[PortDecl::output(
        "similarity",
        "Similarity",
        "similarity of the final key frames, one message",
    )],
    params: &[ParamDecl::new("batch", ParamType::Int, Some("8"), "frames per model call").min(1.0)],
};

pub const DEPTH_MODEL: StageDescriptor = StageDescriptor {
    kind: "depth.model",
    binary: BINARY,
    doc: "Monocular depth ONNX (Depth-Anything-V2 signature, user-supplied manifest entry), scale-aligned to a metric cue",
    inputs: &[
        FRAMES,
        KEYFRAMES,
        PortDecl::optional(
            "depth",
            "Depth",
            "metric cue for relative models (frame store)",
        ),
        PortDecl::optional(
            "detections",
            "Detections",
            "without a depth cue: each key frame's scale from its whole boxes of objects of known height (chair 0.85 m, dining table 0.75 m, ...; no depth sensor)",
        ),
        PortDecl::optional("camera", "Camera", "intrinsics, for the known-height scale"),
        PortDecl::client(
            "matches",
            "MatchService",
            false,
            "pixel matches on request (match.xfeat): with the known-height scale, key frames that see the same points are given one consistent scale (unwired: each its own)",
        ),
    ],
    outputs: &[PortDecl::output(
        "depth",
        "Depth",
        "depth per final key frame (frame store)",
    )],
    params: &[
        ParamDecl::new(
            "model",
            ParamType::String,
            Some("\"depth.anything_v2\""),
            "manifest entry of the depth model",
        ),
        ParamDecl::new(
            "manifest",
            ParamType::Path,
            Some("\"\""),
            "manifest file holding that entry (\"\" = the project's models/manifest.toml; models that may not be redistributed, e.g. PyDNet++, keep theirs beside the file)",
        ),
        ParamDecl::new("batch", ParamType::Int, Some("1"), "frames per model call").min(1.0),
        ParamDecl::new(
            "scale_span",
            ParamType::Int,
            Some("3"),
            "with `matches`: each key frame's scale is related to those of the next this many key frames in time",
        )
        .range(1.0, 16.0),
        ParamDecl::new(
            "max_frames",
            ParamType::Int,
            Some("256"),
            "capacity of the output frame store",
        )
        .min(1.0),
    ],
};

pub const DESCRIPTORS: &[StageDescriptor] = &[
    CENTERNET,
    NANODET,
    ORACLE,
    SEGMENT_DEPTH,
    SEGMENT_SAM,
    SEGMENT_ORACLE,
    EMBED,
    DEPTH_MODEL,
];
