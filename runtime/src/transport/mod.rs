//! The Zenoh transport: how a node's [`Sample`](common::sample::Sample)s reach its
//! out-neighbours, and how processes find each other and agree on t = 0.
//!
//! The hops, each in its own module:
//! - [`session`]: open a Zenoh session, embedded peer on loopback by default or a standard
//!   Zenoh JSON5 file for routers, QUIC with certificates or several machines;
//! - [`keys`]: every key expression, each built by one function;
//! - [`publisher`]: a thread drains the loop's [`Handoff`](crate::rt::handoff::Handoff),
//!   encodes `NodeState` and puts it, so the loop thread never touches Zenoh;
//! - [`attachment`]: the 16-byte (seq, stamp) attachment every state put carries (a wire
//!   format, so it lives in [`common::wire`] beside the payloads; re-exported here);
//! - [`subscriber`]: one subscriber per incoming edge; validates, counts, then hands each
//!   accepted sample to a [`stage::RxStage`] (the netem seam; by default the neighbour slot);
//! - [`liveliness`]: a token per node, waiting for nodes, flagging lost neighbours;
//! - [`start`]: the leader's start announcement and the agents' wait for it.
//!
//! Zenoh is driven through its synchronous `Wait` API: every call here blocks the calling
//! (non-loop) thread, and Zenoh's own runtime threads run the I/O and the callbacks.

pub use common::wire::attachment;
pub mod keys;
pub mod liveliness;
pub mod publisher;
pub mod session;
pub mod stage;
pub mod start;
pub mod subscriber;

use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Everything that can go wrong in the transport, each naming what and where.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The scenario name cannot be one chunk of a Zenoh key expression.
    #[error("scenario name {name:?} cannot be used in Zenoh keys: {reason}")]
    ScenarioName {
        /// The offending name.
        name: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A field of the embedded transport configuration is unusable.
    #[error("transport config: {field} = {value:?}: {reason}")]
    Config {
        /// Which field (e.g. `connect`).
        field: &'static str,
        /// The offending value.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A Zenoh JSON5 configuration file could not be loaded.
    #[error("zenoh config file {}: {reason}", path.display())]
    ConfigFile {
        /// The file given with `--zenoh-config`.
        path: PathBuf,
        /// Zenoh's complaint.
        reason: String,
    },
    /// A Zenoh operation failed.
    #[error("zenoh: {what}: {reason}")]
    Zenoh {
        /// What we were doing (e.g. "declare subscriber on coop/ch5/1/state").
        what: String,
        /// Zenoh's error message.
        reason: String,
    },
    /// Some nodes never announced themselves (no liveliness token) within the timeout.
    #[error(
        "scenario {scenario:?}: node(s) {nodes:?} not alive after {timeout:?}; \
         check that their processes run and connect to the same Zenoh network"
    )]
    MissingNodes {
        /// Scenario name.
        scenario: String,
        /// The nodes that were not seen, ascending.
        nodes: Vec<u32>,
        /// How long we waited.
        timeout: Duration,
    },
    /// No valid start announcement arrived within the timeout.
    #[error(
        "scenario {scenario:?}: no start announcement from the leader within {timeout:?} \
         ({ignored} unusable announcement(s) ignored{last}); is the leader running and reachable?"
    )]
    NoStart {
        /// Scenario name.
        scenario: String,
        /// How long we waited.
        timeout: Duration,
        /// Announcements received but rejected (malformed, wrong version, other scenario).
        ignored: u64,
        /// `": <reason>"` of the last rejected announcement, or empty.
        last: String,
    },
    /// A transport thread could not be started.
    #[error("cannot start the {what} thread: {source}")]
    Thread {
        /// Which thread.
        what: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

impl TransportError {
    /// Wraps a Zenoh error with what we were doing.
    pub(crate) fn zenoh(what: impl Into<String>, e: impl std::fmt::Display) -> Self {
        TransportError::Zenoh {
            what: what.into(),
            reason: e.to_string(),
        }
    }
}

/// This machine's wall clock (CLOCK_REALTIME), ns since the UNIX epoch; the clock of every
/// `stamp_ns` and receive time in the transport, so that stamps of processes on one machine
/// compare directly. A clock before 1970 reads as 0.
pub fn wall_clock_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// Log helper for counters bumped on a receive or publish thread: true when `count` (after the
/// increment) is 1, 10, 100, ..., so that a steady fault logs a handful of lines, not one per
/// sample.
pub(crate) fn worth_logging(count: u64) -> bool {
    count > 0 && 10u64.pow(count.ilog10()) == count
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logging_is_throttled_to_powers_of_ten() {
        let logged: Vec<u64> = (0..=1000).filter(|&n| worth_logging(n)).collect();
        assert_eq!(logged, [1, 10, 100, 1000]);
    }
}
