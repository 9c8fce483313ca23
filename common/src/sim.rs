//! The in-process, virtual-time simulator: the same nodes, controllers and data path as
//! the distributed runtime, with a virtual clock and an in-process transport, stepping
//! every follower once per control period. Deterministic: the same scenario (and seed)
//! gives the same result bit for bit.
//!
//! Sampled coupling, as in the runtime: at step k every node sees the samples its
//! in-neighbours published at the end of step k-1, i.e. their states at `t_k` with the
//! accelerations evaluated under their previous controls (one period old). This breaks
//! the algebraic loop of (5.8) the way the distributed runtime does (THEORY.md 4).
//!
//! Every follower receives through its [`Inbox`] (THEORY.md 5): each published sample is
//! offered at its publish time to the inbox of every out-edge (through a netem link when
//! the scenario has a `[netem]` section), and before each step every inbox is refreshed at
//! the step's time, giving the [`crate::controllers::Neighbourhood`] over the live links.
//! Whether a follower still has a live path to the leader, and its `p_i` of Lemma 3.1 on
//! the live links, are each follower's own estimates from what its in-neighbours publish,
//! as in the runtime ([`Follower::step`]); the path is counted in the [`NetworkReport`].
//! On perfect links with the default `[robustness]` the inbox hands over
//! exactly what was published, so a run is bit-identical to one without the receive side.

use crate::metrics::RunSummary;
use crate::network_report::{EdgeReport, NetworkReport};
use crate::node::follower::{Diverged, Follower};
use crate::node::inbox::FateEvent;
use crate::sample::Sample;
use crate::scenario::Scenario;
use crate::telemetry::StepTelemetry;
use crate::wire::NodeState;
use serde::Serialize;

/// How far past a step's time the inboxes are read, s: a release due exactly at the step
/// (a delay that is a multiple of the period) must not slip a period on rounding.
const READ_SLACK_S: f64 = 1e-9;

/// A run's summary and what the network did in it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SimReport {
    /// The per-agent summary, as [`run`] returns it (flattened into the JSON).
    #[serde(flatten)]
    pub summary: RunSummary,
    /// Every edge's sample fates and every follower's leader-path record.
    pub network: NetworkReport,
}

/// What a caller may watch while the simulation runs (CSV or MCAP writers, tests).
pub trait SimObserver {
    /// After each node's step, with `tracking` filled in from the leader.
    fn on_step(&mut self, _tel: &StepTelemetry) {}
    /// Every sample published (followers after each step, the leader each period).
    fn on_sample(&mut self, _s: &Sample) {}
    /// Every sample's fate on every edge (netem verdicts, used, superseded, ...), as the
    /// inboxes decide them.
    fn on_fate(&mut self, _ev: &FateEvent) {}
}

/// An observer that watches nothing.
pub struct NoObserver;
impl SimObserver for NoObserver {}

/// Why a simulation stopped early.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// A scenario problem found while building nodes.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// A node's state became NaN or infinite.
    #[error(transparent)]
    Diverged(#[from] Diverged),
}

struct Driven {
    follower: Follower,
    /// Sources of the in-edges (0: the leader's pin), to offer them what they publish.
    sources: Vec<u32>,
}

/// Offers every follower the samples its in-edges' sources published at `now_s` (the
/// latest sample of follower j, `leader` for the pin), `bytes[j]` long on the wire.
fn offer_all(
    followers: &mut [Driven],
    leader: &Sample,
    bytes: &[usize],
    now_s: f64,
    observer: &mut dyn SimObserver,
) {
    for i in 0..followers.len() {
        for k in 0..followers[i].sources.len() {
            let j = followers[i].sources[k];
            let s = if j == 0 {
                *leader
            } else {
                *followers[j as usize - 1].follower.published()
            };
            let _ = followers[i].follower.inbox_mut().offer(
                j,
                s,
                bytes[j as usize],
                now_s,
                &mut |ev| observer.on_fate(ev),
            );
        }
    }
}

/// Runs `scenario` to its horizon.
pub fn run(scenario: &Scenario, observer: &mut dyn SimObserver) -> Result<RunSummary, SimError> {
    run_report(scenario, observer).map(|r| r.summary)
}

/// Runs `scenario` to its horizon and reports what the network did as well.
pub fn run_report(
    scenario: &Scenario,
    observer: &mut dyn SimObserver,
) -> Result<SimReport, SimError> {
    let spec = &scenario.spec;
    let graph = scenario.graph();
    let dt = spec.time.control_dt_s;
    let mut leader = scenario.build_leader();
    let mut followers = (1..=graph.n() as u32)
        .map(|i| {
            let follower = Follower::new(scenario, i)?;
            let inbox = follower.inbox();
            let sources = inbox
                .leader()
                .into_iter()
                .chain(inbox.edges())
                .map(|e| e.source())
                .collect();
            Ok(Driven { follower, sources })
        })
        .collect::<Result<Vec<_>, SimError>>()?;
    let mut leader_sample = leader.sample();
    observer.on_sample(&leader_sample);
    for d in &followers {
        observer.on_sample(d.follower.published());
    }
    // Wire sizes (netem's byte rate and corruption), by node id: shapes never change.
    let bytes: Vec<usize> = std::iter::once(&leader_sample)
        .chain(followers.iter().map(|d| d.follower.published()))
        .map(|s| NodeState::from_sample(s).encode().len())
        .collect();
    offer_all(&mut followers, &leader_sample, &bytes, 0.0, observer);

    for k in 0..scenario.steps() {
        let t = k as f64 * dt;
        let now_s = t + READ_SLACK_S;
        // Phase "read": every inbox at once, then every step.
        for d in followers.iter_mut() {
            let _ = d
                .follower
                .read(now_s, |_| true, &mut |ev| observer.on_fate(ev));
        }
        for d in followers.iter_mut() {
            d.follower
                .step((t, dt), now_s, &leader_sample, |tel| observer.on_step(tel))?;
        }
        for d in &followers {
            observer.on_sample(d.follower.published());
        }
        leader.advance(dt);
        leader_sample = leader.sample();
        observer.on_sample(&leader_sample);
        let published_s = (k + 1) as f64 * dt;
        offer_all(
            &mut followers,
            &leader_sample,
            &bytes,
            published_s,
            observer,
        );
    }
    let end_s = scenario.steps() as f64 * dt + READ_SLACK_S;
    for d in &mut followers {
        d.follower
            .inbox_mut()
            .finish(end_s, &mut |ev| observer.on_fate(ev));
    }
    let network = NetworkReport {
        edges: followers
            .iter()
            .flat_map(|d| {
                let inbox = d.follower.inbox();
                let to = inbox.node();
                inbox
                    .leader()
                    .into_iter()
                    .chain(inbox.edges())
                    .map(move |e| EdgeReport::of(to, e))
            })
            .collect(),
        nodes: followers.iter().map(|d| d.follower.leader_path()).collect(),
    };
    Ok(SimReport {
        summary: RunSummary {
            scenario: spec.name.clone(),
            duration_s: spec.time.duration_s,
            agents: followers.iter().map(|d| d.follower.summary()).collect(),
        },
        network,
    })
}
