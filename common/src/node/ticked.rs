//! A follower driven by a real-time ticker, as the agent process runs it, written as a
//! function of what entered each period, so that `coop replay` can run a recorded period
//! again off-line and get the same bits.
//!
//! One executed period (tick `index`) of an agent is: the samples that arrived since the
//! last tick are offered to the inbox at their arrival times ([`TickedFollower::offer`]),
//! the inbox is read at the tick's time `now_s` with the senders' liveliness
//! ([`TickedFollower::read`]), and the node steps over the periods since the last executed
//! tick ([`TickedFollower::step`]; a tick skipped by an overrun lengthens the step). Its
//! inputs are therefore the tick index, `now_s`, the arrivals (sample, wire size, time)
//! and the liveliness of each sender; everything else (initial state, gains, the seeds of
//! the disturbance and of the netem links) follows from the scenario. The agent records
//! exactly those inputs (the `inputs` channel of its MCAP file).

use crate::node::follower::{Diverged, Follower};
use crate::node::inbox::FateSink;
use crate::node::leader::Leader;
use crate::sample::Sample;
use crate::scenario::{Scenario, ScenarioError};
use crate::telemetry::StepTelemetry;

/// Scenario time (s) of the wall-clock instant `wall_ns` (ns since the UNIX epoch) in a
/// run that started at `start_ns`: the agent's time base for its inbox and its steps, and
/// the replay's, so that both compute the same bits.
pub fn scenario_seconds(wall_ns: i64, start_ns: i64) -> f64 {
    (wall_ns - start_ns) as f64 * 1e-9
}

/// A [`Follower`] with the reference replica and period count a ticker-driven loop keeps.
pub struct TickedFollower {
    follower: Follower,
    /// The scenario's reference trajectory, regenerated locally for telemetry only (the
    /// tracking error in the logs); the controller sees `x_0` only through the leader's
    /// messages, and only when pinned.
    reference: Leader,
    /// Control period, s.
    dt: f64,
    /// The period the node's plant has reached: its state is at `plant_period * dt` (0,
    /// or the period it joined at, before its first step; `index + 1` after the step of
    /// tick `index`).
    plant_period: u64,
}

impl TickedFollower {
    /// Follower `id` of `scenario`, before its first tick at period 0.
    pub fn new(scenario: &Scenario, id: u32) -> Result<TickedFollower, ScenarioError> {
        Ok(TickedFollower {
            follower: Follower::new(scenario, id)?,
            reference: scenario.build_leader(),
            dt: scenario.spec.time.control_dt_s,
            plant_period: 0,
        })
    }

    /// Enters a run under way at period `k` (a restarted agent): sequence numbers from
    /// `k` on ([`Follower::join_at`]), the reference advanced to it period by period
    /// (`k = 0`, the run's start: nothing changes).
    pub fn join_at(&mut self, k: u64) {
        self.follower.join_at(k, k as f64 * self.dt);
        self.reference.advance_periods(k, self.dt);
        self.plant_period = k;
    }

    /// The period tick `index` executes in a run of `steps` periods: its own, or, for a
    /// tick past the horizon while the plant has not reached it (overruns skipped the last
    /// ticks), the last one, `steps - 1`, whose step ([`TickedFollower::step`]) carries the
    /// plant over the skipped periods to the horizon. `None` once the plant is there: the
    /// run is complete.
    pub fn period_at(&self, index: u64, steps: u64) -> Option<u64> {
        (self.plant_period < steps).then(|| index.min(steps - 1))
    }

    /// Scenario time the plant has reached, s (`plant_period` periods).
    pub fn plant_time(&self) -> f64 {
        self.plant_period as f64 * self.dt
    }

    /// The follower (inbox, published sample, summary).
    pub fn follower(&self) -> &Follower {
        &self.follower
    }

    /// The follower, mutably (to close its inbox at the end).
    pub fn follower_mut(&mut self) -> &mut Follower {
        &mut self.follower
    }

    /// Offers a sample of `sample.node` that arrived at `at_s` (scenario s), `bytes` long
    /// on the wire, to its edge ([`crate::node::inbox::Inbox::offer`]). Allocation-free.
    pub fn offer(&mut self, sample: &Sample, bytes: u32, at_s: f64, sink: FateSink) {
        let _ = self
            .follower
            .inbox_mut()
            .offer(sample.node, sample, bytes as usize, at_s, sink);
    }

    /// Phase "read" at `now_s` (scenario s), `alive` the senders' liveliness
    /// ([`Follower::read`]).
    pub fn read(&mut self, now_s: f64, alive: impl Fn(u32) -> bool, sink: FateSink) {
        let _ = self.follower.read(now_s, alive, sink);
    }

    /// Phase "step" of tick `index` (read at `now_s`): the control step of the tick at
    /// `index dt` (its telemetry there), whose plant runs from where the last executed
    /// step left it to the end of the tick's period, `(index + 1) dt`: over the ticks
    /// skipped since (at least one period), so that the published sample's time is the
    /// plant's, not ahead by the skipped periods ([`Follower::step_from`]). The tracking
    /// error is the plant's state against the reference at the plant's time, stepped to
    /// it period by period ([`Leader::catch_up`]). Allocation-free.
    pub fn step(
        &mut self,
        index: u64,
        now_s: f64,
        on_step: impl FnOnce(&StepTelemetry),
    ) -> Result<(), Diverged> {
        let dt = self.dt;
        let t = index as f64 * dt;
        let start = self.plant_period.min(index);
        // The reference where the plant is: the tracking error compares the two at one
        // instant (the tick's own time after no skip).
        self.reference.catch_up(start, dt);
        let plant_dt = (index + 1 - start) as f64 * dt;
        self.plant_period = index + 1;
        self.follower.step_from(
            start as f64 * dt,
            (t, plant_dt),
            now_s,
            &self.reference.sample(),
            on_step,
        )
    }
}
