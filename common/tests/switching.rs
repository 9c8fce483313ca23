//! Switching topologies (issue 7, part 4): a schedule of whole digraphs on the pinned
//! consensus of five integrators. From 5 s the followers lose the leader and node 1 its
//! only in-edge (a phase without a spanning tree: loading warns); from 10 s a ring pinned
//! at node 5 only, which the base graph never pins. Each switch recomputes `d_i + b_i`
//! and the law from the graph in force: node 1 receives nothing between 5 and 10 s, so its
//! control is exactly 0 and its state frozen; node 5's pin, absent at the start, brings
//! every node to the leader by the end.

use crate::support::load;
use common::sample::{Sample, NO_LEADER_PATH};
use common::sim::{run_report, SimObserver};
use common::telemetry::StepTelemetry;

const SCHEDULE: &str = "graph.schedule=[\
    {at_s=5.0,edges=[{from=1,to=2},{from=2,to=3},{from=3,to=4},{from=4,to=5}]},\
    {at_s=10.0,edges=[{from=5,to=1},{from=1,to=2},{from=2,to=3},{from=3,to=4},{from=4,to=5}],\
     pins=[{node=5}]}]";

/// Node 1's controls and states by step, and every node's published samples at 7 s
/// (leaderless phase) and at the end.
#[derive(Default)]
struct Node1 {
    /// `(t, u, x)` of every step.
    steps: Vec<(f64, f64, f64)>,
    at_7s: [Option<Sample>; 6],
    last: [Option<Sample>; 6],
}

impl SimObserver for Node1 {
    fn on_step(&mut self, tel: &StepTelemetry) {
        if tel.node == 1 {
            self.steps.push((tel.t, tel.u[0], tel.state[0]));
        }
    }
    fn on_sample(&mut self, s: &Sample) {
        let i = s.node as usize;
        if s.t <= 7.0 {
            self.at_7s[i] = Some(*s);
        }
        self.last[i] = Some(*s);
    }
}

#[test]
fn each_switch_changes_the_graph_the_laws_use() {
    let s = load("consensus_integrators.toml", &[SCHEDULE]).unwrap_or_else(|e| panic!("{e}"));
    let warnings = s.warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("from 5 s"), "{warnings:?}");
    let topology = s.topology();
    assert_eq!(topology.phases().len(), 3);
    // Built once per scenario and kept (every follower reads the same), not per call.
    assert!(std::ptr::eq(topology, s.topology()) && std::ptr::eq(s.graph(), s.graph()));

    let mut obs = Node1::default();
    let report = run_report(&s, &mut obs).unwrap();
    // What the followers know of each graph from their in-neighbours alone: no path to
    // the leader from 5 s (nor Lemma 3.1: q = 0, the law keeps its static p_i); on the
    // ring pinned at 5, the distances along it and q of Lemma 3.1 on the ring, to which
    // the Jacobi estimates converge.
    let ring = topology.phases()[2]
        .graph
        .lyapunov()
        .expect("the ring has a tree");
    for i in 1..=5usize {
        let (mid, end) = (obs.at_7s[i].unwrap(), obs.last[i].unwrap());
        assert_eq!((mid.hops, mid.q), (NO_LEADER_PATH, 0.0), "node {i} at 7 s");
        assert_eq!(
            end.hops as usize,
            [2, 3, 4, 5, 1][i - 1],
            "node {i}: hops on the ring"
        );
        let q = ring.q[i - 1];
        assert!(
            (end.q - q).abs() < 1e-9 * q,
            "node {i}: q {} vs Lemma 3.1 {q}",
            end.q
        );
    }
    let during = |a: f64, b: f64| obs.steps.iter().filter(move |(t, _, _)| *t >= a && *t < b);
    assert!(
        during(0.0, 5.0).any(|&(_, u, _)| u != 0.0),
        "node 1 is steered first"
    );
    let frozen: Vec<_> = during(5.0 + 1e-9, 10.0).collect();
    assert!(
        frozen.iter().all(|&&(_, u, _)| u == 0.0),
        "no in-edge from 5 s"
    );
    let x = frozen[0].2;
    assert!(
        frozen.iter().all(|&&(_, _, xi)| xi == x),
        "node 1 frozen at {x}"
    );
    assert!(
        (x - 2.0).abs() > 1e-3,
        "and not yet at the leader: the switch happened mid-transient"
    );
    assert!(
        during(10.0 + 1e-9, 30.0).any(|&(_, u, _)| u != 0.0),
        "steered again"
    );
    // The last phase pins node 5 only, through a ring: everyone converges to the leader,
    // slowly (the ring's slowest mode): measured tail maxima (22.5-30 s) 0.015 (node 5) to
    // 0.028 (node 4), from initial errors of up to 6; bounded at 2x the worst.
    for a in &report.summary.agents {
        eprintln!("node {}: tail max {:.4}", a.node, a.tracking_error_max_tail);
        assert!(
            a.tracking_error_max_tail < 0.057,
            "node {} ends {} from the leader",
            a.node,
            a.tracking_error_max_tail
        );
    }
    // Node 5 had an edge from the leader over the whole run, live from 10 s on.
    let pin5 = report
        .network
        .edges
        .iter()
        .find(|e| (e.from, e.to) == (0, 5));
    assert!(pin5.is_some_and(|e| e.used > 0), "{pin5:?}");
}

#[test]
fn bad_schedules_are_refused_naming_the_phase() {
    for (over, field) in [
        ("graph.schedule=[{at_s=40.0}]", "graph.schedule[0].at_s"),
        (
            "graph.schedule=[{at_s=5.0},{at_s=4.0}]",
            "graph.schedule[1].at_s",
        ),
        (
            "graph.schedule=[{at_s=5.0,edges=[{from=1,to=9}]}]",
            "graph.schedule[0].edges[0]",
        ),
    ] {
        let e = load("consensus_integrators.toml", &[over]).expect_err(over);
        assert_eq!(e.field, field, "{over}: {e}");
    }
    // At most 10000 phases (each keeps its weight matrix).
    let phases: Vec<String> = (1..=10_001)
        .map(|k| format!("{{at_s={}}}", k as f64 * 1e-3))
        .collect();
    let over = format!("graph.schedule=[{}]", phases.join(","));
    let e = load("consensus_integrators.toml", &[&over]).expect_err("10001 phases");
    assert_eq!(e.field, "graph.schedule", "{e}");
    assert!(e.message.starts_with("has 10001 phases of 5 nodes"), "{e}");
}
