//! The derivative stack one node reports about itself at one instant.
//!
//! Every hop of the data path (plant -> step -> wire -> transport -> netem -> neighbour slot)
//! moves a [`Sample`]. It is `Copy` and fixed-size so that the loop thread never allocates.

/// Largest number of components per derivative order (6 for a 6-DOF vehicle).
pub const MAX_DIM: usize = 6;
/// Largest number of derivative orders carried (x, x', x'', x''' ).
pub const MAX_ORDER: usize = 4;
/// [`Sample::hops`] of a node that knows no live path from the leader.
pub const NO_LEADER_PATH: u8 = u8::MAX;

/// What node `node` knows of itself at scenario time `t`.
///
/// `x[k][c]` is the k-th time derivative of position component `c`:
/// - mechanical agents (chapters 4-5): `dim` = DOF, rows `q`, `q'`, `q''` (rad, rad/s, rad/s^2);
/// - Brunovsky agents of order M (chapter 3): `dim` = 1, rows `x_1 .. x_M` and `x_M'`;
/// - integrators: rows `x`, `x'`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Node id: 0 is the leader, 1..=N the followers.
    pub node: u32,
    /// Sender's sequence number, one per published period, from 0.
    pub seq: u64,
    /// Scenario time the sample refers to, s.
    pub t: f64,
    /// Sender's wall clock when it published, ns since the UNIX epoch (0 in the simulator;
    /// `coop sim --record` stamps its files with scenario time).
    pub stamp_ns: i64,
    /// Components per derivative order (<= [`MAX_DIM`]).
    pub dim: u8,
    /// Derivative orders carried (<= [`MAX_ORDER`]).
    pub orders: u8,
    /// Length of the sender's shortest live path from the leader, in links, as the
    /// sender knows it (THEORY.md 5, "no live path to the leader"): 0 for the leader,
    /// `1 +` the least `hops` of a follower's live in-neighbours, [`NO_LEADER_PATH`] when
    /// it has none. A distance-vector estimate, so every node learns the warning from its
    /// in-neighbours alone; see [`crate::node::follower::Follower::step`].
    pub hops: u8,
    /// The sender's entry `q_i` of the graph Lyapunov vector `q = (L+B)^-1 1` of Lemma 3.1
    /// over the live links, as its Jacobi iteration has it (see
    /// [`crate::node::follower::Follower::step`]); 0 for the leader and for a sender
    /// without a live path (then unused). Dimensionless.
    pub q: f64,
    /// Derivative stack, see the type's doc.
    pub x: [[f64; MAX_DIM]; MAX_ORDER],
}

impl Sample {
    /// An all-zero sample of the given shape; `hops` 0 for the leader (node 0), else
    /// [`NO_LEADER_PATH`] until the node has heard of one.
    pub fn zeros(node: u32, dim: usize, orders: usize) -> Self {
        debug_assert!(dim <= MAX_DIM && orders <= MAX_ORDER);
        Sample {
            node,
            seq: 0,
            t: 0.0,
            stamp_ns: 0,
            dim: dim as u8,
            orders: orders as u8,
            hops: if node == 0 { 0 } else { NO_LEADER_PATH },
            q: 0.0,
            x: [[0.0; MAX_DIM]; MAX_ORDER],
        }
    }

    /// Component `c` of derivative order `k`; 0 outside the carried shape.
    #[inline]
    pub fn get(&self, k: usize, c: usize) -> f64 {
        if k < self.orders as usize && c < self.dim as usize {
            self.x[k][c]
        } else {
            0.0
        }
    }

    /// The carried values, row-major (`k * dim + c`), for encoding.
    pub fn flat(&self) -> impl Iterator<Item = f64> + '_ {
        let dim = self.dim as usize;
        self.x[..self.orders as usize]
            .iter()
            .flat_map(move |row| row[..dim].iter().copied())
    }

    /// True when `q` is finite and every carried value at most `bound` in magnitude (so
    /// finite: NaN compares false). One pass, for the divergence check of every step.
    pub fn within(&self, bound: f64) -> bool {
        let dim = self.dim as usize;
        self.q.is_finite()
            && self.x[..self.orders as usize]
                .iter()
                .all(|row| row[..dim].iter().all(|v| v.abs() <= bound))
    }

    /// True when every carried value (and `q`) is finite.
    pub fn is_finite(&self) -> bool {
        self.within(f64::MAX)
    }
}
