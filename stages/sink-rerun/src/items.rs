//! Typed log calls: one per kind of pipeline output, each validating its payload against
//! its header before anything is sent (a mismatch is counted, not logged half-way).

use std::collections::BTreeMap;

use rerun::archetypes::{
    Boxes2D, Boxes3D, DepthImage, Image, LineStrips3D, Pinhole, Points3D, TextDocument,
    Transform3D, TransformAxes3D, ViewCoordinates,
};
use rerun::components::{Color, MediaType};
use rerun::datatypes::{Angle, ChannelDatatype, Mat3x3, RotationAxisAngle};
use sm_memory::Memory;
use sm_messages::{
    Answer, CameraIntrinsics, Depth, Detections, Frame, Mat4, MemoryImage, PixelFormat, Query, Tree,
};

use crate::error::SinkError;
use crate::geometry::{is_affine, mat3_column_major, translation};
use crate::logger::RerunLogger;
use crate::paths;

/// Colour of the root camera's frustum.
pub const ROOT_CAMERA_COLOUR: [u8; 3] = [255, 200, 0];
/// Colour of the other key frame frustums.
pub const CAMERA_COLOUR: [u8; 3] = [120, 160, 255];
/// Colour of spanning-tree edges.
pub const TREE_COLOUR: [u8; 3] = [255, 120, 0];
/// Colour of the chronological chain.
pub const CHAIN_COLOUR: [u8; 3] = [170, 170, 170];
/// Colour of clouds that matched no memory object.
pub const UNASSIGNED_COLOUR: [u8; 3] = [128, 128, 128];
/// Distance of the drawn image plane from the camera centre, metres (frustum size).
const IMAGE_PLANE_DISTANCE_M: f32 = 0.25;

/// `world_from_root_camera` used until a memory supplies the levelled one: it only turns
/// the camera convention (x right, y down, z forward) into z up, so the room is upright
/// before levelling. Rows: world x = camera x, world y = camera z, world z = -camera y.
pub const CAMERA_TO_Z_UP: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

fn colour(rgb: [u8; 3]) -> Color {
    Color::from_rgb(rgb[0], rgb[1], rgb[2])
}

/// Rigid/affine transform as a Rerun `Transform3D` (parent_from_child).
fn transform(parent_from_child: &Mat4) -> Transform3D {
    let t = translation(parent_from_child);
    Transform3D::from_translation_mat3x3(
        [t[0] as f32, t[1] as f32, t[2] as f32],
        Mat3x3(mat3_column_major(parent_from_child)),
    )
}

fn bad(entity: &str, reason: impl Into<String>) -> SinkError {
    SinkError::BadPayload {
        entity: entity.to_owned(),
        reason: reason.into(),
    }
}

fn expected_len(width: u32, height: u32, bytes_per_pixel: usize) -> Option<usize> {
    (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(bytes_per_pixel))
}

/// What every recording starts with: the z-up world and the provisional root transform.
pub(crate) fn log_static_setup(logger: &mut RerunLogger) {
    // Errors are counted inside log_static; the stream stays usable without them.
    let _ = logger.log_static(paths::WORLD, &ViewCoordinates::RIGHT_HAND_Z_UP());
    let _ = logger.log_static(paths::ROOT, &transform(&CAMERA_TO_Z_UP));
}

impl RerunLogger {
    /// An input frame (RGB8 or Mono8) at `frames/image`, on its own frame index and video time.
    pub fn log_frame(&mut self, frame: &Frame, pixels: &[u8]) -> Result<(), SinkError> {
        let entity = paths::FRAME_IMAGE;
        let bpp = frame.format.bytes_per_pixel();
        let Some(len) = expected_len(frame.width, frame.height, bpp) else {
            return Err(self.fail(bad(entity, "image size overflows")));
        };
        if pixels.len() != len {
            return Err(self.fail(bad(
                entity,
                format!(
                    "{}x{} {:?} needs {len} bytes, got {}",
                    frame.width,
                    frame.height,
                    frame.format,
                    pixels.len()
                ),
            )));
        }
        let resolution = [frame.width, frame.height];
        let image = match frame.format {
            PixelFormat::Rgb8 => Image::from_rgb24(pixels.to_vec(), resolution),
            PixelFormat::Mono8 => Image::from_l8(pixels.to_vec(), resolution),
            PixelFormat::DepthF32 => {
                return Err(self.fail(bad(entity, "a depth payload on the frame port")));
            }
        };
        self.set_frame(frame.index);
        self.set_video_time(frame.timestamp_ns);
        let result = self.log(entity, &image);
        self.clear_video_time();
        result
    }

    /// A depth map (f32 metres, 0 = invalid) at `frames/depth` with meter = 1.
    pub fn log_depth(&mut self, depth: &Depth, pixels: &[u8]) -> Result<(), SinkError> {
        let entity = paths::FRAME_DEPTH;
        let Some(len) = expected_len(depth.width, depth.height, 4) else {
            return Err(self.fail(bad(entity, "depth size overflows")));
        };
        if pixels.len() != len {
            return Err(self.fail(bad(
                entity,
                format!(
                    "{}x{} f32 depth needs {len} bytes, got {}",
                    depth.width,
                    depth.height,
                    pixels.len()
                ),
            )));
        }
        let image = DepthImage::from_data_type_and_bytes(
            pixels.to_vec(),
            [depth.width, depth.height],
            ChannelDatatype::F32,
        )
        .with_meter(1.0_f32);
        self.set_frame(depth.index);
        self.log(entity, &image)
    }

    /// Detections of one frame at `frames/detections`, labelled `"<label> <score>"`.
    /// A frame without detections logs an empty batch, so the previous frame's boxes do not
    /// linger while scrubbing.
    pub fn log_detections(&mut self, detections: &Detections) -> Result<(), SinkError> {
        let entity = paths::DETECTIONS;
        let valid: Vec<_> = detections
            .detections
            .iter()
            .filter(|d| {
                d.bbox.iter().all(|v| v.is_finite())
                    && d.bbox[2] >= d.bbox[0]
                    && d.bbox[3] >= d.bbox[1]
            })
            .collect();
        let invalid = detections.detections.len() - valid.len();
        if invalid > 0 {
            self.skip(format!(
                "{entity}: {invalid} boxes of frame {} are not finite x1<=x2, y1<=y2",
                detections.index
            ));
        }
        let boxes = Boxes2D::from_mins_and_sizes(
            valid.iter().map(|d| (d.bbox[0], d.bbox[1])),
            valid
                .iter()
                .map(|d| (d.bbox[2] - d.bbox[0], d.bbox[3] - d.bbox[1])),
        )
        .with_labels(valid.iter().map(|d| format!("{} {:.2}", d.label, d.score)));
        self.set_frame(detections.index);
        self.log(entity, &boxes)
    }

    /// A key frame's camera at `world/root/cameras/<frame>`: its `root_from_camera` and a
    /// pinhole (the viewer draws the frustum); the root is gold and thicker. Without
    /// intrinsics only the camera axes are drawn, and the missing frustum is counted.
    pub fn log_camera(
        &mut self,
        frame: u64,
        root_from_camera: &Mat4,
        intrinsics: Option<&CameraIntrinsics>,
        is_root: bool,
    ) -> Result<(), SinkError> {
        let entity = paths::camera(frame);
        if !is_affine(root_from_camera) {
            return Err(self.fail(bad(
                &entity,
                "root_from_camera is not a finite affine transform",
            )));
        }
        self.set_frame(frame);
        self.log(&entity, &transform(root_from_camera))?;
        match intrinsics {
            Some(k) if k.fx > 0.0 && k.fy > 0.0 && k.width > 0 && k.height > 0 => {
                let (rgb, width) = if is_root {
                    (ROOT_CAMERA_COLOUR, 3.0)
                } else {
                    (CAMERA_COLOUR, 1.0)
                };
                let pinhole = Pinhole::from_focal_length_and_resolution(
                    [k.fx as f32, k.fy as f32],
                    [k.width as f32, k.height as f32],
                )
                .with_principal_point([k.cx as f32, k.cy as f32])
                .with_image_plane_distance(IMAGE_PLANE_DISTANCE_M)
                .with_color(colour(rgb))
                .with_line_width(rerun::components::Radius::new_ui_points(width));
                self.log(&entity, &pinhole)
            }
            _ => {
                self.skip(format!("{entity}: no valid intrinsics, frustum not drawn"));
                self.log(&entity, &TransformAxes3D::new(IMAGE_PLANE_DISTANCE_M))
            }
        }
    }

    /// The spanning tree at `world/root/tree`: one 2-point strip per edge between camera
    /// centres (`root_from_camera` translations), labelled with the edge weight. Edges with
    /// an endpoint that has no pose are counted as skipped. Returns the number of edges drawn.
    pub fn log_tree(
        &mut self,
        tree: &Tree,
        centres: &BTreeMap<u64, [f64; 3]>,
        frame: u64,
    ) -> Result<usize, SinkError> {
        let mut strips = Vec::new();
        let mut labels = Vec::new();
        for edge in &tree.edges {
            match (centres.get(&edge.a), centres.get(&edge.b)) {
                (Some(a), Some(b)) => {
                    strips.push(vec![f32x3(*a), f32x3(*b)]);
                    labels.push(format!("{:.3}", edge.weight));
                }
                _ => self.skip(format!(
                    "{}: edge {}-{} has an endpoint without a pose",
                    paths::TREE,
                    edge.a,
                    edge.b
                )),
            }
        }
        let drawn = strips.len();
        let lines = LineStrips3D::new(strips)
            .with_labels(labels)
            .with_colors([colour(TREE_COLOUR)])
            .with_radii([rerun::components::Radius::new_ui_points(2.0)]);
        self.set_frame(frame);
        self.log(paths::TREE, &lines)?;
        Ok(drawn)
    }

    /// The chronological chain at `world/root/chain`: one strip through the camera centres
    /// in frame order (hidden in the main view by the blueprint).
    pub fn log_chain(
        &mut self,
        centres: &BTreeMap<u64, [f64; 3]>,
        frame: u64,
    ) -> Result<(), SinkError> {
        let strip: Vec<[f32; 3]> = centres.values().map(|c| f32x3(*c)).collect();
        let lines = LineStrips3D::new([strip])
            .with_labels(["chronological chain"])
            .with_colors([colour(CHAIN_COLOUR)]);
        self.set_frame(frame);
        self.log(paths::CHAIN, &lines)
    }

    /// One cloud (root-frame points) at `entity` in `rgb` at the observing frame's time.
    pub fn log_cloud(
        &mut self,
        entity: &str,
        points_in_root: &[[f32; 3]],
        rgb: [u8; 3],
        frame: u64,
    ) -> Result<(), SinkError> {
        let finite: Vec<[f32; 3]> = points_in_root
            .iter()
            .copied()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .collect();
        if finite.len() != points_in_root.len() {
            self.skip(format!(
                "{entity}: {} non-finite points",
                points_in_root.len() - finite.len()
            ));
        }
        let points = Points3D::new(finite)
            .with_colors([colour(rgb)])
            .with_radii([rerun::components::Radius::new_ui_points(2.0)]);
        self.set_frame(frame);
        self.log(entity, &points)
    }

    /// The memory's levelling as the static `world_from_root_camera` of `world/root`
    /// (replacing the provisional [`CAMERA_TO_Z_UP`]), and the fused boxes at `world/boxes`
    /// (memory coordinates, yaw about +z, memory colours, labels `"<label> #<id>"`).
    pub fn log_memory_boxes(&mut self, memory: &Memory, frame: u64) -> Result<(), SinkError> {
        if let Some(world_from_root) = &memory.world_from_root_camera {
            if is_affine(world_from_root) {
                self.log_static(paths::ROOT, &transform(world_from_root))?;
            } else {
                self.skip(format!(
                    "{}: world_from_root_camera is not affine, kept the unlevelled view",
                    paths::ROOT
                ));
            }
        }
        let objects: Vec<_> = memory
            .objects
            .iter()
            .filter(|o| {
                o.bbox
                    .centre
                    .iter()
                    .chain(&o.bbox.size)
                    .all(|v| v.is_finite())
                    && o.bbox.yaw.is_finite()
            })
            .collect();
        if objects.len() != memory.objects.len() {
            self.skip(format!(
                "{}: {} objects with non-finite boxes",
                paths::BOXES,
                memory.objects.len() - objects.len()
            ));
        }
        let boxes = Boxes3D::from_centers_and_sizes(
            objects.iter().map(|o| f32x3(o.bbox.centre)),
            objects.iter().map(|o| f32x3(o.bbox.size)),
        )
        .with_rotation_axis_angles(objects.iter().map(|o| {
            RotationAxisAngle::new([0.0_f32, 0.0, 1.0], Angle::from_radians(o.bbox.yaw as f32))
        }))
        .with_colors(objects.iter().map(|o| colour(o.colour)))
        .with_labels(objects.iter().map(|o| format!("{} #{}", o.label, o.id)));
        self.set_frame(frame);
        self.log(paths::BOXES, &boxes)
    }

    /// The rendered BEV memory at `memory/bev` and its text block at `memory/text`.
    pub fn log_memory_image(
        &mut self,
        image: &MemoryImage,
        pixels: &[u8],
        frame: u64,
    ) -> Result<(), SinkError> {
        let entity = paths::MEMORY_BEV;
        let Some(len) = expected_len(image.width, image.height, 3) else {
            return Err(self.fail(bad(entity, "image size overflows")));
        };
        self.set_frame(frame);
        let text = TextDocument::new(format!("format: {}\n\n{}", image.format, image.text))
            .with_media_type(MediaType::plain_text());
        self.log(paths::MEMORY_TEXT, &text)?;
        if image.width == 0 || image.height == 0 {
            // `text`/`points` prompt formats carry no image; nothing is missing.
            return Ok(());
        }
        if pixels.len() != len {
            return Err(self.fail(bad(
                entity,
                format!(
                    "{}x{} RGB needs {len} bytes, got {}",
                    image.width,
                    image.height,
                    pixels.len()
                ),
            )));
        }
        self.log(
            entity,
            &Image::from_rgb24(pixels.to_vec(), [image.width, image.height]),
        )
    }

    /// The question (with its options) at `qa/question`.
    pub fn log_question(&mut self, query: &Query, frame: u64) -> Result<(), SinkError> {
        let mut text = format!("**{}**\n", query.text);
        if let Some(id) = &query.id {
            text.push_str(&format!("\nid: `{id}`"));
        }
        if let Some(kind) = &query.question_type {
            text.push_str(&format!("\ntype: `{kind}`"));
        }
        for option in &query.options {
            text.push_str(&format!("\n- {option}"));
        }
        self.set_frame(frame);
        self.log(
            paths::QUESTION,
            &TextDocument::new(text).with_media_type(MediaType::markdown()),
        )
    }

    /// The answer (raw text, parsed value, backend, latency) at `qa/answer`.
    pub fn log_answer(&mut self, answer: &Answer, frame: u64) -> Result<(), SinkError> {
        let parsed = answer
            .parsed
            .as_ref()
            .map_or_else(|| "(unparsed)".to_owned(), |v| v.to_string());
        let text = format!(
            "**{parsed}**\n\nraw: {}\n\nbackend: `{}`, {:.1} ms\n\nquestion: {}",
            answer.raw, answer.backend, answer.ms, answer.question
        );
        self.set_frame(frame);
        self.log(
            paths::ANSWER,
            &TextDocument::new(text).with_media_type(MediaType::markdown()),
        )
    }

    /// Clears an entity and its children from `frame` on (used when a revision removes a
    /// camera or re-assigns clouds).
    pub fn clear(&mut self, entity: &str, frame: u64) -> Result<(), SinkError> {
        self.set_frame(frame);
        self.log(entity, &rerun::archetypes::Clear::recursive())
    }
}

fn f32x3(v: [f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}
