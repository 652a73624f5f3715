//! The stage implementations: bind the scene reader and the video decoder to ports.

use std::path::PathBuf;

use anyhow::Context;
use serde::Deserialize;
use sm_graph::NodeConfig;
use sm_messages::{Depth, Frame, PixelFormat, Query};
use sm_runtime::frame_store::{finish_serving, Refetched};
use sm_runtime::{PortOptions, Stage, StageContext};
use sm_scene_format::SceneDir;

use crate::progress;
use crate::video::{intrinsics_from_hfov, VideoFrames};

/// Bytes reserved for a message's JSON part in a frame store chunk.
const META_RESERVE: usize = 1024;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneParams {
    pub path: PathBuf,
    pub max_frames: i64,
    pub stride: i64,
    pub fps: f64,
    pub store_mb: f64,
    pub store_window_s: f64,
}

/// Depth maps decoded ahead of the frame being published.
const DECODE_AHEAD: usize = 4;

/// Fewest frames a bounded store's reader keeps.
const MIN_WINDOW: usize = 8;

/// `source.scene`.
pub struct SceneSource {
    scene: SceneDir,
    indices: Vec<usize>,
    fps: f64,
    /// Frames each reader keeps when the walk does not fit `store_mb` (`None`: it fits).
    window: Option<usize>,
}

impl SceneSource {
    /// Bytes of one frame's pixels and depth chunks.
    fn chunk_bytes(&self) -> (usize, usize) {
        let cam = self.scene.camera();
        let pixels = cam.width as usize * cam.height as usize;
        (pixels * 3 + META_RESERVE, pixels * 4 + META_RESERVE)
    }

    /// Frame `i` of the scene as published (meta and pixels), read again from disk.
    fn frame_again(&self, i: u64) -> anyhow::Result<Option<Refetched>> {
        if self.indices.binary_search(&(i as usize)).is_err() {
            return Ok(None);
        }
        let img = self
            .scene
            .frame(i as usize)
            .with_context(|| format!("reading frame {i} again"))?;
        let meta = self.frame_meta(i as usize);
        Ok(Some(Refetched::new(&meta, img.into_raw())?))
    }

    /// The depth of frame `i` as published, read again from disk.
    fn depth_again(&self, i: u64) -> anyhow::Result<Option<Refetched>> {
        if self.indices.binary_search(&(i as usize)).is_err() {
            return Ok(None);
        }
        let Some(d) = self
            .scene
            .depth(i as usize)
            .with_context(|| format!("reading depth of frame {i} again"))?
        else {
            return Ok(None);
        };
        let blob = d.iter().flat_map(|v| v.to_le_bytes()).collect();
        Ok(Some(Refetched::new(&self.depth_meta(i as usize), blob)?))
    }

    fn frame_meta(&self, i: usize) -> Frame {
        let cam = self.scene.camera();
        Frame {
            index: i as u64,
            timestamp_ns: (i as f64 / self.fps * 1e9) as u64,
            width: cam.width,
            height: cam.height,
            format: PixelFormat::Rgb8,
            total: Some(self.indices.len() as u64),
        }
    }

    fn depth_meta(&self, i: usize) -> Depth {
        let cam = self.scene.camera();
        Depth {
            index: i as u64,
            width: cam.width,
            height: cam.height,
            source: "sensor".into(),
            metric: true,
        }
    }

    fn answer(&self, store: usize, i: u64) -> anyhow::Result<Option<Refetched>> {
        if store == 0 {
            self.frame_again(i)
        } else {
            self.depth_again(i)
        }
    }
}

/// The window each reader of a bounded store keeps, or `None` when `frames` frames of
/// `frame_bytes` fit `budget_mb` (0: no budget).
fn store_window(
    frames: usize,
    frame_bytes: usize,
    budget_mb: f64,
    window_s: f64,
    fps: f64,
) -> Option<usize> {
    let need = frames as f64 * frame_bytes as f64;
    if budget_mb <= 0.0 || need <= budget_mb * 1024.0 * 1024.0 {
        return None;
    }
    Some(((window_s * fps).ceil() as usize).max(MIN_WINDOW))
}

impl Stage for SceneSource {
    type Params = SceneParams;

    fn new(p: SceneParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        let scene = SceneDir::open(&p.path)
            .with_context(|| format!("opening scene {}", p.path.display()))?;
        anyhow::ensure!(
            p.stride >= 1,
            "parameter stride must be >= 1, got {}",
            p.stride
        );
        anyhow::ensure!(p.fps >= 0.0, "parameter fps must be >= 0, got {}", p.fps);
        anyhow::ensure!(
            p.max_frames >= 0,
            "parameter max_frames must be >= 0 (0 = all), got {}",
            p.max_frames
        );
        let fps = if p.fps > 0.0 {
            p.fps
        } else {
            scene
                .fps()
                .with_context(|| format!("scene {}", p.path.display()))?
                .0
        };
        let mut indices: Vec<usize> = (0..scene.len()).step_by(p.stride as usize).collect();
        if p.max_frames > 0 {
            indices.truncate(p.max_frames as usize);
        }
        anyhow::ensure!(
            !indices.is_empty(),
            "scene {} has no frames",
            p.path.display()
        );
        let mut source = SceneSource {
            scene,
            indices,
            fps,
            window: None,
        };
        let (rgb, depth) = source.chunk_bytes();
        let depth = if source.scene.has_depth() { depth } else { 0 };
        source.window = store_window(
            source.indices.len(),
            rgb + depth,
            p.store_mb,
            p.store_window_s,
            fps,
        );
        if let Some(w) = source.window {
            tracing::info!(
                "{} frames need {} MiB, more than store_mb = {}: readers keep {w} frames and fetch the others again",
                source.indices.len(),
                (source.indices.len() * (rgb + depth)) >> 20,
                p.store_mb
            );
        }
        Ok(source)
    }

    fn port_options(&self) -> PortOptions {
        let (rgb, depth) = self.chunk_bytes();
        let options = PortOptions::default();
        match self.window {
            Some(w) => options
                .frame_store_window("frames", w, rgb)
                .frame_store_window("depth", w, depth),
            None => options
                .frame_store("frames", self.indices.len(), rgb)
                .frame_store("depth", self.indices.len(), depth),
        }
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let cam = *self.scene.camera();
        let intrinsics = cam.intrinsics();
        let mut camera = ctx.output("camera")?;
        camera.send(&intrinsics)?;
        camera.close()?;
        let mut frames = ctx.frame_store_writer("frames")?;
        let mut depth = ctx.frame_store_writer("depth")?;
        let total = self.indices.len() as u64;
        let has_depth = self.scene.has_depth();
        // Pixels and depth maps are decoded on two threads of their own, a few frames ahead
        // of publishing: the two PNG decodes are most of the source's time.
        std::thread::scope(|scope| -> anyhow::Result<()> {
            let (scene, indices) = (&self.scene, &self.indices);
            let pixels = decode_ahead(scope, indices, |i| scene.frame(i));
            let decoded = decode_ahead(scope, if has_depth { indices } else { &[] }, |i| {
                scene.depth(i)
            });
            for (n, &i) in self.indices.iter().enumerate() {
                if ctx.should_stop() {
                    return Err(sm_runtime::TransportError::Stopped.into());
                }
                let img = pixels
                    .recv()
                    .context("the frame decoding thread ended early")?
                    .with_context(|| format!("reading frame {i}"))?;
                anyhow::ensure!(
                    img.width() == cam.width && img.height() == cam.height,
                    "frame {i} is {}x{} but camera.json says {}x{}",
                    img.width(),
                    img.height(),
                    cam.width,
                    cam.height
                );
                let meta = self.frame_meta(i);
                let raw = img.as_raw();
                frames.publish(i as u64, &meta, raw.len(), |buf| buf.copy_from_slice(raw))?;
                if has_depth {
                    let d = decoded
                        .recv()
                        .context("the depth decoding thread ended early")?
                        .with_context(|| format!("reading depth of frame {i}"))?;
                    if let Some(d) = d {
                        let meta = self.depth_meta(i);
                        depth.publish(i as u64, &meta, d.len() * 4, |buf| {
                            for (dst, v) in buf.chunks_exact_mut(4).zip(&d) {
                                dst.copy_from_slice(&v.to_le_bytes());
                            }
                        })?;
                    }
                }
                if n.is_multiple_of(10) || n + 1 == self.indices.len() {
                    progress::report("frames", n as u64 + 1, Some(total));
                }
                // A bounded store's readers may ask for frames they let go while it streams.
                frames.serve(&mut |k| self.frame_again(k))?;
                depth.serve(&mut |k| self.depth_again(k))?;
            }
            Ok(())
        })?;
        tracing::info!(
            "published {} frames (store: {} MiB)",
            frames.published(),
            frames.shm_bytes() >> 20
        );
        // End both stores before waiting on either (a reader of one may still be waiting for
        // the other's end of stream), answering fetches until every reader let go.
        finish_serving(&mut [&mut frames, &mut depth], &mut |store, k| {
            self.answer(store, k)
        })?;
        if frames.is_bounded() {
            tracing::info!(
                "sent {} frames and {} depth maps again on request",
                frames.fetched(),
                depth.fetched()
            );
        }
        Ok(())
    }
}

/// Runs `decode` over `indices` in order on a thread of `scope`, at most [`DECODE_AHEAD`]
/// results ahead of the receiver; the thread stops when the receiver is dropped.
fn decode_ahead<'scope, T, E, F>(
    scope: &'scope std::thread::Scope<'scope, '_>,
    indices: &'scope [usize],
    decode: F,
) -> std::sync::mpsc::Receiver<Result<T, E>>
where
    T: Send + 'scope,
    E: Send + 'scope,
    F: Fn(usize) -> Result<T, E> + Send + 'scope,
{
    let (ahead, decoded) = std::sync::mpsc::sync_channel(DECODE_AHEAD);
    scope.spawn(move || {
        for &i in indices {
            if ahead.send(decode(i)).is_err() {
                break; // the publishing side stopped
            }
        }
    });
    decoded
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VideoParams {
    pub path: PathBuf,
    pub fps: f64,
    pub width: i64,
    pub hfov_deg: f64,
    pub max_frames: i64,
    pub store_mb: f64,
    pub store_window_s: f64,
}

/// `source.video`.
pub struct VideoSource {
    video: VideoFrames,
    params: VideoParams,
    /// Frames each reader keeps when `max_frames` frames do not fit `store_mb`.
    window: Option<usize>,
}

impl VideoSource {
    fn frame_bytes(&self) -> usize {
        self.video.width as usize * self.video.height as usize * 3
    }

    fn frame_meta(&self, i: u64) -> Frame {
        Frame {
            index: i,
            timestamp_ns: (i as f64 / self.params.fps * 1e9) as u64,
            width: self.video.width,
            height: self.video.height,
            format: PixelFormat::Rgb8,
            total: None,
        }
    }
}

impl Stage for VideoSource {
    type Params = VideoParams;

    fn new(p: VideoParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(
            p.width >= 16 && p.width % 2 == 0,
            "parameter width must be an even number >= 16, got {}",
            p.width
        );
        anyhow::ensure!(p.fps > 0.0, "parameter fps must be > 0, got {}", p.fps);
        anyhow::ensure!(
            p.max_frames >= 1,
            "parameter max_frames must be >= 1, got {}",
            p.max_frames
        );
        let video = VideoFrames::open(&p.path, p.fps, p.width as u32)?;
        let bytes = video.width as usize * video.height as usize * 3 + META_RESERVE;
        let frames = p.max_frames.max(1) as usize;
        let window = store_window(frames, bytes, p.store_mb, p.store_window_s, p.fps);
        Ok(VideoSource {
            video,
            params: p,
            window,
        })
    }

    fn port_options(&self) -> PortOptions {
        let bytes = self.frame_bytes() + META_RESERVE;
        match self.window {
            Some(w) => PortOptions::default().frame_store_window("frames", w, bytes),
            None => PortOptions::default().frame_store(
                "frames",
                self.params.max_frames.max(1) as usize,
                bytes,
            ),
        }
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let (w, h) = (self.video.width, self.video.height);
        let mut camera = ctx.output("camera")?;
        camera.send(&intrinsics_from_hfov(w, h, self.params.hfov_deg))?;
        camera.close()?;
        let mut frames = ctx.frame_store_writer("frames")?;
        // A bounded store's frames are decoded once: kept on disk to be sent again.
        let mut spill = match self.window {
            Some(_) => Some(Spill::create(
                &ctx.out_dir().join(format!("{}.frames.raw", ctx.id())),
                self.frame_bytes(),
            )?),
            None => None,
        };
        let mut i = 0u64;
        while (i as i64) < self.params.max_frames {
            if ctx.should_stop() {
                return Err(sm_runtime::TransportError::Stopped.into());
            }
            let Some(pixels) = self.video.next_frame()? else {
                break;
            };
            let meta = self.frame_meta(i);
            frames.publish(i, &meta, pixels.len(), |buf| buf.copy_from_slice(&pixels))?;
            if let Some(s) = spill.as_mut() {
                s.append(&pixels)?;
                frames.serve(&mut |k| self.again(s, k))?;
            }
            i += 1;
            if i.is_multiple_of(10) {
                progress::report("frames", i, None);
            }
        }
        anyhow::ensure!(i > 0, "video {} has no frames", self.params.path.display());
        tracing::info!("decoded {i} frames of {w}x{h}");
        match spill {
            Some(s) => {
                finish_serving(&mut [&mut frames], &mut |_, k| self.again(&s, k))?;
                tracing::info!("sent {} frames again on request", frames.fetched());
                s.remove();
            }
            None => frames.finish()?,
        }
        Ok(())
    }
}

impl VideoSource {
    /// Frame `i` as published, read back from the spill file.
    fn again(&self, spill: &Spill, i: u64) -> anyhow::Result<Option<Refetched>> {
        Ok(match spill.read(i)? {
            Some(pixels) => Some(Refetched::new(&self.frame_meta(i), pixels)?),
            None => None,
        })
    }
}

/// Decoded frames written once, one after another, and read back by index.
struct Spill {
    file: std::fs::File,
    path: PathBuf,
    frame_bytes: usize,
    frames: u64,
}

impl Spill {
    fn create(path: &std::path::Path, frame_bytes: usize) -> anyhow::Result<Self> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(true)
            .read(true)
            .write(true)
            .open(path)
            .with_context(|| format!("creating {}", path.display()))?;
        Ok(Spill {
            file,
            path: path.to_path_buf(),
            frame_bytes,
            frames: 0,
        })
    }

    fn append(&mut self, pixels: &[u8]) -> anyhow::Result<()> {
        use std::io::Write;
        self.file
            .write_all(pixels)
            .with_context(|| format!("writing {}", self.path.display()))?;
        self.frames += 1;
        Ok(())
    }

    fn read(&self, i: u64) -> anyhow::Result<Option<Vec<u8>>> {
        use std::os::unix::fs::FileExt;
        if i >= self.frames {
            return Ok(None);
        }
        let mut pixels = vec![0u8; self.frame_bytes];
        self.file
            .read_exact_at(&mut pixels, i * self.frame_bytes as u64)
            .with_context(|| format!("reading frame {i} back from {}", self.path.display()))?;
        Ok(Some(pixels))
    }

    fn remove(self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QueryParams {
    pub text: String,
    pub options: Vec<String>,
    pub question_type: String,
    pub id: String,
}

/// `source.query`.
pub struct QuerySource {
    query: Query,
}

impl Stage for QuerySource {
    type Params = QueryParams;

    fn new(p: QueryParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(
            !p.text.trim().is_empty(),
            "parameter text (the question) is empty"
        );
        let opt = |s: String| if s.is_empty() { None } else { Some(s) };
        Ok(QuerySource {
            query: Query {
                id: opt(p.id),
                text: p.text,
                options: p.options,
                question_type: opt(p.question_type),
            },
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut out = ctx.output("query")?;
        out.send(&self.query)?;
        out.close()?;
        Ok(())
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryParams {
    pub path: PathBuf,
}

/// `source.memory`.
pub struct MemorySource {
    memory: sm_memory::Memory,
}

impl Stage for MemorySource {
    type Params = MemoryParams;

    fn new(p: MemoryParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        let path = if p.path.is_dir() {
            p.path.join("gt").join("memory.json")
        } else {
            p.path
        };
        Ok(MemorySource {
            memory: sm_memory::Memory::load(&path)?,
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut out = ctx.output("memory")?;
        out.send(&self.memory)?;
        out.close()?;
        Ok(())
    }
}
