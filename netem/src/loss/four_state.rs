//! tc's 4-state Markov loss model (`loss state p13 p31 p32 p23 p14`; Salsano, Ludovici,
//! Ordine, "Definition of a general and intuitive loss model for packet networks and its
//! implementation in the Netem module in the Linux kernel"; kernel `loss_4state`).

use rand::Rng;

use crate::config::FourStateParams;

/// The chain's states, numbered as in the paper.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum State {
    /// 1: received, in a gap.
    TxGap,
    /// 2: received, inside a burst.
    TxBurst,
    /// 3: lost, inside a burst.
    LostBurst,
    /// 4: isolated loss inside a gap.
    LostGap,
}

/// The chain and its current state (starts in state 1, as tc's).
pub(crate) struct FourState {
    q: FourStateParams,
    state: State,
}

impl FourState {
    /// `q` must hold validated probabilities with `p13 + p14 <= 1` and `p31 + p32 <= 1`.
    pub(crate) fn new(q: FourStateParams) -> Self {
        Self {
            q,
            state: State::TxGap,
        }
    }

    /// Moves the chain one step (one uniform draw, compared with the cumulative transition
    /// probabilities out of the current state, like the kernel) and says whether this
    /// message is lost, i.e. whether the new state is 3 or 4.
    pub(crate) fn lose(&mut self, rng: &mut impl Rng) -> bool {
        let r: f64 = rng.random();
        let q = &self.q;
        self.state = match self.state {
            State::TxGap if r < q.p14 => State::LostGap,
            State::TxGap if r < q.p14 + q.p13 => State::LostBurst,
            State::TxGap => State::TxGap,
            State::TxBurst if r < q.p23 => State::LostBurst,
            State::TxBurst => State::TxBurst,
            State::LostBurst if r < q.p32 => State::TxBurst,
            State::LostBurst if r < q.p32 + q.p31 => State::TxGap,
            State::LostBurst => State::LostBurst,
            State::LostGap => State::TxGap,
        };
        matches!(self.state, State::LostBurst | State::LostGap)
    }
}
