//! `coop_msgs/msg/LoopStats`: timing and reception statistics of one node's loop.

use super::{decode, encode_into, DecodeError, HistogramSummary, SCHEMA_SEPARATOR};
use serde::{Deserialize, Serialize};

/// Receive totals over a node's edges, for [`LoopStats`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxTotals {
    /// Samples a step used.
    pub delivered: u64,
    /// Dropped by netem.
    pub netem: u64,
    /// Refused by validation (on arrival, or after netem corrupted them).
    pub invalid: u64,
    /// Released after a newer sample of the same sender.
    pub stale: u64,
    /// Accepted, then lost before the loop (arrival queue full, or after the last step).
    pub queue: u64,
}

impl RxTotals {
    /// Adds one incoming edge: its inbox's `counts` and the samples the transport refused
    /// on arrival (before the inbox).
    pub fn add_edge(&mut self, counts: &common::node::inbox::EdgeCounts, refused_on_arrival: u64) {
        self.delivered += counts.used;
        self.netem += counts.dropped.iter().sum::<u64>();
        self.invalid += counts.rejected.iter().sum::<u64>() + refused_on_arrival;
        self.stale += counts.stale;
    }
}

/// Most incoming edges whose counts a [`LoopStats`] carries (the graphs of the experiments
/// have a handful per node; a fixed size keeps the record `Copy`).
pub const MAX_EDGES: usize = 16;

/// What one incoming edge's samples became over the run: what the transport never got or
/// refused (its counts, `crate::transport::subscriber::EdgeStats`), then the inbox's
/// (`common::node::inbox::EdgeCounts`): netem's verdicts and the controller's use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EdgeRxStats {
    /// Sending node (0 = leader).
    pub source: u32,
    /// Sequence numbers skipped between the samples the transport accepted: lost on the
    /// way (a full Zenoh queue of the sender or a router, the sender's hand-off queue),
    /// never sent (a sender that restarted), refused on arrival (also in `refused`), or
    /// come later, out of order.
    pub missed: u64,
    /// Received, then refused by validation on arrival (every reason), before the inbox.
    pub refused: u64,
    /// Copies offered to the edge's netem link: samples plus the duplicates netem made (or,
    /// without a link, the samples handed over).
    pub offered: u64,
    /// Dropped by netem (every reason).
    pub dropped_netem: u64,
    /// Released by the link.
    pub delivered: u64,
    /// Released with a flipped bit (netem corruption).
    pub corrupted: u64,
    /// Released, then refused by validation.
    pub rejected: u64,
    /// Released after a newer sample of the same sender.
    pub stale: u64,
    /// Read by a control step.
    pub used: u64,
    /// Replaced before any step read them.
    pub superseded: u64,
    /// Never read: in the slot or on the link when the run ended.
    pub unused: u64,
}

impl EdgeRxStats {
    /// Name of this nested type as a field type and on its `MSG:` line.
    pub const TYPE_NAME: &'static str = "coop_msgs/EdgeRxStats";

    /// `ros2msg` definition of this type (for inclusion after a `MSG:` line).
    pub const SCHEMA: &'static str = "\
# What one incoming edge's samples became (entries past edge_count are all 0).
uint32 source          # sending node (0 = leader)
uint64 missed          # sequence numbers skipped between accepted samples
uint64 refused         # received, refused by validation on arrival
uint64 offered         # copies offered to the edge's netem link (duplicates included)
uint64 dropped_netem   # dropped by netem, every reason
uint64 delivered       # released by the link
uint64 corrupted       # released with a flipped bit
uint64 rejected        # released, then refused by validation
uint64 stale           # released after a newer sample of the same sender
uint64 used            # read by a control step
uint64 superseded      # replaced before any step read them
uint64 unused          # never read: in the slot or on the link at the end
";

    /// The record of edge `source`'s counts: the transport's `(missed, refused)` and the
    /// inbox's `f`, as a process report gives them.
    pub fn of(
        source: u32,
        (missed, refused): (u64, u64),
        f: &common::network_report::EdgeReport,
    ) -> EdgeRxStats {
        EdgeRxStats {
            source,
            missed,
            refused,
            offered: f.offered + f.duplicated,
            dropped_netem: f.dropped.values().sum(),
            delivered: f.delivered,
            corrupted: f.corrupted,
            rejected: f.rejected.values().sum(),
            stale: f.stale,
            used: f.used,
            superseded: f.superseded,
            unused: f.unused + f.flushed,
        }
    }
}

/// Loop statistics since the start of the run: recorded about once a second while the loop
/// runs (`is_final` false, the figures of the tick the loop published as its snapshot, no
/// per-edge counts: `edge_count` 0) and once at its end (`is_final`, with the per-edge
/// counts; its `t`, the end of the run, is after every periodic one's, the start of the
/// period stepped). A reader keeps a node's latest; a killed process has no final one.
///
/// All-`Copy`, so the loop thread can hand it to the recorder without allocating.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopStats {
    /// Layout version, [`super::RECORD_VERSION`].
    pub version: u16,
    /// Node id of the loop.
    pub node: u32,
    /// Scenario time of the report, s.
    pub t: f64,
    /// True for the last report of the run.
    pub is_final: bool,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks whose step finished after the next tick was due.
    pub overruns: u64,
    /// Ticks skipped to catch up after overruns.
    pub skipped_ticks: u64,
    /// Received messages delivered to a neighbour slot.
    pub rx_delivered: u64,
    /// Received messages dropped by netem.
    pub rx_dropped_netem: u64,
    /// Received messages rejected by validation.
    pub rx_dropped_invalid: u64,
    /// Received messages older than the slot's sample.
    pub rx_dropped_stale: u64,
    /// Accepted samples lost between the receive callbacks and the loop (arrival queue
    /// full, or arrived after the last step); the final report's count.
    pub rx_dropped_queue: u64,
    /// Own samples never sent: the loop could not hand them to the publisher (its queue
    /// full) or their put failed; the final report's count.
    pub publish_dropped: u64,
    /// Lateness of the tick start against its deadline, ns.
    pub lateness_ns: HistogramSummary,
    /// Duration of the step (read slots, step, publish), ns.
    pub compute_ns: HistogramSummary,
    /// Age of the neighbour samples a step read, ns.
    pub neighbour_age_ns: HistogramSummary,
    /// The host's steal time (all CPUs) since the loop started, ns: time the hypervisor did
    /// not run this VM's CPUs while they had work. Overruns with steal are a stalled host,
    /// overruns without it a slow step.
    pub steal_ns: u64,
    /// The largest steal time within one second of the run, ns.
    pub steal_max_per_s_ns: u64,
    /// Heap allocations the loop thread made from its first tick to this report (the
    /// real-time rule: 0), as its process's counting allocator saw them
    /// ([`crate::rt::LoopStats::allocations`]); -1 where the process does not count them.
    pub allocations: i64,
    /// Incoming edges counted in `edges` (at most [`MAX_EDGES`]).
    pub edge_count: u32,
    /// Per incoming edge, what its samples became (first `edge_count` entries).
    pub edges: [EdgeRxStats; MAX_EDGES],
}

impl LoopStats {
    /// The record of a loop's statistics `stats` at scenario time `t` (s), with the
    /// process's receive totals `rx` and the host's steal time so far.
    pub fn from_loop(
        node: u32,
        t: f64,
        is_final: bool,
        stats: &crate::rt::LoopStatsSnapshot,
        rx: &RxTotals,
        steal: &crate::rt::steal::StealStats,
    ) -> Self {
        LoopStats {
            version: super::RECORD_VERSION,
            node,
            t,
            is_final,
            ticks: stats.ticks_run,
            overruns: stats.overruns,
            skipped_ticks: stats.skipped,
            rx_delivered: rx.delivered,
            rx_dropped_netem: rx.netem,
            rx_dropped_invalid: rx.invalid,
            rx_dropped_stale: rx.stale,
            rx_dropped_queue: rx.queue,
            publish_dropped: 0,
            lateness_ns: stats.lateness,
            compute_ns: stats.compute,
            neighbour_age_ns: HistogramSummary::default(),
            steal_ns: steal.total_ns,
            steal_max_per_s_ns: steal.max_per_s_ns,
            allocations: stats
                .allocations
                .map_or(-1, |n| i64::try_from(n).unwrap_or(i64::MAX)),
            edge_count: 0,
            edges: [EdgeRxStats::default(); MAX_EDGES],
        }
    }

    /// The counts of the incoming edge from `source` (among the first `edge_count`).
    pub fn edge(&self, source: u32) -> Option<&EdgeRxStats> {
        self.edges
            .iter()
            .take(self.edge_count as usize)
            .find(|e| e.source == source)
    }

    /// Sets the per-edge counts (the first [`MAX_EDGES`]; more is a configuration no
    /// experiment has, and the totals still count every edge).
    pub fn set_edges(&mut self, edges: impl IntoIterator<Item = EdgeRxStats>) {
        let mut n = 0;
        for (slot, e) in self.edges.iter_mut().zip(edges) {
            *slot = e;
            n += 1;
        }
        self.edge_count = n;
    }

    /// Schema name in MCAP and Foxglove.
    pub const SCHEMA_NAME: &'static str = "coop_msgs/msg/LoopStats";

    /// `ros2msg` schema text with its nested type.
    pub fn schema() -> String {
        format!(
            "# Loop statistics of one node since the start of the run.\n\
             uint16 version\n\
             uint32 node\n\
             float64 t                # scenario time of the report, s\n\
             bool is_final            # last report of the run (false: one of the periodic ones, without edges)\n\
             uint64 ticks\n\
             uint64 overruns          # steps that ended after the next tick was due\n\
             uint64 skipped_ticks\n\
             uint64 rx_delivered\n\
             uint64 rx_dropped_netem\n\
             uint64 rx_dropped_invalid\n\
             uint64 rx_dropped_stale\n\
             uint64 rx_dropped_queue  # lost between the receive callbacks and the loop\n\
             uint64 publish_dropped   # own samples never sent (publisher queue full, put failed)\n\
             {h} lateness_ns\n\
             {h} compute_ns\n\
             {h} neighbour_age_ns\n\
             uint64 steal_ns          # host steal time (all CPUs) during the run, ns\n\
             uint64 steal_max_per_s_ns # largest steal within one second, ns\n\
             int64 allocations        # heap allocations of the loop thread since its first tick (real-time rule: 0; -1: not counted)\n\
             uint32 edge_count        # incoming edges counted in edges\n\
             {e}[{MAX_EDGES}] edges\n\
             {SCHEMA_SEPARATOR}\n\
             MSG: {h}\n{}\
             {SCHEMA_SEPARATOR}\n\
             MSG: {e}\n{}",
            HistogramSummary::SCHEMA,
            EdgeRxStats::SCHEMA,
            h = HistogramSummary::TYPE_NAME,
            e = EdgeRxStats::TYPE_NAME,
        )
    }

    /// CDR bytes of this message into `buf` (replacing its content).
    pub fn encode_into(&self, buf: &mut Vec<u8>) -> Result<(), cdr::Error> {
        encode_into(self, buf)
    }

    /// Decodes a payload and checks the version.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode("LoopStats", bytes, |m: &LoopStats| m.version)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{schema_check, RECORD_VERSION};
    use super::*;

    fn stats() -> LoopStats {
        let h = HistogramSummary {
            count: 10,
            min_ns: 1,
            p50_ns: 10,
            p90_ns: 80,
            p99_ns: 90,
            max_ns: 90,
            mean_ns: 20.5,
        };
        LoopStats {
            version: RECORD_VERSION,
            node: 1,
            t: 2.0,
            is_final: true,
            ticks: 2000,
            overruns: 3,
            skipped_ticks: 1,
            rx_delivered: 1990,
            rx_dropped_netem: 5,
            rx_dropped_invalid: 1,
            rx_dropped_stale: 2,
            rx_dropped_queue: 3,
            publish_dropped: 4,
            lateness_ns: h,
            compute_ns: h,
            neighbour_age_ns: h,
            steal_ns: 30_000_000,
            steal_max_per_s_ns: 20_000_000,
            allocations: 7,
            edge_count: 0,
            edges: [EdgeRxStats::default(); MAX_EDGES],
        }
        .with_edge(EdgeRxStats {
            source: 2,
            missed: 3,
            refused: 4,
            offered: 2000,
            dropped_netem: 200,
            delivered: 1800,
            used: 1700,
            superseded: 99,
            unused: 1,
            ..EdgeRxStats::default()
        })
    }

    impl LoopStats {
        fn with_edge(mut self, e: EdgeRxStats) -> LoopStats {
            self.set_edges([e]);
            self
        }
    }

    #[test]
    fn schema_matches_struct_and_bytes() {
        let text = LoopStats::schema();
        let schema = schema_check::parse(LoopStats::SCHEMA_NAME, &text);
        schema_check::assert_fields::<LoopStats>(&schema, LoopStats::SCHEMA_NAME);
        schema_check::assert_fields::<HistogramSummary>(&schema, HistogramSummary::TYPE_NAME);
        schema_check::assert_fields::<EdgeRxStats>(&schema, EdgeRxStats::TYPE_NAME);
        let mut buf = Vec::new();
        stats().encode_into(&mut buf).unwrap();
        assert_eq!(schema_check::walk(&schema, &buf), buf.len());
    }

    /// A loop whose process does not count allocations (this test binary's allocator is
    /// the system's) records -1, not a 0 that would claim the real-time rule held.
    #[test]
    fn uncounted_allocations_record_minus_one() {
        use crate::rt::{spawn_loop, Flow, LoopConfig, Tick};
        let cfg = LoopConfig {
            max_ticks: Some(2),
            ..LoopConfig::new("uncounted", 1_000_000)
        };
        let stats = spawn_loop(cfg, |_: &Tick| Flow::Continue)
            .unwrap()
            .join()
            .unwrap();
        assert_eq!(stats.allocations, None);
        let steal = crate::rt::steal::StealStats::default();
        let snap = stats.snapshot(0);
        let record = LoopStats::from_loop(1, 0.0, true, &snap, &RxTotals::default(), &steal);
        assert_eq!(record.allocations, -1);
    }

    #[test]
    fn round_trip() {
        let mut buf = Vec::new();
        stats().encode_into(&mut buf).unwrap();
        assert_eq!(LoopStats::decode(&buf).unwrap(), stats());
        assert!(LoopStats::decode(&buf[..buf.len() - 1]).is_err());
    }
}
