//! Thesis reproductions of chapters 4 and 5 on the shipped scenarios, plus the classical
//! consensus check and determinism.
//!
//! Each test keeps its thesis-level bound and adds a regression bound near the figure
//! README.md publishes for it (`crate::published`).

use crate::published::{at_most_worse, with_and_without};
use common::metrics::RunSummary;
use common::scenario::Scenario;
use common::sim::{run, NoObserver};
use std::path::PathBuf;

fn scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

fn sim(name: &str, overrides: &[&str]) -> RunSummary {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let s = Scenario::load(&scenario(name), &o).unwrap_or_else(|e| panic!("{e}"));
    run(&s, &mut NoObserver).unwrap_or_else(|e| panic!("{name} {overrides:?}: {e}"))
}

const NO_IP: &str = "controller.ip_filter=false";

#[test]
fn ch4_pendulum_ip_removes_the_steady_error_and_no_ip_keeps_it() {
    let ip = &sim("ch4_pendulum.toml", &[]).agents[0];
    let no_ip = &sim("ch4_pendulum.toml", &[NO_IP]).agents[0];
    eprintln!(
        "pendulum tail max |q - pi/2|: IP {:.5}, no IP {:.5}",
        ip.tracking_error_max_tail, no_ip.tracking_error_max_tail
    );
    assert!(ip.tracking_error_max_tail < 0.05, "{ip:?}");
    assert!(no_ip.tracking_error_max_tail > 0.3, "{no_ip:?}");
    let figure = "README: ch4_pendulum tail max error 1.7e-4 rad with IP, 1.556 rad without";
    with_and_without(
        ip.tracking_error_max_tail,
        no_ip.tracking_error_max_tail,
        (1.7e-4, 1.556),
        figure,
    );
}

#[test]
fn ch4_two_link_tracks_with_ip_and_not_without() {
    let ip = &sim("ch4_twolink.toml", &[]).agents[0];
    let no_ip = &sim("ch4_twolink.toml", &[NO_IP]).agents[0];
    eprintln!(
        "two-link tail RMS: IP {:.5}, no IP {:.5}",
        ip.tracking_error_rms_tail, no_ip.tracking_error_rms_tail
    );
    assert!(ip.tracking_error_rms_tail < 0.02, "{ip:?}");
    assert!(
        no_ip.tracking_error_rms_tail >= 10.0 * ip.tracking_error_rms_tail,
        "{no_ip:?}"
    );
    let figure = "README: ch4_twolink tail RMS 1.8e-3 rad with IP, 1.33 rad without";
    with_and_without(
        ip.tracking_error_rms_tail,
        no_ip.tracking_error_rms_tail,
        (1.8e-3, 1.33),
        figure,
    );
}

/// Per arm (node 1..=5), the tail RMS tracking errors behind README's ch5 ranges
/// ("0.033-0.057 rad with IP, 0.27-0.41 rad without").
const CH5_TAIL_RMS_IP: [f64; 5] = [0.0327, 0.0458, 0.0574, 0.0368, 0.0490];
const CH5_TAIL_RMS_NO_IP: [f64; 5] = [0.3336, 0.3448, 0.4081, 0.2666, 0.3284];

#[test]
fn ch5_every_arm_synchronises_with_ip_and_lags_without() {
    let ip = sim("ch5_manipulators.toml", &[]);
    let no_ip = sim("ch5_manipulators.toml", &[NO_IP]);
    assert_eq!(ip.agents.len(), CH5_TAIL_RMS_IP.len());
    for (k, (a, b)) in ip.agents.iter().zip(&no_ip.agents).enumerate() {
        eprintln!(
            "arm {}: tail RMS IP {:.4}, no IP {:.4}",
            a.node, a.tracking_error_rms_tail, b.tracking_error_rms_tail
        );
        assert!(a.tracking_error_rms_tail < 0.1, "{a:?}");
        assert!(
            b.tracking_error_rms_tail >= 3.0 * a.tracking_error_rms_tail,
            "{a:?} vs {b:?}"
        );
        with_and_without(
            a.tracking_error_rms_tail,
            b.tracking_error_rms_tail,
            (CH5_TAIL_RMS_IP[k], CH5_TAIL_RMS_NO_IP[k]),
            &format!(
                "README: ch5 tail RMS 0.033-0.057 rad with IP, 0.27-0.41 rad without, arm {}",
                a.node
            ),
        );
    }
}

fn mean_tracking(s: &RunSummary) -> f64 {
    s.agents
        .iter()
        .map(|a| a.tracking_error_rms_tail)
        .sum::<f64>()
        / s.agents.len() as f64
}

/// Per feature seed 1..=10, the mean over arms of the tail RMS tracking error (with IP,
/// without IP) behind README's "mean tail RMS over arms 0.04-0.13 rad with IP against
/// 0.15-0.42 rad without, seeds 1-10". Seed 9 is the shipped one.
const CH5_SEED_MEANS: [(f64, f64); 10] = [
    (0.0917, 0.2972),
    (0.0605, 0.1953),
    (0.0883, 0.3036),
    (0.1130, 0.2236),
    (0.1049, 0.1528),
    (0.0611, 0.2508),
    (0.0980, 0.4213),
    (0.1323, 0.1795),
    (0.0443, 0.3363),
    (0.1100, 0.3329),
];

#[test]
fn ch5_ip_beats_no_ip_for_other_feature_seeds() {
    let figure = "README: ch5 mean tail RMS over arms 0.04-0.13 rad with IP against \
                  0.15-0.42 rad without, feature seeds 1-10";
    let mut spread = Vec::new();
    for (seed, (ref_ip, ref_no_ip)) in (1..).zip(CH5_SEED_MEANS) {
        let fs = format!("controller.nn.feature_seed={seed}");
        let ip = mean_tracking(&sim("ch5_manipulators.toml", &[&fs]));
        let no_ip = mean_tracking(&sim("ch5_manipulators.toml", &[&fs, NO_IP]));
        eprintln!("feature seed {seed}: mean tail RMS IP {ip:.4}, no IP {no_ip:.4}");
        assert!(ip < no_ip, "seed {seed}: IP {ip} not below no-IP {no_ip}");
        let figure = format!("{figure}, seed {seed}");
        with_and_without(ip, no_ip, (ref_ip, ref_no_ip), &figure);
        spread.push(ip);
    }
    let (lo, hi) = spread
        .iter()
        .fold((f64::MAX, 0.0f64), |(l, h), v| (l.min(*v), h.max(*v)));
    eprintln!("IP mean over arms across feature seeds 1..=10: {lo:.4} .. {hi:.4}");
}

/// README: "With [-1, 1] some draws learn so little that IP and no-IP are equal (seed 6:
/// 0.32 both)".
#[test]
fn ch5_wider_feature_weights_can_learn_too_little_for_ip_to_matter() {
    let wide = ["controller.nn.v_scale=1.0", "controller.nn.feature_seed=6"];
    let ip = mean_tracking(&sim("ch5_manipulators.toml", &wide));
    let no_ip = mean_tracking(&sim("ch5_manipulators.toml", &[wide[0], wide[1], NO_IP]));
    eprintln!("v_scale 1, feature seed 6: mean tail RMS IP {ip:.4}, no IP {no_ip:.4}");
    let figure = "README: ch5 with weights in [-1, 1], feature seed 6: 0.32 both with and \
                  without IP";
    at_most_worse(ip, 0.32, figure);
    at_most_worse(no_ip, 0.32, figure);
    assert!(
        (ip / no_ip - 1.0).abs() < 0.1,
        "{figure}: IP {ip:.4} and no IP {no_ip:.4} are no longer about equal"
    );
}

#[test]
fn ch5_nominal_controller_synchronises_exactly() {
    for a in &sim("ch5_manipulators_nominal.toml", &[]).agents {
        assert!(a.sync_error_max_tail < 1e-3, "{a:?}");
        at_most_worse(
            a.sync_error_max_tail,
            4.1e-4,
            &format!(
                "README: ch5_manipulators_nominal tail max sync error < 4.1e-4 rad, arm {}",
                a.node
            ),
        );
    }
}

/// Per follower, the tail max tracking error of `consensus_integrators.toml` over the
/// shipped 30 s and its ratio at 60 s to it. README publishes no figure ("converges to the
/// constant leader"); these are the values when the bounds were written, so that slower
/// convergence fails.
const CONSENSUS_TAIL_MAX_30S: [f64; 5] = [1.688e-3, 2.236e-3, 2.962e-3, 1.274e-3, 2.414e-3];
const CONSENSUS_RATIO_60S_30S: f64 = 4.0e-3;

#[test]
fn consensus_converges_to_a_constant_leader() {
    let s = sim("consensus_integrators.toml", &[]);
    let figure = "README: consensus_integrators converges to the constant leader";
    for (a, reference) in s.agents.iter().zip(CONSENSUS_TAIL_MAX_30S) {
        assert!(a.tracking_error_max_tail < 1e-2, "{a:?}");
        at_most_worse(
            a.tracking_error_max_tail,
            reference,
            &format!("{figure}: tail max error at 30 s, node {}", a.node),
        );
    }
    // Longer horizon: the error keeps shrinking (convergence, not a plateau).
    let longer = sim("consensus_integrators.toml", &["time.duration_s=60"]);
    for (a, b) in s.agents.iter().zip(&longer.agents) {
        assert!(
            b.tracking_error_max_tail < 0.1 * a.tracking_error_max_tail,
            "{a:?} {b:?}"
        );
        at_most_worse(
            b.tracking_error_max_tail / a.tracking_error_max_tail,
            CONSENSUS_RATIO_60S_30S,
            &format!(
                "{figure}: tail max error at 60 s / at 30 s, node {}",
                a.node
            ),
        );
    }
}

#[test]
fn same_seed_same_result_other_seed_other_noise() {
    let short = "time.duration_s=5";
    let a = sim("ch5_manipulators.toml", &[short]);
    let b = sim("ch5_manipulators.toml", &[short]);
    assert_eq!(a, b, "bit-identical summaries for the same seed");
    let c = sim("ch5_manipulators.toml", &[short, "seed=2"]);
    assert_ne!(a, c, "another noise seed changes the run");
}
