//! Issue 4 acceptance: the MCAP files of a real run, read by an external reader and
//! accounted message by message; and the file of a SIGKILLed agent.

use common::scenario::Scenario;
use coop_tests::{
    agent_pid, check_loop_records, check_with_external_reader, control_steps, coop_analyze,
    coop_launch, mcap_files, scenario_path, send_signal, serial, wait_for_scenario_time, RunDir,
};
use runtime::record::{Decoded, Direction, ProcessRole, Recording};
use std::collections::{BTreeMap, HashMap};
use std::time::Duration;

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";

/// The `NodeState` messages on `topic` with channel direction `dir` in `rec`, as
/// `(seq, log_time ns)`.
fn states(rec: &Recording, topic: &str, dir: Direction) -> Vec<(u64, u64)> {
    rec.messages_on(topic)
        .filter(|m| m.channel.metadata.get("direction").map(String::as_str) == Some(dir.name()))
        .map(|m| match m.decode() {
            Ok(Decoded::NodeState(s)) => (s.seq, m.log_time),
            other => panic!("{topic}: not a NodeState: {other:?}"),
        })
        .collect()
}

#[test]
fn every_message_is_readable_externally_and_accounted_for() {
    let _serial = serial();
    let scenario = Scenario::load(&scenario_path(SCENARIO), &[]).expect("load the scenario");
    let graph = scenario.graph();
    let dir = RunDir::new("mcap");
    let out = coop_launch(SCENARIO, 3.0, &dir, &[]).wait(Duration::from_secs(90));
    assert!(out.status.success(), "coop launch failed:\n{}", out.text());

    let files = mcap_files(dir.path());
    assert_eq!(files.len(), 6, "leader + 5 agents: {files:?}");
    check_with_external_reader(&files);

    let rec: HashMap<u32, Recording> = (0..=5u32)
        .map(|i| {
            let f = if i == 0 {
                "leader-0.mcap".to_string()
            } else {
                format!("agent-{i}.mcap")
            };
            let r = Recording::read(dir.join(&f)).expect("read");
            assert!(r.is_complete(), "{f} was closed");
            (i, r)
        })
        .collect();

    // The leader records the start announcements it put, and each agent the one it
    // received: the same start.
    let start_of = |i: u32, dir: Direction| -> Vec<i64> {
        rec[&i]
            .messages_on(&format!("coop/{NAME}/start"))
            .filter(|m| m.channel.metadata.get("direction").map(String::as_str) == Some(dir.name()))
            .map(|m| match m.decode() {
                Ok(Decoded::StartAnnouncement(a)) => a.start.as_ns(),
                other => panic!("node {i}: not a StartAnnouncement: {other:?}"),
            })
            .collect()
    };
    let announced = start_of(0, Direction::Tx);
    assert!(!announced.is_empty(), "the leader recorded no announcement");
    assert!(
        announced.iter().all(|&s| s == announced[0]),
        "{announced:?}"
    );
    for i in 1..=5u32 {
        assert_eq!(start_of(i, Direction::Rx), [announced[0]], "agent {i}");
    }

    for i in 1..=5u32 {
        let steps = control_steps(&dir.join(&format!("agent-{i}.mcap")), NAME, i);
        let last_step_ns = steps
            .iter()
            .map(|s| s.0)
            .max()
            .expect("agent has control steps");
        let mut sources: Vec<u32> = graph.in_neighbours(i).iter().map(|&(j, _)| j).collect();
        if graph.pin(i) > 0.0 {
            sources.push(0);
        }
        let report = coop_tests::read_report(dir.path(), ProcessRole::Agent, i);
        let stats = coop_tests::final_loop_stats(&rec[&i], NAME, i);
        // Fates recorded by agent i, by (source, seq).
        let mut fates: HashMap<(u32, u64), Vec<String>> = HashMap::new();
        for m in rec[&i].messages_on(&runtime::record::topics::rx_events(NAME, i)) {
            let Ok(Decoded::RxEvent(e)) = m.decode() else {
                panic!("agent {i}: bad RxEvent")
            };
            fates
                .entry((e.source, e.seq))
                .or_default()
                .push(e.fate_name);
        }
        for j in sources {
            let topic = format!("coop/{NAME}/{j}/state");
            let sent = states(&rec[&j], &topic, Direction::Tx);
            let received = states(&rec[&i], &topic, Direction::Rx);
            let edge = report
                .edges
                .iter()
                .find(|e| e.source == j)
                .expect("edge in the report");
            // Its final LoopStats carries the transport's counts of the edge too: the same
            // numbers the report holds, written into the MCAP at the end (this checks that
            // they reach the record, not the counting itself, which the lines below do).
            let on_record = stats.edge(j).expect("edge in the final LoopStats");
            assert_eq!(
                (on_record.missed, on_record.refused, on_record.used),
                (edge.missed, edge.rejected.values().sum(), edge.fates.used),
                "{j}->{i}: final LoopStats against the report"
            );
            // The file records every sample the edge counted (and the report is written
            // while the subscription still runs, so the file may hold a few more).
            assert!(
                received.len() as u64 >= edge.received,
                "{j}->{i}: file {} < report {}",
                received.len(),
                edge.received
            );
            // Sent = received on loopback without netem, but for what a full Zenoh queue
            // dropped (state puts `Drop`; none in an idle run, a few when a stall outlasts
            // the queue): every sample sent before the receiver's last step arrived, once,
            // or is a gap the receiver counted as missed; the only others that may miss are
            // those still in flight when the receiver stopped listening.
            let rx_seqs: BTreeMap<u64, u64> = received.iter().map(|&(s, t)| (s, t)).collect();
            assert_eq!(
                rx_seqs.len(),
                received.len(),
                "{j}->{i}: a sample received twice"
            );
            let tx_seqs: BTreeMap<u64, u64> = sent.iter().map(|&(s, t)| (s, t)).collect();
            assert!(
                rx_seqs.keys().all(|s| tx_seqs.contains_key(s)),
                "{j}->{i}: received a seq never sent"
            );
            // (A sample dropped after the last one received leaves no gap to count: only
            // the sent-against-received comparison, `coop analyze`'s `lost`, shows it.)
            let last_rx = rx_seqs.keys().next_back().copied().unwrap_or(0);
            let missing: Vec<u64> = tx_seqs
                .iter()
                .filter(|(s, &t)| t < last_step_ns && !rx_seqs.contains_key(s))
                .map(|(s, _)| *s)
                .collect();
            let uncounted = missing.iter().filter(|&&s| s < last_rx).count() as u64;
            // Every received sample has its fate, exactly once: delivered (read by a step),
            // superseded (replaced before any step read it) or unused at the end of the run.
            let mut by_fate: BTreeMap<String, u64> = BTreeMap::new();
            let mut unaccounted = Vec::new();
            for (&seq, &t) in &rx_seqs {
                match fates.get(&(j, seq)).map(Vec::as_slice) {
                    Some([f]) => *by_fate.entry(f.clone()).or_insert(0) += 1,
                    Some(many) => panic!("{j}->{i} seq {seq}: several fates {many:?}"),
                    None => unaccounted.push((seq, t >= last_step_ns)),
                }
            }
            eprintln!(
                "{j}->{i}: sent {} received {} missing-before-end {missing:?} (missed {}) \
                 fates {by_fate:?} unaccounted {unaccounted:?}",
                sent.len(),
                received.len(),
                edge.missed
            );
            // What no gap can count is bounded by one real-time queue of the sender's link
            // (16 batches, one sample each: runtime's transport::session) dropped at the end.
            assert!(
                uncounted <= edge.missed && missing.len() as u64 <= edge.missed + 16,
                "{j}->{i}: sent but never received, and not counted as missed ({}): {missing:?}",
                edge.missed
            );
            assert!(
                edge.missed * 20 <= sent.len() as u64,
                "{j}->{i}: {} of {} samples missed",
                edge.missed,
                sent.len()
            );
            assert!(
                unaccounted.is_empty(),
                "{j}->{i}: received with no fate (seq, after the last step): {unaccounted:?}"
            );
            assert_eq!(
                by_fate.get("delivered").copied().unwrap_or(0),
                edge.fates.used,
                "{j}->{i}: delivered events vs used"
            );
        }
    }
}

/// SIGKILL on an agent: what its recorder had flushed before the kill survives and both
/// readers read it. How much of the last second is lost depends on when the writer thread
/// last ran, which is up to the machine's scheduler, so it is printed, not asserted.
#[test]
fn a_sigkilled_agent_keeps_what_it_had_flushed() {
    let _serial = serial();
    let dir = RunDir::new("mcap-kill");
    let launch = coop_launch(SCENARIO, 10.0, &dir, &[]);
    // Returns once the file on disk holds a control step at t >= 3 s.
    wait_for_scenario_time(&dir, NAME, 2, 3.0, Duration::from_secs(40));
    let pid = agent_pid(&dir, 2).expect("agent 2 is running");
    let killed_ns = runtime::record::wall_clock_ns();
    send_signal(pid, libc::SIGKILL);
    let out = launch.wait(Duration::from_secs(60));
    // The launcher has reported the death: agent 2 logged nothing after this instant.
    let dead_ns = runtime::record::wall_clock_ns();
    assert!(
        out.stderr.contains("agent 2 died with signal 9 (SIGKILL)"),
        "{}",
        out.text()
    );

    let path = dir.join("agent-2.mcap");
    let rec = Recording::read(&path).expect("our reader reads a killed process's file");
    assert!(
        !rec.is_complete(),
        "a SIGKILLed process cannot have closed its file"
    );
    let steps = control_steps(&path, NAME, 2);
    let (first_ns, first_t, _) = steps
        .first()
        .cloned()
        .expect("control steps before the kill");
    let last_t = steps.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
    // For the log only: the run's t = 0 on the wall clock, from the first step's log time
    // and scenario time (late by that step's wake lateness).
    let start_ns = first_ns as f64 - first_t * 1e9;
    let elapsed = (killed_ns as f64 - start_ns) / 1e9;
    eprintln!(
        "killed at t = {elapsed:.3} s; last recorded step t = {last_t:.3} s; lost {:.3} s",
        elapsed - last_t
    );
    assert!(
        last_t >= 3.0,
        "the file held a step at t >= 3 s before the kill; after it the last is t = {last_t}"
    );
    let latest_ns = steps.iter().map(|s| s.0).max().unwrap_or(0);
    assert!(
        latest_ns <= dead_ns,
        "a step logged at {latest_ns} ns, after the agent was dead ({dead_ns} ns)"
    );

    // Its loop's figures up to its last recorded second: the periodic, non-final
    // LoopStats (no final one: `check_loop_records`), the last at least a second into the
    // run.
    let stats = check_loop_records(&path);
    let last = stats.last().expect("the killed agent's periodic LoopStats");
    assert!(
        last.t >= 1.0 && last.ticks >= 1000 && last.rx_delivered > 0,
        "{last:?}"
    );
    assert_eq!(last.allocations, 0, "{last:?}");

    // The external reader agrees on everything before the cut (the last LoopStats too).
    check_with_external_reader(&mcap_files(dir.path()));

    // `coop analyze` reads the run, says the file is incomplete, and analyses the rest,
    // with the killed agent's loop from its last periodic report.
    let (text, _) = coop_analyze(&dir);
    let line = text
        .lines()
        .find(|l| l.contains("agent-2.mcap"))
        .unwrap_or_else(|| panic!("analyze lists agent-2.mcap:\n{text}"));
    assert!(
        line.contains("INCOMPLETE"),
        "analyze must flag the killed agent's file: {line}"
    );
    let row: Vec<&str> = text
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .find(|cols| cols.len() == 12 && cols[0] == "2" && cols[1] == "false")
        .unwrap_or_else(|| panic!("analyze's process row of node 2, not final:\n{text}"))
        .to_vec();
    assert_eq!(row[2], last.ticks.to_string(), "{text}");
}
