//! Example 5.6 with a 3 s cut of one link (THEORY.md 5): the leader's pin of node 1 is
//! down from 10 s to 13 s (a netem outage) and a 0.1 s link timeout makes the held sample
//! count as absent. Nodes 1, 2 and 3 (the cycle the pin feeds) then have no live path to
//! the leader (node 5, fed by 3, keeps one through 4): the run reports it and the arms stay
//! bounded. Measured (seed of the scenario, 1 kHz): 2898, 2898 and 2901 steps without a
//! leader path for 1, 2 and 3 (each node's own distance-vector estimate: the cycle counts
//! its hops up past N = 5 for 3 periods before it knows, and 3 hears the pin's return 2
//! periods after 1); peak `|q_i - q_0|` 4.26 rad (node 1). The tail error (last 25 %,
//! 30-40 s) does NOT come back within 2x of the run without the cut with this policy: node
//! 1 0.250 vs 0.033 rad, node 4 0.197 vs 0.037 (the NN weights learned on the leaderless
//! cycle recover slowly at Gamma_i = 10); with the leader's last sample extrapolated
//! instead (`stale = "extrapolate"`, no timeout) it does, at most 1.6x. With the nominal
//! controller (no NN, exact parameters) the same cut diverges at 10.39 s: on the leaderless
//! cycle each NLSR is one neighbour's sample, and the one-period-old acceleration fed
//! forward through `q_d''` gives the sampled loop (THEORY.md 4) a gain of 1 around it.

use crate::published::near;
use common::scenario::Scenario;
use common::sim::{run_report, NoObserver, SimError, SimObserver, SimReport};
use common::telemetry::StepTelemetry;
use std::path::PathBuf;

const CUT: &str = "netem.edges=[{from=0,to=1,outages=[{start_s=10.0,end_s=13.0}]}]";
const TIMEOUT: &str = "robustness.link_timeout_s=0.1";
/// Followers without a live path to the leader during the cut.
const LOST: [u32; 3] = [1, 2, 3];
/// Bound on `|q_i - q_0|` (rad) of every arm over the whole run with the cut: the measured
/// peak is 4.26 rad (node 1, during the cut); the bound leaves about 20 %.
const BOUND_RAD: f64 = 5.0;

/// Largest `|q_i - q_0|` per node over the whole run and over the cut (10-13.5 s).
#[derive(Default)]
struct Peaks {
    run: [f64; 6],
    cut: [f64; 6],
}

impl SimObserver for Peaks {
    fn on_step(&mut self, tel: &StepTelemetry) {
        let e = tel.tracking[..tel.dim as usize]
            .iter()
            .map(|x| x * x)
            .sum::<f64>()
            .sqrt();
        let i = tel.node as usize;
        self.run[i] = self.run[i].max(e);
        if (10.0..13.5).contains(&tel.t) {
            self.cut[i] = self.cut[i].max(e);
        }
    }
}

/// Scenario `name` of `scenarios/` with `overrides`.
fn scenario(name: &str, overrides: &[&str]) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::load(&path, &o).unwrap_or_else(|e| panic!("{e}"))
}

fn ch5(overrides: &[&str]) -> (SimReport, Peaks) {
    let s = scenario("ch5_manipulators.toml", overrides);
    let mut peaks = Peaks::default();
    let report = run_report(&s, &mut peaks).unwrap_or_else(|e| panic!("{overrides:?}: {e}"));
    (report, peaks)
}

#[test]
fn a_three_second_cut_of_the_pin_of_node_1_is_survived_and_reported() {
    let (base, _) = ch5(&[TIMEOUT]);
    let (cut, peaks) = ch5(&[CUT, TIMEOUT]);
    let pin = cut.network.edge(0, 1).expect("edge 0->1 in the report");
    eprintln!("edge 0->1 during the cut: {pin:?}");
    assert_eq!(
        pin.dropped["outage"], 3000,
        "3 s at 1 kHz dropped as outage"
    );
    for i in 1..=5u32 {
        let node = cut.network.node(i).expect("node in the report");
        let (with, without) = tails(&cut, &base, i);
        eprintln!(
            "node {i}: no leader path for {} steps ({} times); peak |q - q0| {:.3} rad over the cut, {:.3} over the run; tail RMS {with:.4} with the cut, {without:.4} without",
            node.steps_without_leader_path, node.leader_path_lost, peaks.cut[i as usize], peaks.run[i as usize]
        );
        if LOST.contains(&i) {
            assert!(
                (2850..=3200).contains(&node.steps_without_leader_path)
                    && node.leader_path_lost == 1,
                "node {i}: the cut (3 s + timeout) is reported once: {node:?}"
            );
        } else {
            assert_eq!(node.steps_without_leader_path, 0, "node {i} keeps a path");
        }
        assert!(
            peaks.run[i as usize] < BOUND_RAD,
            "node {i} bounded by {BOUND_RAD} rad: {}",
            peaks.run[i as usize]
        );
    }
    assert_eq!(base.network.node(1).unwrap().steps_without_leader_path, 0);
}

/// Tail RMS tracking error of node `i` with and without the cut.
fn tails(cut: &SimReport, base: &SimReport, i: u32) -> (f64, f64) {
    (
        cut.summary.agents[i as usize - 1].tracking_error_rms_tail,
        base.summary.agents[i as usize - 1].tracking_error_rms_tail,
    )
}

/// Tail RMS (last 25 %) per node after the cut, `stale = "extrapolate"` and no timeout
/// (the pinned node keeps the leader's last sample, extrapolated with its published
/// derivatives over its age): measured 0.053 / 0.057 / 0.070 / 0.032 / 0.053 rad against
/// 0.033 / 0.046 / 0.057 / 0.037 / 0.049 without the cut, i.e. at most 1.6x (node 1).
#[test]
fn with_an_extrapolated_leader_the_tail_error_comes_back_within_2x() {
    let (base, _) = ch5(&[]);
    let (cut, peaks) = ch5(&[CUT, "robustness.stale=\"extrapolate\""]);
    assert_eq!(
        cut.network.edge(0, 1).expect("edge 0->1").dropped["outage"],
        3000
    );
    for i in 1..=5u32 {
        let (with, without) = tails(&cut, &base, i);
        eprintln!(
            "node {i}: tail RMS {with:.4} after the cut (extrapolated), {without:.4} without"
        );
        assert!(
            with <= 2.0 * without,
            "node {i}: tail RMS {with} vs {without} without the cut"
        );
        assert!(
            peaks.run[i as usize] < BOUND_RAD,
            "node {i}: {}",
            peaks.run[i as usize]
        );
    }
}

/// With the hold-then-timeout policy the cycle 1 -> 2 -> 3 runs leaderless for 3 s and the
/// NN weights it learns there recover slowly: tail RMS 5-8x the run without the cut (node
/// 1: 0.250 vs 0.033 rad). Not the thesis's behaviour to aim for, but a figure to keep:
/// this bounds it at 2x the measured ratio so that a change that makes it worse fails.
#[test]
fn with_hold_and_timeout_the_slow_recovery_does_not_get_worse() {
    let (base, _) = ch5(&[TIMEOUT]);
    let (cut, _) = ch5(&[CUT, TIMEOUT]);
    let measured = [7.6, 7.2, 6.7, 5.4, 7.0];
    for i in 1..=5u32 {
        let (with, without) = tails(&cut, &base, i);
        let ratio = with / without;
        eprintln!(
            "node {i}: tail RMS ratio after the cut {ratio:.2} (measured {})",
            measured[i as usize - 1]
        );
        assert!(
            ratio <= 2.0 * measured[i as usize - 1],
            "node {i}: ratio {ratio}"
        );
    }
}

/// The nominal law on the same cut diverges 0.39 s into it (README: at 10.4 s), on the
/// leaderless cycle 1 -> 2 -> 3, node 1 first.
#[test]
fn the_nominal_law_diverges_on_the_leaderless_cycle() {
    let s = scenario("ch5_manipulators_nominal.toml", &[CUT, TIMEOUT]);
    match run_report(&s, &mut NoObserver) {
        Err(SimError::Diverged(d)) => {
            assert!(LOST.contains(&d.node), "{d}");
            let figure = "README: the nominal law diverges 0.39 s into the cut (10.4 s)";
            near(d.t - 10.0, 0.39, figure);
        }
        other => panic!("the nominal law should diverge on the cut: {other:?}"),
    }
}
