//! What a SpatialMind recording holds, independent of reading or writing it.
//!
//! A recording is an MCAP file of profile [`PROFILE`]:
//!
//! - metadata [`RUN_METADATA`], written first: the graph (name, file, sha256 of the file) and
//!   every node's kind, parameters and input wiring ([`RunInfo`]), so that a replay can tell
//!   a recording of another graph from one of this graph;
//! - one channel per recorded output port, topic `node/port`, whose schema is named after the
//!   port's message type;
//! - one MCAP message per transport message, in the order the recorder received them:
//!   `sequence` is the port's sequence number, `publish_time` the producer's send time and
//!   `log_time` the recorder's receive time (both `CLOCK_MONOTONIC` nanoseconds); the data is
//!   an [envelope](encode_envelope) holding the message's key, its JSON meta and its binary
//!   part;
//! - metadata [`CHANNELS_METADATA`], written last: whether the run finished, and per channel
//!   the message count and sizes ([`ChannelStats`]), which size the replay's ports.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::RecordError;

/// The MCAP header profile of a SpatialMind recording.
pub const PROFILE: &str = "spatialmind";
/// Message encoding of every channel: the [envelope](encode_envelope).
pub const MESSAGE_ENCODING: &str = "spatialmind.envelope";
/// Schema encoding: the meta part is JSON, described by a JSON schema.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Name of the metadata record that describes the recorded graph.
pub const RUN_METADATA: &str = "spatialmind.run";
/// Name of the metadata record with the per-channel figures, written when the file is closed.
pub const CHANNELS_METADATA: &str = "spatialmind.channels";
/// Version of this layout, in [`RUN_METADATA`]'s `format`.
pub const FORMAT_VERSION: &str = "1";
/// Bytes before the meta in an envelope: `u64` key, `u32` meta length (little-endian).
pub const ENVELOPE_HEADER: usize = 12;

/// The channel topic of a node's output port.
pub fn topic(node: &str, port: &str) -> String {
    format!("{node}/{port}")
}

/// A message's parts as an envelope carries them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Envelope<'a> {
    /// The application key: a frame store's frame index, else the sequence number.
    pub key: u64,
    /// The JSON meta, byte for byte as the producer encoded it.
    pub meta: &'a [u8],
    /// The binary part (empty for most ports).
    pub blob: &'a [u8],
}

/// Writes `[u64 key][u32 meta length][meta][blob]` into `buf` (cleared first), so one MCAP
/// message carries a whole transport message: no second channel to keep in step.
pub fn encode_envelope(buf: &mut Vec<u8>, envelope: &Envelope<'_>) -> Result<(), RecordError> {
    let meta_len = u32::try_from(envelope.meta.len()).map_err(|_| RecordError::TooLarge {
        what: "meta",
        bytes: envelope.meta.len() as u64,
    })?;
    buf.clear();
    buf.reserve(ENVELOPE_HEADER + envelope.meta.len() + envelope.blob.len());
    buf.extend_from_slice(&envelope.key.to_le_bytes());
    buf.extend_from_slice(&meta_len.to_le_bytes());
    buf.extend_from_slice(envelope.meta);
    buf.extend_from_slice(envelope.blob);
    Ok(())
}

/// Reads an envelope, or says why `data` is not one (it never indexes out of bounds).
pub fn decode_envelope(data: &[u8]) -> Result<Envelope<'_>, String> {
    if data.len() < ENVELOPE_HEADER {
        return Err(format!(
            "message of {} bytes is shorter than the {ENVELOPE_HEADER}-byte envelope header",
            data.len()
        ));
    }
    let (head, rest) = data.split_at(ENVELOPE_HEADER);
    let mut key = [0u8; 8];
    key.copy_from_slice(&head[..8]);
    let mut len = [0u8; 4];
    len.copy_from_slice(&head[8..]);
    let meta_len = u32::from_le_bytes(len) as usize;
    if meta_len > rest.len() {
        return Err(format!(
            "envelope says its meta has {meta_len} bytes, but only {} follow",
            rest.len()
        ));
    }
    let (meta, blob) = rest.split_at(meta_len);
    Ok(Envelope {
        key: u64::from_le_bytes(key),
        meta,
        blob,
    })
}

/// One node of the recorded graph, as far as a replay needs to compare it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeInfo {
    pub kind: String,
    /// The validated parameters (defaults filled in).
    pub params: serde_json::Value,
    /// Input port -> `node/port` it reads.
    pub inputs: BTreeMap<String, String>,
}

/// The recorded run: which graph, which nodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The graph's name (`[graph] name`).
    pub graph: String,
    /// The graph file as it was given to smrun.
    pub graph_path: String,
    /// sha256 of the graph file's bytes (hex).
    pub graph_sha256: String,
    pub run_id: String,
    pub nodes: BTreeMap<String, NodeInfo>,
}

impl RunInfo {
    /// As MCAP metadata (a string map).
    pub fn to_metadata(&self) -> Result<BTreeMap<String, String>, RecordError> {
        let nodes = serde_json::to_string(&self.nodes).map_err(RecordError::Encode)?;
        Ok(BTreeMap::from([
            ("format".to_string(), FORMAT_VERSION.to_string()),
            ("graph".to_string(), self.graph.clone()),
            ("graph_path".to_string(), self.graph_path.clone()),
            ("graph_sha256".to_string(), self.graph_sha256.clone()),
            ("run_id".to_string(), self.run_id.clone()),
            ("nodes".to_string(), nodes),
        ]))
    }

    /// From MCAP metadata; the error says which entry is missing or unreadable.
    pub fn from_metadata(map: &BTreeMap<String, String>) -> Result<Self, String> {
        let get = |k: &str| {
            map.get(k)
                .cloned()
                .ok_or_else(|| format!("metadata \"{RUN_METADATA}\" has no \"{k}\""))
        };
        let format = get("format")?;
        if format != FORMAT_VERSION {
            return Err(format!(
                "recording format {format}, this smrun reads format {FORMAT_VERSION}"
            ));
        }
        let nodes = serde_json::from_str(&get("nodes")?)
            .map_err(|e| format!("metadata \"{RUN_METADATA}\": nodes: {e}"))?;
        Ok(RunInfo {
            graph: get("graph")?,
            graph_path: get("graph_path")?,
            graph_sha256: get("graph_sha256")?,
            run_id: get("run_id")?,
            nodes,
        })
    }
}

/// Figures of one channel, kept while recording.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChannelStats {
    pub messages: u64,
    /// Meta plus blob bytes of every message.
    pub bytes: u64,
    /// The largest message's meta plus blob bytes: what a replay sizes the port for.
    pub max_message_bytes: u64,
}

impl ChannelStats {
    pub fn add(&mut self, message_bytes: u64) {
        self.messages += 1;
        self.bytes += message_bytes;
        self.max_message_bytes = self.max_message_bytes.max(message_bytes);
    }
}

/// How the recording ended, with its channels' figures.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Closing {
    /// `true` when every recorded stream ended; `false` when the run was stopped first.
    pub complete: bool,
    pub channels: BTreeMap<String, ChannelStats>,
}

impl Closing {
    pub fn to_metadata(&self) -> Result<BTreeMap<String, String>, RecordError> {
        let channels = serde_json::to_string(&self.channels).map_err(RecordError::Encode)?;
        Ok(BTreeMap::from([
            ("complete".to_string(), self.complete.to_string()),
            ("channels".to_string(), channels),
        ]))
    }

    pub fn from_metadata(map: &BTreeMap<String, String>) -> Result<Self, String> {
        let complete = map.get("complete").map(String::as_str) == Some("true");
        let channels = map
            .get("channels")
            .ok_or_else(|| format!("metadata \"{CHANNELS_METADATA}\" has no \"channels\""))?;
        let channels = serde_json::from_str(channels)
            .map_err(|e| format!("metadata \"{CHANNELS_METADATA}\": channels: {e}"))?;
        Ok(Closing { complete, channels })
    }
}

/// A minimal JSON schema naming the message type (the meta's real fields are the serde
/// struct's; generating full schemas would need a schema derive on every message type).
pub fn schema_for(ty: &str) -> Vec<u8> {
    serde_json::json!({ "title": ty, "type": ["object", "array", "string", "number", "boolean", "null"] })
        .to_string()
        .into_bytes()
}

/// sha256 of a graph file's bytes, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_envelope_round_trips_and_a_short_one_is_refused() {
        let mut buf = Vec::new();
        let e = Envelope {
            key: 7,
            meta: br#"{"index":7}"#,
            blob: &[1, 2, 3],
        };
        encode_envelope(&mut buf, &e).unwrap();
        assert_eq!(buf.len(), ENVELOPE_HEADER + 11 + 3);
        assert_eq!(decode_envelope(&buf), Ok(e));
        assert_eq!(
            decode_envelope(&buf[..5]),
            Err("message of 5 bytes is shorter than the 12-byte envelope header".to_string())
        );
        assert_eq!(
            decode_envelope(&buf[..15]),
            Err("envelope says its meta has 11 bytes, but only 3 follow".to_string())
        );
        let empty = Envelope {
            key: 1,
            meta: b"",
            blob: b"",
        };
        encode_envelope(&mut buf, &empty).unwrap();
        assert_eq!(decode_envelope(&buf), Ok(empty));
    }

    #[test]
    fn run_info_round_trips_through_metadata() {
        let run = RunInfo {
            graph: "pipe".into(),
            graph_path: "tests/graphs/pipe.toml".into(),
            graph_sha256: sha256_hex(b"x"),
            run_id: "1234abcd".into(),
            nodes: BTreeMap::from([(
                "relay".to_string(),
                NodeInfo {
                    kind: "test.passthrough".into(),
                    params: serde_json::json!({}),
                    inputs: BTreeMap::from([("in".to_string(), "source/frames".to_string())]),
                },
            )]),
        };
        let map = run.to_metadata().unwrap();
        assert_eq!(RunInfo::from_metadata(&map), Ok(run));
        let mut old = map.clone();
        old.insert("format".into(), "0".into());
        assert_eq!(
            RunInfo::from_metadata(&old),
            Err("recording format 0, this smrun reads format 1".to_string())
        );
        let mut broken = map;
        broken.remove("nodes");
        assert_eq!(
            RunInfo::from_metadata(&broken),
            Err("metadata \"spatialmind.run\" has no \"nodes\"".to_string())
        );
    }

    #[test]
    fn channel_stats_keep_the_largest_message() {
        let mut s = ChannelStats::default();
        for n in [10, 300, 20] {
            s.add(n);
        }
        assert_eq!(
            s,
            ChannelStats {
                messages: 3,
                bytes: 330,
                max_message_bytes: 300
            }
        );
        let c = Closing {
            complete: false,
            channels: BTreeMap::from([("a/b".to_string(), s)]),
        };
        assert_eq!(Closing::from_metadata(&c.to_metadata().unwrap()), Ok(c));
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
