//! Byte layout of one message inside a loaned iceoryx2 slice.
//!
//! A message is `[meta JSON][padding][blob]`: the small structured part is JSON so that any
//! serde type travels without a schema step, and the large binary part starts on a 16-byte
//! boundary so that consumers can view it as `f32`/`u32` in place. The fixed-size
//! [`MsgHeader`] (iceoryx2 user header) says where each part lies.

use iceoryx2::prelude::*;

use crate::error::TransportError;

/// Alignment of the blob's address in memory.
pub const BLOB_ALIGN: usize = 16;

/// Header flag: this message ends the stream (it carries no data).
pub const FLAG_END_OF_STREAM: u32 = 1;

/// Header flag: this request is a client's last word (it leaves the service); the server
/// counts it and never hands it to the stage.
pub const FLAG_GOODBYE: u32 = 2;

/// Header flag: this frame-store frame can be fetched again from the store's source by its
/// index, so a reader may let it go and ask for it later ([`crate::Held`]).
pub const FLAG_REFETCHABLE: u32 = 4;

/// The iceoryx2 user header of every runtime message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("SmMsgHeader")]
pub struct MsgHeader {
    /// Per-port sequence number, starting at 1; consumers drop duplicates (retried sends).
    pub seq: u64,
    /// Application key (frame index for frame stores; equals `seq` otherwise).
    pub key: u64,
    /// `CLOCK_MONOTONIC` nanoseconds just before the send (latency measurement).
    pub sent_at_ns: u64,
    /// Byte offset of the blob in the payload (its address is a multiple of [`BLOB_ALIGN`]).
    pub blob_offset: u64,
    /// Blob length in bytes.
    pub blob_len: u64,
    /// Length of the JSON meta part (starts at offset 0).
    pub meta_len: u32,
    /// [`FLAG_END_OF_STREAM`], ...
    pub flags: u32,
}

impl MsgHeader {
    pub fn is_end_of_stream(&self) -> bool {
        self.flags & FLAG_END_OF_STREAM != 0
    }

    pub fn is_goodbye(&self) -> bool {
        self.flags & FLAG_GOODBYE != 0
    }

    pub fn is_refetchable(&self) -> bool {
        self.flags & FLAG_REFETCHABLE != 0
    }
}

/// Where the parts of a message lie in its payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub meta_len: usize,
    pub blob_offset: usize,
    pub blob_len: usize,
}

impl Layout {
    /// Layout for a payload starting at address 0 mod 16 (tests, sizes).
    pub fn new(meta_len: usize, blob_len: usize) -> Self {
        Self::at(0, meta_len, blob_len)
    }

    /// Layout for a payload whose first byte lies at address `base`: the blob starts at the
    /// next 16-byte-aligned address after the meta. Every process maps a segment at a
    /// page-aligned address, so an offset aligned in the producer is aligned in every
    /// consumer too.
    pub fn at(base: usize, meta_len: usize, blob_len: usize) -> Self {
        let blob_offset = if blob_len == 0 {
            meta_len
        } else {
            align_up(base + meta_len, BLOB_ALIGN) - base
        };
        Layout {
            meta_len,
            blob_offset,
            blob_len,
        }
    }

    /// Bytes to loan so that any base address fits meta, padding and blob.
    pub fn loan_len(meta_len: usize, blob_len: usize) -> usize {
        if blob_len == 0 {
            meta_len
        } else {
            meta_len + BLOB_ALIGN - 1 + blob_len
        }
    }

    /// Total payload bytes.
    pub fn total(&self) -> usize {
        self.blob_offset + self.blob_len
    }

    /// Reads the layout from a received header, checking it against the payload length so
    /// that a corrupt header can never index out of bounds.
    pub fn from_header(header: &MsgHeader, payload_len: usize) -> Result<Self, TransportError> {
        let meta_len = header.meta_len as usize;
        let blob_offset =
            usize::try_from(header.blob_offset).map_err(|_| bad(header, payload_len))?;
        let blob_len = usize::try_from(header.blob_len).map_err(|_| bad(header, payload_len))?;
        let end = blob_offset
            .checked_add(blob_len)
            .ok_or_else(|| bad(header, payload_len))?;
        if meta_len > payload_len || end > payload_len {
            return Err(bad(header, payload_len));
        }
        if blob_len > 0 && (blob_offset < meta_len || blob_offset - meta_len >= BLOB_ALIGN) {
            return Err(bad(header, payload_len));
        }
        Ok(Layout {
            meta_len,
            blob_offset,
            blob_len,
        })
    }

    /// Writes this layout into a header.
    pub fn write_to(&self, header: &mut MsgHeader) {
        header.meta_len = self.meta_len as u32;
        header.blob_offset = self.blob_offset as u64;
        header.blob_len = self.blob_len as u64;
    }
}

fn bad(header: &MsgHeader, payload_len: usize) -> TransportError {
    TransportError::CorruptMessage(format!(
        "header meta_len={} blob_offset={} blob_len={} does not fit a payload of {payload_len} bytes",
        header.meta_len, header.blob_offset, header.blob_len
    ))
}

/// Rounds `n` up to a multiple of `align` (a power of two).
pub fn align_up(n: usize, align: usize) -> usize {
    (n + align - 1) & !(align - 1)
}

/// Views little-endian `f32` bytes in place; fails when the slice is misaligned or its length
/// is not a multiple of 4 (the runtime always aligns blobs, so this only fails on sub-slices).
pub fn bytes_as_f32(bytes: &[u8]) -> Result<&[f32], TransportError> {
    // SAFETY: every bit pattern is a valid f32; align_to only yields the aligned middle part.
    let (head, mid, tail) = unsafe { bytes.align_to::<f32>() };
    if !head.is_empty() || !tail.is_empty() {
        return Err(TransportError::Misaligned {
            len: bytes.len(),
            align: 4,
        });
    }
    Ok(mid)
}

/// Mutable twin of [`bytes_as_f32`].
pub fn bytes_as_f32_mut(bytes: &mut [u8]) -> Result<&mut [f32], TransportError> {
    let len = bytes.len();
    // SAFETY: every bit pattern is a valid f32 and every f32 is valid bytes.
    let (head, mid, tail) = unsafe { bytes.align_to_mut::<f32>() };
    if !head.is_empty() || !tail.is_empty() {
        return Err(TransportError::Misaligned { len, align: 4 });
    }
    Ok(mid)
}

/// The clock of `MsgHeader::sent_at_ns` (one clock for every process of the machine).
pub use sm_measure::monotonic_ns;

/// Inherent accessors shared by every received message type (stream message, request,
/// response): `$ty` holds an iceoryx2 sample in field `$field` and a `layout: Layout`.
macro_rules! impl_message_view {
    ($ty:ty, $field:ident) => {
        impl $ty {
            pub fn header(&self) -> &$crate::wire::MsgHeader {
                self.$field.user_header()
            }

            /// Per-port sequence number (1-based).
            pub fn seq(&self) -> u64 {
                self.header().seq
            }

            /// The application key (frame index for frame store messages).
            pub fn key(&self) -> u64 {
                self.header().key
            }

            /// Producer's `CLOCK_MONOTONIC` timestamp of the send.
            pub fn sent_at_ns(&self) -> u64 {
                self.header().sent_at_ns
            }

            /// The JSON bytes of the structured part.
            pub fn meta_bytes(&self) -> &[u8] {
                &self.$field.payload()[..self.layout.meta_len]
            }

            /// Decodes the structured part.
            pub fn meta<M: serde::de::DeserializeOwned>(
                &self,
            ) -> Result<M, $crate::TransportError> {
                serde_json::from_slice(self.meta_bytes()).map_err(|source| {
                    $crate::TransportError::Decode {
                        ty: std::any::type_name::<M>(),
                        source,
                    }
                })
            }

            /// The binary part, in place in shared memory.
            pub fn blob(&self) -> &[u8] {
                &self.$field.payload()
                    [self.layout.blob_offset..self.layout.blob_offset + self.layout.blob_len]
            }

            /// The binary part viewed as `f32` values, in place.
            pub fn blob_f32(&self) -> Result<&[f32], $crate::TransportError> {
                $crate::wire::bytes_as_f32(self.blob())
            }

            /// Meta + blob bytes.
            pub fn len(&self) -> usize {
                self.layout.total()
            }

            pub fn is_empty(&self) -> bool {
                self.layout.total() == 0
            }
        }
    };
}
pub(crate) use impl_message_view;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blob_starts_aligned_after_meta() {
        let l = Layout::new(17, 100);
        assert_eq!(l.blob_offset, 32);
        assert_eq!(l.total(), 132);
        let l = Layout::new(32, 4);
        assert_eq!(l.blob_offset, 32);
        let l = Layout::new(5, 0);
        assert_eq!(l.total(), 5);
    }

    #[test]
    fn header_round_trip_and_bounds() {
        let l = Layout::new(20, 64);
        let mut h = MsgHeader::default();
        l.write_to(&mut h);
        assert_eq!(Layout::from_header(&h, l.total()).ok(), Some(l));
        assert!(Layout::from_header(&h, l.total() - 1).is_err());
        h.blob_offset = 40;
        assert!(
            Layout::from_header(&h, 200).is_err(),
            "padding longer than the alignment accepted"
        );
        let shifted = Layout::at(8, 20, 64);
        assert_eq!(shifted.blob_offset, 24);
        assert_eq!((8 + shifted.blob_offset) % BLOB_ALIGN, 0);
        assert!(shifted.total() <= Layout::loan_len(20, 64));
        h.blob_offset = u64::MAX;
        assert!(Layout::from_header(&h, 200).is_err());
    }

    #[test]
    fn f32_view_checks_alignment() {
        let v: Vec<f32> = vec![1.0, 2.5, -3.0];
        let bytes: Vec<u8> = v.iter().flat_map(|f| f.to_le_bytes()).collect();
        let mut buf = vec![0u32; 4];
        // SAFETY (test): u32 storage gives a 4-aligned byte view.
        let aligned: &mut [u8] =
            unsafe { std::slice::from_raw_parts_mut(buf.as_mut_ptr() as *mut u8, 16) };
        aligned[..12].copy_from_slice(&bytes);
        assert_eq!(bytes_as_f32(&aligned[..12]).ok(), Some(&v[..]));
        assert!(bytes_as_f32(&aligned[1..13]).is_err());
        assert!(bytes_as_f32(&aligned[..10]).is_err());
    }
}
