//! What the network did to a run: per edge the fate of every sample (netem's verdicts,
//! validation, use by the controller), and per follower how long it had no live path to
//! the leader (the warning of THEORY.md 5). Built once at the end of a run from the
//! inboxes' counters; the counters themselves are updated without allocation.

use crate::node::inbox::{EdgeCounts, InEdge};
use crate::wire::StateReject;
use netem::DropReason;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The fates of the samples of one edge `from -> to` (0 = leader), see [`EdgeCounts`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EdgeReport {
    /// Sending node.
    pub from: u32,
    /// Receiving follower.
    pub to: u32,
    /// Samples offered.
    pub offered: u64,
    /// Extra copies made by netem's duplicate stage.
    pub duplicated: u64,
    /// Dropped by netem, by reason (`loss`, `outage`, `topology_down`, `queue_full`,
    /// `rate_limit`).
    pub dropped: BTreeMap<String, u64>,
    /// Still held by the link (0 once the run ended: see `flushed`).
    pub in_flight: u64,
    /// Still held by the link when the run ended, taken off unreleased.
    pub flushed: u64,
    /// Released by the link.
    pub delivered: u64,
    /// Delivered with a flipped bit.
    pub corrupted: u64,
    /// Refused by validation, by reason (`malformed`, `wrong_version`, `bad_shape`,
    /// `non_finite`, `node_id_mismatch`, `ahead_of_clock`, `implausible`).
    pub rejected: BTreeMap<String, u64>,
    /// Delivered and valid.
    pub accepted: u64,
    /// Accepted and read by a control step.
    pub used: u64,
    /// Accepted and replaced before any control step read it.
    pub superseded: u64,
    /// Released after a newer sample of the same sender (reordered or duplicated), so
    /// not stored.
    pub stale: u64,
    /// Accepted, not yet read (0 once the run ended: see `unused`).
    pub pending: u64,
    /// Accepted and never read: still in the slot when the run ended.
    pub unused: u64,
    /// Whether the counts add up ([`EdgeCounts::balanced`]): nothing lost silently.
    pub balanced: bool,
}

impl EdgeReport {
    /// The report of edge `from -> to` from its counters.
    pub fn new(from: u32, to: u32, c: &EdgeCounts) -> Self {
        EdgeReport {
            from,
            to,
            offered: c.offered,
            duplicated: c.duplicated,
            dropped: DropReason::ALL
                .iter()
                .map(|&r| (r.as_str().to_owned(), c.dropped(r)))
                .collect(),
            in_flight: c.in_flight,
            flushed: c.flushed,
            delivered: c.delivered,
            corrupted: c.corrupted,
            rejected: StateReject::ALL
                .iter()
                .map(|&r| (r.name().to_owned(), c.rejected(r)))
                .collect(),
            accepted: c.accepted,
            used: c.used,
            superseded: c.superseded,
            stale: c.stale,
            pending: c.pending,
            unused: c.unused,
            balanced: c.balanced(),
        }
    }

    /// The report of an inbox's edge.
    pub fn of(to: u32, e: &InEdge) -> Self {
        Self::new(e.source(), to, &e.counts())
    }
}

/// Per follower: the "no live path to the leader" warning, counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct NodeReport {
    /// Follower id.
    pub node: u32,
    /// Control steps during which the node had no live path from the leader.
    pub steps_without_leader_path: u64,
    /// Times the node lost its last live path to the leader (each one a warning).
    pub leader_path_lost: u64,
    /// Processing-delay requests older than the node's own-state history.
    pub own_history_short: u64,
}

impl NodeReport {
    /// Records one step: whether the node had a live path to the leader.
    pub fn record_path(&mut self, reached: bool, reached_before: bool) {
        if !reached {
            self.steps_without_leader_path += 1;
            if reached_before {
                self.leader_path_lost += 1;
            }
        }
    }
}

/// Everything the network did in one run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct NetworkReport {
    /// Every edge and leader pin, by receiving follower, the pin first, then ascending
    /// source.
    pub edges: Vec<EdgeReport>,
    /// Every follower, ascending id.
    pub nodes: Vec<NodeReport>,
}

impl NetworkReport {
    /// The report of edge `from -> to`.
    pub fn edge(&self, from: u32, to: u32) -> Option<&EdgeReport> {
        self.edges.iter().find(|e| e.from == from && e.to == to)
    }

    /// The report of follower `node`.
    pub fn node(&self, node: u32) -> Option<&NodeReport> {
        self.nodes.iter().find(|n| n.node == node)
    }

    /// The per-edge and per-node table `coop sim` prints for a run with a `[netem]`
    /// section or link timeouts (`at_end`: on the link or unread in the slot when the run
    /// ended).
    pub fn table(&self) -> String {
        let mut out = format!(
            "{:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {:>8}\n",
            "edge",
            "offered",
            "dropped",
            "corrupt",
            "rejected",
            "stale",
            "accepted",
            "used",
            "supers.",
            "at_end"
        );
        for e in &self.edges {
            out += &format!(
                "{:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {:>8}\n",
                format!("{}->{}", e.from, e.to),
                e.offered,
                e.dropped.values().sum::<u64>(),
                e.corrupted,
                e.rejected.values().sum::<u64>(),
                e.stale,
                e.accepted,
                e.used,
                e.superseded,
                e.in_flight + e.flushed + e.pending + e.unused,
            );
        }
        for n in self.nodes.iter().filter(|n| n.leader_path_lost > 0) {
            out += &format!(
                "warning: node {} lost its live path to the leader {} time(s), {} steps without one\n",
                n.node, n.leader_path_lost, n.steps_without_leader_path
            );
        }
        out
    }
}
