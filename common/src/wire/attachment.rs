//! The Zenoh attachment of every state put: the sample's sequence number and sender stamp,
//! readable without decoding the CDR payload (by a Zenoh tool, a router plugin or the
//! recorder), and a consistency check of the payload on receipt.
//!
//! Layout, [`LEN`] = 16 bytes, no header:
//!
//! | bytes  | field      | type   | meaning                                        |
//! |--------|------------|--------|------------------------------------------------|
//! | 0..8   | `seq`      | u64 LE | sender's sequence number (`NodeState.seq`)     |
//! | 8..16  | `stamp_ns` | i64 LE | sender's wall clock at publication, ns since the UNIX epoch (`NodeState.stamp`) |
//!
//! A change of layout changes the length, so a reader of this layout rejects it.

use crate::sample::Sample;

/// Attachment length, bytes.
pub const LEN: usize = 16;

/// The decoded attachment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// Sender's sequence number.
    pub seq: u64,
    /// Sender's wall clock at publication, ns since the UNIX epoch.
    pub stamp_ns: i64,
}

/// Why attachment bytes are not an [`Attachment`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("state attachment has {len} bytes, expected {LEN} (seq u64 LE, stamp_ns i64 LE)")]
pub struct AttachmentError {
    /// Length received, bytes.
    pub len: usize,
}

impl Attachment {
    /// The attachment that goes with sample `s`.
    pub fn of(s: &Sample) -> Attachment {
        Attachment {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
        }
    }

    /// The 16 wire bytes.
    pub fn encode(&self) -> [u8; LEN] {
        let mut b = [0u8; LEN];
        b[..8].copy_from_slice(&self.seq.to_le_bytes());
        b[8..].copy_from_slice(&self.stamp_ns.to_le_bytes());
        b
    }

    /// Reads the wire bytes; any length other than [`LEN`] is an error.
    pub fn decode(bytes: &[u8]) -> Result<Attachment, AttachmentError> {
        if bytes.len() != LEN {
            return Err(AttachmentError { len: bytes.len() });
        }
        let (mut seq, mut stamp) = ([0u8; 8], [0u8; 8]);
        seq.copy_from_slice(&bytes[..8]);
        stamp.copy_from_slice(&bytes[8..]);
        Ok(Attachment {
            seq: u64::from_le_bytes(seq),
            stamp_ns: i64::from_le_bytes(stamp),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_layout() {
        let a = Attachment {
            seq: 0x0102_0304_0506_0708,
            stamp_ns: -2,
        };
        let b = a.encode();
        assert_eq!(&b[..8], &[8, 7, 6, 5, 4, 3, 2, 1]);
        assert_eq!(&b[8..], &[0xfe, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        assert_eq!(Attachment::decode(&b), Ok(a));
    }

    #[test]
    fn wrong_lengths_are_errors() {
        for len in [0, 8, 15, 17, 32] {
            assert_eq!(
                Attachment::decode(&vec![0u8; len]),
                Err(AttachmentError { len })
            );
        }
    }
}
