//! `coop sweep --runtime` (cli/SWEEP.md): every point of the grid is a real `coop launch`
//! (a leader and five agent processes on loopback Zenoh), and an agent that diverges makes
//! its run "diverged", with the node and the time its report gives, as the simulator's
//! non-finite stop does in an in-process sweep.

use coop_tests::{bin, read_json, read_report, repo_root, scenario_path, serial, spawn, RunDir};
use runtime::process::Ended;
use runtime::record::ProcessRole;
use std::process::Command;
use std::time::Duration;

/// The main job for 2 s at a 1 ms period (the arms track: tail RMS about 0.16 rad, as in
/// the in-process sweep's test) and at 50 ms, a step too coarse for the arms, so that their
/// states leave the finite numbers within the run.
#[test]
fn a_runtime_sweep_launches_every_point_and_reads_an_agents_divergence() {
    let _serial = serial();
    let dir = RunDir::new("sweep-runtime");
    let out_dir = dir.join("sweep");
    let mut cmd = Command::new(bin("coop"));
    cmd.current_dir(repo_root())
        .arg("sweep")
        .arg(scenario_path("ch5_manipulators.toml"))
        .arg("--runtime")
        .args(["--set", "time.duration_s=2"])
        .args(["--grid", "time.control_dt_s=0.001,0.05"])
        .args(["--converged-below", "0.3", "--diverged-above", "5"])
        .arg("--out")
        .arg(&out_dir);
    let out = spawn(cmd, Some(&dir)).wait(Duration::from_secs(180));
    assert!(out.status.success(), "coop sweep failed:\n{}", out.text());

    let v = read_json(&out_dir.join("sweep.json"));
    assert_eq!(v["mode"], "runtime", "{v}");
    let points = v["points"].as_array().expect("points");
    assert_eq!(points.len(), 2, "{v}");

    let tracked = &points[0];
    assert_eq!(tracked["verdict"], "converged", "{}", out.text());
    assert_eq!(tracked["reps_stopped"], 0);
    assert!(tracked["reps"][0]["stopped"].is_null());
    let rms = tracked["metrics"]["tracking_rms_tail"]["mean"]
        .as_f64()
        .expect("the tracked point has its tail RMS");
    assert!(rms > 0.0 && rms < 0.3, "tail RMS {rms}");

    let lost = &points[1];
    assert_eq!(lost["verdict"], "diverged", "{}", out.text());
    assert_eq!(lost["reps_stopped"], 1);
    assert!(lost["reps"][0]["metrics"].is_null());
    let stopped = &lost["reps"][0]["stopped"];
    let node = stopped["node"].as_u64().expect("the diverged node") as u32;
    let t_s = stopped["t_s"].as_f64().expect("when it diverged");
    assert!((1..=5).contains(&node), "{stopped}");
    assert!(t_s > 0.0 && t_s < 2.0, "{stopped}");
    // What the sweep read is what that agent's report says.
    let report = read_report(&out_dir.join("runs/p001-r0"), ProcessRole::Agent, node);
    assert_eq!(report.ended, Ended::Diverged);
    assert_eq!(report.t_end_s, t_s);
    let calm = read_report(&out_dir.join("runs/p000-r0"), ProcessRole::Agent, node);
    assert_eq!(calm.ended, Ended::Completed, "{calm:?}");
    // The launch itself said so and failed (it had printed its table and exited 0), and
    // the diverged agent exited with its own status, neither restarted nor a crash.
    let log = std::fs::read_to_string(out_dir.join("runs/p001-r0/launch.log")).unwrap();
    assert!(
        log.contains(&format!(
            "coop launch: agent {node} DIVERGED at t = {t_s:.4} s"
        )),
        "{log}"
    );
    assert!(!log.contains("died with"), "{log}");
}
