//! Run summaries: per-agent tracking and synchronisation errors over the tail of the
//! horizon and the peak control, the contract of `coop sim --summary-json` and of
//! `coop launch`.

use serde::{Deserialize, Serialize};

/// Per-agent figures. Norms are Euclidean over the position components; "tail" is the
/// last `metrics.tail_fraction` (default 25 %) of the horizon. A figure that is not
/// finite (an agent whose `u` overflowed as it diverged) is `null` in JSON and reads back
/// as `+inf` ([`magnitude`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentSummary {
    /// Follower id.
    pub node: u32,
    /// RMS over the tail of `|position part of x_i - x_0|` (q for mechanical agents,
    /// x_{i,1} for Brunovsky agents; `x_i - o_i - x_0` in a formation).
    #[serde(with = "magnitude")]
    pub tracking_error_rms_tail: f64,
    /// Max over the tail of the same.
    #[serde(with = "magnitude")]
    pub tracking_error_max_tail: f64,
    /// RMS over the tail of `|position part of e_i|`.
    #[serde(with = "magnitude")]
    pub sync_error_rms_tail: f64,
    /// Max over the tail of the same.
    #[serde(with = "magnitude")]
    pub sync_error_max_tail: f64,
    /// Max over the whole run of `|u_i|`.
    #[serde(with = "magnitude")]
    pub u_max: f64,
    /// Steps in the tail: the sync figures are over these. 0 (a run stopped before its
    /// tail): the tail figures are not measured and read 0; tables print `-`. (Required
    /// in JSON: a summary without the count, from an older build, is refused rather than
    /// read as unmeasured.)
    pub tail_steps: u64,
    /// Steps in the tail with a known tracking error: the tracking figures are over these.
    /// 0 (nothing in the tail tracked, e.g. `coop analyze` of an unpinned agent without
    /// the leader's file): the tracking figures are not measured and read 0; tables
    /// print `-`.
    pub tail_tracked_steps: u64,
}

impl AgentSummary {
    /// Whether the tail's tracking figures were measured (`tail_tracked_steps > 0`).
    pub fn tracking_measured(&self) -> bool {
        self.tail_tracked_steps > 0
    }

    /// Whether the tail's sync figures were measured (`tail_steps > 0`).
    pub fn sync_measured(&self) -> bool {
        self.tail_steps > 0
    }

    /// This summary with the tail figures that were not measured set to NaN (they read 0),
    /// so that no worst-agent figure, mean or comparison takes them for a result.
    pub fn nan_if_unmeasured(&self) -> AgentSummary {
        let mut a = self.clone();
        if !a.tracking_measured() {
            (a.tracking_error_rms_tail, a.tracking_error_max_tail) = (f64::NAN, f64::NAN);
        }
        if !a.sync_measured() {
            (a.sync_error_rms_tail, a.sync_error_max_tail) = (f64::NAN, f64::NAN);
        }
        a
    }
}

/// The JSON form of a nonnegative figure (a norm, an RMS, a maximum): a number when it
/// is finite, else `null` (JSON has no infinity), which reads back as `+inf`, since a
/// magnitude that is not finite is unbounded whether it was `inf` or `NaN`. Without this
/// a summary or report of a diverged agent could be written but not read.
pub mod magnitude {
    use serde::{Deserialize, Deserializer, Serializer};

    /// `x`, or `null` when it is not finite.
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_finite() {
            s.serialize_f64(*x)
        } else {
            s.serialize_none()
        }
    }

    /// A number, or `+inf` for `null`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

/// `x` right-aligned in `width` columns with `decimals` decimals, `-` for NaN (a figure
/// that was not measured), in scientific notation from 1e6 on (a diverging run's figures
/// would otherwise print in a hundred digits): the cells of the summary tables.
pub fn cell(x: f64, width: usize, decimals: usize) -> String {
    if x.is_nan() {
        format!("{:>width$}", "-")
    } else if x.abs() >= 1e6 && x.is_finite() {
        format!("{x:>width$.3e}")
    } else {
        format!("{x:>width$.decimals$}")
    }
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
        // A figure over no step is not 0: `-`.
        for a in self.agents.iter().map(AgentSummary::nan_if_unmeasured) {
            out += &format!(
                "{:>5} {} {} {} {} {}\n",
                a.node,
                cell(a.tracking_error_rms_tail, 14, 6),
                cell(a.tracking_error_max_tail, 14, 6),
                cell(a.sync_error_rms_tail, 14, 6),
                cell(a.sync_error_max_tail, 14, 6),
                cell(a.u_max, 10, 3)
            );
        }
        out
    }
}

/// Running sums for one agent; `record` is allocation-free.
#[derive(Clone, Copy, Debug)]
pub struct SummaryAccumulator {
    tail_start_s: f64,
    /// Tail steps (the sync figures' count).
    n_tail: u64,
    /// Tail steps with a tracking error (the tracking figures' count).
    n_tracked: u64,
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
            n_tracked: 0,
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
        if self.record_untracked(t, sync, u) {
            let tr = norm(tracking);
            self.n_tracked += 1;
            self.track_sq += tr * tr;
            self.track_max = self.track_max.max(tr);
        }
    }

    /// Adds an instant whose tracking error is not known (`coop analyze` without the
    /// leader's sample at that time): its sync error and control count, as in
    /// [`SummaryAccumulator::record`]. Whether the instant is in the tail.
    pub fn record_untracked(&mut self, t: f64, sync: &[f64], u: &[f64]) -> bool {
        self.u_max = self.u_max.max(norm(u));
        // Small tolerance so that t = 0.75 T on a grid counts whatever the rounding.
        let in_tail = t + 1e-9 >= self.tail_start_s;
        if in_tail {
            let sy = norm(sync);
            self.n_tail += 1;
            self.sync_sq += sy * sy;
            self.sync_max = self.sync_max.max(sy);
        }
        in_tail
    }

    /// Adds only a control value (a step past the analysed horizon).
    pub fn record_control(&mut self, u: &[f64]) {
        self.u_max = self.u_max.max(norm(u));
    }

    /// The figures so far.
    pub fn finish(&self, node: u32) -> AgentSummary {
        let rms = |sq: f64, n: u64| (sq / n.max(1) as f64).sqrt();
        AgentSummary {
            node,
            tracking_error_rms_tail: rms(self.track_sq, self.n_tracked),
            tracking_error_max_tail: self.track_max,
            sync_error_rms_tail: rms(self.sync_sq, self.n_tail),
            sync_error_max_tail: self.sync_max,
            u_max: self.u_max,
            tail_steps: self.n_tail,
            tail_tracked_steps: self.n_tracked,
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
        assert_eq!((s.tail_steps, s.tail_tracked_steps), (2, 2));
    }

    /// An untracked tail step counts in the sync figures only; a tail without any
    /// tracked step prints `-`, not 0, for the tracking figures.
    #[test]
    fn untracked_steps_count_in_sync_only_and_unmeasured_figures_print_a_dash() {
        let mut a = SummaryAccumulator::for_horizon(4.0, 0.25);
        a.record_untracked(3.0, &[3.0], &[0.0]);
        a.record_untracked(3.5, &[4.0], &[0.0]);
        let s = a.finish(1);
        assert_eq!((s.tail_steps, s.tail_tracked_steps), (2, 0));
        assert!((s.sync_error_rms_tail - 12.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.sync_error_max_tail, 4.0);
        let table = RunSummary {
            scenario: "s".into(),
            duration_s: 4.0,
            agents: vec![s],
        }
        .table();
        let row = table.lines().nth(2).unwrap();
        let cells: Vec<_> = row.split_whitespace().collect();
        assert_eq!(
            cells[..5],
            ["1", "-", "-", "3.535534", "4.000000"],
            "{table}"
        );
        a.record(3.9, &[1.0], &[0.0], &[0.0]);
        let s = a.finish(1);
        assert_eq!((s.tail_steps, s.tail_tracked_steps), (3, 1));
        assert_eq!(s.tracking_error_rms_tail, 1.0);
    }

    /// A diverged agent's summary (`u` overflowed) is written and read back: its
    /// non-finite figures as `null` in JSON and `+inf` after, the finite ones exactly.
    #[test]
    fn non_finite_figures_round_trip_through_json_as_unbounded() {
        let s = AgentSummary {
            node: 3,
            tracking_error_rms_tail: f64::NAN,
            tracking_error_max_tail: f64::NEG_INFINITY,
            sync_error_rms_tail: 0.125,
            sync_error_max_tail: 0.25,
            u_max: f64::INFINITY,
            tail_steps: 2,
            tail_tracked_steps: 2,
        };
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"u_max\":null"), "{json}");
        let back: AgentSummary = serde_json::from_str(&json).unwrap();
        assert_eq!(back.u_max, f64::INFINITY);
        assert_eq!(back.tracking_error_max_tail, f64::INFINITY);
        assert_eq!(back.tracking_error_rms_tail, f64::INFINITY);
        assert_eq!(back.sync_error_rms_tail, s.sync_error_rms_tail);
        assert_eq!(back.sync_error_max_tail, 0.25);
        assert_eq!(back.tail_steps, 2);
        // A number where a figure belongs is still required to be one.
        let bad = json.replace("\"u_max\":null", "\"u_max\":\"big\"");
        assert!(serde_json::from_str::<AgentSummary>(&bad).is_err());
    }
}
