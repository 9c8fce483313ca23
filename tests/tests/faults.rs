//! Issue 3 acceptance: faults with real processes. A killed agent stops the run with a
//! message naming it; an agent whose neighbour never comes gives up with a message naming
//! it; a signal to the launcher stops every process cleanly. Nothing is left running.

use coop_tests::{
    agent_pid, assert_files_complete, assert_nothing_left, bin, coop_launch, read_report,
    repo_root, scenario_path, send_group_signal, send_signal, serial, spawn,
    wait_for_scenario_time, RunDir,
};
use runtime::process::Ended;
use runtime::record::ProcessRole;
use std::process::Command;
use std::time::Duration;

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";

#[test]
fn a_killed_agent_stops_the_run_naming_it() {
    let _serial = serial();
    let dir = RunDir::new("kill-agent");
    let launch = coop_launch(SCENARIO, 20.0, &dir, &[]);
    wait_for_scenario_time(&dir, NAME, 3, 0.5, Duration::from_secs(30));
    let pid = agent_pid(&dir, 3).expect("agent 3 is running");
    send_signal(pid, libc::SIGKILL);
    let out = launch.wait(Duration::from_secs(60));
    assert!(
        !out.status.success(),
        "the launcher must fail when an agent dies:\n{}",
        out.text()
    );
    assert!(
        out.stderr.contains("agent 3 died with signal 9 (SIGKILL)"),
        "{}",
        out.text()
    );
    // Every other process was stopped by the launcher and ended on the signal, cleanly.
    let others = [1, 2, 4, 5].map(|i| (format!("agent {i}"), format!("agent {i}: signal at t =")));
    for (label, line) in
        std::iter::once(("leader".to_string(), "leader: signal at t =".to_string())).chain(others)
    {
        assert!(
            out.stdout.contains(&format!("[{label}] {line}")),
            "{label} did not end cleanly:\n{}",
            out.text()
        );
        assert!(
            out.stderr
                .contains(&format!("coop launch: {label} ended with exit status 0")),
            "{}",
            out.text()
        );
    }
    for i in [1, 2, 4, 5] {
        assert_eq!(
            read_report(dir.path(), ProcessRole::Agent, i).ended,
            Ended::Signal,
            "agent {i}"
        );
    }
    assert_nothing_left(&dir);
}

#[test]
fn an_agent_alone_gives_up_naming_the_missing_neighbour() {
    let _serial = serial();
    let dir = RunDir::new("alone");
    let ep = runtime::transport::session::free_loopback_endpoint().expect("free port");
    // Agent 2 listens to agent 1 and is heard by agents 3 and 4; nobody else runs.
    let mut cmd = Command::new(bin("agent"));
    cmd.current_dir(repo_root())
        .arg("--scenario")
        .arg(scenario_path(SCENARIO))
        .args([
            "--node",
            "2",
            "--listen",
            &ep,
            "--wait-timeout-s",
            "2",
            "--rt-priority",
            "0",
            "--out",
            &dir.arg(),
        ]);
    let out = spawn(cmd, Some(&dir)).wait(Duration::from_secs(30));
    assert!(!out.status.success(), "{}", out.text());
    assert!(
        out.stderr.contains("node(s) [1, 3, 4] not alive after 2s"),
        "the error must name nodes 1, 3 and 4:\n{}",
        out.text()
    );
    assert_nothing_left(&dir);
}

/// SIGTERM to the launcher, then Ctrl-C as a terminal sends it (SIGINT to the launcher's
/// whole process group): every process stops cleanly, with its report and complete file.
/// (The children once shared the launcher's group, so Ctrl-C reached them too, and the
/// launcher's SIGTERM after it made them exit at once, as on a second signal.)
#[test]
fn sigterm_to_the_launcher_stops_every_process_cleanly() {
    let _serial = serial();
    for ctrl_c in [false, true] {
        stopped_cleanly(ctrl_c);
    }
}

fn stopped_cleanly(ctrl_c: bool) {
    let dir = RunDir::new(if ctrl_c { "ctrl-c" } else { "sigterm" });
    let launch = coop_launch(SCENARIO, 20.0, &dir, &[]);
    wait_for_scenario_time(&dir, NAME, 1, 0.5, Duration::from_secs(30));
    if ctrl_c {
        send_group_signal(launch.pid(), libc::SIGINT);
    } else {
        send_signal(launch.pid(), libc::SIGTERM);
    }
    let out = launch.wait(Duration::from_secs(60));
    // The launcher exits 0 only when every child did (a child's failure is an error).
    assert!(out.status.success(), "{}", out.text());
    assert!(
        out.stdout
            .contains("coop launch: stopped by signal; every process ended cleanly"),
        "{}",
        out.text()
    );
    assert!(!out.stderr.contains("died with"), "{}", out.text());
    assert!(
        out.stdout.contains("[leader] leader: signal at t ="),
        "{}",
        out.text()
    );
    for i in 1..=5u32 {
        assert!(
            out.stdout
                .contains(&format!("[agent {i}] agent {i}: signal at t =")),
            "{}",
            out.text()
        );
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        assert_eq!(r.ended, Ended::Signal, "agent {i}");
        assert!(
            r.t_end_s > 0.0 && r.t_end_s < 20.0,
            "agent {i}: t_end {}",
            r.t_end_s
        );
    }
    assert_eq!(
        read_report(dir.path(), ProcessRole::Leader, 0).ended,
        Ended::Signal
    );
    assert_files_complete(&dir, 6);
    assert_nothing_left(&dir);
}

/// `--restart on-failure` does not restart a child that refused its input (exit 2): it
/// would fail the same way each time. The launch fails at once, naming it.
#[test]
fn a_child_that_refuses_its_input_is_not_restarted() {
    let _serial = serial();
    let dir = RunDir::new("bad-arg-restart");
    let out = coop_launch(
        SCENARIO,
        5.0,
        &dir,
        &["--restart", "on-failure", "--process-arg=--sleep=bogus"],
    )
    .wait(Duration::from_secs(60));
    assert!(!out.status.success(), "{}", out.text());
    assert!(
        out.stderr.contains("died with exit status 2"),
        "{}",
        out.text()
    );
    assert!(!out.stderr.contains("restarting it"), "{}", out.text());
}
