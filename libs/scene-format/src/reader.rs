//! `SceneDir`: opens a scene directory, checks its shape up front and loads frames lazily.

use std::fs;
use std::path::{Path, PathBuf};

use image::RgbImage;
use serde::de::DeserializeOwned;
use sm_memory::Memory;

use crate::error::{invalid, io_err, Result, SceneError};
use crate::format::{
    Camera, FramePose, GtObject, ObjectsFile, PosesFile, Question, SceneInfo, VisibilityFile,
    DEFAULT_FPS, DEFAULT_GT_DEPTH_SCALE,
};

/// An opened scene directory. Only `camera.json` and the frame list are read by
/// [`SceneDir::open`]; everything else is read when asked for.
#[derive(Debug, Clone)]
pub struct SceneDir {
    root: PathBuf,
    camera: Camera,
    frames: Vec<PathBuf>,
    has_depth: bool,
}

impl SceneDir {
    pub fn open(root: impl AsRef<Path>) -> Result<SceneDir> {
        let root = root.as_ref().to_path_buf();
        if !root.is_dir() {
            let reason = if root.exists() {
                "not a directory (a scene is a folder: camera.json, frames/, depth/)"
            } else {
                "no such file or directory"
            };
            return Err(SceneError::Missing {
                path: root,
                reason: reason.into(),
            });
        }
        let camera_path = root.join("camera.json");
        let text = fs::read_to_string(&camera_path).map_err(io_err(&camera_path))?;
        let camera = parse_camera(&text, &camera_path)?;
        let frames = list_numbered(&root.join("frames"), &["png", "jpg", "jpeg"])?;
        if frames.is_empty() {
            return Err(SceneError::Missing {
                path: root.join("frames"),
                reason: "no frames (expected frames/000000.png or .jpg ...)".into(),
            });
        }
        let depth_dir = root.join("depth");
        let has_depth = depth_dir.is_dir();
        if has_depth && camera.depth_scale.is_none() {
            return Err(invalid(
                &camera_path,
                "depth_scale",
                "required because depth/ exists",
            ));
        }
        Ok(SceneDir {
            root,
            camera,
            frames,
            has_depth,
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Path of frame `index`.
    pub fn frame_path(&self, index: usize) -> Result<&Path> {
        self.frames
            .get(index)
            .map(PathBuf::as_path)
            .ok_or(SceneError::FrameOutOfRange {
                index,
                len: self.frames.len(),
            })
    }

    /// Frame `index` as RGB, checked against the camera's size.
    pub fn frame(&self, index: usize) -> Result<RgbImage> {
        let path = self.frame_path(index)?;
        let img = image::open(path)
            .map_err(|source| SceneError::Image {
                path: path.to_path_buf(),
                source,
            })?
            .to_rgb8();
        self.check_size(path, img.width(), img.height())?;
        Ok(img)
    }

    pub fn has_depth(&self) -> bool {
        self.has_depth
    }

    /// Checks what a run would otherwise find only when it gets there: every frame's size
    /// against `camera.json` (from the file headers), the first frame decoding, and with
    /// `depth/` one 16-bit PNG per frame, numbered as `frames/`, the first of them decoding.
    pub fn check_files(&self) -> Result<()> {
        for path in &self.frames {
            let (w, h, _) = image_header(path)?;
            self.check_size(path, w, h)?;
        }
        self.frame(0)?;
        if !self.has_depth {
            return Ok(());
        }
        let dir = self.root.join("depth");
        let depth = list_numbered(&dir, &["png"])?;
        if depth.len() != self.frames.len() {
            return Err(invalid(
                &dir,
                "frame count",
                format!(
                    "{} depth images for {} frames (one depth/NNNNNN.png per frame)",
                    depth.len(),
                    self.frames.len()
                ),
            ));
        }
        for path in &depth {
            let (w, h, colour) = image_header(path)?;
            self.check_size(path, w, h)?;
            if colour != image::ColorType::L16 {
                return Err(invalid(
                    path,
                    "pixel format",
                    format!("expected 16-bit greyscale, found {colour:?}"),
                ));
            }
        }
        self.depth(0).map(|_| ())
    }

    /// Sensor depth of frame `index` in metres (0 = no measurement), `None` without `depth/`.
    pub fn depth(&self, index: usize) -> Result<Option<Vec<f32>>> {
        if !self.has_depth {
            return Ok(None);
        }
        self.frame_path(index)?;
        let scale = self.camera.depth_scale.unwrap_or(1000.0);
        let path = self.root.join("depth").join(format!("{index:06}.png"));
        self.read_depth_png(&path, scale).map(Some)
    }

    /// Exact depth of frame `index` in metres (0 = no surface), `None` without `gt/depth/`.
    pub fn gt_depth(&self, index: usize) -> Result<Option<Vec<f32>>> {
        self.frame_path(index)?;
        let path = self.root.join("gt/depth").join(format!("{index:06}.png"));
        if !path.exists() {
            return Ok(None);
        }
        let scale = self.camera.gt_depth_scale.unwrap_or(DEFAULT_GT_DEPTH_SCALE);
        self.read_depth_png(&path, scale).map(Some)
    }

    /// Instance ids of frame `index` (0 = room/background), `None` without `gt/instances/`.
    pub fn instances(&self, index: usize) -> Result<Option<Vec<u16>>> {
        self.frame_path(index)?;
        let path = self
            .root
            .join("gt/instances")
            .join(format!("{index:06}.png"));
        if !path.exists() {
            return Ok(None);
        }
        let img = read_u16_png(&path)?;
        self.check_size(&path, img.width(), img.height())?;
        Ok(Some(img.into_raw()))
    }

    /// Per-frame `world_from_camera`, `None` without `gt/poses.json`.
    pub fn poses(&self) -> Result<Option<Vec<FramePose>>> {
        let path = self.root.join("gt/poses.json");
        let Some(file) = read_optional_json::<PosesFile>(&path)? else {
            return Ok(None);
        };
        if file.frames.len() != self.len() {
            return Err(invalid(
                &path,
                "frames",
                format!("{} poses for {} frames", file.frames.len(), self.len()),
            ));
        }
        for (i, p) in file.frames.iter().enumerate() {
            if p.index != i as u64 {
                return Err(invalid(
                    &path,
                    &format!("frames[{i}].index"),
                    format!("expected {i}, found {}", p.index),
                ));
            }
        }
        Ok(Some(file.frames))
    }

    pub fn objects(&self) -> Result<Option<Vec<GtObject>>> {
        let path = self.root.join("gt/objects.json");
        let Some(file) = read_optional_json::<ObjectsFile>(&path)? else {
            return Ok(None);
        };
        for (i, o) in file.objects.iter().enumerate() {
            if o.id == 0 {
                return Err(invalid(&path, &format!("objects[{i}].id"), "0 is the room"));
            }
            if o.size.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
                return Err(invalid(
                    &path,
                    &format!("objects[{i}].size"),
                    "must be finite and non-negative",
                ));
            }
        }
        Ok(Some(file.objects))
    }

    pub fn visibility(&self) -> Result<Option<VisibilityFile>> {
        read_optional_json(&self.root.join("gt/visibility.json"))
    }

    pub fn info(&self) -> Result<Option<SceneInfo>> {
        read_optional_json(&self.root.join("gt/scene.json"))
    }

    /// Frames per second and where the figure came from: `camera.json`'s `fps`, the
    /// renderer's `gt/scene.json`, the median step of `gt/poses.json`'s timestamps, else
    /// 30 (`"default"`).
    pub fn fps(&self) -> Result<(f64, &'static str)> {
        if let Some(f) = self.camera.fps {
            return Ok((f, "camera.json"));
        }
        if let Some(f) = self.info()?.map(|i| i.fps).filter(|f| *f > 0.0) {
            return Ok((f, "gt/scene.json"));
        }
        if let Some(poses) = self.poses()? {
            let mut steps: Vec<f64> = poses
                .windows(2)
                .map(|w| w[1].timestamp_s - w[0].timestamp_s)
                .filter(|d| d.is_finite() && *d > 0.0)
                .collect();
            steps.sort_by(f64::total_cmp);
            if let Some(step) = steps.get(steps.len() / 2) {
                return Ok((1.0 / step, "gt/poses.json"));
            }
        }
        Ok((DEFAULT_FPS, "default"))
    }

    /// `gt/memory.json` when present.
    pub fn gt_memory(&self) -> Result<Option<Memory>> {
        read_optional_json(&self.root.join("gt/memory.json"))
    }

    /// `questions.jsonl`, empty when absent.
    pub fn questions(&self) -> Result<Vec<Question>> {
        let path = self.root.join("questions.jsonl");
        if !path.exists() {
            return Ok(Vec::new());
        }
        read_questions(&path)
    }

    /// Scene name: `gt/scene.json`'s name, else the directory name.
    pub fn name(&self) -> String {
        if let Ok(Some(info)) = self.info() {
            return info.name;
        }
        self.root
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    fn check_size(&self, path: &Path, w: u32, h: u32) -> Result<()> {
        if (w, h) != (self.camera.width, self.camera.height) {
            return Err(invalid(
                path,
                "size",
                format!(
                    "{w}x{h} differs from camera.json's {}x{}",
                    self.camera.width, self.camera.height
                ),
            ));
        }
        Ok(())
    }

    fn read_depth_png(&self, path: &Path, scale: f64) -> Result<Vec<f32>> {
        let img = read_u16_png(path)?;
        self.check_size(path, img.width(), img.height())?;
        let inv = 1.0 / scale;
        Ok(img
            .into_raw()
            .into_iter()
            .map(|v| (v as f64 * inv) as f32)
            .collect())
    }
}

/// Reads a questions file (one JSON object per line; blank lines are skipped).
pub fn read_questions(path: &Path) -> Result<Vec<Question>> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    parse_questions(&text, path)
}

/// Parses a questions file's text (`path` names it in errors).
pub fn parse_questions(text: &str, path: &Path) -> Result<Vec<Question>> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let q: Question = serde_json::from_str(line).map_err(|e| SceneError::Invalid {
            path: path.to_path_buf(),
            field: format!("line {}", n + 1),
            reason: e.to_string(),
        })?;
        out.push(q);
    }
    Ok(out)
}

/// Parses and checks a `camera.json` text (`path` names it in errors), as
/// [`SceneDir::open`] does.
pub fn parse_camera(text: &str, path: &Path) -> Result<Camera> {
    let camera: Camera = serde_json::from_str(text).map_err(|source| SceneError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    validate_camera(&camera, path)?;
    Ok(camera)
}

fn validate_camera(c: &Camera, path: &Path) -> Result<()> {
    for (name, v) in [("fx", c.fx), ("fy", c.fy)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(path, name, format!("must be positive, found {v}")));
        }
    }
    for (name, v) in [("cx", c.cx), ("cy", c.cy)] {
        if !v.is_finite() {
            return Err(invalid(path, name, "must be finite"));
        }
    }
    if c.width == 0 || c.height == 0 {
        return Err(invalid(path, "width/height", "must be non-zero"));
    }
    for (name, v) in [
        ("depth_scale", c.depth_scale),
        ("gt_depth_scale", c.gt_depth_scale),
        ("fps", c.fps),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(path, name, format!("must be positive, found {v}")));
            }
        }
    }
    Ok(())
}

pub(crate) fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    serde_json::from_str(&text).map_err(|source| SceneError::Json {
        path: path.to_path_buf(),
        source,
    })
}

fn read_optional_json<T: DeserializeOwned>(path: &Path) -> Result<Option<T>> {
    if !path.exists() {
        return Ok(None);
    }
    read_json(path).map(Some)
}

/// Size and pixel format of an image, from its header only.
fn image_header(path: &Path) -> Result<(u32, u32, image::ColorType)> {
    use image::ImageDecoder;
    let image_err = |source| SceneError::Image {
        path: path.to_path_buf(),
        source,
    };
    let decoder = image::ImageReader::open(path)
        .map_err(io_err(path))?
        .with_guessed_format()
        .map_err(io_err(path))?
        .into_decoder()
        .map_err(image_err)?;
    let (w, h) = decoder.dimensions();
    Ok((w, h, decoder.color_type()))
}

fn read_u16_png(path: &Path) -> Result<image::ImageBuffer<image::Luma<u16>, Vec<u16>>> {
    let img = image::open(path).map_err(|source| SceneError::Image {
        path: path.to_path_buf(),
        source,
    })?;
    match img {
        image::DynamicImage::ImageLuma16(b) => Ok(b),
        other => Err(invalid(
            path,
            "pixel format",
            format!("expected 16-bit greyscale, found {:?}", other.color()),
        )),
    }
}

/// Files `000000.ext`, `000001.ext`, ... in `dir`, checked for gaps.
fn list_numbered(dir: &Path, exts: &[&str]) -> Result<Vec<PathBuf>> {
    let entries = fs::read_dir(dir).map_err(io_err(dir))?;
    let mut numbered: Vec<(u64, PathBuf)> = Vec::new();
    for entry in entries {
        let entry = entry.map_err(io_err(dir))?;
        let path = entry.path();
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if !exts.contains(&ext.as_str()) {
            continue;
        }
        let Some(stem) = path.file_stem().map(|s| s.to_string_lossy().into_owned()) else {
            continue;
        };
        if let Ok(n) = stem.parse::<u64>() {
            numbered.push((n, path));
        }
    }
    numbered.sort();
    for (i, (n, path)) in numbered.iter().enumerate() {
        if *n != i as u64 {
            return Err(invalid(
                path,
                "file name",
                format!("images must be numbered from 000000 without gaps or duplicates; expected index {i}"),
            ));
        }
    }
    Ok(numbered.into_iter().map(|(_, p)| p).collect())
}
