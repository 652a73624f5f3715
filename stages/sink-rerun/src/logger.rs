//! `RerunLogger`: one recording stream in one of the three modes, with counted failures.
//!
//! Every log call goes through [`RerunLogger::log`] / [`RerunLogger::log_static`] so that
//! nothing the SDK refuses disappears: it is counted in [`LogStats::failed`] with its
//! message. Items the sink itself cannot place (a pose that is missing, a payload whose
//! length does not match its header) are counted in [`LogStats::skipped`].

use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use rerun::{AsComponents, RecordingStream, RecordingStreamBuilder};

use crate::error::SinkError;
use crate::mode::{find_viewer, viewer_version, SinkMode, SDK_VERSION};

pub use crate::paths::{FRAME_TIMELINE, VIDEO_TIMELINE, WALL_TIMELINE};

/// How many error messages are kept verbatim (the counts are always complete).
const KEPT_ERRORS: usize = 32;

/// Options shared by all modes.
#[derive(Debug, Clone)]
pub struct LoggerOptions {
    /// Rerun application id (groups recordings in the viewer).
    pub application_id: String,
    /// Human-readable recording name (e.g. the scene and question id).
    pub recording_name: Option<String>,
    /// Send the default layout of [`crate::blueprint::default_blueprint`].
    pub blueprint: bool,
    /// Longest wait for the sink when closing (connect/spawn; a file is always waited for).
    pub flush_timeout: Duration,
    /// `connect` also writes the recording here, so that it is kept when no viewer takes it
    /// (`None`: the viewer only).
    pub connect_copy: Option<PathBuf>,
}

impl Default for LoggerOptions {
    fn default() -> Self {
        Self {
            application_id: "spatialmind".into(),
            recording_name: None,
            blueprint: true,
            flush_timeout: Duration::from_secs(10),
            connect_copy: None,
        }
    }
}

/// What was logged and what could not be.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct LogStats {
    /// Successful log calls.
    pub logged: u64,
    /// Log calls the SDK refused, or payloads that were invalid.
    pub failed: u64,
    /// Items that could not be placed (no pose, no intrinsics, ...), each counted once.
    pub skipped: u64,
    /// Detection clouds that matched no memory object (logged grey under
    /// `world/root/unassigned`, so they are visible, but counted here).
    pub unassigned_clouds: u64,
    /// The first few failure and skip messages, verbatim.
    pub messages: Vec<String>,
}

impl LogStats {
    /// Failures plus skips: everything that did not reach the recording as intended.
    pub fn not_logged(&self) -> u64 {
        self.failed + self.skipped
    }
}

/// A Rerun recording stream plus counters.
pub struct RerunLogger {
    rec: RecordingStream,
    mode: SinkMode,
    options: LoggerOptions,
    stats: LogStats,
}

impl RerunLogger {
    /// Opens the stream. `save` creates the parent directory; `spawn` fails with
    /// [`SinkError::ViewerNotInstalled`] when no viewer binary is found; `connect` does not
    /// wait for the viewer (data is buffered and a failed delivery shows at [`Self::finish`]).
    /// The static setup every recording starts with is logged by [`crate::SceneSink::new`].
    pub fn open(mode: SinkMode, options: LoggerOptions) -> Result<Self, SinkError> {
        let app_id =
            rerun::ApplicationId::try_from(options.application_id.clone()).map_err(|e| {
                SinkError::Mode(format!("application id {:?}: {e}", options.application_id))
            })?;
        let mut builder = RecordingStreamBuilder::new(app_id);
        if let Some(name) = &options.recording_name {
            builder = builder.recording_name(name.clone());
        }
        if options.blueprint {
            builder = builder.with_blueprint(crate::blueprint::default_blueprint());
        }
        let rec = match &mode {
            SinkMode::Save { path } => {
                if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                    std::fs::create_dir_all(parent).map_err(|e| SinkError::NotWritten {
                        path: path.clone(),
                        reason: format!("cannot create {}: {e}", parent.display()),
                    })?;
                }
                builder.save(path)?
            }
            SinkMode::Connect { url } => match &options.connect_copy {
                Some(copy) => builder.set_sinks((grpc_sink(url)?, file_sink(copy)?))?,
                None => builder.connect_grpc_opts(url.clone())?,
            },
            SinkMode::Spawn { executable, port } => {
                let executable = find_viewer(executable.as_deref())?;
                match viewer_version(&executable) {
                    Some(v) if v.contains(SDK_VERSION) => {}
                    Some(v) => tracing::warn!(
                        "viewer {} reports {v:?}, the SDK is {SDK_VERSION}; run tools/fetch-rerun.sh for a matching one",
                        executable.display()
                    ),
                    None => tracing::warn!("viewer {} did not report a version", executable.display()),
                }
                let opts = rerun::SpawnOptions {
                    port: *port,
                    executable_path: Some(executable.to_string_lossy().into_owned()),
                    ..Default::default()
                };
                builder.spawn_opts(&opts)?
            }
        };
        Ok(Self {
            rec,
            mode,
            options,
            stats: LogStats::default(),
        })
    }

    /// The mode the stream was opened in.
    pub fn mode(&self) -> &SinkMode {
        &self.mode
    }

    /// Counters so far.
    pub fn stats(&self) -> &LogStats {
        &self.stats
    }

    /// The underlying stream, for anything this crate does not wrap.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// Sets the `frame` timeline and the wall clock for the following log calls.
    pub fn set_frame(&self, frame: u64) {
        self.rec
            .set_time_sequence(FRAME_TIMELINE, i64::try_from(frame).unwrap_or(i64::MAX));
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        self.rec.set_timestamp_secs_since_epoch(WALL_TIMELINE, now);
    }

    /// Sets the capture-time timeline (seconds since the video's start).
    pub fn set_video_time(&self, timestamp_ns: u64) {
        self.rec
            .set_duration_secs(VIDEO_TIMELINE, timestamp_ns as f64 * 1e-9);
    }

    /// Clears the capture-time timeline so later items are not stamped with a stale value.
    pub fn clear_video_time(&self) {
        self.rec.disable_timeline(VIDEO_TIMELINE);
    }

    /// Logs at the current time; failures are counted and returned.
    pub fn log(&mut self, entity: &str, archetype: &impl AsComponents) -> Result<(), SinkError> {
        match self.rec.log(entity, archetype) {
            Ok(()) => {
                self.stats.logged += 1;
                Ok(())
            }
            Err(e) => Err(self.fail(SinkError::Rerun(format!("{entity}: {e}")))),
        }
    }

    /// Logs static data (valid at all times; a later static write replaces it).
    pub fn log_static(
        &mut self,
        entity: &str,
        archetype: &impl AsComponents,
    ) -> Result<(), SinkError> {
        match self.rec.log_static(entity, archetype) {
            Ok(()) => {
                self.stats.logged += 1;
                Ok(())
            }
            Err(e) => Err(self.fail(SinkError::Rerun(format!("{entity}: {e}")))),
        }
    }

    /// Counts a failure and hands the error back for the caller to return.
    pub fn fail(&mut self, err: SinkError) -> SinkError {
        self.stats.failed += 1;
        self.keep_message(err.to_string());
        tracing::warn!("rerun sink: {err}");
        err
    }

    /// Counts an item that could not be placed.
    pub fn skip(&mut self, reason: impl Into<String>) {
        let reason = reason.into();
        self.stats.skipped += 1;
        tracing::warn!("rerun sink skipped: {reason}");
        self.keep_message(reason);
    }

    /// Counts a cloud that matched no memory object.
    pub fn count_unassigned(&mut self) {
        self.stats.unassigned_clouds += 1;
    }

    /// Sets the unassigned count after a full re-assignment pass.
    pub fn set_unassigned(&mut self, clouds: u64) {
        self.stats.unassigned_clouds = clouds;
    }

    fn keep_message(&mut self, message: String) {
        if self.stats.messages.len() < KEPT_ERRORS {
            self.stats.messages.push(message);
        }
    }

    /// Flushes everything and closes the sink. In `save` mode this drops the file sink,
    /// which writes the RRD footer (`rerun rrd verify` checks it), then checks the file is
    /// there and non-empty. Returns the final counters (a failed flush is an error, since
    /// then an unknown amount of data is lost).
    pub fn finish(mut self) -> Result<LogStats, SinkError> {
        let flushed = match &self.mode {
            SinkMode::Save { .. } => self.rec.flush_blocking(),
            _ => self.rec.flush_with_timeout(self.options.flush_timeout),
        };
        if let Err(e) = flushed {
            if let (SinkMode::Connect { url }, Some(copy)) =
                (&self.mode, &self.options.connect_copy)
            {
                // The viewer is not there (or too slow): the copy holds everything, and the
                // graph's results do not depend on a viewer, so this is a warning.
                tracing::warn!(
                    "no Rerun viewer took the recording at {url} within {:?} ({e}); it is saved in {}",
                    self.options.flush_timeout,
                    copy.display()
                );
                let copy = copy.clone();
                self.rec.disconnect();
                check_written(&copy)?;
                return Ok(self.stats);
            }
            let err = self.fail(SinkError::Flush(e.to_string()));
            self.rec.disconnect();
            return Err(err);
        }
        // Swaps in a buffered sink and drops the real one; the file sink's drop joins its
        // writer thread after the footer is written.
        self.rec.disconnect();
        if let SinkMode::Save { path } = &self.mode {
            check_written(path)?;
        }
        Ok(self.stats)
    }
}

/// The gRPC sink of a `rerun+http://HOST:PORT/proxy` address.
fn grpc_sink(url: &str) -> Result<rerun::sink::GrpcSink, SinkError> {
    use rerun::external::re_uri::RedapUri;
    match url.parse::<RedapUri>() {
        Ok(RedapUri::Proxy(uri)) => Ok(rerun::sink::GrpcSink::new(uri)),
        _ => Err(SinkError::Mode(format!(
            "`connect` needs a proxy address like {}, got {url:?}",
            crate::mode::DEFAULT_CONNECT_URL
        ))),
    }
}

/// A file sink at `path`, its folder created.
fn file_sink(path: &PathBuf) -> Result<rerun::sink::FileSink, SinkError> {
    let not_written = |reason: String| SinkError::NotWritten {
        path: path.clone(),
        reason,
    };
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| not_written(format!("cannot create {}: {e}", parent.display())))?;
    }
    rerun::sink::FileSink::new(path).map_err(|e| not_written(e.to_string()))
}

fn check_written(path: &PathBuf) -> Result<(), SinkError> {
    match std::fs::metadata(path) {
        Ok(m) if m.len() > 0 => Ok(()),
        Ok(_) => Err(SinkError::NotWritten {
            path: path.clone(),
            reason: "file is empty".into(),
        }),
        Err(e) => Err(SinkError::NotWritten {
            path: path.clone(),
            reason: e.to_string(),
        }),
    }
}
