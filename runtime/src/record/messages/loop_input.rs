//! `coop_msgs/msg/LoopInput`: one thing that entered an agent's loop from outside the
//! process, so that `coop replay` can run the loop again on exactly it
//! ([`common::node::ticked`]).

use super::{decode, encode_into, DecodeError, RECORD_VERSION};
use serde::{Deserialize, Serialize};

/// What kind of input a [`LoopInput`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum InputKind {
    /// The loop starts at `period` (0, or the period a restarted agent joined at); written
    /// once, before any other input.
    Start = 0,
    /// A sample of `source` (sequence number `seq`, received at `rx_wall_ns`, `bytes`
    /// long: the received message of that source with that receive time) was taken from
    /// the arrival queue in tick `period` and offered to its edge.
    Arrival = 1,
    /// From tick `period` on, `source` counts as gone (its liveliness token vanished).
    Gone = 2,
    /// From tick `period` on, `source` counts as alive again.
    Back = 3,
}

impl InputKind {
    /// Every kind, in code order.
    pub const ALL: [InputKind; 4] = [
        InputKind::Start,
        InputKind::Arrival,
        InputKind::Gone,
        InputKind::Back,
    ];

    /// The kind of code `code`, if it is one.
    pub fn from_code(code: u8) -> Option<InputKind> {
        InputKind::ALL.into_iter().find(|k| *k as u8 == code)
    }
}

/// One loop input: a `Copy` record the loop thread pushes without allocating, recorded
/// as it is on `coop/<scenario>/<node>/inputs` (log time: the tick's wall clock, ns).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoopInput {
    /// Layout version, [`RECORD_VERSION`].
    pub version: u16,
    /// Receiving node id (the process's own node).
    pub node: u32,
    /// Control period the input entered at: the tick's index, or the run's last period for
    /// a tick past the horizon that catches up periods its overrun skipped.
    pub period: u64,
    /// [`InputKind`] code.
    pub kind: u8,
    /// Sender node id (0 = leader); 0 for [`InputKind::Start`].
    pub source: u32,
    /// Sender's sequence number ([`InputKind::Arrival`]; else 0).
    pub seq: u64,
    /// Receive wall clock, ns since the UNIX epoch ([`InputKind::Arrival`]; else 0).
    pub rx_wall_ns: i64,
    /// Payload length, bytes ([`InputKind::Arrival`]; else 0).
    pub bytes: u32,
}

impl LoopInput {
    /// Schema name in MCAP and Foxglove.
    pub const SCHEMA_NAME: &'static str = "coop_msgs/msg/LoopInput";

    /// `ros2msg` schema text.
    pub const SCHEMA: &'static str = "\
# One input of an agent's loop from outside the process (what coop replay feeds back).
uint8 KIND_START=0    # the loop starts at period
uint8 KIND_ARRIVAL=1  # a received sample (source, seq, rx_wall_ns) offered in tick period
uint8 KIND_GONE=2     # source counts as gone from tick period on
uint8 KIND_BACK=3     # source counts as alive again from tick period on
uint16 version
uint32 node
uint64 period         # tick index (control period)
uint8 kind
uint32 source         # sender node id (0 = leader)
uint64 seq            # sender's sequence number (arrivals)
int64 rx_wall_ns      # receive wall clock, ns since the UNIX epoch (arrivals)
uint32 bytes          # payload length (arrivals)
";

    /// An input of `kind` at `period` of node `node`, the arrival fields 0.
    pub fn new(node: u32, period: u64, kind: InputKind, source: u32) -> LoopInput {
        LoopInput {
            version: RECORD_VERSION,
            node,
            period,
            kind: kind as u8,
            source,
            ..LoopInput::default()
        }
    }

    /// Its kind (`None`: an unknown code, refused by [`LoopInput::decode`]).
    pub fn kind(&self) -> Option<InputKind> {
        InputKind::from_code(self.kind)
    }

    /// CDR bytes of this message into `buf` (replacing its content).
    pub fn encode_into(&self, buf: &mut Vec<u8>) -> Result<(), cdr::Error> {
        encode_into(self, buf)
    }

    /// Decodes a payload and checks the version and the kind.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        const WHAT: &str = "LoopInput";
        let m: LoopInput = decode(WHAT, bytes, |m: &LoopInput| m.version)?;
        if m.kind().is_none() {
            return Err(DecodeError::Invalid {
                what: WHAT,
                reason: format!("unknown kind {}", m.kind),
            });
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::super::schema_check;
    use super::*;

    #[test]
    fn schema_matches_struct_and_bytes_and_round_trips() {
        let schema = schema_check::parse(LoopInput::SCHEMA_NAME, LoopInput::SCHEMA);
        schema_check::assert_fields::<LoopInput>(&schema, LoopInput::SCHEMA_NAME);
        let m = LoopInput {
            seq: 41,
            rx_wall_ns: 1_765_000_000_123_456_789,
            bytes: 88,
            ..LoopInput::new(3, 1200, InputKind::Arrival, 2)
        };
        let mut buf = Vec::new();
        m.encode_into(&mut buf).unwrap();
        assert_eq!(schema_check::walk(&schema, &buf), buf.len());
        assert_eq!(LoopInput::decode(&buf), Ok(m));
        assert_eq!(m.kind(), Some(InputKind::Arrival));
    }

    #[test]
    fn unknown_kinds_versions_and_short_payloads_are_errors() {
        let mut buf = Vec::new();
        let m = LoopInput {
            kind: 9,
            ..LoopInput::new(1, 0, InputKind::Start, 0)
        };
        m.encode_into(&mut buf).unwrap();
        assert!(matches!(
            LoopInput::decode(&buf),
            Err(DecodeError::Invalid { .. })
        ));
        let m = LoopInput {
            version: 9,
            ..LoopInput::new(1, 0, InputKind::Start, 0)
        };
        m.encode_into(&mut buf).unwrap();
        assert!(matches!(
            LoopInput::decode(&buf),
            Err(DecodeError::Version { got: 9, .. })
        ));
        assert!(LoopInput::decode(&buf[..8]).is_err());
    }
}
