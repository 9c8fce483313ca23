//! The checks every receiver applies to a `NodeState` payload from a known sender, in one
//! place: the runtime's subscriber (after its transport checks: key, attachment) and the
//! simulator's and the agent's inbox (for corrupted messages, without the heap:
//! [`check_state_reason`]) give the same verdict on the same bytes; both refuse a
//! sequence number from beyond the receiver's clock with [`check_seq`].

use super::node_state::Fault;
use super::NodeState;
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
    /// The sequence number is beyond the receiver's [`seq_horizon`]: a sample from a
    /// period the sender cannot have reached yet (forged, from another run of the same
    /// scenario, or from a host whose clock is over [`SEQ_LEAD_S`] fast). Kept, it would
    /// make every genuine sample after it look stale.
    Ahead,
    /// Well-formed and finite, but not a sample a sender can have published: a carried
    /// state value larger in magnitude than the scenario's `robustness.max_abs_state`
    /// ([`check_magnitude`]: outside any state the plant reaches), a time `t` its
    /// sequence number and the receiver's clock rule out ([`check_time`]), or a negative
    /// `q` of Lemma 3.1 ([`check_state`]). What a flipped
    /// exponent bit decodes to, or a broken sender: used, it would drive the law as if
    /// the neighbour were there, or extrapolate over an age it never had.
    Implausible,
}

impl StateReject {
    /// Every reason, in the order of [`StateReject::index`].
    pub const ALL: [StateReject; 7] = [
        StateReject::Malformed,
        StateReject::Version,
        StateReject::Shape,
        StateReject::NonFinite,
        StateReject::NodeMismatch,
        StateReject::Ahead,
        StateReject::Implausible,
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
            StateReject::Ahead => "ahead_of_clock",
            StateReject::Implausible => "implausible",
        }
    }
}

/// How far ahead of a receiver's own clock a sender's sequence number may run, s of
/// scenario time. Every process ticks period `k` at `t0 + k dt` from the announced `t0`,
/// and a receiver judges a sample by its arrival on its wall clock, so a genuine sample is
/// at most a period or two ahead; this leaves room for host clocks that disagree by up to
/// a second. (A receiver's wall clock stepped back by S > 1 s during a run, rather than
/// slewed, makes it refuse genuine samples for about S - 1 s.) It is
/// also how long one sample numbered just inside it (forged, say) makes the sender's
/// genuine ones look stale.
pub const SEQ_LEAD_S: f64 = 1.0;

/// The highest sequence number (as `f64`) that a receiver at scenario time `now_s` (s),
/// in a run of period `period_s` (s), believes any sender can have published: the
/// sender's period at `now_s + SEQ_LEAD_S`, plus two (a sample carries the number of the
/// period after the one it ends, and the lead may be shorter than a period). Before
/// t = 0 it is that of t = 0: senders publish their first sample (seq 0) ahead of the
/// start, a launch of many agents more than a second ahead.
pub fn seq_horizon(now_s: f64, period_s: f64) -> f64 {
    (now_s.max(0.0) + SEQ_LEAD_S) / period_s + 2.0
}

/// Refuses sequence number `seq` past `horizon` ([`seq_horizon`]) as
/// [`StateReject::Ahead`]. A NaN horizon (no clock yet) refuses nothing.
pub fn check_seq(seq: u64, horizon: f64) -> Result<(), StateReject> {
    if seq as f64 > horizon {
        Err(StateReject::Ahead)
    } else {
        Ok(())
    }
}

/// Refuses `sample` as [`StateReject::Implausible`] when a carried state value (any
/// order) is larger in magnitude than `max_abs` (`robustness.max_abs_state`, in the
/// state's own units: rad, rad/s, ... for an arm). An infinite `max_abs` (no bound set)
/// refuses nothing. Allocation-free: the inbox calls it on the loop thread.
pub fn check_magnitude(sample: &Sample, max_abs: f64) -> Result<(), StateReject> {
    if max_abs.is_finite() && sample.flat().any(|v| v.abs() > max_abs) {
        Err(StateReject::Implausible)
    } else {
        Ok(())
    }
}

/// Refuses a sample's time `t` (s) as [`StateReject::Implausible`] when its sender cannot
/// have stamped it: more than [`SEQ_LEAD_S`] before the period its sequence number `seq`
/// follows (a node stamps the sample of its `k`-th step with `t >= k period`: one number
/// per step, and a skipped tick advances `t` by more than a period; the lead covers a
/// process whose wall and monotonic clocks disagreed when it joined a run under way, and
/// the rounding of a long run), or past what a receiver at `now_s` believes any sender
/// has reached ([`seq_horizon`] in time). Kept, a corrupted `t` (an exponent bit: 12 s
/// becomes 7e-19 s) gives the sample an age (`now - t`) it never had, and a law that
/// extrapolates over it diverges.
pub fn check_time(t: f64, seq: u64, now_s: f64, period_s: f64) -> Result<(), StateReject> {
    let earliest = (seq as f64 - 1.0) * period_s - SEQ_LEAD_S;
    // seq_horizon(now_s, period_s) * period_s, without its division: once per store.
    let latest = now_s.max(0.0) + SEQ_LEAD_S + 2.0 * period_s;
    // Written so that NaN fails.
    if t >= earliest && t <= latest {
        Ok(())
    } else {
        Err(StateReject::Implausible)
    }
}

/// Decodes `bytes` as the state of node `source` on an edge that carries samples of
/// `(dim, orders)`: CDR, wire version, a possible shape and finite values
/// ([`NodeState::decode_sample`]), the node id, then the edge's shape. The error carries
/// the reason and a human-readable detail.
pub fn check_state(
    bytes: &[u8],
    source: u32,
    shape: (usize, usize),
) -> Result<Sample, (StateReject, String)> {
    verdict(bytes, source, shape).map_err(|r| (r.reason(), r.detail(bytes.len())))
}

/// [`check_state`]'s verdict without its detail, and without the heap: what the real-time
/// loop runs on a sample netem corrupted (its inbox), the same reason for the same bytes.
pub fn check_state_reason(
    bytes: &[u8],
    source: u32,
    shape: (usize, usize),
) -> Result<Sample, StateReject> {
    verdict(bytes, source, shape).map_err(|r| r.reason())
}

/// Why [`verdict`] refused a payload, before it is worded.
enum Refusal {
    /// Not a usable `NodeState` at all.
    Wire(Fault),
    /// The node id inside it (`claimed`) is not the sender's.
    NodeMismatch { claimed: u32, source: u32 },
    /// `(orders, dim)` of the payload, `(dim, orders)` of the edge.
    Shape { got: (u8, u8), edge: (usize, usize) },
    /// A negative `q` of Lemma 3.1.
    NegativeQ(f64),
}

impl Refusal {
    fn reason(&self) -> StateReject {
        match self {
            Refusal::Wire(Fault::Malformed(_)) => StateReject::Malformed,
            Refusal::Wire(Fault::Version(_)) => StateReject::Version,
            Refusal::Wire(Fault::Invalid { non_finite, .. }) => {
                if *non_finite {
                    StateReject::NonFinite
                } else {
                    StateReject::Shape
                }
            }
            Refusal::NodeMismatch { .. } => StateReject::NodeMismatch,
            Refusal::Shape { .. } => StateReject::Shape,
            Refusal::NegativeQ(_) => StateReject::Implausible,
        }
    }

    /// The human-readable detail, for a payload of `len` bytes.
    fn detail(&self, len: usize) -> String {
        match *self {
            Refusal::Wire(f) => f.wire_error(len).to_string(),
            Refusal::NodeMismatch { claimed, source } => {
                format!("payload claims node {claimed} on the key of node {source}")
            }
            Refusal::Shape {
                got: (orders, dim),
                edge: (edge_dim, edge_orders),
            } => format!(
                "{orders} orders of {dim} components, this edge carries {edge_orders} of {edge_dim}"
            ),
            Refusal::NegativeQ(q) => {
                format!("q = {q} is negative; Lemma 3.1's q is positive (0: no path)")
            }
        }
    }
}

/// The checks of [`check_state`], in its order, without the heap.
fn verdict(bytes: &[u8], source: u32, (dim, orders): (usize, usize)) -> Result<Sample, Refusal> {
    let sample = NodeState::parse(bytes).map_err(Refusal::Wire)?;
    if sample.node != source {
        return Err(Refusal::NodeMismatch {
            claimed: sample.node,
            source,
        });
    }
    if (sample.dim as usize, sample.orders as usize) != (dim, orders) {
        return Err(Refusal::Shape {
            got: (sample.orders, sample.dim),
            edge: (dim, orders),
        });
    }
    // Lemma 3.1's q = (L+B)^-1 1 is positive, and a node without a path publishes 0. A
    // negative q_j could cancel the 1 of the receiver's Jacobi step (1 + a_ij q_j ~ 0)
    // and make its p_i = 1/q_i, which scales the tuning laws (3.31-3.32), unbounded;
    // with every q_j >= 0, p_i <= d_i + b_i.
    if sample.q < 0.0 {
        return Err(Refusal::NegativeQ(sample.q));
    }
    Ok(sample)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_time_the_sender_cannot_have_stamped_is_implausible() {
        // Sample 3000 of a 1 kHz run (t = 3 s), received at 3.02 s.
        let ok = |t| check_time(t, 3000, 3.02, 1e-3);
        assert_eq!(ok(3.0), Ok(()));
        assert_eq!(ok(3.5), Ok(()), "skipped ticks: t ahead of seq");
        assert_eq!(
            ok(2.0),
            Ok(()),
            "the lead below: clocks that disagreed at a join"
        );
        assert_eq!(ok(1.998), Err(StateReject::Implausible));
        assert_eq!(ok(3.0 * 2f64.powi(-64)), Err(StateReject::Implausible));
        assert_eq!(ok(4.0215), Ok(()), "within the clock's lead");
        assert_eq!(ok(4.0225), Err(StateReject::Implausible));
        assert_eq!(ok(f64::NAN), Err(StateReject::Implausible));
        // The first sample (seq 0, t = 0) before the start.
        assert_eq!(check_time(0.0, 0, -2.0, 1e-3), Ok(()));
    }

    #[test]
    fn a_state_beyond_the_bound_is_implausible() {
        let mut s = Sample::zeros(2, 2, 3);
        s.x[2][1] = -120.0;
        assert_eq!(check_magnitude(&s, 120.0), Ok(()));
        assert_eq!(check_magnitude(&s, 119.9), Err(StateReject::Implausible));
        assert_eq!(check_magnitude(&s, f64::INFINITY), Ok(()));
        // Values outside the carried shape are not the state.
        s.x[3][0] = 1e300;
        assert_eq!(check_magnitude(&s, 120.0), Ok(()));
    }

    /// A negative `q` would let a sender cancel the 1 of the receiver's Jacobi step of
    /// Lemma 3.1 and blow up its `p_i`: refused, where 0 (no path) and any positive
    /// value pass.
    #[test]
    fn a_negative_lyapunov_q_is_implausible() {
        let mut s = Sample::zeros(2, 2, 3);
        let check = |s: &Sample| {
            check_state(&NodeState::from_sample(s).encode(), 2, (2, 3)).map_err(|(r, _)| r)
        };
        for q in [0.0, 1e-300, 2.5, 1e300] {
            s.q = q;
            assert_eq!(check(&s), Ok(s), "q = {q}");
        }
        for q in [-0.25, -1e-300] {
            s.q = q;
            assert_eq!(check(&s), Err(StateReject::Implausible), "q = {q}");
        }
    }

    #[test]
    fn the_horizon_is_the_period_a_second_ahead_plus_two() {
        // 1 kHz at t = 3 s: a sender is believed up to period 4002.
        let h = seq_horizon(3.0, 1e-3);
        assert!((h - 4002.0).abs() < 1e-6, "{h}");
        assert_eq!(check_seq(4002, h), Ok(()));
        assert_eq!(check_seq(4003, h), Err(StateReject::Ahead));
        // Before t = 0 (a first sample sent early): as at t = 0.
        assert_eq!(check_seq(1002, seq_horizon(-5.0, 1e-3)), Ok(()));
        assert_eq!(
            check_seq(1003, seq_horizon(-5.0, 1e-3)),
            Err(StateReject::Ahead)
        );
        // A period longer than the lead still allows two periods.
        assert_eq!(check_seq(2, seq_horizon(0.0, 5.0)), Ok(()));
        // No clock yet: nothing is refused.
        assert_eq!(check_seq(u64::MAX, f64::NAN), Ok(()));
    }
}
