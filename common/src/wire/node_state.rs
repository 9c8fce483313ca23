//! `coop_msgs/NodeState`: one node's derivative stack, published every control period.

use super::{encode, Time, WireError, WIRE_VERSION};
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
    /// or non-finite values are errors, never panics. Reads the CDR in place
    /// ([`NodeState::parse`]): the heap is touched only to word an error.
    pub fn decode_sample(bytes: &[u8]) -> Result<Sample, WireError> {
        Self::parse(bytes).map_err(|f| f.wire_error(bytes.len()))
    }

    /// [`NodeState::decode_sample`] without the heap: what the loop thread runs on a
    /// sample netem corrupted ([`crate::wire::check_state_reason`]). The checks, in order:
    /// a version other than [`WIRE_VERSION`] readable after coop's CDR_LE header; a
    /// payload longer than any NodeState; the CDR of the fields as the `cdr` crate reads
    /// it (the second header byte 0 or 2 for big-endian, 1 or 3 for little-endian, the
    /// first and the options ignored; primitives aligned on their size from the end of
    /// the header, padding not checked; the end of input inside a field is malformed);
    /// no bytes after the message; the version; the shape; finite values.
    pub(crate) fn parse(bytes: &[u8]) -> Result<Sample, Fault> {
        if let [0, 1, 0, 0, v0, v1, ..] = *bytes {
            let version = u16::from_le_bytes([v0, v1]);
            if version != WIRE_VERSION {
                return Err(Fault::Version(version));
            }
        }
        if bytes.len() > Self::MAX_ENCODED_LEN {
            return Err(Fault::Malformed(Malformed::TooLong));
        }
        let f = Fields::read(bytes)?;
        if bytes.len() != Self::encoded_len(f.values) {
            return Err(Fault::Malformed(Malformed::Tail { values: f.values }));
        }
        if f.version != WIRE_VERSION {
            return Err(Fault::Version(f.version));
        }
        let x = &f.x[..f.values];
        let non_finite = !f.t.is_finite() || !f.q.is_finite() || x.iter().any(|v| !v.is_finite());
        let invalid = |kind| Err(Fault::Invalid { kind, non_finite });
        let dim = f.dim as usize;
        if dim == 0 || dim > MAX_DIM {
            return invalid(Invalid::Dim(f.dim));
        }
        if !f.values.is_multiple_of(dim) || f.values / dim > MAX_ORDER || f.values == 0 {
            let values = f.values;
            return invalid(Invalid::Orders { values, dim });
        }
        if non_finite {
            return invalid(Invalid::NonFinite { node: f.node });
        }
        let mut s = Sample::zeros(f.node, dim, f.values / dim);
        s.seq = f.seq;
        s.hops = f.hops;
        s.q = f.q;
        s.t = f.t;
        s.stamp_ns = f.stamp.as_ns();
        for (i, v) in x.iter().enumerate() {
            s.x[i / dim][i % dim] = *v;
        }
        Ok(s)
    }

    /// The CDR_LE bytes of `s` as [`NodeState::from_sample`] and [`NodeState::encode`]
    /// give them (the same bytes, padding zero), written into `out` without the heap;
    /// returns their length, [`NodeState::encoded_len`] of the sample's values.
    pub fn encode_sample_into(s: &Sample, out: &mut [u8; Self::MAX_ENCODED_LEN]) -> usize {
        // The padding between fields is not written below: zero, whatever the buffer held.
        out.fill(0);
        out[..4].copy_from_slice(&[0, 1, 0, 0]);
        let mut w = Cursor { at: 0 };
        let stamp = Time::from_ns(s.stamp_ns);
        w.put(out, WIRE_VERSION.to_le_bytes());
        w.put(out, stamp.sec.to_le_bytes());
        w.put(out, stamp.nanosec.to_le_bytes());
        w.put(out, s.node.to_le_bytes());
        w.put(out, s.seq.to_le_bytes());
        w.put(out, [s.hops]);
        w.put(out, s.q.to_le_bytes());
        w.put(out, s.t.to_le_bytes());
        w.put(out, u32::from(s.dim).to_le_bytes());
        w.put(out, (s.dim as u32 * s.orders as u32).to_le_bytes());
        for v in s.flat() {
            w.put(out, v.to_le_bytes());
        }
        HEADER + w.at
    }
}

/// Bytes of the CDR encapsulation header (representation id, options).
const HEADER: usize = 4;

/// Values a `NodeState` no longer than [`NodeState::MAX_ENCODED_LEN`] can carry.
const MAX_VALUES: usize = MAX_DIM * MAX_ORDER;

/// A position in the CDR body (from the end of the header), moved on by each primitive
/// of `N` bytes after the padding that aligns it on `N`, as the `cdr` crate does.
struct Cursor {
    at: usize,
}

impl Cursor {
    /// Where the next primitive of `N` bytes starts in the whole payload, after padding.
    fn align<const N: usize>(&mut self) -> usize {
        self.at = self.at.next_multiple_of(N);
        let start = HEADER + self.at;
        self.at += N;
        start
    }

    /// The next primitive of `N` bytes of `bytes`; [`Malformed::Truncated`] where the
    /// input ends first.
    fn take<const N: usize>(&mut self, bytes: &[u8]) -> Result<[u8; N], Fault> {
        let start = self.align::<N>();
        bytes
            .get(start..start + N)
            .and_then(|b| b.try_into().ok())
            .ok_or(Fault::Malformed(Malformed::Truncated))
    }

    /// Writes the next primitive into `out` (the padding before it left as it is).
    fn put<const N: usize>(&mut self, out: &mut [u8], v: [u8; N]) {
        let start = self.align::<N>();
        out[start..start + N].copy_from_slice(&v);
    }
}

/// The fields of a CDR `NodeState` as read from a payload, before any check of what they
/// hold; `x` in a fixed array (its first `values` entries).
struct Fields {
    version: u16,
    stamp: Time,
    node: u32,
    seq: u64,
    hops: u8,
    q: f64,
    t: f64,
    dim: u32,
    values: usize,
    x: [f64; MAX_VALUES],
}

impl Fields {
    /// Reads the fields in either byte order; `bytes` is at most
    /// [`NodeState::MAX_ENCODED_LEN`] long, so a declared count of values beyond
    /// [`MAX_VALUES`] runs out of input.
    fn read(bytes: &[u8]) -> Result<Fields, Fault> {
        let header = bytes
            .get(..HEADER)
            .ok_or(Fault::Malformed(Malformed::Truncated))?;
        let le = match header[1] {
            0 | 2 => false,
            1 | 3 => true,
            other => return Err(Fault::Malformed(Malformed::Encapsulation(other))),
        };
        let mut r = Cursor { at: 0 };
        macro_rules! read {
            ($t:ty) => {{
                let b = r.take::<{ std::mem::size_of::<$t>() }>(bytes)?;
                if le {
                    <$t>::from_le_bytes(b)
                } else {
                    <$t>::from_be_bytes(b)
                }
            }};
        }
        let version = read!(u16);
        let stamp = Time {
            sec: read!(i32),
            nanosec: read!(u32),
        };
        let (node, seq, hops) = (read!(u32), read!(u64), read!(u8));
        let (q, t, dim) = (read!(f64), read!(f64), read!(u32));
        let values = read!(u32) as usize;
        let mut x = [0.0; MAX_VALUES];
        for slot in x.iter_mut().take(values) {
            *slot = read!(f64);
        }
        if values > MAX_VALUES {
            // More than the longest payload can hold: the input ends inside them.
            return Err(Fault::Malformed(Malformed::Truncated));
        }
        Ok(Fields {
            version,
            stamp,
            node,
            seq,
            hops,
            q,
            t,
            dim,
            values,
            x,
        })
    }
}

/// Why a payload is not a usable `NodeState`, found without the heap; worded only when
/// asked ([`Fault::wire_error`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Fault {
    /// Not the CDR of a `NodeState`.
    Malformed(Malformed),
    /// A `NodeState` of this wire version.
    Version(u16),
    /// Decodes, but holds an impossible shape or a non-finite value; `non_finite` when
    /// any of `t`, `q`, `x` is NaN or infinite, whichever check failed.
    Invalid { kind: Invalid, non_finite: bool },
}

/// Why a payload is not the CDR of a `NodeState`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Malformed {
    /// Longer than any `NodeState`.
    TooLong,
    /// Ends inside a field.
    Truncated,
    /// An encapsulation kind that is not CDR (its second header byte).
    Encapsulation(u8),
    /// Bytes after a message of `values` values.
    Tail { values: usize },
}

/// What makes a decoded `NodeState` unusable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Invalid {
    /// Components per order outside `1..=MAX_DIM`.
    Dim(u32),
    /// A count of values that is not `1..=MAX_ORDER` orders of `dim`.
    Orders { values: usize, dim: usize },
    /// A NaN or infinite value, from `node`.
    NonFinite { node: u32 },
}

impl Fault {
    /// The error, worded, of a payload of `len` bytes.
    pub(crate) fn wire_error(self, len: usize) -> WireError {
        const WHAT: &str = "NodeState";
        match self {
            Fault::Version(got) => WireError::Version { what: WHAT, got },
            Fault::Malformed(m) => WireError::Malformed {
                what: WHAT,
                len,
                reason: match m {
                    Malformed::TooLong => format!(
                        "longer than any NodeState ({} bytes)",
                        NodeState::MAX_ENCODED_LEN
                    ),
                    Malformed::Truncated => "the payload ends inside a field".into(),
                    Malformed::Encapsulation(b) => {
                        format!("encapsulation kind {b} is not CDR (0 to 3)")
                    }
                    Malformed::Tail { values } => format!(
                        "a NodeState of {values} values is {} bytes",
                        NodeState::encoded_len(values)
                    ),
                },
            },
            Fault::Invalid { kind, .. } => WireError::Invalid {
                what: WHAT,
                reason: match kind {
                    Invalid::Dim(dim) => format!("dim {dim} outside 1..={MAX_DIM}"),
                    Invalid::Orders { values, dim } => {
                        format!("{values} values do not form 1..={MAX_ORDER} orders of {dim}")
                    }
                    Invalid::NonFinite { node } => format!("non-finite value from node {node}"),
                },
            },
        }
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
