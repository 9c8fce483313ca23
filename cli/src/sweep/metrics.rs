//! The figures of a run (worst agent, from the run's summary, and the network's delivered
//! and dropped fractions) and their spread over the reps of a point.

use common::metrics::RunSummary;
use common::network_report::NetworkReport;
use serde::Serialize;

/// One run's figures: the largest value over the followers of each per-agent figure of
/// [`common::metrics::AgentSummary`] (all of them are "larger is worse").
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunMetrics {
    /// Tail RMS of `|x_i - x_0|` (position part), position units (rad for the arms).
    pub tracking_rms_tail: f64,
    /// Tail max of `|x_i - x_0|`, position units.
    pub tracking_max_tail: f64,
    /// Tail RMS of the synchronisation error `|e_i|`, position units.
    pub sync_rms_tail: f64,
    /// Largest `|u_i|` over the run, input units (N m for the arms).
    pub u_max: f64,
    /// Samples delivered by the links over the samples offered whose fate is known at the
    /// end (offered minus still in flight), summed over every edge and pin (can exceed 1
    /// with duplication); in-process runs only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delivered_fraction: Option<f64>,
    /// Samples dropped by the links (any reason) over the same; in-process runs only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropped_fraction: Option<f64>,
}

impl RunMetrics {
    /// The worst-agent figures of `summary`, with the network's fractions if known.
    pub fn new(summary: &RunSummary, network: Option<&NetworkReport>) -> RunMetrics {
        // A figure over no step (an agent stopped before the tail) is NaN, not 0.
        let agents: Vec<_> = summary
            .agents
            .iter()
            .map(common::metrics::AgentSummary::nan_if_unmeasured)
            .collect();
        let worst = |f: fn(&common::metrics::AgentSummary) -> f64| {
            // NaN propagates (f64::max would hide it) so that the verdict sees it.
            agents.iter().map(f).fold(f64::NEG_INFINITY, |a, b| {
                if a.is_nan() || b.is_nan() {
                    f64::NAN
                } else {
                    a.max(b)
                }
            })
        };
        // Over the copies (samples and netem duplicates) whose link decided their fate by
        // the end: not those still on a link (in flight, or flushed at the end).
        let fraction = |part: fn(&common::network_report::EdgeReport) -> u64| {
            network.map(|n| {
                let settled: u64 = n
                    .edges
                    .iter()
                    .map(|e| (e.offered + e.duplicated).saturating_sub(e.in_flight + e.flushed))
                    .sum();
                let part: u64 = n.edges.iter().map(part).sum();
                part as f64 / settled.max(1) as f64
            })
        };
        RunMetrics {
            tracking_rms_tail: worst(|a| a.tracking_error_rms_tail),
            tracking_max_tail: worst(|a| a.tracking_error_max_tail),
            sync_rms_tail: worst(|a| a.sync_error_rms_tail),
            u_max: worst(|a| a.u_max),
            delivered_fraction: fraction(|e| e.delivered),
            dropped_fraction: fraction(|e| e.dropped.values().sum()),
        }
    }

    /// Whether every figure present is finite.
    pub fn all_finite(&self) -> bool {
        Metric::ALL
            .iter()
            .filter_map(|m| m.of(self))
            .all(f64::is_finite)
    }
}

/// A figure of [`RunMetrics`], for the generic parts (columns, plots, spreads).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// [`RunMetrics::tracking_rms_tail`].
    TrackingRmsTail,
    /// [`RunMetrics::tracking_max_tail`].
    TrackingMaxTail,
    /// [`RunMetrics::sync_rms_tail`].
    SyncRmsTail,
    /// [`RunMetrics::u_max`].
    UMax,
    /// [`RunMetrics::delivered_fraction`].
    DeliveredFraction,
    /// [`RunMetrics::dropped_fraction`].
    DroppedFraction,
}

impl Metric {
    /// Every figure, in column order.
    pub const ALL: [Metric; 6] = [
        Metric::TrackingRmsTail,
        Metric::TrackingMaxTail,
        Metric::SyncRmsTail,
        Metric::UMax,
        Metric::DeliveredFraction,
        Metric::DroppedFraction,
    ];

    /// Field name in JSON, CSV column prefix, plot file prefix.
    pub fn name(self) -> &'static str {
        match self {
            Metric::TrackingRmsTail => "tracking_rms_tail",
            Metric::TrackingMaxTail => "tracking_max_tail",
            Metric::SyncRmsTail => "sync_rms_tail",
            Metric::UMax => "u_max",
            Metric::DeliveredFraction => "delivered_fraction",
            Metric::DroppedFraction => "dropped_fraction",
        }
    }

    /// What it is, with its unit (plot axes, `sweep.json`).
    pub fn description(self) -> &'static str {
        match self {
            Metric::TrackingRmsTail => "worst agent's tail RMS |x_i - x_0| [position units]",
            Metric::TrackingMaxTail => "worst agent's tail max |x_i - x_0| [position units]",
            Metric::SyncRmsTail => "worst agent's tail RMS |e_i| [position units]",
            Metric::UMax => "largest |u_i| over the run and the agents [input units]",
            Metric::DeliveredFraction => {
                "samples delivered / offered (not in flight), all edges [1]"
            }
            Metric::DroppedFraction => "samples dropped / offered (not in flight), all edges [1]",
        }
    }

    /// The value in `m`, if the run has it.
    pub fn of(self, m: &RunMetrics) -> Option<f64> {
        match self {
            Metric::TrackingRmsTail => Some(m.tracking_rms_tail),
            Metric::TrackingMaxTail => Some(m.tracking_max_tail),
            Metric::SyncRmsTail => Some(m.sync_rms_tail),
            Metric::UMax => Some(m.u_max),
            Metric::DeliveredFraction => m.delivered_fraction,
            Metric::DroppedFraction => m.dropped_fraction,
        }
    }
}

/// A figure over the reps of a point that have it (a rep that diverged in the simulator
/// has no figures): mean, min and max.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Spread {
    /// Arithmetic mean.
    pub mean: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Reps counted.
    pub reps: usize,
}

impl Spread {
    /// The spread of `values`, `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Spread> {
        let n = values.len();
        // A NaN rep makes every figure NaN (f64::min and max would pass over it).
        let nan = values.iter().any(|v| v.is_nan());
        let fold = |start: f64, pick: fn(f64, f64) -> f64| {
            if nan {
                f64::NAN
            } else {
                values.iter().copied().fold(start, pick)
            }
        };
        (n > 0).then(|| Spread {
            mean: values.iter().sum::<f64>() / n as f64,
            min: fold(f64::INFINITY, f64::min),
            max: fold(f64::NEG_INFINITY, f64::max),
            reps: n,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::metrics::AgentSummary;

    fn agent(node: u32, track: f64, u: f64) -> AgentSummary {
        AgentSummary {
            node,
            tracking_error_rms_tail: track,
            tracking_error_max_tail: 2.0 * track,
            sync_error_rms_tail: 0.5,
            sync_error_max_tail: 1.0,
            u_max: u,
            tail_steps: 10,
            tail_tracked_steps: 10,
        }
    }

    #[test]
    fn figures_are_the_worst_agent_and_nan_is_kept() {
        let summary = RunSummary {
            scenario: "s".into(),
            duration_s: 1.0,
            agents: vec![agent(1, 0.3, 9.0), agent(2, 0.1, 12.0)],
        };
        let m = RunMetrics::new(&summary, None);
        assert_eq!((m.tracking_rms_tail, m.tracking_max_tail), (0.3, 0.6));
        assert_eq!(m.u_max, 12.0);
        assert_eq!(m.delivered_fraction, None);
        assert!(m.all_finite());
        let bad = RunSummary {
            agents: vec![agent(1, f64::NAN, 1.0), agent(2, 0.1, 1.0)],
            ..summary
        };
        assert!(RunMetrics::new(&bad, None).tracking_rms_tail.is_nan());
        // An agent with no step in the tail has no tail figures: not the best agent's 0.
        let mut stopped = agent(2, 0.0, 1.0);
        (stopped.tail_steps, stopped.tail_tracked_steps) = (0, 0);
        let early = RunSummary {
            agents: vec![agent(1, 0.1, 1.0), stopped],
            ..bad
        };
        let m = RunMetrics::new(&early, None);
        assert!(m.tracking_rms_tail.is_nan() && m.sync_rms_tail.is_nan());
        assert!(!m.all_finite());
    }

    #[test]
    fn spread_is_mean_min_max() {
        let s = Spread::of(&[1.0, 3.0, 2.0]).unwrap();
        assert_eq!((s.mean, s.min, s.max, s.reps), (2.0, 1.0, 3.0, 3));
        assert_eq!(Spread::of(&[]), None);
        // A NaN rep shows in every figure, not only the mean.
        let s = Spread::of(&[f64::NAN, 0.05]).unwrap();
        assert!(s.mean.is_nan() && s.min.is_nan() && s.max.is_nan());
    }

    /// The fractions are over the copies the links decided: those still on a link at the
    /// end (flushed) are in neither part, a duplicate is a copy like its original, and
    /// the two parts add up to 1.
    #[test]
    fn link_fractions_are_over_the_copies_the_links_decided() {
        use common::network_report::{EdgeReport, NetworkReport};
        let summary = RunSummary {
            scenario: "s".into(),
            duration_s: 1.0,
            agents: vec![agent(1, 0.1, 1.0)],
        };
        // 1000 offered and 100 duplicates: 250 still on the link at the end, 170 dropped.
        let edge = EdgeReport {
            offered: 1000,
            duplicated: 100,
            flushed: 250,
            dropped: [("loss".to_owned(), 170)].into(),
            delivered: 680,
            ..EdgeReport::default()
        };
        let network = NetworkReport {
            edges: vec![edge],
            ..NetworkReport::default()
        };
        let m = RunMetrics::new(&summary, Some(&network));
        assert_eq!(m.delivered_fraction, Some(0.8));
        assert_eq!(m.dropped_fraction, Some(0.2));
    }
}
