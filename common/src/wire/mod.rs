//! Wire messages: what crosses the network between coop processes.
//!
//! Payloads are CDR little-endian with the 4-byte encapsulation header (the ROS 2 wire
//! format), so that MCAP logs of them decode in Foxglove and `mcap-ros2-support` through
//! the `ros2msg` schemas given here. Every message carries [`WIRE_VERSION`]; a reader
//! rejects other versions with a message that says what to do.

mod check;
mod node_state;
mod start;
mod time;

pub use check::{check_state, StateReject};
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
