//! Recorder throughput: records per second into one file, through the same queues and
//! writer thread as a real run (encoding, zstd chunks, periodic flushes, final summary).
//!
//! `cargo bench -p coop-bench --bench record` prints `thrpt` in elements (= messages) per s.
//! Target: >= 200 000 messages/s.

use common::sample::Sample;
use common::telemetry::StepTelemetry;
use common::wire::NodeState;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use runtime::record::{
    scenario_time_ns, Clock, Direction, MessageSchema, ProcessRole, Recorder, RecorderConfig,
    RecorderMeta,
};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

const STEPS: u64 = 100_000;

fn path(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("bench-{name}.mcap"))
}

fn meta() -> RecorderMeta {
    RecorderMeta {
        role: ProcessRole::Sim,
        node: None,
        scenario_name: "bench".into(),
        scenario_toml: "name = \"bench\"\n".into(),
        command_line: vec!["bench".into()],
        clock: Clock::Virtual,
        extra: BTreeMap::new(),
    }
}

fn telemetry(node: u32, k: u64) -> StepTelemetry {
    let mut s = StepTelemetry::new(node, 2, 4);
    s.t = k as f64 * 1e-3;
    for c in 0..2 {
        s.u[c] = (k as f64 * 0.01 + c as f64).sin();
        s.e[c] = s.u[c] * 0.5;
        s.r[c] = s.u[c] * 0.25;
        s.tracking[c] = s.u[c] * 0.1;
    }
    s.state[..4].copy_from_slice(&[s.u[0], s.u[1], s.e[0], s.e[1]]);
    s
}

/// The simulator's pattern: 4 nodes' steps from one thread, back-pressure mode.
fn steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("record");
    g.sample_size(10);
    g.throughput(Throughput::Elements(STEPS));
    g.bench_function("control_steps_sim_mode", |b| {
        b.iter(|| {
            let rec = Recorder::create(path("steps"), meta(), RecorderConfig::simulator()).unwrap();
            let sink = rec.step_sink();
            for i in 0..STEPS {
                let node = 1 + (i % 4) as u32;
                let k = i / 4;
                sink.push(scenario_time_ns(k as f64 * 1e-3), &telemetry(node, k));
            }
            let stats = rec.close().unwrap();
            assert_eq!(stats.loop_records_written, STEPS);
        })
    });
    // Half steps, half wire payloads (already-encoded NodeState, as the transport hands
    // them over).
    let payloads: Vec<Vec<u8>> = (0..STEPS / 2)
        .map(|k| {
            let mut s = Sample::zeros(1, 2, 3);
            s.seq = k;
            s.t = k as f64 * 1e-3;
            s.x[0][0] = (k as f64).sin();
            NodeState::from_sample(&s).encode()
        })
        .collect();
    g.bench_function("steps_and_wire_messages", |b| {
        let topic: Arc<str> = "coop/bench/1/state".into();
        b.iter(|| {
            let rec = Recorder::create(path("mixed"), meta(), RecorderConfig::simulator()).unwrap();
            let sink = rec.step_sink();
            let handle = rec.handle();
            for (k, p) in payloads.iter().enumerate() {
                let log = scenario_time_ns(k as f64 * 1e-3);
                sink.push(log, &telemetry(1, k as u64));
                handle.message(
                    Direction::Tx,
                    Arc::clone(&topic),
                    MessageSchema::NODE_STATE,
                    log,
                    log,
                    p.clone(),
                );
            }
            let stats = rec.close().unwrap();
            assert_eq!(stats.dropped(), 0);
        })
    });
    g.finish();
}

criterion_group!(benches, steps);
criterion_main!(benches);
