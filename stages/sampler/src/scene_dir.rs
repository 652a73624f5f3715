//! Reading a rendered scene folder (the scene tool's output: `frames/*.png`,
//! `gt/visibility.json`, `gt/objects.json`, `gt/scene.json`, `questions.jsonl`) into what the
//! sampler benchmark needs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::eval::VisibleInstance;
use crate::similarity::{FrameSource, HistogramSimilarity};
use crate::SamplerError;

#[derive(Deserialize)]
struct VisibilityFile {
    frames: Vec<FrameVisibility>,
}
#[derive(Deserialize)]
struct FrameVisibility {
    index: u64,
    visible: Vec<VisibleObject>,
}
#[derive(Deserialize)]
struct VisibleObject {
    id: u32,
    pixels: u64,
}
#[derive(Deserialize)]
struct ObjectsFile {
    objects: Vec<GtObject>,
}
#[derive(Deserialize)]
struct GtObject {
    id: u32,
    label: String,
}
#[derive(Deserialize)]
struct SceneInfo {
    fps: f64,
}

/// One question of `questions.jsonl` (the fields the benchmark uses).
#[derive(Debug, Clone, Deserialize)]
pub struct SceneQuestion {
    pub id: String,
    pub question_type: String,
    pub question: String,
}

/// A rendered scene, read for the sampler benchmark.
#[derive(Debug, Clone)]
pub struct SceneData {
    pub name: String,
    /// Per frame: label -> visible pixels (instances of one label summed).
    pub visibility: Vec<BTreeMap<String, u64>>,
    /// Per frame: the object instances visible, with their pixels.
    pub instances: Vec<Vec<VisibleInstance>>,
    /// Every object label of the scene (the oracle detector's vocabulary).
    pub labels: Vec<String>,
    pub fps: f64,
    /// Windowed colour-histogram similarity per frame (window `r`).
    pub similarity: Vec<f64>,
    pub questions: Vec<SceneQuestion>,
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, SamplerError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| SamplerError::Frames(format!("{}: {e}", path.display())))?;
    serde_json::from_str(&text)
        .map_err(|e| SamplerError::Frames(format!("{}: {e}", path.display())))
}

/// PNG frames of `frames/`, decoded on demand.
struct PngFrames {
    paths: Vec<PathBuf>,
    current: Option<(usize, u32, u32, Vec<u8>)>,
}

impl FrameSource for PngFrames {
    fn len(&self) -> usize {
        self.paths.len()
    }
    fn rgb(&mut self, position: usize) -> Result<(u32, u32, &[u8]), SamplerError> {
        let len = self.paths.len();
        let path = self
            .paths
            .get(position)
            .ok_or(SamplerError::FrameOutOfRange { position, len })?;
        if self.current.as_ref().map(|c| c.0) != Some(position) {
            let img = image::open(path)
                .map_err(|e| SamplerError::Frames(format!("{}: {e}", path.display())))?
                .to_rgb8();
            let (w, h) = img.dimensions();
            self.current = Some((position, w, h, img.into_raw()));
        }
        match &self.current {
            Some((_, w, h, data)) => Ok((*w, *h, data.as_slice())),
            None => Err(SamplerError::FrameOutOfRange { position, len }),
        }
    }
}

/// Reads a scene folder; `window` is the similarity window `r`, `bins` the histogram bins
/// per channel.
pub fn load_scene(dir: &Path, window: usize, bins: usize) -> Result<SceneData, SamplerError> {
    let vis: VisibilityFile = read_json(&dir.join("gt/visibility.json"))?;
    let objects: ObjectsFile = read_json(&dir.join("gt/objects.json"))?;
    let info: SceneInfo = read_json(&dir.join("gt/scene.json"))?;
    let label_of: BTreeMap<u32, &str> = objects
        .objects
        .iter()
        .map(|o| (o.id, o.label.as_str()))
        .collect();
    let mut labels: Vec<String> = objects.objects.iter().map(|o| o.label.clone()).collect();
    labels.sort();
    labels.dedup();

    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir.join("frames"))
        .map_err(|e| SamplerError::Frames(format!("{}: {e}", dir.join("frames").display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    paths.sort();
    let n = paths.len();
    let mut visibility = vec![BTreeMap::new(); n];
    let mut instances = vec![Vec::new(); n];
    for f in &vis.frames {
        let Some(i) = usize::try_from(f.index).ok().filter(|&i| i < n) else {
            continue;
        };
        for v in &f.visible {
            if let Some(l) = label_of.get(&v.id) {
                *visibility[i].entry(l.to_string()).or_insert(0) += v.pixels;
                instances[i].push(VisibleInstance {
                    id: v.id,
                    label: l.to_string(),
                    pixels: v.pixels,
                });
            }
        }
    }
    let mut sim = HistogramSimilarity::new(
        PngFrames {
            paths,
            current: None,
        },
        bins,
    );
    let similarity = sim.all(window)?;

    let questions = match std::fs::read_to_string(dir.join("questions.jsonl")) {
        Ok(text) => text
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                serde_json::from_str(l)
                    .map_err(|e| SamplerError::Frames(format!("questions.jsonl: {e}")))
            })
            .collect::<Result<Vec<SceneQuestion>, _>>()?,
        Err(_) => Vec::new(),
    };
    Ok(SceneData {
        name: dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        visibility,
        instances,
        labels,
        fps: info.fps,
        similarity,
        questions,
    })
}
