//! Thesis 4.7 on `scenarios/ch4_auv.toml`: the NN-based canonical transformation steering
//! a REMUS 100 round a 100 m circle, against the same law with the NN switched off.

use crate::published::{at_most_worse, diverges_near, near, with_and_without};
use crate::support::load;
use common::models::auv::AuvParams;
use common::scenario::ModelSpec;
use common::sim::{run, NoObserver, SimObserver};
use common::telemetry::StepTelemetry;

/// README's "Underwater vehicle" figures, RMS of the horizontal position error with the NN
/// and without, over 0-10 s (the approach), 50-100 s (settled) and 600-800 s (the tail);
/// and with the NN the tail RMS of the depth error and of the worst of roll, pitch and yaw.
const XY_0_10: [f64; 2] = [0.21, 0.26];
const XY_50_100: [f64; 2] = [0.0066, 0.100];
const XY_TAIL: [f64; 2] = [0.0045, 0.100];
const DEPTH_TAIL: f64 = 0.0028;
const ATTITUDE_TAIL: f64 = 0.0008;

/// Sums of squared errors over a window `[from_s, to_s)`: horizontal, depth, and each of
/// roll, pitch, yaw.
#[derive(Default)]
struct Window {
    from_s: f64,
    to_s: f64,
    sq: [f64; 5],
    n: u32,
}

impl Window {
    fn rms(&self, i: usize) -> f64 {
        (self.sq[i] / f64::from(self.n)).sqrt()
    }
}

struct Windows([Window; 3]);

impl SimObserver for Windows {
    fn on_step(&mut self, tel: &StepTelemetry) {
        let e = &tel.tracking;
        for w in self
            .0
            .iter_mut()
            .filter(|w| (w.from_s..w.to_s).contains(&tel.t))
        {
            w.sq[0] += e[0] * e[0] + e[1] * e[1];
            for (c, sq) in w.sq.iter_mut().enumerate().skip(1) {
                *sq += e[c + 1] * e[c + 1];
            }
            w.n += 1;
        }
    }
}

/// The settled and the tail window of `ch4_auv.toml` with `overrides`, in a thread.
fn windows(overrides: &'static [&'static str]) -> std::thread::JoinHandle<Windows> {
    std::thread::spawn(move || {
        let s = load("ch4_auv.toml", overrides).unwrap_or_else(|e| panic!("{e}"));
        let mut w = Windows([
            Window {
                from_s: 0.0,
                to_s: 10.0,
                ..Window::default()
            },
            Window {
                from_s: 50.0,
                to_s: 100.0,
                ..Window::default()
            },
            Window {
                from_s: 600.0,
                to_s: f64::INFINITY,
                ..Window::default()
            },
        ]);
        run(&s, &mut w).unwrap_or_else(|e| panic!("ch4_auv {overrides:?}: {e}"));
        w
    })
}

#[test]
fn the_nn_learns_what_the_rigid_body_model_leaves_out() {
    let (nn, off) = (windows(&[]), windows(&["controller.nn.learning_rate=0"]));
    let (Windows([nn_0, nn_50, nn_tail]), Windows([off_0, off_50, off_tail])) =
        (nn.join().unwrap(), off.join().unwrap());
    let (nn, off) = (nn_tail.rms(0), off_tail.rms(0));
    let attitude = (2..5).map(|i| nn_tail.rms(i)).fold(0.0, f64::max);
    eprintln!(
        "horizontal error RMS, 50-100 s: {:.5} m with the NN, {:.5} m without; tail: {nn:.5} m, \
         {off:.5} m; tail depth {:.5} m, attitude {attitude:.5} rad",
        nn_50.rms(0),
        off_50.rms(0),
        nn_tail.rms(1)
    );
    // Thesis level (Fig. 4.6): on the circle to within a few centimetres, and the NN
    // clearly better than beta from the rigid body alone (whose error is the uncompensated
    // surge drag over Kp, about 1 N / 10 N/m).
    assert!(nn < 0.02, "{nn} m");
    assert!(
        off > 5.0 * nn,
        "{off} m without the NN against {nn} m with it"
    );
    let figure = "README: ch4_auv horizontal error RMS";
    eprintln!(
        "0-10 s: {:.4} m with the NN, {:.4} m without",
        nn_0.rms(0),
        off_0.rms(0)
    );
    near(nn_0.rms(0), XY_0_10[0], figure);
    near(off_0.rms(0), XY_0_10[1], figure);
    at_most_worse(nn_50.rms(0), XY_50_100[0], figure);
    at_most_worse(off_50.rms(0), XY_50_100[1], figure);
    at_most_worse(off, XY_TAIL[1], figure);
    with_and_without(nn, off, (XY_TAIL[0], XY_TAIL[1]), figure);
    at_most_worse(
        nn_tail.rms(1),
        DEPTH_TAIL,
        "README: ch4_auv depth error below 4 mm RMS",
    );
    at_most_worse(
        attitude,
        ATTITUDE_TAIL,
        "README: ch4_auv attitude errors below 2e-3 rad RMS",
    );
}

/// The gains the README says diverge: `Kp = 1` (every component) lets the vehicle turn
/// over at 129 s, `C = 50` diverges at once (0.93 s) on the 5 ms step.
#[test]
fn smaller_kp_or_larger_c_diverge_where_the_readme_says() {
    let runs: [(&'static str, f64); 2] = [
        ("controller.kp=[1.0]", 129.0),
        ("controller.c=[50.0]", 0.93),
    ];
    let handles: Vec<_> = runs
        .into_iter()
        .map(|(set, at_s)| {
            std::thread::spawn(move || {
                let s = load("ch4_auv.toml", &[set]).unwrap_or_else(|e| panic!("{e}"));
                let figure = format!("README: ch4_auv {set} diverges at {at_s} s");
                diverges_near(run(&s, &mut NoObserver), at_s, &figure);
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }
}

#[test]
fn the_scenario_flies_remus_100_as_cited() {
    let s = load("ch4_auv.toml", &[]).unwrap();
    let ModelSpec::Auv { params, .. } = s.spec.model else {
        panic!("ch4_auv.toml is not an AUV scenario");
    };
    assert_eq!(params, AuvParams::remus100());
}
