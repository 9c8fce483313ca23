//! The receive stage: where an accepted sample goes after the subscriber has validated it.
//!
//! This is the seam of the data path between Zenoh and the loop. The agents use
//! [`QueueStage`]: every accepted sample is pushed, with its arrival time and wire size,
//! into one bounded lock-free queue the loop thread drains at each tick into its
//! [`common::node::inbox::Inbox`] (netem links, validation of corrupted messages, fates),
//! so every sample's fate is decided on one thread. [`SlotStage`] writes straight into a
//! latest-value slot, for transport tests and the latency benchmark.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use common::sample::Sample;

use super::wall_clock_ns;

use crate::record::{Fate, RecordHandle, RxReport};
use crate::rt::handoff::Handoff;
use crate::rt::slot::Slot;

/// Receives every sample the subscriber of one incoming edge accepted.
pub trait RxStage: Send + Sync {
    /// Called on a Zenoh receive thread (never the loop thread), once per accepted sample of
    /// edge `source` -> this node, in arrival order. `rx_wall_ns` is this machine's wall
    /// clock at arrival (ns since the UNIX epoch); `payload` the raw CDR bytes (their length
    /// is the size a rate-limited link would charge). It should return quickly: it delays
    /// the next sample of this edge.
    fn deliver(&self, source: u32, sample: Sample, rx_wall_ns: i64, payload: &[u8]);
}

/// The unimpaired stage: writes each sample into the edge's neighbour slot at once.
pub struct SlotStage {
    slot: Arc<Slot<Sample>>,
}

impl SlotStage {
    /// A stage feeding `slot`, which the loop reads once per tick.
    pub fn new(slot: Arc<Slot<Sample>>) -> SlotStage {
        SlotStage { slot }
    }
}

impl RxStage for SlotStage {
    fn deliver(&self, _source: u32, sample: Sample, _rx_wall_ns: i64, _payload: &[u8]) {
        self.slot.write(sample);
    }
}

/// One accepted sample on its way from a Zenoh callback to the loop thread.
#[derive(Clone, Copy, Debug)]
pub struct Arrival {
    /// The validated sample (its `node` is the edge's source).
    pub sample: Sample,
    /// Wall clock at arrival, ns since the UNIX epoch.
    pub rx_wall_ns: i64,
    /// Payload length, bytes (what netem's byte rate and corruption act on).
    pub bytes: u32,
}

/// The agents' stage: pushes every accepted sample into the node's arrival queue (shared
/// by all its edges). A full (or closed) queue drops the sample, counted by the queue and
/// recorded as [`Fate::DroppedQueue`]; so is what the loop never drained
/// ([`QueueStage::close_and_drain`]).
pub struct QueueStage {
    queue: Arc<Handoff<Arrival>>,
    node: u32,
    record: Option<RecordHandle>,
    /// Per source (the node's in-edges): its samples lost here, refused by the queue or
    /// found in it after the last step.
    lost: Vec<(u32, AtomicU64)>,
}

impl QueueStage {
    /// A stage of node `node` feeding `queue` from the edges of `sources`, recording drops
    /// into `record` if given.
    pub fn new(
        queue: Arc<Handoff<Arrival>>,
        node: u32,
        sources: &[u32],
        record: Option<RecordHandle>,
    ) -> Self {
        QueueStage {
            queue,
            node,
            record,
            lost: sources.iter().map(|&s| (s, AtomicU64::new(0))).collect(),
        }
    }

    /// Counts a sample of `source` lost here (every sample comes from an edge of the
    /// sources given to [`QueueStage::new`]).
    fn lose(&self, source: u32) {
        let counter = self.lost.iter().find(|(s, _)| *s == source);
        debug_assert!(counter.is_some(), "a sample from {source}, not an in-edge");
        if let Some((_, n)) = counter {
            n.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Samples of the edge from `source` lost on the way to the loop (refused by the
    /// queue, or found in it after the last step): the edge's share of
    /// [`QueueStage::dropped`].
    pub fn dropped_from(&self, source: u32) -> u64 {
        self.lost
            .iter()
            .find(|(s, _)| *s == source)
            .map_or(0, |(_, n)| n.load(Ordering::Relaxed))
    }

    /// The end of the run, once the loop has drained the queue for the last time: closes
    /// the queue (what a callback pushes from now on is refused, counted by the queue and
    /// recorded) and records and counts as lost what reached it after that last drain.
    /// Call it again once no callback can run (the subscriptions undeclared): a push
    /// already past the queue's check of its flag still lands.
    pub fn close_and_drain(&self) {
        self.queue.close();
        while let Some(a) = self.queue.pop() {
            self.record_drop(&a, wall_clock_ns(), "arrived after the last step");
            self.lose(a.sample.node);
        }
    }

    /// Samples lost on the way to the loop: refused by the queue (full or closed) and
    /// found in it after the last step.
    pub fn dropped(&self) -> u64 {
        self.lost
            .iter()
            .map(|(_, n)| n.load(Ordering::Relaxed))
            .sum()
    }
}

impl QueueStage {
    /// Records `arrival` as lost on the queue ([`Fate::DroppedQueue`]) with `why`, at
    /// `log_ns` (wall clock, ns); nothing without a recorder.
    pub fn record_drop(&self, arrival: &Arrival, log_ns: i64, why: &str) {
        if let Some(rec) = &self.record {
            let report = RxReport {
                node: self.node,
                source: arrival.sample.node,
                seq: arrival.sample.seq,
                fate: Fate::DroppedQueue,
                netem_delay_ns: 0,
                age_used_ns: -1,
                payload_size: arrival.bytes,
            };
            rec.rx_event(log_ns.max(0) as u64, &report, why.into());
        }
    }
}

impl RxStage for QueueStage {
    fn deliver(&self, source: u32, sample: Sample, rx_wall_ns: i64, payload: &[u8]) {
        let arrival = Arrival {
            sample,
            rx_wall_ns,
            bytes: payload.len() as u32,
        };
        if !self.queue.push(arrival) {
            self.lose(source);
            self.record_drop(
                &arrival,
                rx_wall_ns,
                "receive queue to the loop full or closed",
            );
            // Said as it happens (on Zenoh's thread, never the loop's): at the first
            // refusal and at every tenfold count after it.
            let refused = self.queue.dropped();
            if super::worth_logging(refused) && !self.queue.is_closed() {
                tracing::warn!(
                    node = self.node,
                    source = sample.node,
                    "the receive queue to the loop is full: {refused} sample(s) dropped so \
                     far (counted in the report's rx_queue_dropped, recorded as dropped_queue)"
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// What a tracing subscriber writes, kept for the test to read.
    #[derive(Clone, Default)]
    struct Captured(Arc<Mutex<Vec<u8>>>);

    impl std::io::Write for Captured {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(bytes);
            Ok(bytes.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// A full receive queue says so on the first refusal and at every tenfold count (1,
    /// 10, 100), not at every sample, and stays quiet once closed; every refusal and what
    /// the loop never drained are counted.
    #[test]
    fn a_full_queue_warns_at_the_first_drop_and_at_every_tenfold_count() {
        let log = Captured::default();
        let writer = log.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_writer(move || writer.clone())
            .with_ansi(false)
            .finish();
        let stage = QueueStage::new(Arc::new(Handoff::new(1).unwrap()), 2, &[1], None);
        let sample = |seq| Sample {
            seq,
            ..Sample::zeros(1, 1, 2)
        };
        tracing::subscriber::with_default(subscriber, || {
            // The first is queued, the next 150 refused.
            for seq in 0..151 {
                stage.deliver(1, sample(seq), 0, &[0; 8]);
            }
            stage.close_and_drain();
            stage.deliver(1, sample(151), 0, &[0; 8]);
        });
        let text = String::from_utf8(log.0.lock().unwrap().clone()).unwrap();
        let warnings: Vec<&str> = text
            .lines()
            .filter(|l| l.contains("the receive queue to the loop is full"))
            .collect();
        assert_eq!(warnings.len(), 3, "{text}");
        for (line, count) in warnings.iter().zip([1, 10, 100]) {
            assert!(
                line.contains(&format!(": {count} sample(s) dropped")),
                "{line}"
            );
            assert!(line.contains("WARN"), "{line}");
        }
        // 150 refused while open, 1 refused once closed, 1 found in the queue at the end.
        assert_eq!(stage.dropped(), 152);
        assert_eq!((stage.dropped_from(1), stage.dropped_from(2)), (152, 0));
    }
}
