//! Run summaries: per-agent tracking and synchronisation errors over the tail of the
//! horizon and the peak control, the contract of `coop sim --summary-json` and of
//! `coop launch`.

use serde::{Deserialize, Serialize};

/// Per-agent figures. Norms are Euclidean over the position components; "tail" is the
/// last `metrics.tail_fraction` (default 25 %) of the horizon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentSummary {
    /// Follower id.
    pub node: u32,
    /// RMS over the tail of `|position part of x_i - x_0|` (q for mechanical agents,
    /// x_{i,1} for Brunovsky agents; `x_i - o_i - x_0` in a formation).
    pub tracking_error_rms_tail: f64,
    /// Max over the tail of the same.
    pub tracking_error_max_tail: f64,
    /// RMS over the tail of `|position part of e_i|`.
    pub sync_error_rms_tail: f64,
    /// Max over the tail of the same.
    pub sync_error_max_tail: f64,
    /// Max over the whole run of `|u_i|`.
    pub u_max: f64,
}

/// A run's summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Horizon, s.
    pub duration_s: f64,
    /// One entry per follower, ascending node id.
    pub agents: Vec<AgentSummary>,
}

impl RunSummary {
    /// The per-agent table printed by `coop sim` and `coop launch`.
    pub fn table(&self) -> String {
        let mut out = format!(
            "scenario {} ({} s)\n{:>5} {:>14} {:>14} {:>14} {:>14} {:>10}\n",
            self.scenario,
            self.duration_s,
            "node",
            "track_rms_tail",
            "track_max_tail",
            "sync_rms_tail",
            "sync_max_tail",
            "u_max"
        );
        for a in &self.agents {
            out += &format!(
                "{:>5} {:>14.6} {:>14.6} {:>14.6} {:>14.6} {:>10.3}\n",
                a.node,
                a.tracking_error_rms_tail,
                a.tracking_error_max_tail,
                a.sync_error_rms_tail,
                a.sync_error_max_tail,
                a.u_max
            );
        }
        out
    }
}

/// Running sums for one agent; `record` is allocation-free.
#[derive(Clone, Copy, Debug)]
pub struct SummaryAccumulator {
    tail_start_s: f64,
    n_tail: u64,
    track_sq: f64,
    track_max: f64,
    sync_sq: f64,
    sync_max: f64,
    u_max: f64,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl SummaryAccumulator {
    /// Samples at `t >= tail_start_s` count towards the tail figures.
    pub fn new(tail_start_s: f64) -> Self {
        SummaryAccumulator {
            tail_start_s,
            n_tail: 0,
            track_sq: 0.0,
            track_max: 0.0,
            sync_sq: 0.0,
            sync_max: 0.0,
            u_max: 0.0,
        }
    }

    /// Tail start for a horizon and tail fraction.
    pub fn for_horizon(duration_s: f64, tail_fraction: f64) -> Self {
        Self::new(duration_s * (1.0 - tail_fraction))
    }

    /// Adds one instant: position tracking error, position sync error, control.
    pub fn record(&mut self, t: f64, tracking: &[f64], sync: &[f64], u: &[f64]) {
        self.u_max = self.u_max.max(norm(u));
        // Small tolerance so that t = 0.75 T on a grid counts whatever the rounding.
        if t + 1e-9 >= self.tail_start_s {
            let (tr, sy) = (norm(tracking), norm(sync));
            self.n_tail += 1;
            self.track_sq += tr * tr;
            self.track_max = self.track_max.max(tr);
            self.sync_sq += sy * sy;
            self.sync_max = self.sync_max.max(sy);
        }
    }

    /// Adds only a control value (when the tracking error is computed elsewhere).
    pub fn record_control(&mut self, u: &[f64]) {
        self.u_max = self.u_max.max(norm(u));
    }

    /// Samples counted in the tail.
    pub fn tail_samples(&self) -> u64 {
        self.n_tail
    }

    /// The figures so far.
    pub fn finish(&self, node: u32) -> AgentSummary {
        let n = self.n_tail.max(1) as f64;
        AgentSummary {
            node,
            tracking_error_rms_tail: (self.track_sq / n).sqrt(),
            tracking_error_max_tail: self.track_max,
            sync_error_rms_tail: (self.sync_sq / n).sqrt(),
            sync_error_max_tail: self.sync_max,
            u_max: self.u_max,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tail_only_counts_late_samples() {
        let mut a = SummaryAccumulator::for_horizon(4.0, 0.25);
        a.record(0.0, &[10.0], &[10.0], &[3.0, 4.0]);
        a.record(3.0, &[3.0, 4.0], &[1.0], &[0.0]);
        a.record(3.5, &[0.0, 0.0], &[1.0], &[0.0]);
        let s = a.finish(2);
        assert_eq!(s.u_max, 5.0);
        assert_eq!(s.tracking_error_max_tail, 5.0);
        assert!((s.tracking_error_rms_tail - (25.0f64 / 2.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.sync_error_rms_tail, 1.0);
        assert_eq!(a.tail_samples(), 2);
    }
}
