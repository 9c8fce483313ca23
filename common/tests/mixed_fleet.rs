//! Mixed fleets (issue 10): nodes of different families and laws in one group, and the
//! combinations the scenario checks refuse, each with the reason.

use crate::published::at_most_worse;
use crate::support::load;
use common::sim::{run, NoObserver};

/// Per node, the tail RMS angle errors behind README's `mixed_pendulums` figures
/// (cart-poles 0.0015-0.0029 rad, pendulums 0.0019 and 0.0069 rad).
const TAIL_RMS: [f64; 5] = [0.00181, 0.00188, 0.00291, 0.00149, 0.00691];

#[test]
fn cart_poles_and_simple_pendulums_track_one_angle_reference() {
    let s = load("mixed_pendulums.toml", &[]).unwrap_or_else(|e| panic!("{e}"));
    let summary = run(&s, &mut NoObserver).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(summary.agents.len(), 5);
    for (k, a) in summary.agents.iter().enumerate() {
        let node = k + 1;
        let kind = if node == 2 || node == 5 {
            "pendulum, PCH law"
        } else {
            "cart-pole, chapter-3 law"
        };
        eprintln!(
            "node {node} ({kind}): tail RMS {:.5} rad, tail max {:.5} rad",
            a.tracking_error_rms_tail, a.tracking_error_max_tail
        );
        // Thesis level, the bound of example 3.4.2 (ch3.rs): tail max below 0.05 rad,
        // half the 0.105 rad reference amplitude.
        assert!(a.tracking_error_max_tail < 0.05, "node {node}: {a:?}");
        at_most_worse(
            a.tracking_error_rms_tail,
            TAIL_RMS[k],
            &format!("README: mixed_pendulums tail RMS, node {node} ({kind})"),
        );
    }
}

/// `(scenario, override, field the error names, fragment of its message)`: what a mixed
/// fleet may not be.
const REFUSED: &[(&str, &str, &str, &str)] = &[
    // A pendulum's samples (1 angle) among two-link arms' (2 angles).
    (
        "ch5_manipulators.toml",
        "agents=[{node=1,model={kind=\"pendulum\",nominal={mass=1.0,length=1.0}},controller={kind=\"pch_nominal\",kp=[10.0],c=[10.0]}}]",
        "agents.0.model",
        "is a 1-DOF mechanical system, whose samples carry 1 position component(s) with 3 derivative orders, but the default model is a 2-DOF mechanical system, whose samples carry 2 position component(s) with 3 derivative orders",
    ),
    // A second-order cart-pole among third-order Brunovsky followers.
    (
        "ch3_ex1.toml",
        "agents=[{node=1,model={kind=\"cart_pole\",params={cart_mass=1.0,pole_mass=0.1,half_length=0.5}}}]",
        "agents.0.model",
        "1 position component(s) with 3 derivative orders, but the default model is a Brunovsky system of order 3",
    ),
    // A pendulum among cart-poles, left with the cart-poles' chapter-3 law.
    (
        "ch3_ex2.toml",
        "agents=[{node=2,model={kind=\"pendulum\",nominal={mass=0.1,length=0.5}}}]",
        "agents.0.controller",
        "missing: the default controller does not fit this node's 1-DOF mechanical system (the BCF law needs a Brunovsky model",
    ),
    // A node's own controller that does not fit its plant.
    (
        "mixed_pendulums.toml",
        "agents.1.controller={kind=\"consensus\",gains=[1.0]}",
        "agents.1.controller.kind",
        "consensus needs an integrator model, not a 1-DOF mechanical system",
    ),
    // ... and one that fits but is broken, named down to the gain.
    (
        "mixed_pendulums.toml",
        "agents.1.controller.gamma_l2=-1.0",
        "agents.1.controller.gamma_l2",
        "positive finite",
    ),
];

#[test]
fn what_cannot_be_mixed_is_refused_with_the_reason() {
    for (file, set, field, fragment) in REFUSED {
        let e = match load(file, &[set]) {
            Ok(_) => panic!("{file} with {set} was accepted"),
            Err(e) => e,
        };
        assert_eq!(&e.field, field, "{file} {set}: {e}");
        assert!(e.message.contains(fragment), "{file} {set}: {e}");
    }
}
