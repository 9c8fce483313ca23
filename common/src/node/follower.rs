//! One follower's control period, the same in both clocks: the simulator (virtual time)
//! and the agent process (real time) each hold a [`Follower`] per node and call its two
//! phases, [`Follower::read`] (the inbox hands over the live neighbourhood) and
//! [`Follower::step`] (control step, tracking error, summary, divergence check, own-state
//! history). What differs between the drivers is only where samples come from (the
//! simulator's published vector or Zenoh) and what the clock is.

use crate::controllers::Neighbourhood;
use crate::metrics::{AgentSummary, SummaryAccumulator};
use crate::network_report::NodeReport;
use crate::node::inbox::{FateSink, Inbox};
use crate::node::{Node, RxContext};
use crate::sample::{Sample, MAX_DIM, NO_LEADER_PATH};
use crate::scenario::{Scenario, ScenarioError};
use crate::telemetry::StepTelemetry;

/// Magnitude beyond which a state value counts as diverged, as a non-finite one does: the
/// run's norms and RMS figures square it, which overflows f64 beyond about 1.3e154, so
/// every figure of such a run would be infinite.
pub const DIVERGED_BEYOND: f64 = 1e150;

/// A node's state became NaN, infinite or beyond [`DIVERGED_BEYOND`]: the run cannot go
/// on.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("node {node} diverged at t = {t:.4} s (a state not finite or beyond 1e150); try a smaller time.control_dt_s or other gains")]
pub struct Diverged {
    /// Node id.
    pub node: u32,
    /// Scenario time reached by the step that diverged, s.
    pub t: f64,
}

/// A follower node with its receive side and its run summary.
pub struct Follower {
    node: Box<dyn Node>,
    inbox: Inbox,
    acc: SummaryAccumulator,
    /// What the node published last: its state at the time the next step starts.
    published: Sample,
    /// Longest live path from the leader a graph of this size has, in links (N): a
    /// larger estimate is a cycle counting up after its path was lost.
    hop_limit: u8,
    /// The "no live path to the leader" warning, counted.
    path: NodeReport,
    /// Added to the node's sequence numbers: the period a restarted follower joined at.
    seq_offset: u64,
    /// Formation offset `o_i`: the tracking error is `x_i - o_i - x_0`.
    offset: [f64; MAX_DIM],
}

impl Follower {
    /// Follower `id` (1..=N) of `scenario`: node, inbox (netem links, robustness policy)
    /// and summary accumulator, with the initial sample recorded as published.
    pub fn new(scenario: &Scenario, id: u32) -> Result<Follower, ScenarioError> {
        let node = scenario.build_node(id)?;
        let mut inbox = scenario.build_inbox(id)?;
        let mut published = node.sample();
        // Before the first step a node believes the graph of the scenario's start, every
        // link live: its shortest path there (so a start-up is not a lost path) and its
        // q_i of Lemma 3.1 (so the Jacobi iteration starts at its fixed point).
        let graph = scenario.graph();
        published.hops = graph.leader_hops()[id as usize - 1]
            .map_or(NO_LEADER_PATH, |h| h.min(NO_LEADER_PATH as u32 - 1) as u8);
        published.q = graph.lyapunov_q().map_or(0.0, |q| q[id as usize - 1]);
        inbox.record_own(&published);
        let spec = &scenario.spec;
        Ok(Follower {
            node,
            inbox,
            acc: SummaryAccumulator::for_horizon(spec.time.duration_s, spec.metrics.tail_fraction),
            published,
            hop_limit: graph.n().min(NO_LEADER_PATH as usize - 1) as u8,
            path: NodeReport {
                node: id,
                ..NodeReport::default()
            },
            seq_offset: 0,
            offset: scenario.offset(id),
        })
    }

    /// A follower that enters a run under way at period `k` (an agent restarted after a
    /// crash, its plant starting again from the scenario's initial state): it numbers its
    /// samples from `k` on, so that receivers that heard its previous incarnation (whose
    /// sequence numbers never passed the period it reached) take the new ones as newer
    /// instead of stale. The sample it publishes before its first step is its initial
    /// state at the time it joins, `t_s` (s), numbered `k`, so that it is believed too.
    pub fn join_at(&mut self, k: u64, t_s: f64) {
        self.published.seq = self.published.seq - self.seq_offset + k;
        self.published.t = t_s;
        self.seq_offset = k;
    }

    /// Node id, 1..=N.
    pub fn id(&self) -> u32 {
        self.node.id()
    }

    /// The receive side.
    pub fn inbox(&self) -> &Inbox {
        &self.inbox
    }

    /// The receive side, to offer it what the in-neighbours publish.
    pub fn inbox_mut(&mut self) -> &mut Inbox {
        &mut self.inbox
    }

    /// The latest sample this node published (after [`Follower::step`]: its state at the
    /// end of the step), to hand to the transport.
    pub fn published(&self) -> &Sample {
        &self.published
    }

    /// Phase "read" at `now_s` (scenario s): the inbox releases, validates and weighs what
    /// arrived ([`Inbox::refresh`]); `alive` is the senders' liveliness.
    pub fn read(
        &mut self,
        now_s: f64,
        alive: impl Fn(u32) -> bool,
        sink: FateSink,
    ) -> Neighbourhood<'_> {
        self.inbox.refresh(now_s, alive, sink)
    }

    /// Phase "step" of the period starting at `t` (s), `dt` long: the control step on the
    /// neighbourhood of the last read (with the own state delayed as the policy says and
    /// `p_i` on the live links), the tracking error `x_i - o_i - x_0` against `reference`
    /// (the leader's sample at `t`; `o_i` the formation offset, 0 outside a formation),
    /// the summary, the telemetry handed to `on_step` (borrowed: a step record is a few
    /// hundred bytes, not copied), then the new published sample, checked finite and kept
    /// for processing delay. `now_s` is the read's time (s). Allocation-free.
    ///
    /// The step also settles what the node knows of the live digraph from its
    /// in-neighbours alone (THEORY.md 5), both carried in its published sample:
    /// - its live path from the leader, as a bounded distance vector: `hops` is `1 +` the
    ///   least hops its live in-neighbours published ([`Inbox::leader_hops`]); an estimate
    ///   beyond N links means none (nodes on a cycle that lost its path count up by one
    ///   per period and hop until they pass N). It is in the telemetry and counted in
    ///   [`Follower::leader_path`]: steps without a path, and each loss (the warning);
    /// - `p_i = 1 / q_i` of Lemma 3.1 on the live links, by one Jacobi step of
    ///   `(L+B) q = 1` per period ([`Inbox::lyapunov_q`]) from the in-neighbours'
    ///   published `q_j`. `L+B` over the reached nodes is a nonsingular M-matrix, so the
    ///   (asynchronous, delayed) Jacobi iteration converges to Lemma 3.1's `q` (Chazan and
    ///   Miranker's condition holds); it starts at the static graph's `q`. Without a path
    ///   the law keeps its static `p_i` and the node publishes `q = 0` (unused).
    pub fn step(
        &mut self,
        (t, dt): (f64, f64),
        now_s: f64,
        reference: &Sample,
        on_step: impl FnOnce(&StepTelemetry),
    ) -> Result<(), Diverged> {
        self.step_from(t, (t, dt), now_s, reference, on_step)
    }

    /// [`Follower::step`] of the period at `t` whose plant starts at `plant_start_s` (s)
    /// and runs `dt` (s): an agent's step after skipped ticks, whose plant is where the
    /// last executed step left it, before `t`, and runs to the end of the tick's period.
    /// The telemetry and the summary are the tick's, at `t`; the tracking error is the
    /// plant's state against `reference`, which the caller gives at the plant's time
    /// `plant_start_s` (the two at one instant); the published sample's time is the
    /// plant's, `plant_start_s + dt`, and so is a divergence's.
    pub fn step_from(
        &mut self,
        plant_start_s: f64,
        (t, dt): (f64, f64),
        now_s: f64,
        reference: &Sample,
        on_step: impl FnOnce(&StepTelemetry),
    ) -> Result<(), Diverged> {
        let (hops, q, own) = self.receive_context(now_s);
        let rx = rx_context(q, own.as_ref());
        let before = self.published.hops != NO_LEADER_PATH;
        self.path.record_path(hops != NO_LEADER_PATH, before);
        let nbh = self.inbox.neighbourhood();
        let mut tel = self.node.step_rx(plant_start_s, dt, &nbh, &rx);
        tel.t = t;
        tel.leader_hops = hops;
        let dim = tel.dim as usize;
        for c in 0..dim {
            tel.tracking[c] = self.published.x[0][c] - self.offset[c] - reference.x[0][c];
        }
        self.acc
            .record(t, &tel.tracking[..dim], &tel.e[..dim], &tel.u[..dim]);
        on_step(&tel);
        self.published = self.node.sample();
        self.published.hops = hops;
        self.published.q = q;
        self.published.seq += self.seq_offset;
        if !self.published.within(DIVERGED_BEYOND) {
            return Err(Diverged {
                node: self.published.node,
                t: plant_start_s + dt,
            });
        }
        self.inbox.record_own(&self.published);
        Ok(())
    }

    /// What the step at `now_s` reads beside the neighbourhood: the live path's hop count
    /// (`NO_LEADER_PATH` past the graph's size), `q_i` of Lemma 3.1 (0 without a path) and
    /// the own sample under processing delay (see [`Follower::step`]).
    fn receive_context(&mut self, now_s: f64) -> (u8, f64, Option<Sample>) {
        let hops = match self.inbox.leader_hops() {
            h if h > self.hop_limit => NO_LEADER_PATH,
            h => h,
        };
        let q = self.inbox.lyapunov_q();
        let q = if hops != NO_LEADER_PATH && q.is_finite() && q > 0.0 {
            q
        } else {
            0.0
        };
        (hops, q, self.inbox.own_delayed(now_s).copied())
    }

    /// [`crate::node::Node::acceleration_under`] on the neighbourhood of the last read
    /// (with the accelerations [`Inbox::set_acceleration`] put in it) and the receive
    /// context the step at `now_s` will use: one evaluation of the simultaneous NLSR's
    /// fixed-point map ([`crate::sim::NlsrMode::Simultaneous`]). Changes nothing.
    pub fn acceleration_under(&mut self, now_s: f64) -> Option<[f64; MAX_DIM]> {
        let (_, q, own) = self.receive_context(now_s);
        self.node
            .acceleration_under(&self.inbox.neighbourhood(), &rx_context(q, own.as_ref()))
    }

    /// The run's summary so far.
    pub fn summary(&self) -> AgentSummary {
        self.acc.finish(self.node.id())
    }

    /// The "no live path to the leader" record so far (steps without one, losses), with
    /// the inbox's own-history count.
    pub fn leader_path(&self) -> NodeReport {
        NodeReport {
            own_history_short: self.inbox.own_history_short(),
            ..self.path
        }
    }
}

/// What a step reads beside the neighbourhood, from [`Follower::receive_context`]'s
/// `q_i` (0: no live path, the static `p_i` stays) and delayed own sample.
fn rx_context(q: f64, own: Option<&Sample>) -> RxContext<'_> {
    RxContext {
        own,
        p_i: (q > 0.0).then(|| 1.0 / q),
    }
}
