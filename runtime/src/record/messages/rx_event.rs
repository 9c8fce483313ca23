//! `coop_msgs/msg/RxEvent`: what happened to one received message before the controller
//! used it.

use super::{decode_with_strings, encode_into, DecodeError, RECORD_VERSION};
use common::node::inbox::{FateEvent, SampleFate};
use serde::{Deserialize, Serialize};

/// The fate of one received message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Fate {
    /// Passed netem and validation and was read by a control step (`age_used_ns` says how
    /// old it was then).
    Delivered = 0,
    /// Dropped by the network impairment (netem) model of its incoming edge.
    DroppedNetem = 1,
    /// Rejected by validation (malformed, wrong version, non-finite, wrong shape, another
    /// node's id, no or a wrong attachment, numbered beyond the receiver's clock, an
    /// implausible time or state); the event's `reason` says why.
    DroppedInvalid = 2,
    /// Arrived after a newer sample of the same sender (reordered or duplicated), so the
    /// neighbour slot kept the newer one.
    DroppedStale = 3,
    /// Reached the neighbour slot but was replaced by a newer sample before any step read it.
    Superseded = 4,
    /// Never read by a step: still in the neighbour slot, or still on the netem link, when
    /// the run ended.
    UnusedAtEnd = 5,
    /// Accepted by the receive callback but lost before the loop saw it: the bounded
    /// queue between the Zenoh thread and the loop was full (or the loop had ended).
    DroppedQueue = 6,
}

impl Fate {
    /// Every fate, in code order.
    pub const ALL: [Fate; 7] = [
        Fate::Delivered,
        Fate::DroppedNetem,
        Fate::DroppedInvalid,
        Fate::DroppedStale,
        Fate::Superseded,
        Fate::UnusedAtEnd,
        Fate::DroppedQueue,
    ];

    /// The `fate_name` string written next to the code (the schema constant's name, lower
    /// case).
    pub fn name(self) -> &'static str {
        match self {
            Fate::Delivered => "delivered",
            Fate::DroppedNetem => "dropped_netem",
            Fate::DroppedInvalid => "dropped_invalid",
            Fate::DroppedStale => "dropped_stale",
            Fate::Superseded => "superseded",
            Fate::UnusedAtEnd => "unused_at_end",
            Fate::DroppedQueue => "dropped_queue",
        }
    }

    /// The fate of code `code`, if it is one.
    pub fn from_code(code: u8) -> Option<Fate> {
        Fate::ALL.into_iter().find(|f| *f as u8 == code)
    }
}

/// What the data path reports about one received message: a `Copy` record, so that the loop
/// thread can hand it over without allocating (validation reasons, which are text, travel
/// next to it through [`crate::record::RecordHandle::rx_event`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RxReport {
    /// Receiving node id (the process's own node; in `coop sim`, the node whose slot it is).
    pub node: u32,
    /// Sender node id (0 = leader).
    pub source: u32,
    /// Sender's sequence number (0 when the payload did not decode).
    pub seq: u64,
    /// What happened to it.
    pub fate: Fate,
    /// Delay the netem model added, ns (0 when none or dropped before the delay stage).
    pub netem_delay_ns: i64,
    /// Age of the sample when a step first read it (the reader's scenario time minus the
    /// sample's, the same in both clocks), ns; -1 when no step read it.
    pub age_used_ns: i64,
    /// Payload length as received, bytes.
    pub payload_size: u32,
}

impl RxReport {
    /// The record of a fate the receive side ([`common::node::inbox::Inbox`]) decided,
    /// with the reason text to record next to it ([`SampleFate::reason`]); the same in
    /// the simulator and the agent. `payload_size` is the sample's wire size, bytes.
    pub fn of_fate(ev: &FateEvent, payload_size: u32) -> (RxReport, &'static str) {
        let (fate, age_used_ns) = match ev.fate {
            SampleFate::Used { age_s } => (Fate::Delivered, (age_s.max(0.0) * 1e9).round() as i64),
            SampleFate::Superseded => (Fate::Superseded, -1),
            SampleFate::Stale => (Fate::DroppedStale, -1),
            SampleFate::Dropped(_) => (Fate::DroppedNetem, -1),
            SampleFate::Rejected(_) => (Fate::DroppedInvalid, -1),
            SampleFate::UnusedAtEnd { .. } => (Fate::UnusedAtEnd, -1),
        };
        let report = RxReport {
            node: ev.node,
            source: ev.source,
            seq: ev.seq,
            fate,
            netem_delay_ns: (ev.netem_delay_s * 1e9).round() as i64,
            age_used_ns,
            payload_size,
        };
        (report, ev.fate.reason())
    }
}

/// The recorded form of an [`RxReport`] with its reason text.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RxEvent {
    /// Layout version, [`RECORD_VERSION`].
    pub version: u16,
    /// Receiving node id.
    pub node: u32,
    /// Sender node id.
    pub source: u32,
    /// Sender's sequence number.
    pub seq: u64,
    /// [`Fate`] code.
    pub fate: u8,
    /// [`Fate::name`] of `fate`, so that a plot legend needs no lookup table.
    pub fate_name: String,
    /// Why: the validation or netem drop reason, or what the fate means; empty for
    /// `delivered`.
    pub reason: String,
    /// Delay added by netem, ns.
    pub netem_delay_ns: i64,
    /// Age when first used, ns; -1 when never used.
    pub age_used_ns: i64,
    /// Payload length, bytes.
    pub payload_size: u32,
}

impl RxEvent {
    /// Schema name in MCAP and Foxglove.
    pub const SCHEMA_NAME: &'static str = "coop_msgs/msg/RxEvent";

    /// `ros2msg` schema text.
    pub const SCHEMA: &'static str = "\
# What happened to one received message before the controller used it.
uint8 FATE_DELIVERED=0
uint8 FATE_DROPPED_NETEM=1
uint8 FATE_DROPPED_INVALID=2
uint8 FATE_DROPPED_STALE=3
uint8 FATE_SUPERSEDED=4
uint8 FATE_UNUSED_AT_END=5
uint8 FATE_DROPPED_QUEUE=6
uint16 version
uint32 node            # receiving node
uint32 source          # sender node (0 = leader)
uint64 seq             # sender's sequence number
uint8 fate             # one of the FATE_ constants
string fate_name       # the constant's name, lower case, without FATE_
string reason          # validation or netem drop reason, or what the fate means
int64 netem_delay_ns   # delay added by netem, ns
int64 age_used_ns      # age when a step first read it, ns; -1 when never read
uint32 payload_size    # bytes
";

    /// The recorded form of `r`, with validation `reason` (empty when none).
    pub fn from_report(r: &RxReport, reason: &str) -> Self {
        RxEvent {
            version: RECORD_VERSION,
            node: r.node,
            source: r.source,
            seq: r.seq,
            fate: r.fate as u8,
            fate_name: r.fate.name().to_owned(),
            reason: reason.to_owned(),
            netem_delay_ns: r.netem_delay_ns,
            age_used_ns: r.age_used_ns,
            payload_size: r.payload_size,
        }
    }

    /// The [`Fate`] of this event, if its code is known.
    pub fn fate(&self) -> Option<Fate> {
        Fate::from_code(self.fate)
    }

    /// CDR bytes of this message into `buf` (replacing its content).
    pub fn encode_into(&self, buf: &mut Vec<u8>) -> Result<(), cdr::Error> {
        encode_into(self, buf)
    }

    /// Decodes a payload and checks version and fate code.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        const WHAT: &str = "RxEvent";
        // `version` (u16, padded), `node`, `source`, `seq` (aligned to 8), `fate`: the two
        // strings follow.
        let m: RxEvent = decode_with_strings(WHAT, bytes, (25, 2), |m: &RxEvent| m.version)?;
        if m.fate().is_none() {
            return Err(DecodeError::Invalid {
                what: WHAT,
                reason: format!("unknown fate code {} ({:?})", m.fate, m.fate_name),
            });
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::super::schema_check;
    use super::*;

    fn report() -> RxReport {
        RxReport {
            node: 3,
            source: 2,
            seq: 99,
            fate: Fate::DroppedInvalid,
            netem_delay_ns: 1_500_000,
            age_used_ns: -1,
            payload_size: 120,
        }
    }

    #[test]
    fn schema_matches_struct_and_bytes() {
        let schema = schema_check::parse(RxEvent::SCHEMA_NAME, RxEvent::SCHEMA);
        schema_check::assert_fields::<RxEvent>(&schema, RxEvent::SCHEMA_NAME);
        let mut buf = Vec::new();
        RxEvent::from_report(&report(), "dim 9 outside 1..=6")
            .encode_into(&mut buf)
            .unwrap();
        assert_eq!(schema_check::walk(&schema, &buf), buf.len());
    }

    #[test]
    fn forged_string_lengths_are_refused_before_any_allocation() {
        let mut buf = Vec::new();
        RxEvent::from_report(&report(), "bad")
            .encode_into(&mut buf)
            .unwrap();
        let name_len = 4 + 28; // header + the fixed fields
        for at in [name_len, name_len + 4 + 16] {
            let mut forged = buf.clone();
            // The second string's length sits after the name (`dropped_invalid` + NUL, 16
            // bytes) at a 4-byte boundary.
            forged[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
            let t = std::time::Instant::now();
            assert!(
                matches!(RxEvent::decode(&forged), Err(DecodeError::Malformed { .. })),
                "length at {at}"
            );
            assert!(t.elapsed() < std::time::Duration::from_millis(100));
        }
    }

    #[test]
    fn schema_constants_match_the_fates() {
        for f in Fate::ALL {
            let line = format!("uint8 FATE_{}={}\n", f.name().to_uppercase(), f as u8);
            assert!(RxEvent::SCHEMA.contains(&line), "missing {line:?}");
        }
    }

    #[test]
    fn round_trip_and_unknown_fate() {
        let ev = RxEvent::from_report(&report(), "bad");
        let mut buf = Vec::new();
        ev.encode_into(&mut buf).unwrap();
        let back = RxEvent::decode(&buf).unwrap();
        assert_eq!(back, ev);
        assert_eq!(back.fate(), Some(Fate::DroppedInvalid));
        let mut bad = ev;
        bad.fate = 42;
        bad.encode_into(&mut buf).unwrap();
        assert!(matches!(
            RxEvent::decode(&buf),
            Err(DecodeError::Invalid { .. })
        ));
    }
}
