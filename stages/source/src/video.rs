//! Video decoding through the `ffmpeg` command: raw RGB24 frames on a pipe.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// Why a video could not be read.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("source.video needs the `ffmpeg` command, which is not installed (e.g. `apt-get install ffmpeg`)")]
    NoFfmpeg,
    #[error("video file {0} does not exist")]
    Missing(PathBuf),
    #[error("ffprobe/ffmpeg could not read {path}: {message}")]
    Probe { path: PathBuf, message: String },
    #[error("reading frames of {path} from ffmpeg: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Decoded frames of a video, `width x height` RGB8 each.
pub struct VideoFrames {
    child: Child,
    path: PathBuf,
    pub width: u32,
    pub height: u32,
}

fn has_command(name: &str) -> bool {
    Command::new(name)
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok()
}

/// Width and height of the first video stream (ffprobe).
fn probe(path: &Path) -> Result<(u32, u32), VideoError> {
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=width,height",
            "-of",
            "csv=p=0:s=x",
        ])
        .arg(path)
        .output()
        .map_err(|_| VideoError::NoFfmpeg)?;
    let text = String::from_utf8_lossy(&out.stdout);
    let dims = text
        .trim()
        .split_once('x')
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    match dims {
        Some(d) if out.status.success() => Ok(d),
        _ => Err(VideoError::Probe {
            path: path.to_path_buf(),
            message: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        }),
    }
}

/// Output height for `width` keeping the aspect ratio, rounded to an even number as
/// ffmpeg's scaler wants.
pub fn scaled_height(src_w: u32, src_h: u32, width: u32) -> u32 {
    let h = (src_h as f64 * width as f64 / src_w.max(1) as f64).round() as u32;
    (h / 2 * 2).max(2)
}

impl VideoFrames {
    /// Starts ffmpeg sampling `fps` frames per second scaled to `width`.
    pub fn open(path: &Path, fps: f64, width: u32) -> Result<Self, VideoError> {
        if !path.exists() {
            return Err(VideoError::Missing(path.to_path_buf()));
        }
        if !has_command("ffmpeg") || !has_command("ffprobe") {
            return Err(VideoError::NoFfmpeg);
        }
        let (sw, sh) = probe(path)?;
        let height = scaled_height(sw, sh, width);
        let child = Command::new("ffmpeg")
            .args(["-v", "error", "-nostdin", "-i"])
            .arg(path)
            .args([
                "-vf",
                &format!("fps={fps},scale={width}:{height}"),
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
                "-",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| VideoError::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        Ok(VideoFrames {
            child,
            path: path.to_path_buf(),
            width,
            height,
        })
    }

    /// The next frame's pixels, `None` at the end of the video.
    pub fn next_frame(&mut self) -> Result<Option<Vec<u8>>, VideoError> {
        let n = self.width as usize * self.height as usize * 3;
        let mut buf = vec![0u8; n];
        let Some(out) = self.child.stdout.as_mut() else {
            return Ok(None);
        };
        let mut filled = 0;
        while filled < n {
            match out.read(&mut buf[filled..]) {
                Ok(0) => break,
                Ok(k) => filled += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    return Err(VideoError::Io {
                        path: self.path.clone(),
                        source: e,
                    })
                }
            }
        }
        if filled < n {
            return Ok(None);
        }
        Ok(Some(buf))
    }
}

impl Drop for VideoFrames {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Pinhole intrinsics from a horizontal field of view, principal point at the centre.
pub fn intrinsics_from_hfov(
    width: u32,
    height: u32,
    hfov_deg: f64,
) -> sm_messages::CameraIntrinsics {
    let fx = width as f64 / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
    sm_messages::CameraIntrinsics {
        fx,
        fy: fx,
        cx: (width as f64 - 1.0) / 2.0,
        cy: (height as f64 - 1.0) / 2.0,
        width,
        height,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsics_from_fov() {
        let k = intrinsics_from_hfov(640, 480, 90.0);
        assert!((k.fx - 320.0).abs() < 1e-9);
        assert_eq!(scaled_height(1920, 1080, 640), 360);
        assert_eq!(scaled_height(1080, 1920, 640), 1138);
    }

    #[test]
    fn missing_video_is_a_clear_error() {
        let e = VideoFrames::open(Path::new("/nonexistent/clip.mp4"), 5.0, 640)
            .err()
            .map(|e| e.to_string());
        assert_eq!(
            e.as_deref(),
            Some("video file /nonexistent/clip.mp4 does not exist")
        );
    }
}
