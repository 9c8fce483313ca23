//! A follower node: its plant (true parameters), its controller (nominal parameters and
//! adaptive state) and its disturbance, stepped once per control period. The simulator
//! and the agent process drive the same [`Node`]s; the leader is a [`leader::Leader`].

pub mod brunovsky;
pub mod follower;
pub mod inbox;
pub mod leader;
pub mod mechanical;
pub mod ticked;

use crate::controllers::Neighbourhood;
use crate::sample::{Sample, MAX_DIM};
use crate::telemetry::StepTelemetry;

/// One follower, advanced one control period at a time.
pub trait Node: Send {
    /// Node id, 1..=N.
    fn id(&self) -> u32;

    /// What this node publishes about itself now: its state at the time reached by the
    /// last step, with the highest derivative evaluated under the control held over it.
    fn sample(&self) -> Sample;

    /// Phase "step": runs the controller on the neighbourhood received for scenario time
    /// `t` (s), holds the control over `dt` (s) while integrating the plant, tunes the
    /// NN, and reports what it did. Allocation-free.
    fn step(&mut self, t: f64, dt: f64, nbh: &Neighbourhood) -> StepTelemetry;

    /// [`Node::step`] with what the receive side adds ([`inbox::Inbox`], THEORY.md 5-6):
    /// the own state as old as the neighbours' (processing delay) and `p_i` of Lemma 3.1
    /// on the live links. With `RxContext::default()` it is [`Node::step`] exactly. Laws
    /// that use neither ignore `rx`. Allocation-free.
    fn step_rx(&mut self, t: f64, dt: f64, nbh: &Neighbourhood, rx: &RxContext) -> StepTelemetry {
        let _ = rx;
        self.step(t, dt, nbh)
    }

    /// The plant's acceleration now, at the start of the next step, under the control
    /// the law would apply with `nbh` and `rx` and the disturbance that step will draw,
    /// without changing the node (no tuning, no integration, no draw). Over all nodes its
    /// fixed point is the simultaneous solution of the algebraic loop of the NLSR (5.8),
    /// whose `q_di''` holds the neighbours' accelerations (THEORY.md 4). `None` for laws
    /// that do not read the neighbours' accelerations (chapter 3, consensus), where there
    /// is no loop.
    fn acceleration_under(
        &mut self,
        nbh: &Neighbourhood,
        rx: &RxContext,
    ) -> Option<[f64; MAX_DIM]> {
        let _ = (nbh, rx);
        None
    }
}

/// What a follower's receive side hands to a step beyond the [`Neighbourhood`].
#[derive(Clone, Copy, Debug, Default)]
pub struct RxContext<'a> {
    /// Processing delay (THEORY.md 6): the node's own published sample as old as its
    /// neighbours' ([`inbox::Inbox::own_delayed`]), read by the law in place of the
    /// current state, so that it forms `x_j(t - tau) - x_i(t - tau)` in (3.5) and (5.3).
    /// `None`: the current state.
    pub own: Option<&'a Sample>,
    /// `p_i` of Lemma 3.1 formed over the live links (the follower's Jacobi estimate,
    /// [`follower::Follower::step`]), for the tuning laws (3.31-3.32), while the node has
    /// a live path to the leader. `None`: the static value of the graph.
    pub p_i: Option<f64>,
}
