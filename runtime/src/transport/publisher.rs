//! The publish path: a dedicated thread drains the loop's hand-off queue, encodes each
//! [`Sample`] as CDR `NodeState` and puts it on the node's state key with the 16-byte
//! [attachment](super::attachment), which carries the sender's sequence number and
//! wall-clock stamp (no Zenoh timestamp: no receiver reads one, and each cost a clock read
//! and a timestamp extension on the wire). The loop thread only pushes into the
//! [`Handoff`] (lock-free, never blocks); it never touches Zenoh.
//!
//! Congestion control is [`CongestionControl::Drop`] by default (Zenoh's own default for a
//! put): state is a latest-value signal, and a sample that cannot be sent now is worth less
//! than the next one. With `Block`, a queue that cannot drain (a cut or stalled link) stops
//! whoever pushes into it: in a router, every sample of the sender, so that one agent's 3 s
//! link cut also stopped an edge that does not touch it (2 -> 4 paused 3.3 to 3.7 s,
//! `tests/tests/hosts.rs`); and after the cut every sample the queues held arrives first,
//! in order, each too old to use (the cut edge was used again 0.4 to 0.8 s after the link
//! came back, against 0.15 to 0.25 s with `Drop`). What Zenoh drops is a gap in the
//! sequence numbers its receivers count and log ([`super::subscriber::EdgeStats::missed`],
//! `missed` in each edge of the agent's report), and every drop is in `coop analyze`'s
//! `lost` (sent against received, from both files), which alone shows one after the last
//! sample a receiver got (the end of a run); a sample the hand-off queue refuses is
//! counted here ([`Handoff::dropped`]). The loop is never slowed either way.
//! `--congestion block` (agent and leader) gives the old behaviour.
//!
//! Samples are put with `express` (no batching, the lower-latency choice for one small
//! message per period) at [`Priority::RealTime`]: state is the only time-critical traffic.
//! Liveliness tokens (Zenoh declares them with `Block`) and the start announcement
//! (repeated every 0.5 s at most) keep Zenoh's defaults.
//!
//! The publisher thread itself may run under `SCHED_FIFO` ([`PublishOptions::thread_priority`];
//! the processes use one below the loop's): a sample is on the wire only when this thread has
//! run, and on a loaded machine a normal-priority thread waits behind every compiler
//! (BENCHMARKS.md "Agent-to-agent latency": a 10 ms p99 before, under load).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use common::sample::{Sample, NO_LEADER_PATH};
use common::wire::NodeState;
use zenoh::bytes::ZBytes;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::{Session, Wait};

use super::attachment::Attachment;
use super::keys::{self, Scenario};
use super::{worth_logging, TransportError};
use crate::rt::handoff::Handoff;
use crate::rt::sched::{set_fifo, Grant};

/// How long the publisher thread parks before re-checking an idle queue. Only bounds the
/// reaction to a queue closed without a wake-up; a pushed sample wakes it at once.
const IDLE_WAIT: Duration = Duration::from_millis(100);

/// Quality of service of state puts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PublishOptions {
    /// Zenoh's reaction to a full transmission queue (see the module doc for the default).
    pub congestion: CongestionControl,
    /// Send each put at once instead of batching (lower latency, more packets).
    pub express: bool,
    /// Zenoh priority lane.
    pub priority: Priority,
    /// `SCHED_FIFO` priority of the publisher thread, if any (a refusal is logged, not fatal).
    pub thread_priority: Option<i32>,
}

impl Default for PublishOptions {
    /// Drop, express, real-time lane, normal thread priority: see the module doc.
    fn default() -> Self {
        PublishOptions {
            congestion: CongestionControl::Drop,
            express: true,
            priority: Priority::RealTime,
            thread_priority: None,
        }
    }
}

/// Sees every sample the publisher thread put successfully, with the exact payload bytes, on
/// that thread, right after the put. Meant for the recorder: copy what you keep and return.
pub type SentObserver = Box<dyn Fn(&Sample, &[u8]) + Send>;

/// Counters of the publisher thread, readable from any thread.
#[derive(Debug, Default)]
pub struct PublishStats {
    published: AtomicU64,
    failed: AtomicU64,
}

impl PublishStats {
    /// Samples handed to Zenoh successfully.
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }

    /// Samples whose put returned an error (logged, throttled), hence not sent.
    pub fn failed(&self) -> u64 {
        self.failed.load(Ordering::Relaxed)
    }
}

/// The publisher thread of one node's state.
pub struct StatePublisher {
    queue: Arc<Handoff<Sample>>,
    stats: Arc<PublishStats>,
    thread: Option<JoinHandle<()>>,
}

impl StatePublisher {
    /// Declares the Zenoh publisher of node `node`'s state key and starts the thread
    /// `coop-pub-<node>` draining `queue`, which the loop thread fills. The thread is the
    /// queue's only consumer; it ends when the queue is closed and empty. `sent`, if given,
    /// sees each sample put.
    pub fn spawn(
        session: &Session,
        scenario: &Scenario,
        node: u32,
        queue: Arc<Handoff<Sample>>,
        options: PublishOptions,
        sent: Option<SentObserver>,
    ) -> Result<StatePublisher, TransportError> {
        let key = keys::state(scenario, node);
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(options.congestion)
            .express(options.express)
            .priority(options.priority)
            .wait()
            .map_err(|e| TransportError::zenoh(format!("declare publisher on {key}"), e))?;
        let stats = Arc::new(PublishStats::default());
        let thread = {
            let queue = Arc::clone(&queue);
            let stats = Arc::clone(&stats);
            std::thread::Builder::new()
                .name(format!("coop-pub-{node}"))
                .spawn(move || {
                    if let Some(p) = options.thread_priority {
                        if let Grant::Refused { error, .. } = set_fifo(p) {
                            tracing::warn!("state publisher: SCHED_FIFO {p} refused ({error})");
                        }
                    }
                    // The sample's leader path as last published, to warn (beside the
                    // loop, which must not block on the log) when it is lost or regained.
                    let mut had_path = true;
                    while !(queue.is_closed() && queue.is_empty()) {
                        let Some(s) = queue.pop_wait(IDLE_WAIT) else {
                            continue;
                        };
                        let has_path = s.hops != NO_LEADER_PATH;
                        if has_path != had_path {
                            had_path = has_path;
                            if has_path {
                                tracing::info!(
                                    node,
                                    t = s.t,
                                    hops = s.hops,
                                    "live path to the leader again"
                                );
                            } else {
                                tracing::warn!(
                                    node,
                                    t = s.t,
                                    "no live path to the leader (THEORY.md 5)"
                                );
                            }
                        }
                        let payload = ZBytes::from(NodeState::from_sample(&s).encode());
                        let put = publisher
                            .put(payload.clone())
                            .attachment(Attachment::of(&s).encode())
                            .wait();
                        match put {
                            Ok(()) => {
                                stats.published.fetch_add(1, Ordering::Relaxed);
                                if let Some(observe) = &sent {
                                    observe(&s, &payload.to_bytes());
                                }
                            }
                            Err(e) => {
                                let n = stats.failed.fetch_add(1, Ordering::Relaxed) + 1;
                                if worth_logging(n) {
                                    tracing::warn!(
                                        key = %publisher.key_expr(),
                                        count = n,
                                        "state put failed: {e}"
                                    );
                                }
                            }
                        }
                    }
                })
                .map_err(|source| TransportError::Thread {
                    what: "state publisher",
                    source,
                })?
        };
        Ok(StatePublisher {
            queue,
            stats,
            thread: Some(thread),
        })
    }

    /// The thread's counters; clone the `Arc` to read them elsewhere.
    pub fn stats(&self) -> &Arc<PublishStats> {
        &self.stats
    }

    /// Closes the queue, lets the thread put what is still in it, and waits for it to end.
    /// Returns the final counters.
    pub fn shutdown(mut self) -> Arc<PublishStats> {
        self.stop();
        Arc::clone(&self.stats)
    }

    fn stop(&mut self) {
        self.queue.close();
        if let Some(t) = self.thread.take() {
            if t.join().is_err() {
                tracing::error!("state publisher thread panicked");
            }
        }
    }
}

impl Drop for StatePublisher {
    /// Same as [`StatePublisher::shutdown`]: the thread never outlives its handle.
    fn drop(&mut self) {
        self.stop();
    }
}
