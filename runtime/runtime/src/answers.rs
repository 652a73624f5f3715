//! Request/response traffic, recorded and answered again.
//!
//! A server whose output wire asks for a tap ([`sm_graph::OutputWire::tap`]) publishes
//! every exchange it answers, request and response together, on the stream service
//! [`tap_service`], where the recorder reads it like any stream. A replay hands a live
//! server the exchanges a recording holds ([`sm_graph::OutputWire::answers`]): each request
//! that was asked before, byte for byte, is answered from them without reaching the stage;
//! only new requests cost the stage work.

use std::collections::HashMap;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::TransportError;

/// The stream service that carries the exchanges of server service `service`.
pub fn tap_service(service: &str) -> String {
    format!("{service}/tap")
}

/// The meta of one tapped exchange. The exact bytes travel in the blob: request meta,
/// request blob, response meta and response blob, in that order, of `lengths` bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exchange {
    /// The request's meta, for reading (`smrun log --json`).
    pub request: serde_json::Value,
    /// The response's meta, for reading.
    pub response: serde_json::Value,
    pub lengths: [u64; 4],
}

/// One exchange's four parts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExchangeParts {
    pub request_meta: Vec<u8>,
    pub request_blob: Vec<u8>,
    pub response_meta: Vec<u8>,
    pub response_blob: Vec<u8>,
}

/// The tap message of one exchange, from its four parts in place (a server taps each
/// answer it sends: one copy of the parts, into the blob): meta JSON and blob.
pub fn encode_exchange(
    request_meta: &[u8],
    request_blob: &[u8],
    response_meta: &[u8],
    response_blob: &[u8],
) -> Result<(Vec<u8>, Vec<u8>), TransportError> {
    let value = |b: &[u8]| serde_json::from_slice(b).unwrap_or(serde_json::Value::Null);
    let parts = [request_meta, request_blob, response_meta, response_blob];
    let meta = Exchange {
        request: value(request_meta),
        response: value(response_meta),
        lengths: parts.map(|p| p.len() as u64),
    };
    let meta = serde_json::to_vec(&meta).map_err(TransportError::Encode)?;
    Ok((meta, parts.concat()))
}

impl ExchangeParts {
    /// The tap message of this exchange: meta JSON and blob.
    pub fn encode(&self) -> Result<(Vec<u8>, Vec<u8>), TransportError> {
        encode_exchange(
            &self.request_meta,
            &self.request_blob,
            &self.response_meta,
            &self.response_blob,
        )
    }

    /// The exchange a tap message carries.
    pub fn decode(meta: &[u8], blob: &[u8]) -> Result<Self, TransportError> {
        let e: Exchange =
            serde_json::from_slice(meta).map_err(|source| TransportError::Decode {
                ty: "Exchange",
                source,
            })?;
        let total: u64 = e.lengths.iter().sum();
        if total != blob.len() as u64 {
            return Err(TransportError::CorruptMessage(format!(
                "an exchange of {total} bytes in a blob of {}",
                blob.len()
            )));
        }
        let mut parts = Vec::with_capacity(4);
        let mut at = 0usize;
        for len in e.lengths {
            let end = at + len as usize;
            parts.push(blob[at..end].to_vec());
            at = end;
        }
        let mut parts = parts.into_iter();
        let mut next = || parts.next().unwrap_or_default();
        Ok(ExchangeParts {
            request_meta: next(),
            request_blob: next(),
            response_meta: next(),
            response_blob: next(),
        })
    }
}

/// A recorded response: meta and blob.
pub type Answer = (Vec<u8>, Vec<u8>);

/// The answers a server gives again, keyed by the exact request.
#[derive(Debug, Default)]
pub struct RecordedAnswers {
    by_request: HashMap<(Vec<u8>, Vec<u8>), Answer>,
}

impl RecordedAnswers {
    pub fn from_exchanges<I: IntoIterator<Item = ExchangeParts>>(exchanges: I) -> Self {
        let by_request = exchanges
            .into_iter()
            .map(|e| {
                (
                    (e.request_meta, e.request_blob),
                    (e.response_meta, e.response_blob),
                )
            })
            .collect();
        RecordedAnswers { by_request }
    }

    /// Reads a file written by [`write_exchanges`].
    pub fn load(path: &Path) -> Result<Self, TransportError> {
        let io = |source| TransportError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut r = BufReader::new(std::fs::File::open(path).map_err(io)?);
        let mut exchanges = Vec::new();
        loop {
            let mut lens = [0u8; 16];
            match r.read_exact(&mut lens) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
                Err(e) => return Err(io(e)),
            }
            let (m, b) = lens.split_at(8);
            let meta_len = u64::from_le_bytes(m.try_into().unwrap_or_default()) as usize;
            let blob_len = u64::from_le_bytes(b.try_into().unwrap_or_default()) as usize;
            let mut meta = vec![0u8; meta_len];
            let mut blob = vec![0u8; blob_len];
            r.read_exact(&mut meta).map_err(io)?;
            r.read_exact(&mut blob).map_err(io)?;
            exchanges.push(
                ExchangeParts::decode(&meta, &blob).map_err(|e| {
                    TransportError::CorruptMessage(format!("{}: {e}", path.display()))
                })?,
            );
        }
        Ok(Self::from_exchanges(exchanges))
    }

    pub fn get(&self, request_meta: &[u8], request_blob: &[u8]) -> Option<&Answer> {
        // The key is owned; a lookup by borrowed parts would need a custom map.
        self.by_request
            .get(&(request_meta.to_vec(), request_blob.to_vec()))
    }

    pub fn len(&self) -> usize {
        self.by_request.len()
    }

    pub fn is_empty(&self) -> bool {
        self.by_request.is_empty()
    }
}

/// Writes tap messages `(meta, blob)`, as recorded, to `path` for [`RecordedAnswers::load`].
pub fn write_exchanges<'a, I>(path: &Path, messages: I) -> Result<usize, TransportError>
where
    I: IntoIterator<Item = (&'a [u8], &'a [u8])>,
{
    let io = |source| TransportError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut w = BufWriter::new(std::fs::File::create(path).map_err(io)?);
    let mut n = 0;
    for (meta, blob) in messages {
        w.write_all(&(meta.len() as u64).to_le_bytes())
            .map_err(io)?;
        w.write_all(&(blob.len() as u64).to_le_bytes())
            .map_err(io)?;
        w.write_all(meta).map_err(io)?;
        w.write_all(blob).map_err(io)?;
        n += 1;
    }
    w.flush().map_err(io)?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exchange(a: u64) -> ExchangeParts {
        ExchangeParts {
            request_meta: format!("{{\"a\":{a}}}").into_bytes(),
            request_blob: vec![1, 2],
            response_meta: format!("{{\"n\":{}}}", a * 10).into_bytes(),
            response_blob: vec![a as u8; 5],
        }
    }

    #[test]
    fn an_exchange_survives_its_tap_message_and_the_answers_file() {
        let dir = std::env::temp_dir().join(format!("sm-answers-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.answers");
        let encoded: Vec<(Vec<u8>, Vec<u8>)> =
            (1..4).map(|a| exchange(a).encode().unwrap()).collect();
        let (meta, blob) = &encoded[0];
        assert_eq!(ExchangeParts::decode(meta, blob).unwrap(), exchange(1));
        let e: Exchange = serde_json::from_slice(meta).unwrap();
        assert_eq!(e.request, serde_json::json!({"a": 1}));
        assert_eq!(e.lengths, [7, 2, 8, 5]);
        let n = write_exchanges(
            &path,
            encoded.iter().map(|(m, b)| (m.as_slice(), b.as_slice())),
        )
        .unwrap();
        assert_eq!(n, 3);
        let answers = RecordedAnswers::load(&path).unwrap();
        assert_eq!(answers.len(), 3);
        let two = exchange(2);
        assert_eq!(
            answers.get(&two.request_meta, &two.request_blob),
            Some(&(two.response_meta, two.response_blob))
        );
        assert_eq!(answers.get(b"{\"a\":9}", &[1, 2]), None);
        assert_eq!(
            answers.get(b"{\"a\":2}", &[]),
            None,
            "the blob is part of the key"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_blob_shorter_than_its_lengths_is_corrupt() {
        let (meta, blob) = exchange(1).encode().unwrap();
        let err = ExchangeParts::decode(&meta, &blob[..blob.len() - 1]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "corrupt message: an exchange of 22 bytes in a blob of 21"
        );
    }
}
