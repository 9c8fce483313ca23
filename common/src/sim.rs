//! The in-process, virtual-time simulator: the same nodes, controllers and data path as
//! the distributed runtime, with a virtual clock and an in-process transport, stepping
//! every follower once per control period. Deterministic: the same scenario (and seed)
//! gives the same result bit for bit.
//!
//! Sampled coupling, as in the runtime: at step k every node sees the samples its
//! in-neighbours published at the end of step k-1, i.e. their states at `t_k` with the
//! accelerations evaluated under their previous controls (one period old). This breaks
//! the algebraic loop of (5.8) the way the distributed runtime does (THEORY.md 4).
//! [`NlsrMode::Simultaneous`] solves the loop instead: at every step the accelerations
//! every node's `q_di''` reads are iterated to the fixed point where each equals the
//! acceleration its node gets under the control it then applies.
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
use crate::sample::{Sample, MAX_DIM};
use crate::scenario::Scenario;
use crate::telemetry::StepTelemetry;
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
    /// With [`NlsrMode::Simultaneous`], how the fixed points were found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nlsr: Option<NlsrReport>,
}

/// How the neighbours' accelerations in the NLSR (5.8) are formed (THEORY.md 4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NlsrMode {
    /// The latest published ones, one period old: what the distributed runtime does.
    #[default]
    Sampled,
    /// The simultaneous solution of the algebraic loop at each step, by fixed-point
    /// iteration over every node's [`Follower::acceleration_under`] from the published
    /// accelerations, to [`NLSR_TOLERANCE`]. Needs every node under a PCH law, perfect
    /// links (no `[netem]`) and no processing delay: it solves the loop at one instant.
    Simultaneous,
}

/// Convergence test of [`NlsrMode::Simultaneous`]: the largest change of an acceleration
/// over one iteration at most this times `1 + ` the largest acceleration.
pub const NLSR_TOLERANCE: f64 = 1e-12;

/// Iterations after which [`NlsrMode::Simultaneous`] gives up at a step.
pub const NLSR_MAX_ITERATIONS: u32 = 500;

/// What solving the NLSR's algebraic loop took over a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NlsrReport {
    /// Steps solved.
    pub steps: u64,
    /// Mean fixed-point iterations per step.
    pub mean_iterations: f64,
    /// Most iterations a step took.
    pub max_iterations: u32,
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
    /// A node's state became NaN, infinite or beyond
    /// [`crate::node::follower::DIVERGED_BEYOND`].
    #[error(transparent)]
    Diverged(#[from] Diverged),
    /// [`NlsrMode::Simultaneous`] cannot run this scenario (bad input: a law without the
    /// loop, `[netem]`, processing delay).
    #[error("simultaneous NLSR: {0}")]
    NlsrRefused(String),
    /// [`NlsrMode::Simultaneous`] found no fixed point at a step.
    #[error("simultaneous NLSR: {0}")]
    Nlsr(String),
}

struct Driven {
    follower: Follower,
    /// Sources of the in-edges (0: the leader's pin), to offer them what they publish.
    sources: Vec<u32>,
}

/// Offers every follower the samples its in-edges' sources published at `now_s` (the
/// latest sample of follower j, `leader` for the pin), `bytes` long on the wire (every node's),
/// borrowed from where they were published: the inbox copies what it keeps.
fn offer_all(
    followers: &mut [Driven],
    leader: &Sample,
    bytes: usize,
    now_s: f64,
    observer: &mut dyn SimObserver,
) {
    for i in 0..followers.len() {
        for k in 0..followers[i].sources.len() {
            let j = followers[i].sources[k];
            // No self-loops (the graph refuses them): a follower never hears itself.
            let (to, s) = match j {
                0 => (&mut followers[i], leader),
                j => {
                    let (to, from) = pair_mut(followers, i, j as usize - 1);
                    (to, from.follower.published())
                }
            };
            let _ = to
                .follower
                .inbox_mut()
                .offer(j, s, bytes, now_s, &mut |ev| observer.on_fate(ev));
        }
    }
}

/// `v[i]` mutably beside `v[j]`, for `i != j`.
fn pair_mut<T>(v: &mut [T], i: usize, j: usize) -> (&mut T, &T) {
    debug_assert_ne!(i, j);
    if i < j {
        let (head, tail) = v.split_at_mut(j);
        (&mut head[i], &tail[0])
    } else {
        let (head, tail) = v.split_at_mut(i);
        (&mut tail[0], &head[j])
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
    run_report_with(scenario, NlsrMode::Sampled, observer)
}

/// Puts follower `j`'s acceleration `acc[j - 1]` into every inbox that hears `j`.
fn hand_over(followers: &mut [Driven], acc: &[[f64; MAX_DIM]]) {
    for d in followers.iter_mut() {
        for &j in d.sources.iter().filter(|&&j| j != 0) {
            d.follower
                .inbox_mut()
                .set_acceleration(j, &acc[j as usize - 1]);
        }
    }
}

/// Iterates the accelerations every follower's NLSR reads to the fixed point of
/// [`Follower::acceleration_under`] at `now_s` and leaves them in the inboxes; `acc` and
/// `next` are scratch, one entry per follower. Returns the iterations taken.
fn solve_nlsr(
    followers: &mut [Driven],
    now_s: f64,
    (acc, next): (&mut [[f64; MAX_DIM]], &mut [[f64; MAX_DIM]]),
) -> Result<u32, SimError> {
    for (a, d) in acc.iter_mut().zip(followers.iter()) {
        *a = d.follower.published().x[2];
    }
    for iteration in 1..=NLSR_MAX_ITERATIONS {
        hand_over(followers, acc);
        let (mut change, mut scale) = (0.0f64, 0.0f64);
        for (d, n) in followers.iter_mut().zip(next.iter_mut()) {
            *n = d.follower.acceleration_under(now_s).ok_or_else(|| {
                SimError::NlsrRefused(format!(
                    "node {}'s law does not read its neighbours' accelerations (only the \
                     PCH laws of chapters 4-5 have the algebraic loop)",
                    d.follower.id()
                ))
            })?;
        }
        for (a, n) in acc.iter().zip(next.iter()) {
            for (x, y) in a.iter().zip(n) {
                change = change.max((x - y).abs());
                scale = scale.max(y.abs());
            }
        }
        acc.copy_from_slice(next);
        if change <= NLSR_TOLERANCE * (1.0 + scale) {
            hand_over(followers, acc);
            return Ok(iteration);
        }
        if !change.is_finite() {
            break;
        }
    }
    Err(SimError::Nlsr(format!(
        "no fixed point at t = {now_s:.4} s within {NLSR_MAX_ITERATIONS} iterations (the \
         loop's gain is 1 or more)"
    )))
}

/// [`run_report`] with the NLSR's accelerations formed as `nlsr` says.
pub fn run_report_with(
    scenario: &Scenario,
    nlsr: NlsrMode,
    observer: &mut dyn SimObserver,
) -> Result<SimReport, SimError> {
    let spec = &scenario.spec;
    if nlsr == NlsrMode::Simultaneous {
        if spec.netem.is_some() {
            return Err(SimError::NlsrRefused(
                "the scenario has a [netem] section; the loop is solved at one instant, on \
                 perfect links"
                    .into(),
            ));
        }
        if spec.robustness.processing_delay {
            return Err(SimError::NlsrRefused(
                "robustness.processing_delay reads old own states; the loop is solved at one \
                 instant"
                    .into(),
            ));
        }
    }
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
    // Wire size of a sample (netem's byte rate and corruption): one shape for every node.
    let bytes = scenario.family().sample_bytes();
    offer_all(&mut followers, &leader_sample, bytes, 0.0, observer);
    let mut acc = vec![[0.0; MAX_DIM]; followers.len()];
    let mut next = acc.clone();
    let mut solved = NlsrReport {
        steps: 0,
        mean_iterations: 0.0,
        max_iterations: 0,
    };
    let mut iterations: u64 = 0;

    for k in 0..scenario.steps() {
        let t = k as f64 * dt;
        let now_s = t + READ_SLACK_S;
        // Phase "read": every inbox at once, then every step.
        for d in followers.iter_mut() {
            let _ = d
                .follower
                .read(now_s, |_| true, &mut |ev| observer.on_fate(ev));
        }
        if nlsr == NlsrMode::Simultaneous {
            let n = solve_nlsr(&mut followers, now_s, (&mut acc, &mut next))?;
            solved.steps += 1;
            solved.max_iterations = solved.max_iterations.max(n);
            iterations += u64::from(n);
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
        offer_all(&mut followers, &leader_sample, bytes, published_s, observer);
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
        nlsr: (nlsr == NlsrMode::Simultaneous).then(|| NlsrReport {
            mean_iterations: iterations as f64 / solved.steps.max(1) as f64,
            ..solved
        }),
    })
}
