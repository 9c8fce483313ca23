//! Issue 3 acceptance: `coop launch` with real processes reproduces `coop sim`.
//!
//! One 4 s run of the main job (thesis 5.6, five arms) with a leader and five agent
//! processes on loopback Zenoh, against the in-process simulator on the same scenario and
//! horizon.

use coop_tests::{control_steps, coop_analyze, coop_launch, coop_sim, read_json, serial, RunDir};
use runtime::record::ProcessRole;
use std::collections::HashMap;
use std::time::Duration;

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";
const DURATION_S: f64 = 4.0;
const DT_S: f64 = 0.001;

/// Per-agent `tracking_error_rms_tail` of a summary JSON, by node.
fn tail_rms(summary: &serde_json::Value) -> HashMap<u64, f64> {
    summary["agents"]
        .as_array()
        .expect("agents[] in the summary")
        .iter()
        .map(|a| {
            (
                a["node"].as_u64().expect("node"),
                a["tracking_error_rms_tail"]
                    .as_f64()
                    .expect("tracking_error_rms_tail"),
            )
        })
        .collect()
}

/// `coop sim --csv` positions by (node, step index): columns `x0`, `x1` of each row.
fn sim_positions(csv: &str) -> HashMap<(u32, u64), [f64; 2]> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("CSV header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };
    let (ct, cn, cx0, cx1) = (col("t"), col("node"), col("x0"), col("x1"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |c: usize| {
                f[c].parse::<f64>()
                    .unwrap_or_else(|e| panic!("bad cell {c} in {l:?}: {e}"))
            };
            let k = (num(ct) / DT_S).round() as u64;
            ((f[cn].parse().expect("node"), k), [num(cx0), num(cx1)])
        })
        .collect()
}

#[test]
fn launch_tracks_like_the_simulator() {
    let _serial = serial();
    let sim_dir = RunDir::new("launch-sim");
    let sim_json = sim_dir.join("sim.json");
    let sim_csv = sim_dir.join("sim.csv");
    coop_sim(
        SCENARIO,
        DURATION_S,
        &[
            "--summary-json".as_ref(),
            sim_json.as_os_str(),
            "--csv".as_ref(),
            sim_csv.as_os_str(),
        ],
    );

    let dir = RunDir::new("launch");
    let json = dir.join("launch.json");
    let out = coop_launch(
        SCENARIO,
        DURATION_S,
        &dir,
        &[
            "--summary-json",
            json.to_str().expect("utf-8 path"),
            "--status-interval",
            "1",
        ],
    )
    .wait(Duration::from_secs(90));
    assert!(out.status.success(), "coop launch failed:\n{}", out.text());
    // Issue 11: a console people can read. Not a terminal here, so no colour codes; the
    // processes' dependencies (Zenoh) log at warn only, and the lines before the summary
    // table (the launcher's and the processes', `[label]`-prefixed) stay few.
    assert!(
        !out.text().contains('\x1b'),
        "escape codes:\n{}",
        out.text()
    );
    let text = out.text();
    let status: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("coop launch: t = "))
        .collect();
    let chatter = text
        .lines()
        .filter(|l| l.starts_with('[') || l.starts_with("coop launch"))
        .count()
        - status.len();
    assert!(chatter <= 20, "{chatter} lines of chatter:\n{text}");
    // The status line, once a second here: every process reporting, a tracking error.
    assert!(
        status.len() >= 2
            && status.iter().any(|l| {
                l.contains("6 of 6 processes reporting") && l.contains("worst tracking error ")
            }),
        "status lines:\n{}",
        status.join("\n")
    );

    // The launcher's JSON and <out>/summary.json are the same document.
    let launched = read_json(&json);
    assert_eq!(launched, read_json(&dir.join("summary.json")));
    assert_eq!(launched["scenario"], NAME);
    assert_eq!(launched["duration_s"], DURATION_S);
    let (rt, reference) = (tail_rms(&launched), tail_rms(&read_json(&sim_json)));
    assert_eq!(rt.len(), 5, "five agents in {launched}");

    // Every arm synchronises with the leader: tail RMS tracking error within 2x of the
    // simulator's. And the figures agree closely: the network delays a neighbour's state
    // by about one period (1 ms) against the simulator's exactly one step, which over a
    // 4 s run moves the tail RMS by 2e-5 to 1.5e-3 relative (measured on a quiet and on a
    // loaded machine); the 2 % bound is >10x the worst of those.
    for (node, &sim_rms) in &reference {
        let real = rt[node];
        eprintln!(
            "agent {node}: tail RMS real time {real:.6}, sim {sim_rms:.6}, rel diff {:.2e}",
            (real - sim_rms).abs() / sim_rms
        );
        assert!(
            real.is_finite() && real <= 2.0 * sim_rms,
            "agent {node}: tail RMS {real} > 2 x sim {sim_rms}"
        );
        assert!(
            (real - sim_rms).abs() <= 0.02 * sim_rms,
            "agent {node}: tail RMS {real} vs sim {sim_rms}"
        );
    }

    // Trajectories: q_i(t) from the agents' ControlStep records against the simulator's
    // CSV at the same step. Measured max |q_rt - q_sim| over the run: 1e-4 to 7e-4 rad on
    // a quiet machine (the ~1 ms network delay against the simulator's exactly one step,
    // integrated through the adaptive loop), up to 7e-3 rad with another six-process run
    // sharing the two cores (samples arrive later and steps use older ones). The bound
    // 0.05 rad is 7x the loaded figure and 5 % of the ~1 rad tracking error scale of the
    // run: a controller, weight or start-time fault moves q by tenths of a radian.
    let sim_q = sim_positions(&std::fs::read_to_string(&sim_csv).expect("read the sim CSV"));
    for node in 1..=5u32 {
        let rec = control_steps(&dir.join(&format!("agent-{node}.mcap")), NAME, node);
        // Every executed step is on the record (the last tick ends the loop without a step);
        // a loaded machine may skip ticks, which is counted, not asserted on.
        let report = coop_tests::read_report(dir.path(), ProcessRole::Agent, node);
        assert_eq!(
            rec.len() as u64 + 1,
            report.loop_stats.ticks_run,
            "agent {node}: one ControlStep per executed tick"
        );
        let mut max_dq = 0.0f64;
        for (_, t, state) in &rec {
            let k = (t / DT_S).round() as u64;
            let q = sim_q
                .get(&(node, k))
                .unwrap_or_else(|| panic!("sim has no row for node {node} at t = {t}"));
            for c in 0..2 {
                max_dq = max_dq.max((state[c] - q[c]).abs());
            }
        }
        eprintln!(
            "agent {node}: max |q_rt - q_sim| = {max_dq:.3e} rad over {} steps",
            rec.len()
        );
        assert!(
            max_dq < 0.05,
            "agent {node}: max |q_rt - q_sim| = {max_dq} rad"
        );
    }

    // `coop analyze`, from the MCAP files alone, finds the launcher's figures: equal to
    // 1e-6 relative when no loop skipped a tick; with skipped ticks (a loaded machine,
    // 30-44 skipped per agent) they differed by 2.5e-5 relative, so the bound is 1e-3.
    let (_, analysis) = coop_analyze(&dir);
    let analysed = tail_rms(&read_json(&analysis.join("summary.json")));
    for (node, real) in &rt {
        let a = analysed[node];
        assert!(
            (a - real).abs() <= 1e-3 * real.max(1e-9),
            "agent {node}: analyze {a} vs launch {real}"
        );
    }
}
