//! Writing a recording: channels first, then messages as they come, the figures last.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};

use crate::error::RecordError;
use crate::format::{
    encode_envelope, schema_for, topic, ChannelStats, Closing, Envelope, RunInfo,
    CHANNELS_METADATA, MESSAGE_ENCODING, PROFILE, RUN_METADATA, SCHEMA_ENCODING,
};

/// One recorded output port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    pub node: String,
    pub port: String,
    /// The port's message type name (from the stage descriptor).
    pub ty: String,
}

impl ChannelSpec {
    pub fn topic(&self) -> String {
        topic(&self.node, &self.port)
    }
}

/// Chunk compression. Frames are most of a recording's bytes: lz4 about halves rendered
/// ones for CPU that the run's stages share, `none` costs no CPU at all.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Compression {
    #[default]
    None,
    Lz4,
}

impl Compression {
    /// `"none"` or `"lz4"`.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "none" => Some(Compression::None),
            "lz4" => Some(Compression::Lz4),
            _ => None,
        }
    }

    /// The name [`Compression::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Lz4 => "lz4",
        }
    }

    fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        }
    }
}

/// One message as it crossed an edge.
#[derive(Debug, Clone, Copy)]
pub struct RecordedMessage<'a> {
    /// The port's sequence number (1-based).
    pub seq: u64,
    pub key: u64,
    /// Producer's `CLOCK_MONOTONIC` send time.
    pub sent_at_ns: u64,
    /// Recorder's `CLOCK_MONOTONIC` receive time.
    pub received_at_ns: u64,
    pub meta: &'a [u8],
    pub blob: &'a [u8],
}

/// An open recording.
pub struct RecordingWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channel_ids: Vec<u16>,
    topics: Vec<String>,
    stats: Vec<ChannelStats>,
    buf: Vec<u8>,
}

impl std::fmt::Debug for RecordingWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("path", &self.path)
            .field("topics", &self.topics)
            .finish()
    }
}

impl RecordingWriter {
    /// Creates `path` with the run's description and one channel per entry of `channels`
    /// (message `i` of [`RecordingWriter::write`] goes to `channels[i]`).
    pub fn create(
        path: &Path,
        run: &RunInfo,
        channels: &[ChannelSpec],
        compression: Compression,
    ) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let write_err = |source| RecordError::Write {
            path: path.to_path_buf(),
            source,
        };
        let opts = mcap::WriteOptions::new()
            .profile(PROFILE)
            .compression(compression.to_mcap());
        let mut writer = opts
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(write_err)?;
        writer
            .write_metadata(&Metadata {
                name: RUN_METADATA.to_string(),
                metadata: run.to_metadata()?,
            })
            .map_err(write_err)?;
        let mut schema_ids: BTreeMap<&str, u16> = BTreeMap::new();
        let mut channel_ids = Vec::with_capacity(channels.len());
        for c in channels {
            let schema = match schema_ids.get(c.ty.as_str()) {
                Some(id) => *id,
                None => {
                    let id = writer
                        .add_schema(&c.ty, SCHEMA_ENCODING, &schema_for(&c.ty))
                        .map_err(write_err)?;
                    schema_ids.insert(&c.ty, id);
                    id
                }
            };
            let metadata = BTreeMap::from([
                ("node".to_string(), c.node.clone()),
                ("port".to_string(), c.port.clone()),
                ("type".to_string(), c.ty.clone()),
            ]);
            let id = writer
                .add_channel(schema, &c.topic(), MESSAGE_ENCODING, &metadata)
                .map_err(write_err)?;
            channel_ids.push(id);
        }
        Ok(RecordingWriter {
            path: path.to_path_buf(),
            writer,
            channel_ids,
            topics: channels.iter().map(ChannelSpec::topic).collect(),
            stats: vec![ChannelStats::default(); channels.len()],
            buf: Vec::new(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends a message of channel `channel` (an index into the `channels` given to
    /// [`RecordingWriter::create`]).
    pub fn write(&mut self, channel: usize, m: &RecordedMessage<'_>) -> Result<(), RecordError> {
        let corrupt = |detail: String| RecordError::Corrupt {
            path: self.path.clone(),
            channel: self.topics.get(channel).cloned(),
            detail,
        };
        let Some(&channel_id) = self.channel_ids.get(channel) else {
            return Err(corrupt(format!("no channel number {channel}")));
        };
        let sequence = u32::try_from(m.seq)
            .map_err(|_| corrupt(format!("sequence number {} exceeds 32 bits", m.seq)))?;
        encode_envelope(
            &mut self.buf,
            &Envelope {
                key: m.key,
                meta: m.meta,
                blob: m.blob,
            },
        )?;
        self.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence,
                    log_time: m.received_at_ns,
                    publish_time: m.sent_at_ns,
                },
                &self.buf,
            )
            .map_err(|source| RecordError::Write {
                path: self.path.clone(),
                source,
            })?;
        self.stats[channel].add((m.meta.len() + m.blob.len()) as u64);
        Ok(())
    }

    /// Figures so far, by topic.
    pub fn stats(&self) -> BTreeMap<String, ChannelStats> {
        self.topics
            .iter()
            .cloned()
            .zip(self.stats.iter().copied())
            .collect()
    }

    /// Writes the figures and the summary and closes the file. `complete`: every recorded
    /// stream ended (a replay refuses a recording of a run stopped before that).
    pub fn finish(mut self, complete: bool) -> Result<BTreeMap<String, ChannelStats>, RecordError> {
        let write_err = |source| RecordError::Write {
            path: self.path.clone(),
            source,
        };
        let closing = Closing {
            complete,
            channels: self.stats(),
        };
        self.writer
            .write_metadata(&Metadata {
                name: CHANNELS_METADATA.to_string(),
                metadata: closing.to_metadata()?,
            })
            .map_err(write_err)?;
        self.writer.finish().map_err(write_err)?;
        let path = self.path.clone();
        self.writer
            .into_inner()
            .flush()
            .map_err(|source| RecordError::Io { path, source })?;
        Ok(closing.channels)
    }
}
