//! The end-of-run report each process writes as `<out>/<role>-<node>.report.json`, which
//! `coop launch` turns into the run summary.

use crate::record::ProcessRole;
use crate::rt::sched::Grant;
use crate::rt::steal::StealStats;
use crate::rt::throttling::RtThrottling;
use crate::rt::LoopStatsSnapshot;
use common::metrics::AgentSummary;
use serde::{Deserialize, Serialize};

/// What one incoming edge saw: the transport's counts (what arrived over Zenoh and passed
/// validation) and the receive side's (netem, staleness, use by the controller), the same
/// counts `coop sim` reports.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct EdgeReport {
    /// Sending node (0 = leader).
    pub source: u32,
    /// Samples received on the edge's subscription.
    pub received: u64,
    /// Samples accepted by validation and queued for the loop.
    pub accepted: u64,
    /// Samples rejected by validation, by reason.
    pub rejected: std::collections::BTreeMap<String, u64>,
    /// Sequence numbers skipped between accepted samples: samples lost on the way (dropped
    /// by a full Zenoh queue of the sender or a router, or by the sender's hand-off queue)
    /// or never sent (a sender that restarted joins at the current period); a sample
    /// refused on arrival leaves a gap too (and is in `rejected` as well). None before the
    /// first sample accepted once the agent knows the run's start (joining late is not a
    /// loss).
    #[serde(default)]
    pub missed: u64,
    /// Accepted samples that arrived after one with a higher sequence number (reordered
    /// on the way, or behind a forged number from ahead). A skipped number that turns up
    /// later is counted in `missed` and here too, so `missed - out_of_order` is a lower
    /// bound of the samples that never arrived.
    #[serde(default)]
    pub out_of_order: u64,
    /// Accepted samples lost on the way to the loop (the arrival queue full, or arrived
    /// after the last step): the edge's share of the report's `rx_queue_dropped`, so that
    /// `accepted = fates.offered + queue_dropped`.
    #[serde(default)]
    pub queue_dropped: u64,
    /// Times the sender's liveliness token was deleted (it crashed, was stopped, or lost
    /// the network).
    pub left: u64,
    /// What became of the samples the loop took from the queue (offered to the edge's
    /// inbox): netem verdicts, stale, used, superseded, unused at the end.
    pub fates: common::network_report::EdgeReport,
}

/// Why a process's run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ended {
    /// The scenario's horizon was reached.
    Completed,
    /// SIGINT or SIGTERM (or the launcher) stopped it first.
    Signal,
    /// The node's state diverged: NaN, infinite or beyond
    /// [`common::node::follower::DIVERGED_BEYOND`] (agents only).
    Diverged,
}

impl Ended {
    /// How the report names it.
    pub fn name(self) -> &'static str {
        match self {
            Ended::Completed => "completed",
            Ended::Signal => "signal",
            Ended::Diverged => "diverged",
        }
    }
}

/// A process's end-of-run report.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProcessReport {
    /// Leader or agent.
    pub role: ProcessRole,
    /// Node id.
    pub node: u32,
    /// Scenario name.
    pub scenario: String,
    /// Why the run ended.
    pub ended: Ended,
    /// Scenario time reached, s.
    pub t_end_s: f64,
    /// Per-agent summary (agents only; the tracking error against the scenario's reference).
    pub summary: Option<AgentSummary>,
    /// Loop statistics.
    pub loop_stats: LoopStatsSnapshot,
    /// Samples published.
    pub published: u64,
    /// Samples never sent: the loop could not hand them to the publisher (queue full), or
    /// their put failed.
    pub publish_dropped: u64,
    /// Accepted samples lost between the receive callbacks and the loop (arrival queue
    /// full, or arrived after the last step); each is recorded as `dropped_queue`.
    pub rx_queue_dropped: u64,
    /// Records the MCAP log lost (`--record`): loop records and messages its full queues
    /// refused, or that came after its writer failed. Counted in the file's
    /// `coop.recorder_stats` too; what `coop analyze` counts from the file is short by
    /// them. 0 without a record.
    #[serde(default)]
    pub record_dropped: u64,
    /// Incoming edges (agents only).
    pub edges: Vec<EdgeReport>,
    /// The "no live path to the leader" warning, counted (agents only): steps without a
    /// path and losses, as the node learnt them from its in-neighbours (THEORY.md 5).
    pub leader_path: Option<common::network_report::NodeReport>,
    /// What the host did beside the loop (its fields sit at the top level of the JSON).
    #[serde(flatten)]
    pub host: HostReport,
}

/// The host conditions of a run, to tell a stalled host from a slow step when reading
/// `loop_stats.overruns`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HostReport {
    /// The host's steal time during the run (machine-wide): a stalled VM.
    pub steal: StealStats,
    /// The `--cpu-latency-us` request: its bound (us) and whether it was granted.
    pub cpu_latency: Option<(u32, Grant)>,
    /// Linux's real-time throttling at the start (`None` where `/proc` lacks it): while it
    /// is on, a busy machine can hold a SCHED_FIFO loop off for up to
    /// [`RtThrottling::max_stall_us`] per period (50 ms per second by default).
    #[serde(default)]
    pub rt_throttling: Option<RtThrottling>,
}

impl ProcessReport {
    /// File name in the run directory.
    pub fn file_name(role: ProcessRole, node: u32) -> String {
        format!("{}-{node}.report.json", role.name())
    }
}

impl ProcessReport {
    /// Reads the report node `node` of `role` wrote into the run directory `dir`.
    pub fn read(dir: &std::path::Path, role: ProcessRole, node: u32) -> anyhow::Result<Self> {
        use anyhow::Context;
        let path = dir.join(ProcessReport::file_name(role, node));
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{} {node} wrote no report ({})",
                role.name(),
                path.display()
            )
        })?;
        serde_json::from_str(&text).with_context(|| format!("cannot read {}", path.display()))
    }

    /// Writes the report into the run directory `dir`, if any.
    pub fn write(&self, dir: Option<&std::path::Path>) -> anyhow::Result<()> {
        use anyhow::Context;
        if let Some(dir) = dir {
            let path = dir.join(ProcessReport::file_name(self.role, self.node));
            std::fs::write(&path, serde_json::to_string_pretty(self)?)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        Ok(())
    }
}
