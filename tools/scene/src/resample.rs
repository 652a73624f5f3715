//! A scene directory at a lower frame rate: every n-th frame of another, renumbered, with
//! the frame rate stated in `camera.json`. Checks that a pipeline behaves the same on one
//! walk at 30, 15 and 10 fps are made from these.

use std::fs;
use std::path::Path;

use crate::error::{io_err, Result, SceneError};
use crate::format::PosesFile;
use crate::reader::SceneDir;

/// What [`resample`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Resampled {
    pub frames: usize,
    pub fps: f64,
}

/// Writes every `every`-th frame of `scene` (from frame 0) to `out`: `frames/`, `depth/`,
/// `gt/depth/` and `gt/instances/` renumbered without gaps (hard links where the file
/// system allows, else copies), `gt/poses.json` renumbered with the original timestamps,
/// `camera.json` with `fps` = the source's / `every`; `gt/objects.json` and
/// `gt/memory.json` as they are. Per-frame files that cannot be renumbered (visibility,
/// questions) are left out.
pub fn resample(scene: &SceneDir, every: usize, out: &Path) -> Result<Resampled> {
    if every == 0 {
        return Err(SceneError::Invalid {
            path: out.to_path_buf(),
            field: "every".into(),
            reason: "must be >= 1".into(),
        });
    }
    let src = scene.root();
    let picked: Vec<usize> = (0..scene.len()).step_by(every).collect();
    let (fps, _) = scene.fps()?;
    let fps = fps / every as f64;
    for folder in ["frames", "depth", "gt/depth", "gt/instances"] {
        let dir = src.join(folder);
        if !dir.is_dir() {
            continue;
        }
        let dst = out.join(folder);
        fs::create_dir_all(&dst).map_err(io_err(&dst))?;
        for (new, &old) in picked.iter().enumerate() {
            let from = numbered_file(&dir, old)?;
            let ext = from.extension().and_then(|e| e.to_str()).unwrap_or("png");
            link_or_copy(&from, &dst.join(format!("{new:06}.{ext}")))?;
        }
    }
    let mut camera = *scene.camera();
    camera.fps = Some(fps);
    write_json(&out.join("camera.json"), &camera)?;
    if let Some(poses) = scene.poses()? {
        let frames = picked
            .iter()
            .enumerate()
            .map(|(new, &old)| {
                let mut p = poses[old].clone();
                p.index = new as u64;
                p
            })
            .collect();
        let convention = crate::format::POSE_CONVENTION.to_string();
        write_json(
            &out.join("gt/poses.json"),
            &PosesFile { convention, frames },
        )?;
    }
    for file in ["gt/objects.json", "gt/memory.json"] {
        if src.join(file).is_file() {
            link_or_copy(&src.join(file), &out.join(file))?;
        }
    }
    Ok(Resampled {
        frames: picked.len(),
        fps,
    })
}

/// `dir/NNNNNN.*` for frame `index` (the scene format's six-digit numbering).
fn numbered_file(dir: &Path, index: usize) -> Result<std::path::PathBuf> {
    for ext in ["png", "jpg", "jpeg"] {
        let p = dir.join(format!("{index:06}.{ext}"));
        if p.is_file() {
            return Ok(p);
        }
    }
    Err(SceneError::Missing {
        path: dir.join(format!("{index:06}.*")),
        reason: "no such frame".into(),
    })
}

fn link_or_copy(from: &Path, to: &Path) -> Result<()> {
    if let Some(parent) = to.parent() {
        fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    if to.exists() {
        fs::remove_file(to).map_err(io_err(to))?;
    }
    if fs::hard_link(from, to).is_err() {
        fs::copy(from, to).map_err(io_err(to))?;
    }
    Ok(())
}

/// [`crate::writer::write_json`], creating the folder first.
fn write_json<T: serde::Serialize>(path: &Path, v: &T) -> Result<()> {
    if let Some(parent) = path.parent() {
        fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    crate::writer::write_json(path, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::{Camera, FramePose};

    fn tiny_scene(dir: &Path, n: usize, fps: f64) {
        fs::create_dir_all(dir.join("frames")).unwrap();
        fs::create_dir_all(dir.join("gt")).unwrap();
        let mut camera = Camera::default_for(8, 6);
        camera.depth_scale = None;
        fs::write(
            dir.join("camera.json"),
            serde_json::to_vec(&camera).unwrap(),
        )
        .unwrap();
        let mut frames = Vec::new();
        for i in 0..n {
            image::RgbImage::from_pixel(8, 6, image::Rgb([i as u8, 0, 0]))
                .save(dir.join(format!("frames/{i:06}.png")))
                .unwrap();
            frames.push(FramePose {
                index: i as u64,
                timestamp_s: i as f64 / fps,
                world_from_camera: [
                    [1.0, 0.0, 0.0, i as f64],
                    [0.0, 1.0, 0.0, 0.0],
                    [0.0, 0.0, 1.0, 0.0],
                    [0.0, 0.0, 0.0, 1.0],
                ],
            });
        }
        let poses = PosesFile {
            convention: String::new(),
            frames,
        };
        fs::write(
            dir.join("gt/poses.json"),
            serde_json::to_vec(&poses).unwrap(),
        )
        .unwrap();
    }

    #[test]
    fn every_third_frame_renumbered_with_its_time_and_the_rate_stated() {
        let tmp = tempfile::tempdir().unwrap();
        let (src, dst) = (tmp.path().join("a"), tmp.path().join("b"));
        tiny_scene(&src, 10, 30.0);
        let scene = SceneDir::open(&src).unwrap();
        assert_eq!(scene.fps().unwrap(), (30.0, "gt/poses.json"));
        let r = resample(&scene, 3, &dst).unwrap();
        assert_eq!(r.frames, 4);
        let out = SceneDir::open(&dst).unwrap();
        assert_eq!(out.len(), 4);
        assert_eq!(out.fps().unwrap(), (10.0, "camera.json"));
        assert_eq!(out.frame(2).unwrap().get_pixel(0, 0).0[0], 6);
        let poses = out.poses().unwrap().unwrap();
        assert_eq!(poses[3].world_from_camera[0][3], 9.0);
        assert!((poses[3].timestamp_s - 0.3).abs() < 1e-12);
        assert!(resample(&scene, 0, &dst).is_err());
    }
}
