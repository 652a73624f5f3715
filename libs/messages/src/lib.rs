//! The message types that flow between SpatialMind stages, defined in one place.
//!
//! Every message has a small structured part (`serde`, carried as JSON) and, for large
//! payloads, a raw binary part (pixels, depth, masks, points) that the producer writes once
//! into shared memory and every consumer reads in place. This crate only defines the types
//! and the binary layouts; `sm-runtime` moves them. [`PortType`] names are what graph
//! validation compares when it checks a wiring.

use serde::{Deserialize, Serialize};

/// The type of a port, as named in stage descriptors and checked by `smrun check`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PortType {
    /// [`Frame`] + RGB8 pixels (row-major, `width * height * 3` bytes).
    Frame,
    /// [`Depth`] + depth pixels in metres as little-endian `f32` (0 = invalid).
    Depth,
    /// [`CameraIntrinsics`].
    Camera,
    /// [`Query`].
    Query,
    /// [`Grounding`].
    Grounding,
    /// [`FrameSet`] (indices kept by a filter).
    FrameSet,
    /// [`KeyFrames`].
    KeyFrames,
    /// [`Detections`].
    Detections,
    /// [`ObjectPoints`] + `f32` xyz triples.
    ObjectPoints,
    /// [`Similarity`].
    Similarity,
    /// [`Poses`].
    Poses,
    /// [`Tree`].
    Tree,
    /// `sm_memory::Memory` as JSON.
    Memory,
    /// [`MemoryImage`] + RGB8 pixels of the rendered BEV memory.
    MemoryImage,
    /// [`Answer`].
    Answer,
    /// [`Control`].
    Control,
    /// Test payloads of the runtime's own test stages.
    Bytes,
}

impl PortType {
    /// The name used in graph files and error messages.
    pub fn name(self) -> &'static str {
        match self {
            PortType::Frame => "Frame",
            PortType::Depth => "Depth",
            PortType::Camera => "Camera",
            PortType::Query => "Query",
            PortType::Grounding => "Grounding",
            PortType::FrameSet => "FrameSet",
            PortType::KeyFrames => "KeyFrames",
            PortType::Detections => "Detections",
            PortType::ObjectPoints => "ObjectPoints",
            PortType::Similarity => "Similarity",
            PortType::Poses => "Poses",
            PortType::Tree => "Tree",
            PortType::Memory => "Memory",
            PortType::MemoryImage => "MemoryImage",
            PortType::Answer => "Answer",
            PortType::Control => "Control",
            PortType::Bytes => "Bytes",
        }
    }
}

/// Pixel layout of a binary image payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PixelFormat {
    /// 3 bytes per pixel, R G B.
    Rgb8,
    /// 4-byte little-endian f32 metres per pixel, 0 = invalid.
    DepthF32,
    /// 1 byte per pixel (instance ids or a binary mask).
    Mono8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::DepthF32 => 4,
            PixelFormat::Mono8 => 1,
        }
    }
}

/// Header of one video frame; the pixels follow as the binary part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Index in the input video buffer (0-based).
    pub index: u64,
    /// Capture time, nanoseconds from the start of the video.
    pub timestamp_ns: u64,
    pub width: u32,
    pub height: u32,
    pub format: PixelFormat,
    /// Total number of frames in the buffer, when the source knows it.
    pub total: Option<u64>,
}

/// Header of one depth map (metres, f32); pixels follow as the binary part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Depth {
    pub index: u64,
    pub width: u32,
    pub height: u32,
    /// Where the depth came from: `"sensor"`, `"model:<name>"`, `"oracle"`.
    pub source: String,
    /// True when the values are metric (false for relative depth before scale alignment).
    pub metric: bool,
}

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraIntrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

/// The user's question.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Query {
    /// Question id (VSI-Bench `id`) when it comes from a question file.
    pub id: Option<String>,
    pub text: String,
    /// Multiple-choice options, e.g. `["A. chair", "B. table"]`; empty for numeric/free form.
    pub options: Vec<String>,
    /// VSI-Bench question type when known.
    pub question_type: Option<String>,
}

/// A label with a weight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeightedLabel {
    /// Label in the detector's vocabulary.
    pub label: String,
    /// The word of the question it came from.
    pub phrase: String,
    pub weight: f64,
}

/// Output of task grounding: ranked targets and weighted cues.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grounding {
    /// Ranked, most relevant first.
    pub targets: Vec<WeightedLabel>,
    pub cues: Vec<WeightedLabel>,
}

/// A set of frame indices (e.g. the frames a filter kept).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameSet {
    pub indices: Vec<u64>,
    /// Number of frames considered.
    pub total: u64,
}

/// The current key frame selection. A new revision replaces the previous one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyFrames {
    pub revision: u64,
    pub budget: u64,
    /// Selected frame indices, ascending.
    pub indices: Vec<u64>,
    /// Accumulated utility score per selected frame (same order as `indices`).
    pub scores: Vec<f64>,
    /// Frames that were scored by the detector to reach this selection.
    pub scored: Vec<u64>,
}

/// One detection in original image pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// `[x1, y1, x2, y2]` in original image pixels.
    pub bbox: [f32; 4],
    pub label: String,
    pub score: f32,
}

/// Detections of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detections {
    pub index: u64,
    pub detections: Vec<Detection>,
    /// Stage kind that produced them (`detect.centernet`, `detect.oracle`, ...).
    pub source: String,
}

/// One object's points inside an [`ObjectPoints`] message's binary part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectPointsEntry {
    /// Index into the frame's [`Detections`].
    pub detection: u32,
    pub label: String,
    pub score: f32,
    pub bbox: [f32; 4],
    /// Offset (in points, not bytes) into the binary part.
    pub offset: u64,
    /// Number of xyz points.
    pub count: u64,
}

/// Per-object 3D points of one frame in that frame's camera coordinates
/// (`points_in_camera`, x right, y down, z forward, metres); the binary part holds
/// little-endian `f32` xyz triples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectPoints {
    /// Stage kind that produced the points (`segment.depth`, `segment.oracle`, ...; empty
    /// when unknown), so that downstream provenance names an oracle segmenter.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub source: String,
    pub index: u64,
    pub objects: Vec<ObjectPointsEntry>,
}

/// Cosine similarity between key frame image embeddings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    /// Frame indices, in matrix order.
    pub indices: Vec<u64>,
    /// Row-major `n x n`.
    pub matrix: Vec<f64>,
}

/// A rigid transform as a row-major 4x4 matrix.
pub type Mat4 = [[f64; 4]; 4];

/// Camera poses of the key frames in the root camera's frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Poses {
    pub root: u64,
    /// `(frame index, root_from_camera)`.
    pub poses: Vec<(u64, Mat4)>,
    /// Key frames that could not be aligned and were left out.
    pub unaligned: Vec<u64>,
}

/// One edge of the alignment tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TreeEdge {
    pub a: u64,
    pub b: u64,
    /// Image similarity.
    pub weight: f64,
    pub inliers: u32,
    pub rmse_m: f64,
}

/// The maximum spanning tree used for alignment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    pub root: u64,
    pub edges: Vec<TreeEdge>,
}

/// Header of a rendered BEV memory image; RGB8 pixels follow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemoryImage {
    pub width: u32,
    pub height: u32,
    /// The text block of object boxes that accompanies the image in the prompt.
    pub text: String,
    /// Prompt format: `bev+text`, `text` or `points`.
    pub format: String,
}

/// An answerer's reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Answer {
    pub question_id: Option<String>,
    pub question: String,
    /// Raw text of the answerer.
    pub raw: String,
    /// Parsed answer: an option letter for multiple choice, a number for numeric questions.
    pub parsed: Option<serde_json::Value>,
    pub ms: f64,
    /// Stage kind that answered.
    pub backend: String,
}

/// Run-time control messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// Change the key frame budget.
    SetBudget(u64),
    /// The producer has sent everything it will send.
    EndOfStream,
}

/// Request meta of the detector service (`DetectService`, docs/PIPELINE.md): the frames to
/// score; empty asks for the vocabulary only. One definition for the detector stages and
/// their clients (grounding, the sampler).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectRequest {
    #[serde(default)]
    pub indices: Vec<u64>,
}

/// Response meta of the detector service: one [`Detections`] per requested index, in
/// request order, and the labels the detector can produce. `error` is set (and `detections`
/// empty) when the request could not be served; the detector stage fails right after
/// answering.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectResponse {
    #[serde(default)]
    pub detections: Vec<Detections>,
    #[serde(default)]
    pub vocabulary: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Request meta of the matcher service (`MatchService`, docs/PIPELINE.md): the pixel
/// matches between video frames `a` and `b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MatchRequest {
    pub a: u64,
    pub b: u64,
}

/// Response meta of the matcher service. The blob holds `matches` records of five `f32`
/// ([`MATCH_RECORD`]): pixel x, y in `a`, pixel x, y in `b`, score. `error` is set (and the
/// blob empty) when the request could not be served; the matcher stage fails right after
/// answering.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MatchResponse {
    pub a: u64,
    pub b: u64,
    pub matches: usize,
    /// The matcher's stage kind (`match.xfeat`), for provenance.
    pub matcher: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// `f32` values per match in a [`MatchResponse`] blob.
pub const MATCH_RECORD: usize = 5;

/// One pixel correspondence: pixel in frame a, pixel in frame b, matcher score.
pub type PixelMatch = ([f32; 2], [f32; 2], f32);

/// Pixel matches `(pixel in a, pixel in b, score)` as a [`MatchResponse`] blob's values.
pub fn match_values(matches: &[PixelMatch]) -> Vec<f32> {
    matches
        .iter()
        .flat_map(|(p, q, s)| [p[0], p[1], q[0], q[1], *s])
        .collect()
}

/// The pixel matches of a [`MatchResponse`] blob; `None` when its length is not
/// `matches` records.
pub fn matches_from_values(values: &[f32], matches: usize) -> Option<Vec<PixelMatch>> {
    (values.len() == matches * MATCH_RECORD).then(|| {
        values
            .chunks_exact(MATCH_RECORD)
            .map(|v| ([v[0], v[1]], [v[2], v[3]], v[4]))
            .collect()
    })
}
