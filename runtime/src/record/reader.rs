//! Reads coop MCAP files, closed or not: a linear scan that stops cleanly at the first
//! incomplete or damaged record and says whether the file was complete.
//!
//! A file left by a killed process has no summary, index or footer, and usually ends in a
//! partial chunk. [`McapReader`] never needs the summary: it walks the records from the
//! start, decompresses each chunk whole and checks its CRC before yielding anything from
//! it, so a partial or damaged tail is dropped whole and everything before it is returned.
//! [`Recording::read`] collects a file into memory; [`RecordedMessage::decode`] turns a
//! payload into its coop type by schema name.

use super::messages::{ControlStep, LoopInput, LoopStats, RecorderStats, RefusedPayload, RxEvent};
use super::{lengths, RecordError};
use common::sample::Sample;
use common::wire::{NodeState, StartAnnouncement};
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, ErrorKind, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A schema record.
#[derive(Clone, Debug, PartialEq)]
pub struct SchemaInfo {
    /// Schema id in the file.
    pub id: u16,
    /// Schema name, e.g. `coop_msgs/msg/ControlStep`.
    pub name: String,
    /// Schema encoding (`ros2msg` for coop files).
    pub encoding: String,
    /// Schema text (lossy UTF-8).
    pub text: String,
}

/// A channel record.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelInfo {
    /// Channel id in the file.
    pub id: u16,
    /// Topic: a Zenoh key expression, or a recorder topic (see [`super::topics`]).
    pub topic: String,
    /// Message encoding (`cdr` for coop files).
    pub message_encoding: String,
    /// Its schema, if any.
    pub schema: Option<Arc<SchemaInfo>>,
    /// Channel metadata (`direction` = `tx` / `rx` for wire messages).
    pub metadata: BTreeMap<String, String>,
}

/// A message record.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedMessage {
    /// Its channel.
    pub channel: Arc<ChannelInfo>,
    /// Per-channel sequence number assigned by the recorder (gaps mean lost records).
    pub sequence: u32,
    /// When the recording process saw it, ns (wall or virtual clock, see the file's
    /// `coop.process` metadata `clock`).
    pub log_time: u64,
    /// The sender's timestamp, ns.
    pub publish_time: u64,
    /// The payload bytes exactly as recorded.
    pub data: Vec<u8>,
}

/// A metadata record.
#[derive(Clone, Debug, PartialEq)]
pub struct MetadataRecord {
    /// Record name (`coop.process`, `coop.recorder_stats`).
    pub name: String,
    /// Its key/value pairs.
    pub values: BTreeMap<String, String>,
}

/// An attachment record.
#[derive(Clone, Debug, PartialEq)]
pub struct AttachmentRecord {
    /// Attachment name (`scenario.toml`).
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Log time, ns.
    pub log_time: u64,
    /// Creation time, ns since the UNIX epoch.
    pub create_time: u64,
    /// Content.
    pub data: Vec<u8>,
}

/// How the scan of a file ended.
#[derive(Clone, Debug, PartialEq)]
pub enum FileEnd {
    /// Summary, footer and end magic present: the file was closed properly.
    Complete {
        /// Message count from the summary's statistics record, when present.
        summary_message_count: Option<u64>,
    },
    /// The file stops (or is damaged) before its end; everything before the first bad
    /// record was returned. Normal for a process that was killed.
    Truncated {
        /// Why reading stopped.
        reason: String,
    },
}

impl FileEnd {
    /// True for [`FileEnd::Complete`].
    pub fn is_complete(&self) -> bool {
        matches!(self, FileEnd::Complete { .. })
    }
}

/// One thing found in a file, in file order.
#[derive(Clone, Debug, PartialEq)]
pub enum RecordEvent {
    /// A schema (each once).
    Schema(Arc<SchemaInfo>),
    /// A channel (each once).
    Channel(Arc<ChannelInfo>),
    /// A message.
    Message(RecordedMessage),
    /// A metadata record.
    Metadata(MetadataRecord),
    /// An attachment.
    Attachment(AttachmentRecord),
    /// The last event: how the file ended.
    End(FileEnd),
}

/// Streams the records of one file (memory: one chunk at a time).
///
/// Yields `Err` only when the file cannot be read at all (missing, not MCAP, I/O error);
/// a truncated or damaged tail ends the stream with [`RecordEvent::End`].
pub struct McapReader {
    path: PathBuf,
    source: BufReader<File>,
    linear: LinearReader,
    schemas: HashMap<u16, Arc<SchemaInfo>>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    pending: VecDeque<RecordEvent>,
    seen_header: bool,
    in_summary: bool,
    summary_message_count: Option<u64>,
    done: bool,
}

impl McapReader {
    /// Opens `path` for a linear scan.
    pub fn open(path: impl AsRef<Path>) -> Result<McapReader, RecordError> {
        let path = path.as_ref().to_path_buf();
        let io = |what: &'static str| {
            let path = path.clone();
            move |source| RecordError::Io { what, path, source }
        };
        let file = File::open(&path).map_err(io("open"))?;
        let len = file.metadata().map_err(io("stat"))?.len();
        // No record can be longer than the file, nor a chunk decompress to more than
        // MAX_CHUNK_BYTES: a garbage length in a damaged file is reported instead of
        // allocated (the reader reserves a declared length before reading it).
        let limit = usize::try_from(len.max(lengths::MAX_CHUNK_BYTES)).unwrap_or(usize::MAX);
        Ok(McapReader {
            // Chunks are decompressed by the linear reader, under that limit (its chunk
            // reader has none), and a chunk with a CRC is checked whole before any of its
            // records is yielded.
            linear: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_prevalidate_chunk_crcs(true)
                    .with_record_length_limit(limit),
            ),
            source: BufReader::with_capacity(1 << 18, file),
            path,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            pending: VecDeque::new(),
            seen_header: false,
            in_summary: false,
            summary_message_count: None,
            done: false,
        })
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads until at least one event is pending or the file ends.
    fn advance(&mut self) -> Result<(), RecordError> {
        while self.pending.is_empty() && !self.done {
            let event = match self.linear.next_event() {
                None => {
                    self.end(FileEnd::Complete {
                        summary_message_count: self.summary_message_count,
                    });
                    return Ok(());
                }
                Some(e) => e,
            };
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let buf = self.linear.insert(need);
                    let n = loop {
                        match self.source.read(buf) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                            Err(source) => {
                                return Err(RecordError::Io {
                                    what: "read",
                                    path: self.path.clone(),
                                    source,
                                })
                            }
                        }
                    };
                    self.linear.notify_read(n);
                }
                Ok(LinearReadEvent::Record { opcode, data }) if !lengths::fit(opcode, data) => self
                    .corrupt(format!(
                        "a length in a record (opcode {opcode:#04x}) runs past its end"
                    ))?,
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    let parsed = mcap::parse_record(opcode, data).map(Record::into_owned);
                    match parsed {
                        Ok(record) => {
                            let mut out = Vec::new();
                            match self.take_record(record, &mut out) {
                                Ok(()) => self.pending.extend(out),
                                Err(reason) => self.end(FileEnd::Truncated { reason }),
                            }
                        }
                        Err(e) => self.stop(e)?,
                    }
                }
                Err(e) => self.stop(e)?,
            }
        }
        Ok(())
    }

    /// Ends the scan on a reader error: not-an-MCAP before the header is a hard error,
    /// anything after it a truncated file.
    fn stop(&mut self, e: mcap::McapError) -> Result<(), RecordError> {
        let reason = match e {
            mcap::McapError::UnexpectedEof if self.seen_header => {
                "file ends inside a record".to_owned()
            }
            e => e.to_string(),
        };
        self.corrupt(reason)
    }

    /// Ends the scan at a record that cannot be read (`reason`): not an MCAP before the
    /// header, a truncated file after it.
    fn corrupt(&mut self, reason: String) -> Result<(), RecordError> {
        if !self.seen_header {
            self.done = true;
            return Err(RecordError::NotMcap {
                path: self.path.clone(),
                reason,
            });
        }
        self.end(FileEnd::Truncated { reason });
        Ok(())
    }

    fn end(&mut self, end: FileEnd) {
        self.done = true;
        self.pending.push_back(RecordEvent::End(end));
    }

    /// Turns one record into events in `out`; `Err` names what is wrong with it.
    fn take_record(
        &mut self,
        record: Record<'_>,
        out: &mut Vec<RecordEvent>,
    ) -> Result<(), String> {
        match record {
            Record::Header(_) => self.seen_header = true,
            Record::Schema { header, data } => {
                if self.in_summary || self.schemas.contains_key(&header.id) {
                    return Ok(());
                }
                let s = Arc::new(SchemaInfo {
                    id: header.id,
                    name: header.name,
                    encoding: header.encoding,
                    text: String::from_utf8_lossy(&data).into_owned(),
                });
                self.schemas.insert(s.id, Arc::clone(&s));
                out.push(RecordEvent::Schema(s));
            }
            Record::Channel(c) => {
                if self.in_summary || self.channels.contains_key(&c.id) {
                    return Ok(());
                }
                let schema = match c.schema_id {
                    0 => None,
                    id => Some(Arc::clone(self.schemas.get(&id).ok_or_else(|| {
                        format!(
                            "channel {} ({}) refers to unknown schema {id}",
                            c.id, c.topic
                        )
                    })?)),
                };
                let ch = Arc::new(ChannelInfo {
                    id: c.id,
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    schema,
                    metadata: c.metadata,
                });
                self.channels.insert(ch.id, Arc::clone(&ch));
                out.push(RecordEvent::Channel(ch));
            }
            Record::Message { header, data } => {
                let channel = self
                    .channels
                    .get(&header.channel_id)
                    .ok_or_else(|| format!("message on unknown channel {}", header.channel_id))?;
                out.push(RecordEvent::Message(RecordedMessage {
                    channel: Arc::clone(channel),
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                }));
            }
            // The linear reader opens the file's chunks itself: one here is inside a chunk.
            Record::Chunk { .. } => return Err("a chunk inside a chunk".into()),
            Record::Metadata(m) => out.push(RecordEvent::Metadata(MetadataRecord {
                name: m.name,
                values: m.metadata,
            })),
            Record::Attachment { header, data, .. } => {
                out.push(RecordEvent::Attachment(AttachmentRecord {
                    name: header.name,
                    media_type: header.media_type,
                    log_time: header.log_time,
                    create_time: header.create_time,
                    data: data.into_owned(),
                }))
            }
            Record::DataEnd(_) => self.in_summary = true,
            Record::Statistics(s) => self.summary_message_count = Some(s.message_count),
            _ => {}
        }
        Ok(())
    }
}

impl Iterator for McapReader {
    type Item = Result<RecordEvent, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Err(e) = self.advance() {
            return Some(Err(e));
        }
        self.pending.pop_front().map(Ok)
    }
}

/// A whole file in memory.
#[derive(Clone, Debug)]
pub struct Recording {
    /// Schemas in file order.
    pub schemas: Vec<Arc<SchemaInfo>>,
    /// Channels in file order.
    pub channels: Vec<Arc<ChannelInfo>>,
    /// Messages in file order (not necessarily log-time order: each queue is written in
    /// order, the loop's and the other threads' interleave).
    pub messages: Vec<RecordedMessage>,
    /// Metadata records in file order.
    pub metadata: Vec<MetadataRecord>,
    /// Attachments in file order.
    pub attachments: Vec<AttachmentRecord>,
    /// How the file ended.
    pub end: FileEnd,
}

impl Recording {
    /// Reads all of `path` (closed, unclosed or truncated).
    pub fn read(path: impl AsRef<Path>) -> Result<Recording, RecordError> {
        let mut r = Recording {
            schemas: Vec::new(),
            channels: Vec::new(),
            messages: Vec::new(),
            metadata: Vec::new(),
            attachments: Vec::new(),
            end: FileEnd::Truncated {
                reason: "no end".into(),
            },
        };
        for event in McapReader::open(path)? {
            match event? {
                RecordEvent::Schema(s) => r.schemas.push(s),
                RecordEvent::Channel(c) => r.channels.push(c),
                RecordEvent::Message(m) => r.messages.push(m),
                RecordEvent::Metadata(m) => r.metadata.push(m),
                RecordEvent::Attachment(a) => r.attachments.push(a),
                RecordEvent::End(e) => r.end = e,
            }
        }
        Ok(r)
    }

    /// True when the file was closed properly.
    pub fn is_complete(&self) -> bool {
        self.end.is_complete()
    }

    /// Number of messages per topic.
    pub fn counts_by_topic(&self) -> BTreeMap<String, u64> {
        let mut counts = BTreeMap::new();
        for m in &self.messages {
            *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
        }
        counts
    }

    /// The messages on `topic`, in file order.
    pub fn messages_on<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a RecordedMessage> {
        self.messages
            .iter()
            .filter(move |m| m.channel.topic == topic)
    }

    /// The first metadata record called `name`.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|m| m.name == name)
            .map(|m| &m.values)
    }

    /// The first attachment called `name`.
    pub fn attachment(&self, name: &str) -> Option<&AttachmentRecord> {
        self.attachments.iter().find(|a| a.name == name)
    }

    /// Records the recorder says it lost (loop records and messages, to full queues or a
    /// failed writer): the final count when the file was closed, else the largest
    /// periodic one; what the file shows of the run is short by them.
    pub fn lost_records(&self) -> u64 {
        let count = |k: &str| -> u64 {
            self.metadata(super::STATS_METADATA)
                .and_then(|m| m.get(k))
                .and_then(|v| v.parse().ok())
                .unwrap_or(0)
        };
        let periodic = self
            .messages
            .iter()
            .filter(|m| m.schema_name() == RecorderStats::SCHEMA_NAME)
            .filter_map(|m| match m.decode() {
                Ok(Decoded::RecorderStats(s)) => Some(s.dropped()),
                _ => None,
            })
            .max()
            .unwrap_or(0);
        periodic.max(count("loop_records_dropped") + count("messages_dropped"))
    }
}

/// A recorded payload decoded into its coop type.
#[derive(Clone, Debug, PartialEq)]
pub enum Decoded {
    /// A `NodeState` wire message, validated into a sample.
    NodeState(Sample),
    /// A `StartAnnouncement` wire message.
    StartAnnouncement(StartAnnouncement),
    /// A control step.
    ControlStep(ControlStep),
    /// A reception event.
    RxEvent(RxEvent),
    /// A received message refused on arrival, as it came.
    RefusedPayload(RefusedPayload),
    /// Loop statistics.
    LoopStats(Box<LoopStats>),
    /// Recorder statistics.
    RecorderStats(RecorderStats),
    /// An input of an agent's loop.
    LoopInput(LoopInput),
}

impl RecordedMessage {
    /// The channel's topic.
    pub fn topic(&self) -> &str {
        &self.channel.topic
    }

    /// Name of the channel's schema (empty when it has none).
    pub fn schema_name(&self) -> &str {
        self.channel.schema.as_ref().map_or("", |s| s.name.as_str())
    }

    /// Decodes the payload by its schema name.
    pub fn decode(&self) -> Result<Decoded, RecordError> {
        let bad = |reason: String| RecordError::Payload {
            topic: self.channel.topic.clone(),
            log_time: self.log_time,
            reason,
        };
        let d = &self.data;
        Ok(match self.schema_name() {
            NodeState::SCHEMA_NAME => {
                Decoded::NodeState(NodeState::decode_sample(d).map_err(|e| bad(e.to_string()))?)
            }
            StartAnnouncement::SCHEMA_NAME => Decoded::StartAnnouncement(
                StartAnnouncement::decode(d).map_err(|e| bad(e.to_string()))?,
            ),
            ControlStep::SCHEMA_NAME => {
                Decoded::ControlStep(ControlStep::decode(d).map_err(|e| bad(e.to_string()))?)
            }
            RxEvent::SCHEMA_NAME => {
                Decoded::RxEvent(RxEvent::decode(d).map_err(|e| bad(e.to_string()))?)
            }
            RefusedPayload::SCHEMA_NAME => {
                Decoded::RefusedPayload(RefusedPayload::decode(d).map_err(|e| bad(e.to_string()))?)
            }
            LoopStats::SCHEMA_NAME => Decoded::LoopStats(Box::new(
                LoopStats::decode(d).map_err(|e| bad(e.to_string()))?,
            )),
            RecorderStats::SCHEMA_NAME => {
                Decoded::RecorderStats(RecorderStats::decode(d).map_err(|e| bad(e.to_string()))?)
            }
            LoopInput::SCHEMA_NAME => {
                Decoded::LoopInput(LoopInput::decode(d).map_err(|e| bad(e.to_string()))?)
            }
            other => return Err(bad(format!("unknown schema {other:?}"))),
        })
    }
}
