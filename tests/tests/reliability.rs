//! Issue 9 acceptance, faults injected into real processes: an overloaded loop, and a
//! signal at every moment of a process's life (waiting for its neighbours, between the
//! start announcement and t = 0, mid-run: `faults.rs`), with the launcher's escalation
//! for a child that does not stop. Every file a clean stop leaves is complete for the
//! external MCAP reader.

use common::scenario::Scenario;
use common::sim::{run_report, NoObserver};
use coop_tests::{
    assert_files_complete, assert_nothing_left, bin, coop_launch, leader_endpoint, read_report,
    repo_root, scenario_path, send_signal, serial, spawn, wait_for, wait_for_scenario_time, RunDir,
};
use runtime::process::Ended;
use runtime::record::{topics, Decoded, ProcessRole, Recording};
use runtime::transport::session::{self, TransportConfig};
use std::process::Command;
use std::time::{Duration, Instant};

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";

/// Every 10th step made 1.5 ms slow at a 1 ms period (`--fault-slow-step-us 1500
/// --fault-slow-step-every 10` in every process; all of them at every step would starve
/// the two cores of the CI machine instead of one loop): each slow tick overruns, and the
/// loop skips the deadline it missed instead of running late ticks back to back, so it
/// stays on the 1 kHz grid, the step after a skip as long as the periods it covers, and
/// the run ends at the horizon on time. The report, the final LoopStats in the MCAP and
/// the ControlStep times all say so, and the arms track as in the simulator. Measured
/// (2 cores): 2490 to 2550 ticks run, 260 to 500 overruns, 450 to 510 deadlines skipped
/// of 3000; agent 1's tail maximum 0.652 rad against the simulator's 0.648.
#[test]
fn an_overloaded_loop_counts_its_overruns_skips_and_stays_on_its_deadlines() {
    let _serial = serial();
    let dir = RunDir::new("overload");
    let duration_s = 3.0;
    let started = Instant::now();
    let out = coop_launch(
        SCENARIO,
        duration_s,
        &dir,
        &[
            "--process-arg=--fault-slow-step-us=1500",
            "--process-arg=--fault-slow-step-every=10",
        ],
    )
    .wait(Duration::from_secs(120));
    let wall_s = started.elapsed().as_secs_f64();
    assert!(out.status.success(), "{}", out.text());
    let periods = (duration_s * 1000.0) as u64;
    let scenario = Scenario::load(
        &scenario_path(SCENARIO),
        &[format!("time.duration_s={duration_s}")],
    )
    .expect("scenario");
    let sim = run_report(&scenario, &mut NoObserver).expect("sim");
    for i in 1..=5u32 {
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        let ls = &r.loop_stats;
        let summary = r.summary.as_ref().unwrap();
        eprintln!(
            "agent {i}: ticks run {}, overruns {}, skipped {}, t_end {} s, tail max {:.4}",
            ls.ticks_run, ls.overruns, ls.skipped, r.t_end_s, summary.tracking_error_max_tail
        );
        assert_eq!(r.ended, Ended::Completed, "agent {i}");
        assert!(
            r.t_end_s >= duration_s - 1e-9,
            "agent {i} reached the horizon"
        );
        // At least one overrun and one skipped deadline per slow step (up to twice that
        // measured: the other processes' spins delay the next tick too), and most ticks
        // on time.
        let slow = ls.ticks_run / 10;
        assert!(
            ls.overruns >= slow * 9 / 10 && ls.overruns <= ls.ticks_run / 2,
            "agent {i}: {} overruns for {slow} slow steps",
            ls.overruns
        );
        assert!(
            ls.skipped >= slow * 9 / 10 && ls.ticks_run + ls.skipped >= periods,
            "agent {i}: {} run + {} skipped of {periods} periods",
            ls.ticks_run,
            ls.skipped
        );
        // Tracking as without the fault: within 20 % of the simulator's (measured 1 %).
        let virt = sim.summary.agents[i as usize - 1].tracking_error_max_tail;
        assert!(
            summary.tracking_error_max_tail <= 1.2 * virt,
            "agent {i}: tail max {} vs {virt} in the simulator",
            summary.tracking_error_max_tail
        );
        // The MCAP says so: the final LoopStats carries the same counts, and every control
        // step sits on the grid of the period.
        let rec = Recording::read(dir.join(&format!("agent-{i}.mcap"))).expect("read MCAP");
        let stats = rec
            .messages_on(&topics::loop_stats(NAME, i))
            .filter_map(|m| match m.decode() {
                Ok(Decoded::LoopStats(l)) if l.is_final => Some(l),
                _ => None,
            })
            .last()
            .expect("a final LoopStats");
        assert_eq!(
            (stats.overruns, stats.skipped_ticks),
            (ls.overruns, ls.skipped)
        );
        let times: Vec<f64> = rec
            .messages_on(&topics::control(NAME, i))
            .filter_map(|m| match m.decode() {
                Ok(Decoded::ControlStep(c)) => Some(c.t),
                _ => None,
            })
            .collect();
        let off_grid = times
            .iter()
            .filter(|t| ((*t * 1e3) - (*t * 1e3).round()).abs() > 1e-6);
        assert_eq!(off_grid.count(), 0, "agent {i}: steps on the 1 ms grid");
    }
    // On its deadlines: the run takes its 3 s plus the start-up, not 10 % longer per
    // slow step.
    assert!(wall_s < duration_s + 10.0, "{wall_s} s of wall time");
}

/// SIGTERM while an agent waits for its neighbours: it stops at once, exit status 0, and
/// its MCAP file is complete. Then a launch stopped between the leader's start
/// announcement and t = 0: every process ends at t = 0 with exit status 0 and complete
/// files. (Mid-run: `faults::sigterm_to_the_launcher_stops_every_process_cleanly`.)
#[test]
fn sigterm_before_the_run_ends_every_process_cleanly_with_complete_files() {
    let _serial = serial();
    let dir = RunDir::new("sigterm-waiting");
    let ep = runtime::transport::session::free_loopback_endpoint().expect("free port");
    let mut cmd = Command::new(bin("agent"));
    cmd.current_dir(repo_root())
        .arg("--scenario")
        .arg(scenario_path(SCENARIO))
        .args(["--node", "2", "--listen", &ep, "--rt-priority", "0"])
        .args(["--wait-timeout-s", "60", "--out", &dir.arg()]);
    let agent = spawn(cmd, Some(&dir));
    let file = dir.join("agent-2.mcap");
    wait_for("agent 2's MCAP file", Duration::from_secs(20), || {
        file.exists().then_some(())
    });
    std::thread::sleep(Duration::from_millis(500));
    send_signal(agent.pid(), libc::SIGTERM);
    let out = agent.wait(Duration::from_secs(10));
    assert!(out.status.success(), "{}", out.text());
    assert!(
        out.stdout
            .contains("agent 2: stopped by a signal before the run started"),
        "{}",
        out.text()
    );
    assert_files_complete(&dir, 1);

    let dir = RunDir::new("sigterm-before-t0");
    let launch = coop_launch(SCENARIO, 20.0, &dir, &[]);
    let watcher = session::open(&TransportConfig::Embedded {
        listen: vec![],
        connect: vec![leader_endpoint(&dir)],
    })
    .expect("open a watching session");
    let key = runtime::transport::keys::Scenario::new(NAME).expect("key");
    let start = runtime::transport::start::wait_for_start(&watcher, &key, Duration::from_secs(30))
        .expect("the leader announces the start");
    let before_ns = start.start.as_ns() - runtime::transport::wall_clock_ns();
    send_signal(launch.pid(), libc::SIGTERM);
    let out = launch.wait(Duration::from_secs(60));
    eprintln!("SIGTERM {:.0} ms before t = 0", before_ns as f64 * 1e-6);
    assert!(before_ns > 100_000_000, "the signal came before t = 0");
    assert!(out.status.success(), "{}", out.text());
    for i in 1..=5u32 {
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        assert_eq!((r.ended, r.t_end_s), (Ended::Signal, 0.0), "agent {i}");
    }
    let leader = read_report(dir.path(), ProcessRole::Leader, 0);
    assert_eq!((leader.ended, leader.t_end_s), (Ended::Signal, 0.0));
    assert_files_complete(&dir, 6);
}

/// The launcher's escalation. Children that ignore SIGTERM (`--fault-ignore-sigterm`) are
/// killed (SIGKILL) once the 5 s grace period has passed after the launcher's SIGTERM, and
/// the launcher fails naming them; a second signal to the launcher kills them at once.
#[test]
fn children_that_do_not_stop_are_killed_after_the_grace_period_or_a_second_signal() {
    let _serial = serial();
    for second_signal in [false, true] {
        let dir = RunDir::new("escalation");
        let launch = coop_launch(
            SCENARIO,
            60.0,
            &dir,
            &["--process-arg=--fault-ignore-sigterm"],
        );
        wait_for_scenario_time(&dir, NAME, 1, 0.3, Duration::from_secs(30));
        let signalled = Instant::now();
        send_signal(launch.pid(), libc::SIGTERM);
        if second_signal {
            std::thread::sleep(Duration::from_millis(500));
            send_signal(launch.pid(), libc::SIGINT);
        }
        let out = launch.wait(Duration::from_secs(60));
        let took = signalled.elapsed().as_secs_f64();
        eprintln!("second signal {second_signal}: the launcher returned {took:.2} s after SIGTERM");
        assert!(!out.status.success(), "{}", out.text());
        let why = if second_signal {
            "a second signal came"
        } else {
            "it did not stop within the grace period (5 s)"
        };
        for label in ["leader", "agent 1", "agent 5"] {
            assert!(
                out.stderr
                    .contains(&format!("coop launch: killing {label} (SIGKILL): {why}")),
                "{}",
                out.text()
            );
            assert!(
                out.stderr.contains(&format!(
                    "coop launch: {label} ended with signal 9 (SIGKILL)"
                )),
                "{}",
                out.text()
            );
        }
        if second_signal {
            assert!(took < 4.0, "killed at once: {took} s");
        } else {
            assert!(
                (5.0..15.0).contains(&took),
                "killed after the grace: {took} s"
            );
        }
        assert_nothing_left(&dir);
    }
}
