//! Wire messages: what crosses the network between coop processes.
//!
//! Payloads are CDR little-endian with the 4-byte encapsulation header (the ROS 2 wire
//! format), so that MCAP logs of them decode in Foxglove and `mcap-ros2-support` through
//! the `ros2msg` schemas given here. Every message carries [`WIRE_VERSION`]; a reader
//! rejects other versions with a message that says what to do.

pub mod attachment;
mod check;
mod node_state;
mod start;
mod time;

pub use check::{
    check_magnitude, check_seq, check_state, check_state_reason, check_time, seq_horizon,
    StateReject, SEQ_LEAD_S,
};
pub use node_state::NodeState;
pub use start::StartAnnouncement;
pub use time::Time;

/// Version of the message layouts in this module. Bump it on any layout change.
pub const WIRE_VERSION: u16 = 2;

/// Why a payload could not be turned into a message.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WireError {
    /// The bytes are not CDR of the expected type (truncated, foreign, corrupted).
    #[error("malformed {what} payload ({len} bytes): {reason}")]
    Malformed {
        what: &'static str,
        len: usize,
        reason: String,
    },
    /// The message was written by an incompatible coop version.
    #[error("{what} has wire version {got}, this build speaks {WIRE_VERSION}: run the same coop version on every process")]
    Version { what: &'static str, got: u16 },
    /// The message decoded but its content is unusable.
    #[error("invalid {what}: {reason}")]
    Invalid { what: &'static str, reason: String },
}

pub(crate) fn encode<T: serde::Serialize>(msg: &T) -> Vec<u8> {
    // Serialising a plain struct of numbers and vectors into a Vec cannot fail.
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite).expect("CDR encoding of a plain struct")
}

pub(crate) fn decode<T: serde::de::DeserializeOwned>(
    what: &'static str,
    bytes: &[u8],
) -> Result<T, WireError> {
    cdr::deserialize::<T>(bytes).map_err(|e| WireError::Malformed {
        what,
        len: bytes.len(),
        reason: e.to_string(),
    })
}

/// Checks, before decoding, that `count` consecutive CDR strings whose first length field
/// is at byte `at` of the body (after the 4-byte encapsulation header) fit in `bytes`.
/// The `cdr` crate allocates and zeroes a string's declared length before reading it, so
/// a forged length would cost up to 4 GiB per message: decoders of messages with strings
/// call this first. `Err` says which string and how long it claimed to be.
pub fn cdr_strings_fit(bytes: &[u8], at: usize, count: usize) -> Result<(), String> {
    let Some(body) = bytes.get(4..) else {
        return Ok(()); // too short for a header: the decoder refuses it
    };
    // Header byte 1: 0x01 little-endian, 0x00 big-endian (CDR_LE / CDR_BE).
    let little = bytes[1] & 1 == 1;
    let mut pos = at;
    for k in 0..count {
        pos = pos.next_multiple_of(4);
        let Some(raw) = body.get(pos..pos + 4) else {
            return Ok(()); // truncated before the length: the decoder refuses it
        };
        let raw = <[u8; 4]>::try_from(raw).expect("4 bytes");
        let len = if little {
            u32::from_le_bytes(raw)
        } else {
            u32::from_be_bytes(raw)
        } as usize;
        let left = body.len() - pos - 4;
        if len > left {
            return Err(format!(
                "string {k} claims {len} bytes, {left} left in the payload"
            ));
        }
        pos += 4 + len;
    }
    Ok(())
}
