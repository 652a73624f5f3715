//! `SceneWriter`: writes the files of a scene directory in the documented layout.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use image::{ImageBuffer, Luma, RgbImage};
use serde::Serialize;
use sm_memory::Memory;

use crate::error::{invalid, io_err, Result, SceneError};
use crate::format::{
    Camera, FramePose, GtObject, ObjectsFile, PosesFile, Question, SceneInfo, VisibilityFile,
    DEFAULT_GT_DEPTH_SCALE, POSE_CONVENTION,
};

pub struct SceneWriter {
    root: PathBuf,
    camera: Camera,
}

impl SceneWriter {
    /// Creates `root` (and `frames/`, `depth/`, `gt/...`) and writes `camera.json`.
    pub fn create(root: impl AsRef<Path>, camera: Camera) -> Result<SceneWriter> {
        let root = root.as_ref().to_path_buf();
        for sub in ["frames", "depth", "gt/depth", "gt/instances"] {
            let d = root.join(sub);
            fs::create_dir_all(&d).map_err(io_err(&d))?;
        }
        let w = SceneWriter { root, camera };
        w.write_json("camera.json", &camera)?;
        Ok(w)
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn write_frame(&self, index: usize, rgb: &RgbImage) -> Result<()> {
        let path = self.root.join("frames").join(format!("{index:06}.png"));
        rgb.save(&path)
            .map_err(|source| SceneError::Image { path, source })
    }

    /// Sensor depth in metres (0 or non-finite = hole), quantised with `depth_scale`.
    pub fn write_depth(&self, index: usize, metres: &[f32]) -> Result<()> {
        let scale = self.camera.depth_scale.unwrap_or(1000.0);
        let path = self.root.join("depth").join(format!("{index:06}.png"));
        self.write_depth_png(&path, metres, scale)
    }

    /// Exact depth in metres, quantised with `gt_depth_scale`.
    pub fn write_gt_depth(&self, index: usize, metres: &[f32]) -> Result<()> {
        let scale = self.camera.gt_depth_scale.unwrap_or(DEFAULT_GT_DEPTH_SCALE);
        let path = self.root.join("gt/depth").join(format!("{index:06}.png"));
        self.write_depth_png(&path, metres, scale)
    }

    pub fn write_instances(&self, index: usize, ids: &[u16]) -> Result<()> {
        let path = self
            .root
            .join("gt/instances")
            .join(format!("{index:06}.png"));
        self.write_u16(&path, ids.to_vec())
    }

    pub fn write_poses(&self, frames: &[FramePose]) -> Result<()> {
        self.write_json(
            "gt/poses.json",
            &PosesFile {
                convention: POSE_CONVENTION.to_string(),
                frames: frames.to_vec(),
            },
        )
    }

    pub fn write_objects(&self, objects: &[GtObject]) -> Result<()> {
        self.write_json(
            "gt/objects.json",
            &ObjectsFile {
                objects: objects.to_vec(),
            },
        )
    }

    pub fn write_visibility(&self, vis: &VisibilityFile) -> Result<()> {
        self.write_json("gt/visibility.json", vis)
    }

    pub fn write_info(&self, info: &SceneInfo) -> Result<()> {
        self.write_json("gt/scene.json", info)
    }

    /// Writes `gt/memory.json` after sm-memory's validation.
    pub fn write_memory(&self, memory: &Memory) -> Result<()> {
        if let Err((field, reason)) = memory.validate() {
            return Err(invalid(self.root.join("gt/memory.json"), &field, reason));
        }
        self.write_json("gt/memory.json", memory)
    }

    pub fn write_questions(&self, questions: &[Question]) -> Result<()> {
        write_questions(&self.root.join("questions.jsonl"), questions)
    }

    fn write_depth_png(&self, path: &Path, metres: &[f32], scale: f64) -> Result<()> {
        let v: Vec<u16> = metres
            .iter()
            .map(|&m| {
                if m.is_finite() && m > 0.0 {
                    (m as f64 * scale).round().clamp(0.0, 65535.0) as u16
                } else {
                    0
                }
            })
            .collect();
        self.write_u16(path, v)
    }

    fn write_u16(&self, path: &Path, data: Vec<u16>) -> Result<()> {
        let (w, h) = (self.camera.width, self.camera.height);
        let img: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(w, h, data)
            .ok_or_else(|| invalid(path, "size", format!("buffer is not {w}x{h}")))?;
        img.save(path).map_err(|source| SceneError::Image {
            path: path.to_path_buf(),
            source,
        })
    }

    fn write_json<T: Serialize>(&self, rel: &str, value: &T) -> Result<()> {
        write_json(&self.root.join(rel), value)
    }
}

pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|source| SceneError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    fs::write(path, text + "\n").map_err(io_err(path))
}

/// One question per line.
pub fn write_questions(path: &Path, questions: &[Question]) -> Result<()> {
    let file = fs::File::create(path).map_err(io_err(path))?;
    let mut w = BufWriter::new(file);
    for q in questions {
        let line = serde_json::to_string(q).map_err(|source| SceneError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        writeln!(w, "{line}").map_err(io_err(path))?;
    }
    w.flush().map_err(io_err(path))
}
