//! The NLSR's algebraic loop (THEORY.md 4): the sampled default (neighbours'
//! accelerations one period old, as in the runtime) against its simultaneous solution
//! (`coop sim --nlsr simultaneous`), on example 5.6 over its 40 s, the figures of README's
//! "`--nlsr`".

use crate::published::{at_least_fraction, at_most_worse, near};
use crate::support::load;
use common::sim::{run_report_with, NlsrMode, NoObserver, SimError, SimObserver, SimReport};
use common::telemetry::StepTelemetry;

/// Joint angles and controls of every arm at every step, `q[k * 5 + node - 1]` (rad) and
/// `u[...]` (N m).
struct Angles {
    dt: f64,
    q: Vec<[f64; 2]>,
    u: Vec<[f64; 2]>,
}

impl SimObserver for Angles {
    fn on_step(&mut self, tel: &StepTelemetry) {
        let k = (tel.t / self.dt).round() as usize;
        let i = k * 5 + tel.node as usize - 1;
        if i >= self.q.len() {
            self.q.resize(i + 1, [f64::NAN; 2]);
            self.u.resize(i + 1, [f64::NAN; 2]);
        }
        self.q[i] = [tel.state[0], tel.state[1]];
        self.u[i] = [tel.u[0], tel.u[1]];
    }
}

/// Largest difference of arm `arm` (0-based) between two runs' series `a` and `b`, over
/// the steps from `skip` on.
fn max_difference(a: &[[f64; 2]], b: &[[f64; 2]], arm: usize, skip: usize) -> f64 {
    a.iter()
        .zip(b)
        .skip(skip * 5 + arm)
        .step_by(5)
        .map(|(x, y)| (x[0] - y[0]).abs().max((x[1] - y[1]).abs()))
        .fold(0.0f64, f64::max)
}

/// `name` run both ways at once (two threads), with the joint angles of both.
fn both(name: &'static str) -> [(SimReport, Angles); 2] {
    let run = |mode| {
        std::thread::spawn(move || {
            let s = load(name, &[]).unwrap_or_else(|e| panic!("{e}"));
            let mut angles = Angles {
                dt: s.spec.time.control_dt_s,
                q: Vec::new(),
                u: Vec::new(),
            };
            let report = run_report_with(&s, mode, &mut angles)
                .unwrap_or_else(|e| panic!("{name} {mode:?}: {e}"));
            (report, angles)
        })
    };
    let (a, b) = (run(NlsrMode::Sampled), run(NlsrMode::Simultaneous));
    [a.join().unwrap(), b.join().unwrap()]
}

/// With exact parameters and no noise (the nominal law, Corollary 5.1) the one-period-old
/// accelerations are the only thing between the arms. Solved, an arm whose only
/// neighbours are followers (2, 3, 5) moves exactly as they do and every arm's tail
/// tracking error is 7.3e-5 rad; sampled, the synchronisation error is 1.5e-4 to 2.9e-4
/// rad and the tracking error 4.4e-4 to 8.0e-4 rad. The solution takes 89 iterations per
/// step.
#[test]
fn solving_the_loop_removes_the_nominal_synchronisation_error() {
    let [(sampled, _), (solved, _)] = both("ch5_manipulators_nominal.toml");
    let n = solved.nlsr.expect("the report of the iterations");
    eprintln!("{n:?}");
    assert_eq!(n.steps, 40_000);
    assert!(
        n.mean_iterations <= 2.0 * 89.0 && n.max_iterations < 300,
        "{n:?}"
    );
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
        // Within 2x of the README's ranges over the arms (the runs are deterministic).
        let arm = |what: &str| format!("README: ch5_manipulators_nominal {what}, arm {}", a.node);
        at_least_fraction(a.sync_error_rms_tail, 1.5e-4, &arm("sampled sync RMS"));
        at_most_worse(a.sync_error_rms_tail, 2.9e-4, &arm("sampled sync RMS"));
        at_least_fraction(
            a.tracking_error_rms_tail,
            4.4e-4,
            &arm("sampled tracking RMS"),
        );
        at_most_worse(
            a.tracking_error_rms_tail,
            8.0e-4,
            &arm("sampled tracking RMS"),
        );
        near(
            b.tracking_error_rms_tail,
            7.3e-5,
            &arm("solved tracking RMS"),
        );
        if [2, 3, 5].contains(&b.node) {
            at_most_worse(b.sync_error_rms_tail, 1e-12, &arm("solved sync RMS"));
        }
    }
}

/// On the thesis example itself (uncertain arms, unit noise, NNs) the sampled default is
/// the solution to within the noise: the tail RMS moves by at most 1e-3 relative, the
/// joint angles by 4.7e-4 to 9.4e-4 rad over the run, the controls by up to 3.2 N m after
/// the first 0.1 s, and the solution takes 26 iterations per step (28 at most).
#[test]
fn on_example_5_6_the_sampled_loop_is_close_to_the_solved_one() {
    let [(sampled, qa), (solved, qb)] = both("ch5_manipulators.toml");
    let n = solved.nlsr.unwrap();
    eprintln!("{n:?}");
    near(n.mean_iterations, 26.0, "README: 26 iterations per step");
    at_most_worse(
        f64::from(n.max_iterations),
        28.0,
        "README: 28 iterations at most",
    );
    assert_eq!(qa.q.len(), qb.q.len());
    let after = (0.1 / qa.dt).round() as usize;
    let du = (0..5)
        .map(|arm| max_difference(&qa.u, &qb.u, arm, after))
        .fold(0.0f64, f64::max);
    eprintln!("max |du| after 0.1 s: {du:.2} N m");
    near(du, 3.2, "README: the controls differ by up to 3.2 N m");
    for (i, (a, b)) in sampled
        .summary
        .agents
        .iter()
        .zip(&solved.summary.agents)
        .enumerate()
    {
        let rel = (a.tracking_error_rms_tail - b.tracking_error_rms_tail).abs()
            / a.tracking_error_rms_tail;
        let dq = max_difference(&qa.q, &qb.q, i, 0);
        eprintln!(
            "arm {}: tail RMS relative difference {rel:.2e}, max |dq| {dq:.2e} rad",
            a.node
        );
        assert!(rel > 0.0 && rel < 2e-3, "arm {}: {a:?} vs {b:?}", a.node);
        let figure = format!(
            "README: the angles differ by 4.7e-4 to 9.4e-4 rad, arm {}",
            a.node
        );
        at_least_fraction(dq, 4.7e-4, &figure);
        at_most_worse(dq, 9.4e-4, &figure);
    }
}

#[test]
fn the_solution_is_refused_where_it_has_no_meaning() {
    let sim = |name: &str, overrides: &[&str]| -> Result<SimReport, SimError> {
        let s = load(name, overrides).unwrap_or_else(|e| panic!("{e}"));
        run_report_with(&s, NlsrMode::Simultaneous, &mut NoObserver)
    };
    let netem = sim(
        "ch5_manipulators.toml",
        &["time.duration_s=1", "netem.default.delay_ms=5"],
    );
    assert!(
        matches!(&netem, Err(SimError::NlsrRefused(m)) if m.contains("[netem]")),
        "{netem:?}"
    );
    let bcf = sim("ch3_ex2.toml", &["time.duration_s=0.01"]);
    assert!(
        matches!(&bcf, Err(SimError::NlsrRefused(m)) if m.contains("node 1's law does not read")),
        "{bcf:?}"
    );
}
