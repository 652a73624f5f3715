//! Reading a recording: its description and channels from the summary (a few reads at the
//! file's ends, whatever its size), its messages in one pass from the start.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use mcap::{McapError, Summary, MAGIC};

use crate::error::RecordError;
use crate::format::{
    decode_envelope, ChannelStats, Closing, Envelope, RunInfo, CHANNELS_METADATA, MESSAGE_ENCODING,
    PROFILE, RUN_METADATA,
};

/// One recorded output port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    pub topic: String,
    pub node: String,
    pub port: String,
    /// The message type name (the channel's schema).
    pub ty: String,
    pub stats: ChannelStats,
}

/// A recording's description, read without reading its messages.
#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    pub run: RunInfo,
    /// Whether every recorded stream ended before the file was closed.
    pub complete: bool,
    /// By topic (`node/port`).
    pub channels: BTreeMap<String, ChannelInfo>,
    pub file_bytes: u64,
}

/// One message as [`Recording::for_each_message`] hands it over.
#[derive(Debug, Clone, Copy)]
pub struct ReadMessage<'a> {
    pub topic: &'a str,
    pub seq: u64,
    pub sent_at_ns: u64,
    pub received_at_ns: u64,
    pub envelope: Envelope<'a>,
}

/// Records longer than this are refused before their bytes are read: nothing a recording
/// holds (a metadata record, a chunk of frames) comes near it.
const RECORD_LIMIT: usize = 1 << 31;

impl Recording {
    /// Reads the description of the recording at `path`; every way a file can fail to be
    /// one (not MCAP, truncated, another program's MCAP) is its own error naming the file.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut file = File::open(path).map_err(io)?;
        let file_bytes = file.metadata().map_err(io)?.len();
        let mut magic = [0u8; 8];
        if file.read_exact(&mut magic).is_err() || magic != MAGIC {
            return Err(RecordError::NotMcap {
                path: path.to_path_buf(),
            });
        }
        let summary = match read_summary(&mut file, file_bytes) {
            Ok(Some(s)) => s,
            Ok(None) => {
                return Err(RecordError::Foreign {
                    path: path.to_path_buf(),
                    why: "an MCAP file without a summary section".to_string(),
                })
            }
            Err(_) => {
                let (messages, last_channel) = scan_complete_messages(path)?;
                return Err(RecordError::Truncated {
                    path: path.to_path_buf(),
                    messages,
                    last_channel,
                });
            }
        };
        let corrupt = |detail: String| RecordError::Corrupt {
            path: path.to_path_buf(),
            channel: None,
            detail,
        };
        let profile = match read_record_at(&mut file, 8, file_bytes) {
            Ok((op, body)) => match mcap::parse_record(op, &body) {
                Ok(Record::Header(h)) => h.profile,
                _ => String::new(),
            },
            Err(_) => String::new(),
        };
        let mut metadata: HashMap<String, BTreeMap<String, String>> = HashMap::new();
        for index in &summary.metadata_indexes {
            if index.name != RUN_METADATA && index.name != CHANNELS_METADATA {
                continue;
            }
            let (op, body) = read_record_at(&mut file, index.offset, file_bytes)
                .map_err(|e| corrupt(format!("metadata \"{}\": {e}", index.name)))?;
            match mcap::parse_record(op, &body) {
                Ok(Record::Metadata(m)) => {
                    metadata.insert(m.name, m.metadata);
                }
                _ => {
                    return Err(corrupt(format!(
                        "the index of metadata \"{}\" points at no metadata record",
                        index.name
                    )))
                }
            }
        }
        let first_channel = summary
            .channels
            .values()
            .min_by_key(|c| c.id)
            .map(|c| format!(" (its first channel: \"{}\")", c.topic))
            .unwrap_or_default();
        let Some(run) = metadata.get(RUN_METADATA) else {
            let what = if profile.is_empty() {
                "an MCAP file".to_string()
            } else {
                format!("an MCAP file of profile \"{profile}\"")
            };
            return Err(RecordError::Foreign {
                path: path.to_path_buf(),
                why: format!("{what} without \"{RUN_METADATA}\" metadata{first_channel}"),
            });
        };
        if profile != PROFILE {
            return Err(RecordError::Foreign {
                path: path.to_path_buf(),
                why: format!("profile \"{profile}\", not \"{PROFILE}\"{first_channel}"),
            });
        }
        let run = RunInfo::from_metadata(run).map_err(corrupt)?;
        // Without the closing figures the recorder never closed the file itself.
        let closing = match metadata.get(CHANNELS_METADATA) {
            Some(m) => Closing::from_metadata(m).map_err(corrupt)?,
            None => Closing {
                complete: false,
                channels: BTreeMap::new(),
            },
        };
        let mut channels = BTreeMap::new();
        for c in summary.channels.values() {
            if c.message_encoding != MESSAGE_ENCODING {
                return Err(RecordError::Foreign {
                    path: path.to_path_buf(),
                    why: format!(
                        "channel \"{}\" has message encoding \"{}\", not \"{MESSAGE_ENCODING}\"",
                        c.topic, c.message_encoding
                    ),
                });
            }
            let (node, port) = c
                .topic
                .split_once('/')
                .ok_or_else(|| RecordError::Corrupt {
                    path: path.to_path_buf(),
                    channel: Some(c.topic.clone()),
                    detail: "its topic is not node/port".to_string(),
                })?;
            let ty = c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            let mut stats = closing.channels.get(&c.topic).copied().unwrap_or_default();
            if let Some(n) = summary
                .stats
                .as_ref()
                .and_then(|s| s.channel_message_counts.get(&c.id))
            {
                stats.messages = *n;
            }
            channels.insert(
                c.topic.clone(),
                ChannelInfo {
                    topic: c.topic.clone(),
                    node: node.to_string(),
                    port: port.to_string(),
                    ty,
                    stats,
                },
            );
        }
        Ok(Recording {
            path: path.to_path_buf(),
            run,
            complete: closing.complete,
            channels,
            file_bytes,
        })
    }

    /// Calls `f` for every message, in the order they were recorded (see
    /// [`for_each_message`]).
    pub fn for_each_message<E: From<RecordError>>(
        &self,
        f: impl FnMut(ReadMessage<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        for_each_message(&self.path, f)
    }
}

/// Calls `f` for every message of the recording at `path`, in the order they were
/// recorded; stops at `f`'s first error. Chunk CRCs are checked on the way. The file is
/// streamed: memory use does not grow with its size.
pub fn for_each_message<E: From<RecordError>>(
    path: &Path,
    mut f: impl FnMut(ReadMessage<'_>) -> Result<(), E>,
) -> Result<(), E> {
    let mut topics: HashMap<u16, String> = HashMap::new();
    let path = &path.to_path_buf();
    read_linear(path, |record| {
        match record {
            Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            Record::Message { header, data } => {
                let topic = message_topic(path, &topics, &header)?;
                let envelope = decode_envelope(&data).map_err(|detail| RecordError::Corrupt {
                    path: path.clone(),
                    channel: Some(topic.to_string()),
                    detail: format!("message #{}: {detail}", header.sequence),
                })?;
                f(ReadMessage {
                    topic,
                    seq: u64::from(header.sequence),
                    sent_at_ns: header.publish_time,
                    received_at_ns: header.log_time,
                    envelope,
                })?;
            }
            _ => {}
        }
        Ok(())
    })
}

fn message_topic<'t>(
    path: &Path,
    topics: &'t HashMap<u16, String>,
    header: &MessageHeader,
) -> Result<&'t str, RecordError> {
    topics
        .get(&header.channel_id)
        .map(String::as_str)
        .ok_or_else(|| RecordError::Corrupt {
            path: path.to_path_buf(),
            channel: None,
            detail: format!(
                "message #{} names channel id {}, which no channel record declared before it",
                header.sequence, header.channel_id
            ),
        })
}

/// The summary section, `None` when the file has none; an error when its end is not an
/// MCAP footer (a cut file).
fn read_summary(file: &mut File, file_bytes: u64) -> Result<Option<Summary>, McapError> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(file_bytes)
            .with_record_length_limit(RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// The opcode and body of the record at byte `offset`.
fn read_record_at(file: &mut File, offset: u64, file_bytes: u64) -> Result<(u8, Vec<u8>), String> {
    file.seek(SeekFrom::Start(offset))
        .map_err(|e| e.to_string())?;
    let mut head = [0u8; 9];
    file.read_exact(&mut head).map_err(|e| e.to_string())?;
    let mut len = [0u8; 8];
    len.copy_from_slice(&head[1..]);
    let len = u64::from_le_bytes(len);
    if len > file_bytes.saturating_sub(offset + 9) {
        return Err(format!(
            "record of {len} bytes at byte {offset} runs past the file's end"
        ));
    }
    let mut body = vec![0u8; usize::try_from(len).map_err(|e| e.to_string())?];
    file.read_exact(&mut body).map_err(|e| e.to_string())?;
    Ok((head[0], body))
}

/// Reads every record of the data section in order (chunks opened, CRCs checked).
fn read_linear<E: From<RecordError>>(
    path: &Path,
    mut on_record: impl FnMut(Record<'_>) -> Result<(), E>,
) -> Result<(), E> {
    let io = |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = File::open(path).map_err(io)?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| RecordError::Corrupt {
            path: path.to_path_buf(),
            channel: None,
            detail: e.to_string(),
        })?;
        match event {
            LinearReadEvent::ReadRequest(n) => {
                // Large reads: the hint is what the next record needs at least.
                let buf = reader.insert(n.max(1 << 20));
                let read = file.read(buf).map_err(io)?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => {
                let record =
                    mcap::parse_record(opcode, data).map_err(|e| RecordError::Corrupt {
                        path: path.to_path_buf(),
                        channel: None,
                        detail: e.to_string(),
                    })?;
                on_record(record)?;
            }
        }
    }
    Ok(())
}

/// How many messages a cut file holds complete, and the channel of the last one.
fn scan_complete_messages(path: &Path) -> Result<(u64, Option<String>), RecordError> {
    let mut topics: HashMap<u16, String> = HashMap::new();
    let mut count = 0u64;
    let mut last: Option<String> = None;
    let result = read_linear::<RecordError>(path, |record| {
        match record {
            Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            Record::Message { header, .. } => {
                count += 1;
                last = topics.get(&header.channel_id).cloned();
            }
            _ => {}
        }
        Ok(())
    });
    match result {
        // An I/O error is the file's; a format error is where the cut is.
        Err(e @ RecordError::Io { .. }) => Err(e),
        _ => Ok((count, last)),
    }
}

/// Writes the exchanges recorded on each `(topic, file)` to its file (for
/// `OutputWire::answers`), in one pass over the recording.
pub fn extract_answers(
    recording: &Recording,
    files: &[(String, PathBuf)],
) -> Result<(), RecordError> {
    if files.is_empty() {
        return Ok(());
    }
    // Each message's meta and blob.
    type Encoded = (Vec<u8>, Vec<u8>);
    let mut by_topic: HashMap<&str, Vec<Encoded>> = files
        .iter()
        .map(|(t, _)| (t.as_str(), Vec::new()))
        .collect();
    recording.for_each_message(|m: ReadMessage<'_>| -> Result<(), RecordError> {
        if let Some(v) = by_topic.get_mut(m.topic) {
            v.push((m.envelope.meta.to_vec(), m.envelope.blob.to_vec()));
        }
        Ok(())
    })?;
    for (topic, path) in files {
        let io = |source| RecordError::Io {
            path: path.clone(),
            source,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let messages = by_topic
            .get(topic.as_str())
            .map(Vec::as_slice)
            .unwrap_or_default();
        sm_runtime::answers::write_exchanges(
            path,
            messages.iter().map(|(m, b)| (m.as_slice(), b.as_slice())),
        )
        .map_err(|e| RecordError::Corrupt {
            path: recording.path.clone(),
            channel: Some(topic.clone()),
            detail: format!("writing its exchanges to {}: {e}", path.display()),
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::{sha256_hex, NodeInfo};
    use crate::write::{ChannelSpec, Compression, RecordedMessage, RecordingWriter};

    fn run() -> RunInfo {
        RunInfo {
            graph: "pipe".into(),
            graph_path: "tests/graphs/pipe.toml".into(),
            graph_sha256: sha256_hex(b"graph"),
            run_id: "r1".into(),
            nodes: BTreeMap::from([(
                "source".to_string(),
                NodeInfo {
                    kind: "test.source".into(),
                    params: serde_json::json!({"frames": 3}),
                    inputs: BTreeMap::new(),
                },
            )]),
        }
    }

    /// Three frames of 100 kB on `source/frames` (frame store keys 10, 11, 12) and one
    /// message without blob on `source/camera`.
    fn write_sample(path: &Path, compression: Compression) {
        let channels = [
            ChannelSpec {
                node: "source".into(),
                port: "frames".into(),
                ty: "Frame".into(),
            },
            ChannelSpec {
                node: "source".into(),
                port: "camera".into(),
                ty: "Camera".into(),
            },
        ];
        let mut w = RecordingWriter::create(path, &run(), &channels, compression).unwrap();
        let meta = br#"{"fx":500.0}"#;
        w.write(
            1,
            &RecordedMessage {
                seq: 1,
                key: 1,
                sent_at_ns: 5,
                received_at_ns: 6,
                meta,
                blob: &[],
            },
        )
        .unwrap();
        for i in 0..3u64 {
            let meta = format!("{{\"index\":{}}}", 10 + i);
            let blob = vec![i as u8; 100_000];
            w.write(
                0,
                &RecordedMessage {
                    seq: i + 1,
                    key: 10 + i,
                    sent_at_ns: 100 + i,
                    received_at_ns: 200 + i,
                    meta: meta.as_bytes(),
                    blob: &blob,
                },
            )
            .unwrap();
        }
        w.finish(true).unwrap();
    }

    #[test]
    fn a_recording_reads_back_as_written() {
        for compression in [Compression::None, Compression::Lz4] {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("run.mcap");
            write_sample(&path, compression);
            let r = Recording::open(&path).unwrap();
            assert_eq!(r.run, run());
            assert!(r.complete);
            assert_eq!(
                r.channels.keys().collect::<Vec<_>>(),
                ["source/camera", "source/frames"]
            );
            let frames = &r.channels["source/frames"];
            assert_eq!(frames.ty, "Frame");
            assert_eq!(
                (frames.node.as_str(), frames.port.as_str()),
                ("source", "frames")
            );
            assert_eq!(frames.stats.messages, 3);
            assert_eq!(frames.stats.max_message_bytes, 100_000 + 12);
            let mut seen = Vec::new();
            r.for_each_message::<RecordError>(|m| {
                seen.push((
                    m.topic.to_string(),
                    m.seq,
                    m.envelope.key,
                    m.sent_at_ns,
                    String::from_utf8_lossy(m.envelope.meta).into_owned(),
                    m.envelope.blob.len(),
                    m.envelope.blob.first().copied(),
                ));
                Ok(())
            })
            .unwrap();
            assert_eq!(seen.len(), 4);
            assert_eq!(
                seen[0],
                (
                    "source/camera".into(),
                    1,
                    1,
                    5,
                    r#"{"fx":500.0}"#.into(),
                    0,
                    None
                )
            );
            assert_eq!(
                seen[3],
                (
                    "source/frames".into(),
                    3,
                    12,
                    102,
                    r#"{"index":12}"#.into(),
                    100_000,
                    Some(2)
                )
            );
            if compression == Compression::Lz4 {
                assert!(r.file_bytes < 100_000, "lz4 left {} bytes", r.file_bytes);
            }
        }
    }

    #[test]
    fn a_cut_recording_says_how_much_of_it_is_there() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        write_sample(&path, Compression::None);
        let bytes = std::fs::read(&path).unwrap();
        // Cut inside the third frame: the camera and two frames are complete.
        let cut = dir.path().join("cut.mcap");
        let third = bytes
            .windows(12)
            .position(|w| w == br#"{"index":12}"#)
            .unwrap();
        std::fs::write(&cut, &bytes[..third + 500]).unwrap();
        let e = Recording::open(&cut).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "{}: truncated MCAP file: no summary at its end (the recording did not finish: was smrun killed?); 3 complete messages, the last on channel \"source/frames\"",
                cut.display()
            )
        );
    }

    #[test]
    fn other_files_are_named_for_what_they_are() {
        let dir = tempfile::tempdir().unwrap();
        let text = dir.path().join("notes.mcap");
        std::fs::write(&text, "not a recording").unwrap();
        assert_eq!(
            Recording::open(&text).unwrap_err().to_string(),
            format!(
                "{}: not an MCAP file (it does not start with the MCAP magic bytes)",
                text.display()
            )
        );
        // Another program's MCAP: a valid file without the run's metadata.
        let foreign = dir.path().join("ros.mcap");
        {
            let mut w = mcap::WriteOptions::new()
                .profile("ros2")
                .create(std::io::BufWriter::new(File::create(&foreign).unwrap()))
                .unwrap();
            let schema = w.add_schema("sensor_msgs/Imu", "ros2msg", b"x").unwrap();
            let ch = w
                .add_channel(schema, "/imu", "cdr", &BTreeMap::new())
                .unwrap();
            w.write_to_known_channel(
                &MessageHeader {
                    channel_id: ch,
                    sequence: 1,
                    log_time: 1,
                    publish_time: 1,
                },
                b"abc",
            )
            .unwrap();
            w.finish().unwrap();
        }
        assert_eq!(
            Recording::open(&foreign).unwrap_err().to_string(),
            format!(
                "{}: not a SpatialMind recording: an MCAP file of profile \"ros2\" without \"spatialmind.run\" metadata (its first channel: \"/imu\")",
                foreign.display()
            )
        );
        let missing = dir.path().join("missing.mcap");
        assert_eq!(
            Recording::open(&missing).unwrap_err().to_string(),
            format!(
                "{}: No such file or directory (os error 2)",
                missing.display()
            )
        );
    }
}
