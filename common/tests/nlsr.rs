//! The NLSR's algebraic loop (THEORY.md 4): the sampled default (neighbours'
//! accelerations one period old, as in the runtime) against its simultaneous solution
//! (`coop sim --nlsr simultaneous`), on example 5.6.

use crate::support::load;
use common::sim::{run_report_with, NlsrMode, NoObserver, SimError, SimReport};

fn sim(name: &str, overrides: &[&str], mode: NlsrMode) -> Result<SimReport, SimError> {
    let s = load(name, overrides).unwrap_or_else(|e| panic!("{e}"));
    run_report_with(&s, mode, &mut NoObserver)
}

const TEN_S: &str = "time.duration_s=10";

/// With exact parameters and no noise (the nominal law, Corollary 5.1) the one-period-old
/// accelerations are the only thing between the arms: solved simultaneously, an arm whose
/// only neighbours are followers (2, 3, 5) moves exactly as they do, while the sampled
/// loop leaves a synchronisation error of 1.3e-4 to 4e-4 rad (README, `--nlsr`).
#[test]
fn solving_the_loop_removes_the_nominal_synchronisation_error() {
    let name = "ch5_manipulators_nominal.toml";
    let sampled = sim(name, &[TEN_S], NlsrMode::Sampled).unwrap();
    let solved = sim(name, &[TEN_S], NlsrMode::Simultaneous).unwrap();
    let n = solved.nlsr.expect("the report of the iterations");
    eprintln!("{n:?}");
    assert_eq!(n.steps, 10_000);
    assert!(n.max_iterations < 200, "{n:?}");
    assert!(sampled.nlsr.is_none());
    for (a, b) in sampled.summary.agents.iter().zip(&solved.summary.agents) {
        eprintln!(
            "arm {}: sync RMS {:.3e} sampled, {:.3e} simultaneous; tracking RMS {:.3e}, {:.3e}",
            a.node,
            a.sync_error_rms_tail,
            b.sync_error_rms_tail,
            a.tracking_error_rms_tail,
            b.tracking_error_rms_tail
        );
        assert!(a.sync_error_rms_tail > 1e-4, "{a:?}");
        assert!(
            b.tracking_error_rms_tail < a.tracking_error_rms_tail,
            "{b:?}"
        );
        if [2, 3, 5].contains(&b.node) {
            assert!(b.sync_error_rms_tail < 1e-9, "{b:?}");
        }
    }
}

/// On the thesis example itself (uncertain arms, unit noise, NNs) the sampled default is
/// the solution to within a fraction of a percent: the tail RMS moves by less than 0.1 %
/// relative (measured 1e-5 to 8e-5 over 10 s, at most 1e-3 over 40 s).
#[test]
fn on_example_5_6_the_sampled_loop_is_close_to_the_solved_one() {
    let name = "ch5_manipulators.toml";
    let sampled = sim(name, &[TEN_S], NlsrMode::Sampled).unwrap();
    let solved = sim(name, &[TEN_S], NlsrMode::Simultaneous).unwrap();
    let n = solved.nlsr.unwrap();
    assert!(n.mean_iterations < 40.0, "{n:?}");
    for (a, b) in sampled.summary.agents.iter().zip(&solved.summary.agents) {
        let rel = (a.tracking_error_rms_tail - b.tracking_error_rms_tail).abs()
            / a.tracking_error_rms_tail;
        eprintln!("arm {}: tail RMS relative difference {rel:.2e}", a.node);
        assert!(rel > 0.0 && rel < 2e-3, "arm {}: {a:?} vs {b:?}", a.node);
    }
}

#[test]
fn the_solution_is_refused_where_it_has_no_meaning() {
    let netem = sim(
        "ch5_manipulators.toml",
        &[TEN_S, "netem.default.delay_ms=5"],
        NlsrMode::Simultaneous,
    );
    assert!(
        matches!(&netem, Err(SimError::Nlsr(m)) if m.contains("[netem]")),
        "{netem:?}"
    );
    let bcf = sim(
        "ch3_ex2.toml",
        &["time.duration_s=0.01"],
        NlsrMode::Simultaneous,
    );
    assert!(
        matches!(&bcf, Err(SimError::Nlsr(m)) if m.contains("node 1's law does not read")),
        "{bcf:?}"
    );
}
