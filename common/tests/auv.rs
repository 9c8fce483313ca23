//! Thesis 4.7 on `scenarios/ch4_auv.toml`: the NN-based canonical transformation steering
//! a REMUS 100 round a 100 m circle, against the same law with the NN switched off.

use crate::published::{at_most_worse, ratio_at_least};
use crate::support::load;
use common::models::auv::AuvParams;
use common::scenario::ModelSpec;
use common::sim::{run, SimObserver};
use common::telemetry::StepTelemetry;

/// README's "Underwater vehicle" figures: tail (600-800 s) RMS of the horizontal position
/// error 0.0045 m with the NN, 0.100 m without.
const TAIL_XY_RMS: f64 = 0.0045;
const TAIL_XY_RMS_NO_NN: f64 = 0.100;

/// RMS of the horizontal position error `|(x, y) - (x_d, y_d)|` from `from_s` on.
struct HorizontalError {
    from_s: f64,
    sum_sq: f64,
    n: u32,
}

impl SimObserver for HorizontalError {
    fn on_step(&mut self, tel: &StepTelemetry) {
        if tel.t >= self.from_s {
            self.sum_sq += tel.tracking[0].powi(2) + tel.tracking[1].powi(2);
            self.n += 1;
        }
    }
}

fn tail_xy_rms(overrides: &[&str]) -> (f64, f64) {
    let s = load("ch4_auv.toml", overrides).unwrap_or_else(|e| panic!("{e}"));
    let mut h = HorizontalError {
        from_s: 600.0,
        sum_sq: 0.0,
        n: 0,
    };
    let summary = run(&s, &mut h).unwrap_or_else(|e| panic!("ch4_auv {overrides:?}: {e}"));
    (
        (h.sum_sq / f64::from(h.n)).sqrt(),
        summary.agents[0].tracking_error_rms_tail,
    )
}

#[test]
fn the_nn_learns_what_the_rigid_body_model_leaves_out() {
    let (nn, nn_all) = tail_xy_rms(&[]);
    let (off, off_all) = tail_xy_rms(&["controller.nn.learning_rate=0"]);
    eprintln!(
        "tail RMS horizontal error: {nn:.5} m with the NN, {off:.5} m without \
         (all six components: {nn_all:.5}, {off_all:.5})"
    );
    // Thesis level (Fig. 4.6): on the circle to within a few centimetres, and the NN
    // clearly better than beta from the rigid body alone (whose error is the uncompensated
    // surge drag over Kp, about 1 N / 10 N/m).
    assert!(nn < 0.02, "{nn} m");
    assert!(
        off > 5.0 * nn,
        "{off} m without the NN against {nn} m with it"
    );
    let figure = "README: ch4_auv tail RMS horizontal error 0.0045 m with the NN, 0.100 m without";
    at_most_worse(nn, TAIL_XY_RMS, figure);
    ratio_at_least(off, nn, TAIL_XY_RMS_NO_NN / TAIL_XY_RMS, figure);
}

#[test]
fn the_scenario_flies_remus_100_as_cited() {
    let s = load("ch4_auv.toml", &[]).unwrap();
    let ModelSpec::Auv { params, .. } = s.spec.model else {
        panic!("ch4_auv.toml is not an AUV scenario");
    };
    assert_eq!(params, AuvParams::remus100());
}
