//! `coop_msgs/msg/RefusedPayload`: a received message that validation refused, kept as it
//! came.
//!
//! A refused payload (garbage, a forged or foreign state) is not a `NodeState`, so it is not
//! written on its key's `NodeState` channel, where a schema-driven reader (Foxglove,
//! `mcap-ros2-support`) would fail on it: it goes, bytes and attachment as received, into
//! this message on `coop/<scenario>/<node>/refused` ([`crate::record::topics::refused`]),
//! beside the `dropped_invalid` `RxEvent` that says why, at the same log time. Every message
//! of a file thus decodes through its channel's schema, and nothing received is lost.

use super::{decode_with_strings, encode_into, DecodeError, RECORD_VERSION};
use common::wire::{attachment, NodeState};
use serde::{Deserialize, Serialize};

/// One refused reception, as recorded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefusedPayload {
    /// Layout version, [`RECORD_VERSION`].
    pub version: u16,
    /// Receiving node id.
    pub node: u32,
    /// Sender node id of the edge it arrived on (the key's node, not the payload's claim).
    pub source: u32,
    /// Zenoh key expression it arrived on.
    pub key: String,
    /// Why it was refused: the reason name, `: `, the detail (as in its `RxEvent`; both
    /// cut to 1024 bytes, as is `key`).
    pub reason: String,
    /// Payload length as received, bytes (`payload` may be cut, see [`Self::of`]).
    pub payload_size: u32,
    /// The payload as received, cut to [`NodeState::recordable`].
    pub payload: Vec<u8>,
    /// The Zenoh attachment as received, cut to one byte more than a genuine one; empty
    /// when there was none.
    pub attachment: Vec<u8>,
}

/// The most of the key or the reason a record keeps, bytes: a Zenoh key is bounded, but
/// a reason quotes what arrived, and nothing received may fill memory through a recorder.
const MAX_TEXT: usize = 1024;

/// `text` cut to at most `max` bytes, at a character boundary.
fn cut_text(text: &str, max: usize) -> &str {
    let mut end = text.len().min(max);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    &text[..end]
}

impl RefusedPayload {
    /// Schema name in MCAP and Foxglove.
    pub const SCHEMA_NAME: &'static str = "coop_msgs/msg/RefusedPayload";

    /// `ros2msg` schema text.
    pub const SCHEMA: &'static str = "\
# A received message that validation refused, kept as it came.
uint16 version
uint32 node            # receiving node
uint32 source          # sender node of the edge (key) it arrived on
string key             # Zenoh key expression it arrived on
string reason          # reason name: detail, as in its rx_events entry
uint32 payload_size    # bytes as received
uint8[] payload        # as received, cut to one byte more than the longest NodeState
uint8[] attachment     # as received, cut to one byte more than a genuine one; empty: none
";

    /// The record of `payload` (and `attachment`) refused on key `key` of edge `source`
    /// into `node` for `reason`; both are cut so that a flood of large puts cannot fill
    /// memory through a recorder, one byte longer than any genuine one so that what is
    /// kept is still refused on reading.
    pub fn of(
        (node, source): (u32, u32),
        key: &str,
        reason: String,
        payload: &[u8],
        attachment: Option<&[u8]>,
    ) -> Self {
        let att = attachment.unwrap_or_default();
        RefusedPayload {
            version: RECORD_VERSION,
            node,
            source,
            key: cut_text(key, MAX_TEXT).to_owned(),
            reason: cut_text(&reason, MAX_TEXT).to_owned(),
            payload_size: payload.len().try_into().unwrap_or(u32::MAX),
            payload: NodeState::recordable(payload).to_vec(),
            attachment: att[..att.len().min(attachment::LEN + 1)].to_vec(),
        }
    }

    /// CDR bytes of this message into `buf` (replacing its content).
    pub fn encode_into(&self, buf: &mut Vec<u8>) -> Result<(), cdr::Error> {
        encode_into(self, buf)
    }

    /// Decodes a payload and checks the version.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        // After `version` (u16, padded), `node` and `source`: the two strings (the byte
        // sequences' lengths are bounded by what is left, as serde allocates as it reads).
        decode_with_strings("RefusedPayload", bytes, (12, 2), |m: &RefusedPayload| {
            m.version
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::schema_check;
    use super::*;

    #[test]
    fn schema_matches_struct_and_bytes_and_cuts_what_it_keeps() {
        let schema = schema_check::parse(RefusedPayload::SCHEMA_NAME, RefusedPayload::SCHEMA);
        schema_check::assert_fields::<RefusedPayload>(&schema, RefusedPayload::SCHEMA_NAME);
        let huge = vec![0xa5u8; NodeState::MAX_ENCODED_LEN + 100];
        let long_att = [7u8; 40];
        let r = RefusedPayload::of(
            (3, 2),
            "coop/x/2/state",
            "malformed: not CDR".into(),
            &huge,
            Some(&long_att),
        );
        assert_eq!(r.payload_size as usize, huge.len());
        assert_eq!(r.payload.len(), NodeState::MAX_ENCODED_LEN + 1);
        assert_eq!(r.attachment.len(), attachment::LEN + 1);
        let mut buf = Vec::new();
        r.encode_into(&mut buf).unwrap();
        assert_eq!(schema_check::walk(&schema, &buf), buf.len());
        assert_eq!(RefusedPayload::decode(&buf).unwrap(), r);
        let none = RefusedPayload::of((1, 0), "k", String::new(), b"", None);
        assert!(none.attachment.is_empty() && none.payload.is_empty());
        // Texts are kept to MAX_TEXT bytes, cut at a character boundary.
        let long = "é".repeat(MAX_TEXT);
        let r = RefusedPayload::of((1, 0), &long, long.clone(), b"", None);
        assert!(r.key.len() <= MAX_TEXT && r.key.len() >= MAX_TEXT - 1);
        assert!(r.reason.chars().all(|c| c == 'é') && r.reason.len() <= MAX_TEXT);
    }

    #[test]
    fn forged_lengths_are_refused_without_a_panic() {
        let r = RefusedPayload::of((3, 2), "coop/x/2/state", "bad".into(), b"abc", None);
        let mut buf = Vec::new();
        r.encode_into(&mut buf).unwrap();
        // The key's length (header + version, padding, node, source), then a byte
        // sequence's length at the end.
        for at in [4 + 12, buf.len() - 4] {
            let mut forged = buf.clone();
            forged[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
            assert!(
                matches!(
                    RefusedPayload::decode(&forged),
                    Err(DecodeError::Malformed { .. })
                ),
                "length at {at}"
            );
        }
        assert!(RefusedPayload::decode(&buf[..buf.len() - 1]).is_err());
    }
}
