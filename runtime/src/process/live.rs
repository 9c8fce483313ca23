//! Live statistics: what a running process says about itself once a second on its
//! [`stats`](crate::transport::keys::stats) key, so that `coop launch` can show a status
//! line (and any observer can watch) without reading the MCAP files or disturbing the
//! loop, and, for an agent, its latest control step at most every [`CONTROL_INTERVAL`] on
//! its [`control`](crate::transport::keys::control) key (what a live plot of errors and
//! control inputs needs: `coop launch --foxglove`). The process's main thread, idle while
//! the loop runs, publishes them: the loop thread only copies its step's telemetry into a
//! latest-value slot ([`StepGauge`]).

use crate::record::ControlStep;
use crate::rt::slot::Slot;
use crate::rt::ticker::LoopPanicked;
use crate::rt::{LoopHandle, LoopStats, LoopStatsSnapshot};
use crate::transport::{keys, TransportError};
use common::telemetry::StepTelemetry;
use serde::{Deserialize, Serialize};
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
    /// Samples lost so far by this process's queues (to the publisher, from the
    /// subscribers to the loop).
    pub queue_dropped: u64,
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

    /// The norm of the latest step's tracking error `x_i - x_0` (0 before the first step).
    pub fn tracking_norm(&self) -> f64 {
        let (step, _) = self.latest();
        let dim = (step.dim as usize).min(step.tracking.len());
        step.tracking[..dim]
            .iter()
            .map(|e| e * e)
            .sum::<f64>()
            .sqrt()
    }
}

/// Publishes `stats(snapshot)` every [`LIVE_INTERVAL`] on node `node`'s stats key while the
/// loop of `handle` runs and, given an agent's `steps`, its latest control step (when a new
/// one came) every [`CONTROL_INTERVAL`] on its control key; then joins the loop. Both are a
/// courtesy to observers: a publisher that cannot be declared is warned about and a put
/// that fails is skipped, and neither touches the run.
pub fn publish_until_done(
    session: &Session,
    (scenario, node): (&keys::Scenario, u32),
    handle: LoopHandle,
    steps: Option<&StepGauge>,
    mut stats: impl FnMut(&LoopStatsSnapshot) -> LiveStats,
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
    let (mut sent, mut buf) = (0, Vec::new());
    let mut next = Instant::now() + LIVE_INTERVAL;
    while !handle.is_finished() {
        std::thread::sleep(CONTROL_INTERVAL);
        if let Some((gauge, out)) = &control_out {
            let (step, version) = gauge.latest();
            if version > sent {
                sent = version;
                if ControlStep::from_telemetry(&step)
                    .encode_into(&mut buf)
                    .is_ok()
                {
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

    #[test]
    fn the_gauge_holds_the_latest_step_and_stats_round_trip_as_json() {
        let g = StepGauge::default();
        assert_eq!((g.tracking_norm(), g.latest().1), (0.0, 0));
        let mut step = StepTelemetry::new(3, 2, 4);
        step.tracking[..2].copy_from_slice(&[3.0, 4.0]);
        g.set(&step);
        assert_eq!(g.tracking_norm(), 5.0);
        assert_eq!(g.latest().1, 1);
        assert_eq!(format!("{:?}", g.latest().0), format!("{step:?}"));
        let s = LiveStats {
            node: 3,
            t_s: 1.5,
            tracking_error: Some(g.tracking_norm()),
            queue_dropped: 2,
            ..Default::default()
        };
        let back: LiveStats = serde_json::from_slice(&serde_json::to_vec(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }
}
