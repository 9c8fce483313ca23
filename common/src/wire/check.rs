//! The checks every receiver applies to a `NodeState` payload from a known sender, in one
//! place: the runtime's subscriber (after its transport checks: key, attachment) and the
//! simulator's inbox (for corrupted messages) both call [`check_state`].

use super::{NodeState, WireError};
use crate::sample::Sample;

/// Why a state payload from a known sender was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StateReject {
    /// Not a CDR `NodeState` (truncated, corrupted, another type).
    Malformed,
    /// A `NodeState` of another wire version ([`super::WIRE_VERSION`]).
    Version,
    /// Decodes, but the shape is impossible (`dim`, number of values), or not the one
    /// the receiver expects on that edge.
    Shape,
    /// `t` or a component of `x` is NaN or infinite.
    NonFinite,
    /// The node id inside the payload is not the sender's.
    NodeMismatch,
}

impl StateReject {
    /// Every reason, in the order of [`StateReject::index`].
    pub const ALL: [StateReject; 5] = [
        StateReject::Malformed,
        StateReject::Version,
        StateReject::Shape,
        StateReject::NonFinite,
        StateReject::NodeMismatch,
    ];

    /// Position in [`StateReject::ALL`], for per-reason counter arrays.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Short snake_case name, for logs, reports and MCAP records.
    pub fn name(self) -> &'static str {
        match self {
            StateReject::Malformed => "malformed",
            StateReject::Version => "wrong_version",
            StateReject::Shape => "bad_shape",
            StateReject::NonFinite => "non_finite",
            StateReject::NodeMismatch => "node_id_mismatch",
        }
    }
}

/// Decodes `bytes` as the state of node `source` on an edge that carries samples of
/// `(dim, orders)`: CDR, wire version, a possible shape and finite values
/// ([`NodeState::decode_sample`]), the node id, then the edge's shape. The error carries
/// the reason and a human-readable detail.
pub fn check_state(
    bytes: &[u8],
    source: u32,
    (dim, orders): (usize, usize),
) -> Result<Sample, (StateReject, String)> {
    let sample = NodeState::decode_sample(bytes).map_err(|e| {
        let reason = match &e {
            WireError::Malformed { .. } => StateReject::Malformed,
            WireError::Version { .. } => StateReject::Version,
            WireError::Invalid { .. } if has_non_finite(bytes) => StateReject::NonFinite,
            WireError::Invalid { .. } => StateReject::Shape,
        };
        (reason, e.to_string())
    })?;
    if sample.node != source {
        return Err((
            StateReject::NodeMismatch,
            format!(
                "payload claims node {} on the key of node {source}",
                sample.node
            ),
        ));
    }
    if (sample.dim as usize, sample.orders as usize) != (dim, orders) {
        return Err((
            StateReject::Shape,
            format!(
                "{} orders of {} components, this edge carries {orders} of {dim}",
                sample.orders, sample.dim
            ),
        ));
    }
    Ok(sample)
}

/// Whether a payload `decode_sample` found invalid carries a NaN or infinite value.
fn has_non_finite(bytes: &[u8]) -> bool {
    cdr::deserialize::<NodeState>(bytes)
        .is_ok_and(|m| !m.t.is_finite() || !m.q.is_finite() || m.x.iter().any(|v| !v.is_finite()))
}
