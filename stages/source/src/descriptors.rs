//! Ports and parameters of the source stage kinds.

use sm_graph::{ParamDecl, ParamType, PortDecl, StageDescriptor};

const BINARY: &str = "sm-source";

pub const SCENE: StageDescriptor = StageDescriptor {
    kind: "source.scene",
    binary: BINARY,
    doc: "Reads a scene directory and publishes its frames, sensor depth and camera",
    inputs: &[],
    outputs: &[
        PortDecl::output("frames", "Frame", "every frame once, as a frame store"),
        PortDecl::output(
            "depth",
            "Depth",
            "sensor depth per frame (metres), as a frame store",
        ),
        PortDecl::output("camera", "Camera", "pinhole intrinsics, one message"),
    ],
    params: &[
        ParamDecl::new("path", ParamType::Path, None, "scene directory"),
        ParamDecl::new(
            "max_frames",
            ParamType::Int,
            Some("0"),
            "publish at most this many frames (0 = all)",
        )
        .min(0.0),
        ParamDecl::new(
            "stride",
            ParamType::Int,
            Some("1"),
            "publish every n-th frame",
        )
        .min(1.0),
        ParamDecl::new(
            "fps",
            ParamType::Float,
            Some("0.0"),
            "frame rate of the recording, for timestamps (0 = camera.json's fps, else gt/scene.json's, else the median step of gt/poses.json's timestamps, else 30)",
        )
        .min(0.0),
        ParamDecl::new(
            "store_mb",
            ParamType::Float,
            Some("1024.0"),
            "shared memory the frame stores (pixels and depth) may take; a walk that needs more is published as a bounded store: readers keep store_window_s of frames and fetch the others again by index (0 = never bounded)",
        )
        .min(0.0),
        ParamDecl::new(
            "store_window_s",
            ParamType::Float,
            Some("2.0"),
            "bounded stores: the seconds of video each reader keeps in shared memory (at least 8 frames)",
        )
        .min(0.0),
    ],
};

pub const VIDEO: StageDescriptor = StageDescriptor {
    kind: "source.video",
    binary: BINARY,
    doc: "Decodes a video file with the ffmpeg command and publishes its frames and a camera",
    inputs: &[],
    outputs: &[
        PortDecl::output("frames", "Frame", "decoded frames, as a frame store"),
        PortDecl::output(
            "camera",
            "Camera",
            "intrinsics from the horizontal field of view",
        ),
    ],
    params: &[
        ParamDecl::new(
            "path",
            ParamType::Path,
            None,
            "video file (anything ffmpeg reads)",
        ),
        ParamDecl::new(
            "fps",
            ParamType::Float,
            Some("5.0"),
            "frames per second to sample",
        ),
        ParamDecl::new(
            "width",
            ParamType::Int,
            Some("640"),
            "output width (height keeps the aspect ratio)",
        )
        .min(16.0),
        ParamDecl::new(
            "hfov_deg",
            ParamType::Float,
            Some("65.0"),
            "horizontal field of view of the camera",
        ),
        ParamDecl::new(
            "max_frames",
            ParamType::Int,
            Some("600"),
            "stop after this many frames",
        )
        .min(1.0),
        ParamDecl::new(
            "store_mb",
            ParamType::Float,
            Some("1024.0"),
            "shared memory the frame store may take; when max_frames frames would need more, the store is bounded: readers keep store_window_s of frames, and each decoded frame is also written once to OUT/<id>.frames.raw, from which the source sends any other frame again (0 = never bounded)",
        )
        .min(0.0),
        ParamDecl::new(
            "store_window_s",
            ParamType::Float,
            Some("2.0"),
            "bounded store: the seconds of video each reader keeps in shared memory (at least 8 frames)",
        )
        .min(0.0),
    ],
};

pub const QUERY: StageDescriptor = StageDescriptor {
    kind: "source.query",
    binary: BINARY,
    doc: "Publishes the question (text, options, type)",
    inputs: &[],
    outputs: &[PortDecl::output(
        "query",
        "Query",
        "the question, one message",
    )],
    params: &[
        ParamDecl::new("text", ParamType::String, None, "the question"),
        ParamDecl::new(
            "options",
            ParamType::StringList,
            Some("[]"),
            "multiple-choice options, e.g. [\"A. chair\"]",
        ),
        ParamDecl::new(
            "question_type",
            ParamType::String,
            Some("\"\""),
            "VSI-Bench question type, when known",
        ),
        ParamDecl::new(
            "id",
            ParamType::String,
            Some("\"\""),
            "question id, when known",
        ),
    ],
};

pub const MEMORY: StageDescriptor = StageDescriptor {
    kind: "source.memory",
    binary: BINARY,
    doc: "Publishes a saved memory.json (a scene directory means its gt/memory.json: the ground-truth memory)",
    inputs: &[],
    outputs: &[PortDecl::output("memory", "Memory", "the memory, one message")],
    params: &[ParamDecl::new("path", ParamType::Path, None, "memory.json, or a scene directory with gt/memory.json")],
};

pub const DESCRIPTORS: &[StageDescriptor] = &[SCENE, VIDEO, QUERY, MEMORY];
