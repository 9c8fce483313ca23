//! Issue 9 acceptance, faults injected into real processes: an overloaded loop, and a
//! signal at every moment of a process's life (waiting for its neighbours, between the
//! start announcement and t = 0, mid-run: `faults.rs`), with the launcher's escalation
//! for a child that does not stop. Every file a clean stop leaves is complete for the
//! external MCAP reader.

use common::sim::NoObserver;
use coop_tests::{
    agent_pid, assert_edge_accounted, assert_files_complete, assert_nothing_left, bin,
    check_with_external_reader, coop_analyze, coop_launch, final_loop_stats, leader_endpoint,
    leader_pid, python, read_report, repo_root, scenario_path, send_signal, serial, simulate,
    spawn, start_by_hand, wait_for, wait_for_scenario_time, RunDir, Spawned,
};
use runtime::process::{EdgeReport, Ended, ProcessReport};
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
    let sim = simulate(
        SCENARIO,
        &[format!("time.duration_s={duration_s}")],
        &mut NoObserver,
    );
    // Overruns and the skipped ticks' longer steps allocate nothing either.
    coop_tests::assert_loops_never_allocated(dir.path(), 5);
    for i in 1..=5u32 {
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        let ls = &r.loop_stats;
        let summary = r.summary.as_ref().unwrap();
        eprintln!(
            "agent {i}: ticks run {}, overruns {}, skipped {}, t_end {} s, tail max {:.4}",
            ls.ticks_run, ls.overruns, ls.skipped, r.t_end_s, summary.tracking_error_max_tail
        );
        assert_eq!(r.ended, Ended::Completed, "agent {i}");
        // At the horizon, not a period past it, even when the last ticks were skipped.
        assert!(
            (r.t_end_s - duration_s).abs() < 1e-9,
            "agent {i} ended at t = {} s",
            r.t_end_s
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
        let stats = final_loop_stats(&rec, NAME, i);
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
        // The last period is stepped even when an overrun skipped its tick: its step
        // carries the plant to the horizon.
        let last = times.last().copied().unwrap_or(f64::NAN);
        assert!(
            (last - (duration_s - 1e-3)).abs() < 1e-9,
            "agent {i}: last control step at t = {last} s"
        );
    }
    // Skipped ticks, the steps that cover them and the last period caught up past the
    // horizon replay bit for bit from the recorded inputs.
    super::replay::replayed_equal(dir.path(), &[], 5);
    let leader = read_report(dir.path(), ProcessRole::Leader, 0);
    assert_eq!(leader.ended, Ended::Completed);
    assert!(
        (leader.t_end_s - duration_s).abs() < 1e-9,
        "the leader ended at t = {} s",
        leader.t_end_s
    );
    // On its deadlines: the run takes its 3 s plus the start-up, not 10 % longer per
    // slow step.
    assert!(wall_s < duration_s + 10.0, "{wall_s} s of wall time");
}

/// Agent 2 started alone (its neighbours never come), once it has opened its MCAP file in
/// `dir`: a process waiting for its neighbours.
fn waiting_agent(dir: &RunDir) -> Spawned {
    let ep = runtime::transport::session::free_loopback_endpoint().expect("free port");
    let mut cmd = Command::new(bin("agent"));
    cmd.current_dir(repo_root())
        .arg("--scenario")
        .arg(scenario_path(SCENARIO))
        .args(["--node", "2", "--listen", &ep, "--rt-priority", "0"])
        .args(["--wait-timeout-s", "60", "--out", &dir.arg()]);
    let agent = spawn(cmd, Some(dir));
    let file = dir.join("agent-2.mcap");
    wait_for("agent 2's MCAP file", Duration::from_secs(20), || {
        file.exists().then_some(())
    });
    agent
}

/// SIGTERM while an agent waits for its neighbours: it stops at once, exit status 0, and
/// its MCAP file is complete. Then a launch stopped between the leader's start
/// announcement and t = 0: every process ends at t = 0 with exit status 0 and complete
/// files. (Mid-run: `faults::sigterm_to_the_launcher_stops_every_process_cleanly`.)
#[test]
fn sigterm_before_the_run_ends_every_process_cleanly_with_complete_files() {
    let _serial = serial();
    let dir = RunDir::new("sigterm-waiting");
    let agent = waiting_agent(&dir);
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
    // t = 0 3 s after everyone is alive, so that the watcher below sees the announcement
    // well before it on a loaded machine (the default 700 ms left 42 ms once).
    let launch = coop_launch(SCENARIO, 20.0, &dir, &["--start-delay-ms", "3000"]);
    let start = announced_start(leader_endpoint(&dir), 20.0);
    let before_ns = start.start.as_ns() - runtime::transport::wall_clock_ns();
    send_signal(launch.pid(), libc::SIGTERM);
    let out = launch.wait(Duration::from_secs(60));
    eprintln!("SIGTERM {:.0} ms before t = 0", before_ns as f64 * 1e-6);
    assert!(
        before_ns > 1_000_000_000,
        "the signal came at least a second before t = 0, 3 s after everyone was alive \
         (--start-delay-ms 3000)"
    );
    assert!(out.status.success(), "{}", out.text());
    assert_ended_by_a_signal_at_t0(&dir);
}

/// The start the leader listening on `endpoint` announces for a run of `duration_s`
/// seconds, seen from a session of our own.
fn announced_start(endpoint: String, duration_s: f64) -> common::wire::StartAnnouncement {
    let watcher = session::open(&TransportConfig::Embedded {
        listen: vec![],
        connect: vec![endpoint],
    })
    .expect("open a watching session");
    let key = runtime::transport::keys::Scenario::new(NAME).expect("key");
    runtime::transport::start::StartWait::declare(&watcher, &key, duration_s)
        .and_then(|w| w.wait(Duration::from_secs(30)))
        .expect("the leader announces the start")
}

/// Every process of the run in `dir` (leader + 5 agents) ended by a signal at t = 0, with
/// complete files.
fn assert_ended_by_a_signal_at_t0(dir: &RunDir) {
    for i in 1..=5u32 {
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        assert_eq!((r.ended, r.t_end_s), (Ended::Signal, 0.0), "agent {i}");
    }
    let leader = read_report(dir.path(), ProcessRole::Leader, 0);
    assert_eq!((leader.ended, leader.t_end_s), (Ended::Signal, 0.0));
    coop_tests::assert_loops_never_allocated(dir.path(), 5);
    assert_files_complete(dir, 6);
}

/// A signal while every process waits for a start far ahead (the leader's
/// `--start-delay-ms` 60 s, as a leader with a clock a minute fast would announce) ends the
/// run at once, as one just before t = 0 does: each loop runs its first tick there, sees
/// the signal, and writes its report at t = 0 (before, each process ignored the signal
/// until the start, a minute later).
#[test]
fn sigterm_while_waiting_for_a_distant_start_ends_every_process_at_once() {
    let _serial = serial();
    let dir = RunDir::new("sigterm-distant-start");
    let endpoint = session::free_loopback_endpoint().expect("a free port");
    let procs = start_by_hand((SCENARIO, 5), &dir, 5.0, |i| {
        let mut args: Vec<std::ffi::OsString> = if i == 0 {
            vec!["--listen".into(), "--start-delay-ms".into(), "60000".into()]
        } else {
            vec!["--connect".into()]
        };
        args.insert(1, endpoint.clone().into());
        args
    });
    announced_start(endpoint, 5.0);
    // Every agent has its start once the roster is complete; give them a moment to be in
    // their loops' wait.
    std::thread::sleep(Duration::from_secs(2));
    let signalled = Instant::now();
    for p in &procs {
        send_signal(p.pid(), libc::SIGTERM);
    }
    for (i, p) in procs.into_iter().enumerate() {
        let out = p.wait(Duration::from_secs(30));
        assert!(out.status.success(), "node {i}:\n{}", out.text());
    }
    let took = signalled.elapsed();
    eprintln!("every process ended {took:?} after the signal");
    assert!(
        took < Duration::from_secs(20),
        "{took:?}: waited for the start"
    );
    assert_ended_by_a_signal_at_t0(&dir);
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

/// Node 3's `(t, |tracking|)` at every simulated step.
struct Tracking(Vec<(f64, f64)>);

impl common::sim::SimObserver for Tracking {
    fn on_step(&mut self, tel: &common::telemetry::StepTelemetry) {
        if tel.node == 3 {
            let e = tel.tracking[..tel.dim as usize]
                .iter()
                .map(|x| x * x)
                .sum::<f64>();
            self.0.push((tel.t, e.sqrt()));
        }
    }
}

/// `|tracking|` per ControlStep of node `i` in `file`, as `(t, error norm)`.
fn tracking(file: &std::path::Path, i: u32) -> Vec<(f64, f64)> {
    Recording::read(file)
        .unwrap_or_else(|e| panic!("{}: {e}", file.display()))
        .messages_on(&topics::control(NAME, i))
        .filter_map(|m| match m.decode() {
            Ok(Decoded::ControlStep(c)) => {
                Some((c.t, c.tracking.iter().map(|x| x * x).sum::<f64>().sqrt()))
            }
            _ => None,
        })
        .collect()
}

/// `coop launch --restart on-failure`: agent 3 is SIGKILLed at t = 3 s of a 12 s ch5 run.
/// Its neighbours (1 and 5 hear it) see its liveliness vanish and run on their live links,
/// bounded; the launcher starts it again after 0.5 s; it joins the run under way at the
/// current period (its plant from the initial state, its sequence numbers from that
/// period), resynchronises, and writes `agent-3.1.mcap` linked to `agent-3.mcap` by the
/// run id. `coop analyze` reads the run with both files. Measured: last step before the
/// kill 3.33 s, first after the restart 4.04 s (0.5 s back-off plus the start of a
/// process); resynchronised (0.5 s RMS error within 1.5x + 0.02 rad of the unfaulted
/// simulator run from then on) 3.5 s after rejoining, its NN weights and plant having
/// started afresh; neighbours' peak error after the kill 0.65 (node 1) and 0.83 rad (5).
#[test]
fn a_killed_agent_is_restarted_rejoins_and_resynchronises() {
    let _serial = serial();
    let dir = RunDir::new("restart");
    let launch = coop_launch(SCENARIO, 12.0, &dir, &["--restart", "on-failure"]);
    wait_for_scenario_time(&dir, NAME, 3, 3.0, Duration::from_secs(30));
    let pid = agent_pid(&dir, 3).expect("agent 3 is running");
    send_signal(pid, libc::SIGKILL);
    let out = launch.wait(Duration::from_secs(90));
    assert!(out.status.success(), "{}", out.text());
    assert!(
        out.stderr.contains(
            "coop launch: agent 3 died with signal 9 (SIGKILL); restarting it (1 of 3) in 0.5 s"
        ),
        "{}",
        out.text()
    );
    assert!(out
        .stdout
        .contains("coop launch: agent 3 was restarted 1 time(s)"));

    // Two files for node 3, linked by the run id.
    let (old, new) = (dir.join("agent-3.mcap"), dir.join("agent-3.1.mcap"));
    let meta = |f: &std::path::Path| {
        Recording::read(f)
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()))
            .metadata("coop.process")
            .cloned()
            .expect("coop.process metadata")
    };
    let (m_old, m_new) = (meta(&old), meta(&new));
    assert!(m_old.contains_key("extra.run_id"), "{m_old:?}");
    assert_eq!(m_old.get("extra.run_id"), m_new.get("extra.run_id"));
    assert_eq!(
        m_new.get("extra.incarnation").map(String::as_str),
        Some("1")
    );
    assert_eq!(
        m_new.get("extra.previous").map(String::as_str),
        Some("agent-3.mcap")
    );
    assert!(
        !Recording::read(&old).unwrap().is_complete(),
        "the killed one stops early"
    );
    assert!(Recording::read(&new).unwrap().is_complete());
    // Both incarnations replay bit for bit (the killed one up to its last recorded step,
    // the restarted one from the period it joined at).
    super::replay::replayed_equal(dir.path(), &["--node", "3"], 2);

    // Rejoin and resynchronisation.
    let before = tracking(&old, 3);
    let after = tracking(&new, 3);
    let (killed_t, rejoin_t) = (before.last().unwrap().0, after[0].0);
    // Resynchronised: from the first 0.5 s window after which the error's RMS in every
    // window is within 1.5x (+ 0.02 rad) of the run without the fault (the simulator).
    let mut unfaulted = Tracking(Vec::new());
    simulate(SCENARIO, &["time.duration_s=12".into()], &mut unfaulted);
    let window_rms = |e: &[(f64, f64)], k: usize| {
        let (a, b) = (k as f64 * 0.5, (k + 1) as f64 * 0.5);
        let w: Vec<f64> = e
            .iter()
            .filter(|(t, _)| (a..b).contains(t))
            .map(|p| p.1)
            .collect();
        (w.iter().map(|x| x * x).sum::<f64>() / w.len().max(1) as f64).sqrt()
    };
    let first = (rejoin_t / 0.5).ceil() as usize;
    let windows: Vec<(f64, f64)> = (first..24)
        .map(|k| (window_rms(&after, k), window_rms(&unfaulted.0, k)))
        .collect();
    let ok_from = windows.len()
        - windows
            .iter()
            .rev()
            .take_while(|(real, virt)| *real <= 1.5 * virt + 0.02)
            .count();
    let resync_t = (first + ok_from) as f64 * 0.5;
    eprintln!(
        "agent 3: last step {killed_t:.3} s, first step after the restart {rejoin_t:.3} s, \
         resynchronised (0.5 s RMS within 1.5x + 0.02 rad of the unfaulted run) from \
         {resync_t:.1} s: {:.1} s after rejoining; windows (restarted, unfaulted): {windows:.3?}",
        resync_t - rejoin_t
    );
    assert!(
        rejoin_t - killed_t < 5.0,
        "rejoined {} s after",
        rejoin_t - killed_t
    );
    assert!(resync_t < 11.5, "resynchronised before the end: {resync_t}");
    let report = read_report(dir.path(), ProcessRole::Agent, 3);
    assert_eq!(report.ended, Ended::Completed);
    // It asked for the start when it came back instead of waiting for the leader's next
    // beacon (up to 0.5 s, 256 arrivals a queue holds): its queues lost none on the way
    // in but what came after its last step (0 and 1 in two runs).
    assert!(report.rx_queue_dropped < 64, "{report:?}");
    // Its loop joined the run under way (the reference caught up period by period) and its
    // neighbours' loops saw it go and come back: no allocation in any of them.
    coop_tests::assert_loops_never_allocated(dir.path(), 5);
    // The neighbours ran on their live links meanwhile, bounded.
    for i in [1u32, 5] {
        let e = tracking(&dir.join(&format!("agent-{i}.mcap")), i);
        let peak = e
            .iter()
            .filter(|(t, _)| *t >= killed_t)
            .map(|(_, e)| *e)
            .fold(0.0, f64::max);
        eprintln!("agent {i}: peak tracking error {peak:.3} rad after the kill");
        assert!(peak.is_finite() && peak < 5.0, "agent {i}: {peak}");
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        assert_eq!(r.ended, Ended::Completed, "agent {i}");
        let from_3 = r.edges.iter().find(|e| e.source == 3).expect("edge 3 ->");
        assert!(from_3.fates.used > 0, "{from_3:?}");
    }
    let (text, _) = coop_analyze(&dir);
    assert!(text.contains("agent-3.1.mcap"), "{text}");
}

/// Leader loss and return: the leader is SIGKILLed at t = 3 s of a 12 s ch5 run launched
/// with `--restart on-failure`. The followers see its liveliness token vanish (warned and
/// counted in their reports) and keep its last sample as the default policy says (hold:
/// no link timeout), never producing NaN; the restarted leader asks them for the run's
/// start, resumes at the current period with its reference advanced to it, and the
/// pinned followers take its new samples as newer: tracking resumes, and the last
/// seconds are as good as without the fault. Measured: resumed at t = 4.2 s; tail RMS
/// error (9-12 s) 0.19 to 0.36 rad per node against 0.26 to 0.43 in the unfaulted
/// simulator run.
#[test]
fn a_lost_leader_is_held_then_resumed_when_it_returns() {
    let _serial = serial();
    let dir = RunDir::new("leader-loss");
    let launch = coop_launch(SCENARIO, 12.0, &dir, &["--restart", "on-failure"]);
    wait_for_scenario_time(&dir, NAME, 1, 3.0, Duration::from_secs(30));
    send_signal(leader_pid(&dir).expect("the leader runs"), libc::SIGKILL);
    let out = launch.wait(Duration::from_secs(90));
    assert!(out.status.success(), "{}", out.text());
    assert!(out
        .stdout
        .contains("coop launch: leader was restarted 1 time(s)"));
    assert!(
        out.stdout
            .contains("[leader] leader: resuming the run under way at t ="),
        "{}",
        out.text()
    );
    let resumed_t: f64 = out
        .stdout
        .split("resuming the run under way at t = ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|t| t.parse().ok())
        .expect("the resume time");
    eprintln!("leader killed at t = 3 s (about), resumed at t = {resumed_t:.3} s");
    assert!(resumed_t > 3.0 && resumed_t < 8.0, "{resumed_t}");
    let sim = simulate(SCENARIO, &["time.duration_s=12".into()], &mut NoObserver);
    // The agents held the reference through the loss, and the restarted leader's loop
    // rejoined: none of it allocates.
    coop_tests::assert_loops_never_allocated(dir.path(), 5);
    for i in 1..=5u32 {
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        let s = r.summary.as_ref().expect("summary");
        let virt = &sim.summary.agents[i as usize - 1];
        eprintln!(
            "agent {i}: tail RMS {:.4} (sim {:.4}), u_max {:.2}",
            s.tracking_error_rms_tail, virt.tracking_error_rms_tail, s.u_max
        );
        assert_eq!(r.ended, Ended::Completed, "agent {i}");
        assert!(s.u_max.is_finite(), "agent {i}: {s:?}");
        assert!(
            s.tracking_error_rms_tail <= 2.0 * virt.tracking_error_rms_tail,
            "agent {i} tracks again: tail RMS {} vs {} without the fault",
            s.tracking_error_rms_tail,
            virt.tracking_error_rms_tail
        );
        // The pinned agents saw the leader leave once, and nobody saw a follower leave:
        // neighbours ending their runs at the same deadline are not losses (the loop
        // closes its liveliness watch at its last tick; when the watch was closed only
        // after the loop thread was joined, one agent in three runs counted the leader's
        // or a neighbour's end as a second loss).
        for e in &r.edges {
            let want = u64::from(e.source == 0);
            assert_eq!(e.left, want, "agent {i}, edge from {}: {e:?}", e.source);
        }
    }
    assert!(
        dir.join("leader-0.1.mcap").exists(),
        "the restarted leader's own file"
    );
}

/// A hostile put: the reason it must be refused for, its payload and its attachment.
type HostilePut = (&'static str, Vec<u8>, Option<Vec<u8>>);

/// What a hostile publisher sends on node 3's state key, each with the reason the agents
/// hearing node 3 (1 and 5) must refuse it for.
fn hostile_payloads() -> Vec<HostilePut> {
    use common::sample::Sample;
    use common::wire::NodeState;
    use runtime::transport::attachment::Attachment;
    let mut good = Sample::zeros(3, 2, 3);
    good.seq = 1;
    good.stamp_ns = runtime::transport::wall_clock_ns();
    let att = |s: &Sample| Some(Attachment::of(s).encode().to_vec());
    let msg = |s: &Sample| NodeState::from_sample(s).encode();
    let mut nan = good;
    nan.x[1][0] = f64::NAN;
    let mut other = good;
    other.node = 2;
    let mut wide = Sample::zeros(3, 3, 3);
    wide.seq = 1;
    let mut version = NodeState::from_sample(&good);
    version.version = 99;
    let mut oversized = NodeState::from_sample(&good);
    oversized.x = vec![0.5; 2 * 4000];
    // Well formed, but numbered 2^40 periods on: kept, every genuine sample after it would
    // look stale to the inbox.
    let mut ahead = good;
    ahead.seq = 1 << 40;
    // Well formed and finite, but a state no arm reaches (beyond the run's
    // `robustness.max_abs_state`, HOSTILE_BOUND): what a flipped exponent bit decodes to.
    let mut huge = good;
    huge.x[0][1] = 1e200;
    let whole = msg(&good);
    vec![
        ("malformed", whole[..whole.len() / 2].to_vec(), att(&good)),
        ("malformed", oversized.encode(), att(&good)),
        (
            "malformed",
            [whole.as_slice(), &[0; 8]].concat(),
            att(&good),
        ),
        ("bad_shape", msg(&wide), att(&wide)),
        ("non_finite", msg(&nan), att(&nan)),
        ("node_id_mismatch", msg(&other), att(&other)),
        ("wrong_version", version.encode(), att(&good)),
        ("bad_attachment", msg(&good), None),
        ("ahead_of_clock", msg(&ahead), att(&ahead)),
        ("implausible", msg(&huge), att(&huge)),
    ]
}

/// The hostile-publisher run's `robustness.max_abs_state`: far above any state of ch5's
/// arms, so the run is the unbounded one bit for bit.
const HOSTILE_BOUND: &str = "robustness.max_abs_state=100";

/// A hostile publisher on the run's Zenoh network (a raw session of the test) sends node
/// 3's in-neighbours (agents 1 and 5) every kind of bad state: truncated CDR, oversized
/// arrays, a genuine state with bytes after it, the wrong dimensions, NaN, another node's
/// id, another wire version, no attachment, a sequence number far beyond the run's clock,
/// a state beyond the run's bound on plausible states; then replays a genuine sample it
/// captured earlier (its sequence number goes backwards: counted out of order); then floods node 3's key at 100x the nominal rate (100 000
/// puts/s for 1 s). Every bad one is refused with its reason, counted and recorded; the
/// replays pass the transport (they are genuine) and the inbox drops them as stale; the
/// run completes with the arms tracking as without the attack, and the attacked agents'
/// loops stay on time. Measured (2 cores): the two sending threads reached 79 500 puts/s
/// (95 452 in the second; this machine's limit, short of 100 000); every one arrived and
/// was refused as malformed; agent 1 had 0 overruns in 8001 ticks, wake lateness p99 76
/// us and max 753 us over the run (unattacked agents: p99 44 to 56 us); tail errors
/// within 2 % of the simulator's. On a host that steals, every loop overruns alike, so the
/// bound is on the overruns the attack adds to the unattacked agents' worst.
#[test]
fn a_hostile_publisher_is_refused_counted_and_harmless() {
    use zenoh::Wait;
    let _serial = serial();
    let dir = RunDir::new("hostile");
    let duration_s = 8.0;
    let launch = coop_launch(SCENARIO, duration_s, &dir, &["--set", HOSTILE_BOUND]);
    let rogue = session::open(&TransportConfig::Embedded {
        listen: vec![],
        connect: vec![leader_endpoint(&dir)],
    })
    .expect("open the rogue session");
    let key = format!("coop/{NAME}/3/state");
    // Capture a genuine sample of node 3 (payload and attachment) to replay it later.
    let captured = std::sync::Arc::new(std::sync::Mutex::new(None));
    let sink = std::sync::Arc::clone(&captured);
    let tap = rogue
        .declare_subscriber(&key)
        .callback(move |s| {
            let mut c = sink.lock().unwrap();
            if c.is_none() {
                let att = s.attachment().map(|a| a.to_bytes().to_vec());
                *c = Some((s.payload().to_bytes().to_vec(), att));
            }
        })
        .wait()
        .expect("tap node 3");
    wait_for_scenario_time(&dir, NAME, 1, 0.5, Duration::from_secs(30));
    let put = |payload: &[u8], att: &Option<Vec<u8>>| {
        let p = rogue.put(&key, payload.to_vec());
        match att {
            Some(a) => p.attachment(a.clone()).wait(),
            None => p.wait(),
        }
        .expect("rogue put")
    };
    // The battery, repeated until both victims recorded every reason (the rogue's routes
    // to them come up through gossip), at least 20 rounds.
    let battery = hostile_payloads();
    let mut rounds = 0;
    wait_for(
        "agents 1 and 5 to refuse every kind",
        Duration::from_secs(5),
        || {
            for (_, payload, att) in &battery {
                put(payload, att);
            }
            rounds += 1;
            let seen = |i: u32| {
                let r = recorded_rejections(&dir, i);
                battery.iter().all(|(reason, _, _)| r.contains(*reason))
            };
            (rounds >= 20 && seen(1) && seen(5)).then_some(())
        },
    );
    // Replays of the captured genuine sample, by now hundreds of periods old.
    let (old, old_att) = captured
        .lock()
        .unwrap()
        .clone()
        .expect("captured a sample of 3");
    drop(tap);
    for _ in 0..50 {
        put(&old, &old_att);
        std::thread::sleep(Duration::from_millis(2));
    }
    // The flood: 100 kHz of garbage for 1 s (the nominal rate is 1 kHz), from two
    // sending threads.
    let flood_start = Instant::now();
    let garbage = vec![0xa5u8; 64];
    let flooded: u64 = std::thread::scope(|scope| {
        let senders: Vec<_> = (0..2)
            .map(|_| {
                let (rogue, key, garbage) = (rogue.clone(), key.clone(), garbage.clone());
                scope.spawn(move || {
                    let mut sent = 0u64;
                    while flood_start.elapsed() < Duration::from_secs(1) {
                        let due = (flood_start.elapsed().as_secs_f64() * 50_000.0) as u64;
                        while sent < due {
                            rogue.put(&key, garbage.clone()).wait().expect("flood put");
                            sent += 1;
                        }
                        std::hint::spin_loop();
                    }
                    sent
                })
            })
            .collect();
        senders.into_iter().map(|t| t.join().expect("sender")).sum()
    });
    let flood_rate = flooded as f64 / flood_start.elapsed().as_secs_f64();
    rogue.close().wait().expect("close the rogue");
    let out = launch.wait(Duration::from_secs(60));
    assert!(
        out.status.success(),
        "the run did not survive:\n{}",
        out.text()
    );

    let sim = simulate(
        SCENARIO,
        &[
            format!("time.duration_s={duration_s}"),
            HOSTILE_BOUND.into(),
        ],
        &mut NoObserver,
    );
    eprintln!("{rounds} rounds of the battery, {flooded} flood puts at {flood_rate:.0}/s");
    let reports: Vec<_> = (1..=5u32)
        .map(|i| read_report(dir.path(), ProcessRole::Agent, i))
        .collect();
    fn edge_from_3(r: &ProcessReport) -> Option<&EdgeReport> {
        r.edges.iter().find(|e| e.source == 3)
    }
    // What the host itself costs the loops (a VM with steal overruns every loop alike):
    // the most overruns of an agent that does not hear node 3.
    let host_overruns = reports
        .iter()
        .filter(|r| edge_from_3(r).is_none())
        .map(|r| r.loop_stats.overruns)
        .max()
        .unwrap_or(0);
    // Nor does the attack make a loop allocate.
    coop_tests::assert_loops_never_allocated(dir.path(), 5);
    for (r, i) in reports.iter().zip(1u32..) {
        let s = r.summary.as_ref().unwrap();
        let ls = &r.loop_stats;
        eprintln!(
            "agent {i}: overruns {} of {} ticks, lateness p99 {} us, max {} us; tail max {:.3} (sim {:.3})",
            ls.overruns,
            ls.ticks_run,
            ls.lateness.p99_ns / 1000,
            ls.lateness.max_ns / 1000,
            s.tracking_error_max_tail,
            sim.summary.agents[i as usize - 1].tracking_error_max_tail
        );
        assert_eq!(r.ended, Ended::Completed, "agent {i}");
        assert!(
            s.tracking_error_max_tail
                <= 1.2 * sim.summary.agents[i as usize - 1].tracking_error_max_tail,
            "agent {i} tracks as without the attack: {s:?}"
        );
        let Some(e) = edge_from_3(r) else {
            continue;
        };
        eprintln!("agent {i} from 3: {e:?}");
        assert_edge_accounted(e, &format!("agent {i}, edge from 3"));
        for (reason, _, _) in &battery {
            assert!(
                e.rejected.get(*reason).is_some_and(|&n| n > 0),
                "agent {i}: {reason}"
            );
        }
        // The flood arrived (Zenoh may drop some of a burst: counted by the sender, not
        // here) and was refused as malformed, every message of it.
        assert!(
            e.rejected["malformed"] >= flooded / 2,
            "agent {i}: {:?}",
            e.rejected
        );
        assert!(
            e.fates.stale >= 1,
            "agent {i}: the replays are stale: {:?}",
            e.fates
        );
        assert!(
            e.out_of_order >= 1,
            "agent {i}: the replays came after newer samples: {e:?}"
        );
        // Node 3's genuine samples kept reaching the steps through it all: 7403 and 7386
        // of 8051 accepted were used in a run (a loop that wakes late finds two and uses
        // one). A sample numbered from the future, kept, would have made them stale from
        // the first battery on, 0.5 to 1 s into the 8 s: about a tenth used.
        assert!(
            e.fates.used * 4 >= e.accepted,
            "agent {i}: {} of node 3's {} accepted samples used",
            e.fates.used,
            e.accepted
        );
        // On time through it: the attack adds overruns in at most 1 % of the ticks.
        assert!(
            ls.overruns <= host_overruns + ls.ticks_run / 100,
            "agent {i}: {ls:?}; an unattacked agent overran {host_overruns} times"
        );
        assert_refusals_recorded(&dir, i, e);
    }
    // Every message of a victim's file, the refused ones too, decodes through its
    // channel's schema in the external reader (they are on the `refused` channel, not on
    // node 3's NodeState channel).
    let victim = dir.join("agent-1.mcap");
    assert_eq!(
        check_with_external_reader(&[victim]),
        usize::from(python().is_some())
    );
}

/// Every payload agent `node` refused on arrival from node 3 (`edge`'s `rejected`) is in
/// its file as it came, on its `refused` channel (but those its recorder's full queue lost,
/// counted), and none on node 3's `NodeState` channel.
fn assert_refusals_recorded(dir: &RunDir, node: u32, edge: &EdgeReport) {
    let rec = Recording::read(dir.join(&format!("agent-{node}.mcap"))).expect("read MCAP");
    let mut by_reason = std::collections::BTreeMap::<String, u64>::new();
    for m in rec.messages_on(&topics::refused(NAME, node)) {
        match m.decode() {
            Ok(Decoded::RefusedPayload(r)) => {
                assert_eq!((r.node, r.source), (node, 3), "{r:?}");
                assert_eq!(r.key, format!("coop/{NAME}/3/state"));
                assert!(r.payload.len() <= r.payload_size as usize, "{r:?}");
                let name = r.reason.split(':').next().unwrap_or_default().to_owned();
                *by_reason.entry(name).or_default() += 1;
            }
            other => panic!("agent {node}: a refused record that does not decode: {other:?}"),
        }
    }
    let kept: u64 = by_reason.values().sum();
    let refused: u64 = edge.rejected.values().sum();
    let lost = rec.lost_records();
    assert!(
        kept <= refused && kept + lost >= refused,
        "agent {node}: {kept} refused payloads recorded ({by_reason:?}), {refused} refused \
         ({:?}), {lost} records lost",
        edge.rejected
    );
    for (reason, &n) in &edge.rejected {
        assert!(
            by_reason.get(reason).copied().unwrap_or(0) + lost >= n,
            "agent {node}: {reason}: {by_reason:?} against {:?}",
            edge.rejected
        );
    }
    // Node 3's channel holds what was accepted, every message a NodeState.
    let key = format!("coop/{NAME}/3/state");
    let on_key: Vec<_> = rec.messages_on(&key).collect();
    let states = on_key
        .iter()
        .filter(|m| matches!(m.decode(), Ok(Decoded::NodeState(_))))
        .count() as u64;
    assert_eq!(
        states,
        on_key.len() as u64,
        "agent {node}: node 3's channel"
    );
    assert!(
        states <= edge.accepted && states + lost >= edge.accepted,
        "agent {node}: {states} samples on node 3's channel, {} accepted",
        edge.accepted
    );
}

/// The reasons recorded for samples agent `node` refused from node 3.
fn recorded_rejections(dir: &RunDir, node: u32) -> std::collections::BTreeSet<String> {
    let Ok(rec) = Recording::read(dir.join(&format!("agent-{node}.mcap"))) else {
        return Default::default();
    };
    rec.messages_on(&topics::rx_events(NAME, node))
        .filter_map(|m| match m.decode() {
            Ok(Decoded::RxEvent(e)) if e.source == 3 && e.fate_name == "dropped_invalid" => {
                e.reason.split(':').next().map(str::to_owned)
            }
            _ => None,
        })
        .collect()
}

/// Issue 9, bad input to every binary: a broken scenario file makes `coop sim`, `coop
/// launch`, `agent` and `leader` exit 2 with the file, the line and the field; bad
/// command-line arguments make `agent` and `leader` exit 2 saying which.
#[test]
fn every_binary_refuses_bad_files_and_arguments_with_exit_2() {
    let dir = RunDir::new("bad-input");
    let text = std::fs::read_to_string(scenario_path(SCENARIO)).unwrap();
    let broken = text.replace("duration_s = 40.0", "duration_s = -40.0");
    let line = broken.lines().position(|l| l.contains("-40.0")).unwrap() + 1;
    let file = dir.join("broken.toml");
    std::fs::write(&file, broken).unwrap();
    let f = file.display().to_string();
    let want = format!("{f}:{line}: time.duration_s: must be a positive finite number");
    let run = |bin_name: &str, args: &[&str]| {
        let out = Command::new(bin(bin_name))
            .args(args)
            .output()
            .expect("run the binary");
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let good = scenario_path(SCENARIO).display().to_string();
    // Node 1 hears 17 followers and the leader: more sources than an agent handles.
    let wide_edges = format!(
        "graph.edges=[{}]",
        (2..=18)
            .map(|j| format!("{{from={j},to=1}}"))
            .collect::<Vec<_>>()
            .join(",")
    );
    let wide_pins = format!(
        "graph.pins=[{}]",
        (1..=18)
            .map(|j| format!("{{node={j}}}"))
            .collect::<Vec<_>>()
            .join(",")
    );
    let wide = [
        "--set",
        "graph.nodes=18",
        "--set",
        wide_edges.as_str(),
        "--set",
        wide_pins.as_str(),
    ];
    let wide_agent: Vec<&str> = ["--scenario", good.as_str(), "--node", "1"]
        .into_iter()
        .chain(wide)
        .collect();
    let wide_launch: Vec<&str> = ["launch", good.as_str()].into_iter().chain(wide).collect();
    for (bin_name, args, expected) in [
        ("agent", wide_agent, "follower 1 hears 18 sources"),
        ("coop", wide_launch, "follower 1 hears 18 sources"),
        (
            "agent",
            vec![
                "--scenario",
                &good,
                "--node",
                "1",
                "--wait-timeout-s",
                "inf",
            ],
            "--wait-timeout-s",
        ),
        (
            "leader",
            vec!["--scenario", &good, "--rt-priority", "100"],
            "--rt-priority",
        ),
        (
            "leader",
            vec!["--scenario", &good, "--start-delay-ms", "99999999999999"],
            "--start-delay-ms",
        ),
        ("coop", vec!["sim", &f], want.as_str()),
        ("coop", vec!["launch", &f], want.as_str()),
        (
            "agent",
            vec!["--scenario", &f, "--node", "1"],
            want.as_str(),
        ),
        ("leader", vec!["--scenario", &f], want.as_str()),
        ("agent", vec!["--scenario", &good], "--node <NODE>"),
        (
            "agent",
            vec!["--scenario", &good, "--node", "x"],
            "invalid value 'x' for '--node <NODE>'",
        ),
        (
            "agent",
            vec!["--scenario", &good, "--node", "9"],
            "--node 9 is not a follower",
        ),
        (
            "agent",
            vec!["--scenario", &good, "--node", "1", "--sleep", "nap"],
            "--sleep",
        ),
        (
            "leader",
            vec!["--scenario", &good, "--rt-priority", "high"],
            "--rt-priority",
        ),
        (
            "leader",
            vec!["--scenario", &good, "--cpu-latency-us=soon"],
            "--cpu-latency-us",
        ),
        (
            "agent",
            vec![
                "--scenario",
                &good,
                "--node",
                "2",
                "--congestion",
                "sometimes",
            ],
            "invalid value 'sometimes' for '--congestion <CONGESTION>'",
        ),
        (
            "leader",
            vec!["--scenario", &good, "--fault-slow-step-every", "0"],
            "--fault-slow-step-every",
        ),
        ("leader", vec!["--scenario", &good, "--bogus"], "--bogus"),
        (
            "leader",
            vec!["--scenario", "/nonexistent.toml"],
            "/nonexistent.toml: cannot read the scenario",
        ),
    ] {
        let (code, stderr) = run(bin_name, &args);
        eprintln!(
            "{bin_name} {args:?}: exit {code:?}: {}",
            stderr.lines().next().unwrap_or("")
        );
        assert_eq!(code, Some(2), "{bin_name} {args:?}: {stderr}");
        assert!(stderr.contains(expected), "{bin_name} {args:?}: {stderr}");
        assert!(
            !stderr.contains("panicked"),
            "{bin_name} {args:?}: {stderr}"
        );
    }
}

/// A second signal while the first is being handled ends a process at once, with exit
/// status 128 + signal (130 for SIGINT), for a user who will not wait.
#[test]
fn a_second_signal_ends_a_process_at_once() {
    let dir = RunDir::new("second-signal");
    let agent = waiting_agent(&dir);
    // Two pending SIGINTs merge into one: the second must come once the first is handled
    // (the waiting agent then needs up to 200 ms to stop on its own).
    send_signal(agent.pid(), libc::SIGINT);
    std::thread::sleep(Duration::from_millis(50));
    send_signal(agent.pid(), libc::SIGINT);
    let out = agent.wait(Duration::from_secs(10));
    assert_eq!(out.status.code(), Some(130), "{}", out.text());
}
