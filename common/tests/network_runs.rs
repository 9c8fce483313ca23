//! Runs over impaired networks that need `sim::run_report` (the simulator driving every
//! follower through its `Inbox`, issue 7 item 3): determinism of the verdicts with loss,
//! every sample's fate on the record, and what an isolated node does.
//!
//! Measured: the isolated arm (node 4, links down from 5 s) rests at 20 s within 1.6e-3 rad
//! (joint 1) and 5.7e-3 rad (joint 2) of its held `q_d`, `|q'|` <= 0.014 rad/s.

use crate::published::{at_most_worse, diverges_near, near};
use crate::support::load;
use common::sample::Sample;
use common::sim::{run_report, SimError, SimObserver, SimReport};
use common::telemetry::StepTelemetry;

/// `ch5_manipulators.toml` with `sets`, run to its report.
fn run(sets: &[&str]) -> Result<SimReport, SimError> {
    run_report(
        &load("ch5_manipulators.toml", sets).unwrap(),
        &mut common::sim::NoObserver,
    )
}

#[test]
fn loss_is_deterministic_per_seed_and_every_sample_is_accounted_for() {
    let sets = [
        "netem.default={loss={model=\"bernoulli\",p=0.3},delay_ms=30.0,jitter_ms=10.0,corrupt=0.05,duplicate=0.02}",
        "robustness.link_timeout_s=0.2",
        // A flipped exponent bit that decodes is a huge state: without the bound node 2
        // diverges at 26.9 s (README, "Corruption and the state bound").
        "robustness.max_abs_state=1000",
    ];
    let report = |seed: &str| {
        let mut o = sets.to_vec();
        o.push(seed);
        run_report(
            &load("consensus_integrators.toml", &o).unwrap(),
            &mut common::sim::NoObserver,
        )
        .unwrap()
    };
    let (a, b, c) = (report("seed=1"), report("seed=1"), report("seed=2"));
    assert_eq!(a, b, "same seed, same verdicts and summary bit for bit");
    assert_ne!(a.summary, c.summary, "another seed draws other losses");
    assert_ne!(a.network, c.network);
    for e in &a.network.edges {
        assert!(e.balanced, "{e:?}");
        assert!(e.dropped["loss"] > 0 && e.corrupted > 0, "{e:?}");
        let rejected: u64 = e.rejected.values().sum();
        assert!(rejected > 0, "a flipped bit is mostly caught: {e:?}");
    }
    let e = a.network.edge(3, 1).unwrap();
    eprintln!("edge 3->1 over 30 s: {e:?}");
}

/// Corruption that still decodes (a flipped exponent bit makes a neighbour's state huge)
/// drives ch5's node 3 to divergence within a second at 30 % corruption on 2 -> 3; a
/// bound on plausible states (`robustness.max_abs_state`, 100 rad, rad/s, rad/s^2 here)
/// refuses those samples, counted as `implausible`, and the arms track. README figures
/// ("Network impairment in the scenario"), each guarded within 2x: without the bound node
/// 3 diverges at 0.39 s (30 %) and 1.75 s (5 %); with it its tail RMS is 0.062 at 30 %
/// (321 samples of edge 2 -> 3 refused as implausible, 2025 refused in all) and 0.057 at
/// 5 %. The bound changes nothing where no state reaches it: bit-identical on perfect
/// links.
#[test]
fn a_state_bound_refuses_what_corruption_makes_implausible() {
    let corrupt = "netem.edges=[{from=2,to=3,corrupt=0.3}]";
    let bound = "robustness.max_abs_state=100";
    let corrupt_5 = "netem.edges=[{from=2,to=3,corrupt=0.05}]";
    for (sets, at_s) in [(corrupt, 0.39), (corrupt_5, 1.75)] {
        let figure = format!("README: {sets} diverges at {at_s} s");
        let d = diverges_near(run(&[sets, "time.duration_s=5"]), at_s, &figure);
        assert_eq!(d.node, 3, "{d}");
    }
    // The time check needs no bound: extrapolating over a corrupted time's age diverged.
    let extrapolate = "robustness.stale=\"extrapolate\"";
    assert!(run(&[corrupt, bound, extrapolate]).is_ok());
    let bounded = run(&[corrupt, bound]).unwrap();
    let e = bounded.network.edge(2, 3).unwrap();
    let implausible = e.rejected["implausible"];
    assert!(e.balanced, "{e:?}");
    let rejected: u64 = e.rejected.values().sum();
    let figure = "README: 321 of 11925 corrupted samples refused as implausible";
    near(implausible as f64, 321.0, figure);
    near(rejected as f64, 2025.0, "README: 2025 refused in all");
    // Near the published 0.062 (the simulator is deterministic; the thesis-level 0.1 of
    // the other ch5 tests is looser).
    let node3 = &bounded.summary.agents[2];
    assert!(node3.tracking_error_rms_tail < 1.3 * 0.062, "{node3:?}");
    let node3_5 = &run(&[corrupt_5, bound]).unwrap().summary.agents[2];
    let figure = "README: node 3's tail RMS 0.057 at 5 % corruption with the bound";
    at_most_worse(node3_5.tracking_error_rms_tail, 0.057, figure);
    // A bound below what the leader publishes (amplitude 1 rad, 1 rad/s, 1 rad/s^2 here)
    // is loaded with a warning; 100 is not.
    let warned = |b: &str| load("ch5_manipulators.toml", &[b]).unwrap().warnings();
    assert!(warned(bound).is_empty(), "{:?}", warned(bound));
    let low = warned("robustness.max_abs_state=0.5");
    assert!(
        low.len() == 1 && low[0].contains("max_abs_state = 0.5 is below what the leader publishes"),
        "{low:?}"
    );
    // Corruption without the bound is loaded with a warning naming the edge; with it, not.
    let unbounded = load("ch5_manipulators.toml", &[corrupt])
        .unwrap()
        .warnings();
    assert!(
        unbounded.len() == 1
            && unbounded[0].starts_with(
                "netem corrupts the samples of 2->3 and robustness.max_abs_state is not set: a \
                 bit flipped"
            ),
        "{unbounded:?}"
    );
    let all = "netem.default={corrupt=0.01}";
    let every = load("ch5_manipulators.toml", &[all]).unwrap().warnings();
    assert!(
        every.len() == 1 && every[0].contains("of 0->1, 0->4, 1->2, 2->3, 2->4, 3->1 and 2 more"),
        "{every:?}"
    );
    assert!(load("ch5_manipulators.toml", &[corrupt, bound])
        .unwrap()
        .warnings()
        .is_empty());
    let short = ["time.duration_s=5"];
    assert_eq!(
        run(&short).unwrap().summary,
        run(&[short[0], bound]).unwrap().summary,
        "no state of a perfect run reaches the bound"
    );
}

/// Node 4's samples (state) and the latest samples of its in-neighbours before `cut_s`.
struct Isolation {
    cut_s: f64,
    last_before: [Option<Sample>; 6],
    end: Option<StepTelemetry>,
}

impl SimObserver for Isolation {
    fn on_step(&mut self, tel: &StepTelemetry) {
        if tel.node == 4 {
            self.end = Some(*tel);
        }
    }
    fn on_sample(&mut self, s: &Sample) {
        if s.t < self.cut_s - 1e-9 {
            self.last_before[s.node as usize] = Some(*s);
        }
    }
}

/// Both links of node 4 (pin 0 -> 4, edge 2 -> 4) go down for good at 5 s; after a 50 ms
/// timeout node 4 has no live link. It holds the last desired position, the NLSR (5.8)
/// of the last samples, `(q_2 + q_0) / 2`, with zero desired velocity and acceleration,
/// and comes to rest near it.
#[test]
fn an_isolated_arm_comes_to_rest_at_its_last_desired_position() {
    let s = load(
        "ch5_manipulators.toml",
        &[
            "time.duration_s=20",
            "netem.edges=[{from=0,to=4,outages=[{start_s=5.0,end_s=inf}]},{from=2,to=4,outages=[{start_s=5.0,end_s=inf}]}]",
            "robustness.link_timeout_s=0.05",
        ],
    )
    .unwrap();
    let mut obs = Isolation {
        cut_s: 5.0,
        last_before: [None; 6],
        end: None,
    };
    let report = run_report(&s, &mut obs).unwrap();
    let (q0, q2) = (obs.last_before[0].unwrap(), obs.last_before[2].unwrap());
    let end = obs.end.unwrap();
    let node = report.network.node(4).unwrap();
    assert!(
        node.leader_path_lost == 1 && node.steps_without_leader_path > 14_900,
        "{node:?}"
    );
    for c in 0..2 {
        let q_d = 0.5 * (q0.x[0][c] + q2.x[0][c]);
        let (q, v) = (end.state[c], end.state[2 + c]);
        eprintln!("isolated node 4, joint {c}: q {q:.4} rad at 20 s, held q_d {q_d:.4} rad, q' {v:.4} rad/s");
        assert!((q - q_d).abs() < 0.05, "joint {c}: q {q} vs held q_d {q_d}");
        assert!(v.abs() < 0.1, "joint {c}: at rest, q' = {v}");
    }
}

/// The last sample each node published.
#[derive(Default)]
struct Last([Option<Sample>; 6]);

impl SimObserver for Last {
    fn on_sample(&mut self, s: &Sample) {
        self.0[s.node as usize] = Some(*s);
    }
}

/// What each follower knows of the live digraph from its in-neighbours alone (THEORY.md
/// 5): with the pin of node 1 and the edge 2 -> 4 down from 2 s (0.05 s timeout), nodes
/// 1-3 have no live path (hops none, q unused) and nodes 4, 5 keep theirs through the pin
/// of 4. Their Jacobi estimates of Lemma 3.1 on the live links converge to the exact
/// values: node 4 alone with `b_4 = 1` has `q_4 = 1`; node 5 has `d_5 = 2` (3 -> 5 is
/// live, but 3 has no path, so its `q_3` does not count): `q_5 = (1 + q_4) / 2 = 1`.
/// Before the cut they hold Lemma 3.1 on the whole graph, from the first step.
#[test]
fn followers_learn_their_leader_path_and_p_i_on_the_live_links() {
    let cut = "netem.edges=[{from=0,to=1,outages=[{start_s=2.0,end_s=inf}]},{from=2,to=4,outages=[{start_s=2.0,end_s=inf}]}]";
    let s = load(
        "ch5_manipulators.toml",
        &["time.duration_s=3", cut, "robustness.link_timeout_s=0.05"],
    )
    .unwrap();
    let whole = s.graph().lyapunov().unwrap();
    let before = load("ch5_manipulators.toml", &["time.duration_s=1.5"]).unwrap();
    let mut obs = Last::default();
    run_report(&before, &mut obs).unwrap();
    for i in 1..=5usize {
        let q = obs.0[i].unwrap().q;
        assert!(
            (q - whole.q[i - 1]).abs() < 1e-12 * q,
            "node {i}: {q} vs {}",
            whole.q[i - 1]
        );
    }
    let mut obs = Last::default();
    run_report(&s, &mut obs).unwrap();
    let last: Vec<Sample> = (1..=5).map(|i| obs.0[i].unwrap()).collect();
    for s in &last[..3] {
        assert_eq!(
            (s.hops, s.q),
            (common::sample::NO_LEADER_PATH, 0.0),
            "{s:?}"
        );
    }
    assert_eq!((last[3].hops, last[4].hops), (1, 2));
    for s in &last[3..] {
        assert!((s.q - 1.0).abs() < 1e-12, "node {}: q {}", s.node, s.q);
    }
}

/// README ("Network impairment in the scenario", what the simulator found): extrapolating
/// over the age of a constant delay on every edge of example 5.6 diverges at 10 ms within
/// 0.3 s (0.215 s measured) and at 5 ms with processing delay as well (0.148 s); at 5 ms
/// alone the 40 s run to the end but do not track (tail RMS 7.1 to 16.2 rad), where
/// `hold` tracks at 20 ms (tail RMS 0.078 to 0.130). Bounds: the published figures within
/// 2x.
#[test]
fn extrapolation_and_a_constant_delay_do_not_mix_on_example_5_6() {
    let extrapolate = "robustness.stale=\"extrapolate\"";
    for sets in [
        &["netem.default={delay_ms=10}", extrapolate][..],
        &[
            "netem.default={delay_ms=5}",
            extrapolate,
            "robustness.processing_delay=true",
        ],
    ] {
        match run(sets) {
            Err(SimError::Diverged(d)) => assert!(d.t < 0.3, "{sets:?}: {d}"),
            other => panic!("{sets:?} should diverge: {other:?}"),
        }
    }
    let tails = |sets: &[&str]| -> Vec<f64> {
        let r = run(sets).unwrap_or_else(|e| panic!("{sets:?}: {e}"));
        r.summary
            .agents
            .iter()
            .map(|a| a.tracking_error_rms_tail)
            .collect()
    };
    let extrapolated = tails(&["netem.default={delay_ms=5}", extrapolate]);
    assert!(
        extrapolated
            .iter()
            .all(|&t| t > 7.1 / 2.0 && t < 2.0 * 16.2),
        "{extrapolated:?}"
    );
    let held = tails(&["netem.default={delay_ms=20}"]);
    assert!(
        held.iter().all(|&t| t > 0.078 / 2.0 && t < 2.0 * 0.130),
        "{held:?}"
    );
}

/// The README's sweep of example 5.6 against delay, loss and the IP filter ("Example 5.6
/// against delay"), point by point, each guarded within 2x: the worst tail RMS over the
/// arms 0.084-0.086 rad at 10 ms, 0.28 at 50 ms (0.51 without the filter, whose largest
/// tail max error is 0.68 rad), 1.34 and 1.40 rad at 1 s with the followers synchronised
/// (sync RMS 0.07 and 0.26 rad); and 30 % loss moves the tail RMS by at most 0.002 rad.
#[test]
fn the_sweep_of_example_5_6_against_delay_gives_the_published_points() {
    let worst = |sets: &[&str], what: fn(&common::metrics::AgentSummary) -> f64| -> f64 {
        let r = run(sets).unwrap_or_else(|e| panic!("{sets:?}: {e}"));
        r.summary.agents.iter().map(what).fold(0.0, f64::max)
    };
    let rms = |a: &common::metrics::AgentSummary| a.tracking_error_rms_tail;
    let loss = "netem.default.loss={model=\"bernoulli\",p=0.3}";
    let no_ip = "controller.ip_filter=false";
    for (sets, published) in [
        (&["netem.default.delay_ms=10"][..], 0.085),
        (&["netem.default.delay_ms=10", loss][..], 0.085),
        (&["netem.default.delay_ms=50"][..], 0.28),
        (&["netem.default.delay_ms=50", no_ip][..], 0.51),
    ] {
        let got = worst(sets, rms);
        eprintln!("{sets:?}: worst tail RMS {got:.4} rad");
        near(got, published, &format!("README sweep: {sets:?}"));
    }
    let max_tail = worst(&["netem.default.delay_ms=50", no_ip], |a| {
        a.tracking_error_max_tail
    });
    near(
        max_tail,
        0.68,
        "README sweep: largest tail max error 0.68 rad",
    );
    for (ip, tail, sync) in [(true, 1.34, 0.07), (false, 1.40, 0.26)] {
        let ip = format!("controller.ip_filter={ip}");
        let sets = ["netem.default.delay_ms=1000", &ip];
        let (got_tail, got_sync) = (worst(&sets, rms), worst(&sets, |a| a.sync_error_rms_tail));
        eprintln!("{sets:?}: worst tail RMS {got_tail:.4}, sync RMS {got_sync:.4} rad");
        near(got_tail, tail, &format!("README sweep: {sets:?} tail RMS"));
        near(got_sync, sync, &format!("README sweep: {sets:?} sync RMS"));
    }
    // Loss, point by point over the delays the sweep has: at most 0.002 rad of change.
    for delay in ["0", "20", "50"] {
        let d = format!("netem.default.delay_ms={delay}");
        let moved = (worst(&[&d, loss], rms) - worst(&[&d], rms)).abs();
        eprintln!("{delay} ms: 30 % loss moves the worst tail RMS by {moved:.5} rad");
        at_most_worse(
            moved,
            0.002,
            "README sweep: loss moves the tail RMS by at most 0.002",
        );
    }
}
