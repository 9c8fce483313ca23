//! Live statistics: what a running process says about itself once a second on its
//! [`stats`](crate::transport::keys::stats) key, so that `coop launch` can show a status
//! line (and any observer can watch) without reading the MCAP files or disturbing the
//! loop. The process's main thread, idle while the loop runs, publishes them: the loop
//! thread only stores its current tracking error in an atomic.

use crate::rt::ticker::LoopPanicked;
use crate::rt::{LoopHandle, LoopStats, LoopStatsSnapshot};
use crate::transport::{keys, TransportError};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::{Session, Wait};

/// Time between two publications, and the freshness an observer can expect.
pub const LIVE_INTERVAL: Duration = Duration::from_secs(1);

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

/// The loop thread's end of the tracking error: one relaxed atomic store per step, no
/// allocation, no lock.
#[derive(Clone, Default)]
pub struct TrackingGauge(Arc<AtomicU64>);

impl TrackingGauge {
    /// Stores the norm of `tracking` (the per-component tracking error of this step).
    pub fn set(&self, tracking: &[f64]) {
        let norm = tracking.iter().map(|e| e * e).sum::<f64>().sqrt();
        self.0.store(norm.to_bits(), Ordering::Relaxed);
    }

    /// The last stored value (0 before the first step).
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
}

/// Publishes `stats(snapshot)` every [`LIVE_INTERVAL`] on node `node`'s stats key while the
/// loop of `handle` runs, then joins the loop. The statistics are a courtesy to observers:
/// a publisher that cannot be declared is warned about and a put that fails is skipped,
/// and neither touches the run.
pub fn publish_until_done(
    session: &Session,
    scenario: &keys::Scenario,
    node: u32,
    handle: LoopHandle,
    mut stats: impl FnMut(&LoopStatsSnapshot) -> LiveStats,
) -> Result<LoopStats, LoopPanicked> {
    let key = keys::stats(scenario, node);
    let publisher = session
        .declare_publisher(key.clone())
        .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
        .wait()
        .inspect_err(|e| tracing::warn!("no live statistics on {key}: {e}"))
        .ok();
    let mut next = Instant::now() + LIVE_INTERVAL;
    while !handle.is_finished() {
        std::thread::sleep(Duration::from_millis(50));
        if Instant::now() >= next {
            next += LIVE_INTERVAL;
            let json = serde_json::to_vec(&stats(&handle.snapshot()));
            if let (Some(p), Ok(json)) = (&publisher, json) {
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
    fn the_gauge_holds_the_norm_and_stats_round_trip_as_json() {
        let g = TrackingGauge::default();
        assert_eq!(g.get(), 0.0);
        g.set(&[3.0, 4.0]);
        assert_eq!(g.get(), 5.0);
        let s = LiveStats {
            node: 3,
            t_s: 1.5,
            tracking_error: Some(g.get()),
            queue_dropped: 2,
            ..Default::default()
        };
        let back: LiveStats = serde_json::from_slice(&serde_json::to_vec(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }
}
