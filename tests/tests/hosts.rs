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
use runtime::process::Ended;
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
/// Measured: link down 3.02 s; the longest pause in samples used was 3.3 to 4.6 s on
/// 3 -> 1 and 3 -> 5 and 3.8 to 5.8 s on 2 -> 3 on an idle host, 8.5 s on 2 -> 3 in a run
/// whose host stole up to 100 ms per second. A pause is the cut, TCP's retransmission
/// back-off after it (the samples arrived again 3.2 s after the cut began in that run),
/// then the drain of what the path held for the cut agent (the router's queues and the
/// TCP buffers): Zenoh is reliable and `Block`s, so every sample of the outage arrives,
/// in order, each older than the link timeout and so superseded unused, until the
/// backlog is through (5.3 s of it in that run, the drain starved with the rest of the
/// host). Agent 3 spent 3625 to 6697 steps without a path in twelve idle runs and 8011
/// in that one, the loss counted one to four times (the link flaps as the drain catches
/// up); tail max errors 0.53 to 1.71 rad. The bounds leave room for a starved drain, and
/// the run lasts 18 s so that every edge is still seen used again after one.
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
             scouting: {{ multicast: {{ enabled: false }} }} }}"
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

    for i in 1..=5u32 {
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        let s = r.summary.as_ref().expect("summary");
        let path = r.leader_path.expect("leader path");
        eprintln!(
            "agent {i}: {:?}, tail max {:.3} rad, {} steps without a leader path",
            r.ended, s.tracking_error_max_tail, path.steps_without_leader_path
        );
        assert_eq!(r.ended, Ended::Completed, "agent {i}");
        assert!(s.tracking_error_max_tail < 5.0, "agent {i} bounded: {s:?}");
        if i == 3 {
            // Lost with the cut; after it, as the drain of the backlog catches up, samples
            // younger than the link timeout can make the link look live for a moment before
            // older ones arrive again, so the loss may be counted a few times.
            assert!(
                (1..=10).contains(&path.leader_path_lost)
                    && (2500..=14000).contains(&path.steps_without_leader_path),
                "agent 3 lost its path with the cut, and got it back: {path:?}"
            );
        }
    }
    // Both sides of the cut: the longest pause in the samples used across it (the cut, TCP's
    // back-off and the backlog's drain, see above), and use again after it.
    for (node, source) in [(1u32, 3u32), (5, 3), (3, 2)] {
        let used = used_times(&dir, node, source);
        let gap_s = used
            .windows(2)
            .map(|w| (w[1] - w[0]) as f64 * 1e-9)
            .fold(0.0, f64::max);
        let last = *used.last().expect("used samples");
        let after = used
            .iter()
            .filter(|&&t| t > used[0] + 8_000_000_000)
            .count();
        eprintln!(
            "edge {source}->{node}: longest pause {gap_s:.3} s (link down {cut_s:.3} s), \
             {after} samples used from 8 s on"
        );
        assert!(
            (2.5..=cut_s + 10.0).contains(&gap_s),
            "edge {source}->{node}: {gap_s} s"
        );
        assert!(
            after > 1000 && last > used[0],
            "edge {source}->{node} used again"
        );
    }
}
