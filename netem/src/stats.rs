//! Per-link counters, updated on the hot path without allocation.

use crate::verdict::DropReason;

/// Messages dropped on one link, per reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DropCounts {
    /// Dropped by the loss model.
    pub loss: u64,
    /// Dropped during an outage or intermittent off time.
    pub outage: u64,
    /// Dropped while the edge was switched down.
    pub topology_down: u64,
    /// Dropped because the link's queue was at capacity.
    pub queue_full: u64,
    /// Dropped because the rate stage held `queue_limit` messages.
    pub rate_limit: u64,
}

impl DropCounts {
    /// The counter of `reason`.
    pub fn get(&self, reason: DropReason) -> u64 {
        match reason {
            DropReason::Loss => self.loss,
            DropReason::Outage => self.outage,
            DropReason::TopologyDown => self.topology_down,
            DropReason::QueueFull => self.queue_full,
            DropReason::RateLimit => self.rate_limit,
        }
    }

    /// Sum over all reasons.
    pub fn total(&self) -> u64 {
        DropReason::ALL.iter().map(|&r| self.get(r)).sum()
    }

    pub(crate) fn add(&mut self, reason: DropReason) {
        let c = match reason {
            DropReason::Loss => &mut self.loss,
            DropReason::Outage => &mut self.outage,
            DropReason::TopologyDown => &mut self.topology_down,
            DropReason::QueueFull => &mut self.queue_full,
            DropReason::RateLimit => &mut self.rate_limit,
        };
        *c += 1;
    }
}

/// Counters of one link. They always balance:
/// `offered + duplicated == delivered + dropped.total() + queued`
/// (a duplicate is an extra message that is then delivered, dropped or queued like any other).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Messages passed to `offer`.
    pub offered: u64,
    /// Extra copies made by the duplicate stage.
    pub duplicated: u64,
    /// Messages (copies included) queued with a bit to flip (`Verdict::Corrupted`). They are
    /// delivered like the others, so they are not part of the balance below.
    pub corrupted: u64,
    /// Messages returned by `poll`.
    pub delivered: u64,
    /// Messages dropped, per reason.
    pub dropped: DropCounts,
    /// Messages held now, waiting for their release time.
    pub queued: u64,
}

impl LinkStats {
    /// Whether the counters balance (see the type's doc); always true for a link's stats.
    pub fn balanced(&self) -> bool {
        self.offered + self.duplicated == self.delivered + self.dropped.total() + self.queued
    }
}
