//! The stability verdict of a run and of a point: converged, bounded or diverged, by the
//! rule in [`RULE`] (also in `coop sweep --help` and `cli/SWEEP.md`).

use super::metrics::RunMetrics;
use super::run::Outcome;
use common::scenario::Scenario;
use serde::Serialize;

/// The verdict rule, as `--help` and `sweep.json` state it.
pub const RULE: &str = "\
Verdict of a run (worst agent: the largest figure over the followers):
  diverged   the simulator stopped on a non-finite state, or a figure is not finite (or
             not measured: an agent with no step in the tail), or the tail max tracking
             error |x_i - x_0| is above DIVERGED_ABOVE;
  converged  otherwise, when the tail RMS tracking error is below CONVERGED_BELOW;
  bounded    otherwise.
A point takes the worst verdict of its reps (diverged > bounded > converged).
Thresholds, in position units: CONVERGED_BELOW = --converged-below, default 0.1 R;
DIVERGED_ABOVE = --diverged-above, default 10 R, where R is the largest |x_0| (position
part of the leader) over the point's horizon to 3 significant digits, or 1 when the
leader rests at the origin.
\"Tail\" is the last metrics.tail_fraction (25 %) of the horizon.";

/// How a run or a point ended up, worst last (so `max` is the worst).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Tail RMS tracking error below the converged threshold.
    Converged,
    /// Neither converged nor diverged: finite, within the divergence threshold.
    Bounded,
    /// Non-finite state or figures, or a tail max tracking error above the threshold.
    Diverged,
}

impl Verdict {
    /// The name used in tables, CSV and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Converged => "converged",
            Verdict::Bounded => "bounded",
            Verdict::Diverged => "diverged",
        }
    }

    /// The verdict of one run under `t`.
    pub fn of_run(outcome: &Outcome, t: &Thresholds) -> Verdict {
        let m: &RunMetrics = match outcome {
            Outcome::Diverged { .. } => return Verdict::Diverged,
            Outcome::Finished(m) => m,
        };
        // A NaN figure is not finite, so it counts as diverged.
        if !m.all_finite() || m.tracking_max_tail > t.diverged_above {
            Verdict::Diverged
        } else if m.tracking_rms_tail < t.converged_below {
            Verdict::Converged
        } else {
            Verdict::Bounded
        }
    }
}

/// The two thresholds of the rule for one point, position units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Thresholds {
    /// A run converged when its worst tail RMS tracking error is below this.
    pub converged_below: f64,
    /// A run diverged when its worst tail max tracking error is above this.
    pub diverged_above: f64,
}

impl Thresholds {
    /// The thresholds for `scenario`: the options when given, else 0.1 R and 10 R with R
    /// the leader's reference size ([`reference_size`]). Refuses non-positive or
    /// non-finite thresholds and `converged_below >= diverged_above`.
    pub fn for_scenario(
        scenario: &Scenario,
        converged_below: Option<f64>,
        diverged_above: Option<f64>,
    ) -> Result<Thresholds, String> {
        let size = || reference_size(scenario);
        let t = Thresholds {
            converged_below: converged_below.unwrap_or_else(|| size() / 10.0),
            diverged_above: diverged_above.unwrap_or_else(|| 10.0 * size()),
        };
        for (flag, v) in [
            ("--converged-below", t.converged_below),
            ("--diverged-above", t.diverged_above),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{flag} must be a positive number (got {v})"));
            }
        }
        if t.converged_below >= t.diverged_above {
            return Err(format!(
                "the converged threshold {} must be below the diverged threshold {} \
                 (--converged-below, --diverged-above)",
                t.converged_below, t.diverged_above
            ));
        }
        Ok(t)
    }
}

/// R of the rule: the largest `|x_0|` (Euclidean norm of the leader's position part) at
/// the control instants of the horizon, to 3 significant digits (so that thresholds read
/// as 0.1, not 0.10000000000000003), or 1 when that is 0 (a leader resting at the origin
/// has no size to scale by).
pub fn reference_size(scenario: &Scenario) -> f64 {
    let mut leader = scenario.build_leader();
    let dim = scenario.family().dim();
    let dt = scenario.spec.time.control_dt_s;
    let mut peak: f64 = 0.0;
    for _ in 0..=scenario.steps() {
        let s = leader.sample();
        peak = peak.max(s.x[0][..dim].iter().map(|x| x * x).sum::<f64>().sqrt());
        leader.advance(dt);
    }
    if peak > 0.0 && peak.is_finite() {
        // Division by an exact power of ten rounds correctly; multiplying by 0.01 would not.
        let scale = 10f64.powi(2 - peak.log10().floor() as i32);
        (peak * scale).round() / scale
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(rms: f64, max: f64) -> Outcome {
        Outcome::Finished(RunMetrics {
            tracking_rms_tail: rms,
            tracking_max_tail: max,
            sync_rms_tail: 0.0,
            u_max: 1.0,
            delivered_fraction: None,
            dropped_fraction: None,
        })
    }

    #[test]
    fn the_rule_classifies_runs_and_points_take_the_worst() {
        let t = Thresholds {
            converged_below: 0.1,
            diverged_above: 10.0,
        };
        assert_eq!(Verdict::of_run(&metrics(0.05, 0.2), &t), Verdict::Converged);
        assert_eq!(Verdict::of_run(&metrics(0.1, 0.2), &t), Verdict::Bounded);
        assert_eq!(Verdict::of_run(&metrics(3.0, 10.5), &t), Verdict::Diverged);
        assert_eq!(
            Verdict::of_run(&metrics(f64::NAN, 0.1), &t),
            Verdict::Diverged
        );
        let diverged = Outcome::Diverged { node: 2, t_s: 1.5 };
        assert_eq!(Verdict::of_run(&diverged, &t), Verdict::Diverged);
        let reps = [Verdict::Converged, Verdict::Bounded, Verdict::Converged];
        assert_eq!(reps.iter().max(), Some(&Verdict::Bounded));
    }

    #[test]
    fn default_thresholds_scale_with_the_leader() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/ch5_manipulators.toml"
        ))
        .unwrap();
        let s = Scenario::from_str(&text, "ch5", &["time.duration_s=2".into()]).unwrap();
        // |(sin t, cos t)| = 1 at every instant (1.0000000000000002 at some).
        assert_eq!(reference_size(&s), 1.0);
        let t = Thresholds::for_scenario(&s, None, None).unwrap();
        assert_eq!((t.converged_below, t.diverged_above), (0.1, 10.0));
        assert!(Thresholds::for_scenario(&s, Some(0.5), Some(0.4)).is_err());
        assert!(Thresholds::for_scenario(&s, Some(f64::NAN), None).is_err());
    }
}
