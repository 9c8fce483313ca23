//! Issue 3 acceptance: `coop launch` with real processes reproduces `coop sim`.
//!
//! One 4 s run of the main job (thesis 5.6, five arms) with a leader and five agent
//! processes on loopback Zenoh, against the in-process simulator on the same scenario and
//! horizon; and (issue 10) formations, which must hold their offsets in real time as
//! they do in the simulator: the five arms and three underwater vehicles for 10 s each.

use coop_tests::{
    bin, control_steps, coop_analyze, coop_launch, coop_sim, read_json, serial, Output, RunDir,
};
use runtime::record::ProcessRole;
use std::collections::HashMap;
use std::time::Duration;

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";
const DURATION_S: f64 = 4.0;
const DT_S: f64 = 0.001;

/// One scenario run both ways: what to run and how.
struct Run<'a> {
    /// File under `scenarios/`.
    scenario: &'a str,
    /// Its `name`.
    name: &'a str,
    /// Horizon, s.
    duration_s: f64,
    /// `--set` overrides for both the simulator and the launch.
    sets: &'a [&'a str],
}

/// `coop sim` of `run` (summary JSON and CSV) and `coop launch` of it with the status line
/// once a second: the launch's console output, its run directory, its summary and the
/// simulator's tail RMS and positions.
struct Ran {
    out: Output,
    dir: RunDir,
    launched: serde_json::Value,
    rt: HashMap<u64, f64>,
    reference: HashMap<u64, f64>,
    sim_q: HashMap<(u32, u64), [f64; 2]>,
    /// Keeps the simulator's files until the end of the test.
    _sim_dir: RunDir,
}

fn launch_and_simulate(run: &Run, label: &str) -> Ran {
    let sets: Vec<&str> = run.sets.iter().flat_map(|s| ["--set", s]).collect();
    let sim_dir = RunDir::new(&format!("{label}-sim"));
    let sim_json = sim_dir.join("sim.json");
    let sim_csv = sim_dir.join("sim.csv");
    let mut sim_args: Vec<&std::ffi::OsStr> = sets.iter().map(|s| s.as_ref()).collect();
    sim_args.extend([
        "--summary-json".as_ref(),
        sim_json.as_os_str(),
        "--csv".as_ref(),
        sim_csv.as_os_str(),
    ]);
    coop_sim(run.scenario, run.duration_s, &sim_args);

    let dir = RunDir::new(label);
    let json = dir.join("launch.json");
    let mut args = sets.clone();
    args.extend([
        "--summary-json",
        json.to_str().expect("utf-8 path"),
        "--status-interval",
        "1",
    ]);
    let out = coop_launch(run.scenario, run.duration_s, &dir, &args)
        .wait(Duration::from_secs(90 + run.duration_s as u64));
    assert!(out.status.success(), "coop launch failed:\n{}", out.text());
    let launched = read_json(&json);
    assert_eq!(launched, read_json(&dir.join("summary.json")));
    assert_eq!(launched["scenario"], run.name);
    assert_eq!(launched["duration_s"], run.duration_s);
    Ran {
        out,
        rt: tail_rms(&launched),
        reference: tail_rms(&read_json(&sim_json)),
        sim_q: sim_positions(&std::fs::read_to_string(&sim_csv).expect("read the sim CSV")),
        launched,
        dir,
        _sim_dir: sim_dir,
    }
}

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
    let ran = launch_and_simulate(
        &Run {
            scenario: SCENARIO,
            name: NAME,
            duration_s: DURATION_S,
            sets: &[],
        },
        "launch",
    );
    // Issue 11: a console people can read. Not a terminal here, so no colour codes; the
    // processes' dependencies (Zenoh) log at warn only, and the lines before the summary
    // table (the launcher's and the processes', `[label]`-prefixed) stay few. What a
    // stalling host adds (overruns, samples a full queue dropped) is throttled rather than
    // bounded in total, since a loaded machine stalls more: at most one overrun warning
    // per process in a run shorter than the 30 s between them, and a gap warning per
    // source only at the 1st, 10th, 100th and 1000th gap.
    let text = ran.out.text();
    assert!(!text.contains('\x1b'), "escape codes:\n{text}");
    let mut status = Vec::new();
    let mut throttled: HashMap<String, usize> = HashMap::new();
    let mut chatter = 0;
    for l in text.lines() {
        let label = l.split(']').next().unwrap_or_default();
        if l.starts_with("coop launch: t = ") {
            status.push(l);
        } else if l.contains("overrun(s) since the last report") {
            *throttled.entry(format!("{label}] overruns")).or_default() += 1;
        } else if l.contains("state samples missing") {
            let source = l.split(" source=").nth(1).unwrap_or_default();
            let source = source.split(' ').next().unwrap_or_default();
            *throttled
                .entry(format!("{label}] gaps from {source}"))
                .or_default() += 1;
        } else if l.starts_with('[') || l.starts_with("coop launch") {
            chatter += 1;
        }
    }
    assert!(chatter <= 20, "{chatter} lines of chatter:\n{text}");
    for (what, n) in &throttled {
        let most = if what.ends_with("overruns") { 1 } else { 4 };
        assert!(*n <= most, "{n} lines of {what} (at most {most}):\n{text}");
    }
    // The status line, once a second here: every process reporting, a tracking error.
    assert!(
        status.len() >= 2
            && status.iter().any(|l| {
                l.contains("6 of 6 processes reporting") && l.contains("worst tracking error ")
            }),
        "status lines:\n{}",
        status.join("\n")
    );
    agrees_with_the_simulator(&ran, NAME);
}

/// Issue 10, formation tracking in real time: the five arms of `ch5_formation.toml` hold
/// their joint-space offsets from the leader as in the simulator. 10 s with the learning
/// rate raised from 10 to 100 (the thesis's 10 needs about 30 s to settle; with 100 the
/// simulator's tail RMS of `q_i - o_i - q_0` is 0.084-0.145 rad at 10 s, against offsets
/// of 0.5 rad), so that the test sees the formation settle without a 40 s run. Each arm
/// must be well inside half the distance to the next place of the pentagon (0.59 rad); a
/// tracking error that ignored the offset would be about 0.5 rad.
#[test]
fn launch_holds_the_formation_like_the_simulator() {
    holds_its_formation(
        &Run {
            scenario: "ch5_formation.toml",
            name: "ch5_formation",
            duration_s: 10.0,
            sets: &["controller.nn.learning_rate=100"],
        },
        0.25,
    );
}

/// The same for three underwater vehicles (`auv_formation.toml`, 6-DOF, 200 Hz) in a
/// north-south line 15 m apart: 10 s of the start of the circle, where the simulator's
/// tail RMS of `eta_i - o_i - eta_0` is 0.17-0.20 (m and rad together), far below the
/// 15 m a vehicle that ignored its offset would show.
#[test]
fn underwater_vehicles_hold_their_line_like_the_simulator() {
    holds_its_formation(
        &Run {
            scenario: "auv_formation.toml",
            name: "auv_formation",
            duration_s: 10.0,
            sets: &[],
        },
        1.0,
    );
}

/// Launches and simulates `run`, a formation: every agent's tail RMS of `x_i - o_i - x_0`
/// below `bound`, the launch as the simulator, and `coop analyze` of the MCAP files drawing
/// the formation.
fn holds_its_formation(run: &Run, bound: f64) {
    let _serial = serial();
    let ran = launch_and_simulate(run, run.name);
    for (node, rms) in &ran.rt {
        assert!(*rms < bound, "agent {node}: formation tail RMS {rms}");
    }
    agrees_with_the_simulator(&ran, run.name);
    let plots = ran.dir.join("plots");
    let out = std::process::Command::new(bin("coop"))
        .arg("analyze")
        .arg(ran.dir.path())
        .arg("--out")
        .arg(&plots)
        .output()
        .expect("run coop analyze");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "coop analyze: {stdout}");
    assert!(stdout.contains("formation.png (1200x680)"), "{stdout}");
    let png = std::fs::read(plots.join("formation.png")).expect("formation.png");
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "{} bytes",
        png.len()
    );
}

/// The launch's figures against the simulator's: tail RMS within 2 % and 2x, every
/// step's joint angles within 0.05 rad, one ControlStep per executed tick, and `coop
/// analyze` of the MCAP files finding the launcher's figures.
fn agrees_with_the_simulator(ran: &Ran, name: &str) {
    let (rt, reference) = (&ran.rt, &ran.reference);
    assert_eq!(
        rt.len(),
        ran.reference.len(),
        "every agent in {}",
        ran.launched
    );
    // Every arm synchronises with the leader: tail RMS tracking error within 2x of the
    // simulator's. And the figures agree closely: the network delays a neighbour's state
    // by about one period (1 ms) against the simulator's exactly one step, which over a
    // 4 s run moves the tail RMS by 2e-5 to 1.5e-3 relative (measured on a quiet and on a
    // loaded machine); the 2 % bound is >10x the worst of those. A host that stalls every
    // process at once runs the periods it skipped on one held control, which the
    // simulator never does: in a run where the VM stole 100 ms in one second (106 of
    // 9895 periods skipped by agent 1, every process alike), agent 1 ended 2.1 % off; in
    // the formation's run on a slow hour of a fresh clone (its build 592 s against 373 to
    // 468; the VM stole 110 ms in 10 s), 56 of 9945 skipped by agent 1 (56 to 77 by each
    // agent) left it 3.0 % off, its learning rate of 100 on while the formation settles. So an agent that skipped
    // more than 0.1 % of its periods (a quiet host skips none or a few in 10 s) is held
    // to 5 % plus five times the fraction it skipped (7.8 % at 56 of 9945).
    for (node, &sim_rms) in reference {
        let real = rt[node];
        let stats =
            coop_tests::read_report(ran.dir.path(), ProcessRole::Agent, *node as u32).loop_stats;
        let skipped = stats.skipped as f64 / stats.ticks_run.max(1) as f64;
        let rel = if skipped > 1e-3 {
            0.05 + 5.0 * skipped
        } else {
            0.02
        };
        eprintln!(
            "agent {node}: tail RMS real time {real:.6}, sim {sim_rms:.6}, rel diff {:.2e} \
             ({} of {} periods skipped)",
            (real - sim_rms).abs() / sim_rms,
            stats.skipped,
            stats.ticks_run
        );
        assert!(
            real.is_finite() && real <= 2.0 * sim_rms,
            "agent {node}: tail RMS {real} > 2 x sim {sim_rms}"
        );
        assert!(
            (real - sim_rms).abs() <= rel * sim_rms,
            "agent {node}: tail RMS {real} vs sim {sim_rms} (bound {rel}: {} of {} periods skipped)",
            stats.skipped,
            stats.ticks_run
        );
    }

    coop_tests::assert_loops_never_allocated(ran.dir.path(), rt.len() as u32);

    // Trajectories: q_i(t) from the agents' ControlStep records against the simulator's
    // CSV at the same step. Measured max |q_rt - q_sim| over the run: 1e-4 to 7e-4 rad on
    // a quiet machine (the ~1 ms network delay against the simulator's exactly one step,
    // integrated through the adaptive loop), up to 7e-3 rad with another six-process run
    // sharing the two cores (samples arrive later and steps use older ones). The bound
    // 0.05 rad is 7x the loaded figure and 5 % of the ~1 rad tracking error scale of the
    // run: a controller, weight or start-time fault moves q by tenths of a radian.
    let (dir, sim_q) = (&ran.dir, &ran.sim_q);
    for node in 1..=rt.len() as u32 {
        let rec = control_steps(&dir.join(&format!("agent-{node}.mcap")), name, node);
        // Every executed step is on the record (the last tick ends the loop without a step);
        // a loaded machine may skip ticks, which is counted, not asserted on.
        let report = coop_tests::read_report(dir.path(), ProcessRole::Agent, node);
        assert_eq!(
            rec.len() as u64 + 1,
            report.loop_stats.ticks_run,
            "agent {node}: one ControlStep per executed tick"
        );
        // The host conditions beside the overruns: Linux's RT throttling as /proc has it.
        assert_eq!(
            report.host.rt_throttling,
            runtime::rt::throttling::RtThrottling::read(),
            "agent {node}"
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
    let (_, analysis) = coop_analyze(dir);
    let analysed = tail_rms(&read_json(&analysis.join("summary.json")));
    for (node, real) in rt {
        let a = analysed[node];
        assert!(
            (a - real).abs() <= 1e-3 * real.max(1e-9),
            "agent {node}: analyze {a} vs launch {real}"
        );
    }
}
