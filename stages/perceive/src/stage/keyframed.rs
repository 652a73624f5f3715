//! The input side shared by the stages that work on the final key frames (`embed.*`,
//! `depth.model`): hold the frame store(s), keep the last key frame revision, and hand back
//! the frames to process once every input ended.

use std::collections::BTreeSet;

use anyhow::Context;
use sm_messages::{CameraIntrinsics, Detections, KeyFrames};
use sm_runtime::{Event, Held, StageContext};

use super::service::final_targets;

/// Everything received, with the non-target frames already released.
pub(crate) struct Gathered {
    pub frames: Held,
    /// The optional second store (`depth.model`'s metric cue), when wired.
    pub extra: Option<Held>,
    /// Final key frames (every frame of the store when `keyframes` is unwired), ascending.
    pub targets: Vec<u64>,
    /// Detections per frame, when an optional `detections` input is wired.
    pub detections: std::collections::BTreeMap<u64, Detections>,
    /// The camera, when an optional `camera` input is wired.
    pub camera: Option<CameraIntrinsics>,
}

/// Receives `frames`, `keyframes` (optional) and the optional store `extra_port` together
/// until all of them ended.
pub(crate) fn gather(
    ctx: &mut StageContext,
    extra_port: Option<&'static str>,
) -> anyhow::Result<Gathered> {
    gather_with(ctx, extra_port, false)
}

/// [`gather`], also receiving the optional `detections` and `camera` inputs when `cues`
/// (`depth.model`'s known-height scale).
pub(crate) fn gather_with(
    ctx: &mut StageContext,
    extra_port: Option<&'static str>,
    cues: bool,
) -> anyhow::Result<Gathered> {
    let wired = ctx.has_input("keyframes");
    let mut ports = vec!["frames", "keyframes"];
    ports.extend(extra_port);
    if cues {
        ports.extend(["detections", "camera"]);
    }
    let mut events = ctx.events(&ports)?;
    let mut extra = extra_port
        .filter(|p| events.is_wired(p))
        .map(|p| ctx.held(p));
    let mut detections = std::collections::BTreeMap::new();
    let mut camera = None;
    let mut frames = ctx.held("frames");
    let mut last: Option<KeyFrames> = None;
    while let Some(event) = events.recv()? {
        let Event::Input { port, message: m } = event else {
            continue;
        };
        match port {
            "frames" => {
                if frames.insert_frame(m) {
                    events.close("frames");
                }
            }
            "keyframes" => last = Some(m.meta().context("decoding KeyFrames")?),
            "detections" => {
                let d: Detections = m.meta().context("decoding Detections")?;
                detections.insert(d.index, d);
            }
            "camera" => camera = Some(m.meta().context("decoding the camera")?),
            _ => {
                if let Some(e) = extra.as_mut() {
                    e.insert(m);
                }
            }
        }
    }
    if wired && last.is_none() {
        tracing::warn!("no key frames arrived: nothing to process");
    }
    let held: Vec<u64> = frames.arrived().collect();
    let targets = final_targets(wired, last.as_ref(), &held);
    let keep: BTreeSet<u64> = targets.iter().copied().collect();
    frames.release_all_but(&keep);
    if let Some(e) = extra.as_mut() {
        e.release_all_but(&keep);
    }
    Ok(Gathered {
        frames,
        extra,
        targets,
        detections,
        camera,
    })
}

impl Gathered {
    /// Brings the frames (and the extra store's messages) of `batch` back if a bounded
    /// store let them go.
    pub fn fetch(&mut self, batch: &[u64]) -> anyhow::Result<()> {
        for &i in batch {
            self.frames.fetch(i)?;
            if let Some(e) = self.extra.as_mut() {
                e.fetch(i)?;
            }
        }
        Ok(())
    }
}
