//! The input side shared by the stages that work on the final key frames (`embed.*`,
//! `depth.model`): hold the frame store(s), keep the last key frame revision, and hand back
//! the frames to process once every input ended.

use std::collections::BTreeSet;

use anyhow::Context;
use sm_messages::KeyFrames;
use sm_runtime::{recv_any, InputPort, StageContext};

use super::held::Held;
use super::service::final_targets;

/// Everything received, with the non-target frames already released.
pub(crate) struct Gathered {
    pub frames: Held,
    /// The optional second store (`depth.model`'s metric cue), when wired.
    pub extra: Option<Held>,
    /// Final key frames (every frame of the store when `keyframes` is unwired), ascending.
    pub targets: Vec<u64>,
}

/// Receives `frames`, `keyframes` (optional) and the optional store `extra_port` together
/// until all of them ended.
pub(crate) fn gather(ctx: &mut StageContext, extra_port: Option<&str>) -> anyhow::Result<Gathered> {
    let mut frames_in = ctx.input("frames")?;
    let mut keyframes_in = ctx.optional_input("keyframes")?;
    let mut extra_in = match extra_port {
        Some(p) => ctx.optional_input(p)?,
        None => None,
    };
    let mut frames = Held::default();
    let mut extra = extra_in.as_ref().map(|_| Held::default());
    let mut last: Option<KeyFrames> = None;
    let mut cursor = 0;
    loop {
        let received = {
            let mut inputs: Vec<&mut InputPort> = vec![&mut frames_in];
            let keyframes_at = keyframes_in.as_mut().map(|k| {
                inputs.push(k);
                inputs.len() - 1
            });
            if let Some(e) = extra_in.as_mut() {
                inputs.push(e);
            }
            recv_any(&mut inputs, &mut cursor)?.map(|(i, m)| (i, keyframes_at, m))
        };
        let Some((which, keyframes_at, m)) = received else {
            break;
        };
        if which == 0 {
            frames.insert(m);
        } else if Some(which) == keyframes_at {
            last = Some(m.meta().context("decoding KeyFrames")?);
        } else if let Some(e) = extra.as_mut() {
            e.insert(m);
        }
    }
    let wired = keyframes_in.is_some();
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
    })
}
