//! Formation tracking (THEORY.md 5, thesis 6.3.1) on `scenarios/ch5_formation.toml`: the
//! five arms of example 5.6 each hold a joint-space offset `o_i` from the leader.

use crate::published::{at_most_worse, with_and_without};
use crate::support::load;
use common::sim::{run, SimObserver};
use common::telemetry::StepTelemetry;

/// Per arm (node 1..=5), the tail RMS of `q_i - o_i - q_0` behind README's formation
/// figure ("0.056-0.096 rad").
const TAIL_RMS: [f64; 5] = [0.0563, 0.0811, 0.0894, 0.0636, 0.0963];

/// Sums the tracking error `q_i - o_i - q_0` (both joints) over the tail, per node.
struct TailMean {
    from_s: f64,
    sum: [[f64; 2]; 5],
    n: [u32; 5],
}

impl SimObserver for TailMean {
    fn on_step(&mut self, tel: &StepTelemetry) {
        if tel.t >= self.from_s {
            let k = tel.node as usize - 1;
            for c in 0..2 {
                self.sum[k][c] += tel.tracking[c];
            }
            self.n[k] += 1;
        }
    }
}

#[test]
fn five_arms_hold_their_joint_space_offsets() {
    let s = load("ch5_formation.toml", &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut tail = TailMean {
        from_s: 30.0,
        sum: [[0.0; 2]; 5],
        n: [0; 5],
    };
    let summary = run(&s, &mut tail).unwrap_or_else(|e| panic!("{e}"));
    for (k, a) in summary.agents.iter().enumerate() {
        let node = k as u32 + 1;
        let o = s.offset(node);
        let mean = tail.sum[k].map(|v| v / f64::from(tail.n[k]));
        eprintln!(
            "arm {node}: offset ({:.3}, {:.3}), tail RMS |q - o - q_0| {:.4}, tail mean of q - o - q_0 ({:.4}, {:.4})",
            o[0], o[1], a.tracking_error_rms_tail, mean[0], mean[1]
        );
        // Thesis level: every arm settles into its place, well inside the distance to the
        // next place of the pentagon (2 x 0.5 sin(pi/5) = 0.59 rad), and the tracking
        // error has no bias beyond a small fraction of the offset: it tracks q_0 + o_i,
        // not q_0 (that would leave a mean error of -o_i, 0.5 rad long).
        assert!(a.tracking_error_rms_tail < 0.2, "arm {node}: {a:?}");
        assert!(
            mean[0].hypot(mean[1]) < 0.1,
            "arm {node}: tail mean of q - o - q_0 is {mean:?}"
        );
        // README: "below 0.03 rad on each joint" (measured at most 0.027), within 2x.
        assert!(
            mean.iter().all(|m| m.abs() < 0.06),
            "arm {node}: tail mean of q - o - q_0 is {mean:?}"
        );
        at_most_worse(
            a.tracking_error_rms_tail,
            TAIL_RMS[k],
            &format!("README: ch5_formation tail RMS 0.056-0.096 rad, arm {node}"),
        );
    }
}

#[test]
fn no_offset_is_the_example_without_formation() {
    // Offsets of zero are the thesis example, bit for bit: the formation path adds 0.
    let zero: Vec<String> = (0..5)
        .map(|k| format!("agents.{k}.offset=[0.0, 0.0]"))
        .collect();
    let zero: Vec<&str> = zero.iter().map(String::as_str).collect();
    let mut with_zero = load("ch5_formation.toml", &zero).unwrap();
    with_zero.spec.time.duration_s = 2.0;
    let mut plain = load("ch5_manipulators.toml", &[]).unwrap();
    plain.spec.time.duration_s = 2.0;
    let a = run(&with_zero, &mut common::sim::NoObserver).unwrap();
    let b = run(&plain, &mut common::sim::NoObserver).unwrap();
    for (x, y) in a.agents.iter().zip(&b.agents) {
        assert_eq!(
            x.tracking_error_rms_tail.to_bits(),
            y.tracking_error_rms_tail.to_bits()
        );
        assert_eq!(
            x.sync_error_rms_tail.to_bits(),
            y.sync_error_rms_tail.to_bits()
        );
    }
}

/// README's `auv_formation` figures: tail RMS of `eta_i - o_i - eta_0` per vehicle, with
/// the NNs and with them off.
const AUV_TAIL_RMS: [f64; 3] = [0.00546, 0.00911, 0.01048];
const AUV_TAIL_RMS_NO_NN: [f64; 3] = [0.1000, 0.1992, 0.2495];

#[test]
fn three_underwater_vehicles_hold_their_line() {
    // The two 800 s runs side by side (each about 7 s in the test profile).
    let sim = |overrides: &'static [&'static str]| {
        std::thread::spawn(move || {
            let s = load("auv_formation.toml", overrides).unwrap_or_else(|e| panic!("{e}"));
            run(&s, &mut common::sim::NoObserver).unwrap_or_else(|e| panic!("{e}"))
        })
    };
    let (with, without) = (sim(&[]), sim(&["controller.nn.learning_rate=0"]));
    let (with, without) = (with.join().unwrap(), without.join().unwrap());
    for (k, (a, b)) in with.agents.iter().zip(&without.agents).enumerate() {
        eprintln!(
            "vehicle {}: tail RMS {:.5} with the NNs, {:.5} without",
            a.node, a.tracking_error_rms_tail, b.tracking_error_rms_tail
        );
        // Every vehicle in its place of the line to a few centimetres, against 15 m
        // between places.
        assert!(a.tracking_error_rms_tail < 0.05, "{a:?}");
        let figure = format!("README: auv_formation tail RMS, vehicle {}", a.node);
        with_and_without(
            a.tracking_error_rms_tail,
            b.tracking_error_rms_tail,
            (AUV_TAIL_RMS[k], AUV_TAIL_RMS_NO_NN[k]),
            &figure,
        );
    }
}
