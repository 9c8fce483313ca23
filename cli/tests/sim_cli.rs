//! `coop sim` as a user runs it: exit codes, error messages, the JSON contract.

use crate::support::{coop, scenario, tmp_file};
use std::path::PathBuf;

fn scenarios() -> PathBuf {
    scenario("")
}

fn tmp(name: &str) -> PathBuf {
    tmp_file("sim-cli", name)
}

/// Runs `coop sim` on ch5 with one override and returns (exit code, stderr).
fn sim_with(set: &str) -> (i32, String) {
    let out = coop()
        .args(["sim"])
        .arg(scenarios().join("ch5_manipulators.toml"))
        .args(["--set", set, "--set", "time.duration_s=0.1"])
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `coop sim` of ch5 with override `set` exits with code 2, naming the file, `field` and
/// `what` is wrong, without a panic.
fn assert_refused(set: &str, field: &str, what: &str) {
    let (code, err) = sim_with(set);
    assert_eq!(code, 2, "{set}: {err}");
    assert!(
        err.contains("ch5_manipulators.toml"),
        "{set}: names the file: {err}"
    );
    assert!(err.contains(field), "{set}: names {field}: {err}");
    assert!(err.contains(what), "{set}: says {what}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_fields_fail_with_exit_2_and_name_the_field() {
    for (set, field, what) in [
        ("model.kind=rocket", "model", "rocket"),
        ("time.control_dt_s=-0.001", "time.control_dt_s", "-0.001"),
        ("controller.kp=[nan]", "controller.kp", "NaN"),
        ("controller.nn.neurons=0", "controller.nn.neurons", "0"),
        ("graph.pins=[]", "graph", "spanning tree"),
        // Input weights whose range overflowed the sampler (a panic before).
        ("controller.nn.v_scale=1e308", "controller.nn.v_scale", "1e308"),
        // A phase with a spanning tree whose L+B is singular in floating point, and one
        // whose weights into a node overflow (before, both ran and diverged at the switch).
        (
            "graph.schedule=[{at_s=0.05,edges=[{from=3,to=1},{from=1,to=2},{from=2,to=3},{from=2,to=4},{from=3,to=5},{from=4,to=5}],pins=[{node=1,gain=1e-300},{node=4,gain=1e-300}]}]",
            "graph.schedule[0]",
            "numerically singular",
        ),
        (
            "graph.schedule=[{at_s=0.05,edges=[{from=3,to=5,weight=1e308},{from=4,to=5,weight=1e308}]}]",
            "graph.schedule[0]",
            "sum beyond what a f64 holds",
        ),
    ] {
        assert_refused(set, field, what);
    }
}

/// What the simulator itself refuses is bad input too (exit 2, as the loader's refusals),
/// not a failed run (exit 1): the simultaneous NLSR of a law without the loop or over
/// impaired links; and nonsense gains are refused at loading.
#[test]
fn refusals_of_the_simulator_and_nonsense_gains_are_exit_2() {
    let run = |file: &str, args: &[&str]| {
        sim_in(file, &[args, &["--set", "time.duration_s=0.1"]].concat())
    };
    let (code, err) = run("consensus_integrators.toml", &["--nlsr", "simultaneous"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("does not read its neighbours' accelerations"),
        "{err}"
    );
    let delayed = [
        "--nlsr",
        "simultaneous",
        "--set",
        "netem.default.delay_ms=1",
    ];
    let (code, err) = run("ch5_manipulators.toml", &delayed);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("[netem]"), "{err}");
    for gains in ["controller.gains=[-1.0]", "controller.gains=[0.0]"] {
        let (code, err) = run("consensus_integrators.toml", &["--set", gains]);
        assert_eq!(code, Some(2), "{gains}: {err}");
        assert!(err.contains("controller.gains"), "{gains}: {err}");
    }
    let pitch = "leader.components.4.offset=1.5707963267948966";
    let (code, err) = run("ch4_auv.toml", &["--set", pitch]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("leader.components.4") && err.contains("pitch"),
        "{err}"
    );
}

/// A bad `[netem]` section is refused before the run, naming the file, the field and the
/// value: an edge the graph lacks, a probability outside [0, 1], a negative delay, a
/// switch after the horizon.
#[test]
fn a_bad_netem_section_fails_with_exit_2_and_names_field_and_value() {
    for (set, field, what) in [
        (
            "netem.edges=[{from=5,to=1,delay_ms=5.0}]",
            "netem.edges[0]",
            "5->1",
        ),
        (
            "netem.default.loss={model=\"bernoulli\",p=1.5}",
            "netem.default.loss.p",
            "1.5",
        ),
        (
            "netem.default.delay_ms=-20",
            "netem.default.delay_ms",
            "-20",
        ),
        (
            "netem.switches=[{at_s=0.5,edge={from=2,to=3},up=false}]",
            "netem.switches[0].at_s",
            "0.5",
        ),
    ] {
        assert_refused(set, field, what);
    }
}

#[test]
fn broken_toml_and_missing_file_are_exit_2() {
    let bad = tmp("broken.toml");
    std::fs::write(&bad, "name = \"x\"\n[time\nduration_s = 1\n").unwrap();
    let out = coop().arg("sim").arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("broken.toml:2: (syntax)"), "{err}");
    let out = coop()
        .args(["sim", "/nonexistent/s.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn summary_json_follows_the_contract_and_repeats_bit_for_bit() {
    let run = |name: &str, seed: &str| {
        let json = tmp(name);
        let csv = tmp(&format!("{name}.csv"));
        let out = coop()
            .arg("sim")
            .arg(scenarios().join("ch5_manipulators.toml"))
            .args([
                "--set",
                "time.duration_s=2",
                "--set",
                seed,
                "--summary-json",
            ])
            .arg(&json)
            .arg("--csv")
            .arg(&csv)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let table = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(table.contains("track_rms_tail"), "{table}");
        let lines = std::fs::read_to_string(&csv).unwrap().lines().count();
        assert_eq!(lines, 1 + 5 * 2000, "header + one row per node and step");
        std::fs::read_to_string(json).unwrap()
    };
    let a = run("a.json", "seed=1");
    let b = run("b.json", "seed=1");
    let c = run("c.json", "seed=3");
    assert_eq!(a, b);
    assert_ne!(a, c);
    let v: serde_json::Value = serde_json::from_str(&a).unwrap();
    assert_eq!(v["scenario"], "ch5_manipulators");
    assert_eq!(v["duration_s"], 2.0);
    let agents = v["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 5);
    for (k, a) in agents.iter().enumerate() {
        assert_eq!(a["node"], k as u64 + 1);
        for f in [
            "tracking_error_rms_tail",
            "tracking_error_max_tail",
            "sync_error_rms_tail",
            "u_max",
        ] {
            assert!(a[f].as_f64().is_some_and(f64::is_finite), "{f} in {a}");
        }
    }
}

/// Tail max tracking error of node 1 from `coop sim SCENARIO --set ... --summary-json`.
fn tail_max_error(file: &str, name: &str, sets: &[&str]) -> f64 {
    let json = tmp(name);
    let mut cmd = coop();
    cmd.arg("sim").arg(scenarios().join(file));
    for set in sets {
        cmd.args(["--set", set]);
    }
    let out = cmd.arg("--summary-json").arg(&json).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).expect("summary JSON");
    v["agents"][0]["tracking_error_max_tail"]
        .as_f64()
        .expect("tracking_error_max_tail")
}

/// The README's "Scenarios" row for the pendulum, as a user gets it: `coop sim` with and
/// without `--set controller.ip_filter=false` (the "without IP" variant as the README
/// spells it), read back from `--summary-json`. Thesis-level bounds (IP removes the
/// steady error, no IP keeps it) and regression bounds near the published figures: with
/// IP at most 2x 1.7e-4 rad, and the no-IP / IP ratio at least half the published one.
#[test]
fn the_pendulum_row_of_the_readme_comes_out_of_coop_sim() {
    let figure = "README: ch4_pendulum tail max error 1.7e-4 rad with IP, 1.556 rad without";
    let ip = tail_max_error("ch4_pendulum.toml", "pendulum-ip.json", &[]);
    let no_ip = tail_max_error(
        "ch4_pendulum.toml",
        "pendulum-no-ip.json",
        &["controller.ip_filter=false"],
    );
    assert!(ip < 0.05 && no_ip > 0.3, "{figure}: IP {ip}, no IP {no_ip}");
    assert!(
        ip <= 2.0 * 1.7e-4,
        "{figure}: with IP {ip:.4e} is above the regression bound 3.4e-4 (2x published)"
    );
    let (ratio, floor) = (no_ip / ip, 0.5 * 1.556 / 1.7e-4);
    assert!(
        ratio >= floor,
        "{figure}: no IP / IP = {no_ip:.4} / {ip:.4e} = {ratio:.0}, below the regression \
         bound {floor:.0} (half the published ratio)"
    );
}

/// An impaired run prints the per-edge netem table and adds `network` to the summary
/// JSON, next to the summary fields; an unimpaired one has no `network`.
#[test]
fn an_impaired_run_prints_the_edge_table_and_reports_the_network_in_json() {
    let json = tmp("impaired.json");
    let out = coop()
        .arg("sim")
        .arg(scenarios().join("consensus_integrators.toml"))
        .args([
            "--set",
            "netem.default={delay_ms=20.0,loss={model=\"bernoulli\",p=0.2}}",
            "--set",
            "time.duration_s=2",
            "--summary-json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("offered") && stdout.contains("0->1"),
        "{stdout}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(
        v["agents"].is_array(),
        "summary fields stay at the top: {v}"
    );
    let edge = &v["network"]["edges"][0];
    assert_eq!(
        (edge["from"].as_u64(), edge["to"].as_u64()),
        (Some(0), Some(1))
    );
    assert!(edge["dropped"]["loss"].as_u64().unwrap() > 0, "{edge}");
    assert_eq!(edge["balanced"], true);

    let plain = tmp("plain.json");
    let out = coop()
        .arg("sim")
        .arg(scenarios().join("consensus_integrators.toml"))
        .args(["--set", "time.duration_s=2", "--summary-json"])
        .arg(&plain)
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plain).unwrap()).unwrap();
    assert!(v.get("network").is_none(), "{v}");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("at_end"));
}

/// An output path that cannot be written fails before the run, not after it.
#[test]
fn an_unwritable_output_fails_before_the_run() {
    let out = coop()
        .arg("sim")
        .arg(scenarios().join("ch5_manipulators.toml"))
        .args(["--summary-json", "/nonexistent/dir/summary.json"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("cannot create /nonexistent/dir/summary.json"),
        "{err}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        !stdout.contains("simulated"),
        "the run did not start: {stdout}"
    );
}

/// A run whose states grow past 1e150 while still finite (a disturbance of 1e308) is a
/// divergence (exit 1, naming the node and time), not a finished run whose every figure
/// is infinite (the norms square the states), as before.
#[test]
fn a_run_whose_figures_would_overflow_is_diverged() {
    let disturbance = "disturbance={kind=\"uniform\",amplitude=1e308}";
    let args = ["--set", disturbance, "--set", "time.duration_s=1"];
    let (code, err) = sim_in("consensus_integrators.toml", &args);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("diverged at t =") && err.contains("beyond 1e150"),
        "{err}"
    );
}

/// `coop sim` of scenario `file` with `args`: its exit code and stderr, never a panic.
fn sim_in(file: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = coop()
        .arg("sim")
        .arg(scenarios().join(file))
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    (out.status.code(), err)
}
