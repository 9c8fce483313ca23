//! The writer thread: owns the `mcap::Writer`, the schema and channel maps, drains both
//! queues, closes a chunk at every chunk interval and finishes the file at close.

use super::config::{Clock, RecorderConfig, RecorderMeta};
use super::messages::{
    ControlStep, LoopInput, LoopStats, RecorderStats, RefusedPayload, RxEvent, RECORD_VERSION,
};
use super::recorder::{Direction, LoopRecord, MessageRecord, MessageSchema, Shared};
use super::{topics, wall_clock_ns, RecordError};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

/// Records drained from one queue before the writer looks at the clock and the other queue.
const BATCH: usize = 1024;
/// Longest idle sleep of the writer between drains.
const IDLE: Duration = Duration::from_millis(5);
/// Name of the metadata record written at creation.
pub(super) const PROCESS_METADATA: &str = "coop.process";
/// Name of the metadata record written at close.
pub(super) const STATS_METADATA: &str = "coop.recorder_stats";
/// Name of the scenario attachment.
pub(super) const SCENARIO_ATTACHMENT: &str = "scenario.toml";

type McapWriter = mcap::Writer<BufWriter<File>>;

/// Clears `writer_alive` however the writer thread ends, panics included.
struct AliveGuard<'a>(&'a Shared);

impl Drop for AliveGuard<'_> {
    fn drop(&mut self) {
        self.0.writer_alive.store(false, Ordering::Release);
    }
}

/// An open recording and everything needed to add records to it.
pub(super) struct FileWriter {
    mcap: McapWriter,
    path: PathBuf,
    scenario: String,
    clock: Clock,
    recorder_topic: String,
    recorder_channel: Option<u16>,
    schemas: HashMap<&'static str, u16>,
    wire_channels: HashMap<(Direction, Arc<str>), u16>,
    /// The channels of the process's own records, by kind and node.
    own_channels: HashMap<(OwnChannel, u32), u16>,
    /// Next MCAP sequence number per channel id.
    sequences: HashMap<u16, u32>,
    buf: Vec<u8>,
    step: ControlStep,
    /// Largest log time written so far (the virtual clock's "now").
    latest_log_ns: u64,
    stats: RecorderStats,
    /// The head of each queue, taken and not yet written ([`Self::drain`]).
    next_loop: Option<(u64, LoopRecord)>,
    next_message: Option<(u64, MessageRecord)>,
}

impl FileWriter {
    /// Creates the file and writes header, scenario attachment and process metadata, then
    /// flushes so that even a process killed right away leaves a readable file.
    pub(super) fn create(
        path: &Path,
        meta: &RecorderMeta,
        config: &RecorderConfig,
    ) -> Result<FileWriter, RecordError> {
        let io = |what: &'static str| {
            let path = path.to_path_buf();
            move |source| RecordError::Io { what, path, source }
        };
        let file = File::create(path).map_err(io("create"))?;
        let options = WriteOptions::new()
            .profile("ros2")
            .library(format!(
                "coop {} ({})",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ))
            .compression(config.compression.to_mcap())
            .compression_threads(0)
            // Whole chunks are assembled in memory and written at once: a killed process
            // leaves at most one partial record at the end of the file.
            .disable_seeking(true);
        let mcap = options
            .create(BufWriter::with_capacity(1 << 18, file))
            .map_err(mcap_err(path, "start"))?;
        let mut w = FileWriter {
            mcap,
            path: path.to_path_buf(),
            scenario: meta.scenario_name.clone(),
            clock: meta.clock,
            recorder_topic: topics::recorder_stats(&meta.scenario_name, &meta.process_segment()),
            recorder_channel: None,
            schemas: HashMap::new(),
            wire_channels: HashMap::new(),
            own_channels: HashMap::new(),
            sequences: HashMap::new(),
            buf: Vec::with_capacity(512),
            step: ControlStep::default(),
            latest_log_ns: 0,
            stats: RecorderStats {
                version: RECORD_VERSION,
                ..RecorderStats::default()
            },
            next_loop: None,
            next_message: None,
        };
        w.write_preamble(meta)
            .map_err(mcap_err(path, "write the preamble of"))?;
        w.mcap.flush().map_err(mcap_err(path, "flush"))?;
        Ok(w)
    }

    fn write_preamble(&mut self, meta: &RecorderMeta) -> mcap::McapResult<()> {
        let now = wall_clock_ns();
        let log_time = match self.clock {
            Clock::Wall => now,
            Clock::Virtual => 0,
        };
        self.mcap.attach(&Attachment {
            log_time,
            create_time: now,
            name: SCENARIO_ATTACHMENT.into(),
            media_type: "application/toml".into(),
            data: Cow::Borrowed(meta.scenario_toml.as_bytes()),
        })?;
        let mut m = BTreeMap::new();
        m.insert("role".into(), meta.role.name().into());
        m.insert(
            "node".into(),
            meta.node.map_or_else(String::new, |n| n.to_string()),
        );
        m.insert("scenario".into(), meta.scenario_name.clone());
        m.insert("clock".into(), meta.clock.name().into());
        m.insert(
            "clock_doc".into(),
            match meta.clock {
                Clock::Wall => "log_time: ns since the UNIX epoch when this process saw it",
                Clock::Virtual => "log_time: scenario time t as round(t * 1e9) ns, t = 0 at 0",
            }
            .into(),
        );
        m.insert("coop_version".into(), env!("CARGO_PKG_VERSION").into());
        m.insert("record_version".into(), RECORD_VERSION.to_string());
        m.insert(
            "wire_version".into(),
            common::wire::WIRE_VERSION.to_string(),
        );
        m.insert("mcap_library".into(), mcap::LIBRARY_IDENTIFIER.into());
        m.insert(
            "command_line".into(),
            serde_json::to_string(&meta.command_line).unwrap_or_default(),
        );
        m.insert("pid".into(), std::process::id().to_string());
        m.insert("created_unix_ns".into(), now.to_string());
        for (k, v) in &meta.extra {
            m.insert(format!("extra.{k}"), v.clone());
        }
        self.mcap.write_metadata(&Metadata {
            name: PROCESS_METADATA.into(),
            metadata: m,
        })
    }

    /// The writer thread's body: drain, flush every `interval`, finish at close.
    pub(super) fn run(
        mut self,
        shared: &Shared,
        interval: Duration,
    ) -> Result<RecorderStats, RecordError> {
        let _alive = AliveGuard(shared);
        let mut failed: Option<RecordError> = None;
        let mut next_flush = Instant::now() + interval;
        loop {
            let closing = shared.closing.load(Ordering::SeqCst);
            // Read `pushing` before looking at the queues: a producer that got past the
            // `closing` check has pushed before it decrements.
            let idle_producers = shared.pushing.load(Ordering::SeqCst) == 0;
            let mut did = self.drain(shared, &mut failed);
            if Instant::now() >= next_flush {
                if failed.is_none() {
                    if let Err(e) = self.periodic(shared, false) {
                        failed = Some(e);
                    }
                }
                next_flush = Instant::now() + interval;
                did += 1;
            }
            if closing && idle_producers && did == 0 && shared.loop_queue.is_empty() {
                if shared.message_queue.is_empty() {
                    break;
                }
            } else if did == 0 {
                thread::park_timeout(IDLE.min(interval));
            }
        }
        if let Some(e) = failed {
            tracing::error!("recording {} failed: {e}", self.path.display());
            return Err(e);
        }
        self.finish(shared)
    }

    /// Writes up to 2 [`BATCH`] records from the two queues, oldest log time first (each
    /// queue is in log-time order, nearly: the head of each is held until the other's is
    /// known), so that chunks do not overlap in time for readers; returns how many were
    /// taken. Without the merge the simulator's blocking producer let one queue run a
    /// second of scenario time ahead of the other.
    fn drain(&mut self, shared: &Shared, failed: &mut Option<RecordError>) -> usize {
        self.stats.loop_queue_peak = self
            .stats
            .loop_queue_peak
            .max(shared.loop_queue.len() as u32);
        self.stats.message_queue_peak = self
            .stats
            .message_queue_peak
            .max(shared.message_queue.len() as u32);
        let mut taken = 0;
        while taken < 2 * BATCH {
            if self.next_loop.is_none() {
                self.next_loop = shared.loop_queue.pop();
            }
            if self.next_message.is_none() {
                self.next_message = shared.message_queue.pop();
            }
            let loop_first = match (&self.next_loop, &self.next_message) {
                (None, None) => break,
                (Some((a, _)), Some((b, _))) => a <= b,
                (held, _) => held.is_some(),
            };
            taken += 1;
            if loop_first {
                let (log, rec) = self.next_loop.take().expect("held");
                let written = failed.is_none().then(|| self.write_loop_record(log, &rec));
                let counts = (&mut self.stats.loop_records_written, &shared.loop_dropped);
                tally(written, counts, failed);
            } else {
                let (log, rec) = self.next_message.take().expect("held");
                let written = failed
                    .is_none()
                    .then(|| self.write_message_record(log, rec));
                let counts = (&mut self.stats.messages_written, &shared.messages_dropped);
                tally(written, counts, failed);
            }
        }
        taken
    }

    fn write_loop_record(&mut self, log: u64, rec: &LoopRecord) -> Result<(), RecordError> {
        match rec {
            LoopRecord::Step(s) => {
                self.step.fill_from(s);
                self.step
                    .encode_into(&mut self.buf)
                    .map_err(encode_err(ControlStep::SCHEMA_NAME))?;
                self.write_own(OwnChannel::Control, s.node, log)
            }
            LoopRecord::Rx(r, reason) => self.write_rx(log, r, reason),
            LoopRecord::Input(i) => {
                let i = LoopInput {
                    version: RECORD_VERSION,
                    ..*i
                };
                i.encode_into(&mut self.buf)
                    .map_err(encode_err(LoopInput::SCHEMA_NAME))?;
                self.write_own(OwnChannel::Inputs, i.node, log)
            }
        }
    }

    fn write_message_record(&mut self, log: u64, rec: MessageRecord) -> Result<(), RecordError> {
        match rec {
            MessageRecord::Wire {
                direction,
                topic,
                schema,
                publish_time_ns,
                data,
            } => {
                let ch = match self.wire_channels.get(&(direction, Arc::clone(&topic))) {
                    Some(&ch) => ch,
                    None => {
                        let direction_meta = ("direction", direction.name());
                        let ch = self.add_channel(&topic, schema, Some(direction_meta))?;
                        self.wire_channels.insert((direction, topic), ch);
                        ch
                    }
                };
                self.write_bytes(ch, log, publish_time_ns, &data)
            }
            MessageRecord::Rx { report, reason } => self.write_rx(log, &report, &reason),
            MessageRecord::Refused(refusal) => {
                let (report, payload) = &*refusal;
                payload
                    .encode_into(&mut self.buf)
                    .map_err(encode_err(RefusedPayload::SCHEMA_NAME))?;
                self.write_own(OwnChannel::Refused, payload.node, log)?;
                self.write_rx(log, report, &payload.reason)
            }
            MessageRecord::Stats(s) => self.write_loop_stats(log, &s),
        }
    }

    fn write_rx(
        &mut self,
        log: u64,
        r: &super::messages::RxReport,
        reason: &str,
    ) -> Result<(), RecordError> {
        RxEvent::from_report(r, reason)
            .encode_into(&mut self.buf)
            .map_err(encode_err(RxEvent::SCHEMA_NAME))?;
        self.write_own(OwnChannel::Rx, r.node, log)
    }

    fn write_loop_stats(&mut self, log: u64, s: &LoopStats) -> Result<(), RecordError> {
        let mut s = *s;
        s.version = RECORD_VERSION;
        s.encode_into(&mut self.buf)
            .map_err(encode_err(LoopStats::SCHEMA_NAME))?;
        self.write_own(OwnChannel::LoopStats, s.node, log)
    }

    /// Writes the encoded `self.buf` on the process's own channel `kind` of node `node`
    /// (created on first use), log and publish time `log`.
    fn write_own(&mut self, kind: OwnChannel, node: u32, log: u64) -> Result<(), RecordError> {
        let ch = self.own_channel(kind, node)?;
        self.write_buf(ch, log, log)
    }

    /// Writes a `RecorderStats` message (and, at close, nothing else) and closes the chunk
    /// so that everything so far survives a SIGKILL.
    fn periodic(&mut self, shared: &Shared, is_final: bool) -> Result<(), RecordError> {
        self.stats.loop_records_dropped = shared.loop_dropped.load(Ordering::Relaxed);
        self.stats.messages_dropped = shared.messages_dropped.load(Ordering::Relaxed);
        self.stats.is_final = is_final;
        let ch = match self.recorder_channel {
            Some(ch) => ch,
            None => {
                let topic = self.recorder_topic.clone();
                let schema = MessageSchema {
                    name: RecorderStats::SCHEMA_NAME,
                    text: || RecorderStats::SCHEMA.to_owned(),
                };
                let ch = self.add_channel(&topic, schema, None)?;
                self.recorder_channel = Some(ch);
                ch
            }
        };
        let log = match self.clock {
            Clock::Wall => wall_clock_ns(),
            Clock::Virtual => self.latest_log_ns,
        };
        self.stats
            .encode_into(&mut self.buf)
            .map_err(encode_err(RecorderStats::SCHEMA_NAME))?;
        self.write_buf(ch, log, log)?;
        self.mcap
            .flush()
            .map_err(mcap_err(&self.path, "flush a chunk to"))
    }

    fn finish(mut self, shared: &Shared) -> Result<RecorderStats, RecordError> {
        self.periodic(shared, true)?;
        let s = self.stats;
        let mut m = BTreeMap::new();
        for (k, v) in [
            ("loop_records_written", s.loop_records_written),
            ("loop_records_dropped", s.loop_records_dropped),
            ("messages_written", s.messages_written),
            ("messages_dropped", s.messages_dropped),
            ("loop_queue_peak", s.loop_queue_peak as u64),
            ("message_queue_peak", s.message_queue_peak as u64),
        ] {
            m.insert(k.to_owned(), v.to_string());
        }
        m.insert("closed_unix_ns".into(), wall_clock_ns().to_string());
        self.mcap
            .write_metadata(&Metadata {
                name: STATS_METADATA.into(),
                metadata: m,
            })
            .map_err(mcap_err(&self.path, "write the final metadata to"))?;
        self.mcap.finish().map_err(mcap_err(&self.path, "finish"))?;
        let path = self.path.clone();
        let file = self
            .mcap
            .into_inner()
            .into_inner()
            .map_err(|e| RecordError::Io {
                what: "flush",
                path: path.clone(),
                source: e.into_error(),
            })?;
        file.sync_all().map_err(|source| RecordError::Io {
            what: "sync",
            path,
            source,
        })?;
        Ok(s)
    }

    fn schema_id(&mut self, name: &'static str, text: fn() -> String) -> Result<u16, RecordError> {
        if let Some(&id) = self.schemas.get(name) {
            return Ok(id);
        }
        let id = self
            .mcap
            .add_schema(name, "ros2msg", text().as_bytes())
            .map_err(mcap_err(&self.path, "add a schema to"))?;
        self.schemas.insert(name, id);
        Ok(id)
    }

    /// Adds a `cdr` channel on `topic` with `schema` (added on first use) and the metadata
    /// every channel has ([`qos_metadata`]), plus `extra`.
    fn add_channel(
        &mut self,
        topic: &str,
        schema: MessageSchema,
        extra: Option<(&str, &str)>,
    ) -> Result<u16, RecordError> {
        let sid = self.schema_id(schema.name, schema.text)?;
        let mut meta = qos_metadata();
        if let Some((k, v)) = extra {
            meta.insert(k.to_owned(), v.to_owned());
        }
        self.mcap
            .add_channel(sid, topic, "cdr", &meta)
            .map_err(mcap_err(&self.path, "add a channel to"))
    }

    fn own_channel(&mut self, kind: OwnChannel, node: u32) -> Result<u16, RecordError> {
        if let Some(&ch) = self.own_channels.get(&(kind, node)) {
            return Ok(ch);
        }
        let scenario = &self.scenario;
        let own = |name, text| MessageSchema { name, text };
        let (topic, schema) = match kind {
            OwnChannel::Control => (
                topics::control(scenario, node),
                own(ControlStep::SCHEMA_NAME, || ControlStep::SCHEMA.to_owned()),
            ),
            OwnChannel::Rx => (
                topics::rx_events(scenario, node),
                own(RxEvent::SCHEMA_NAME, || RxEvent::SCHEMA.to_owned()),
            ),
            OwnChannel::LoopStats => (
                topics::loop_stats(scenario, node),
                own(LoopStats::SCHEMA_NAME, LoopStats::schema),
            ),
            OwnChannel::Inputs => (
                topics::inputs(scenario, node),
                own(LoopInput::SCHEMA_NAME, || LoopInput::SCHEMA.to_owned()),
            ),
            OwnChannel::Refused => (
                topics::refused(scenario, node),
                own(RefusedPayload::SCHEMA_NAME, || {
                    RefusedPayload::SCHEMA.to_owned()
                }),
            ),
        };
        let ch = self.add_channel(&topic, schema, None)?;
        self.own_channels.insert((kind, node), ch);
        Ok(ch)
    }

    fn write_buf(&mut self, channel: u16, log: u64, publish: u64) -> Result<(), RecordError> {
        let buf = std::mem::take(&mut self.buf);
        let r = self.write_bytes(channel, log, publish, &buf);
        self.buf = buf;
        r
    }

    fn write_bytes(
        &mut self,
        channel_id: u16,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let seq = self.sequences.entry(channel_id).or_insert(0);
        let sequence = *seq;
        *seq = seq.wrapping_add(1);
        self.latest_log_ns = self.latest_log_ns.max(log_time);
        self.mcap
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence,
                    log_time,
                    publish_time,
                },
                data,
            )
            .map_err(mcap_err(&self.path, "write a message to"))
    }
}

/// Counts one record taken from a queue: written (`Some(Ok)`), or lost (not tried after a
/// failure, `None`, or failing now, which becomes the writer's failure).
fn tally(
    written: Option<Result<(), RecordError>>,
    (ok, dropped): (&mut u64, &AtomicU64),
    failed: &mut Option<RecordError>,
) {
    match written {
        Some(Ok(())) => *ok += 1,
        Some(Err(e)) => {
            dropped.fetch_add(1, Ordering::Relaxed);
            *failed = Some(e);
        }
        None => {
            dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum OwnChannel {
    Control,
    Rx,
    LoopStats,
    Inputs,
    Refused,
}

/// Every channel's metadata: the `ros2` profile (the header's) requires
/// `offered_qos_profiles`, the DDS QoS the messages were offered with (YAML, as rosbag2
/// writes it). A Zenoh put has no DDS QoS to report, so it is empty.
fn qos_metadata() -> BTreeMap<String, String> {
    BTreeMap::from([("offered_qos_profiles".to_owned(), String::new())])
}

fn mcap_err(path: &Path, what: &'static str) -> impl FnOnce(mcap::McapError) -> RecordError {
    let path = path.to_path_buf();
    move |source| RecordError::Mcap { what, path, source }
}

fn encode_err(what: &'static str) -> impl FnOnce(cdr::Error) -> RecordError {
    move |e| RecordError::Encode {
        what,
        reason: e.to_string(),
    }
}
