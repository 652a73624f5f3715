//! Byte layout of one message inside one Zenoh payload.
//!
//! A message is `[header][meta][blob]`. The header is fixed-size and little-endian so that a
//! reader on any machine finds the parts without a schema step, and so that a payload from
//! another program (or a torn one) is recognised before anything is allocated for it:
//!
//! | offset | bytes | field                                   |
//! |-------:|------:|-----------------------------------------|
//! |      0 |     4 | magic `SMZN`                            |
//! |      4 |     2 | version ([`WIRE_VERSION`])              |
//! |      6 |     2 | reserved, zero                          |
//! |      8 |     8 | seq                                     |
//! |     16 |     8 | key                                     |
//! |     24 |     4 | flags ([`FLAG_END_OF_STREAM`], ...)     |
//! |     28 |     4 | meta_len                                |
//! |     32 |     8 | blob_len                                |
//!
//! Unlike the shared-memory layout of `sm-runtime`, the blob is not padded to an alignment:
//! a network payload is copied on receipt anyway, into a buffer of its own.

use std::borrow::Cow;

/// Header flag: this message ends the stream (it carries no data).
///
/// The same bit as `sm_runtime::wire::FLAG_END_OF_STREAM`, repeated here because depending on
/// `sm-runtime` would pull iceoryx2 into every user of this crate; a test checks that the two
/// agree.
pub const FLAG_END_OF_STREAM: u32 = 1;

/// First four bytes of every payload.
pub const MAGIC: [u8; 4] = *b"SMZN";

/// The layout version this build writes and reads.
pub const WIRE_VERSION: u16 = 1;

/// Bytes of the fixed header.
pub const HEADER_LEN: usize = 40;

/// One message of a stream: the sender's view borrows its parts, a received message owns them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WireMessage<'a> {
    /// Per-stream sequence number, starting at 1 and increasing by one.
    pub seq: u64,
    /// Application key (a frame index, or `seq` when there is none).
    pub key: u64,
    /// [`FLAG_END_OF_STREAM`], ...
    pub flags: u32,
    /// Small structured part (JSON in the runtime's streams; any bytes here).
    pub meta: Cow<'a, [u8]>,
    /// Large binary part.
    pub blob: Cow<'a, [u8]>,
}

impl<'a> WireMessage<'a> {
    /// A data message borrowing its parts.
    pub fn new(seq: u64, key: u64, meta: &'a [u8], blob: &'a [u8]) -> Self {
        WireMessage {
            seq,
            key,
            flags: 0,
            meta: Cow::Borrowed(meta),
            blob: Cow::Borrowed(blob),
        }
    }

    /// The message that ends a stream after `seq - 1` data messages.
    pub fn end_of_stream(seq: u64) -> WireMessage<'static> {
        WireMessage {
            seq,
            key: seq,
            flags: FLAG_END_OF_STREAM,
            meta: Cow::Borrowed(&[]),
            blob: Cow::Borrowed(&[]),
        }
    }

    pub fn is_end_of_stream(&self) -> bool {
        self.flags & FLAG_END_OF_STREAM != 0
    }

    /// Bytes of the encoded payload.
    pub fn encoded_len(&self) -> usize {
        HEADER_LEN + self.meta.len() + self.blob.len()
    }

    /// A copy that owns its parts (outlives the buffer it was decoded from).
    pub fn into_owned(self) -> WireMessage<'static> {
        WireMessage {
            seq: self.seq,
            key: self.key,
            flags: self.flags,
            meta: Cow::Owned(self.meta.into_owned()),
            blob: Cow::Owned(self.blob.into_owned()),
        }
    }
}

/// Why a payload is not a message of this layout.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("payload of {len} bytes is shorter than the {HEADER_LEN}-byte header")]
    Truncated { len: usize },
    #[error("bad magic {found:02x?}, expected {MAGIC:02x?} (\"SMZN\")")]
    BadMagic { found: [u8; 4] },
    #[error("wire version {found}, this build reads version {WIRE_VERSION}")]
    Version { found: u16 },
    #[error("reserved header bytes are {found:#06x}, expected 0")]
    Reserved { found: u16 },
    #[error("header declares {meta_len} meta + {blob_len} blob bytes, the payload has {actual} after the header")]
    Length {
        meta_len: u32,
        blob_len: u64,
        actual: usize,
    },
    #[error("meta of {len} bytes exceeds the header's 32-bit length field")]
    MetaTooLong { len: usize },
}

/// The decoded fixed header: where the parts lie after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    pub seq: u64,
    pub key: u64,
    pub flags: u32,
    pub meta_len: usize,
    pub blob_len: usize,
}

impl Header {
    /// Reads and checks the header at the start of a payload of `total_len` bytes (`bytes`
    /// may be just the header's bytes: the check that the declared lengths fill the payload
    /// exactly uses `total_len`, so a reader allocates nothing for a lying header).
    pub fn decode(bytes: &[u8], total_len: usize) -> Result<Self, WireError> {
        let Some(h) = bytes.get(..HEADER_LEN) else {
            return Err(WireError::Truncated {
                len: total_len.min(bytes.len()),
            });
        };
        let found = [h[0], h[1], h[2], h[3]];
        if found != MAGIC {
            return Err(WireError::BadMagic { found });
        }
        let version = u16::from_le_bytes([h[4], h[5]]);
        if version != WIRE_VERSION {
            return Err(WireError::Version { found: version });
        }
        let reserved = u16::from_le_bytes([h[6], h[7]]);
        if reserved != 0 {
            return Err(WireError::Reserved { found: reserved });
        }
        let seq = le_u64(&h[8..16]);
        let key = le_u64(&h[16..24]);
        let flags = le_u32(&h[24..28]);
        let meta_len = le_u32(&h[28..32]);
        let blob_len = le_u64(&h[32..40]);
        let actual = total_len.saturating_sub(HEADER_LEN);
        let length_error = WireError::Length {
            meta_len,
            blob_len,
            actual,
        };
        let meta = usize::try_from(meta_len).map_err(|_| length_error.clone())?;
        let blob = usize::try_from(blob_len).map_err(|_| length_error.clone())?;
        if meta.checked_add(blob) != Some(actual) {
            return Err(length_error);
        }
        Ok(Header {
            seq,
            key,
            flags,
            meta_len: meta,
            blob_len: blob,
        })
    }

    /// The fixed header bytes of `msg`.
    pub fn encode(msg: &WireMessage<'_>) -> Result<[u8; HEADER_LEN], WireError> {
        let meta_len = u32::try_from(msg.meta.len()).map_err(|_| WireError::MetaTooLong {
            len: msg.meta.len(),
        })?;
        let mut h = [0u8; HEADER_LEN];
        h[0..4].copy_from_slice(&MAGIC);
        h[4..6].copy_from_slice(&WIRE_VERSION.to_le_bytes());
        // h[6..8]: reserved, zero.
        h[8..16].copy_from_slice(&msg.seq.to_le_bytes());
        h[16..24].copy_from_slice(&msg.key.to_le_bytes());
        h[24..28].copy_from_slice(&msg.flags.to_le_bytes());
        h[28..32].copy_from_slice(&meta_len.to_le_bytes());
        h[32..40].copy_from_slice(&(msg.blob.len() as u64).to_le_bytes());
        Ok(h)
    }
}

/// Encodes `msg` as one payload (one copy of meta and blob: Zenoh takes the buffer over).
pub fn encode(msg: &WireMessage<'_>) -> Result<Vec<u8>, WireError> {
    let header = Header::encode(msg)?;
    let mut out = Vec::with_capacity(msg.encoded_len());
    out.extend_from_slice(&header);
    out.extend_from_slice(&msg.meta);
    out.extend_from_slice(&msg.blob);
    Ok(out)
}

/// Decodes a contiguous payload, borrowing meta and blob from it.
pub fn decode(payload: &[u8]) -> Result<WireMessage<'_>, WireError> {
    let h = Header::decode(payload, payload.len())?;
    let meta_end = HEADER_LEN + h.meta_len;
    Ok(WireMessage {
        seq: h.seq,
        key: h.key,
        flags: h.flags,
        meta: Cow::Borrowed(&payload[HEADER_LEN..meta_end]),
        blob: Cow::Borrowed(&payload[meta_end..]),
    })
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(b);
    u64::from_le_bytes(a)
}

fn le_u32(b: &[u8]) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(b);
    u32::from_le_bytes(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<u8> {
        encode(&WireMessage {
            seq: 7,
            key: 42,
            flags: 0,
            meta: Cow::Borrowed(b"{\"a\":1}"),
            blob: Cow::Borrowed(&[1, 2, 3, 4, 5]),
        })
        .unwrap()
    }

    #[test]
    fn roundtrip_keeps_every_field() {
        let meta = b"{\"frame\":3}".to_vec();
        let blob: Vec<u8> = (0..10_000u32).map(|i| (i * 7) as u8).collect();
        let mut msg = WireMessage::new(3, 99, &meta, &blob);
        msg.flags = 6;
        let bytes = encode(&msg).unwrap();
        assert_eq!(bytes.len(), HEADER_LEN + meta.len() + blob.len());
        assert_eq!(&bytes[..4], b"SMZN");
        let back = decode(&bytes).unwrap();
        assert_eq!(back, msg);
        assert_eq!(back.into_owned(), msg);
    }

    #[test]
    fn end_of_stream_roundtrips() {
        let bytes = encode(&WireMessage::end_of_stream(11)).unwrap();
        assert_eq!(bytes.len(), HEADER_LEN);
        let back = decode(&bytes).unwrap();
        assert!(back.is_end_of_stream());
        assert_eq!((back.seq, back.meta.len(), back.blob.len()), (11, 0, 0));
    }

    #[test]
    fn header_layout_is_little_endian_at_fixed_offsets() {
        let bytes = sample();
        assert_eq!(&bytes[4..8], &[1, 0, 0, 0]);
        assert_eq!(&bytes[8..16], &7u64.to_le_bytes());
        assert_eq!(&bytes[16..24], &42u64.to_le_bytes());
        assert_eq!(&bytes[28..32], &7u32.to_le_bytes());
        assert_eq!(&bytes[32..40], &5u64.to_le_bytes());
    }

    #[test]
    fn truncated_payloads_are_rejected() {
        let bytes = sample();
        let err = decode(&bytes[..10]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "payload of 10 bytes is shorter than the 40-byte header"
        );
        let err = decode(&bytes[..bytes.len() - 1]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "header declares 7 meta + 5 blob bytes, the payload has 11 after the header"
        );
        assert_eq!(decode(&[]).unwrap_err(), WireError::Truncated { len: 0 });
    }

    #[test]
    fn trailing_bytes_are_rejected() {
        let mut bytes = sample();
        bytes.push(0);
        assert_eq!(
            decode(&bytes).unwrap_err().to_string(),
            "header declares 7 meta + 5 blob bytes, the payload has 13 after the header"
        );
    }

    #[test]
    fn garbled_headers_are_rejected() {
        let mut bytes = sample();
        bytes[0] = b'X';
        assert_eq!(
            decode(&bytes).unwrap_err().to_string(),
            "bad magic [58, 4d, 5a, 4e], expected [53, 4d, 5a, 4e] (\"SMZN\")"
        );
        let mut bytes = sample();
        bytes[4] = 9;
        assert_eq!(
            decode(&bytes).unwrap_err().to_string(),
            "wire version 9, this build reads version 1"
        );
        let mut bytes = sample();
        bytes[7] = 0x80;
        assert_eq!(
            decode(&bytes).unwrap_err().to_string(),
            "reserved header bytes are 0x8000, expected 0"
        );
        // A blob length near u64::MAX must not overflow or allocate.
        let mut bytes = sample();
        bytes[32..40].copy_from_slice(&u64::MAX.to_le_bytes());
        assert_eq!(
            decode(&bytes).unwrap_err().to_string(),
            format!(
                "header declares 7 meta + {} blob bytes, the payload has 12 after the header",
                u64::MAX
            )
        );
    }

    #[test]
    fn header_decodes_from_its_own_bytes() {
        let bytes = sample();
        let h = Header::decode(&bytes[..HEADER_LEN], bytes.len()).unwrap();
        assert_eq!((h.seq, h.key, h.meta_len, h.blob_len), (7, 42, 7, 5));
    }

    #[test]
    fn end_of_stream_flag_matches_the_iceoryx2_transport() {
        assert_eq!(FLAG_END_OF_STREAM, sm_runtime::wire::FLAG_END_OF_STREAM);
    }
}
