//! The classical delay results of THEORY.md 6 through the scenario's `[netem]` section, on
//! `consensus_integrators.toml` (the default digraph) and on a directed ring:
//!
//! - delay on the received neighbour values only (own state current): pinned consensus
//!   converges at every tested delay up to 5x the margin (delay-independent stability);
//! - with processing delay as well (`robustness.processing_delay`, the own state as old as
//!   the neighbours'), `x' = -(L+B)(x(t - tau) - x_0)`: it converges at 0.9x and grows at
//!   1.1x the margin `tau* = min over eigenvalues mu of L+B of (pi/2 - |arg mu|) / |mu|`
//!   ([`common::graph::Digraph::delay_margin`]).
//!
//! A 1 ms control period keeps the zero-order hold's extra lag (about dt/2) and the
//! rounding of the delay up to the grid below 1 % of the margin.
//!
//! Measured (120 s runs, max `|x_i - x_0|` in the first and last 10 s window, initial 6.0):
//! `tau*` = 0.5907 s (default digraph), 0.6134 s (ring). Neighbours only: default digraph
//! 8.8e-10, 5.4e-8, 7.5e-6, 2.6e-3 at 0.5x, 1x, 2x, 5x; ring 9.7e-7, 1.8e-5, 4.2e-4,
//! 1.8e-2 (still decreasing: convergence slows with the delay, it never stops). With
//! processing delay, window 2 -> 12: default 2.26 -> 2.8e-5 at 0.9x, 36.1 -> 2.3e5 at 1.1x;
//! ring 1.77 -> 1.8e-3 at 0.9x, 24.0 -> 3.4e4 at 1.1x.

use crate::published::{at_least_fraction, at_most_worse};
use common::scenario::Scenario;
use common::sim::{run, SimObserver};
use common::telemetry::StepTelemetry;
use std::path::PathBuf;

/// The README's figures, measured (above) and guarded within 2x (the simulator is
/// deterministic), per graph in [`GRAPHS`]' order: the margin `tau*` (s), the last
/// window's max error with delay on the neighbours only at 0.5x, 1x, 2x and 5x `tau*`, and
/// with processing delay at 0.9x and 1.1x.
struct Published {
    margin_s: f64,
    neighbours_only: [f64; 4],
    processing: [f64; 2],
}

const PUBLISHED: [Published; 2] = [
    Published {
        margin_s: 0.5907,
        neighbours_only: [8.8e-10, 5.4e-8, 7.5e-6, 2.6e-3],
        processing: [2.8e-5, 2.3e5],
    },
    Published {
        margin_s: 0.6134,
        neighbours_only: [9.7e-7, 1.8e-5, 4.2e-4, 1.8e-2],
        processing: [1.8e-3, 3.4e4],
    },
];

/// The default digraph (the scenario's own) and a directed ring 1 -> 2 -> 3 -> 4 -> 5 -> 1
/// pinned at node 1.
const GRAPHS: [(&str, &[&str]); 2] = [
    ("default digraph", &[]),
    (
        "directed ring",
        &[
            "graph.edges=[{from=1,to=2},{from=2,to=3},{from=3,to=4},{from=4,to=5},{from=5,to=1}]",
            "graph.pins=[{node=1}]",
        ],
    ),
];

/// Largest `|x_i - x_0|` over all nodes in each `window_s` of the run.
struct Envelope {
    window_s: f64,
    max: Vec<f64>,
}

impl SimObserver for Envelope {
    fn on_step(&mut self, tel: &StepTelemetry) {
        let w = (tel.t / self.window_s) as usize;
        if self.max.len() <= w {
            self.max.resize(w + 1, 0.0);
        }
        self.max[w] = self.max[w].max(tel.tracking[0].abs());
    }
}

fn scenario(graph: &[&str], extra: &[String]) -> Scenario {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/consensus_integrators.toml");
    let mut o: Vec<String> = graph.iter().map(|s| s.to_string()).collect();
    o.extend_from_slice(extra);
    Scenario::load(&path, &o).unwrap_or_else(|e| panic!("{e}"))
}

/// Error envelope per 10 s window of a run with delay `tau_s` on every edge.
fn envelope(graph: &[&str], tau_s: f64, processing_delay: bool, duration_s: f64) -> Vec<f64> {
    let s = scenario(
        graph,
        &[
            "time.control_dt_s=0.001".into(),
            format!("time.duration_s={duration_s}"),
            format!("netem.default.delay_ms={}", tau_s * 1e3),
            format!("robustness.processing_delay={processing_delay}"),
        ],
    );
    let mut env = Envelope {
        window_s: 10.0,
        max: Vec::new(),
    };
    run(&s, &mut env).unwrap_or_else(|e| panic!("tau {tau_s}: {e}"));
    env.max
}

#[test]
fn delay_on_the_neighbours_only_never_destabilises() {
    for ((name, graph), published) in GRAPHS.into_iter().zip(&PUBLISHED) {
        let margin = scenario(graph, &[]).graph().delay_margin();
        assert!(
            (margin - published.margin_s).abs() < 1e-4,
            "{name}: tau* {margin} s, published {} s",
            published.margin_s
        );
        for (factor, figure) in [0.5, 1.0, 2.0, 5.0]
            .into_iter()
            .zip(published.neighbours_only)
        {
            let env = envelope(graph, factor * margin, false, 120.0);
            let (first, last) = (env[0], *env.last().unwrap());
            eprintln!(
                "{name}: tau* {margin:.4} s, delay {factor}x: max error first 10 s {first:.3}, last 10 s {last:.2e}"
            );
            // Converging: two decades down in 120 s (the slowest, the ring at 5x, is at
            // 2.9e-3 of the start) and still falling over the last three windows.
            let n = env.len();
            assert!(last < 1e-2 * first, "{name} at {factor}x tau*: {env:?}");
            let what = format!("README/above: {name} at {factor}x tau*, last window");
            at_most_worse(last, figure, &what);
            assert!(
                env[n - 1] < env[n - 2] && env[n - 2] < env[n - 3],
                "{name} at {factor}x tau*: not decreasing: {env:?}"
            );
        }
    }
}

#[test]
fn with_processing_delay_the_margin_separates_convergence_from_growth() {
    for ((name, graph), published) in GRAPHS.into_iter().zip(&PUBLISHED) {
        let margin = scenario(graph, &[]).graph().delay_margin();
        let below = envelope(graph, 0.9 * margin, true, 120.0);
        let above = envelope(graph, 1.1 * margin, true, 120.0);
        let n = below.len();
        eprintln!(
            "{name}: tau* {margin:.4} s; 0.9x: {:.2e} -> {:.2e}; 1.1x: {:.2e} -> {:.2e} (max error, windows 2 and {n})",
            below[1], below[n - 1], above[1], above[n - 1]
        );
        assert!(below[n - 1] < 1e-2 * below[1], "{name} 0.9x: {below:?}");
        assert!(above[n - 1] > 2.0 * above[1], "{name} 1.1x: {above:?}");
        let [converged, grown] = published.processing;
        at_most_worse(
            below[n - 1],
            converged,
            &format!("{name} 0.9x, last window"),
        );
        at_least_fraction(above[n - 1], grown, &format!("{name} 1.1x, last window"));
    }
}
