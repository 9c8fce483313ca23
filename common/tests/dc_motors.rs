//! The DC motor scenario kind (issue 10): `scenarios/dc_motors.toml`, five different
//! motors tracking a speed reference under the chapter-3 law at 1 kHz.

use crate::published::{at_least_fraction, at_most_worse, diverges_near, with_and_without};
use crate::support::load;
use common::metrics::RunSummary;
use common::sim::{run, NoObserver};

/// Per motor (node 1..=5), the tail RMS speed errors behind README's "DC motors" figures
/// (0.0078-0.016 rad/s with the NNs, 0.011-0.022 rad/s without).
const TAIL_RMS: [f64; 5] = [0.00939, 0.01239, 0.01601, 0.00776, 0.01297];
const TAIL_RMS_NO_NN: [f64; 5] = [0.01329, 0.01731, 0.02216, 0.01130, 0.01830];

fn sim(overrides: &[&str]) -> RunSummary {
    let s = load("dc_motors.toml", overrides).unwrap_or_else(|e| panic!("{e}"));
    run(&s, &mut NoObserver).unwrap_or_else(|e| panic!("dc_motors {overrides:?}: {e}"))
}

#[test]
fn five_motors_track_the_speed_reference_and_the_nn_helps() {
    let nn = sim(&[]);
    // The NNs frozen at their initial weights (no tuning, W_f = 0, W_g = 1): the law is
    // then a fixed high-gain feedback.
    let frozen = sim(&["controller.f_gain=0.0", "controller.g_gain=0.0"]);
    // The thesis's lambda_1 = 1: README, 0.089-0.17 rad/s, about ten times the shipped.
    let thesis_lambda = sim(&["controller.lambda=[1.0]"]);
    for (k, (a, b)) in nn.agents.iter().zip(&frozen.agents).enumerate() {
        let node = k + 1;
        eprintln!(
            "motor {node}: tail RMS speed error {:.5} rad/s with tuned NNs, {:.5} frozen, peak |u| {:.1} V",
            a.tracking_error_rms_tail, b.tracking_error_rms_tail, a.u_max
        );
        // Every motor follows the 0-2 rad/s reference within 2 % of its peak, within what
        // a 24 V drive gives, and the tuned NNs do better than frozen ones.
        assert!(a.tracking_error_rms_tail < 0.04, "motor {node}: {a:?}");
        assert!(a.u_max < 30.0, "motor {node}: {a:?}");
        assert!(
            a.tracking_error_rms_tail < b.tracking_error_rms_tail,
            "motor {node}: tuned {a:?} vs frozen {b:?}"
        );
        let figure = format!("README: dc_motors tail RMS 0.0078-0.016 rad/s, motor {node}");
        with_and_without(
            a.tracking_error_rms_tail,
            b.tracking_error_rms_tail,
            (TAIL_RMS[k], TAIL_RMS_NO_NN[k]),
            &figure,
        );
        let slow = &thesis_lambda.agents[k];
        assert!(
            slow.tracking_error_rms_tail > 5.0 * a.tracking_error_rms_tail,
            "motor {node}: lambda_1 = 1 gives {slow:?}"
        );
        let figure = format!("README: dc_motors with lambda_1 = 1, 0.089-0.17 rad/s, motor {node}");
        at_least_fraction(slow.tracking_error_rms_tail, 0.089, &figure);
        at_most_worse(slow.tracking_error_rms_tail, 0.17, &figure);
    }
}

/// The thesis's `G = I` diverges (README: after 6.8 s, `G = 0.1 I` after 57 s): `W_g`
/// drifts until `g^` reaches `g_lower` and the `I = 0` branch of (3.27) blows up.
#[test]
fn a_larger_g_gain_drifts_to_divergence() {
    for (g, at_s) in [(1.0, 6.8), (0.1, 57.0)] {
        let s = load(
            "dc_motors.toml",
            &[&format!("controller.g_gain={g}"), "time.duration_s=120"],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let figure = format!("README: dc_motors G = {g} I diverges at {at_s} s");
        diverges_near(run(&s, &mut NoObserver), at_s, &figure);
    }
}
