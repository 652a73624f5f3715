//! The two hidden stages smrun adds to a run: the recorder and the replayer. Both are
//! ordinary stage processes to the supervisor, so they are started, stopped and reported
//! like every node.

use std::collections::HashMap;

use anyhow::Context;
use sm_graph::NodeConfig;
use sm_runtime::wire::{monotonic_ns, BLOB_ALIGN};
use sm_runtime::{
    recv_any, InputPort, OutputOptions, OutputPort, PortOptions, Stage, StageContext,
    TransportError,
};

use crate::plan::{RecorderParams, ReplayerParams};
use crate::read::for_each_message;
use crate::write::{ChannelSpec, Compression, RecordedMessage, RecordingWriter};

/// `record.mcap`: subscribes to every recorded output and appends each message to the MCAP
/// file as it arrives.
pub struct Recorder {
    params: RecorderParams,
    compression: Compression,
}

impl Stage for Recorder {
    type Params = RecorderParams;

    fn new(params: RecorderParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        let compression = Compression::parse(&params.compression).with_context(|| {
            format!(
                "parameter compression must be \"none\" or \"lz4\", got \"{}\"",
                params.compression
            )
        })?;
        Ok(Recorder {
            params,
            compression,
        })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let wires: Vec<(String, ChannelSpec)> = ctx
            .config()
            .inputs
            .iter()
            .map(|(topic, w)| {
                (
                    topic.clone(),
                    ChannelSpec {
                        node: w.from_node.clone(),
                        port: w.from_port.clone(),
                        ty: w.ty.clone(),
                    },
                )
            })
            .collect();
        let specs: Vec<ChannelSpec> = wires.iter().map(|(_, s)| s.clone()).collect();
        let mut writer = RecordingWriter::create(
            &self.params.path,
            &self.params.run,
            &specs,
            self.compression,
        )?;
        let mut ports: Vec<InputPort> = wires
            .iter()
            .map(|(topic, _)| ctx.input(topic))
            .collect::<Result<_, _>>()?;
        let outcome = record_all(&mut ports, &mut writer);
        drop(ports);
        match outcome {
            Ok(complete) => {
                let path = writer.path().to_path_buf();
                let stats = writer.finish(complete)?;
                let messages: u64 = stats.values().map(|s| s.messages).sum();
                let bytes: u64 = stats.values().map(|s| s.bytes).sum();
                tracing::info!(
                    "recorded {messages} messages ({:.1} MiB) on {} channels to {}{}",
                    bytes as f64 / (1u64 << 20) as f64,
                    stats.len(),
                    path.display(),
                    if complete {
                        ""
                    } else {
                        " (stopped before the streams ended)"
                    }
                );
                if complete {
                    Ok(())
                } else {
                    Err(TransportError::Stopped.into())
                }
            }
            Err(e) => {
                // Close what was written so that `smrun log` can still show it.
                let _ = writer.finish(false);
                Err(e)
            }
        }
    }
}

/// Receives from every port until all ended (`Ok(true)`) or a stop request (`Ok(false)`).
fn record_all(ports: &mut [InputPort], writer: &mut RecordingWriter) -> anyhow::Result<bool> {
    let mut inputs: Vec<&mut InputPort> = ports.iter_mut().collect();
    let mut cursor = 0;
    loop {
        match recv_any(&mut inputs, &mut cursor) {
            Ok(Some((i, m))) => {
                let received_at_ns = monotonic_ns();
                writer.write(
                    i,
                    &RecordedMessage {
                        seq: m.seq(),
                        key: m.key(),
                        sent_at_ns: m.sent_at_ns(),
                        received_at_ns,
                        meta: m.meta_bytes(),
                        blob: m.blob(),
                    },
                )?;
            }
            Ok(None) => return Ok(true),
            Err(TransportError::Stopped) => return Ok(false),
            Err(e) => return Err(e.into()),
        }
    }
}

/// `record.replay`: publishes recorded messages on the services of the nodes it stands in
/// for, in recorded order.
pub struct Replayer {
    params: ReplayerParams,
}

impl Stage for Replayer {
    type Params = ReplayerParams;

    fn new(params: ReplayerParams, _config: &NodeConfig) -> anyhow::Result<Self> {
        Ok(Replayer { params })
    }

    /// Each port holds every message it will carry: the replayer then never waits for a
    /// consumer, so no interleaving of the recorded ports can block it, and a consumer may
    /// hold all of them (a frame store's readers do).
    fn port_options(&self) -> PortOptions {
        self.params
            .outputs
            .iter()
            .fold(PortOptions::default(), |options, (topic, stats)| {
                let slots = usize::try_from(stats.messages)
                    .unwrap_or(usize::MAX)
                    .saturating_add(2);
                options.output(
                    topic,
                    OutputOptions {
                        initial_max_len: usize::try_from(stats.max_message_bytes)
                            .unwrap_or(usize::MAX)
                            .saturating_add(BLOB_ALIGN),
                        buffer: slots,
                        max_borrowed: slots,
                        growable: false,
                    },
                )
            })
    }

    fn run(&mut self, ctx: &mut StageContext) -> anyhow::Result<()> {
        let file = self.params.recording.display().to_string();
        let mut ports: HashMap<String, (OutputPort, u64)> = HashMap::new();
        for topic in self.params.outputs.keys() {
            ports.insert(topic.clone(), (ctx.output(topic)?, 0));
        }
        let total: u64 = self.params.outputs.values().map(|s| s.messages).sum();
        let mut done = 0u64;
        for_each_message::<anyhow::Error>(&self.params.recording, |m| {
            let Some((port, sent)) = ports.get_mut(m.topic) else {
                return Ok(());
            };
            if ctx.should_stop() {
                return Err(TransportError::Stopped.into());
            }
            anyhow::ensure!(
                m.seq == *sent + 1,
                "{file}: channel \"{}\": message #{} follows #{sent}",
                m.topic,
                m.seq
            );
            port.send_encoded(m.envelope.key, m.envelope.meta, m.envelope.blob)
                .with_context(|| format!("publishing channel \"{}\" #{}", m.topic, m.seq))?;
            *sent += 1;
            done += 1;
            if done.is_multiple_of(50) || done == total {
                progress(done, total);
            }
            Ok(())
        })?;
        for (topic, stats) in &self.params.outputs {
            let sent = ports.get(topic).map_or(0, |(_, n)| *n);
            anyhow::ensure!(
                sent == stats.messages,
                "{file}: channel \"{topic}\": {sent} of its {} recorded messages found",
                stats.messages
            );
        }
        tracing::info!(
            "replayed {done} messages on {} channels from {file}",
            ports.len()
        );
        Ok(())
    }
}

/// A progress line the supervisor draws as a bar.
fn progress(done: u64, total: u64) {
    let line = serde_json::json!({ "stage": "replay", "done": done, "total": total });
    eprintln!("SM_PROGRESS {line}");
}
