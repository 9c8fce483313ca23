//! Issue 9, several hosts: the leader and each agent in its own network namespace (its
//! own network stack, as on its own machine), joined by veth pairs to a bridge where
//! `coop router` listens; every process is a Zenoh client of the router (a stock Zenoh
//! JSON5 file given with `--zenoh-config`), so all traffic goes through it. Then one
//! agent's link goes down for 3 s and up again.
//!
//! Needs root (network namespaces, veth, bridges), so it is `#[ignore]`d in a plain
//! `cargo test`: `tests/run` runs it when it can create a namespace, and otherwise prints
//! it as SKIPPED with the reason.

use coop_tests::{
    bin, read_report, repo_root, scenario_path, serial, spawn, wait_for_scenario_time, RunDir,
    Spawned,
};
use runtime::process::{Ended, ProcessReport};
use runtime::record::{topics, Decoded, ProcessRole, Recording};
use std::process::Command;
use std::time::{Duration, Instant};

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";

/// Namespaces `0..n` (0 for the leader), each with a veth pair whose host end is on one
/// bridge; removed when dropped.
struct Hosts {
    id: u32,
    n: usize,
    subnet: String,
}

/// Runs `ip ARGS`, returning stderr on failure.
fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Hosts {
    fn create(n: usize) -> Result<Hosts, String> {
        let id = std::process::id() % 10_000;
        let subnet = format!("10.{}.0", 200 + id % 50);
        let hosts = Hosts { id, n, subnet };
        let bridge = hosts.bridge();
        ip(&["link", "add", &bridge, "type", "bridge"])?;
        ip(&[
            "addr",
            "add",
            &format!("{}/24", hosts.router_ip()),
            "dev",
            &bridge,
        ])?;
        ip(&["link", "set", &bridge, "up"])?;
        for k in 0..n {
            let (ns, host_end, ns_end) = (hosts.ns(k), hosts.host_end(k), format!("vn{k}x{id}"));
            ip(&["netns", "add", &ns])?;
            ip(&[
                "link", "add", &host_end, "type", "veth", "peer", "name", &ns_end,
            ])?;
            ip(&["link", "set", &ns_end, "netns", &ns])?;
            let addr = format!("{}.{}/24", hosts.subnet, 10 + k);
            ip(&["-n", &ns, "addr", "add", &addr, "dev", &ns_end])?;
            ip(&["-n", &ns, "link", "set", &ns_end, "up"])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
            ip(&["link", "set", &host_end, "master", &bridge])?;
            ip(&["link", "set", &host_end, "up"])?;
        }
        Ok(hosts)
    }

    fn bridge(&self) -> String {
        format!("cbr{}", self.id)
    }

    fn ns(&self, k: usize) -> String {
        format!("coop{}-{k}", self.id)
    }

    fn host_end(&self, k: usize) -> String {
        format!("vh{k}x{}", self.id)
    }

    fn router_ip(&self) -> String {
        format!("{}.1", self.subnet)
    }

    /// `ip netns exec <ns k> <program>`.
    fn command(&self, k: usize, program: &std::path::Path) -> Command {
        let mut c = Command::new("ip");
        c.current_dir(repo_root())
            .args(["netns", "exec", &self.ns(k)])
            .arg(program);
        c
    }

    /// Takes host `k`'s link down or up (its end on the bridge).
    fn set_link(&self, k: usize, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&["link", "set", &self.host_end(k), state]).expect("set the link");
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for k in 0..self.n {
            let _ = ip(&["netns", "del", &self.ns(k)]);
        }
        let _ = ip(&["link", "del", &self.bridge()]);
    }
}

/// The log times (ns) at which agent `node` used a sample from `source` (fate `delivered`).
fn used_times(dir: &RunDir, node: u32, source: u32) -> Vec<u64> {
    let rec = Recording::read(dir.join(&format!("agent-{node}.mcap"))).expect("read the MCAP");
    rec.messages_on(&topics::rx_events(NAME, node))
        .filter_map(|m| match m.decode() {
            Ok(Decoded::RxEvent(e)) if e.source == source && e.fate_name == "delivered" => {
                Some(m.log_time)
            }
            _ => None,
        })
        .collect()
}

/// ch5 over six network namespaces and `coop router`; agent 3's link is down for 3 s at
/// about t = 3 s. Agent 3 then hears nobody (its in-neighbour is 2) and agents 1 and 5
/// do not hear it: with a 0.1 s link timeout they run on their live links, agent 3 warns
/// that it lost its path to the leader and holds, all stay bounded; once the link is
/// back, Zenoh carries the traffic again by itself and every edge is used again.
///
/// State puts use Zenoh's `Drop` congestion control (the default), so what the queues
/// toward the cut agent cannot take is dropped and counted, as sequence gaps (`missed`),
/// by the receivers; nothing else waits for it. Measured on an idle host, seven runs
/// (`--nocapture` prints these): link down 3.01 s; the longest pause in samples used 3.15
/// to 3.27 s on 3 -> 1, 3 -> 5 and 2 -> 3 (the samples flow again when TCP retransmits
/// after the link is back); at most 19 ms on the edges that do not touch agent 3; 2413 to
/// 3113 samples missed per cut edge; agent 3 3073 to 3110 steps without a path. With
/// `--congestion block` (five runs) the router held up agent 2's samples to agent 4 too
/// while its queue to agent 3 was full (2 -> 4 paused 3.3 to 3.7 s) and delivered the
/// backlog, each sample older than the link timeout and none missed, before anything new
/// (2 -> 3 paused 3.4 to 3.9 s; agent 3 3272 to 3739 steps without a path, and up to 8011
/// on a host that stole 100 ms per second): both checks below fail then. The bounds leave
/// room for a starved host and for one more TCP back-off (its retransmission timer
/// doubles: 3.2 s more), and the run lasts 18 s so that every edge is seen used again.
#[test]
#[ignore = "needs root and network namespaces: tests/run runs it where it can"]
fn a_run_across_network_namespaces_survives_a_link_cut() {
    let _serial = serial();
    let hosts = Hosts::create(6)
        .unwrap_or_else(|e| panic!("cannot make network namespaces (needs root): {e}"));
    let dir = RunDir::new("netns");
    let router_ep = format!("tcp/{}:7447", hosts.router_ip());
    let mut router = Command::new(bin("coop"));
    router.args(["router", "--listen", &router_ep]);
    let router = spawn(router, None);
    // A Zenoh client that finds no router at start fails: wait until it listens.
    let addr: std::net::SocketAddr = format!("{}:7447", hosts.router_ip()).parse().unwrap();
    coop_tests::wait_for("coop router to listen", Duration::from_secs(10), || {
        std::net::TcpStream::connect_timeout(&addr, Duration::from_millis(100)).ok()
    });
    let config = dir.join("client.json5");
    std::fs::write(
        &config,
        format!(
            "{{ mode: \"client\", connect: {{ endpoints: [\"{router_ep}\"] }}, \
             scouting: {{ multicast: {{ enabled: false }} }}, \
             transport: {{ link: {{ tx: {{ queue: {{ size: {{ real_time: 16 }} }} }} }} }} }}"
        ),
    )
    .unwrap();
    let common = |c: &mut Command| {
        c.arg("--scenario")
            .arg(scenario_path(SCENARIO))
            .args([
                "--set",
                "time.duration_s=18",
                "--set",
                "robustness.link_timeout_s=0.1",
            ])
            .arg("--zenoh-config")
            .arg(&config)
            .args(["--rt-priority", "0", "--out", &dir.arg()]);
    };
    let mut procs: Vec<(String, Spawned)> = Vec::new();
    let mut leader = hosts.command(0, &bin("leader"));
    common(&mut leader);
    procs.push(("leader".into(), spawn(leader, Some(&dir))));
    for i in 1..=5usize {
        let mut agent = hosts.command(i, &bin("agent"));
        common(&mut agent);
        agent.args(["--node", &i.to_string()]);
        procs.push((format!("agent {i}"), spawn(agent, Some(&dir))));
    }
    wait_for_scenario_time(&dir, NAME, 3, 3.0, Duration::from_secs(40));
    let cut_at = Instant::now();
    hosts.set_link(3, false);
    std::thread::sleep(Duration::from_secs(3));
    hosts.set_link(3, true);
    let cut_s = cut_at.elapsed().as_secs_f64();
    for (label, p) in procs {
        let out = p.wait(Duration::from_secs(60));
        assert!(out.status.success(), "{label}:\n{}", out.text());
    }
    coop_tests::send_signal(router.pid(), libc::SIGTERM);
    let router_out = router.wait(Duration::from_secs(10));
    assert!(router_out.status.success(), "{}", router_out.text());

    let reports: Vec<ProcessReport> = (1..=5u32)
        .map(|i| read_report(dir.path(), ProcessRole::Agent, i))
        .collect();
    for (r, i) in reports.iter().zip(1u32..) {
        let s = r.summary.as_ref().expect("summary");
        let path = r.leader_path.expect("leader path");
        eprintln!(
            "agent {i}: {:?}, tail max {:.3} rad, {} steps without a leader path",
            r.ended, s.tracking_error_max_tail, path.steps_without_leader_path
        );
        assert_eq!(r.ended, Ended::Completed, "agent {i}");
        assert!(s.tracking_error_max_tail < 5.0, "agent {i} bounded: {s:?}");
        if i == 3 {
            // Lost with the cut, got back after it; counted more than once if the link
            // flaps as TCP resumes.
            assert!(
                (1..=4).contains(&path.leader_path_lost)
                    && (2500..=7500).contains(&path.steps_without_leader_path),
                "agent 3 lost its path with the cut, and got it back: {path:?}"
            );
        }
    }
    // Both sides of the cut: the longest pause in the samples used across it (the cut and
    // TCP's back-off, see above), use again after it, and the samples dropped meanwhile
    // counted as missed by their receiver.
    for (node, source) in [(1u32, 3u32), (5, 3), (3, 2)] {
        let used = used_times(&dir, node, source);
        let gap_s = longest_pause_s(&used);
        let last = *used.last().expect("used samples");
        let after = used
            .iter()
            .filter(|&&t| t > used[0] + 8_000_000_000)
            .count();
        let missed = missed(&reports[node as usize - 1], source);
        eprintln!(
            "edge {source}->{node}: longest pause {gap_s:.3} s (link down {cut_s:.3} s), \
             {after} samples used from 8 s on, {missed} missed"
        );
        assert!(
            (2.5..=cut_s + 4.5).contains(&gap_s),
            "edge {source}->{node}: {gap_s} s"
        );
        assert!(
            after > 1000 && last > used[0],
            "edge {source}->{node} used again"
        );
        assert!(
            missed >= 1000,
            "edge {source}->{node}: the samples of the cut counted as missed: {missed}"
        );
    }
    // The edges that do not touch agent 3 run on through the cut: none waits for agent 3's
    // queues (as with `Block`, where 2 -> 4 paused as long as the cut).
    for (node, source) in [(1u32, 0u32), (4, 0), (2, 1), (4, 2), (5, 4)] {
        let used = used_times(&dir, node, source);
        let gap_s = longest_pause_s(&used);
        eprintln!(
            "edge {source}->{node}: longest pause {gap_s:.3} s, {} samples used",
            used.len()
        );
        assert!(
            gap_s < 1.0 && used.len() > 10_000,
            "edge {source}->{node} held up by the cut: {gap_s} s, {} used",
            used.len()
        );
    }
}

/// The longest interval between successive log times (ns), s.
fn longest_pause_s(times: &[u64]) -> f64 {
    times
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64 * 1e-9)
        .fold(0.0, f64::max)
}

/// The samples agent report `r` counts as missed (sequence gaps) on its edge from `source`.
fn missed(r: &ProcessReport, source: u32) -> u64 {
    r.edges
        .iter()
        .find(|e| e.source == source)
        .unwrap_or_else(|| panic!("agent {}'s report has no edge from {source}", r.node))
        .missed
}
