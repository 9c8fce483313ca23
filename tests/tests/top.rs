//! Issue 11, `coop top`: the dashboard, driven under tmux (a real terminal) during a real
//! run of ch5 started by hand (so that a killed agent does not stop the others), shows
//! every node alive at about the loop rate, and a SIGKILLed agent as gone.
//!
//! Needs tmux, so it is `#[ignore]`d in a plain `cargo test`: `tests/run` runs it when
//! tmux is installed, and otherwise prints it as SKIPPED.

use coop_tests::{
    bin, scenario_path, send_signal, serial, start_by_hand, wait_for, wait_for_scenario_time,
    RunDir,
};
use std::process::Command;
use std::time::{Duration, Instant};

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";

/// `tmux ARGS`, which must succeed; its stdout.
fn tmux(args: &[&str]) -> String {
    let out = Command::new("tmux").args(args).output().expect("run tmux");
    assert!(
        out.status.success(),
        "tmux {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A detached tmux session, killed when dropped.
struct Session(String);

impl Session {
    fn screen(&self) -> String {
        tmux(&["capture-pane", "-p", "-t", &self.0])
    }

    fn is_running(&self) -> bool {
        Command::new("tmux")
            .args(["has-session", "-t", &self.0])
            .output()
            .is_ok_and(|o| o.status.success())
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["kill-session", "-t", &self.0])
            .output();
    }
}

/// The dashboard row of `label` (`leader`, `agent 3`): its cells.
fn row(screen: &str, label: &str) -> Option<Vec<String>> {
    screen.lines().find_map(|l| {
        let l = l.trim_matches(|c: char| c == '│' || c.is_whitespace());
        let rest = l.strip_prefix(label)?.trim_start();
        Some(rest.split_whitespace().map(str::to_owned).collect())
    })
}

/// Measured (2 cores, test build): every node at 993 to 998 Hz; agent 3 shown gone 0.1 to
/// 0.3 s after its SIGKILL (the token's deletion takes milliseconds on loopback; the
/// screen refreshes every 0.25 s).
#[test]
#[ignore = "needs tmux: tests/run runs it where tmux is installed"]
fn coop_top_shows_every_node_and_a_killed_agent_as_gone() {
    let _serial = serial();
    let dir = RunDir::new("top");
    let endpoint = runtime::transport::session::free_loopback_endpoint().unwrap();
    let mut procs = start_by_hand((SCENARIO, 5), &dir, 12.0, |i| {
        let flag = if i == 0 { "--listen" } else { "--connect" };
        vec![flag.into(), endpoint.clone().into()]
    });
    wait_for_scenario_time(&dir, NAME, 1, 0.5, Duration::from_secs(40));

    let session = Session(format!("coop-top-{}", std::process::id()));
    let top = format!(
        "{} top {} --connect {endpoint}",
        bin("coop").display(),
        scenario_path(SCENARIO).display()
    );
    tmux(&[
        "new-session",
        "-d",
        "-s",
        &session.0,
        "-x",
        "200",
        "-y",
        "16",
        &top,
    ]);
    let labels = [
        "leader", "agent 1", "agent 2", "agent 3", "agent 4", "agent 5",
    ];
    // Every node alive at about 1 kHz (the rate needs two publications, 1 s apart).
    let screen = wait_for(
        "every node alive at about 1 kHz on coop top",
        Duration::from_secs(15),
        || {
            let screen = session.screen();
            labels
                .iter()
                .all(|l| {
                    row(&screen, l).is_some_and(|cells| {
                        let rate: f64 = cells.get(2).and_then(|r| r.parse().ok()).unwrap_or(0.0);
                        // An agent's incoming edges, `source:age ms/lost`: each live, its
                        // sample about a period old.
                        let edges = cells.iter().filter_map(|c| {
                            let (_, rest) = c.split_once(':')?;
                            rest.split_once('/')?.0.parse::<f64>().ok()
                        });
                        let fresh = edges.clone().all(|age| age < 50.0);
                        let edged = *l == "leader" || edges.count() > 0;
                        cells[0] == "alive" && (900.0..=1100.0).contains(&rate) && fresh && edged
                    })
                })
                .then_some(screen)
        },
    );
    eprintln!("{screen}");

    let agent3 = procs.remove(3);
    let killed = Instant::now();
    send_signal(agent3.pid(), libc::SIGKILL);
    let screen = wait_for("agent 3 shown gone", Duration::from_secs(5), || {
        let screen = session.screen();
        row(&screen, "agent 3")
            .is_some_and(|c| c[0] == "gone")
            .then_some(screen)
    });
    eprintln!(
        "agent 3 shown gone {:.2} s after SIGKILL\n{screen}",
        killed.elapsed().as_secs_f64()
    );
    for l in ["leader", "agent 1", "agent 5"] {
        assert_eq!(row(&screen, l).expect(l)[0], "alive", "{l}:\n{screen}");
    }
    let _ = agent3.wait(Duration::from_secs(5));

    tmux(&["send-keys", "-t", &session.0, "q"]);
    wait_for("coop top to quit on q", Duration::from_secs(5), || {
        (!session.is_running()).then_some(())
    });
    for p in procs {
        let out = p.wait(Duration::from_secs(60));
        assert!(out.status.success(), "{}", out.text());
    }
}
