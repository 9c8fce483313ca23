//! Issue 9, security: a run on the secured network `deploy/secure/make-network.sh` makes
//! (QUIC, which is TLS 1.3, with mutual authentication by certificates of the run's CA,
//! and the router's access-control list by certificate common name). A process without a
//! valid certificate cannot join; an authenticated node cannot put on another node's
//! key; the run itself works through it as on the default network.

use coop_tests::{
    assert_edge_accounted, bin, read_report, repo_root, serial, spawn, start_by_hand, wait_for,
    wait_for_scenario_time, RunDir,
};
use runtime::process::Ended;
use runtime::record::ProcessRole;
use runtime::transport::session::{self, TransportConfig};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use zenoh::Wait;

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";
const AGENTS: u32 = 5;

/// Runs the network script: certificates and configs for the leader and `AGENTS` agents in
/// `dir`, the router on `quic/127.0.0.1:<port>`.
fn make_network(dir: &Path, port: u16) {
    let out = Command::new("bash")
        .arg(repo_root().join("deploy/secure/make-network.sh"))
        .arg(dir)
        .arg(AGENTS.to_string())
        .args(["127.0.0.1", &port.to_string()])
        .output()
        .expect("run deploy/secure/make-network.sh (needs bash and openssl)");
    assert!(
        out.status.success(),
        "make-network.sh failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Opens a Zenoh session with the config file `path` (an error if it cannot join).
fn join(path: &Path) -> Result<zenoh::Session, String> {
    session::open(&TransportConfig::File(path.to_owned())).map_err(|e| e.to_string())
}

/// `node`'s config in `net`, rewritten by `edit` into `dir/name`.
fn edited_config(
    net: &Path,
    node: u32,
    dir: &RunDir,
    name: &str,
    edit: impl Fn(&str) -> String,
) -> PathBuf {
    let text = std::fs::read_to_string(net.join(format!("node-{node}.json5"))).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, edit(&text)).unwrap();
    path
}

/// Through `coop router` with the secured config: a client whose certificate another CA
/// signed, and one with no certificate, are refused at connection; the run completes with
/// every sample delivered. A rogue that holds node 2's genuine certificate puts garbage on
/// node 3's state key (refused by the router's access-control list: agents 1 and 5, which
/// hear node 3, record nothing of it) and on its own key (allowed: agents 3 and 4, which
/// hear node 2, refuse it as malformed, which shows the rogue's puts do get through where the
/// list allows). Measured (2 cores, test build): 5 944 to 5 956 samples accepted per edge
/// of 5 945 to 5 957 published in 6 s; of the rogue's 452 puts on each key, none at agents
/// 1 and 5 and 452 refused at agents 3 and 4 (with the list disabled, 415 reach agent 1
/// and the test fails).
#[test]
fn the_secured_network_keeps_out_strangers_and_keeps_nodes_to_their_own_keys() {
    let _serial = serial();
    let dir = RunDir::new("secure");
    let port: u16 = session::free_loopback_endpoint()
        .unwrap()
        .rsplit(':')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let net = dir.join("net");
    make_network(&net, port);
    // Another CA's network, for a client with a certificate the router does not trust.
    let stranger = dir.join("stranger");
    make_network(&stranger, port);

    let mut router = Command::new(bin("coop"));
    router
        .args(["router", "--zenoh-config"])
        .arg(net.join("router.json5"));
    let router = spawn(router, None);
    // Node 2's genuine certificate: the rogue insider (and the sign that the router is up).
    let rogue = wait_for(
        "the router to accept node 2",
        Duration::from_secs(20),
        || join(&net.join("node-2.json5")).ok(),
    );

    let foreign = join(&stranger.join("node-1.json5"));
    assert!(foreign.is_err(), "a certificate of another CA was let in");
    eprintln!("another CA's certificate: {}", foreign.err().unwrap());
    let bare = edited_config(&net, 1, &dir, "no-cert.json5", |t| {
        t.lines()
            .filter(|l| !l.contains("connect_certificate") && !l.contains("connect_private_key"))
            .collect::<Vec<_>>()
            .join("\n")
    });
    let anonymous = join(&bare);
    assert!(
        anonymous.is_err(),
        "a client without a certificate was let in"
    );
    eprintln!("no certificate: {}", anonymous.err().unwrap());

    let duration_s = 6.0;
    let procs = start_by_hand((SCENARIO, AGENTS), &dir, duration_s, |i| {
        let config = net.join(format!("node-{i}.json5"));
        vec!["--zenoh-config".into(), config.into()]
    });
    wait_for_scenario_time(&dir, NAME, 1, 1.0, Duration::from_secs(40));
    let (others, own) = (
        format!("coop/{NAME}/3/state"),
        format!("coop/{NAME}/2/state"),
    );
    let start = Instant::now();
    let mut puts = 0u32;
    while start.elapsed() < Duration::from_secs(1) {
        for key in [&others, &own] {
            rogue
                .put(key, b"forged".to_vec())
                .wait()
                .expect("rogue put");
        }
        puts += 1;
        std::thread::sleep(Duration::from_millis(2));
    }
    rogue.close().wait().expect("close the rogue");
    for (i, p) in procs.into_iter().enumerate() {
        let out = p.wait(Duration::from_secs(60));
        assert!(out.status.success(), "node {i}:\n{}", out.text());
    }
    coop_tests::send_signal(router.pid(), libc::SIGTERM);
    let router_out = router.wait(Duration::from_secs(10));
    assert!(
        router_out.status.success(),
        "router:\n{}",
        router_out.text()
    );

    let published = |i: u32| {
        let role = if i == 0 {
            ProcessRole::Leader
        } else {
            ProcessRole::Agent
        };
        read_report(dir.path(), role, i).published
    };
    eprintln!("the rogue put {puts} times on each key");
    for i in 1..=AGENTS {
        let r = read_report(dir.path(), ProcessRole::Agent, i);
        assert_eq!(r.ended, Ended::Completed, "agent {i}");
        let s = r.summary.as_ref().expect("summary");
        assert!(s.tracking_error_max_tail < 5.0, "agent {i} bounded: {s:?}");
        for e in &r.edges {
            let rejected: u64 = e.rejected.values().sum();
            eprintln!(
                "agent {i} from {}: received {}, accepted {} ({} missed) of {} published, rejected {:?}",
                e.source,
                e.received,
                e.accepted,
                e.missed,
                published(e.source),
                e.rejected
            );
            assert_edge_accounted(e, &format!("agent {i}, edge from {}", e.source));
            // The run's own traffic gets through: all but what was sent before this
            // agent subscribed or after it stopped, and what a full queue of the router
            // dropped (state puts `Drop`), which the agent counts as missed.
            assert!(
                e.accepted + e.missed + 200 >= published(e.source)
                    && e.missed * 20 <= published(e.source),
                "agent {i} from {}: {} accepted and {} missed of {}",
                e.source,
                e.accepted,
                e.missed,
                published(e.source)
            );
            if e.source == 3 {
                assert_eq!(
                    rejected, 0,
                    "agent {i}: the rogue's puts on node 3's key arrived"
                );
            }
            if e.source == 2 {
                // Measured: every one (README, 452 of 452); a put the router's full
                // queue dropped would not arrive to be refused.
                let malformed = e.rejected.get("malformed").copied().unwrap_or(0);
                assert!(
                    malformed * 10 >= u64::from(puts) * 9 && malformed <= u64::from(puts),
                    "agent {i}: {malformed} of the rogue's {puts} puts on its own key refused"
                );
            }
        }
    }
    // Agents that hear the victim, and one that hears the rogue's own key.
    let hears = |i: u32, source: u32| {
        read_report(dir.path(), ProcessRole::Agent, i)
            .edges
            .iter()
            .any(|e| e.source == source)
    };
    assert!(
        hears(1, 3) && hears(5, 3) && hears(3, 2),
        "ch5's digraph changed"
    );
}
