//! Chapter-3 reproductions: thesis examples 3.4.1 (five unknown third-order Brunovsky
//! followers) and 3.4.2 (five cart-poles) on the shipped scenarios, the indicator (3.26)
//! and smooth switching (3.27) in a closed loop that crosses |u_c| = s, and determinism.
//!
//! The shipped horizons (10 s) are inside what the feature-seed survey found safe; the
//! long-horizon fragility of example 3.4.1 (every seed tried diverges after 47-76 s) is
//! documented at `controller.nn.feature_seed` in `scenarios/ch3_ex1.toml`.
//!
//! The example tests keep their thesis-level bounds and add regression bounds near the
//! figures README.md publishes for them (`crate::published`).

use crate::published::{at_least_fraction, at_most_worse};
use common::scenario::Scenario;
use common::sim::{self, SimObserver};
use common::telemetry::StepTelemetry;
use std::path::PathBuf;

fn scenario(file: &str, overrides: &[&str]) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(file);
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::load(&path, &overrides).unwrap_or_else(|e| panic!("{e}"))
}

/// What README.md's "Scenarios" table publishes for a chapter-3 scenario: the ranges over
/// the five followers as printed, and per follower (node 1..=5) the values behind them.
struct Published {
    /// The README row, quoted in failures.
    figure: &'static str,
    /// Tail max |x_i1 - x_01| per follower.
    tail_max_error: [f64; 5],
    /// Peak |u_i| per follower.
    peak_u: [f64; 5],
}

/// `ch3_ex1.toml`.
const EX1: Published = Published {
    figure: "README: ch3_ex1 tail max error 0.008-0.013, peak |u| 56-189",
    tail_max_error: [8.31e-3, 1.031e-2, 1.287e-2, 8.01e-3, 1.137e-2],
    peak_u: [131.6, 188.7, 142.8, 61.8, 56.4],
};

/// `ch3_ex2.toml`.
const EX2: Published = Published {
    figure: "README: ch3_ex2 tail max error 0.004-0.008 rad, peak |u| 96-222",
    tail_max_error: [4.36e-3, 6.06e-3, 7.54e-3, 3.90e-3, 6.74e-3],
    peak_u: [178.3, 222.4, 159.9, 96.2, 192.0],
};

/// The figures for a shipped chapter-3 scenario: every follower tracks the leader
/// (tail max |x_i1 - x_01| < 0.05) and the peak control is of the order of Fig. 3.7
/// (hundreds, not thousands, and not trivially small); and neither has moved far from
/// what the README publishes (the error at most 2x, the peak control within a factor 2
/// either way, like the thesis bound on it).
fn assert_reproduces_thesis_figures(file: &str, published: &Published) {
    let s = scenario(file, &[]);
    let summary = sim::run(&s, &mut sim::NoObserver).unwrap_or_else(|e| panic!("{file}: {e}"));
    println!("{}", summary.table());
    assert_eq!(summary.agents.len(), 5);
    for (k, a) in summary.agents.iter().enumerate() {
        assert!(
            a.tracking_error_max_tail < 0.05,
            "{file}: node {} tail max tracking error {}",
            a.node,
            a.tracking_error_max_tail
        );
        assert!(
            a.u_max > 10.0 && a.u_max < 1000.0,
            "{file}: node {} peak |u| = {} (Fig. 3.7: a few hundred)",
            a.node,
            a.u_max
        );
        let figure = format!("{}, node {}", published.figure, a.node);
        at_most_worse(
            a.tracking_error_max_tail,
            published.tail_max_error[k],
            &figure,
        );
        at_most_worse(a.u_max, published.peak_u[k], &figure);
        at_least_fraction(a.u_max, published.peak_u[k], &figure);
    }
}

#[test]
fn example_1_followers_track_the_leader_with_fig_3_7_controls() {
    assert_reproduces_thesis_figures("ch3_ex1.toml", &EX1);
}

#[test]
fn example_2_cart_poles_track_the_leader_with_fig_3_7_controls() {
    assert_reproduces_thesis_figures("ch3_ex2.toml", &EX2);
}

/// Per node: the indicator's history and the control around its switches.
#[derive(Default, Clone)]
struct NodeWatch {
    /// Indicator values with repeats collapsed (1, 0, 1, ... as they happened).
    indicator_runs: Vec<u8>,
    last_u: Option<f64>,
    last_indicator: Option<u8>,
    peak_u: f64,
    /// Largest `|u(k) - u(k-1)|` over the steps where the indicator changed.
    max_jump_at_switch: f64,
    /// Steps where `|u|` broke the bound of (3.25-3.27), with the values.
    bound_violations: Vec<(f64, f64, f64)>,
    non_finite: bool,
}

/// Watches every node's `StepTelemetry` of an M = 2 scenario (example 3.4.2).
struct SwitchWatch {
    nodes: Vec<NodeWatch>,
    /// `c`, `g_lower` and the neuron count of the scenario.
    c: f64,
    g_lower: f64,
    neurons: f64,
}

impl SimObserver for SwitchWatch {
    fn on_step(&mut self, tel: &StepTelemetry) {
        let w = &mut self.nodes[tel.node as usize - 1];
        let u = tel.u[0];
        if !u.is_finite() {
            w.non_finite = true;
            return;
        }
        let i = (tel.indicator > 0.5) as u8;
        if w.indicator_runs.last() != Some(&i) {
            w.indicator_runs.push(i);
        }
        if let (Some(prev_i), Some(prev_u)) = (w.last_indicator, w.last_u) {
            if prev_i != i {
                w.max_jump_at_switch = w.max_jump_at_switch.max((u - prev_u).abs());
            }
        }
        w.last_indicator = Some(i);
        w.last_u = Some(u);
        w.peak_u = w.peak_u.max(u.abs());
        // (3.27) makes u a convex combination of u_c and u_r in both branches while
        // g^ >= g_lower (weights exp(+-gamma(|u_c| - s)) / 2 <= 1/2 on the side that is
        // active), and there |u_c| = |nu - f^| / g^ <= |nu - f^| / g_lower = |u_r| (mu = 1).
        // So |u| <= |nu - f^| / g_lower with (3.22) for M = 2, lambda_1 = 1:
        // |nu| <= c |r| + |e_2| / (d + b) <= c |r| + |r - e_1| (d + b >= 1 here), and
        // |f^| <= |W_f| |phi| <= sqrt(neurons) |W_f| (sigmoid features <= 1). The telemetry's
        // |W_f| is after this step's update: 1 % slack covers it.
        let (r, e1) = (tel.r[0], tel.e[0]);
        let a = self.c * r.abs() + (r - e1).abs() + self.neurons.sqrt() * tel.nn_norms[0];
        let bound = 1.01 * a / self.g_lower + 1e-9;
        if u.abs() > bound {
            w.bound_violations.push((tel.t, u, bound));
        }
    }
}

/// Example 3.4.2 with node 1 given a 3 rad/s rate error and node 2 starting on node 1's
/// state, at control period `dt` for 10 us (the episode is over after 5 us).
fn switching_episode(dt: f64) -> SwitchWatch {
    let s = scenario(
        "ch3_ex2.toml",
        &[
            &format!("time.control_dt_s={dt:e}"),
            "time.duration_s=1e-5",
            "agents.0.model.initial=[0.1, 3.0]",
            "agents.1.model.initial=[0.1, 3.0]",
        ],
    );
    let common::scenario::ControllerSpec::BcfNeuroAdaptive { gains, nn } = &s.spec.controller
    else {
        panic!("ch3_ex2 runs bcf_neuro_adaptive");
    };
    assert_eq!(
        (gains.mu, gains.lambda[0]),
        (1.0, 1.0),
        "the bound assumes these"
    );
    let mut watch = SwitchWatch {
        nodes: vec![NodeWatch::default(); 5],
        c: gains.c,
        g_lower: gains.g_lower,
        neurons: nn.neurons as f64,
    };
    sim::run(&s, &mut watch).unwrap_or_else(|e| panic!("dt {dt}: {e}"));
    watch
}

/// Fig. 3.8's switching: node 1 starts with |u_c| far past s (I = 0) and its robustifying
/// term brakes it; node 2, which starts on node 1's state (r_2 = 0, I = 1), then sees its
/// own error jump and goes 1 -> 0 -> 1 (so does node 5). The control stays finite and
/// within the bound that (3.25-3.27) give, and the switch adds no jump of its own: with
/// g_lower = 0.01 the robustifying term's gain is mu c / g_lower = 1e5, so |u_c| sweeps the
/// switching band (width 1/gamma = 20 around s) within microseconds, and the change of u
/// over one step at a switch is what one period of that motion causes. It is therefore
/// small against the peak at a fine step and shrinks in proportion to the step: a
/// discontinuous switch (u jumping between u_c and u_r, |u_r - u_c| ~ the peak) would not.
#[test]
fn indicator_switches_smoothly_when_u_c_passes_s() {
    let coarse = switching_episode(1e-8);
    let fine = switching_episode(2.5e-9);
    for (dt, w) in [(1e-8, &coarse), (2.5e-9, &fine)] {
        for (k, n) in w.nodes.iter().enumerate() {
            assert!(!n.non_finite, "dt {dt}: node {} had a non-finite u", k + 1);
            assert!(
                n.bound_violations.is_empty(),
                "dt {dt}: node {}: |u| above |nu - f^| / g_lower at (t, u, bound) = {:?}",
                k + 1,
                &n.bound_violations[..n.bound_violations.len().min(3)]
            );
        }
        let switched = w
            .nodes
            .iter()
            .any(|n| n.indicator_runs.windows(3).any(|x| x == [1, 0, 1]));
        assert!(
            switched,
            "dt {dt}: no node's indicator went 1 -> 0 -> 1: {:?}",
            w.nodes
                .iter()
                .map(|n| &n.indicator_runs)
                .collect::<Vec<_>>()
        );
    }
    for (k, n) in fine.nodes.iter().enumerate() {
        assert!(
            n.max_jump_at_switch <= 0.05 * n.peak_u,
            "node {}: |u(k) - u(k-1)| = {} at a switch, peak |u| = {}",
            k + 1,
            n.max_jump_at_switch,
            n.peak_u
        );
    }
    let jump = |w: &SwitchWatch| {
        w.nodes
            .iter()
            .map(|n| n.max_jump_at_switch)
            .fold(0.0, f64::max)
    };
    let (jc, jf) = (jump(&coarse), jump(&fine));
    println!("largest jump at a switch: {jc} at dt 1e-8 s, {jf} at dt 2.5e-9 s");
    assert!(
        jc > 0.0 && jf <= 0.5 * jc,
        "jumps {jc} -> {jf}: not shrinking with the step"
    );
}

/// The same scenario and seed give the same summary bit for bit; another noise seed gives
/// another one (only the disturbance streams depend on `seed`).
#[test]
fn example_2_is_deterministic_and_the_seed_drives_the_noise() {
    let short = ["time.duration_s=1.0"];
    let run = |extra: &[&str]| {
        let overrides: Vec<&str> = short.iter().chain(extra).copied().collect();
        sim::run(&scenario("ch3_ex2.toml", &overrides), &mut sim::NoObserver)
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let a = run(&[]);
    let b = run(&[]);
    assert!(a == b, "two runs differ:\n{}\n{}", a.table(), b.table());
    let c = run(&["seed=2"]);
    assert!(a != c, "seed 2 gave the same summary as seed 1");
}
