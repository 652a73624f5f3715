//! `match.xfeat`: the pixel matches between two video frames, served on request. Alignment
//! asks for the pairs it measures (the tree's candidates, the odometry chains, bridges,
//! loop closures) and refinement for the pairs it re-checks; each frame's XFeat features are
//! computed once and each pair's matches once, whoever asks.
//!
//! Being a stage of its own makes the matches part of a recording: a replay that changes
//! alignment's parameters answers the pairs asked before from the recording and matches
//! only the new ones (`smrun replay`, docs/API.md).
//!
//! The loop: hold the frame store until it is complete (by the frames' own count, or its
//! end), then serve requests until every client has gone. With `keyframes` wired, the key
//! frames' features are computed between requests as soon as the selection arrives, so that
//! alignment's first pairs do not wait for them (not in a replay, whose recording answers
//! the pairs asked before).

use anyhow::Context;
use serde::Deserialize;
use sm_graph::{NodeConfig, ParamDecl, ParamType, PortDecl, StageDescriptor};
use std::collections::{BTreeSet, VecDeque};
use std::time::Instant;

use sm_messages::{match_values, Frame, KeyFrames, MatchRequest, MatchResponse};
use sm_runtime::{Event, Events, Held, Received, Request, Stage, StageContext};
use sm_vision::matching::{FeatureCache, MatchCache, PixelMatch, XFeatConfig, KIND};
use sm_vision::{RgbImage, VisionError};

pub const DESCRIPTOR: StageDescriptor = StageDescriptor {
    kind: KIND,
    binary: "sm-match",
    doc: "XFeat pixel matches between two frames, on request (features once per frame, matches once per pair)",
    inputs: &[
        PortDecl::input("frames", "Frame", "the video buffer (frame store)"),
        PortDecl::optional(
            "keyframes",
            "KeyFrames",
            "key frames: their features are computed before anyone asks for them",
        ),
    ],
    outputs: &[PortDecl::server(
        "matches",
        "MatchService",
        "{\"a\":i,\"b\":j} -> {\"a\",\"b\",\"matches\":n,\"matcher\"} + n x [ax, ay, bx, by, score] f32",
    )],
    params: &[
        ParamDecl::new("top_k", ParamType::Int, Some("4096"), "XFeat keypoints per frame").min(1.0),
        ParamDecl::new(
            "min_cosine",
            ParamType::Float,
            Some("0.82"),
            "XFeat mutual nearest neighbours below this cosine are dropped",
        )
        .range(-1.0, 1.0),
        ParamDecl::new(
            "detection_threshold",
            ParamType::Float,
            Some("0.05"),
            "XFeat keypoint heatmap threshold",
        )
        .range(0.0, 1.0),
    ],
};

/// Every stage kind of this crate.
pub const DESCRIPTORS: &[StageDescriptor] = &[DESCRIPTOR];

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub top_k: i64,
    pub min_cosine: f64,
    pub detection_threshold: f64,
}

/// The stage: XFeat, its per-frame features and the pairs matched so far.
pub struct MatchXFeat {
    features: FeatureCache,
    pairs: MatchCache,
}

impl Stage for MatchXFeat {
    type Params = Params;

    fn new(p: Params, _config: &NodeConfig) -> anyhow::Result<Self> {
        let config = XFeatConfig {
            top_k: usize::try_from(p.top_k).context("parameter top_k must be >= 1")?,
            min_cosine: p.min_cosine as f32,
            detection_threshold: p.detection_threshold as f32,
            ..XFeatConfig::default()
        };
        Ok(MatchXFeat {
            features: FeatureCache::load(config).context("loading match.xfeat")?,
            pairs: MatchCache::default(),
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mut server = ctx.server("matches")?;
        let mut events = ctx.events(&["frames", "keyframes"])?;
        let mut frames = ctx.held("frames");
        // A replay answers the pairs asked before: features ahead would be wasted. The
        // selection is still read, so that its producer never waits on this reader.
        let mut ahead = Ahead {
            off: server.replays(),
            ..Ahead::default()
        };
        hold_store(&mut events, &mut frames, &mut ahead)?;
        tracing::info!("{} frames in the store", frames.count());
        let mut served = 0usize;
        // Key frames known or still to come: serve what is asked, compute features between.
        while ahead.pending(&events) {
            if let Some(req) = server.try_recv()? {
                self.serve(&mut frames, req)?;
                served += 1;
            } else if let Some(event) = events.try_recv()? {
                ahead.take(event)?;
            } else if let Some(i) = ahead.todo.pop_front() {
                if self.prefetch(&mut frames, i)? {
                    ahead.computed += 1;
                }
            } else if server.all_gone() {
                break;
            } else {
                ahead.idle();
            }
        }
        while let Some(req) = server.recv()? {
            self.serve(&mut frames, req)?;
            served += 1;
        }
        tracing::info!(
            "{served} requests matched ({} frames' features, {} ahead of a request, {} pairs), {} answered from a recording",
            self.features.extractions,
            ahead.computed,
            self.pairs.len(),
            server.replayed()
        );
        Ok(())
    }
}

impl MatchXFeat {
    /// Answers one request; a request that cannot be served is answered with its error,
    /// and the error ends the stage.
    fn serve(&mut self, frames: &mut Held, req: Request) -> anyhow::Result<()> {
        let asked: anyhow::Result<MatchRequest> =
            req.meta().context("decoding a MatchService request");
        let result = asked.and_then(|r| {
            self.matches(frames, r.a, r.b)
                .with_context(|| format!("matching frames {} and {}", r.a, r.b))
                .map(|m| (r, m))
        });
        match result {
            Ok((r, m)) => {
                let values = match_values(&m);
                let meta = MatchResponse {
                    a: r.a,
                    b: r.b,
                    matches: m.len(),
                    matcher: KIND.to_string(),
                    error: None,
                };
                req.respond_with_blob(&meta, values.len() * 4, |blob| {
                    for (dst, v) in blob.chunks_exact_mut(4).zip(&values) {
                        dst.copy_from_slice(&v.to_le_bytes());
                    }
                })?;
                Ok(())
            }
            Err(e) => {
                req.respond(&MatchResponse {
                    matcher: KIND.to_string(),
                    error: Some(format!("{e:#}")),
                    ..MatchResponse::default()
                })?;
                Err(e.context("serving a MatchService request"))
            }
        }
    }

    /// Computes frame `i`'s features before it is asked for; false when they were there
    /// already, or the store cannot give the frame (left to the request that needs it).
    fn prefetch(&mut self, frames: &mut Held, i: u64) -> anyhow::Result<bool> {
        if frames.fetch(i).is_err() {
            return Ok(false);
        }
        let Some(m) = frames.get(i) else {
            return Ok(false);
        };
        let before = self.features.extractions;
        self.features
            .ensure(i, || rgb_image(m))
            .with_context(|| format!("the features of key frame {i}"))?;
        Ok(self.features.extractions > before)
    }

    fn matches(&mut self, frames: &mut Held, a: u64, b: u64) -> anyhow::Result<Vec<PixelMatch>> {
        // A bounded store may have let them go.
        frames.fetch(a)?;
        frames.fetch(b)?;
        let frames = &*frames;
        let features = &mut self.features;
        let image_of = |i: u64| -> Result<RgbImage, VisionError> {
            let m = frames
                .get(i)
                .ok_or_else(|| VisionError::Input(format!("frame {i} is not in the store")))?;
            rgb_image(m).map_err(|e| VisionError::Input(format!("{e:#}")))
        };
        Ok(self
            .pairs
            .get(a, b, |lo, hi| features.match_pair(lo, hi, image_of))?)
    }
}

/// The key frames whose features are to be computed before they are asked for.
#[derive(Default)]
struct Ahead {
    todo: VecDeque<u64>,
    queued: BTreeSet<u64>,
    /// Features computed ahead of a request.
    computed: usize,
    /// Selections are read but not acted on.
    off: bool,
    idle_since: Option<Instant>,
}

impl Ahead {
    /// Adds the frames of a new selection revision not queued before.
    fn take(&mut self, event: Event) -> anyhow::Result<()> {
        if let Event::Input { message, .. } = event {
            if self.off {
                return Ok(());
            }
            let k: KeyFrames = message.meta().context("decoding KeyFrames")?;
            for i in k.indices {
                if self.queued.insert(i) {
                    self.todo.push_back(i);
                }
            }
        }
        self.idle_since = None;
        Ok(())
    }

    /// True while there are features to compute or a selection may still arrive.
    fn pending(&self, events: &Events) -> bool {
        !self.todo.is_empty() || events.is_open("keyframes")
    }

    /// Nothing to do but wait for a request or the selection: a short pause, longer as
    /// the wait goes on.
    fn idle(&mut self) {
        let since = *self.idle_since.get_or_insert_with(Instant::now);
        std::thread::sleep(sm_runtime::iox::poll_pause(
            since.elapsed(),
            std::time::Duration::from_millis(2),
        ));
    }
}

/// The frame store, held in place until it is complete: by the frames' own count
/// (`Frame::total`, a source may end its store only after its readers let go), or its end.
/// A key frame selection that arrives meanwhile is queued in `ahead`.
fn hold_store(events: &mut Events, frames: &mut Held, ahead: &mut Ahead) -> anyhow::Result<()> {
    while events.is_open("frames") {
        let Some(event) = events.recv()? else {
            break;
        };
        match event {
            Event::Input {
                port: "frames",
                message,
            } => {
                if frames.insert_frame(message) {
                    events.close("frames");
                }
            }
            other => ahead.take(other)?,
        }
    }
    Ok(())
}

/// A copy of a frame's RGB pixels (XFeat takes owned images).
fn rgb_image(m: &Received) -> anyhow::Result<RgbImage> {
    let f: Frame = m.meta().context("decoding a Frame header")?;
    Ok(RgbImage::from_frame(&f, m.blob())?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sm_messages::matches_from_values;

    #[test]
    fn descriptor_defaults_are_the_library_defaults() {
        let d = XFeatConfig::default();
        let default = |name: &str| {
            DESCRIPTOR
                .params
                .iter()
                .find(|p| p.name == name)
                .and_then(|p| p.default)
                .unwrap()
        };
        assert_eq!(default("top_k"), d.top_k.to_string());
        assert_eq!(default("min_cosine").parse::<f32>().unwrap(), d.min_cosine);
        assert_eq!(
            default("detection_threshold").parse::<f32>().unwrap(),
            d.detection_threshold
        );
    }

    #[test]
    fn matches_survive_the_response_blob() {
        let m = vec![
            ([1.5, 2.0], [3.0, 4.25], 0.9),
            ([0.0, 1.0], [2.0, 3.0], 0.85),
        ];
        let values = match_values(&m);
        assert_eq!(values.len(), 10);
        assert_eq!(matches_from_values(&values, 2), Some(m));
        assert_eq!(matches_from_values(&values[..9], 2), None);
    }
}
