//! The ports and parameters of `sink.rerun`, apart from the sink itself so that `smrun`
//! can validate graphs that use it without linking the Rerun SDK (sm-sink-rerun is the
//! only crate that depends on `rerun`).

use sm_graph::{ParamDecl, ParamType, PortDecl, StageDescriptor};

pub const INPUTS: &[PortDecl] = &[
    PortDecl::optional(
        "frames",
        "Frame",
        "input frames (frame store); every n-th is logged",
    ),
    PortDecl::optional(
        "depth",
        "Depth",
        "depth maps in metres (frame store); same thinning as frames",
    ),
    PortDecl::optional("camera", "Camera", "intrinsics, for the key frame frustums"),
    PortDecl::optional(
        "detections",
        "Detections",
        "2D boxes per key frame, over its image",
    ),
    PortDecl::optional(
        "points",
        "ObjectPoints",
        "per-frame object points (camera frame), coloured by their fused object",
    ),
    PortDecl::optional(
        "objects",
        "ObjectPoints",
        "fused objects' points in the root frame (detection = object id)",
    ),
    PortDecl::optional(
        "poses",
        "Poses",
        "key frame root_from_camera poses (frustums)",
    ),
    PortDecl::optional(
        "tree",
        "Tree",
        "maximum spanning tree between the key frames",
    ),
    PortDecl::optional("memory", "Memory", "fused 3D boxes and the levelling"),
    PortDecl::optional("image", "MemoryImage", "the BEV memory image and its text"),
    PortDecl::optional("query", "Query", "the question"),
    PortDecl::optional("answer", "Answer", "the answer"),
];

/// Default of the `url` parameter as a TOML literal; a unit test keeps it equal to
/// `sm_sink_rerun::DEFAULT_CONNECT_URL`.
pub const DEFAULT_URL_TOML: &str = "\"rerun+http://127.0.0.1:9876/proxy\"";

pub const DESCRIPTOR: StageDescriptor = StageDescriptor {
    kind: "sink.rerun",
    binary: "sm-sink-rerun",
    doc: "Logs every wired intermediate to Rerun: saves an .rrd, or streams to a viewer",
    inputs: INPUTS,
    outputs: &[],
    params: &[
        ParamDecl::new(
            "mode",
            ParamType::Enum(&["save", "connect", "spawn"]),
            Some("\"save\""),
            "save an .rrd (with footer), connect to a running viewer, or spawn one",
        ),
        ParamDecl::new(
            "path",
            ParamType::String,
            Some("\"run.rrd\""),
            "save: the recording file, relative to OUT",
        ),
        ParamDecl::new(
            "url",
            ParamType::String,
            Some(DEFAULT_URL_TOML),
            "connect: the viewer's address (the recording is also kept in OUT/run.rrd, so nothing is lost when no viewer listens)",
        ),
        ParamDecl::new(
            "viewer",
            ParamType::String,
            Some("\"\""),
            "spawn: the viewer binary (empty = $SM_RERUN_BIN, then `rerun` on PATH)",
        ),
        ParamDecl::new(
            "every_nth_frame",
            ParamType::Int,
            Some("1"),
            "log frames and depth maps whose index is a multiple of this (keeps files small)",
        )
        .min(1.0),
        ParamDecl::new(
            "recording_name",
            ParamType::String,
            Some("\"\""),
            "name shown in the viewer (empty = graph name and run id)",
        ),
        ParamDecl::new(
            "blueprint",
            ParamType::Bool,
            Some("true"),
            "send the default layout with the recording",
        ),
        ParamDecl::new(
            "flush_timeout_s",
            ParamType::Float,
            Some("10.0"),
            "connect/spawn: longest wait for the viewer when closing",
        ),
    ],
};

pub const DESCRIPTORS: &[StageDescriptor] = &[DESCRIPTOR];
