//! The producer side of recording: [`Recorder`] owns the writer thread, [`StepSink`] feeds
//! it from the loop thread, [`RecordHandle`] from every other thread.

use super::config::{Overflow, RecorderConfig, RecorderMeta};
use super::messages::{LoopInput, LoopStats, RecorderStats, RefusedPayload, RxReport};
use super::writer::FileWriter;
use super::RecordError;
use common::telemetry::StepTelemetry;
use common::wire::{NodeState, StartAnnouncement};
use crossbeam_queue::ArrayQueue;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::{self, JoinHandle, Thread};
use std::time::Duration;

/// How long a blocked producer ([`Overflow::Block`]) sleeps before retrying a full queue.
const BLOCK_RETRY: Duration = Duration::from_micros(50);

/// Which way a recorded wire message went.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Sent by this process.
    Tx,
    /// Received by this process.
    Rx,
}

impl Direction {
    /// Value of the channel's `direction` metadata key.
    pub fn name(self) -> &'static str {
        match self {
            Direction::Tx => "tx",
            Direction::Rx => "rx",
        }
    }
}

/// The schema of a recorded wire payload: its `ros2msg` name and text.
///
/// `Copy` and allocation-free; the writer builds the text once, when a topic is first seen.
#[derive(Clone, Copy, Debug)]
pub struct MessageSchema {
    /// Schema name, e.g. `coop_msgs/msg/NodeState`.
    pub name: &'static str,
    /// Builds the `ros2msg` schema text.
    pub text: fn() -> String,
}

impl MessageSchema {
    /// `coop_msgs/msg/NodeState` ([`common::wire::NodeState`]).
    pub const NODE_STATE: MessageSchema = MessageSchema {
        name: NodeState::SCHEMA_NAME,
        text: NodeState::schema,
    };
    /// `coop_msgs/msg/StartAnnouncement` ([`common::wire::StartAnnouncement`]).
    pub const START_ANNOUNCEMENT: MessageSchema = MessageSchema {
        name: StartAnnouncement::SCHEMA_NAME,
        text: StartAnnouncement::schema,
    };
}

/// A record from the loop thread: fixed size, `Copy`, so a push never allocates. The step
/// record is the big variant and the common one (one per step); boxing it would allocate
/// on the loop thread, so the size difference is the point.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug)]
pub(super) enum LoopRecord {
    Step(StepTelemetry),
    Rx(RxReport, &'static str),
    Input(LoopInput),
}

/// A record from any other thread.
#[derive(Debug)]
pub(super) enum MessageRecord {
    Wire {
        direction: Direction,
        topic: Arc<str>,
        schema: MessageSchema,
        publish_time_ns: u64,
        data: Vec<u8>,
    },
    Rx {
        report: RxReport,
        reason: String,
    },
    /// A refusal on arrival: its `RxEvent` and the payload, in one record so that both
    /// are kept or neither. Boxed, as `Stats`: its strings and byte vectors would size
    /// every record.
    Refused(Box<(RxReport, RefusedPayload)>),
    /// Boxed: with its per-edge counts a LoopStats is 1.5 kB, which would size every
    /// record of the queue.
    Stats(Box<LoopStats>),
}

/// State shared by the producers and the writer thread.
pub(super) struct Shared {
    pub(super) loop_queue: ArrayQueue<(u64, LoopRecord)>,
    pub(super) message_queue: ArrayQueue<(u64, MessageRecord)>,
    pub(super) loop_dropped: AtomicU64,
    pub(super) messages_dropped: AtomicU64,
    overflow: Overflow,
    /// Set by [`Recorder::close`]: producers refuse new records from then on.
    pub(super) closing: AtomicBool,
    /// Producers between their `closing` check and the end of their push; the writer's
    /// final drain waits for 0 so that no accepted record is left behind.
    pub(super) pushing: AtomicUsize,
    /// Cleared when the writer thread exits for any reason, so that a blocked producer
    /// gives up instead of waiting forever.
    pub(super) writer_alive: AtomicBool,
    pub(super) writer_thread: OnceLock<Thread>,
}

impl Shared {
    /// Offers `item` to `queue` under the overflow policy; counts it in `dropped` when lost.
    fn offer<T>(&self, queue: &ArrayQueue<T>, dropped: &AtomicU64, item: T) -> bool {
        self.pushing.fetch_add(1, Ordering::SeqCst);
        let accepted = if self.closing.load(Ordering::SeqCst) {
            false
        } else {
            match self.overflow {
                Overflow::Drop => queue.push(item).is_ok(),
                Overflow::Block => {
                    let mut item = item;
                    loop {
                        match queue.push(item) {
                            Ok(()) => break true,
                            Err(back) => {
                                if !self.writer_alive.load(Ordering::Acquire) {
                                    break false;
                                }
                                item = back;
                                if let Some(t) = self.writer_thread.get() {
                                    t.unpark();
                                }
                                thread::sleep(BLOCK_RETRY);
                            }
                        }
                    }
                }
            }
        };
        self.pushing.fetch_sub(1, Ordering::SeqCst);
        if !accepted {
            dropped.fetch_add(1, Ordering::Relaxed);
        }
        accepted
    }

    fn push_loop(&self, log_time_ns: u64, record: LoopRecord) -> bool {
        self.offer(&self.loop_queue, &self.loop_dropped, (log_time_ns, record))
    }

    fn push_message(&self, log_time_ns: u64, record: MessageRecord) -> bool {
        self.offer(
            &self.message_queue,
            &self.messages_dropped,
            (log_time_ns, record),
        )
    }
}

/// The loop thread's handle: pushes `Copy` records into a lock-free bounded queue.
///
/// In [`Overflow::Drop`] mode a push never blocks, allocates or takes a lock (two atomic
/// counter updates and a lock-free queue push); a full queue loses the record, counts it
/// and returns `false`. In [`Overflow::Block`] mode (simulator) a full queue makes the push
/// wait for the writer. After [`Recorder::close`] every push returns `false`.
#[derive(Clone)]
pub struct StepSink {
    shared: Arc<Shared>,
}

impl StepSink {
    /// Records one control step on `coop/<scenario>/<step.node>/control`, with `log_time_ns`
    /// the tick's time (wall ns, or [`super::scenario_time_ns`] in the simulator).
    #[inline]
    pub fn push(&self, log_time_ns: u64, step: &StepTelemetry) -> bool {
        self.shared.push_loop(log_time_ns, LoopRecord::Step(*step))
    }

    /// Records what happened to a received message (e.g. its age when a step used it) on
    /// `coop/<scenario>/<report.node>/rx_events`, with a static reason text (a fixed
    /// reason name, so that the loop thread does not allocate).
    #[inline]
    pub fn push_rx(&self, log_time_ns: u64, report: &RxReport, reason: &'static str) -> bool {
        self.shared
            .push_loop(log_time_ns, LoopRecord::Rx(*report, reason))
    }

    /// Records one input of the loop (what `coop replay` feeds back) on
    /// `coop/<scenario>/<input.node>/inputs`, with `log_time_ns` the tick's wall time.
    #[inline]
    pub fn push_input(&self, log_time_ns: u64, input: &LoopInput) -> bool {
        self.shared
            .push_loop(log_time_ns, LoopRecord::Input(*input))
    }

    /// Records lost on this queue so far (full queue, or pushed after close).
    pub fn dropped(&self) -> u64 {
        self.shared.loop_dropped.load(Ordering::Relaxed)
    }
}

/// The handle of every other thread (Zenoh callbacks, publishers): may allocate, never
/// blocks in [`Overflow::Drop`] mode. `Clone + Send + Sync`.
#[derive(Clone)]
pub struct RecordHandle {
    shared: Arc<Shared>,
}

impl RecordHandle {
    /// Records a wire payload exactly as sent or received, on the channel
    /// (`topic` = its Zenoh key expression, `direction`), created on first use.
    ///
    /// `log_time_ns` is when this process saw it (sent it, or the receive callback ran);
    /// `publish_time_ns` the sender's stamp (for own messages the same as `log_time_ns`).
    /// Pass the topic as a shared `Arc<str>` to avoid an allocation per message.
    pub fn message(
        &self,
        direction: Direction,
        topic: impl Into<Arc<str>>,
        schema: MessageSchema,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: Vec<u8>,
    ) -> bool {
        self.shared.push_message(
            log_time_ns,
            MessageRecord::Wire {
                direction,
                topic: topic.into(),
                schema,
                publish_time_ns,
                data,
            },
        )
    }

    /// Records what happened to a received message, with the validation `reason` (empty
    /// when none), on `coop/<scenario>/<report.node>/rx_events`.
    pub fn rx_event(&self, log_time_ns: u64, report: &RxReport, reason: String) -> bool {
        self.shared.push_message(
            log_time_ns,
            MessageRecord::Rx {
                report: *report,
                reason,
            },
        )
    }

    /// Records a received message refused on arrival: as it came on
    /// `coop/<scenario>/<refused.node>/refused`, and `report` (with the refusal's reason)
    /// on `rx_events`, both from one queue slot, so that a full queue loses both or
    /// neither.
    pub fn refused(&self, log_time_ns: u64, report: &RxReport, refused: RefusedPayload) -> bool {
        self.shared.push_message(
            log_time_ns,
            MessageRecord::Refused(Box::new((*report, refused))),
        )
    }

    /// Records loop statistics on `coop/<scenario>/<stats.node>/loop_stats`.
    pub fn loop_stats(&self, log_time_ns: u64, stats: &LoopStats) -> bool {
        self.shared
            .push_message(log_time_ns, MessageRecord::Stats(Box::new(*stats)))
    }

    /// Records lost on this queue so far.
    pub fn dropped(&self) -> u64 {
        self.shared.messages_dropped.load(Ordering::Relaxed)
    }
}

/// One process's MCAP recording: a file, a writer thread and the queues feeding it.
///
/// Create it once at process start, hand [`Recorder::step_sink`] to the loop thread and
/// [`Recorder::handle`] to the others, and call [`Recorder::close`] at the end (the
/// process's SIGINT/SIGTERM handler too). Dropping it without `close` closes it as well,
/// logging any error.
pub struct Recorder {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Result<RecorderStats, RecordError>>>,
    path: PathBuf,
}

impl Recorder {
    /// Creates `path` (truncating it), writes the header, the scenario attachment and the
    /// `coop.process` metadata, and starts the writer thread.
    pub fn create(
        path: impl AsRef<Path>,
        meta: RecorderMeta,
        config: RecorderConfig,
    ) -> Result<Recorder, RecordError> {
        config.validate()?;
        let path = path.as_ref().to_path_buf();
        let writer = FileWriter::create(&path, &meta, &config)?;
        let shared = Arc::new(Shared {
            loop_queue: ArrayQueue::new(config.queue_capacity),
            message_queue: ArrayQueue::new(config.message_queue_capacity),
            loop_dropped: AtomicU64::new(0),
            messages_dropped: AtomicU64::new(0),
            overflow: config.overflow,
            closing: AtomicBool::new(false),
            pushing: AtomicUsize::new(0),
            writer_alive: AtomicBool::new(true),
            writer_thread: OnceLock::new(),
        });
        let thread_shared = Arc::clone(&shared);
        let interval = config.chunk_interval;
        let thread = thread::Builder::new()
            .name("coop-recorder".into())
            .spawn(move || writer.run(&thread_shared, interval))
            .map_err(|e| RecordError::Io {
                what: "start the recorder thread for",
                path: path.clone(),
                source: e,
            })?;
        let _ = shared.writer_thread.set(thread.thread().clone());
        Ok(Recorder {
            shared,
            thread: Some(thread),
            path,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A handle for the loop thread.
    pub fn step_sink(&self) -> StepSink {
        StepSink {
            shared: Arc::clone(&self.shared),
        }
    }

    /// A handle for any other thread.
    pub fn handle(&self) -> RecordHandle {
        RecordHandle {
            shared: Arc::clone(&self.shared),
        }
    }

    /// Stops accepting records, writes everything queued, the final `RecorderStats` message
    /// and `coop.recorder_stats` metadata, the summary and index, and syncs the file.
    ///
    /// Returns the final statistics, or the first write error (the file then ends at the
    /// last chunk written before it; the error says what failed).
    pub fn close(mut self) -> Result<RecorderStats, RecordError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<RecorderStats, RecordError> {
        let Some(thread) = self.thread.take() else {
            return Err(RecordError::Closed(self.path.clone()));
        };
        self.shared.closing.store(true, Ordering::SeqCst);
        thread.thread().unpark();
        match thread.join() {
            Ok(result) => result,
            Err(_) => Err(RecordError::WriterPanicked(self.path.clone())),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.thread.is_some() {
            if let Err(e) = self.finish() {
                tracing::error!("closing recording {}: {e}", self.path.display());
            }
        }
    }
}
