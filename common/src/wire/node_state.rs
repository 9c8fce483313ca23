//! `coop_msgs/NodeState`: one node's derivative stack, published every control period.

use super::{decode, encode, Time, WireError, WIRE_VERSION};
use crate::sample::{Sample, MAX_DIM, MAX_ORDER};
use serde::{Deserialize, Serialize};

/// A node's state as it travels on the wire (see [`Sample`] for the meaning of `x`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeState {
    /// Layout version, [`WIRE_VERSION`].
    pub version: u16,
    /// Sender's wall clock at publication.
    pub stamp: Time,
    /// Sender node id (0 = leader).
    pub node: u32,
    /// Sender's sequence number.
    pub seq: u64,
    /// Sender's live path from the leader, in links ([`Sample::hops`]; 255: none).
    pub hops: u8,
    /// Sender's `q_i` of Lemma 3.1 over the live links ([`Sample::q`]).
    pub q: f64,
    /// Scenario time of the sample, s.
    pub t: f64,
    /// Components per derivative order.
    pub dim: u32,
    /// Derivative stack, row-major: `x[k * dim + c]`.
    pub x: Vec<f64>,
}

impl NodeState {
    /// Schema name in MCAP and Foxglove.
    pub const SCHEMA_NAME: &'static str = "coop_msgs/msg/NodeState";

    /// `ros2msg` schema text: own fields, then each dependency after a `=` line.
    pub fn schema() -> String {
        format!(
            "# One node's derivative stack, published every control period.\n\
             uint16 version\n\
             builtin_interfaces/Time stamp  # sender's wall clock at publication (coop sim: scenario time)\n\
             uint32 node                    # sender node (0 = leader)\n\
             uint64 seq                     # sender's sequence number, one per published period\n\
             uint8 hops                     # sender's live path from the leader, links (255: none)\n\
             float64 q                      # sender's q_i of Lemma 3.1 over the live links\n\
             float64 t                      # scenario time of the sample, s\n\
             uint32 dim                     # components per derivative order\n\
             float64[] x                    # derivative stack, row-major: x[k * dim + c]\n\
             ================================================================================\n\
             MSG: builtin_interfaces/Time\n{}",
            Time::SCHEMA
        )
    }

    /// Wire form of a sample.
    pub fn from_sample(s: &Sample) -> Self {
        NodeState {
            version: WIRE_VERSION,
            stamp: Time::from_ns(s.stamp_ns),
            node: s.node,
            seq: s.seq,
            hops: s.hops,
            q: s.q,
            t: s.t,
            dim: s.dim as u32,
            x: s.flat().collect(),
        }
    }

    /// CDR bytes of this message.
    pub fn encode(&self) -> Vec<u8> {
        encode(self)
    }

    /// Length in bytes of the CDR form of a `NodeState` carrying `values` values of `x`:
    /// the 4-byte encapsulation header, 56 bytes of fixed fields with their alignment
    /// padding, then 8 per value. Every genuine payload has exactly this length.
    pub const fn encoded_len(values: usize) -> usize {
        60 + 8 * values
    }

    /// Longest genuine payload, bytes: [`MAX_DIM`] x [`MAX_ORDER`] values.
    pub const MAX_ENCODED_LEN: usize = Self::encoded_len(MAX_DIM * MAX_ORDER);

    /// What of a received payload `bytes` a record keeps: all of it, or for one longer than
    /// any NodeState, its first [`NodeState::MAX_ENCODED_LEN`] + 1 bytes, so that a flood
    /// of large puts cannot fill memory through a recorder and what is kept still decodes
    /// as refused (a cut to the longest length could be a valid state).
    pub fn recordable(bytes: &[u8]) -> &[u8] {
        &bytes[..bytes.len().min(Self::MAX_ENCODED_LEN + 1)]
    }

    /// Decodes and validates a payload into a [`Sample`]: wrong version, impossible shape
    /// or non-finite values are errors, never panics.
    pub fn decode_sample(bytes: &[u8]) -> Result<Sample, WireError> {
        const WHAT: &str = "NodeState";
        let malformed = |reason: String| WireError::Malformed {
            what: WHAT,
            len: bytes.len(),
            reason,
        };
        // The version first where it can be read before decoding (after the CDR_LE header
        // coop writes), so that a sender of another version is told apart from garbage
        // however its layout differs; in another byte order, after decoding.
        if let [0, 1, 0, 0, v0, v1, ..] = *bytes {
            let version = u16::from_le_bytes([v0, v1]);
            if version != WIRE_VERSION {
                return Err(WireError::Version {
                    what: WHAT,
                    got: version,
                });
            }
        }
        // Before decoding: a payload longer than any genuine one would be decoded (and
        // allocated) whole first.
        if bytes.len() > Self::MAX_ENCODED_LEN {
            return Err(malformed(format!(
                "longer than any NodeState ({} bytes)",
                Self::MAX_ENCODED_LEN
            )));
        }
        let m: NodeState = decode(WHAT, bytes)?;
        // The CDR decoder ignores bytes after the message: a payload with a tail is not
        // one a sender encoded.
        if bytes.len() != Self::encoded_len(m.x.len()) {
            return Err(malformed(format!(
                "a NodeState of {} values is {} bytes",
                m.x.len(),
                Self::encoded_len(m.x.len())
            )));
        }
        if m.version != WIRE_VERSION {
            return Err(WireError::Version {
                what: WHAT,
                got: m.version,
            });
        }
        let invalid = |reason: String| WireError::Invalid { what: WHAT, reason };
        let dim = m.dim as usize;
        if dim == 0 || dim > MAX_DIM {
            return Err(invalid(format!("dim {dim} outside 1..={MAX_DIM}")));
        }
        if !m.x.len().is_multiple_of(dim) || m.x.len() / dim > MAX_ORDER || m.x.is_empty() {
            return Err(invalid(format!(
                "{} values do not form 1..={MAX_ORDER} orders of {dim}",
                m.x.len()
            )));
        }
        if !m.t.is_finite() || !m.q.is_finite() || m.x.iter().any(|v| !v.is_finite()) {
            return Err(invalid(format!("non-finite value from node {}", m.node)));
        }
        let mut s = Sample::zeros(m.node, dim, m.x.len() / dim);
        s.seq = m.seq;
        s.hops = m.hops;
        s.q = m.q;
        s.t = m.t;
        s.stamp_ns = m.stamp.as_ns();
        for (i, v) in m.x.iter().enumerate() {
            s.x[i / dim][i % dim] = *v;
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Sample {
        let mut s = Sample::zeros(3, 2, 3);
        s.seq = 42;
        s.hops = 2;
        s.q = 4.25;
        s.t = 1.25;
        s.stamp_ns = 1_700_000_000_123_456_789;
        s.x[0] = [0.1, 0.2, 0.0, 0.0, 0.0, 0.0];
        s.x[1] = [1.0, -2.0, 0.0, 0.0, 0.0, 0.0];
        s.x[2] = [3.5, 4.5, 0.0, 0.0, 0.0, 0.0];
        s
    }

    /// `encoded_len` is the length of what `encode` writes, for every count of values;
    /// one byte more or less is malformed, and so is anything longer than the largest.
    #[test]
    fn every_genuine_payload_has_the_encoded_length_and_no_other_does() {
        for values in 0..=MAX_DIM * MAX_ORDER + 2 {
            let mut m = NodeState::from_sample(&sample());
            m.x = vec![0.5; values];
            let bytes = m.encode();
            assert_eq!(
                bytes.len(),
                NodeState::encoded_len(values),
                "{values} values"
            );
        }
        let bytes = NodeState::from_sample(&sample()).encode();
        assert!(NodeState::decode_sample(&bytes).is_ok());
        let mut tail = bytes.clone();
        tail.extend_from_slice(&[0; 8]);
        let err = NodeState::decode_sample(&tail).unwrap_err();
        assert!(
            err.to_string()
                .contains("a NodeState of 6 values is 108 bytes"),
            "{err}"
        );
        let huge = vec![0u8; NodeState::MAX_ENCODED_LEN + 1];
        let err = NodeState::decode_sample(&huge).unwrap_err();
        assert!(matches!(err, WireError::Malformed { .. }), "{err}");
        assert!(NodeState::decode_sample(&bytes[..bytes.len() - 1]).is_err());
        // Another version is told so whatever its length (its layout may differ).
        let mut other = NodeState::from_sample(&sample());
        other.version = WIRE_VERSION + 1;
        let mut bytes = other.encode();
        bytes.extend_from_slice(&[0; 8]);
        let err = NodeState::decode_sample(&bytes).unwrap_err();
        assert!(
            matches!(err, WireError::Version { got, .. } if got == WIRE_VERSION + 1),
            "{err}"
        );
        // In the other byte order it is told so after decoding.
        let be = cdr::serialize::<_, _, cdr::CdrBe>(&other, cdr::Infinite).unwrap();
        let err = NodeState::decode_sample(&be).unwrap_err();
        assert!(
            matches!(err, WireError::Version { got, .. } if got == WIRE_VERSION + 1),
            "{err}"
        );
    }

    #[test]
    fn round_trip_keeps_every_field() {
        let s = sample();
        let bytes = NodeState::from_sample(&s).encode();
        assert_eq!(&bytes[..4], &[0, 1, 0, 0], "CDR_LE encapsulation header");
        assert_eq!(NodeState::decode_sample(&bytes).unwrap(), s);
    }

    #[test]
    fn garbage_and_truncation_are_errors() {
        let bytes = NodeState::from_sample(&sample()).encode();
        for cut in [0, 3, 4, 10, bytes.len() - 1] {
            assert!(
                NodeState::decode_sample(&bytes[..cut]).is_err(),
                "cut at {cut}"
            );
        }
        assert!(NodeState::decode_sample(b"hello world, not cdr").is_err());
    }

    #[test]
    fn nan_and_bad_shape_are_rejected() {
        let mut m = NodeState::from_sample(&sample());
        m.x[1] = f64::NAN;
        assert!(matches!(
            NodeState::decode_sample(&m.encode()),
            Err(WireError::Invalid { .. })
        ));
        let mut m = NodeState::from_sample(&sample());
        m.dim = 4;
        assert!(NodeState::decode_sample(&m.encode()).is_err());
        let mut m = NodeState::from_sample(&sample());
        m.version = 99;
        assert!(matches!(
            NodeState::decode_sample(&m.encode()),
            Err(WireError::Version { got: 99, .. })
        ));
    }
}
