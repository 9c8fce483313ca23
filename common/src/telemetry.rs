//! What one control step reports about itself, for logging and metrics.
//!
//! A [`StepTelemetry`] is `Copy` and fixed-size so that the loop thread can hand it to the
//! recorder through a bounded queue without allocating.

use crate::sample::{MAX_DIM, NO_LEADER_PATH};

/// Largest plant state carried in telemetry (q and p of a 6-DOF system).
pub const MAX_STATE: usize = 2 * MAX_DIM;

/// One control step of one node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepTelemetry {
    /// Node id (1..=N).
    pub node: u32,
    /// Scenario time at the start of the step, s.
    pub t: f64,
    /// Number of position components in `u`, `e`, `r`, `tracking` (<= [`MAX_DIM`]).
    pub dim: u8,
    /// Control input applied over the step (N m, N, or model units).
    pub u: [f64; MAX_DIM],
    /// Position part of the local synchronisation error: Eq. (5.3) `e_i` for PCH agents,
    /// Eq. (3.5) `e_{i,1}` for Brunovsky agents.
    pub e: [f64; MAX_DIM],
    /// Sliding error (3.8) or IP-filtered error `r = g^T Z dH~/dx~` (4.17).
    pub r: [f64; MAX_DIM],
    /// Position part of `x_i - o_i - x_0` (`o_i` the formation offset, 0 outside a
    /// formation) when the leader's state is known to the node (the simulator always
    /// knows it; an agent knows it when pinned), else NaN.
    pub tracking: [f64; MAX_DIM],
    /// Frobenius norms of the NN weight matrices (`W_f`, `W_g` in chapter 3; `W` and 0 in
    /// chapters 4-5; 0 where the controller has no NN).
    pub nn_norms: [f64; 2],
    /// Chapter-3 indicator `I_i` of Eq. (3.26) (1 or 0); NaN for other controllers.
    pub indicator: f64,
    /// The node's live path from the leader at this step, in links
    /// ([`crate::sample::Sample::hops`]; [`NO_LEADER_PATH`]: none, the warning).
    pub leader_hops: u8,
    /// Number of plant state values in `state`.
    pub state_len: u8,
    /// Plant state at the start of the step (model coordinates, see the model's doc).
    pub state: [f64; MAX_STATE],
}

impl StepTelemetry {
    /// A zeroed record for `node` with `dim` position components.
    pub fn new(node: u32, dim: usize, state_len: usize) -> Self {
        StepTelemetry {
            node,
            t: 0.0,
            dim: dim as u8,
            u: [0.0; MAX_DIM],
            e: [0.0; MAX_DIM],
            r: [0.0; MAX_DIM],
            tracking: [f64::NAN; MAX_DIM],
            nn_norms: [0.0; 2],
            indicator: f64::NAN,
            leader_hops: NO_LEADER_PATH,
            state_len: state_len as u8,
            state: [0.0; MAX_STATE],
        }
    }
}
