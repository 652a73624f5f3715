//! The input side shared by the stages that work on the final key frames (`embed.*`,
//! `depth.model`): hold the frame store(s), keep the last key frame revision, and hand back
//! the frames to process once every input ended.

use std::collections::BTreeSet;

use anyhow::Context;
use sm_messages::{CameraIntrinsics, Detections, KeyFrames};
use sm_runtime::StageContext;

use super::held::Held;
use super::inputs::{hold_frame, Inputs};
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
pub(crate) fn gather(ctx: &mut StageContext, extra_port: Option<&str>) -> anyhow::Result<Gathered> {
    gather_with(ctx, extra_port, false)
}

/// [`gather`], also receiving the optional `detections` and `camera` inputs when `cues`
/// (`depth.model`'s known-height scale).
pub(crate) fn gather_with(
    ctx: &mut StageContext,
    extra_port: Option<&str>,
    cues: bool,
) -> anyhow::Result<Gathered> {
    const FRAMES: usize = 0;
    const KEYFRAMES: usize = 1;
    const EXTRA: usize = 2;
    const DETECTIONS: usize = 3;
    let keyframes_in = ctx.optional_input("keyframes")?;
    let wired = keyframes_in.is_some();
    let extra_in = match extra_port {
        Some(p) => ctx.optional_input(p)?,
        None => None,
    };
    let mut extra = extra_in.as_ref().map(|_| Held::default());
    let (detections_in, camera_in) = if cues {
        (
            ctx.optional_input("detections")?,
            ctx.optional_input("camera")?,
        )
    } else {
        (None, None)
    };
    let mut inputs = Inputs::new(vec![
        Some(ctx.input("frames")?),
        keyframes_in,
        extra_in,
        detections_in,
        camera_in,
    ]);
    let mut detections = std::collections::BTreeMap::new();
    let mut camera = None;
    let mut frames = Held::default();
    let mut last: Option<KeyFrames> = None;
    while let Some((slot, m)) = inputs.next()? {
        match slot {
            FRAMES => {
                if hold_frame(&mut frames, m) {
                    inputs.close(FRAMES);
                }
            }
            KEYFRAMES => last = Some(m.meta().context("decoding KeyFrames")?),
            EXTRA => {
                if let Some(e) = extra.as_mut() {
                    e.insert(m);
                }
            }
            DETECTIONS => {
                let d: Detections = m.meta().context("decoding Detections")?;
                detections.insert(d.index, d);
            }
            _ => camera = Some(m.meta().context("decoding the camera")?),
        }
    }
    if wired && last.is_none() {
        tracing::warn!("no key frames arrived: nothing to process");
    }
    let targets = final_targets(wired, last.as_ref(), &frames.indices());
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
