//! Detector recall on real frames against projected 3D ground truth.
//!
//! The real ScanNet frames come with posed cameras and 3D object boxes but no 2D boxes, so
//! the 2D ground truth is made here: every 3D box is projected into every frame. That tells
//! whether the COCO detectors find real furniture in real footage, which the synthetic
//! scenes cannot.
//!
//! Limits, stated in the bench's output too:
//! - there is no depth, so occlusion is not tested: a box hidden behind a nearer object still
//!   counts as visible when its projection passes the [`VisibilityRule`];
//! - the annotated boxes are axis-aligned in the pose's world frame (ScanNet's
//!   `unaligned_*` boxes), not fitted to the object, so their projections are looser than a
//!   hand-drawn 2D box; recall is therefore also reported at IoU 0.3.
//!
//! Boxes crossing the camera's near plane are clipped against it (exactly: the projection of
//! the clipped solid is the projection of the corners in front plus the edge crossings), not
//! skipped. A box that is mostly behind or beside the camera then projects to a very large
//! region of which little lies in the image, and the visible-fraction rule drops it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;
use sm_messages::Detection;

use super::{iou, Detector};
use crate::error::{input, PerceiveError, Result};
use crate::image_io::{load_rgb, RgbImage};

/// Environment variable naming the folder that holds `scannet0000/`.
pub const DATA_ENV: &str = "SM_REAL_DATA";
/// The scene folder under the data root.
pub const SCENE_DIR: &str = "scannet0000";
/// The annotation file inside the scene folder.
pub const ANNOTATIONS_FILE: &str = "scene0000_00_annotations.json";

/// ScanNet label -> COCO-80 class, `None` where COCO has no such class.
///
/// The ScanNet names are the 18 benchmark classes (plus a few synonyms). COCO has only
/// "dining table", whose annotations in practice cover any table top people sit at, so both
/// `table` and `desk` map to it; `counter` does not (COCO has no counter and its detectors
/// do not fire "dining table" on worktops consistently). Objects whose label maps to `None`
/// are not scored and are listed as skipped.
pub const SCANNET_TO_COCO: &[(&str, Option<&str>)] = &[
    ("bed", Some("bed")),
    ("chair", Some("chair")),
    ("sofa", Some("couch")),
    ("couch", Some("couch")),
    ("table", Some("dining table")),
    ("desk", Some("dining table")),
    ("toilet", Some("toilet")),
    ("sink", Some("sink")),
    ("refrigerator", Some("refrigerator")),
    ("fridge", Some("refrigerator")),
    ("tv", Some("tv")),
    ("television", Some("tv")),
    ("cabinet", None),
    ("door", None),
    ("window", None),
    ("bookshelf", None),
    ("picture", None),
    ("counter", None),
    ("curtain", None),
    ("showercurtrain", None),
    ("bathtub", None),
    ("garbagebin", None),
];

/// The COCO class of a ScanNet label; `None` when it has none or the label is unknown.
pub fn coco_class(scannet_label: &str) -> Option<&'static str> {
    SCANNET_TO_COCO
        .iter()
        .find(|(name, _)| *name == scannet_label)
        .and_then(|(_, coco)| *coco)
}

/// The data root: `SM_REAL_DATA` when set, else `shared/data/real` beside the workspace
/// (`../shared/data/real` from the workspace root), where the research data lives outside
/// the repository.
pub fn default_data_root() -> PathBuf {
    if let Some(root) = std::env::var_os(DATA_ENV).filter(|v| !v.is_empty()) {
        return PathBuf::from(root);
    }
    // This crate sits at <workspace>/stages/perceive; three levels up is the workspace's
    // parent.
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .ancestors()
        .nth(3)
        .unwrap_or(manifest)
        .join("shared/data/real")
}

/// The scene folder for `dir`: `dir` itself when it holds the annotation file, else
/// `dir/scannet0000` (so both the data root and the scene folder are accepted).
pub fn scene_dir(dir: &Path) -> PathBuf {
    if dir.join(ANNOTATIONS_FILE).is_file() {
        dir.to_path_buf()
    } else {
        dir.join(SCENE_DIR)
    }
}

/// The annotation file, as far as this check reads it (other fields are ignored).
#[derive(Debug, Clone, Deserialize)]
pub struct Annotations {
    pub intrinsics_color_4x4: [[f64; 4]; 4],
    pub image_size_wh: [u32; 2],
    pub frames: Vec<AnnotatedFrame>,
    pub objects: Vec<AnnotatedObject>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct AnnotatedFrame {
    /// File name inside the scene folder.
    pub image: String,
    pub cam_to_world_4x4: [[f64; 4]; 4],
}

#[derive(Debug, Clone, Deserialize)]
pub struct AnnotatedObject {
    pub name: String,
    /// Box centre in the poses' world frame (metres).
    pub unaligned_center: [f64; 3],
    /// Box extent along the world axes (metres).
    pub unaligned_size: [f64; 3],
}

/// Reads and parses the annotation file.
pub fn load_annotations(path: &Path) -> Result<Annotations> {
    let text = std::fs::read_to_string(path).map_err(|e| PerceiveError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    serde_json::from_str(&text).map_err(|e| PerceiveError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// COCO classes of the scene's annotated objects: the classes whose detections can be
/// judged right or wrong here. Detections of other classes (chairs, say, which this scene
/// shows but does not annotate) cannot.
pub fn annotated_coco_classes(annotations: &Annotations) -> BTreeSet<&'static str> {
    annotations
        .objects
        .iter()
        .filter_map(|o| coco_class(&o.name))
        .collect()
}

/// Scene labels with no COCO class, sorted and unique.
pub fn skipped_labels(annotations: &Annotations) -> Vec<String> {
    let labels: BTreeSet<&str> = annotations
        .objects
        .iter()
        .filter(|o| coco_class(&o.name).is_none())
        .map(|o| o.name.as_str())
        .collect();
    labels.into_iter().map(str::to_string).collect()
}

/// The colour camera: the pipeline's own intrinsics type.
pub type Pinhole = sm_messages::CameraIntrinsics;

/// Intrinsics from a 4x4 (or 3x3 padded) matrix `[[fx, 0, cx, 0], [0, fy, cy, 0], ...]`.
pub fn pinhole_from_4x4(k: &[[f64; 4]; 4], width: u32, height: u32) -> Result<Pinhole> {
    let camera = Pinhole {
        fx: k[0][0],
        fy: k[1][1],
        cx: k[0][2],
        cy: k[1][2],
        width,
        height,
    };
    let finite = [camera.fx, camera.fy, camera.cx, camera.cy]
        .iter()
        .all(|v| v.is_finite());
    if !finite || camera.fx <= 0.0 || camera.fy <= 0.0 || width == 0 || height == 0 {
        return Err(input(format!(
            "unusable intrinsics {k:?} for a {width}x{height} image"
        )));
    }
    Ok(camera)
}

/// Pixel position of a camera-frame point (x right, y down, z forward); `z` must be > 0.
pub fn project(camera: &Pinhole, p: [f64; 3]) -> [f64; 2] {
    [
        camera.fx * p[0] / p[2] + camera.cx,
        camera.fy * p[1] / p[2] + camera.cy,
    ]
}

/// A rigid transform `p' = R p + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl Rigid {
    pub const IDENTITY: Rigid = Rigid {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0; 3],
    };

    /// From a homogeneous 4x4 matrix. Rejects non-finite entries (ScanNet marks lost
    /// tracking with `-inf` poses) and non-rotations, since the inverse below assumes
    /// `R^-1 = R^T`.
    pub fn from_4x4(m: &[[f64; 4]; 4]) -> Result<Rigid> {
        if !m.iter().flatten().all(|v| v.is_finite()) {
            return Err(input(format!("pose has non-finite entries: {m:?}")));
        }
        let rotation = [
            [m[0][0], m[0][1], m[0][2]],
            [m[1][0], m[1][1], m[1][2]],
            [m[2][0], m[2][1], m[2][2]],
        ];
        // Six-decimal poses are orthonormal to ~1e-6.
        const TOLERANCE: f64 = 1e-3;
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| rotation[i][k] * rotation[j][k]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                if (dot - want).abs() > TOLERANCE {
                    return Err(input(format!("pose is not rigid: {m:?}")));
                }
            }
        }
        let bottom = m[3];
        if bottom[0].abs() > TOLERANCE
            || bottom[1].abs() > TOLERANCE
            || bottom[2].abs() > TOLERANCE
            || (bottom[3] - 1.0).abs() > TOLERANCE
        {
            return Err(input(format!("pose's last row is not [0, 0, 0, 1]: {m:?}")));
        }
        Ok(Rigid {
            rotation,
            translation: [m[0][3], m[1][3], m[2][3]],
        })
    }

    /// The inverse: `R^T`, `-R^T t`.
    pub fn inverse(&self) -> Rigid {
        let r = &self.rotation;
        let rotation = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let t = self.translation;
        let translation = [0, 1, 2]
            .map(|i| -(rotation[i][0] * t[0] + rotation[i][1] * t[1] + rotation[i][2] * t[2]));
        Rigid {
            rotation,
            translation,
        }
    }

    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        [0, 1, 2].map(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + self.translation[i])
    }
}

/// The 8 corners of an axis-aligned box; corner `i` takes the upper bound on axis `a` when
/// bit `a` of `i` is set (so corners sharing an edge differ in one bit).
pub fn box_corners(center: [f64; 3], size: [f64; 3]) -> [[f64; 3]; 8] {
    std::array::from_fn(|i| {
        [0, 1, 2].map(|a| {
            let sign = if i & (1 << a) != 0 { 0.5 } else { -0.5 };
            center[a] + sign * size[a]
        })
    })
}

/// A box's projection into one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// `[x1, y1, x2, y2]` around the projection of the part in front of the near plane, not
    /// limited to the image.
    pub full: [f64; 4],
    /// `full` clipped to the image; `None` when they do not overlap.
    pub clipped: Option<[f64; 4]>,
    /// The box centre's pixel, `None` when the centre is not in front of the near plane.
    pub centre: Option<[f64; 2]>,
}

fn area(b: [f64; 4]) -> f64 {
    (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
}

impl Projection {
    /// Share of the projection that lies in the image (0 when none does).
    pub fn visible_fraction(&self) -> f64 {
        let full = area(self.full);
        match self.clipped {
            Some(c) if full > 0.0 => area(c) / full,
            _ => 0.0,
        }
    }
}

/// Projects a box given by its corners in the camera frame ([`box_corners`] order), after
/// clipping it against the plane `z = near_m`. `None` when no part of it is in front.
pub fn project_box(
    corners_in_camera: &[[f64; 3]; 8],
    centre_in_camera: [f64; 3],
    camera: &Pinhole,
    near_m: f64,
) -> Option<Projection> {
    let mut front: Vec<[f64; 3]> = corners_in_camera
        .iter()
        .copied()
        .filter(|p| p[2] > near_m)
        .collect();
    if front.is_empty() {
        return None;
    }
    // Where the box's edges cross the near plane: the clipped solid's new corners.
    for i in 0..8 {
        for a in 0..3 {
            let j = i | (1 << a);
            if j == i {
                continue;
            }
            let (p, q) = (corners_in_camera[i], corners_in_camera[j]);
            if (p[2] > near_m) != (q[2] > near_m) {
                let t = (near_m - p[2]) / (q[2] - p[2]);
                front.push([0, 1, 2].map(|k| p[k] + t * (q[k] - p[k])));
            }
        }
    }
    let mut full = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in &front {
        // Edge crossings sit exactly on the plane; never divide by less than it.
        let [u, v] = project(camera, [p[0], p[1], p[2].max(near_m)]);
        full = [
            full[0].min(u),
            full[1].min(v),
            full[2].max(u),
            full[3].max(v),
        ];
    }
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let clipped = [
        full[0].clamp(0.0, w),
        full[1].clamp(0.0, h),
        full[2].clamp(0.0, w),
        full[3].clamp(0.0, h),
    ];
    let clipped = (area(clipped) > 0.0).then_some(clipped);
    let centre = (centre_in_camera[2] > near_m).then(|| project(camera, centre_in_camera));
    Some(Projection {
        full,
        clipped,
        centre,
    })
}

/// When a projected box counts as ground truth in a frame.
///
/// Without depth, occlusion cannot be checked: these rules only say the box is in view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisibilityRule {
    /// Near plane the boxes are clipped against (metres).
    pub near_m: f64,
    /// Least share of the projection inside the image. 0.3 rather than 0.5 because the
    /// centre rule already asks for the middle of the object to be in view, and large
    /// furniture seen from close (the sofa filling the bottom of frame 00102: 0.40) is
    /// clearly visible while most of its loose world-axis box falls outside.
    pub min_visible_fraction: f64,
    /// Least area of the clipped box (pixels): 32 x 32.
    pub min_area_px: f64,
}

impl Default for VisibilityRule {
    fn default() -> Self {
        VisibilityRule {
            near_m: 0.1,
            min_visible_fraction: 0.3,
            min_area_px: 32.0 * 32.0,
        }
    }
}

impl VisibilityRule {
    /// Whether `p` is visible enough: centre in the image, clipped area and visible share
    /// above the minimums.
    pub fn keeps(&self, p: &Projection, camera: &Pinhole) -> bool {
        let centre_in = p.centre.is_some_and(|[u, v]| {
            (0.0..f64::from(camera.width)).contains(&u)
                && (0.0..f64::from(camera.height)).contains(&v)
        });
        let big = p.clipped.is_some_and(|c| area(c) >= self.min_area_px);
        centre_in && big && p.visible_fraction() >= self.min_visible_fraction
    }
}

/// One object's projection into one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GtBox {
    pub frame: usize,
    /// Index into [`Annotations::objects`].
    pub object: usize,
    pub scannet_label: String,
    pub coco_label: Option<&'static str>,
    /// The clipped projection, `[x1, y1, x2, y2]` pixels.
    pub bbox: [f32; 4],
    pub visible_fraction: f64,
    /// Whether the [`VisibilityRule`] keeps it as ground truth. Boxes it drops are kept
    /// here so that a detection of a partly seen object is not called a false positive.
    pub kept: bool,
}

/// Every object's projection into every frame, per frame; objects wholly behind the camera
/// or outside the image are left out.
pub fn project_scene(annotations: &Annotations, rule: &VisibilityRule) -> Result<Vec<Vec<GtBox>>> {
    let [width, height] = annotations.image_size_wh;
    let camera = pinhole_from_4x4(&annotations.intrinsics_color_4x4, width, height)?;
    let mut frames = Vec::with_capacity(annotations.frames.len());
    for (f, frame) in annotations.frames.iter().enumerate() {
        let camera_from_world = Rigid::from_4x4(&frame.cam_to_world_4x4)
            .map_err(|e| input(format!("frame {}: {e}", frame.image)))?
            .inverse();
        let mut boxes = Vec::new();
        for (o, object) in annotations.objects.iter().enumerate() {
            let corners = box_corners(object.unaligned_center, object.unaligned_size)
                .map(|p| camera_from_world.apply(p));
            let centre = camera_from_world.apply(object.unaligned_center);
            let Some(p) = project_box(&corners, centre, &camera, rule.near_m) else {
                continue;
            };
            let Some(c) = p.clipped else {
                continue;
            };
            boxes.push(GtBox {
                frame: f,
                object: o,
                scannet_label: object.name.clone(),
                coco_label: coco_class(&object.name),
                bbox: c.map(|v| v as f32),
                visible_fraction: p.visible_fraction(),
                kept: rule.keeps(&p, &camera),
            });
        }
        frames.push(boxes);
    }
    Ok(frames)
}

/// A one-to-one assignment between ground truth and detections of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMatch {
    /// Per ground-truth box: the matched detection and the IoU.
    pub gt: Vec<Option<(usize, f32)>>,
    /// Per detection: the matched ground-truth box.
    pub detections: Vec<Option<usize>>,
}

/// Greedy matching by IoU: all same-label pairs with IoU >= `min_iou`, highest IoU first
/// (ties: earlier detection, then earlier box), each box and detection used once.
pub fn match_greedy(gt: &[(&str, [f32; 4])], detections: &[Detection], min_iou: f32) -> FrameMatch {
    let mut pairs: Vec<(f32, usize, usize)> = Vec::new();
    for (g, (label, bbox)) in gt.iter().enumerate() {
        for (d, det) in detections.iter().enumerate() {
            if det.label == *label {
                let overlap = iou(*bbox, det.bbox);
                if overlap >= min_iou && overlap > 0.0 {
                    pairs.push((overlap, d, g));
                }
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut result = FrameMatch {
        gt: vec![None; gt.len()],
        detections: vec![None; detections.len()],
    };
    for (overlap, d, g) in pairs {
        if result.gt[g].is_none() && result.detections[d].is_none() {
            result.gt[g] = Some((d, overlap));
            result.detections[d] = Some(g);
        }
    }
    result
}

/// Recall counts of one COCO class.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ClassRecall {
    pub gt: usize,
    pub hits_iou50: usize,
    pub hits_iou30: usize,
}

fn ratio(hits: usize, total: usize) -> Option<f64> {
    (total > 0).then(|| hits as f64 / total as f64)
}

impl ClassRecall {
    pub fn recall_iou50(&self) -> Option<f64> {
        ratio(self.hits_iou50, self.gt)
    }
    pub fn recall_iou30(&self) -> Option<f64> {
        ratio(self.hits_iou30, self.gt)
    }
}

/// A ground-truth box found at IoU >= 0.3.
#[derive(Debug, Clone, PartialEq)]
pub struct Hit {
    pub frame: usize,
    pub object: usize,
    pub label: String,
    pub iou: f32,
    pub score: f32,
}

/// Recall and false detections of one detector run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecallReport {
    /// Every COCO class the scene annotates, with its visible box count (0 possible).
    pub per_class: BTreeMap<String, ClassRecall>,
    pub overall: ClassRecall,
    /// Detections of annotated classes.
    pub annotated_class_detections: usize,
    /// Of those, matching no kept box at IoU >= 0.3 and overlapping no dropped (partly
    /// visible) box of their class at IoU >= 0.3.
    pub unmatched_detections: usize,
    /// Of those, unmatched but on a dropped box: neither right nor wrong.
    pub ignored_detections: usize,
    /// Detections of classes the scene does not annotate, per label: not judged.
    pub unannotated_class_detections: BTreeMap<String, usize>,
    pub hits: Vec<Hit>,
}

impl RecallReport {
    pub fn recall_iou50(&self) -> Option<f64> {
        self.overall.recall_iou50()
    }
    pub fn recall_iou30(&self) -> Option<f64> {
        self.overall.recall_iou30()
    }
}

/// Loose-match threshold: projected world-axis boxes are looser than drawn 2D boxes.
pub const LOOSE_IOU: f32 = 0.3;
/// The usual detection threshold.
pub const STRICT_IOU: f32 = 0.5;

/// Scores per-frame detections against per-frame projections (same frame order).
pub fn score_detections(
    gt_frames: &[Vec<GtBox>],
    detections: &[Vec<Detection>],
    annotated_classes: &BTreeSet<&str>,
) -> Result<RecallReport> {
    if gt_frames.len() != detections.len() {
        return Err(input(format!(
            "{} frames of ground truth but {} of detections",
            gt_frames.len(),
            detections.len()
        )));
    }
    let mut report = RecallReport {
        per_class: annotated_classes
            .iter()
            .map(|c| (c.to_string(), ClassRecall::default()))
            .collect(),
        ..RecallReport::default()
    };
    for (boxes, dets) in gt_frames.iter().zip(detections) {
        let kept: Vec<&GtBox> = boxes.iter().filter(|b| b.kept).collect();
        let scored: Vec<(&str, [f32; 4])> = kept
            .iter()
            .filter_map(|b| b.coco_label.map(|c| (c, b.bbox)))
            .collect();
        let scored_boxes: Vec<&&GtBox> = kept.iter().filter(|b| b.coco_label.is_some()).collect();
        let strict = match_greedy(&scored, dets, STRICT_IOU);
        let loose = match_greedy(&scored, dets, LOOSE_IOU);
        for (g, (label, _)) in scored.iter().enumerate() {
            let class = report.per_class.entry(label.to_string()).or_default();
            class.gt += 1;
            report.overall.gt += 1;
            if strict.gt[g].is_some() {
                class.hits_iou50 += 1;
                report.overall.hits_iou50 += 1;
            }
            if let Some((d, overlap)) = loose.gt[g] {
                class.hits_iou30 += 1;
                report.overall.hits_iou30 += 1;
                report.hits.push(Hit {
                    frame: scored_boxes[g].frame,
                    object: scored_boxes[g].object,
                    label: label.to_string(),
                    iou: overlap,
                    score: dets[d].score,
                });
            }
        }
        for (d, det) in dets.iter().enumerate() {
            if !annotated_classes.contains(det.label.as_str()) {
                *report
                    .unannotated_class_detections
                    .entry(det.label.clone())
                    .or_default() += 1;
                continue;
            }
            report.annotated_class_detections += 1;
            if loose.detections[d].is_some() {
                continue;
            }
            let on_dropped = boxes.iter().any(|b| {
                !b.kept
                    && b.coco_label == Some(det.label.as_str())
                    && iou(b.bbox, det.bbox) >= LOOSE_IOU
            });
            if on_dropped {
                report.ignored_detections += 1;
            } else {
                report.unmatched_detections += 1;
            }
        }
    }
    Ok(report)
}

/// The scene with its frames decoded and its boxes projected.
#[derive(Debug, Clone)]
pub struct RealBoxes {
    pub dir: PathBuf,
    pub annotations: Annotations,
    pub images: Vec<RgbImage>,
    /// Per frame, [`project_scene`]'s boxes.
    pub gt: Vec<Vec<GtBox>>,
}

impl RealBoxes {
    /// Loads `dir` (a scene folder holding [`ANNOTATIONS_FILE`] and the frames) and projects
    /// its boxes. The frames must have the annotated size, since the intrinsics are for it.
    pub fn load(dir: &Path, rule: &VisibilityRule) -> Result<RealBoxes> {
        let annotations = load_annotations(&dir.join(ANNOTATIONS_FILE))?;
        let [width, height] = annotations.image_size_wh;
        let mut images = Vec::with_capacity(annotations.frames.len());
        for frame in &annotations.frames {
            let path = dir.join(&frame.image);
            let image = load_rgb(&path)?;
            if (image.width, image.height) != (width, height) {
                return Err(PerceiveError::Image {
                    path,
                    message: format!(
                        "{}x{}, the intrinsics are for {width}x{height}",
                        image.width, image.height
                    ),
                });
            }
            images.push(image);
        }
        let gt = project_scene(&annotations, rule)?;
        Ok(RealBoxes {
            dir: dir.to_path_buf(),
            annotations,
            images,
            gt,
        })
    }

    /// Kept ground-truth boxes per frame (all labels).
    pub fn kept_per_frame(&self) -> Vec<usize> {
        self.gt
            .iter()
            .map(|f| f.iter().filter(|b| b.kept).count())
            .collect()
    }

    /// Kept ground-truth boxes with a COCO class: the ones recall is measured on.
    pub fn scored_boxes(&self) -> usize {
        self.gt
            .iter()
            .flatten()
            .filter(|b| b.kept && b.coco_label.is_some())
            .count()
    }

    /// Kept boxes without a COCO class, per ScanNet label.
    pub fn skipped_visible(&self) -> BTreeMap<String, usize> {
        let mut counts = BTreeMap::new();
        for b in self.gt.iter().flatten() {
            if b.kept && b.coco_label.is_none() {
                *counts.entry(b.scannet_label.clone()).or_default() += 1;
            }
        }
        counts
    }

    /// Runs `detector` on every frame, in one call (the detector batches as configured).
    pub fn detect(&self, detector: &mut dyn Detector) -> Result<Vec<Vec<Detection>>> {
        let views: Vec<_> = self.images.iter().map(RgbImage::view).collect();
        detector.detect(&views)
    }

    /// Scores detections of every frame against the kept boxes.
    pub fn score(&self, detections: &[Vec<Detection>]) -> Result<RecallReport> {
        score_detections(
            &self.gt,
            detections,
            &annotated_coco_classes(&self.annotations),
        )
    }
}
