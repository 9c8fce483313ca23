//! The end-of-run report each process writes as `<out>/<role>-<node>.report.json`, which
//! `coop launch` turns into the run summary.

use crate::rt::sched::Grant;
use crate::rt::steal::StealStats;
use crate::rt::LoopStatsSnapshot;
use common::metrics::AgentSummary;
use serde::{Deserialize, Serialize};

/// What one incoming edge saw.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct EdgeReport {
    /// Sending node (0 = leader).
    pub source: u32,
    /// Samples received on the edge's subscription.
    pub received: u64,
    /// Samples accepted and handed to the slot.
    pub accepted: u64,
    /// Samples rejected by validation, by reason.
    pub rejected: std::collections::BTreeMap<String, u64>,
    /// Distinct samples a control step used.
    pub used: u64,
}

/// A process's end-of-run report.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProcessReport {
    /// `agent` or `leader`.
    pub role: String,
    /// Node id.
    pub node: u32,
    /// Scenario name.
    pub scenario: String,
    /// Why the run ended: `completed`, `signal`.
    pub ended: String,
    /// Scenario time reached, s.
    pub t_end_s: f64,
    /// Per-agent summary (agents only; the tracking error against the scenario's reference).
    pub summary: Option<AgentSummary>,
    /// Loop statistics.
    pub loop_stats: LoopStatsSnapshot,
    /// Samples published.
    pub published: u64,
    /// Samples the loop could not hand to the publisher (queue full).
    pub publish_dropped: u64,
    /// Incoming edges (agents only).
    pub edges: Vec<EdgeReport>,
    /// The host's steal time during the run (machine-wide), to tell a stalled VM from a
    /// slow step when reading `loop_stats.overruns`.
    pub steal: StealStats,
    /// The `--cpu-latency-us` request: its bound (us) and whether it was granted.
    pub cpu_latency: Option<(u32, Grant)>,
}

impl ProcessReport {
    /// File name in the run directory.
    pub fn file_name(role: &str, node: u32) -> String {
        format!("{role}-{node}.report.json")
    }
}

impl ProcessReport {
    /// Writes the report into the run directory `dir`, if any.
    pub fn write(&self, dir: Option<&std::path::Path>) -> anyhow::Result<()> {
        use anyhow::Context;
        if let Some(dir) = dir {
            let path = dir.join(ProcessReport::file_name(&self.role, self.node));
            std::fs::write(&path, serde_json::to_string_pretty(self)?)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        Ok(())
    }
}
