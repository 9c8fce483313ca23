//! Per directed edge and per process figures: message rate, end-to-end latency, losses,
//! fates and data age (from the agents' wall-clock files), and loop timing.

use super::load::{Logged, RunData, Stamped};
use common::node::inbox::SampleFate;
use netem::DropReason;
use runtime::record::{Fate, HistogramSummary, RxEvent};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// Percentiles of a distribution, ms; nearest-rank definition (`p`-th percentile = the
/// `ceil(p * n)`-th smallest sample).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Distribution {
    /// Samples.
    pub count: u64,
    /// Median, ms.
    pub p50_ms: f64,
    /// 90th percentile, ms.
    pub p90_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Largest, ms.
    pub max_ms: f64,
}

impl Distribution {
    /// The distribution of `ns` (any order); `None` when empty.
    pub fn of_ns(mut ns: Vec<i64>) -> Option<Distribution> {
        if ns.is_empty() {
            return None;
        }
        ns.sort_unstable();
        let n = ns.len();
        let rank = |p: f64| ns[((p * n as f64).ceil() as usize).clamp(1, n) - 1] as f64 * 1e-6;
        Some(Distribution {
            count: n as u64,
            p50_ms: rank(0.5),
            p90_ms: rank(0.9),
            p99_ms: rank(0.99),
            max_ms: ns[n - 1] as f64 * 1e-6,
        })
    }
}

/// One directed edge `from -> to` (sender `from`, receiver `to`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EdgeFigures {
    /// Sender node id (0 = leader).
    pub from: u32,
    /// Receiver node id.
    pub to: u32,
    /// Distinct samples the receiver recorded (Rx), by sender sequence number; `None` for
    /// a simulated run (which records no receptions).
    pub received: Option<u64>,
    /// Rx records repeating a sequence number already received.
    pub duplicates: u64,
    /// Samples the sender recorded sending (Tx) up to the receiver file's last record, less
    /// the edge's p99 latency (a sample sent later may have been in flight when the
    /// receiver stopped); `None` without the sender's file, when that file was cut (what
    /// it sent after the cut is unknown), or for a simulated run (which records no
    /// receptions).
    pub sent: Option<u64>,
    /// Of those, never recorded by the receiver (lost between the two recorders).
    pub lost: Option<u64>,
    /// Sequence numbers the receiver's transport counted as skipped between the samples
    /// it accepted (its final LoopStats): mostly what was lost on the way, known from the
    /// receiver's file alone. Not the same count as `lost`: a loss after the last sample
    /// leaves no gap, and a sample refused on arrival, or come out of order, is a gap
    /// too. `None` without that record (a simulated run has none).
    pub missed: Option<u64>,
    /// Receive rate over the span of the receptions of samples with `t > 0`, Hz (the
    /// initial state, published ahead of the start, is left out); `None` with fewer than
    /// two such receptions (a simulated run has none).
    pub rate_hz: Option<f64>,
    /// Receiver's log time minus the sender's stamp, ms, of the samples with `t > 0`
    /// (includes clock offset between hosts).
    pub latency: Option<Distribution>,
    /// RxEvent count by fate name (`delivered`, `dropped_netem`, ...).
    pub fates: BTreeMap<String, u64>,
    /// Age of the sample when a step first used it (RxEvent `age_used_ns`), ms.
    pub age_used: Option<Distribution>,
    /// The edge's netem impairment as configured and as measured from its RxEvents, when
    /// the scenario has a `[netem]` section.
    pub netem: Option<NetemFigures>,
}

/// One edge's impairment: what the scenario's `[netem]` section asked for next to what
/// the receiver's link did (from the RxEvents' fates and `netem_delay_ns`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NetemFigures {
    /// Configured delay, ms.
    pub delay_ms: f64,
    /// Configured jitter, ms.
    pub jitter_ms: f64,
    /// Configured long-run loss fraction (the loss model's stationary mean).
    pub loss: f64,
    /// Delay the link added to the samples it released, ms.
    pub added_delay: Option<Distribution>,
    /// Mean of `added_delay`, ms.
    pub added_delay_mean_ms: Option<f64>,
    /// Fraction of the samples offered to the link (distinct sequence numbers that
    /// reached it) that its loss model dropped: what `loss` configures. Drops for other
    /// reasons (outage, rate, queue, topology) are in the edge's fates by reason. `None`
    /// when no sample reached the link.
    pub measured_loss: Option<f64>,
}

impl NetemFigures {
    /// The figures of edge `from -> to` from the RxEvents of the samples that reached its
    /// link (`on_link`: every fate but those decided before it, refused on arrival or lost
    /// on the queue to the loop; duplicates share a seq), with `cfg` its configuration.
    fn of(cfg: &netem::EdgeConfig, on_link: &[&RxEvent], losses: &mut MeanLosses) -> NetemFigures {
        let offered: BTreeSet<u64> = on_link.iter().map(|e| e.seq).collect();
        // Distinct samples the loss model dropped (it acts before the duplicate stage, so
        // a lost sample has no copy; a copy dropped later by the rate stage shares its
        // original's seq and is not a loss).
        let lost: BTreeSet<u64> = on_link
            .iter()
            .filter(|e| {
                e.fate() == Some(Fate::DroppedNetem) && e.reason == DropReason::Loss.as_str()
            })
            .map(|e| e.seq)
            .collect();
        let dropped = lost.len();
        // What the link released: not what it dropped, nor what it still held at the end.
        let in_flight = SampleFate::UnusedAtEnd { in_flight: true }.reason();
        let delays: Vec<i64> = on_link
            .iter()
            .filter(|e| {
                e.fate() != Some(Fate::DroppedNetem)
                    && !(e.fate() == Some(Fate::UnusedAtEnd) && e.reason == in_flight)
            })
            .map(|e| e.netem_delay_ns)
            .collect();
        let mean = (!delays.is_empty())
            .then(|| delays.iter().map(|&d| d as f64).sum::<f64>() / delays.len() as f64 * 1e-6);
        NetemFigures {
            delay_ms: cfg.delay_ms,
            jitter_ms: cfg.jitter_ms,
            loss: losses.of(&cfg.loss),
            added_delay: Distribution::of_ns(delays),
            added_delay_mean_ms: mean,
            measured_loss: (!offered.is_empty()).then(|| dropped as f64 / offered.len() as f64),
        }
    }
}

/// The configured mean loss of each distinct loss model, computed once: that of a
/// correlated netem model takes up to a second ([`netem::LossConfig::mean_loss`]), and
/// every edge under `netem.default` shares one.
#[derive(Default)]
struct MeanLosses(Vec<(netem::LossConfig, f64)>);

impl MeanLosses {
    fn of(&mut self, cfg: &netem::LossConfig) -> f64 {
        if let Some((_, mean)) = self.0.iter().find(|(c, _)| c == cfg) {
            return *mean;
        }
        let mean = cfg.mean_loss();
        self.0.push((*cfg, mean));
        mean
    }
}

/// Figures of every edge that has receptions or reception events.
pub fn edges(run: &RunData) -> Vec<EdgeFigures> {
    let mut losses = MeanLosses::default();
    let mut keys: BTreeSet<(u32, u32)> = run.rx.keys().map(|&(to, from)| (from, to)).collect();
    for (&to, evs) in &run.rx_events {
        keys.extend(evs.iter().map(|e| (e.value.source, to)));
    }
    keys.into_iter()
        .map(|(from, to)| edge(run, from, to, &mut losses))
        .collect()
}

fn edge(run: &RunData, from: u32, to: u32, losses: &mut MeanLosses) -> EdgeFigures {
    let rx = run.rx.get(&(to, from)).map_or(&[][..], Vec::as_slice);
    let mut seqs = BTreeSet::new();
    let mut duplicates = 0;
    for r in rx {
        if !seqs.insert(r.sample.seq) {
            duplicates += 1;
        }
    }
    // Over the run's samples, as the rate: the initial state, published ahead of the start
    // while the routes come up, says nothing of the run's network.
    let latency = Distribution::of_ns(
        rx.iter()
            .filter(|r| r.sample.t > 0.0)
            .map(Stamped::latency_ns)
            .collect(),
    );
    // A sample sent within the edge's p99 latency of the receiver file's last record may
    // have been in flight when the receiver stopped: not counted as sent (nor lost).
    let margin_ns = latency
        .as_ref()
        .map_or(0, |d| (d.p99_ms.max(0.0) * 1e6) as u64);
    let end = run
        .file_end_ns
        .get(&to)
        .map_or(u64::MAX, |&e| e.saturating_sub(margin_ns));
    // The simulator records what nodes send and what their inboxes decide, not the
    // receptions: sent/lost compare two processes' files. A sender's cut file does not
    // say what it sent after the cut.
    let simulated = run.files.iter().any(|f| f.role == "sim");
    let sender_cut = run
        .files
        .iter()
        .any(|f| f.node == Some(from) && !f.complete);
    let (sent, lost) = match run.tx.get(&from).filter(|_| !simulated && !sender_cut) {
        Some(tx) => {
            let sent: Vec<u64> = tx
                .iter()
                .filter(|s| s.publish_ns <= end)
                .map(|s| s.sample.seq)
                .collect();
            let lost = sent.iter().filter(|s| !seqs.contains(s)).count() as u64;
            (Some(sent.len() as u64), Some(lost))
        }
        None => (None, None),
    };
    let missed = run
        .loop_stats
        .get(&to)
        .and_then(|l| l.edge(from))
        .map(|e| e.missed);
    // The samples of the run itself: the initial state (t = 0) is published ahead of the
    // start (0.5 s and more for a launch), and its reception would stretch the span.
    let running = || rx.iter().filter(|r| r.sample.t > 0.0).map(|r| r.log_ns);
    let span_s = match (running().min(), running().max()) {
        (Some(a), Some(b)) if b > a => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    let rate_hz = (span_s > 0.0).then(|| (running().count() as f64 - 1.0) / span_s);
    let mut fates = BTreeMap::new();
    let mut ages = Vec::new();
    let logged: Vec<&Logged<RxEvent>> = run
        .rx_events
        .get(&to)
        .into_iter()
        .flatten()
        .filter(|e| e.value.source == from)
        .collect();
    let events: Vec<&RxEvent> = logged.iter().map(|e| &e.value).collect();
    let refused = run.refused_on_arrival.get(&to);
    let on_link: Vec<&RxEvent> = logged
        .iter()
        .filter(|e| {
            e.value.fate() != Some(Fate::DroppedQueue)
                && !refused.is_some_and(|at| at.contains(&e.log_ns))
        })
        .map(|e| &e.value)
        .collect();
    for &e in &events {
        *fates.entry(e.fate_name.clone()).or_insert(0) += 1;
        if e.fate() == Some(Fate::Delivered) && e.age_used_ns >= 0 {
            ages.push(e.age_used_ns);
        }
    }
    EdgeFigures {
        from,
        to,
        received: (!simulated).then_some(seqs.len() as u64),
        duplicates,
        sent,
        lost,
        missed,
        rate_hz,
        latency,
        fates,
        age_used: Distribution::of_ns(ages),
        netem: run.scenario.spec.netem.as_ref().map(|n| {
            let cfg = n.edge_config(netem::EdgeId::new(from, to));
            NetemFigures::of(cfg, &on_link, losses)
        }),
    }
}

/// A duration histogram from LoopStats, ms.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Timing {
    /// Samples.
    pub count: u64,
    /// Median, ms.
    pub p50_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Largest, ms.
    pub max_ms: f64,
    /// Mean, ms.
    pub mean_ms: f64,
}

impl From<&HistogramSummary> for Timing {
    fn from(h: &HistogramSummary) -> Self {
        Timing {
            count: h.count,
            p50_ms: h.p50_ns as f64 * 1e-6,
            p99_ms: h.p99_ns as f64 * 1e-6,
            max_ms: h.max_ns as f64 * 1e-6,
            mean_ms: h.mean_ns * 1e-6,
        }
    }
}

/// One node's loop, from its last LoopStats report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProcessFigures {
    /// Node id.
    pub node: u32,
    /// True when the report is the final one (false: the process did not finish).
    pub is_final: bool,
    /// Scenario time of the report, s.
    pub t: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Steps that ended after the next tick was due.
    pub overruns: u64,
    /// Ticks skipped to catch up.
    pub skipped_ticks: u64,
    /// Received messages delivered / dropped by netem / invalid / stale.
    pub rx_delivered: u64,
    /// Dropped by the netem model.
    pub rx_dropped_netem: u64,
    /// Rejected by validation.
    pub rx_dropped_invalid: u64,
    /// Older than the slot's sample.
    pub rx_dropped_stale: u64,
    /// Accepted samples lost between the receive callbacks and the loop.
    pub rx_dropped_queue: u64,
    /// Own samples the publisher's queue refused.
    pub publish_dropped: u64,
    /// Tick start lateness.
    pub lateness: Timing,
    /// Step compute time.
    pub compute: Timing,
    /// Age of neighbour samples read; `None` where the report has none (the leader's, which
    /// reads no neighbour, and the periodic ones).
    pub neighbour_age: Option<Timing>,
    /// The host's steal time (all CPUs) during the run, ms.
    pub steal_ms: f64,
    /// The largest steal time within one second of the run, ms.
    pub steal_max_per_s_ms: f64,
    /// Heap allocations of the loop thread from its first tick to the report (the
    /// real-time rule: 0); `None` where the process did not count them.
    pub allocations: Option<u64>,
}

/// Figures of every node that reported loop statistics.
pub fn processes(run: &RunData) -> Vec<ProcessFigures> {
    run.loop_stats
        .values()
        .map(|l| ProcessFigures {
            node: l.node,
            is_final: l.is_final,
            t: l.t,
            ticks: l.ticks,
            overruns: l.overruns,
            skipped_ticks: l.skipped_ticks,
            rx_delivered: l.rx_delivered,
            rx_dropped_netem: l.rx_dropped_netem,
            rx_dropped_invalid: l.rx_dropped_invalid,
            rx_dropped_stale: l.rx_dropped_stale,
            rx_dropped_queue: l.rx_dropped_queue,
            publish_dropped: l.publish_dropped,
            lateness: (&l.lateness_ns).into(),
            compute: (&l.compute_ns).into(),
            neighbour_age: (l.neighbour_age_ns.count > 0).then(|| (&l.neighbour_age_ns).into()),
            steal_ms: l.steal_ns as f64 * 1e-6,
            steal_max_per_s_ms: l.steal_max_per_s_ns as f64 * 1e-6,
            allocations: u64::try_from(l.allocations).ok(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{Distribution, NetemFigures};
    use runtime::record::{Fate, RxEvent, RxReport};

    /// The measured loss is the loss model's, over distinct samples: a duplicate the rate
    /// stage dropped, or a drop for another reason, is not a loss.
    #[test]
    fn measured_loss_counts_the_loss_models_drops_once_per_sample() {
        let event = |seq: u64, fate: Fate, reason: &str| {
            let r = RxReport {
                node: 2,
                source: 1,
                seq,
                fate,
                netem_delay_ns: 0,
                age_used_ns: -1,
                payload_size: 100,
            };
            RxEvent::from_report(&r, reason)
        };
        let events = [
            event(0, Fate::Delivered, ""),
            event(0, Fate::DroppedNetem, "rate_limit"),
            event(1, Fate::DroppedNetem, "loss"),
            event(2, Fate::DroppedNetem, "outage"),
            event(3, Fate::Delivered, ""),
        ];
        let on_link: Vec<&RxEvent> = events.iter().collect();
        let f = NetemFigures::of(
            &netem::EdgeConfig::default(),
            &on_link,
            &mut super::MeanLosses::default(),
        );
        assert_eq!(f.measured_loss, Some(0.25));
    }

    #[test]
    fn nearest_rank_percentiles() {
        let d = Distribution::of_ns((1..=100).map(|i| i * 1_000_000).collect()).unwrap();
        assert_eq!(
            (d.count, d.p50_ms, d.p90_ms, d.p99_ms, d.max_ms),
            (100, 50.0, 90.0, 99.0, 100.0)
        );
        let one = Distribution::of_ns(vec![-2_000_000]).unwrap();
        assert_eq!((one.p50_ms, one.max_ms), (-2.0, -2.0));
        assert!(Distribution::of_ns(vec![]).is_none());
    }
}
