//! Per-agent figures from the series: the `coop sim` summary (same code, so the same
//! definitions), figures over chosen windows, settling time and control effort.

use super::series::{norm, AgentSeries};
use common::metrics::{AgentSummary, SummaryAccumulator};
use serde::Serialize;

/// The `coop sim --summary-json` figures of one agent over the analysed horizon
/// (`horizon_s`, s): [`SummaryAccumulator`] fed exactly as the simulator feeds it (every
/// step; a step without tracking error counts in the sync and control figures, as in the
/// windows, and in `tail_steps` but not `tail_tracked_steps`). A step that starts at or
/// after `last_start_s` (s) counts only its control: the caller puts it half a period
/// before the end of the last period analysed, which is the run's last period for a
/// complete run (past the horizon when the horizon is not a whole number of periods, as
/// in the simulator) and the horizon of an incomplete one (where an agent that ran longer
/// than the one cut first keeps its tail to the same periods as every other agent).
pub fn summary(
    a: &AgentSeries,
    (horizon_s, last_start_s): (f64, f64),
    tail_fraction: f64,
) -> AgentSummary {
    let mut acc = SummaryAccumulator::for_horizon(horizon_s, tail_fraction);
    let dim = a.dim;
    for k in 0..a.t.len() {
        let (t, e, u) = (a.t[k], &a.e[k][..dim], &a.u[k][..dim]);
        match &a.tracking[k] {
            _ if t >= last_start_s => acc.record_control(u),
            Some(tr) => acc.record(t, &tr[..dim], e, u),
            None => {
                acc.record_untracked(t, e, u);
            }
        }
    }
    acc.finish(a.node)
}

/// A time window `[start_s, end_s)` of scenario time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Window {
    /// Start, s (inclusive).
    pub start_s: f64,
    /// End, s (exclusive).
    pub end_s: f64,
}

impl std::str::FromStr for Window {
    type Err = String;

    /// Parses `START:END` (seconds, `START < END`, both finite and >= 0).
    fn from_str(s: &str) -> Result<Self, String> {
        let (a, b) = s
            .split_once(':')
            .ok_or_else(|| format!("window {s:?} must be START:END in seconds, e.g. 30:40"))?;
        let parse = |x: &str| {
            x.trim()
                .parse::<f64>()
                .map_err(|e| format!("window {s:?}: {x:?} is not a number ({e})"))
        };
        let (start_s, end_s) = (parse(a)?, parse(b)?);
        // Written so that NaN fails.
        if !(start_s >= 0.0 && end_s > start_s && end_s.is_finite()) {
            return Err(format!(
                "window {s:?}: need 0 <= START < END, finite (got {start_s}:{end_s})"
            ));
        }
        Ok(Window { start_s, end_s })
    }
}

/// RMS and max of a norm over some samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RmsMax {
    /// Root mean square.
    pub rms: f64,
    /// Largest value.
    pub max: f64,
    /// Samples counted.
    pub samples: u64,
}

#[derive(Default)]
struct RmsMaxAcc {
    sq: f64,
    max: f64,
    n: u64,
}

impl RmsMaxAcc {
    fn add(&mut self, x: f64) {
        self.sq += x * x;
        self.max = self.max.max(x);
        self.n += 1;
    }

    /// The figures; over no sample they are not measured (NaN: `-` in tables, `null`
    /// in JSON), not 0.
    fn finish(&self) -> RmsMax {
        let measured = |x: f64| if self.n == 0 { f64::NAN } else { x };
        RmsMax {
            rms: measured((self.sq / self.n.max(1) as f64).sqrt()),
            max: measured(self.max),
            samples: self.n,
        }
    }
}

/// One agent's figures over one window (norms over position components).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WindowFigures {
    /// Follower id.
    pub node: u32,
    /// `|x_i - x_0|` (position part), over steps where it is known.
    pub tracking: RmsMax,
    /// `|e_i|`.
    pub sync: RmsMax,
    /// `|u_i|`.
    pub control: RmsMax,
}

/// Figures of `a` over the steps with `w.start_s <= t < w.end_s`.
pub fn window(a: &AgentSeries, w: Window) -> WindowFigures {
    let (mut tr, mut sy, mut u) = (
        RmsMaxAcc::default(),
        RmsMaxAcc::default(),
        RmsMaxAcc::default(),
    );
    for k in 0..a.t.len() {
        let t = a.t[k];
        if t + 1e-9 < w.start_s || t + 1e-9 >= w.end_s {
            continue;
        }
        if let Some(x) = &a.tracking[k] {
            tr.add(norm(x, a.dim));
        }
        sy.add(norm(&a.e[k], a.dim));
        u.add(norm(&a.u[k], a.dim));
    }
    WindowFigures {
        node: a.node,
        tracking: tr.finish(),
        sync: sy.finish(),
        control: u.finish(),
    }
}

/// How the settling threshold is chosen.
#[derive(Clone, Copy, Debug)]
pub enum SettleRule {
    /// An absolute threshold on `|x_i - x_0|`, position units.
    Absolute(f64),
    /// A fraction of the agent's peak `|x_i - x_0|` over the run.
    FractionOfPeak(f64),
}

/// When an agent's tracking error settled.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Settling {
    /// Follower id.
    pub node: u32,
    /// Peak `|x_i - x_0|` over the run, position units.
    pub peak: f64,
    /// Threshold used, position units.
    pub threshold: f64,
    /// First time after which `|x_i - x_0| < threshold` at every later step, s; `None`
    /// when the last step is still at or above it.
    pub settling_time_s: Option<f64>,
}

/// Settling time of `a` under `rule`.
pub fn settling(a: &AgentSeries, rule: SettleRule) -> Settling {
    let norms: Vec<(f64, f64)> =
        a.t.iter()
            .zip(&a.tracking)
            .filter_map(|(&t, x)| x.as_ref().map(|x| (t, norm(x, a.dim))))
            .collect();
    // No tracked step: nothing measured (NaN), not a peak of 0.
    let peak = if norms.is_empty() {
        f64::NAN
    } else {
        norms.iter().map(|&(_, n)| n).fold(0.0, f64::max)
    };
    let threshold = match rule {
        SettleRule::Absolute(x) => x,
        SettleRule::FractionOfPeak(f) => f * peak,
    };
    // Unsettled: at or above the threshold, and not exactly 0 (an agent that tracks
    // exactly, peak 0, is settled from its first step, not never).
    let settling_time_s = match norms.iter().rposition(|&(_, n)| n >= threshold && n > 0.0) {
        None => norms.first().map(|&(t, _)| t),
        Some(last) => norms.get(last + 1).map(|&(t, _)| t),
    };
    Settling {
        node: a.node,
        peak,
        threshold,
        settling_time_s,
    }
}

/// Control effort of one agent over the whole run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Effort {
    /// Follower id.
    pub node: u32,
    /// RMS of `|u_i|` over every step.
    pub u_rms: f64,
    /// Max of `|u_i|`.
    pub u_max: f64,
    /// `sum |u_i|^2 dt` over the steps: the integral of `|u|^2` with `u` held over each
    /// step (as the plant sees it), (input unit)^2 s. In a real-time run the step after
    /// skipped ticks counts one period, though its plant held that control over the
    /// skipped ones too (the records do not say where a step's plant started, and a
    /// restarted agent's gap is no held control): the integral is short by at most the
    /// skipped periods' share, which the process table's `skipped` bounds.
    pub u_sq_integral: f64,
}

/// Control effort of `a` with control period `dt` (s).
pub fn effort(a: &AgentSeries, dt: f64) -> Effort {
    let mut acc = RmsMaxAcc::default();
    for u in &a.u {
        acc.add(norm(u, a.dim));
    }
    let f = acc.finish();
    Effort {
        node: a.node,
        u_rms: f.rms,
        u_max: f.max,
        // Like the RMS and max: over no step, not measured.
        u_sq_integral: if f.samples == 0 {
            f64::NAN
        } else {
            acc.sq * dt
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agent(errors: &[f64]) -> AgentSeries {
        let n = errors.len();
        let v = |x: f64| {
            let mut v = [0.0; common::sample::MAX_DIM];
            v[0] = x;
            v
        };
        AgentSeries {
            node: 1,
            dim: 1,
            t: (0..n).map(|k| k as f64 * 0.1).collect(),
            tracking: errors.iter().map(|&x| Some(v(x))).collect(),
            e: vec![v(0.0); n],
            u: vec![v(0.0); n],
            indicator: vec![f64::NAN; n],
            position: vec![None; n],
            from_control_step: 0,
            without_tracking: 0,
        }
    }

    #[test]
    fn settling_is_after_the_last_step_at_or_above_the_threshold() {
        let s = settling(
            &agent(&[1.0, 0.5, 0.2, 0.01, 0.02]),
            SettleRule::FractionOfPeak(0.1),
        );
        assert_eq!(
            (s.peak, s.settling_time_s),
            (1.0, Some(0.30000000000000004))
        );
        let never = settling(&agent(&[1.0, 0.5, 0.2]), SettleRule::Absolute(0.1));
        assert_eq!(never.settling_time_s, None);
        // Exact tracking: peak 0, settled from the first step.
        let exact = settling(&agent(&[0.0, 0.0]), SettleRule::FractionOfPeak(0.1));
        assert_eq!((exact.peak, exact.settling_time_s), (0.0, Some(0.0)));
    }

    /// An agent with no step that knew the leader (never pinned, no path) and a run of no
    /// step at all: settling and effort are unmeasured (NaN, none), not a settled 0.
    #[test]
    fn settling_and_effort_over_no_step_are_unmeasured() {
        let mut blind = agent(&[0.3, 0.2]);
        blind.tracking = vec![None; 2];
        let s = settling(&blind, SettleRule::FractionOfPeak(0.1));
        assert!(s.peak.is_nan() && s.threshold.is_nan(), "{s:?}");
        assert_eq!(s.settling_time_s, None);
        let absolute = settling(&blind, SettleRule::Absolute(0.1));
        assert_eq!((absolute.threshold, absolute.settling_time_s), (0.1, None));
        // Its effort is measured: the steps ran, only the leader was unknown.
        assert_eq!(effort(&blind, 0.1).u_sq_integral, 0.0);
        let empty = agent(&[]);
        let e = effort(&empty, 0.1);
        assert!(
            e.u_rms.is_nan() && e.u_max.is_nan() && e.u_sq_integral.is_nan(),
            "{e:?}"
        );
        assert_eq!(
            settling(&empty, SettleRule::Absolute(0.1)).settling_time_s,
            None
        );
    }
}
