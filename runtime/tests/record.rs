//! MCAP recording end to end: write files with every record kind, read them back with
//! `record::reader` and with the reference Python readers, truncate them, kill a writer.

use common::sample::Sample;
use common::telemetry::StepTelemetry;
use common::wire::{NodeState, StartAnnouncement};
use runtime::record::{
    scenario_time_ns, wall_clock_ns, Clock, Decoded, Direction, Fate, FileEnd, HistogramSummary,
    LoopStats, MessageSchema, Overflow, ProcessRole, RecordError, Recorder, RecorderConfig,
    RecorderMeta, RecorderStats, Recording, RxReport, PROCESS_METADATA, RECORD_VERSION,
    SCENARIO_ATTACHMENT, STATS_METADATA,
};
use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

const SCENARIO_TOML: &str = "name = \"rt\"\n[graph]\nnodes = 3\n";

/// A fresh file path under cargo's per-target temporary directory.
fn tmp(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{name}-{}.mcap", std::process::id()))
}

/// Removes the files it holds when a test passes (a failing test leaves them to look at).
struct Cleanup(Vec<PathBuf>);

impl Drop for Cleanup {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            for p in &self.0 {
                let _ = std::fs::remove_file(p);
            }
        }
    }
}

fn meta(role: ProcessRole, node: Option<u32>, clock: Clock) -> RecorderMeta {
    RecorderMeta {
        role,
        node,
        scenario_name: "rt".into(),
        scenario_toml: SCENARIO_TOML.into(),
        command_line: vec!["coop".into(), "agent".into(), "--node=1".into()],
        clock,
        extra: BTreeMap::from([("host".to_owned(), "test".to_owned())]),
    }
}

/// A recorder of agent 1 (wall clock) writing `path` with `config`.
fn agent_recorder(path: &Path, config: RecorderConfig) -> Recorder {
    Recorder::create(path, meta(ProcessRole::Agent, Some(1), Clock::Wall), config).unwrap()
}

fn step(node: u32, i: u64) -> StepTelemetry {
    let mut s = StepTelemetry::new(node, 2, 4);
    s.t = i as f64 * 1e-3;
    s.u[..2].copy_from_slice(&[i as f64, -(i as f64)]);
    s.e[..2].copy_from_slice(&[0.5, 0.25]);
    s.r[..2].copy_from_slice(&[0.1, 0.2]);
    s.tracking[..2].copy_from_slice(&[0.01, f64::NAN]);
    s.nn_norms = [1.5, 0.0];
    s.indicator = 1.0;
    s.state[..4].copy_from_slice(&[1.0, 2.0, 3.0, i as f64]);
    s
}

fn node_state(node: u32, seq: u64) -> Vec<u8> {
    let mut s = Sample::zeros(node, 2, 3);
    s.seq = seq;
    s.t = seq as f64 * 1e-3;
    s.stamp_ns = 1_700_000_000_000_000_000 + seq as i64;
    s.x[0][0] = seq as f64;
    NodeState::from_sample(&s).encode()
}

fn report(node: u32, source: u32, seq: u64, fate: Fate) -> RxReport {
    RxReport {
        node,
        source,
        seq,
        fate,
        netem_delay_ns: 2_000_000,
        age_used_ns: if fate == Fate::Delivered {
            3_000_000
        } else {
            -1
        },
        payload_size: 100,
    }
}

fn loop_stats(node: u32, is_final: bool) -> LoopStats {
    let h = HistogramSummary {
        count: 100,
        min_ns: 1_000,
        p50_ns: 2_000,
        p90_ns: 5_000,
        p99_ns: 9_000,
        max_ns: 20_000,
        mean_ns: 2_500.0,
    };
    LoopStats {
        version: RECORD_VERSION,
        node,
        t: 1.0,
        is_final,
        ticks: 1000,
        overruns: 2,
        skipped_ticks: 1,
        rx_delivered: 990,
        rx_dropped_netem: 7,
        rx_dropped_invalid: 1,
        rx_dropped_stale: 2,
        lateness_ns: h,
        compute_ns: h,
        neighbour_age_ns: h,
        steal_ns: 10_000_000,
        steal_max_per_s_ns: 10_000_000,
        ..LoopStats::default()
    }
}

/// Counts of what [`write_all_kinds`] wrote, per topic (recorder_stats excluded: its
/// periodic count depends on time).
struct Written {
    counts: BTreeMap<String, u64>,
    stats: RecorderStats,
}

/// Writes every record kind through both handles of an agent (node 1) recorder.
fn write_all_kinds(path: &Path, steps: u64) -> Written {
    // Back-pressure, so that the counts do not depend on the writer's speed.
    let rec = agent_recorder(
        path,
        RecorderConfig {
            overflow: Overflow::Block,
            ..RecorderConfig::real_time()
        },
    );
    let sink = rec.step_sink();
    let handle = rec.handle();
    let tx: Arc<str> = "coop/rt/1/state".into();
    let rx: Arc<str> = "coop/rt/2/state".into();
    let t0 = wall_clock_ns();
    let mut accepted = 0u64;
    for i in 0..steps {
        let now = t0 + i * 1_000_000;
        accepted += sink.push(now, &step(1, i)) as u64;
        accepted += handle.message(
            Direction::Tx,
            Arc::clone(&tx),
            MessageSchema::NODE_STATE,
            now,
            now,
            node_state(1, i),
        ) as u64;
        accepted += handle.message(
            Direction::Rx,
            Arc::clone(&rx),
            MessageSchema::NODE_STATE,
            now + 500,
            1_700_000_000_000_000_000 + i,
            node_state(2, i),
        ) as u64;
        let fate = Fate::ALL[i as usize % Fate::ALL.len()];
        if fate == Fate::DroppedInvalid {
            accepted +=
                handle.rx_event(now, &report(1, 2, i, fate), "dim 9 outside 1..=6".into()) as u64;
        } else {
            accepted += sink.push_rx(now, &report(1, 2, i, fate), "") as u64;
        }
    }
    accepted += handle.message(
        Direction::Rx,
        "coop/rt/start",
        MessageSchema::START_ANNOUNCEMENT,
        t0,
        t0 - 5,
        StartAnnouncement::new(t0 as i64 - 5, t0 as i64 + 1_000_000_000, "rt", 10.0).encode(),
    ) as u64;
    accepted += handle.loop_stats(t0 + steps * 1_000_000, &loop_stats(1, false)) as u64;
    accepted += handle.loop_stats(t0 + steps * 1_000_000 + 1, &loop_stats(1, true)) as u64;
    assert_eq!(
        accepted,
        4 * steps + 3,
        "no push refused under back-pressure"
    );
    let stats = rec.close().unwrap();
    let counts = BTreeMap::from([
        ("coop/rt/1/control".to_owned(), steps),
        ("coop/rt/1/state".to_owned(), steps),
        ("coop/rt/2/state".to_owned(), steps),
        ("coop/rt/1/rx_events".to_owned(), steps),
        ("coop/rt/start".to_owned(), 1),
        ("coop/rt/1/loop_stats".to_owned(), 2),
    ]);
    Written { counts, stats }
}

/// Per-topic counts without the recorder's own (time-dependent) channel.
fn counts_without_recorder(r: &Recording) -> BTreeMap<String, u64> {
    let mut c = r.counts_by_topic();
    c.remove("coop/rt/1/recorder_stats");
    c
}

#[test]
fn every_record_kind_round_trips() {
    let path = tmp("all-kinds");
    let _cleanup = Cleanup(vec![path.clone()]);
    let w = write_all_kinds(&path, 3000);
    assert_eq!(w.stats.dropped(), 0);
    // Fates cycle over Fate::ALL; the invalid ones travel with their reason as messages.
    let invalid = (0..3000usize)
        .filter(|i| Fate::ALL[i % Fate::ALL.len()] == Fate::DroppedInvalid)
        .count() as u64;
    assert_eq!(w.stats.loop_records_written, 3000 + (3000 - invalid));
    assert_eq!(w.stats.messages_written, 2 * 3000 + invalid + 3);

    let r = Recording::read(&path).unwrap();
    assert!(r.is_complete(), "{:?}", r.end);
    match &r.end {
        FileEnd::Complete {
            summary_message_count: Some(n),
        } => assert_eq!(*n as usize, r.messages.len()),
        other => panic!("no summary statistics: {other:?}"),
    }
    assert_eq!(counts_without_recorder(&r), w.counts);

    // Configuration: attachment and metadata.
    let att = r.attachment(SCENARIO_ATTACHMENT).unwrap();
    assert_eq!(att.data, SCENARIO_TOML.as_bytes());
    assert_eq!(att.media_type, "application/toml");
    let process = r.metadata(PROCESS_METADATA).unwrap();
    assert_eq!(process["role"], "agent");
    assert_eq!(process["node"], "1");
    assert_eq!(process["scenario"], "rt");
    assert_eq!(process["clock"], "wall");
    assert_eq!(process["extra.host"], "test");
    assert_eq!(process["record_version"], RECORD_VERSION.to_string());
    let argv: Vec<String> = serde_json::from_str(&process["command_line"]).unwrap();
    assert_eq!(argv, ["coop", "agent", "--node=1"]);
    let closing = r.metadata(STATS_METADATA).unwrap();
    assert_eq!(
        closing["loop_records_written"],
        w.stats.loop_records_written.to_string()
    );
    assert_eq!(closing["messages_dropped"], "0");

    // Schemas: every message kind with its ros2msg text.
    let mut names: Vec<&str> = r.schemas.iter().map(|s| s.name.as_str()).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "coop_msgs/msg/ControlStep",
            "coop_msgs/msg/LoopStats",
            "coop_msgs/msg/NodeState",
            "coop_msgs/msg/RecorderStats",
            "coop_msgs/msg/RxEvent",
            "coop_msgs/msg/StartAnnouncement",
        ]
    );
    assert!(r.schemas.iter().all(|s| s.encoding == "ros2msg"));
    assert!(r.channels.iter().all(|c| c.message_encoding == "cdr"));
    let dir = |topic: &str| {
        r.channels
            .iter()
            .find(|c| c.topic == topic)
            .and_then(|c| c.metadata.get("direction").cloned())
    };
    assert_eq!(dir("coop/rt/1/state").as_deref(), Some("tx"));
    assert_eq!(dir("coop/rt/2/state").as_deref(), Some("rx"));

    // Payloads: wire bytes exact, times kept, sequences contiguous, everything decodes.
    let rx: Vec<_> = r.messages_on("coop/rt/2/state").collect();
    for (i, m) in rx.iter().enumerate() {
        assert_eq!(m.data, node_state(2, i as u64));
        assert_eq!(m.publish_time, 1_700_000_000_000_000_000 + i as u64);
        assert_eq!(m.sequence, i as u32);
    }
    let mut fates = BTreeMap::new();
    for m in &r.messages {
        match m.decode().unwrap() {
            Decoded::ControlStep(c) if c.u[0] == 7.0 => {
                assert_eq!(
                    format!("{:?}", c.to_telemetry()),
                    format!("{:?}", step(1, 7))
                );
            }
            Decoded::RxEvent(e) => {
                assert_eq!(e.fate_name, e.fate().unwrap().name());
                assert_eq!(e.reason.is_empty(), e.fate() != Some(Fate::DroppedInvalid));
                *fates.entry(e.fate_name).or_insert(0) += 1;
            }
            Decoded::StartAnnouncement(a) => assert_eq!(a.scenario, "rt"),
            _ => {}
        }
    }
    assert_eq!(fates.len(), Fate::ALL.len());
    for (k, f) in Fate::ALL.iter().enumerate() {
        let expected = (0..3000usize).filter(|i| i % Fate::ALL.len() == k).count() as u64;
        assert_eq!(fates[f.name()], expected, "{f:?}");
    }

    // The last RecorderStats is the final one and agrees with close().
    let last = r.messages_on("coop/rt/1/recorder_stats").last().unwrap();
    match last.decode().unwrap() {
        Decoded::RecorderStats(s) => assert_eq!(
            s,
            RecorderStats {
                is_final: true,
                ..w.stats
            }
        ),
        other => panic!("{other:?}"),
    }
}

/// Byte ranges `[start, end)` of the top-level chunk records of an MCAP file.
fn chunk_ranges(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut pos = 8; // magic
    while pos + 9 <= bytes.len() {
        let op = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        let end = pos + 9 + len;
        if op == 0x06 {
            out.push((pos, end));
        }
        if op == 0x02 {
            break; // footer
        }
        pos = end;
    }
    out
}

/// Number of messages inside the chunk record at `bytes[start..end]`.
fn messages_in_chunk(bytes: &[u8], (start, end): (usize, usize)) -> usize {
    let rec = mcap::parse_record(bytes[start], &bytes[start + 9..end]).unwrap();
    let mcap::records::Record::Chunk { header, data } = rec else {
        panic!("not a chunk")
    };
    mcap::read::ChunkReader::new(header, &data)
        .unwrap()
        .filter(|r| matches!(r, Ok(mcap::records::Record::Message { .. })))
        .count()
}

/// Writes a multi-chunk file and returns (path, bytes, chunk ranges).
fn multi_chunk_file(name: &str) -> (PathBuf, Vec<u8>, Vec<(usize, usize)>) {
    let path = tmp(name);
    write_all_kinds(&path, 20_000);
    let bytes = std::fs::read(&path).unwrap();
    let chunks = chunk_ranges(&bytes);
    assert!(
        chunks.len() >= 3,
        "want several chunks, got {}",
        chunks.len()
    );
    (path, bytes, chunks)
}

#[test]
fn truncated_file_is_read_up_to_its_last_complete_chunk() {
    let (path, bytes, chunks) = multi_chunk_file("truncate");
    let mut cleanup = Cleanup(vec![path.clone()]);
    let full = Recording::read(&path).unwrap();
    let last = *chunks.last().unwrap();
    let in_last = messages_in_chunk(&bytes, last);
    assert!(in_last > 0);
    let kept = full.messages.len() - in_last;

    for (label, cut) in [
        ("mid last chunk", last.0 + (last.1 - last.0) / 2),
        ("at last chunk start", last.0),
        ("one byte into last chunk", last.0 + 1),
        ("one byte short of last chunk end", last.1 - 1),
    ] {
        let cut_path = tmp(&format!("truncate-{}", cut));
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        cleanup.0.push(cut_path.clone());
        let r = Recording::read(&cut_path).unwrap();
        assert!(
            matches!(r.end, FileEnd::Truncated { .. }),
            "{label}: {:?}",
            r.end
        );
        assert_eq!(r.messages.len(), kept, "{label}");
        assert_eq!(r.messages[..], full.messages[..kept], "{label}");
        assert!(r.metadata(PROCESS_METADATA).is_some(), "{label}");
        assert!(r.attachment(SCENARIO_ATTACHMENT).is_some(), "{label}");
        assert!(r.metadata(STATS_METADATA).is_none(), "{label}");
    }

    // A damaged middle chunk ends the scan there: the earlier chunks are still returned.
    let mut damaged = bytes.clone();
    let second = chunks[1];
    damaged[(second.0 + second.1) / 2] ^= 0xff;
    let damaged_path = tmp("truncate-damaged");
    std::fs::write(&damaged_path, &damaged).unwrap();
    cleanup.0.push(damaged_path.clone());
    let r = Recording::read(&damaged_path).unwrap();
    assert!(matches!(r.end, FileEnd::Truncated { .. }), "{:?}", r.end);
    let first = messages_in_chunk(&bytes, chunks[0]);
    assert_eq!(r.messages[..], full.messages[..first]);

    // A file cut inside its magic is not an MCAP file at all.
    let stub = tmp("truncate-stub");
    std::fs::write(&stub, &bytes[..4]).unwrap();
    cleanup.0.push(stub.clone());
    assert!(matches!(
        Recording::read(&stub),
        Err(RecordError::NotMcap { .. })
    ));
    assert!(matches!(
        Recording::read(tmp("does-not-exist")),
        Err(RecordError::Io { what: "open", .. })
    ));
}

#[test]
fn simulator_mode_loses_nothing() {
    const STEPS: u64 = 200_000;
    const NODES: u32 = 4;
    let path = tmp("sim");
    let _cleanup = Cleanup(vec![path.clone()]);
    let config = RecorderConfig {
        // A small queue: the writer is the bottleneck and the pushes must wait, not drop.
        queue_capacity: 256,
        message_queue_capacity: 256,
        ..RecorderConfig::simulator()
    };
    assert_eq!(config.overflow, Overflow::Block);
    let rec =
        Recorder::create(&path, meta(ProcessRole::Sim, None, Clock::Virtual), config).unwrap();
    let sink = rec.step_sink();
    let handle = rec.handle();
    let topic: Arc<str> = "coop/rt/0/state".into();
    for i in 0..STEPS {
        let node = 1 + (i % NODES as u64) as u32;
        let k = i / NODES as u64;
        let log = scenario_time_ns(k as f64 * 1e-3);
        assert!(sink.push(log, &step(node, k)));
        if node == 1 {
            assert!(handle.message(
                Direction::Tx,
                Arc::clone(&topic),
                MessageSchema::NODE_STATE,
                log,
                log,
                node_state(0, k)
            ));
        }
    }
    let stats = rec.close().unwrap();
    assert_eq!(stats.dropped(), 0);
    assert_eq!(stats.loop_records_written, STEPS);
    assert_eq!(stats.messages_written, STEPS / NODES as u64);

    let r = Recording::read(&path).unwrap();
    assert!(r.is_complete());
    assert_eq!(r.metadata(PROCESS_METADATA).unwrap()["clock"], "virtual");
    for node in 1..=NODES {
        let topic = format!("coop/rt/{node}/control");
        let mut n = 0u64;
        for (k, m) in r.messages_on(&topic).enumerate() {
            assert_eq!(
                m.log_time,
                scenario_time_ns(k as f64 * 1e-3),
                "{topic} #{k}"
            );
            let Decoded::ControlStep(c) = m.decode().unwrap() else {
                panic!("{topic}: not a ControlStep")
            };
            assert_eq!(c.u[0], k as f64, "{topic} #{k}");
            n += 1;
        }
        assert_eq!(n, STEPS / NODES as u64, "{topic}");
    }
    assert_eq!(r.counts_by_topic()["coop/rt/0/state"], STEPS / NODES as u64);
    // A virtual-clock file stamps its recorder stats with scenario time.
    let last = r.messages_on("coop/rt/sim/recorder_stats").last().unwrap();
    assert_eq!(
        last.log_time,
        scenario_time_ns((STEPS / NODES as u64 - 1) as f64 * 1e-3)
    );
}

#[test]
fn real_time_mode_counts_every_loss_in_the_file() {
    const PUSHES: u64 = 100_000;
    let path = tmp("lossy");
    let _cleanup = Cleanup(vec![path.clone()]);
    let config = RecorderConfig {
        queue_capacity: 2,
        message_queue_capacity: 2,
        ..RecorderConfig::real_time()
    };
    let rec = agent_recorder(&path, config);
    let sink = rec.step_sink();
    let handle = rec.handle();
    let t0 = wall_clock_ns();
    let (mut refused_steps, mut refused_msgs) = (0u64, 0u64);
    // A flood far faster than the writer can encode and compress: most pushes must fail.
    for i in 0..PUSHES {
        refused_steps += !sink.push(t0 + i, &step(1, i)) as u64;
        refused_msgs += !handle.message(
            Direction::Tx,
            "coop/rt/1/state",
            MessageSchema::NODE_STATE,
            t0 + i,
            t0 + i,
            node_state(1, i),
        ) as u64;
    }
    assert_eq!(sink.dropped(), refused_steps);
    assert_eq!(handle.dropped(), refused_msgs);
    assert!(
        refused_steps > 0 && refused_msgs > 0,
        "the flood must overflow a 2-slot queue"
    );
    let stats = rec.close().unwrap();
    assert_eq!(stats.loop_records_dropped, refused_steps);
    assert_eq!(stats.messages_dropped, refused_msgs);
    assert_eq!(stats.loop_records_written + refused_steps, PUSHES);
    assert_eq!(stats.messages_written + refused_msgs, PUSHES);

    // After close every push is refused (and counted).
    assert!(!sink.push(t0, &step(1, 0)));
    assert_eq!(sink.dropped(), refused_steps + 1);

    let r = Recording::read(&path).unwrap();
    assert!(r.is_complete());
    let counts = r.counts_by_topic();
    assert_eq!(counts["coop/rt/1/control"], PUSHES - refused_steps);
    assert_eq!(counts["coop/rt/1/state"], PUSHES - refused_msgs);
    let closing = r.metadata(STATS_METADATA).unwrap();
    assert_eq!(closing["loop_records_dropped"], refused_steps.to_string());
    assert_eq!(closing["messages_dropped"], refused_msgs.to_string());
    let last = r.messages_on("coop/rt/1/recorder_stats").last().unwrap();
    let Decoded::RecorderStats(s) = last.decode().unwrap() else {
        panic!("not RecorderStats")
    };
    assert!(s.is_final);
    assert_eq!(
        (s.loop_records_dropped, s.messages_dropped),
        (refused_steps, refused_msgs)
    );
}

#[test]
fn bad_config_and_unwritable_path_are_errors() {
    let config = RecorderConfig {
        chunk_interval: Duration::from_millis(1500),
        ..RecorderConfig::default()
    };
    let e = Recorder::create(
        tmp("bad"),
        meta(ProcessRole::Leader, Some(0), Clock::Wall),
        config,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("chunk_interval"), "{e}");
    let e = Recorder::create(
        "/nonexistent-dir/x.mcap",
        meta(ProcessRole::Leader, Some(0), Clock::Wall),
        RecorderConfig::default(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("/nonexistent-dir/x.mcap"), "{e}");
}

/// The Python interpreter with the reference MCAP readers, or `None` when the check is
/// explicitly skipped with `COOP_SKIP_PYTHON=1`.
fn python() -> Option<PathBuf> {
    if std::env::var("COOP_SKIP_PYTHON").as_deref() == Ok("1") {
        eprintln!("COOP_SKIP_PYTHON=1: skipping the Python MCAP reader check");
        return None;
    }
    if let Ok(p) = std::env::var("COOP_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    if venv.exists() {
        return Some(venv);
    }
    panic!(
        "the Python MCAP readers are not set up: run `bash tests/py/setup_venv.sh` (creates \
         .venv at the repository root), or set COOP_PYTHON to a python that has \
         tests/py/requirements.txt installed, or set COOP_SKIP_PYTHON=1 to skip this check"
    );
}

/// Runs `tests/py/read_mcap.py` on `path`; returns its JSON report of that file.
fn python_report(python: &Path, path: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/py/read_mcap.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(path)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.display()));
    assert!(
        out.status.success(),
        "read_mcap.py failed on {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    json[path.to_str().unwrap()].clone()
}

fn python_counts(report: &serde_json::Value) -> BTreeMap<String, u64> {
    report["channels"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
        .collect()
}

#[test]
fn python_reader_decodes_everything_and_agrees() {
    let Some(py) = python() else { return };
    let (path, bytes, chunks) = multi_chunk_file("python");
    let _cleanup = Cleanup(vec![path.clone(), tmp("python-cut")]);
    let ours = Recording::read(&path).unwrap();
    let theirs = python_report(&py, &path);
    assert_eq!(theirs["complete"], true);
    assert_eq!(python_counts(&theirs), ours.counts_by_topic());
    let schemas: Vec<&str> = theirs["schemas"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    assert_eq!(schemas.len(), 6, "{schemas:?}");
    assert_eq!(theirs["attachments"][0]["name"], SCENARIO_ATTACHMENT);
    let meta_names: Vec<&str> = theirs["metadata"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(meta_names, [PROCESS_METADATA, STATS_METADATA]);

    // An unfinished copy: both readers stop at the same record.
    let last = *chunks.last().unwrap();
    let cut = tmp("python-cut");
    std::fs::write(&cut, &bytes[..(last.0 + last.1) / 2]).unwrap();
    let ours = Recording::read(&cut).unwrap();
    let theirs = python_report(&py, &cut);
    assert_eq!(theirs["complete"], false);
    assert!(!ours.is_complete());
    assert_eq!(python_counts(&theirs), ours.counts_by_topic());
}

/// Env var that turns [`sigkill_child`] into the recording child of
/// [`sigkill_loses_at_most_the_last_second`]; its value is the file to write.
const KILL_CHILD_ENV: &str = "COOP_RECORD_KILL_CHILD";

/// The child process of [`sigkill_loses_at_most_the_last_second`] (run only by it, through
/// `--ignored`): records a 1 kHz loop with the default real-time config until killed.
#[test]
#[ignore = "child process of sigkill_loses_at_most_the_last_second"]
fn sigkill_child() {
    let Ok(path) = std::env::var(KILL_CHILD_ENV) else {
        return;
    };
    let rec = agent_recorder(Path::new(&path), RecorderConfig::real_time());
    let sink = rec.step_sink();
    let handle = rec.handle();
    let topic: Arc<str> = "coop/rt/1/state".into();
    let start = Instant::now();
    println!("recording");
    for i in 0u64.. {
        let due = start + Duration::from_millis(i);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let now = wall_clock_ns();
        assert!(sink.push(now, &step(1, i)), "step {i} dropped");
        assert!(handle.message(
            Direction::Tx,
            Arc::clone(&topic),
            MessageSchema::NODE_STATE,
            now,
            now,
            node_state(1, i)
        ));
    }
}

#[test]
fn a_sigkilled_recording_keeps_every_step_up_to_its_last_chunk() {
    let path = tmp("killed");
    let _cleanup = Cleanup(vec![path.clone()]);
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "record::sigkill_child",
            "--exact",
            "--ignored",
            "--nocapture",
        ])
        .env(KILL_CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    while !line.starts_with("recording") {
        line.clear();
        assert!(
            out.read_line(&mut line).unwrap() > 0,
            "child ended before recording"
        );
    }
    std::thread::sleep(Duration::from_millis(2500));
    let killed_at = wall_clock_ns();
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();

    let r = Recording::read(&path).unwrap();
    assert!(matches!(r.end, FileEnd::Truncated { .. }), "{:?}", r.end);
    assert!(r.metadata(PROCESS_METADATA).is_some());
    let steps: Vec<_> = r.messages_on("coop/rt/1/control").collect();
    assert!(!steps.is_empty(), "nothing survived the kill");
    // Steps are pushed in order with increasing log times: the surviving ones must be
    // 0..n without a gap. How much the kill cost depends on scheduling (the chunk interval
    // is 0.5 s plus the writer's wake-up), so it is printed, not asserted.
    for (k, m) in steps.iter().enumerate() {
        let Decoded::ControlStep(c) = m.decode().unwrap() else {
            panic!("not a ControlStep")
        };
        assert_eq!(c.u[0], k as f64, "gap before step {k}");
    }
    let last = steps.last().unwrap().log_time;
    let lost_ns = killed_at.saturating_sub(last);
    println!(
        "SIGKILL: last surviving step logged {:.3} s before the kill ({} steps kept)",
        lost_ns as f64 * 1e-9,
        steps.len()
    );
    assert!(r.counts_by_topic()["coop/rt/1/state"] > 0);

    if let Some(py) = python() {
        let theirs = python_report(&py, &path);
        assert_eq!(theirs["complete"], false);
        assert_eq!(python_counts(&theirs), r.counts_by_topic());
    }
}

/// Offsets of the bodies of the top-level records with opcode `op` in an MCAP file.
fn record_bodies(bytes: &[u8], op: u8) -> Vec<usize> {
    let mut at = 8; // after the magic
    let mut found = Vec::new();
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == op {
            found.push(at + 9);
        }
        if bytes[at] == 0x02 {
            break;
        }
        at += 9 + len;
    }
    found
}

/// Two inputs `fuzz/run` found (target `mcap`) that made the reader ask for gigabytes and
/// abort: a metadata record whose name claims 2.4 GB, and a chunk that claims to
/// decompress to petabytes. Both are now a truncated recording with the reason, read at
/// once. Before the fix the chunk made the allocator abort this process; the metadata
/// record's 2.4 GB may well be granted outside the fuzzer (overcommit), so it is the
/// fuzz target, under libFuzzer's 2 GB malloc limit, that guards that one.
#[test]
fn forged_lengths_are_refused_without_allocating_them() {
    let seed =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/mcap/consensus-0.02s.mcap");
    let good = std::fs::read(&seed).expect("the fuzz seed recording");
    let metadata = record_bodies(&good, 0x0C)[0];
    let chunk = record_bodies(&good, 0x06)[0];
    let mut cleanup = Cleanup(Vec::new());
    for (what, at, forged) in [
        (
            "metadata name length",
            metadata,
            &0x8f00_0000u32.to_le_bytes()[..],
        ),
        (
            "chunk uncompressed size",
            chunk + 16,
            &0x0006_0000_0000_0009u64.to_le_bytes()[..],
        ),
    ] {
        let mut bytes = good.clone();
        bytes[at..at + forged.len()].copy_from_slice(forged);
        let path = tmp("forged");
        std::fs::write(&path, &bytes).unwrap();
        cleanup.0.push(path.clone());
        let t = Instant::now();
        let r = Recording::read(&path).expect("a recording up to the forged record");
        assert!(
            matches!(&r.end, FileEnd::Truncated { reason } if !reason.is_empty()),
            "{what}: {:?}",
            r.end
        );
        eprintln!("{what}: {:?} in {:?}", r.end, t.elapsed());
    }
}

/// The fuzz target's seed recording of the current layout
/// (`fuzz/corpus/mcap/agent-ch5-0.05s.mcap`: agent 1 of a 0.05 s `coop launch` of ch5) is
/// read whole and every message in it decodes, each kind an agent records among them, so
/// that the fuzzer starts from messages that pass the version check. A change of
/// `RECORD_VERSION` fails this until the seed is recorded again (`coop launch
/// scenarios/ch5_manipulators.toml --duration 0.05 --out DIR`, then `DIR/agent-1.mcap`).
#[test]
fn the_fuzz_seed_recording_is_of_the_current_layout() {
    let seed =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/mcap/agent-ch5-0.05s.mcap");
    let rec = Recording::read(&seed).expect("the fuzz seed recording");
    assert!(rec.is_complete());
    let mut kinds = std::collections::BTreeSet::new();
    for m in &rec.messages {
        let decoded = m
            .decode()
            .unwrap_or_else(|e| panic!("{}: {e}", m.channel.topic));
        kinds.insert(match decoded {
            Decoded::NodeState(_) => "NodeState",
            Decoded::StartAnnouncement(_) => "StartAnnouncement",
            Decoded::ControlStep(_) => "ControlStep",
            Decoded::RxEvent(_) => "RxEvent",
            Decoded::RefusedPayload(_) => "RefusedPayload",
            Decoded::LoopStats(_) => "LoopStats",
            Decoded::RecorderStats(_) => "RecorderStats",
            Decoded::LoopInput(_) => "LoopInput",
        });
    }
    let want = [
        "ControlStep",
        "LoopInput",
        "LoopStats",
        "NodeState",
        "RecorderStats",
        "RxEvent",
        "StartAnnouncement",
    ];
    assert_eq!(kinds.into_iter().collect::<Vec<_>>(), want);
}

/// The agents' receive stage at the end of a run: a sample the full queue refused, one the
/// loop never drained (found by [`QueueStage::close_and_drain`]) and one pushed after the
/// queue closed are each counted in [`QueueStage::dropped`] and recorded as
/// `dropped_queue` with their reason; the one the loop drained is neither.
#[test]
fn the_receive_stage_counts_and_records_what_the_loop_never_drained() {
    use runtime::rt::handoff::Handoff;
    use runtime::transport::stage::{QueueStage, RxStage};

    let path = tmp("stage");
    let _cleanup = Cleanup(vec![path.clone()]);
    let rec = agent_recorder(
        &path,
        RecorderConfig {
            overflow: Overflow::Block,
            ..RecorderConfig::real_time()
        },
    );
    let queue = Arc::new(Handoff::new(2).unwrap());
    let stage = QueueStage::new(Arc::clone(&queue), 1, &[2], Some(rec.handle()));
    let deliver = |seq: u64| {
        let mut s = Sample::zeros(2, 2, 3);
        s.seq = seq;
        stage.deliver(2, s, wall_clock_ns() as i64, &[0; 100]);
    };
    // Two fit, the third finds the queue full; the loop drains one.
    for seq in 0..3 {
        deliver(seq);
    }
    assert_eq!(queue.pop().map(|a| a.sample.seq), Some(0));
    assert_eq!(stage.dropped(), 1);
    // The run ends with seq 1 still queued; seq 3 comes after the queue closed.
    stage.close_and_drain();
    assert_eq!(stage.dropped(), 2);
    deliver(3);
    stage.close_and_drain();
    assert_eq!(stage.dropped(), 3);
    assert_eq!(stage.dropped_from(2), 3);
    assert!(queue.pop().is_none());
    drop(stage);
    rec.close().unwrap();

    let mut dropped = Vec::new();
    for m in &Recording::read(&path).unwrap().messages {
        if let Decoded::RxEvent(e) = m.decode().unwrap() {
            assert_eq!(e.fate(), Some(Fate::DroppedQueue), "{e:?}");
            dropped.push((e.seq, e.reason));
        }
    }
    dropped.sort();
    assert_eq!(
        dropped,
        [
            (1, "arrived after the last step".to_owned()),
            (2, "receive queue to the loop full or closed".to_owned()),
            (3, "receive queue to the loop full or closed".to_owned()),
        ]
    );
}
