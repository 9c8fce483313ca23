//! Issue 3 acceptance: locality and validation of the receive path with real processes.
//!
//! Each agent hears only its in-neighbours (and the leader when pinned), and a foreign
//! publisher on the same Zenoh network is rejected without harming the run.

use common::sample::Sample;
use common::scenario::Scenario;
use common::wire::NodeState;
use coop_tests::{
    assert_edge_accounted, coop_launch, leader_endpoint, read_report, scenario_path, serial,
    wait_for, wait_for_scenario_time, RunDir,
};
use runtime::process::Ended;
use runtime::record::{Decoded, Direction, ProcessRole, Recording};
use runtime::transport::session::{self, TransportConfig};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;
use zenoh::Wait;

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";

/// Rejections (reason text prefix -> count) recorded in agent `node`'s file for `source`.
fn recorded_rejections(dir: &RunDir, node: u32, source: u32) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    let Ok(rec) = Recording::read(dir.join(&format!("agent-{node}.mcap"))) else {
        return out;
    };
    let topic = runtime::record::topics::rx_events(NAME, node);
    for m in rec.messages_on(&topic) {
        if let Ok(Decoded::RxEvent(e)) = m.decode() {
            if e.source == source && e.fate_name == "dropped_invalid" {
                let reason = e.reason.split(':').next().unwrap_or("").to_string();
                *out.entry(reason).or_insert(0) += 1;
            }
        }
    }
    out
}

#[test]
fn agents_hear_only_in_neighbours_and_reject_foreign_publishers() {
    let _serial = serial();
    let scenario = Scenario::load(&scenario_path(SCENARIO), &[]).expect("load the scenario");
    let graph = scenario.graph();
    let dir = RunDir::new("locality");
    let launch = coop_launch(SCENARIO, 6.0, &dir, &[]);

    // The rogue: its own Zenoh peer on the run's network.
    let ep = leader_endpoint(&dir);
    let rogue = session::open(&TransportConfig::Embedded {
        listen: vec![],
        connect: vec![ep],
    })
    .expect("open the rogue session");
    let key_in = format!("coop/{NAME}/3/state"); // in-neighbour of agent 1 (and of 5)
    let key_out = format!("coop/{NAME}/2/state"); // not an in-neighbour of agent 1 (of 3 and 4)
    let mut impostor = Sample::zeros(2, 2, 2);
    impostor.stamp_ns = 1;
    let claims_2 = NodeState::from_sample(&impostor).encode();
    let garbage = vec![0xde, 0xad, 0xbe, 0xef, 0x00, 0x01];
    wait_for_scenario_time(&dir, NAME, 1, 0.3, Duration::from_secs(30));
    // Put until both agents have recorded the rejections (the rogue's direct links to
    // them come up through gossip), at least 20 rounds; 3 garbage puts on the foreign key
    // per round against 1 on the in-neighbour's key, so a leak to agent 1 would show as
    // more `malformed` than the rogue sent on key 3.
    let (mut sent_mismatch, mut sent_garbage_in, mut rounds) = (0u64, 0u64, 0u32);
    wait_for(
        "agents 1 and 3 to record the rogue's samples as rejected",
        Duration::from_secs(4),
        || {
            rogue
                .put(&key_in, claims_2.clone())
                .wait()
                .expect("rogue put");
            rogue
                .put(&key_in, garbage.clone())
                .wait()
                .expect("rogue put");
            (sent_mismatch, sent_garbage_in) = (sent_mismatch + 1, sent_garbage_in + 1);
            for _ in 0..3 {
                rogue
                    .put(&key_out, garbage.clone())
                    .wait()
                    .expect("rogue put");
            }
            rounds += 1;
            let r1 = recorded_rejections(&dir, 1, 3);
            let r3 = recorded_rejections(&dir, 3, 2);
            (rounds >= 20
                && r1.contains_key("node_id_mismatch")
                && r1.contains_key("malformed")
                && r3.contains_key("malformed"))
            .then_some(())
        },
    );
    rogue.close().wait().expect("close the rogue session");

    let out = launch.wait(Duration::from_secs(90));
    assert!(
        out.status.success(),
        "the run did not survive the rogue:\n{}",
        out.text()
    );

    coop_tests::assert_loops_never_allocated(dir.path(), graph.n() as u32);
    for i in 1..=graph.n() as u32 {
        let report = read_report(dir.path(), ProcessRole::Agent, i);
        assert_eq!(report.ended, Ended::Completed, "agent {i}");
        let mut expected: BTreeSet<u32> = graph.in_neighbours(i).iter().map(|&(j, _)| j).collect();
        if graph.pin(i) > 0.0 {
            expected.insert(0);
        }
        let sources: BTreeSet<u32> = report.edges.iter().map(|e| e.source).collect();
        assert_eq!(sources, expected, "agent {i}: sources it received from");
        for e in &report.edges {
            assert!(
                e.received > 0 && e.accepted > 0 && e.fates.used > 0,
                "agent {i}, edge from {}: {e:?}",
                e.source
            );
            assert_edge_accounted(e, &format!("agent {i}, edge from {}", e.source));
            let attacked =
                (e.source == 3 && (i == 1 || i == 5)) || (e.source == 2 && (i == 3 || i == 4));
            if !attacked {
                assert!(
                    e.rejected.is_empty(),
                    "agent {i}, edge from {}: {e:?}",
                    e.source
                );
            }
        }
        // The agent's record agrees: its received channels are exactly its sources' keys.
        let rec =
            Recording::read(dir.join(&format!("agent-{i}.mcap"))).expect("read the agent's file");
        let rx_topics: BTreeSet<String> = rec
            .channels
            .iter()
            .filter(|c| {
                c.metadata.get("direction").map(String::as_str) == Some(Direction::Rx.name())
            })
            .map(|c| c.topic.clone())
            .collect();
        // ... plus the leader's start announcement, which every agent records.
        let expected_topics: BTreeSet<String> = expected
            .iter()
            .map(|j| format!("coop/{NAME}/{j}/state"))
            .chain([format!("coop/{NAME}/start")])
            .collect();
        assert_eq!(
            rx_topics, expected_topics,
            "agent {i}: received channels in its MCAP file"
        );
    }

    // Agent 1 rejected the rogue's puts on its in-neighbour's key, and only those.
    let a1 = read_report(dir.path(), ProcessRole::Agent, 1);
    let edge3 = a1
        .edges
        .iter()
        .find(|e| e.source == 3)
        .expect("edge 3 -> 1");
    let count = |r: &str| edge3.rejected.get(r).copied().unwrap_or(0);
    assert!(
        (1..=sent_mismatch).contains(&count("node_id_mismatch")),
        "{edge3:?}, sent {sent_mismatch}"
    );
    assert!(
        (1..=sent_garbage_in).contains(&count("malformed")),
        "{edge3:?}, sent {sent_garbage_in} on key 3 and {} on key 2",
        3 * rounds
    );
    assert_eq!(edge3.rejected.len(), 2, "{edge3:?}");
    // The foreign key's puts did reach the network (agent 3 listens to node 2).
    let a3 = read_report(dir.path(), ProcessRole::Agent, 3);
    let edge2 = a3
        .edges
        .iter()
        .find(|e| e.source == 2)
        .expect("edge 2 -> 3");
    assert!(
        edge2
            .rejected
            .get("malformed")
            .is_some_and(|&n| n > 0 && n <= 3 * rounds as u64),
        "{edge2:?}"
    );
    eprintln!("rogue rounds {rounds}; agent 1 edge 3: {edge3:?}; agent 3 edge 2: {edge2:?}");
}
