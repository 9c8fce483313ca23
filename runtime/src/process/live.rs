//! Live statistics: what a running process says about itself once a second on its
//! [`stats`](crate::transport::keys::stats) key, so that `coop launch` can show a status
//! line (and any observer can watch) without reading the MCAP files or disturbing the
//! loop, and, for an agent, its latest control step at most every [`CONTROL_INTERVAL`] on
//! its [`control`](crate::transport::keys::control) key (what a live plot of errors and
//! control inputs needs: `coop launch --foxglove`). The process's main thread, idle while
//! the loop runs, publishes them: the loop thread only copies its step's telemetry into a
//! latest-value slot ([`StepGauge`]).

use crate::process::signals::StopFlag;
use crate::record::{ControlStep, RxTotals};
use crate::rt::slot::Slot;
use crate::rt::ticker::LoopPanicked;
use crate::rt::{LoopHandle, LoopStats, LoopStatsSnapshot};
use crate::transport::{keys, TransportError};
use common::telemetry::StepTelemetry;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::{Session, Wait};

/// Time between two publications, and the freshness an observer can expect.
pub const LIVE_INTERVAL: Duration = Duration::from_secs(1);

/// Shortest time between two publications of an agent's control step (20 Hz: smooth live
/// plots, a few kB/s per agent).
pub const CONTROL_INTERVAL: Duration = Duration::from_millis(50);

/// Age past which an observer calls a node's statistics stale: two and a half
/// publication periods, so that one late or lost publication is not yet a silence.
pub const STALE_AFTER: Duration = Duration::from_millis(2500);

/// One publication of a process's live statistics (JSON).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LiveStats {
    /// Node id (0 = the leader).
    pub node: u32,
    /// Scenario time of the loop's last tick, s.
    pub t_s: f64,
    /// The loop's statistics so far (ticks, overruns, skipped, lateness digests).
    pub loop_stats: LoopStatsSnapshot,
    /// Agents: the norm of the current tracking error `x_i - x_0` (the output's
    /// components, the units of the plant's position); the leader has none.
    pub tracking_error: Option<f64>,
    /// Agents: the norm of the current local synchronisation error `e_i` (5.3) / (3.5).
    #[serde(default)]
    pub sync_error: Option<f64>,
    /// Agents: the norm of the current control input `u_i` (the plant's input units).
    #[serde(default)]
    pub control_effort: Option<f64>,
    /// Samples lost so far by this process's queues (to the publisher, from the
    /// subscribers to the loop).
    pub queue_dropped: u64,
    /// Agents: each incoming edge as the loop last saw it.
    #[serde(default)]
    pub edges: Vec<LiveEdge>,
}

/// One incoming edge of an agent, as its loop last saw it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LiveEdge {
    /// Sending node (0 = leader).
    pub source: u32,
    /// Age of the latest sample the last step used, ms; `None` while the edge is not live
    /// (nothing arrived yet, the sender is gone, or past the link timeout).
    pub age_ms: Option<f64>,
    /// Samples of this edge that never reached a step: dropped by netem, refused by
    /// validation, or never arrived (gaps in the sender's sequence numbers: dropped by a
    /// full queue on the way, or not sent by a sender that restarted).
    pub lost: u64,
}

/// The loop thread's end of its incoming edges' live view: per edge the age of the latest
/// sample and the samples lost, in atomics (relaxed stores, no allocation, no lock).
pub struct EdgeGauges {
    /// `(source, age in s as f64 bits (NaN: not live), lost)` per edge, in the inbox's
    /// order.
    edges: Box<[(u32, AtomicU64, AtomicU64)]>,
}

impl EdgeGauges {
    /// Gauges for edges from `sources`, in that order.
    pub fn new(sources: &[u32]) -> EdgeGauges {
        EdgeGauges {
            edges: sources
                .iter()
                .map(|&s| (s, AtomicU64::new(f64::NAN.to_bits()), AtomicU64::new(0)))
                .collect(),
        }
    }

    /// Stores edge `k`'s state: the age (s) of its latest sample while it is live, and its
    /// lost samples. Allocation-free; an index past the end is ignored.
    pub fn set(&self, k: usize, age_s: Option<f64>, lost: u64) {
        if let Some((_, age, l)) = self.edges.get(k) {
            age.store(age_s.unwrap_or(f64::NAN).to_bits(), Ordering::Relaxed);
            l.store(lost, Ordering::Relaxed);
        }
    }

    /// What the gauges hold now.
    pub fn snapshot(&self) -> Vec<LiveEdge> {
        self.edges
            .iter()
            .map(|(source, age, lost)| {
                let age = f64::from_bits(age.load(Ordering::Relaxed));
                LiveEdge {
                    source: *source,
                    age_ms: (!age.is_nan()).then_some(age * 1e3),
                    lost: lost.load(Ordering::Relaxed),
                }
            })
            .collect()
    }
}

/// What a loop body says of a tick announced [`crate::rt::Tick::snapshot_due`], for the
/// record's periodic `LoopStats`: the scenario time of the period it stepped and the
/// receive totals so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickFigures {
    /// Scenario time of the period the tick stepped, s.
    pub t_s: f64,
    /// Receive totals as of the tick (0 for the leader, which receives nothing).
    pub rx: RxTotals,
}

/// The loop thread's end of [`TickFigures`]: written on the ticks whose statistics become
/// the loop's snapshot, with the tick's index, so that a periodic record's figures and its
/// loop statistics are those of one tick. A latest-value [`Slot`] (one copy, no
/// allocation, its writers' mutex only ever taken by the loop thread).
#[derive(Clone)]
pub struct TickGauge(Arc<Slot<(u64, TickFigures)>>);

impl Default for TickGauge {
    fn default() -> Self {
        TickGauge(Arc::new(Slot::new((u64::MAX, TickFigures::default()))))
    }
}

impl TickGauge {
    /// Stores the figures of tick `index`. Allocation-free.
    pub fn set(&self, index: u64, figures: TickFigures) {
        self.0.write((index, figures));
    }

    /// The figures of tick `index`, if the latest stored are that tick's (`None`: none
    /// yet, or those of another tick: the loop has stored a later tick's since).
    pub fn at(&self, index: u64) -> Option<TickFigures> {
        let (at, figures) = self.0.read().value;
        (at == index).then_some(figures)
    }
}

/// Euclidean norms of one step's errors and input, for live viewers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepNorms {
    /// `|x_i - x_0|` (position units).
    pub tracking: f64,
    /// `|e_i|` (position units).
    pub sync: f64,
    /// `|u_i|` (input units).
    pub effort: f64,
}

/// The loop thread's end of the live view: the latest step's telemetry in a latest-value
/// [`Slot`] (one copy per step, no allocation; its writers' mutex is only ever taken by
/// the loop thread, so it is never contended).
#[derive(Clone)]
pub struct StepGauge(Arc<Slot<StepTelemetry>>);

impl Default for StepGauge {
    fn default() -> Self {
        StepGauge(Arc::new(Slot::new(StepTelemetry::new(0, 0, 0))))
    }
}

impl StepGauge {
    /// Stores this step's telemetry. Allocation-free.
    pub fn set(&self, step: &StepTelemetry) {
        self.0.write(*step);
    }

    /// The latest step and how many were stored so far (0: none yet).
    pub fn latest(&self) -> (StepTelemetry, u64) {
        let v = self.0.read();
        (v.value, v.version)
    }

    /// The norms of the latest step's tracking error `x_i - x_0`, synchronisation error
    /// `e_i` and control input `u_i`; `None` before the first step.
    pub fn norms(&self) -> Option<StepNorms> {
        let (step, version) = self.latest();
        let dim = (step.dim as usize).min(step.tracking.len());
        let norm = |v: &[f64]| v[..dim].iter().map(|e| e * e).sum::<f64>().sqrt();
        (version > 0).then(|| StepNorms {
            tracking: norm(&step.tracking),
            sync: norm(&step.e),
            effort: norm(&step.u),
        })
    }
}

/// Publishes `stats(snapshot)` every [`LIVE_INTERVAL`] on node `node`'s stats key while the
/// loop of `handle` runs and, given an agent's `steps`, its latest control step (when a new
/// one came) every [`CONTROL_INTERVAL`] on its control key; then joins the loop. Both are a
/// courtesy to observers: a publisher that cannot be declared is warned about and a put
/// that fails is skipped, and neither touches the run. The snapshots of a loop that has
/// ticked are offered to `on_snapshot`, each new tick's at the next poll (every
/// [`CONTROL_INTERVAL`]) and again at the following ones while it returns false (not
/// taken); one the loop replaced before a poll saw it is not offered, and the one the loop
/// leaves at its end only if a poll sees it before the thread ends. Once `stop` is raised
/// (a signal), a loop still waiting for a distant start runs its first tick at once
/// ([`LoopHandle::start_now`]), where its body sees the signal and ends the run, instead
/// of at t = 0; one under way ends by its body as always.
pub fn publish_until_done(
    session: &Session,
    (scenario, node): (&keys::Scenario, u32),
    (handle, stop): (LoopHandle, &StopFlag),
    steps: Option<&StepGauge>,
    (mut stats, mut on_snapshot): (
        impl FnMut(&LoopStatsSnapshot) -> LiveStats,
        impl FnMut(&LoopStatsSnapshot) -> bool,
    ),
) -> Result<LoopStats, LoopPanicked> {
    let publisher = |key: String, encoding: zenoh::bytes::Encoding| {
        session
            .declare_publisher(key.clone())
            .encoding(encoding)
            .wait()
            .inspect_err(|e| tracing::warn!("no live view on {key}: {e}"))
            .ok()
    };
    let stats_out = publisher(
        keys::stats(scenario, node),
        zenoh::bytes::Encoding::APPLICATION_JSON,
    );
    let control_out = steps.and_then(|g| {
        let out = publisher(
            keys::control(scenario, node),
            zenoh::bytes::Encoding::APPLICATION_CDR,
        )?;
        Some((g, out))
    });
    // One message and one buffer, reused for every publication.
    let (mut sent, mut msg, mut buf) = (0, ControlStep::default(), Vec::new());
    let mut next = Instant::now() + LIVE_INTERVAL;
    // The tick of the last snapshot taken (a loop leaves its last tick's statistics once
    // more at its end: not offered twice).
    let mut taken = None;
    while !handle.is_finished() {
        std::thread::sleep(CONTROL_INTERVAL);
        if stop.raised() {
            handle.start_now();
        }
        let snap = handle.snapshot();
        if snap.ticks_run > 0 && taken != Some(snap.last_index) && on_snapshot(&snap) {
            taken = Some(snap.last_index);
        }
        if let Some((gauge, out)) = &control_out {
            let (step, version) = gauge.latest();
            if version > sent {
                sent = version;
                msg.fill_from(&step);
                if msg.encode_into(&mut buf).is_ok() {
                    let _ = out.put(buf.as_slice()).wait();
                }
            }
        }
        if Instant::now() >= next {
            next += LIVE_INTERVAL;
            let json = serde_json::to_vec(&stats(&handle.snapshot()));
            if let (Some(p), Ok(json)) = (&stats_out, json) {
                let _ = p.put(json).wait();
            }
        }
    }
    handle.join()
}

/// A passive observer of a run's live statistics: its own session, subscribed to every
/// node's [`stats`](keys::stats) key and liveliness token and nothing else (so no state
/// traffic is routed to it, and it publishes nothing). Dropping it leaves the network.
pub struct LiveWatch {
    roster: crate::transport::liveliness::Roster,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _session: Session,
}

impl LiveWatch {
    /// Joins the network `net` and calls `on_stats` (on a Zenoh thread) with every valid
    /// publication of `scenario`'s nodes; anything else on those keys is ignored.
    pub fn open(
        net: &crate::transport::session::TransportConfig,
        scenario: &keys::Scenario,
        on_stats: impl Fn(LiveStats) + Send + Sync + 'static,
    ) -> Result<LiveWatch, TransportError> {
        let session = crate::transport::session::open(net)?;
        let key = keys::stats_any(scenario);
        let subscriber = session
            .declare_subscriber(key.clone())
            .callback(move |s| {
                if let Ok(live) = serde_json::from_slice::<LiveStats>(&s.payload().to_bytes()) {
                    on_stats(live);
                }
            })
            .wait()
            .map_err(|e| TransportError::zenoh(format!("subscribe to {key}"), e))?;
        Ok(LiveWatch {
            roster: crate::transport::liveliness::Roster::declare(&session, scenario)?,
            _subscriber: subscriber,
            _session: session,
        })
    }

    /// The nodes whose liveliness token is present now (a crashed process's is gone
    /// within milliseconds on loopback, long before its statistics go stale).
    pub fn alive(&self) -> std::collections::BTreeSet<u32> {
        self.roster.alive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tick's figures are given for that tick only: not before any was stored, not for
    /// an earlier tick once a later one's are in, nor for a later one.
    #[test]
    fn the_tick_gauge_answers_only_for_the_tick_stored() {
        let g = TickGauge::default();
        assert_eq!(g.at(0), None);
        let figures = |t_s, delivered| TickFigures {
            t_s,
            rx: RxTotals {
                delivered,
                ..RxTotals::default()
            },
        };
        g.set(1000, figures(1.0, 990));
        assert_eq!(g.at(1000), Some(figures(1.0, 990)));
        assert_eq!((g.at(999), g.at(2000)), (None, None));
        g.clone().set(2000, figures(2.0, 1985));
        assert_eq!((g.at(1000), g.at(2000)), (None, Some(figures(2.0, 1985))));
    }

    #[test]
    fn the_gauge_holds_the_latest_step_and_stats_round_trip_as_json() {
        let g = StepGauge::default();
        assert_eq!((g.norms(), g.latest().1), (None, 0));
        let mut step = StepTelemetry::new(3, 2, 4);
        step.tracking[..2].copy_from_slice(&[3.0, 4.0]);
        step.e[..2].copy_from_slice(&[0.0, 2.0]);
        step.u[..2].copy_from_slice(&[6.0, 8.0]);
        g.set(&step);
        let n = g.norms().unwrap();
        assert_eq!((n.tracking, n.sync, n.effort), (5.0, 2.0, 10.0));
        assert_eq!(g.latest().1, 1);
        assert_eq!(format!("{:?}", g.latest().0), format!("{step:?}"));
        let s = LiveStats {
            node: 3,
            t_s: 1.5,
            tracking_error: Some(n.tracking),
            edges: vec![LiveEdge {
                source: 2,
                age_ms: Some(1.5),
                lost: 4,
            }],
            queue_dropped: 2,
            ..Default::default()
        };
        let back: LiveStats = serde_json::from_slice(&serde_json::to_vec(&s).unwrap()).unwrap();
        assert_eq!(back, s);
        // Edge gauges: what was stored, NaN-free.
        let e = EdgeGauges::new(&[0, 2]);
        e.set(1, Some(0.002), 7);
        e.set(5, Some(1.0), 1);
        let snap = e.snapshot();
        assert_eq!(
            snap[0],
            LiveEdge {
                source: 0,
                age_ms: None,
                lost: 0
            }
        );
        assert_eq!((snap[1].source, snap[1].lost), (2, 7));
        assert!((snap[1].age_ms.unwrap() - 2.0).abs() < 1e-12);
    }
}
