//! MCAP recording: every coop process (leader, each agent, and `coop sim`) writes one MCAP
//! file of everything it sent, received and did, and [`reader`] reads such files back,
//! closed or not.
//!
//! # What a file holds
//!
//! | channel (topic) | schema | one message per |
//! | --- | --- | --- |
//! | the Zenoh key expression, e.g. `coop/ch5/3/state` (metadata `direction` = `tx`/`rx`) | `coop_msgs/msg/NodeState`, `coop_msgs/msg/StartAnnouncement` | wire payload sent or received, bytes exactly as on the wire |
//! | `coop/<scenario>/<node>/control` | [`ControlStep`] | control step |
//! | `coop/<scenario>/<node>/rx_events` | [`RxEvent`] | received message: its [`Fate`], netem delay, age when used |
//! | `coop/<scenario>/<node>/refused` (agents) | [`RefusedPayload`] | received message refused on arrival: payload and attachment as received (not on the key's channel, whose schema it does not fit), beside its `dropped_invalid` [`RxEvent`] |
//! | `coop/<scenario>/<node>/inputs` (agents) | [`LoopInput`] | input of the loop from outside the process: its start period, each sample taken from the arrival queue, each liveliness change (what `coop replay` feeds back) |
//! | `coop/<scenario>/<node>/loop_stats` | [`LoopStats`] | the loop's figures about once a second (`is_final` false: timing, heap allocations and receive totals of one tick, steal and publisher drops so far, no per-edge counts) and at the end of the run (`is_final`, with the per-edge counts); a killed process's last is of its last recorded second |
//! | `coop/<scenario>/<process>/recorder_stats` | [`RecorderStats`] | chunk interval, and one at close |
//!
//! plus the scenario TOML as the attachment `scenario.toml`, a `coop.process` metadata
//! record (role, node, scenario, clock, coop/record/wire versions, mcap library, command
//! line as a JSON array, pid, creation time, `extra.*`) and, at close, a
//! `coop.recorder_stats` metadata record with the final counts. Its absence means the
//! process did not close the file.
//!
//! Every message is CDR (`cdr` message encoding) with its `ros2msg` schema embedded and the
//! header profile is `ros2`, so Foxglove and `mcap-ros2-support` decode everything without
//! coop code (`tests/py/read_mcap.py` checks that).
//!
//! # Times
//!
//! `log_time` is when this process saw the message (ns); `publish_time` is the sender's
//! stamp (ns; for the process's own records the same as `log_time`). Leader and agents use
//! the wall clock (ns since the UNIX epoch, [`wall_clock_ns`]); `coop sim` uses scenario
//! time, `log_time = round(t * 1e9)` with t = 0 at log time 0 ([`scenario_time_ns`]). The
//! `clock` key of `coop.process` says which ([`Clock`]).
//!
//! # Threads and losses
//!
//! The loop thread pushes `Copy` records ([`StepSink`]) into a bounded lock-free queue that
//! never blocks or allocates; other threads push payloads ([`RecordHandle`]) into a second
//! bounded queue. One writer thread owns the file. When a queue is full a real-time process
//! ([`Overflow::Drop`]) loses the record and counts it; the counts are written into the
//! file every chunk interval (a `RecorderStats` message) and at close (the metadata record),
//! never silent. The simulator uses [`Overflow::Block`]: it waits for the writer instead,
//! and loses nothing.
//!
//! # Crash safety
//!
//! SIGINT/SIGTERM are the process owner's to catch; it calls [`Recorder::close`], which
//! writes the summary and index. After a SIGKILL the file simply stops: the writer closes
//! its chunk at least every [`RecorderConfig::chunk_interval`] (<= 1 s, default 0.5 s) and
//! flushes it to the OS, so only the open chunk is lost. Chunks are assembled in memory and
//! written whole, so the file is a run of complete records followed by at most one partial
//! record.
//!
//! [`reader::McapReader`] reads such a file directly (it never needs the summary) and
//! reports [`FileEnd::Truncated`]. Other tools want a proper file first, which
//! `mcap recover` makes from any readable prefix:
//!
//! ```text
//! mcap recover killed.mcap -o recovered.mcap   # Go `mcap` CLI (also in Foxglove's releases)
//! mcap doctor recovered.mcap                   # check it
//! ```
//!
//! The Python package reads an unclosed file without recovery through
//! `mcap.reader.NonSeekingReader(f, decoder_factories=[DecoderFactory()])
//! .iter_decoded_messages(log_time_order=False)`, stopping with an error at the partial
//! record (`make_reader` yields nothing for such a file, it looks for the summary).

pub mod messages;
pub mod reader;
pub mod topics;

mod config;
mod lengths;
mod recorder;
mod writer;

pub use config::{Clock, Compression, Overflow, ProcessRole, RecorderConfig, RecorderMeta};
pub use messages::{
    ControlStep, DecodeError, EdgeRxStats, Fate, HistogramSummary, InputKind, LoopInput, LoopStats,
    RecorderStats, RefusedPayload, RxEvent, RxReport, RxTotals, MAX_EDGES, RECORD_VERSION,
};
pub use reader::{Decoded, FileEnd, McapReader, RecordEvent, RecordedMessage, Recording};
pub use recorder::{Direction, MessageSchema, RecordHandle, Recorder, StepSink};

use std::path::PathBuf;

/// Name of the metadata record written when a file is created.
pub const PROCESS_METADATA: &str = writer::PROCESS_METADATA;
/// Name of the metadata record written when a file is closed.
pub const STATS_METADATA: &str = writer::STATS_METADATA;
/// Name of the attachment holding the scenario TOML.
pub const SCENARIO_ATTACHMENT: &str = writer::SCENARIO_ATTACHMENT;

/// Why recording or reading failed. Every variant names the file or the field.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// A recorder setting is out of range.
    #[error("recorder config: {field} {reason}")]
    Config {
        /// Field name.
        field: &'static str,
        /// What is wrong, with the value.
        reason: String,
    },
    /// A file operation failed.
    #[error("cannot {what} {}: {source}", path.display())]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("cannot {what} {}: {source}", path.display())]
    Mcap {
        /// What was being done.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The writer's error.
        source: mcap::McapError,
    },
    /// A record could not be CDR-encoded.
    #[error("cannot encode {what}: {reason}")]
    Encode {
        /// Message type.
        what: &'static str,
        /// The encoder's complaint.
        reason: String,
    },
    /// The file does not start like an MCAP file.
    #[error("{} is not an MCAP file: {reason}", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What the reader found.
        reason: String,
    },
    /// A recorded payload does not decode as its schema says.
    #[error("message on {topic} at log time {log_time} ns: {reason}")]
    Payload {
        /// Channel topic.
        topic: String,
        /// Its log time, ns.
        log_time: u64,
        /// What is wrong.
        reason: String,
    },
    /// The writer thread panicked; the file ends at its last flushed chunk.
    #[error("the recorder thread of {} panicked; the file ends at its last flushed chunk", .0.display())]
    WriterPanicked(PathBuf),
    /// `close` was called on a recorder already closed.
    #[error("recording {} is already closed", .0.display())]
    Closed(PathBuf),
}

/// Wall clock now, ns since the UNIX epoch (0 if the clock is before 1970).
pub fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Log time of scenario time `t` (s) in a virtual-clock file: `round(t * 1e9)` ns, with
/// negative or non-finite `t` mapped to 0.
pub fn scenario_time_ns(t: f64) -> u64 {
    let ns = (t * 1e9).round();
    if ns.is_finite() && ns > 0.0 {
        ns as u64
    } else {
        0
    }
}
