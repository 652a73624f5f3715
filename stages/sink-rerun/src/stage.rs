//! `sink.rerun` as a stage: every wired input is logged through a [`SceneSink`] as its
//! messages arrive, and `OUT/sink.rerun.json` records what was (not) logged.
//!
//! All inputs are optional, so one sink fits any graph. They are read together through the
//! runtime's input loop ([`StageContext::events`]), which waits on all of them at once: the
//! sink never polls, and a slow producer on one port never holds back the others. Each
//! received frame-store frame is a borrowed sample of the store, released as soon as it is
//! logged (the `Received` is dropped), so the sink never pins the source's buffer; a store
//! is let go of as soon as all of its frames arrived, since its source ends it only after
//! its readers let go.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use sm_graph::NodeConfig;
use sm_messages::{
    Answer, CameraIntrinsics, Depth, Detections, Frame, MemoryImage, ObjectPoints, Poses, Query,
    Tree,
};
use sm_runtime::{Event, Received, Stage, StageContext};

use crate::{LogStats, LoggerOptions, SceneSink, SinkError, SinkMode};

/// File name of the stage's report in `OUT/`.
pub const REPORT_FILE: &str = "sink.rerun.json";
/// In `connect` mode the recording is also written here (in OUT), so that it is kept when no
/// viewer takes it.
pub const CONNECT_COPY: &str = "run.rrd";

/// The inputs, in the order they are taken (and reported).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Input {
    Frames,
    Depth,
    Camera,
    Detections,
    Points,
    Objects,
    Poses,
    Tree,
    Memory,
    Image,
    Query,
    Answer,
}

impl Input {
    pub const ALL: [Input; 12] = [
        Input::Frames,
        Input::Depth,
        Input::Camera,
        Input::Detections,
        Input::Points,
        Input::Objects,
        Input::Poses,
        Input::Tree,
        Input::Memory,
        Input::Image,
        Input::Query,
        Input::Answer,
    ];

    /// The input of port `port`.
    fn of_port(port: &str) -> Option<Input> {
        Input::ALL.into_iter().find(|i| i.port() == port)
    }

    /// The port name in the graph.
    pub fn port(self) -> &'static str {
        match self {
            Input::Frames => "frames",
            Input::Depth => "depth",
            Input::Camera => "camera",
            Input::Detections => "detections",
            Input::Points => "points",
            Input::Objects => "objects",
            Input::Poses => "poses",
            Input::Tree => "tree",
            Input::Memory => "memory",
            Input::Image => "image",
            Input::Query => "query",
            Input::Answer => "answer",
        }
    }
}

pub use sm_sink_rerun_descriptor::{DESCRIPTOR, DESCRIPTORS, INPUTS};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub mode: String,
    pub path: String,
    pub url: String,
    pub viewer: String,
    pub every_nth_frame: i64,
    pub recording_name: String,
    pub blueprint: bool,
    pub flush_timeout_s: f64,
}

/// Builds the sink mode from the parameters; a relative `path` lives in `out_dir`.
pub fn sink_mode(p: &Params, out_dir: &Path) -> Result<SinkMode, SinkError> {
    match p.mode.as_str() {
        "save" => {
            let path = PathBuf::from(&p.path);
            let path = if path.is_absolute() {
                path
            } else {
                out_dir.join(path)
            };
            Ok(SinkMode::Save { path })
        }
        "connect" => SinkMode::from_params("connect", Some(&p.url)),
        "spawn" => SinkMode::from_params("spawn", Some(&p.viewer)),
        other => SinkMode::from_params(other, None),
    }
}

/// What arrived on one input, and what of it was logged.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct InputCounts {
    pub received: u64,
    /// Messages whose `on_*` call returned an error (also counted in `LogStats`).
    pub errors: u64,
    /// Frames and depth maps left out on purpose by `every_nth_frame`.
    pub thinned: u64,
}

/// The content of `OUT/sink.rerun.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub mode: String,
    /// The file (save), address (connect) or viewer (spawn).
    pub target: String,
    pub every_nth_frame: u64,
    pub inputs: BTreeMap<Input, InputCounts>,
    pub stats: LogStats,
    /// Failures plus skips (`stats.failed + stats.skipped`).
    pub not_logged: u64,
    /// Why closing the recording failed, if it did.
    pub finish_error: Option<String>,
}

/// `sink.rerun`.
pub struct RerunSink {
    params: Params,
    every_nth: u64,
    options: LoggerOptions,
}

impl Stage for RerunSink {
    type Params = Params;

    fn new(p: Params, config: &NodeConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(
            p.every_nth_frame >= 1,
            "parameter every_nth_frame must be >= 1, got {}",
            p.every_nth_frame
        );
        anyhow::ensure!(
            p.flush_timeout_s.is_finite() && p.flush_timeout_s > 0.0,
            "parameter flush_timeout_s must be > 0, got {}",
            p.flush_timeout_s
        );
        // Check the mode and its target before any port is created.
        sink_mode(&p, &config.out_dir).context("parameter mode")?;
        let recording_name = if p.recording_name.is_empty() {
            format!("{} {}", config.graph, config.run_id)
        } else {
            p.recording_name.clone()
        };
        let options = LoggerOptions {
            recording_name: Some(recording_name),
            blueprint: p.blueprint,
            flush_timeout: Duration::from_secs_f64(p.flush_timeout_s),
            connect_copy: Some(config.out_dir.join(CONNECT_COPY)),
            ..LoggerOptions::default()
        };
        Ok(RerunSink {
            every_nth: p.every_nth_frame as u64,
            params: p,
            options,
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let mode = sink_mode(&self.params, ctx.out_dir())?;
        let target = match &mode {
            SinkMode::Save { path } => path.display().to_string(),
            SinkMode::Connect { url } => url.clone(),
            SinkMode::Spawn { executable, .. } => executable
                .as_ref()
                .map_or_else(|| "rerun".to_owned(), |e| e.display().to_string()),
        };
        let ports: Vec<&'static str> = Input::ALL.iter().map(|i| i.port()).collect();
        let mut events = ctx.events(&ports)?;
        let wired: Vec<Input> = Input::ALL
            .into_iter()
            .filter(|i| events.is_wired(i.port()))
            .collect();
        if wired.is_empty() {
            tracing::warn!("sink.rerun has no wired input: the recording will be empty");
        }
        let mut sink = SceneSink::open(mode, self.options.clone())
            .with_context(|| format!("opening the Rerun recording ({target})"))?;
        let mut counts: BTreeMap<Input, InputCounts> =
            wired.iter().map(|k| (*k, InputCounts::default())).collect();
        let mut stores = StoreProgress::default();

        // Receive until every input ended; a transport error (SIGTERM included) still
        // closes the recording below, so a stopped run leaves a valid file.
        let mut intake = Intake {
            sink: &mut sink,
            counts: &mut counts,
            stores: &mut stores,
            every_nth: self.every_nth,
        };
        let outcome = loop {
            match events.recv() {
                // `message` drops after logging: a frame store sample goes back to the source.
                Ok(Some(Event::Input { port, message })) => {
                    // Events only names the ports it was given, all of them inputs.
                    let Some(kind) = Input::of_port(port) else {
                        continue;
                    };
                    intake.take(kind, &message);
                    if intake.stores.complete(kind) {
                        tracing::debug!("input `{port}` done");
                        events.close(port);
                    }
                }
                Ok(Some(Event::InputEnded { .. })) => {}
                Ok(None) => break Ok(()),
                Err(e) => break Err(e),
            }
        };
        drop(events);

        let before_finish = sink.stats().clone();
        let (stats, finish_error) = match sink.finish() {
            Ok(stats) => (stats, None),
            Err(e) => (before_finish, Some(e.to_string())),
        };
        let not_logged = stats.not_logged();
        let report = Report {
            mode: self.params.mode.clone(),
            target: target.clone(),
            every_nth_frame: self.every_nth,
            inputs: counts,
            not_logged,
            finish_error: finish_error.clone(),
            stats,
        };
        let path = ctx.out_dir().join(REPORT_FILE);
        std::fs::write(&path, serde_json::to_vec_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
        outcome?;
        if let Some(e) = finish_error {
            anyhow::bail!("closing the Rerun recording ({target}): {e}");
        }
        if not_logged > 0 {
            tracing::warn!(
                "rerun sink: {not_logged} items not logged ({} failed, {} skipped); first: {}",
                report.stats.failed,
                report.stats.skipped,
                report.stats.messages.first().map_or("", String::as_str)
            );
        }
        tracing::info!(
            "rerun sink: {} log calls to {target} ({} unassigned clouds)",
            report.stats.logged,
            report.stats.unassigned_clouds
        );
        Ok(())
    }
}

/// Which frame indices the store inputs delivered, against the frame count the frames
/// announce (`Frame::total`). A store whose every announced frame arrived is let go before
/// its end-of-stream: the scene source ends its depth store and waits for the readers to
/// leave before it ends the frame store, so a reader that held `depth` until `frames`
/// ended would wait forever.
#[derive(Debug, Default)]
struct StoreProgress {
    total: Option<u64>,
    frames: std::collections::BTreeSet<u64>,
    depth: std::collections::BTreeSet<u64>,
}

impl StoreProgress {
    fn saw(&mut self, kind: Input, index: u64, total: Option<u64>) {
        if total.is_some() {
            self.total = total;
        }
        match kind {
            Input::Frames => {
                self.frames.insert(index);
            }
            Input::Depth => {
                self.depth.insert(index);
            }
            _ => {}
        }
    }

    fn complete(&self, kind: Input) -> bool {
        let Some(total) = self.total else {
            return false;
        };
        let seen = match kind {
            Input::Frames => &self.frames,
            Input::Depth => &self.depth,
            _ => return false,
        };
        seen.len() as u64 >= total
    }
}

/// Where received messages go: the sink, plus the per-input counts.
struct Intake<'a> {
    sink: &'a mut SceneSink,
    counts: &'a mut BTreeMap<Input, InputCounts>,
    stores: &'a mut StoreProgress,
    every_nth: u64,
}

impl Intake<'_> {
    fn take(&mut self, kind: Input, msg: &Received) {
        let c = self.counts.entry(kind).or_default();
        c.received += 1;
        match dispatch(self.sink, kind, msg, self.every_nth, self.stores) {
            Ok(Logged::Yes) => {}
            Ok(Logged::Thinned) => c.thinned += 1,
            // Counted and warned about by the sink; keep going.
            Err(_) => c.errors += 1,
        }
    }
}

/// Outcome of one message.
enum Logged {
    Yes,
    /// A frame or depth map left out by `every_nth_frame`.
    Thinned,
}

/// Decodes one message and hands it to the sink. Undecodable meta is counted as a failure.
fn dispatch(
    sink: &mut SceneSink,
    kind: Input,
    msg: &Received,
    every_nth: u64,
    stores: &mut StoreProgress,
) -> Result<Logged, SinkError> {
    match kind {
        Input::Frames => {
            let frame: Frame = decode(sink, kind, msg)?;
            stores.saw(kind, frame.index, frame.total);
            if !frame.index.is_multiple_of(every_nth) {
                return Ok(Logged::Thinned);
            }
            sink.on_frame(&frame, msg.blob())?;
        }
        Input::Depth => {
            let depth: Depth = decode(sink, kind, msg)?;
            stores.saw(kind, depth.index, None);
            if !depth.index.is_multiple_of(every_nth) {
                return Ok(Logged::Thinned);
            }
            sink.on_depth(&depth, msg.blob())?;
        }
        Input::Camera => {
            let camera: CameraIntrinsics = decode(sink, kind, msg)?;
            sink.on_camera(&camera)?;
        }
        Input::Detections => {
            let detections: Detections = decode(sink, kind, msg)?;
            sink.on_detections(&detections)?;
        }
        Input::Points => {
            let points: ObjectPoints = decode(sink, kind, msg)?;
            sink.on_object_points(&points, msg.blob())?;
        }
        Input::Objects => {
            let points: ObjectPoints = decode(sink, kind, msg)?;
            sink.on_fused_objects(&points, msg.blob())?;
        }
        Input::Poses => {
            let poses: Poses = decode(sink, kind, msg)?;
            sink.on_poses(&poses)?;
        }
        Input::Tree => {
            let tree: Tree = decode(sink, kind, msg)?;
            sink.on_tree(&tree)?;
        }
        Input::Memory => {
            let memory: sm_memory::Memory = decode(sink, kind, msg)?;
            sink.on_memory(&memory)?;
        }
        Input::Image => {
            let image: MemoryImage = decode(sink, kind, msg)?;
            sink.on_memory_image(&image, msg.blob())?;
        }
        Input::Query => {
            let query: Query = decode(sink, kind, msg)?;
            sink.on_query(&query)?;
        }
        Input::Answer => {
            let answer: Answer = decode(sink, kind, msg)?;
            sink.on_answer(&answer)?;
        }
    }
    Ok(Logged::Yes)
}

fn decode<T: serde::de::DeserializeOwned>(
    sink: &mut SceneSink,
    kind: Input,
    msg: &Received,
) -> Result<T, SinkError> {
    msg.meta::<T>().map_err(|e| {
        sink.logger().fail(SinkError::BadPayload {
            entity: format!("input `{}`", kind.port()),
            reason: format!("undecodable message: {e}"),
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sm_sink_rerun_descriptor::DEFAULT_URL_TOML;

    #[test]
    fn descriptor_declares_every_input_optional_and_the_default_url() {
        assert_eq!(DESCRIPTOR.inputs.len(), Input::ALL.len());
        for (decl, input) in DESCRIPTOR.inputs.iter().zip(Input::ALL) {
            assert_eq!(decl.name, input.port());
            assert!(!decl.required, "{}", decl.name);
        }
        assert_eq!(
            DEFAULT_URL_TOML,
            format!("\"{}\"", crate::DEFAULT_CONNECT_URL)
        );
    }

    #[test]
    fn every_port_type_is_a_message_type() {
        let names: Vec<&str> = [
            sm_messages::PortType::Frame,
            sm_messages::PortType::Depth,
            sm_messages::PortType::Camera,
            sm_messages::PortType::Detections,
            sm_messages::PortType::ObjectPoints,
            sm_messages::PortType::Poses,
            sm_messages::PortType::Tree,
            sm_messages::PortType::Memory,
            sm_messages::PortType::MemoryImage,
            sm_messages::PortType::Query,
            sm_messages::PortType::Answer,
        ]
        .iter()
        .map(|t| t.name())
        .collect();
        for decl in DESCRIPTOR.inputs {
            assert!(names.contains(&decl.ty), "{}: {}", decl.name, decl.ty);
        }
    }

    #[test]
    fn a_store_is_complete_once_every_announced_frame_arrived() {
        let mut stores = StoreProgress::default();
        stores.saw(Input::Depth, 0, None);
        assert!(!stores.complete(Input::Depth), "no total announced yet");
        for i in 0..3 {
            stores.saw(Input::Frames, i, Some(3));
        }
        stores.saw(Input::Depth, 1, None);
        // A repeated index does not count twice.
        stores.saw(Input::Depth, 1, None);
        assert!(stores.complete(Input::Frames));
        assert!(!stores.complete(Input::Depth));
        stores.saw(Input::Depth, 2, None);
        assert!(stores.complete(Input::Depth));
        assert!(!stores.complete(Input::Camera));
    }

    fn params(mode: &str) -> Params {
        Params {
            mode: mode.into(),
            path: "run.rrd".into(),
            url: crate::DEFAULT_CONNECT_URL.into(),
            viewer: String::new(),
            every_nth_frame: 1,
            recording_name: String::new(),
            blueprint: true,
            flush_timeout_s: 10.0,
        }
    }

    #[test]
    fn save_paths_are_relative_to_out() {
        let out = Path::new("/tmp/out");
        assert_eq!(
            sink_mode(&params("save"), out).unwrap(),
            SinkMode::Save {
                path: out.join("run.rrd")
            }
        );
        let mut p = params("save");
        p.path = "/abs/x.rrd".into();
        assert_eq!(
            sink_mode(&p, out).unwrap(),
            SinkMode::Save {
                path: PathBuf::from("/abs/x.rrd")
            }
        );
    }

    #[test]
    fn connect_checks_the_address_and_spawn_takes_an_optional_viewer() {
        let out = Path::new("/tmp/out");
        let mut p = params("connect");
        assert!(matches!(
            sink_mode(&p, out).unwrap(),
            SinkMode::Connect { url } if url == crate::DEFAULT_CONNECT_URL
        ));
        p.url = "http://nowhere".into();
        assert!(sink_mode(&p, out).is_err());
        assert!(matches!(
            sink_mode(&params("spawn"), out).unwrap(),
            SinkMode::Spawn {
                executable: None,
                ..
            }
        ));
        assert!(sink_mode(&params("record"), out).is_err());
    }
}
