//! What a recorder is told when it is created: who the process is (written into the file)
//! and how to record (queues, chunking, overflow policy).

use super::RecordError;
use std::collections::BTreeMap;
use std::time::Duration;

/// Which coop process writes the file (or the report).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProcessRole {
    /// The leader process (node 0).
    Leader,
    /// A follower agent process.
    Agent,
    /// The in-process simulator `coop sim` (every node in one file, virtual time).
    Sim,
}

impl ProcessRole {
    /// Name written into the file's `coop.process` metadata.
    pub fn name(self) -> &'static str {
        match self {
            ProcessRole::Leader => "leader",
            ProcessRole::Agent => "agent",
            ProcessRole::Sim => "sim",
        }
    }
}

/// What the `log_time` of the file's messages counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Clock {
    /// Wall clock, ns since the UNIX epoch (leader and agents).
    Wall,
    /// Scenario time, ns: `log_time = round(t * 1e9)`, scenario time 0 at log time 0
    /// (`coop sim`; see [`super::scenario_time_ns`]).
    Virtual,
}

impl Clock {
    /// Name written into the file's `coop.process` metadata (`clock` key).
    pub fn name(self) -> &'static str {
        match self {
            Clock::Wall => "wall",
            Clock::Virtual => "virtual",
        }
    }
}

/// Who writes the file: becomes the scenario attachment and the `coop.process` metadata
/// record, and names the recorder's own channels.
#[derive(Clone, Debug)]
pub struct RecorderMeta {
    /// Process role.
    pub role: ProcessRole,
    /// Node id of the process (0 for the leader); `None` for the simulator.
    pub node: Option<u32>,
    /// Scenario name: the `<scenario>` segment of every topic.
    pub scenario_name: String,
    /// The scenario TOML text as loaded, attached verbatim as `scenario.toml`.
    pub scenario_toml: String,
    /// The process's command line (`std::env::args()`), stored as a JSON array.
    pub command_line: Vec<String>,
    /// What `log_time` counts in this file.
    pub clock: Clock,
    /// Further facts worth keeping (e.g. git revision, host); written as `extra.<key>`.
    pub extra: BTreeMap<String, String>,
}

impl RecorderMeta {
    /// The `<process>` topic segment of the recorder's own channel: the node id, or `sim`.
    pub fn process_segment(&self) -> String {
        match self.node {
            Some(n) => n.to_string(),
            None => "sim".to_owned(),
        }
    }
}

/// What a producer does when its queue to the writer thread is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overflow {
    /// Drop the record and count it (real-time loops: a push never blocks or allocates).
    Drop,
    /// Wait until the writer has made room (the simulator: it must never lose data, and
    /// waiting only slows virtual time down).
    Block,
}

/// Chunk compression.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// No compression (fastest writer, biggest file).
    None,
    /// Zstandard at its default level: the MCAP default, read everywhere. (LZ4, MCAP's
    /// other codec, is left out: it would add a C library to every build for no user.)
    Zstd,
}

impl Compression {
    pub(super) fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
        }
    }
}

/// How to record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecorderConfig {
    /// Capacity of the loop thread's queue (steps, rx reports, loop inputs), records.
    /// Default 16384: about 3 s of a 1 kHz ch5 agent (a step, its fates and its inputs,
    /// about 5 records per tick), while the writer drains it every few milliseconds, so
    /// only a stalled writer loses records.
    pub queue_capacity: usize,
    /// Capacity of the queue shared by the other threads (tx/rx payloads, rx events),
    /// records. Default 65536.
    pub message_queue_capacity: usize,
    /// Longest time the writer keeps a chunk open, in (0, 1] s. After a SIGKILL everything
    /// older than this (plus the writer's scheduling delay) is in the file. Default 0.5 s,
    /// leaving half a second of slack under load for the "at most 1 s lost" guarantee.
    pub chunk_interval: Duration,
    /// Chunk compression. Default zstd.
    pub compression: Compression,
    /// What a producer does when its queue is full. Default [`Overflow::Drop`].
    pub overflow: Overflow,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig {
            queue_capacity: 16_384,
            message_queue_capacity: 65_536,
            chunk_interval: Duration::from_millis(500),
            compression: Compression::Zstd,
            overflow: Overflow::Drop,
        }
    }
}

impl RecorderConfig {
    /// Defaults for a real-time process: never block the producer, count losses.
    pub fn real_time() -> Self {
        RecorderConfig::default()
    }

    /// Defaults for the simulator: back-pressure instead of loss.
    pub fn simulator() -> Self {
        RecorderConfig {
            overflow: Overflow::Block,
            ..RecorderConfig::default()
        }
    }

    /// Checks every field, naming it and its value on error.
    pub fn validate(&self) -> Result<(), RecordError> {
        let bad = |field: &'static str, reason: String| RecordError::Config { field, reason };
        if self.queue_capacity == 0 {
            return Err(bad("queue_capacity", "must be at least 1 (got 0)".into()));
        }
        if self.message_queue_capacity == 0 {
            return Err(bad(
                "message_queue_capacity",
                "must be at least 1 (got 0)".into(),
            ));
        }
        let s = self.chunk_interval.as_secs_f64();
        if !(s > 0.0 && s <= 1.0) {
            return Err(bad(
                "chunk_interval",
                format!("must be in (0, 1] s (got {s} s)"),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_field() {
        assert!(RecorderConfig::default().validate().is_ok());
        let c = RecorderConfig {
            chunk_interval: Duration::from_secs(2),
            ..RecorderConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("chunk_interval") && e.contains("2 s"), "{e}");
        let c = RecorderConfig {
            chunk_interval: Duration::ZERO,
            ..RecorderConfig::default()
        };
        assert!(c.validate().is_err());
        let c = RecorderConfig {
            queue_capacity: 0,
            ..RecorderConfig::default()
        };
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("queue_capacity"));
    }
}
