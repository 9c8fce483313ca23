//! `coop analyze` as a user runs it: on `coop sim --record` output (figures equal to
//! `coop sim --summary-json`), on a truncated file, with `--compare`, and on a synthetic
//! two-process wall-clock run whose network figures are known by construction.

use crate::support::{coop, json, ok, scenario, tmp_dir};
use common::sample::Sample;
use common::scenario::Scenario;
use common::telemetry::StepTelemetry;
use common::wire::NodeState;
use runtime::record::{
    Clock, Direction, EdgeRxStats, Fate, HistogramSummary, LoopStats, MessageSchema, ProcessRole,
    Recorder, RecorderConfig, RecorderMeta, Recording, RefusedPayload, RxReport, RECORD_VERSION,
};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn ch5() -> PathBuf {
    scenario("ch5_manipulators.toml")
}

fn tmp(name: &str) -> PathBuf {
    tmp_dir("analyze", name)
}

/// `coop sim ch5 --set time.duration_s=4 [extra] --record DIR --summary-json DIR/sim.json`.
fn sim_record(dir: &Path, extra: &[&str]) -> Value {
    let summary = dir.join("sim.json");
    let run = dir.join("run");
    ok(coop()
        .arg("sim")
        .arg(ch5())
        .args(["--set", "time.duration_s=4"])
        .args(extra.iter().flat_map(|s| ["--set", s]))
        .arg("--record")
        .arg(&run)
        .arg("--summary-json")
        .arg(&summary)
        .output()
        .unwrap());
    json(&summary)
}

/// Width and height from a PNG's IHDR (bytes 16..24), after checking the signature.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        b.len() > 1000,
        "{} is only {} bytes",
        path.display(),
        b.len()
    );
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes(b[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

/// Figure size: 1200 px wide, 320 px per panel plus a 40 px title band (cli/ANALYZE.md).
fn figure_size(panels: u32) -> (u32, u32) {
    (1200, 40 + 320 * panels)
}

/// A horizon that is not a whole number of periods (2.0005 s at 1 ms: the simulator runs
/// 2001 periods, the last starting at 2.000 s, 500 of them in the tail from 1.500375 s):
/// the analysis counts the tail over the periods the run had, as the simulator does.
#[test]
fn a_horizon_between_periods_is_analysed_over_the_periods_run() {
    let dir = tmp("half-period");
    let sim = sim_record(&dir, &["time.duration_s=2.0005"]);
    let out = dir.join("out");
    ok(coop()
        .arg("analyze")
        .arg(dir.join("run"))
        .args(["--no-plots", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let got = json(&out.join("summary.json"));
    let (a, b) = (
        sim["agents"].as_array().unwrap(),
        got["agents"].as_array().unwrap(),
    );
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["tail_steps"], 500, "{x}");
        for k in [
            "tail_steps",
            "tracking_error_rms_tail",
            "sync_error_max_tail",
        ] {
            assert_eq!(x[k], y[k], "node {} {k}", x["node"]);
        }
    }
}

#[test]
fn sim_recording_analyses_to_the_sim_summary_with_plots() {
    let dir = tmp("sim");
    let sim = sim_record(&dir, &[]);
    // The file is in log-time order (the writer merges its two queues), so its chunks do
    // not overlap: no message is more than 1 us (a time's rounding) behind one before it.
    let rec = Recording::read(dir.join("run/sim.mcap")).unwrap();
    let mut latest = 0;
    for m in &rec.messages {
        assert!(
            m.log_time + 1_000 >= latest,
            "{} at {} ns after {latest} ns",
            m.topic(),
            m.log_time
        );
        latest = latest.max(m.log_time);
        // A state is stamped with the file's clock, scenario time.
        if let Ok(runtime::record::Decoded::NodeState(x)) = m.decode() {
            assert_eq!(x.stamp_ns as u64, m.log_time, "{}", m.topic());
        }
    }
    let out = dir.join("out");
    let stdout = ok(coop()
        .arg("analyze")
        .arg(dir.join("run"))
        .arg("--out")
        .arg(&out)
        .args(["--window", "1:2", "--window", "1000:1001"])
        .output()
        .unwrap());
    assert!(stdout.contains("complete"), "{stdout}");
    assert!(!stdout.contains("INCOMPLETE"), "{stdout}");
    assert!(stdout.contains("tail: last 25 % (t >= 3 s)"), "{stdout}");
    // A tail shorter than a period holds no step: said, not rounded to "0 %".
    let short = ok(coop()
        .arg("analyze")
        .arg(dir.join("run"))
        .args(["--tail-fraction", "0.0001", "--no-plots", "--out"])
        .arg(dir.join("short"))
        .output()
        .unwrap());
    for line in [
        "tail: last 0.01 % (t >= 3.9996 s)",
        "WARNING: the tail holds no step of any agent (a tail fraction shorter than a period)",
    ] {
        assert!(short.contains(line), "{line}:\n{short}");
    }
    let got = json(&out.join("summary.json"));
    assert_eq!(got["scenario"], sim["scenario"]);
    assert_eq!(got["duration_s"], sim["duration_s"]);
    assert_eq!(got["complete"], true);
    let (a, b) = (
        sim["agents"].as_array().unwrap(),
        got["agents"].as_array().unwrap(),
    );
    assert_eq!(a.len(), 5);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["node"], y["node"]);
        for k in [
            "tracking_error_rms_tail",
            "tracking_error_max_tail",
            "sync_error_rms_tail",
            "sync_error_max_tail",
            "u_max",
        ] {
            let (p, q) = (x[k].as_f64().unwrap(), y[k].as_f64().unwrap());
            assert!(
                (p - q).abs() <= 1e-9 * (1.0 + p.abs()),
                "node {} {k}: {p} vs {q}",
                x["node"]
            );
        }
    }
    // Extra sections: a window of 1000 steps per agent, settling, effort, no network.
    let w = &got["windows"][0];
    assert_eq!(w["start_s"], 1.0);
    assert_eq!(w["agents"][0]["control"]["samples"], 1000);
    // A window past the horizon holds no step: its figures are unmeasured, not 0.
    let past = &got["windows"][1]["agents"][0];
    assert_eq!(past["control"]["samples"], 0);
    assert!(
        past["tracking"]["rms"].is_null() && past["control"]["max"].is_null(),
        "{past}"
    );
    assert_eq!(got["effort"].as_array().unwrap().len(), 5);
    let u_max = got["effort"][0]["u_max"].as_f64().unwrap();
    assert_eq!(u_max, a[0]["u_max"].as_f64().unwrap());
    assert!(got["effort"][0]["u_sq_integral"].as_f64().unwrap() > 0.0);
    assert_eq!(got["settling"].as_array().unwrap().len(), 5);
    // The inboxes' fates are on the record: every edge, every sample used or accounted
    // for, no netem section (the scenario has none), no sent/lost/missed (no receptions).
    let edges = got["edges"].as_array().unwrap();
    assert_eq!(edges.len(), 8, "{edges:?}");
    for e in edges {
        assert!(e["fates"]["delivered"].as_u64().unwrap() > 3900, "{e}");
        for k in ["netem", "lost", "missed", "sent", "received", "rate_hz"] {
            assert!(e[k].is_null(), "{k}: {e}");
        }
        let age = e["age_used"]["max_ms"].as_f64().unwrap();
        assert!(age < 1e-3, "one step old at most in virtual time: {e}");
    }
    assert_eq!(got["files"][0]["role"], "sim");
    assert_eq!(got["files"][0]["complete"], true);
    // CSV: header plus one row per agent and step (5 agents x 4000 steps).
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,node,tracking0,tracking1,e0,e1,u0,u1,indicator"
    );
    assert_eq!(lines.count(), 5 * 4000);
    // Two position components: two panels per figure; the network figure has two.
    for f in ["states", "tracking", "sync", "control", "network"] {
        assert_eq!(
            png_size(&out.join(format!("{f}.png"))),
            figure_size(2),
            "{f}"
        );
    }
    // ch5 has no chapter-3 indicator.
    assert!(!out.join("indicator.png").exists());
}

#[test]
fn a_truncated_recording_is_analysed_and_reported_incomplete() {
    let dir = tmp("cut");
    sim_record(&dir, &[]);
    let full = std::fs::read(dir.join("run/sim.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() * 7 / 10]).unwrap();
    let out = dir.join("out");
    let stdout = ok(coop()
        .arg("analyze")
        .arg(&cut)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    assert!(stdout.contains("INCOMPLETE ("), "{stdout}");
    assert!(
        stdout.contains("INCOMPLETE RUN: analysed horizon"),
        "{stdout}"
    );
    let got = json(&out.join("summary.json"));
    assert_eq!(got["complete"], false);
    assert_eq!(got["files"][0]["complete"], false);
    assert!(got["files"][0]["truncated_reason"].is_string());
    let horizon = got["duration_s"].as_f64().unwrap();
    assert!(horizon > 0.5 && horizon < 4.0, "horizon {horizon}");
    assert_eq!(got["scenario_duration_s"], 4.0);
    let steps = got["tracking_gaps"][0]["steps"].as_u64().unwrap();
    assert!(steps > 0 && steps < 4000, "{steps} steps");
    assert!(
        got["agents"][0]["tracking_error_rms_tail"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert_eq!(png_size(&out.join("tracking.png")), figure_size(2));
}

#[test]
fn compare_says_which_run_tracks_better() {
    let (a, b) = (tmp("ip"), tmp("no_ip"));
    let sa = sim_record(&a, &[]);
    let sb = sim_record(&b, &["controller.ip_filter=false"]);
    let mean = |s: &Value| {
        let v = s["agents"].as_array().unwrap();
        v.iter()
            .map(|x| x["tracking_error_rms_tail"].as_f64().unwrap())
            .sum::<f64>()
            / v.len() as f64
    };
    let (ma, mb) = (mean(&sa), mean(&sb));
    assert_ne!(ma, mb, "the IP filter changes nothing?");
    let expected = if ma < mb { "A" } else { "B" };
    let out = a.join("cmp");
    let stdout = ok(coop()
        .arg("analyze")
        .arg("--compare")
        .arg(a.join("run"))
        .arg(b.join("run"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    assert!(
        stdout.contains(&format!("{expected} is better")),
        "{stdout}"
    );
    let c = json(&out.join("compare.json"));
    assert_eq!(c["better"], expected);
    assert_eq!(c["agents"].as_array().unwrap().len(), 5);
    let m = c["mean_tracking_error_rms_tail"].as_array().unwrap();
    assert!((m[0].as_f64().unwrap() - ma).abs() < 1e-9);
    assert!((m[1].as_f64().unwrap() - mb).abs() < 1e-9);
    // One panel per agent.
    assert_eq!(png_size(&out.join("compare_tracking.png")), figure_size(5));

    // Against a short run of agent 2 alone: A's other followers are named, not dropped
    // in silence, and so are B's missing ones and the two horizons.
    let lone = tmp("lone_b");
    write_steps_only(&lone, 2, &[]);
    let out = a.join("cmp_lone");
    let stdout = ok(coop()
        .arg("analyze")
        .arg("--compare")
        .arg(a.join("run"))
        .arg(&lone)
        .arg("--out")
        .arg(&out)
        .arg("--no-plots")
        .output()
        .unwrap());
    for line in [
        "ONLY IN A: follower(s) [1, 3, 4, 5] (not compared)",
        "B is MISSING follower(s) [1, 3, 4, 5]",
        "NOTE: the horizons differ, A 4 s and B ",
    ] {
        assert!(stdout.contains(line), "{line}:\n{stdout}");
    }
    let c = json(&out.join("compare.json"));
    assert_eq!(c["only_in"], serde_json::json!([[1, 3, 4, 5], []]));
    assert_eq!(c["agents"].as_array().unwrap().len(), 1);

    // Against the same run cut short (a killed process's file): its tail is wherever the
    // file stops, so no verdict, though its figures are lower.
    let cut = tmp("cut_b");
    std::fs::create_dir_all(&cut).unwrap();
    let full = std::fs::read(a.join("run/sim.mcap")).unwrap();
    std::fs::write(cut.join("sim.mcap"), &full[..full.len() / 2]).unwrap();
    let out = a.join("cmp_cut");
    let stdout = ok(coop()
        .arg("analyze")
        .arg("--compare")
        .arg(a.join("run"))
        .arg(&cut)
        .arg("--out")
        .arg(&out)
        .arg("--no-plots")
        .output()
        .unwrap());
    assert!(stdout.contains("B not complete"), "{stdout}");
    let c = json(&out.join("compare.json"));
    assert_eq!(c["better"], "incomplete");
    assert_eq!(c["complete"], serde_json::json!([true, false]));
}

#[test]
fn bad_inputs_fail_with_exit_2_and_say_why() {
    let dir = tmp("bad");
    for (args, what) in [
        (
            vec![dir.join("nothing-here").display().to_string()],
            "no such file",
        ),
        (vec![dir.display().to_string()], "no .mcap file"),
        (
            vec![dir.display().to_string(), "--window".into(), "3:1".into()],
            "START < END",
        ),
        (
            vec![
                dir.display().to_string(),
                "--tail-fraction".into(),
                "NaN".into(),
            ],
            "--tail-fraction",
        ),
    ] {
        let out = coop().arg("analyze").args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(what), "{args:?}: {err}");
    }
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    let out = coop().arg("analyze").arg(&junk).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("junk.mcap") && err.contains("not an MCAP"),
        "{err}"
    );
}

// --- A synthetic two-process run with known network figures ------------------------

const BASE_NS: u64 = 1_700_000_000_000_000_000;
const DT_NS: u64 = 1_000_000;
const LATENCY_NS: u64 = 2_000_000;
const AGE_NS: i64 = 2_500_000;
/// Steps recorded by agent 1 (t = 0 .. 9 ms).
const STEPS: u64 = 10;
/// Leader sample never received by agent 1.
const LOST_SEQ: u64 = 3;
/// Leader sample received but dropped by netem.
const NETEM_SEQ: u64 = 5;

fn meta(s: &Scenario, role: ProcessRole, node: u32) -> RecorderMeta {
    RecorderMeta {
        role,
        node: Some(node),
        scenario_name: s.spec.name.clone(),
        scenario_toml: s.text.clone(),
        command_line: vec!["test".into()],
        clock: Clock::Wall,
        extra: Default::default(),
    }
}

fn sample(node: u32, k: u64, q: [f64; 2]) -> Sample {
    let mut s = Sample::zeros(node, 2, 3);
    s.seq = k;
    s.t = k as f64 * 1e-3;
    s.stamp_ns = (BASE_NS + k * DT_NS) as i64;
    s.x[0][..2].copy_from_slice(&q);
    s
}

/// Leader at q = (k, 0) * 1e-3, agent 1 at q = (k * 1e-3 + 0.5, -1): tracking (0.5, -1).
fn leader_q(k: u64) -> [f64; 2] {
    [k as f64 * 1e-3, 0.0]
}
fn agent_q(k: u64) -> [f64; 2] {
    [k as f64 * 1e-3 + 0.5, -1.0]
}

fn write_two_process_run(dir: &Path) {
    let s = Scenario::load(&ch5(), &["time.duration_s=0.01".into()]).unwrap();
    let topic = |n: u32| format!("coop/{}/{n}/state", s.spec.name);
    let leader = Recorder::create(
        dir.join("leader-0.mcap"),
        meta(&s, ProcessRole::Leader, 0),
        RecorderConfig::simulator(),
    )
    .unwrap();
    let h = leader.handle();
    for k in 0..=STEPS {
        let x = sample(0, k, leader_q(k));
        let ns = x.stamp_ns as u64;
        h.message(
            Direction::Tx,
            topic(0),
            MessageSchema::NODE_STATE,
            ns,
            ns,
            NodeState::from_sample(&x).encode(),
        );
    }
    leader.close().unwrap();

    let agent = Recorder::create(
        dir.join("agent-1.mcap"),
        meta(&s, ProcessRole::Agent, 1),
        RecorderConfig::simulator(),
    )
    .unwrap();
    let (h, sink) = (agent.handle(), agent.step_sink());
    for k in 0..=STEPS {
        let own = sample(1, k, agent_q(k));
        let ns = own.stamp_ns as u64;
        h.message(
            Direction::Tx,
            topic(1),
            MessageSchema::NODE_STATE,
            ns,
            ns,
            NodeState::from_sample(&own).encode(),
        );
        let x = sample(0, k, leader_q(k));
        if k != LOST_SEQ {
            let sent = x.stamp_ns as u64;
            h.message(
                Direction::Rx,
                topic(0),
                MessageSchema::NODE_STATE,
                sent + LATENCY_NS,
                sent,
                NodeState::from_sample(&x).encode(),
            );
            let delivered = k != NETEM_SEQ;
            let report = RxReport {
                node: 1,
                source: 0,
                seq: k,
                fate: if delivered {
                    Fate::Delivered
                } else {
                    Fate::DroppedNetem
                },
                netem_delay_ns: 0,
                age_used_ns: if delivered { AGE_NS } else { -1 },
                payload_size: 100,
            };
            h.rx_event(sent + LATENCY_NS, &report, String::new());
        } else {
            // What arrives in its place is refused on arrival (numbered beyond the agent's
            // clock, say): the agent records the payload as received on its `refused`
            // channel and a dropped_invalid event at the same instant. It is not a
            // reception: LOST_SEQ stays lost.
            let at = x.stamp_ns as u64 + LATENCY_NS;
            let why = "ahead_of_clock: seq 3 beyond 2";
            let bytes = NodeState::from_sample(&x).encode();
            let report = RxReport {
                node: 1,
                source: 0,
                seq: 0,
                fate: Fate::DroppedInvalid,
                netem_delay_ns: 0,
                age_used_ns: -1,
                payload_size: 100,
            };
            let refused = RefusedPayload::of((1, 0), &topic(0), why.into(), &bytes, None);
            h.refused(at, &report, refused);
        }
        if k < STEPS {
            let mut tel = StepTelemetry::new(1, 2, 4);
            tel.t = k as f64 * 1e-3;
            tel.u[..2].copy_from_slice(&[3.0, 4.0]);
            tel.e[..2].copy_from_slice(&[0.3, 0.4]);
            sink.push(BASE_NS + k * DT_NS, &tel);
        }
    }
    let h0 = HistogramSummary {
        count: STEPS,
        min_ns: 1_000,
        p50_ns: 10_000,
        p90_ns: 20_000,
        p99_ns: 50_000,
        max_ns: 80_000,
        mean_ns: 12_000.0,
    };
    let mut stats = LoopStats {
        version: RECORD_VERSION,
        node: 1,
        t: 0.01,
        is_final: true,
        ticks: STEPS,
        overruns: 1,
        skipped_ticks: 0,
        rx_delivered: STEPS - 1,
        rx_dropped_netem: 1,
        rx_dropped_invalid: 0,
        rx_dropped_stale: 0,
        lateness_ns: h0,
        compute_ns: h0,
        neighbour_age_ns: h0,
        steal_ns: 30_000_000,
        steal_max_per_s_ns: 20_000_000,
        allocations: 2,
        ..LoopStats::default()
    };
    // The gap the agent's transport counted for LOST_SEQ, on the edge from the leader.
    stats.set_edges([EdgeRxStats {
        source: 0,
        missed: 1,
        ..EdgeRxStats::default()
    }]);
    agent.handle().loop_stats(BASE_NS + STEPS * DT_NS, &stats);
    agent.close().unwrap();
}

/// An agent file with control steps only (`e = (0.3, 0.4)`, no tracking of their own, no
/// samples) for node `node` of ch5 over 10 ms with `overrides`, at `dir/agent-<node>.mcap`.
fn write_steps_only(dir: &Path, node: u32, overrides: &[&str]) {
    write_steps_of_run(dir, node, overrides, None);
}

/// [`write_steps_only`], recording `run_id` as a launch does.
fn write_steps_of_run(dir: &Path, node: u32, overrides: &[&str], run_id: Option<&str>) {
    std::fs::create_dir_all(dir).unwrap();
    let sets: Vec<String> = ["time.duration_s=0.01"]
        .iter()
        .chain(overrides)
        .map(|o| o.to_string())
        .collect();
    let s = Scenario::load(&ch5(), &sets).unwrap();
    let mut meta = meta(&s, ProcessRole::Agent, node);
    if let Some(id) = run_id {
        meta.extra.insert("run_id".into(), id.into());
    }
    let agent = Recorder::create(
        dir.join(format!("agent-{node}.mcap")),
        meta,
        RecorderConfig::simulator(),
    )
    .unwrap();
    let sink = agent.step_sink();
    for k in 0..STEPS {
        let mut tel = StepTelemetry::new(node, 2, 4);
        tel.t = k as f64 * 1e-3;
        tel.e[..2].copy_from_slice(&[0.3, 0.4]);
        sink.push(BASE_NS + k * DT_NS, &tel);
    }
    agent.close().unwrap();
}

/// Files of different runs are refused (exit 2), naming the file and why: a field the
/// overrides set differently, another recorded run id, or a simulator's recording (a
/// whole run) beside another.
#[test]
fn files_of_different_runs_are_refused() {
    let dir = tmp("mixed");
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    write_two_process_run(&run);
    let other = dir.join("other");
    write_steps_only(&other, 2, &["controller.ip_filter=false"]);
    ok(coop()
        .arg("sim")
        .arg(ch5())
        .args(["--set", "time.duration_s=0.01", "--record"])
        .arg(dir.join("sim"))
        .output()
        .unwrap());
    let sim = dir.join("sim").join("sim.mcap");
    // Two launches of the same scenario: the same spec, another run id.
    write_steps_of_run(&dir.join("run-a"), 2, &[], Some("a-1"));
    write_steps_of_run(&dir.join("run-b"), 3, &[], Some("b-1"));
    for (inputs, what) in [
        (
            vec![run.clone(), other.clone()],
            "scenario field controller.ip_filter is false here and true in",
        ),
        (
            vec![sim.clone(), run.join("agent-1.mcap")],
            "simulator's recording",
        ),
        (
            vec![dir.join("run-a"), dir.join("run-b")],
            "recorded by run b-1, ",
        ),
    ] {
        let out = coop().arg("analyze").args(&inputs).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{inputs:?}: {err}");
        assert!(
            err.contains(what) && err.contains("analyse one run at a time"),
            "{inputs:?}: {err}"
        );
    }
    // Each alone is fine; the same overrides in another order are the same scenario.
    ok(coop()
        .arg("analyze")
        .arg(&sim)
        .arg("--no-plots")
        .output()
        .unwrap());
    let same = dir.join("same");
    write_steps_only(&same, 2, &["seed=3", "controller.ip_filter=false"]);
    write_steps_only(
        &same.join("b"),
        3,
        &["controller.ip_filter=false", "seed=3"],
    );
    ok(coop()
        .arg("analyze")
        .arg(&same)
        .arg(same.join("b"))
        .arg("--no-plots")
        .output()
        .unwrap());
}

#[test]
fn a_two_process_run_gives_edge_and_process_figures() {
    let dir = tmp("wall");
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    write_two_process_run(&run);
    let out = dir.join("out");
    let stdout = ok(coop()
        .arg("analyze")
        .arg(&run)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    let got = json(&out.join("summary.json"));
    assert_eq!(got["complete"], true, "{stdout}");
    assert_eq!(got["files"].as_array().unwrap().len(), 2);
    // Only agent 1 of ch5's five has a file: the others are named as missing.
    assert_eq!(
        got["missing_nodes"],
        serde_json::json!([2, 3, 4, 5]),
        "{stdout}"
    );
    assert!(
        stdout.contains("MISSING: follower(s) [2, 3, 4, 5]"),
        "{stdout}"
    );
    // Tracking from the two files' samples joined on t: |(0.5, -1)| everywhere.
    let a = &got["agents"][0];
    assert_eq!(a["node"], 1);
    let tr = (0.25f64 + 1.0).sqrt();
    assert!(
        (a["tracking_error_rms_tail"].as_f64().unwrap() - tr).abs() < 1e-12,
        "{a}"
    );
    assert!((a["sync_error_max_tail"].as_f64().unwrap() - 0.5).abs() < 1e-12);
    assert!((a["u_max"].as_f64().unwrap() - 5.0).abs() < 1e-12);
    assert_eq!(got["tracking_gaps"][0]["from_control_step"], 0);
    // Edge 0 -> 1: 11 sent, 10 received (and one refused on arrival), 1 lost, 2 ms
    // latency, one netem drop.
    let edges = got["edges"].as_array().unwrap();
    assert_eq!(edges.len(), 1, "{edges:?}");
    let e = &edges[0];
    assert_eq!((e["from"].as_u64(), e["to"].as_u64()), (Some(0), Some(1)));
    assert_eq!(e["sent"], STEPS + 1);
    assert_eq!(e["received"], STEPS);
    assert_eq!((&e["lost"], &e["missed"]), (&1.into(), &1.into()));
    assert_eq!(e["latency"]["p50_ms"], 2.0);
    assert_eq!(e["latency"]["max_ms"], 2.0);
    assert_eq!(e["fates"]["delivered"], STEPS - 1);
    assert_eq!(e["fates"]["dropped_netem"], 1);
    assert_eq!(e["fates"]["dropped_invalid"], 1);
    assert_eq!(e["age_used"]["p99_ms"], 2.5);
    assert_eq!(e["age_used"]["count"], STEPS - 1);
    let p = &got["processes"][0];
    assert_eq!(p["node"], 1);
    assert_eq!(p["is_final"], true);
    assert_eq!(p["overruns"], 1);
    assert_eq!(
        (p["steal_ms"].as_f64(), p["steal_max_per_s_ms"].as_f64()),
        (Some(30.0), Some(20.0))
    );
    assert_eq!(p["compute"]["p99_ms"], 0.05);
    assert_eq!(p["allocations"], 2);
    assert!(
        stdout.contains("WARNING: node 1's loop thread allocated 2 times"),
        "{stdout}"
    );
    assert!(stdout.contains("0->1"), "{stdout}");
    assert_eq!(png_size(&out.join("network.png")), figure_size(2));

    // The sender's file cut (here only its summary and footer: every message is there):
    // what it sent after the cut is unknown, so no sent or lost; the receptions stand.
    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    std::fs::copy(run.join("agent-1.mcap"), cut.join("agent-1.mcap")).unwrap();
    let leader = std::fs::read(run.join("leader-0.mcap")).unwrap();
    std::fs::write(cut.join("leader-0.mcap"), &leader[..leader.len() - 200]).unwrap();
    let cut_out = dir.join("cut-out");
    ok(coop()
        .arg("analyze")
        .arg(&cut)
        .args(["--no-plots", "--out"])
        .arg(&cut_out)
        .output()
        .unwrap());
    let c = &json(&cut_out.join("summary.json"))["edges"][0];
    assert!(c["sent"].is_null() && c["lost"].is_null(), "{c}");
    assert_eq!(c["received"], STEPS);

    // A file named twice (the directory, and the file in it) is read once.
    let twice = dir.join("twice");
    ok(coop()
        .arg("analyze")
        .arg(&run)
        .arg(run.join("agent-1.mcap"))
        .arg("--out")
        .arg(&twice)
        .output()
        .unwrap());
    let again = json(&twice.join("summary.json"));
    assert_eq!(again["files"].as_array().unwrap().len(), 2);
    assert_eq!(again["edges"], got["edges"]);
    assert_eq!(again["effort"], got["effort"]);
    assert_eq!(
        (&a["tail_steps"], &a["tail_tracked_steps"]),
        (&2.into(), &2.into())
    );

    // An unpinned agent's file alone (node 2: its steps carry no tracking of their own,
    // and it hears no leader): no tail step is tracked. The tracking figures are not
    // measured (`-`, not a perfect 0); the sync figures are over the tail steps as for
    // node 1.
    let lone = dir.join("lone");
    write_steps_only(&lone, 2, &[]);
    let alone = dir.join("alone");
    let stdout = ok(coop()
        .arg("analyze")
        .arg(&lone)
        .arg("--out")
        .arg(&alone)
        .output()
        .unwrap());
    let b = &json(&alone.join("summary.json"))["agents"][0];
    assert_eq!(
        (&b["tail_steps"], &b["tail_tracked_steps"]),
        (&2.into(), &0.into())
    );
    assert_eq!(b["sync_error_rms_tail"], a["sync_error_rms_tail"]);
    let row = stdout
        .lines()
        .skip_while(|l| !l.contains("track_rms_tail"))
        .nth(1)
        .unwrap_or_default();
    let cells: Vec<_> = row.split_whitespace().collect();
    assert_eq!(cells[..4], ["2", "-", "-", "0.500000"], "{stdout}");
}

/// A diverged run's recording (control inputs up to 8e307 before the NaN) is analysed and
/// plotted in finite time: an axis over such values had made plotters loop for ever on
/// `control.png` (under `timeout`, so that a regression fails instead of hanging).
#[test]
fn a_diverged_run_is_analysed_and_plotted() {
    let dir = tmp("diverged");
    let rec = dir.join("rec");
    let sim = coop()
        .arg("sim")
        .arg(scenario("consensus_integrators.toml"))
        .args([
            "--set",
            "controller.gains=[101.0]",
            "--set",
            "time.duration_s=60",
        ])
        .arg("--record")
        .arg(&rec)
        .arg("--summary-json")
        .arg(dir.join("summary.json"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&sim.stderr);
    assert!(
        !sim.status.success() && stderr.contains("diverged"),
        "{stderr}"
    );
    // No summary of a run that did not finish (it was an empty file).
    assert!(!dir.join("summary.json").exists());
    let plots = dir.join("out");
    ok(std::process::Command::new("timeout")
        .arg("120")
        .arg(env!("CARGO_BIN_EXE_coop"))
        .arg("analyze")
        .arg(&rec)
        .arg("--out")
        .arg(&plots)
        .output()
        .unwrap());
    assert!(plots.join("control.png").exists());
}

/// Nothing lost silently: a file whose real-time recorder dropped records (its 2-slot
/// queue flooded with 20 000 steps at once) is analysed, and its line in the files table
/// says how many records the file lost.
#[test]
fn a_file_that_lost_records_says_how_many() {
    let dir = tmp("lossy");
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let s = Scenario::load(&ch5(), &["time.duration_s=20".into()]).unwrap();
    let config = RecorderConfig {
        queue_capacity: 2,
        ..RecorderConfig::real_time()
    };
    let agent = Recorder::create(
        run.join("agent-2.mcap"),
        meta(&s, ProcessRole::Agent, 2),
        config,
    )
    .unwrap();
    let sink = agent.step_sink();
    for k in 0..20_000u64 {
        let mut tel = StepTelemetry::new(2, 2, 4);
        tel.t = k as f64 * 1e-3;
        sink.push(BASE_NS + k * DT_NS, &tel);
    }
    let lost = sink.dropped();
    assert_eq!(agent.close().unwrap().loop_records_dropped, lost);
    assert!(lost > 0, "the flood must overflow a 2-slot queue");
    let stdout = ok(coop()
        .arg("analyze")
        .arg(&run)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap());
    assert!(
        stdout.contains(&format!("RECORD LOST {lost} record(s)")),
        "{stdout}"
    );
    let summary = json(&dir.join("out").join("summary.json"));
    assert_eq!(summary["files"][0]["records_lost"], lost, "{summary}");
}

/// Issue 9, bad input: a recording cut anywhere, or with bytes flipped all along it, gives
/// either a clear error (exit 2, the file named) or a partial result that says the file is
/// incomplete and why reading stopped, with the horizon it covers; never a panic.
#[test]
fn truncated_and_corrupted_recordings_give_an_error_or_a_partial_result() {
    let dir = tmp("truncated");
    let rec = dir.join("rec");
    ok(coop()
        .args(["sim", scenario("ch5_manipulators.toml").to_str().unwrap()])
        .args([
            "--set",
            "time.duration_s=2",
            "--record",
            rec.to_str().unwrap(),
        ])
        .output()
        .unwrap());
    let whole = std::fs::read(rec.join("sim.mcap")).unwrap();
    let mut flipped = whole.clone();
    for i in (1000..flipped.len()).step_by(997) {
        flipped[i] ^= 0x55;
    }
    let cuts = [0, 3, 5, 30, 60, 95, 99];
    let variants = cuts
        .iter()
        .map(|pc| {
            (
                format!("cut at {pc} %"),
                whole[..whole.len() * pc / 100].to_vec(),
            )
        })
        .chain([("bits flipped".to_string(), flipped)]);
    // `coop analyze` of `bytes` as the `sim.mcap` of a run directory `name`.
    let analyze = |name: &str, bytes: Vec<u8>| {
        let case = dir.join(name);
        std::fs::create_dir_all(&case).unwrap();
        std::fs::write(case.join("sim.mcap"), bytes).unwrap();
        coop()
            .arg("analyze")
            .arg(&case)
            .args(["--no-plots", "--out"])
            .arg(case.join("analysis"))
            .output()
            .unwrap()
    };
    for (k, (what, bytes)) in variants.enumerate() {
        let out = analyze(&format!("case{k}"), bytes);
        let (stdout, stderr) = (
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr),
        );
        eprintln!("{what}: exit {:?}: {}", out.status.code(), stderr.trim());
        assert!(!stderr.contains("panicked"), "{what}: {stderr}");
        match out.status.code() {
            Some(0) => {
                assert!(
                    stdout.contains("INCOMPLETE (")
                        && stdout.contains("INCOMPLETE RUN: analysed horizon"),
                    "{what}: a partial result says so:\n{stdout}"
                );
                assert!(!stdout.contains("horizon inf"), "{what}:\n{stdout}");
            }
            Some(2) => assert!(
                stderr.contains("sim.mcap"),
                "{what}: names the file: {stderr}"
            ),
            other => panic!("{what}: exit {other:?}\n{stdout}\n{stderr}"),
        }
    }
    // The writer's metadata damaged (one flipped byte in its name): refused, naming the
    // file, rather than analysed with a blank role and every edge lost.
    let name = b"coop.process";
    let at = whole
        .windows(name.len())
        .position(|w| w == name)
        .expect("the metadata");
    let mut damaged = whole.clone();
    damaged[at + name.len() - 1] ^= 0x01;
    let out = analyze("metadata", damaged);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("sim.mcap") && stderr.contains("no coop.process metadata"),
        "{stderr}"
    );
}
