//! One run's analysis: every figure computed from the loaded data, the `summary.json`
//! document, the time-series CSV and the printed tables.

use super::figures::{self, Effort, SettleRule, Settling, Window, WindowFigures};
use super::load::{FileInfo, RunData};
use super::network::{self, EdgeFigures, ProcessFigures};
use super::series::{self, AgentSeries, LeaderSeries};
use common::metrics::{cell, RunSummary};
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// What the user chose about the figures.
#[derive(Clone, Debug)]
pub struct Options {
    /// Tail fraction; `None`: the scenario's `metrics.tail_fraction`.
    pub tail_fraction: Option<f64>,
    /// Extra windows.
    pub windows: Vec<Window>,
    /// Settling threshold rule.
    pub settle: SettleRule,
}

/// Figures of one window.
#[derive(Clone, Debug, Serialize)]
pub struct WindowReport {
    /// The window.
    #[serde(flatten)]
    pub window: Window,
    /// Per agent.
    pub agents: Vec<WindowFigures>,
}

/// The `summary.json` document: the `coop sim --summary-json` contract (`scenario`,
/// `duration_s`, `agents`) plus the analysis sections.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// The sim contract; `duration_s` is the analysed horizon.
    #[serde(flatten)]
    pub run: RunSummary,
    /// True when every file was closed and the data reach the scenario's horizon.
    pub complete: bool,
    /// Followers of the scenario with no control step in the files read (a file not
    /// named, or lost): not in `agents`, and said so in the tables.
    pub missing_nodes: Vec<u32>,
    /// The scenario's horizon, s.
    pub scenario_duration_s: f64,
    /// Tail fraction used.
    pub tail_fraction: f64,
    /// Start of the tail, s.
    pub tail_start_s: f64,
    /// Control period, s.
    pub control_dt_s: f64,
    /// Settling per agent.
    pub settling: Vec<Settling>,
    /// Control effort per agent.
    pub effort: Vec<Effort>,
    /// Figures over the requested windows.
    pub windows: Vec<WindowReport>,
    /// Per directed edge (empty for a simulated run: no network).
    pub edges: Vec<EdgeFigures>,
    /// Per process loop figures (empty for a simulated run).
    pub processes: Vec<ProcessFigures>,
    /// The files read.
    pub files: Vec<FileInfo>,
    /// Steps per agent whose tracking error came from the ControlStep record (no sample
    /// pair at that time), and steps with none at all.
    pub tracking_gaps: Vec<TrackingGaps>,
}

/// Steps of one agent not tracked from samples.
#[derive(Clone, Debug, Serialize)]
pub struct TrackingGaps {
    /// Follower id.
    pub node: u32,
    /// Steps recorded.
    pub steps: u64,
    /// Tracking taken from the ControlStep's own `tracking`.
    pub from_control_step: u64,
    /// No tracking error known (left out of the tracking figures).
    pub without_tracking: u64,
}

/// A run, analysed.
pub struct Analysis {
    /// The loaded data.
    pub run: RunData,
    /// Leader position series.
    pub leader: LeaderSeries,
    /// Follower series.
    pub agents: Vec<AgentSeries>,
    /// Every figure.
    pub summary: Summary,
}

/// Computes every figure of `run`.
pub fn analyse(run: RunData, opts: &Options) -> Analysis {
    let spec = &run.scenario.spec;
    let dt = spec.time.control_dt_s;
    let duration = spec.time.duration_s;
    let tail_fraction = opts.tail_fraction.unwrap_or(spec.metrics.tail_fraction);
    let (leader, agents) = series::build(&run);
    // The horizon the data cover: the scenario's when every agent's last step is the last
    // of the grid, else up to the end of the earliest last step (a cut or killed run;
    // none at all when the files hold no control step).
    let covered = agents
        .iter()
        .map(|a| a.t.last().map_or(0.0, |t| t + dt))
        .reduce(f64::min)
        .unwrap_or(0.0);
    let reaches_end = covered.is_finite() && covered >= duration - dt / 2.0;
    let horizon = if reaches_end {
        duration
    } else {
        covered.max(0.0)
    };
    // The end of the last period analysed: the run's last (`Scenario::steps` of them, as
    // the simulator runs) when it reached the end, else the horizon it covers.
    let end_s = if reaches_end {
        run.scenario.steps() as f64 * dt
    } else {
        horizon
    };
    let agents_summary = agents
        .iter()
        .map(|a| figures::summary(a, (horizon, end_s - dt / 2.0), tail_fraction))
        .collect();
    let summary = Summary {
        run: RunSummary {
            scenario: spec.name.clone(),
            duration_s: horizon,
            agents: agents_summary,
        },
        complete: reaches_end && run.complete(),
        missing_nodes: (1..=spec.graph.nodes as u32)
            .filter(|n| !agents.iter().any(|a| a.node == *n))
            .collect(),
        scenario_duration_s: duration,
        tail_fraction,
        tail_start_s: horizon * (1.0 - tail_fraction),
        control_dt_s: dt,
        settling: agents
            .iter()
            .map(|a| figures::settling(a, opts.settle))
            .collect(),
        effort: agents.iter().map(|a| figures::effort(a, dt)).collect(),
        windows: opts
            .windows
            .iter()
            .map(|&w| WindowReport {
                window: w,
                agents: agents.iter().map(|a| figures::window(a, w)).collect(),
            })
            .collect(),
        edges: network::edges(&run),
        processes: network::processes(&run),
        files: run.files.clone(),
        tracking_gaps: agents
            .iter()
            .map(|a| TrackingGaps {
                node: a.node,
                steps: a.t.len() as u64,
                from_control_step: a.from_control_step,
                without_tracking: a.without_tracking,
            })
            .collect(),
    };
    Analysis {
        run,
        leader,
        agents,
        summary,
    }
}

/// Writes the time series as CSV: one row per agent and step, columns `t, node,
/// tracking0.., e0.., u0.., indicator` (empty tracking cells where it is unknown).
pub fn write_csv(a: &Analysis, path: &Path) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    let dim = a.agents.iter().map(|s| s.dim).max().unwrap_or(0);
    let mut header = vec!["t".to_owned(), "node".to_owned()];
    for p in ["tracking", "e", "u"] {
        header.extend((0..dim).map(|c| format!("{p}{c}")));
    }
    header.push("indicator".into());
    writeln!(out, "{}", header.join(","))?;
    for s in &a.agents {
        for k in 0..s.t.len() {
            write!(out, "{},{}", s.t[k], s.node)?;
            match &s.tracking[k] {
                Some(x) => x[..dim].iter().try_for_each(|v| write!(out, ",{v}"))?,
                None => (0..dim).try_for_each(|_| write!(out, ","))?,
            }
            for v in s.e[k][..dim].iter().chain(&s.u[k][..dim]) {
                write!(out, ",{v}")?;
            }
            writeln!(out, ",{}", s.indicator[k])?;
        }
    }
    out.flush()
}

fn opt_ms(d: &Option<network::Distribution>, f: impl Fn(&network::Distribution) -> f64) -> String {
    d.as_ref()
        .map_or_else(|| "-".to_owned(), |d| format!("{:.3}", f(d)))
}

/// The printed report: files, the sim summary table, settling and effort, windows, edges,
/// processes.
pub fn tables(a: &Analysis) -> String {
    let s = &a.summary;
    let mut out = String::new();
    out += "files\n";
    for f in &s.files {
        let state = match &f.truncated_reason {
            None => "complete".to_owned(),
            Some(r) => format!("INCOMPLETE ({r})"),
        };
        out += &format!(
            "  {} role={} node={} clock={} messages={} {state}",
            f.path.display(),
            f.role,
            f.node.map_or("-".into(), |n| n.to_string()),
            f.clock,
            f.messages
        );
        if f.undecodable > 0 {
            out += &format!(
                " undecodable={} (first: {})",
                f.undecodable,
                f.first_decode_error.as_deref().unwrap_or("")
            );
        }
        if f.foreign > 0 {
            out += &format!(
                " FOREIGN {} record(s) not of this run, not used (first: {})",
                f.foreign,
                f.first_foreign.as_deref().unwrap_or("")
            );
        }
        if f.records_lost > 0 {
            out += &format!(
                " RECORD LOST {} record(s) (the recorder's full queues: the counts below are \
                 short by them)",
                f.records_lost
            );
        }
        out += "\n";
    }
    if !s.complete {
        out += &format!(
            "INCOMPLETE RUN: analysed horizon {:.3} s of {} s\n",
            s.run.duration_s, s.scenario_duration_s
        );
    }
    if !s.missing_nodes.is_empty() {
        out += &format!(
            "MISSING: follower(s) {:?} of the scenario have no control step in the files read \
             (not analysed; name their files too)\n",
            s.missing_nodes
        );
    }
    out += &s.run.table();
    // To the microsecond (0.3 * 100 is 30.000000000000004), never rounded to a wrong
    // statement (a tail of 0.01 % is not "0 %").
    let micro = |x: f64| (x * 1e6).round() / 1e6;
    out += &format!(
        "tail: last {} % (t >= {} s)\n",
        micro(s.tail_fraction * 100.0),
        micro(s.tail_start_s)
    );
    if s.run.agents.iter().all(|a| a.tail_steps == 0) {
        out += "WARNING: the tail holds no step of any agent (a tail fraction shorter than \
                a period): its figures are not measured\n";
    }
    out += &format!(
        "{:>5} {:>12} {:>12} {:>12} {:>12} {:>14}\n",
        "node", "peak_track", "threshold", "settling_s", "u_rms", "int_u2_dt"
    );
    for (st, ef) in s.settling.iter().zip(&s.effort) {
        out += &format!(
            "{:>5} {} {} {:>12} {} {}\n",
            st.node,
            cell(st.peak, 12, 6),
            cell(st.threshold, 12, 6),
            match st.settling_time_s {
                Some(t) => format!("{t:.3}"),
                None if st.peak.is_nan() => "-".into(),
                None => "not settled".into(),
            },
            cell(ef.u_rms, 12, 4),
            cell(ef.u_sq_integral, 14, 4)
        );
    }
    for g in &s.tracking_gaps {
        if g.from_control_step + g.without_tracking > 0 {
            out += &format!(
                "node {}: {} of {} steps had no sample pair at their time ({} used the step's own tracking, {} left out)\n",
                g.node,
                g.from_control_step + g.without_tracking,
                g.steps,
                g.from_control_step,
                g.without_tracking
            );
        }
    }
    for w in &s.windows {
        out += &format!("window [{}, {}) s\n", w.window.start_s, w.window.end_s);
        out += &format!(
            "{:>5} {:>12} {:>12} {:>12} {:>12} {:>10} {:>10} {:>8}\n",
            "node", "track_rms", "track_max", "sync_rms", "sync_max", "u_rms", "u_max", "steps"
        );
        for f in &w.agents {
            out += &format!(
                "{:>5} {} {} {} {} {} {} {:>8}\n",
                f.node,
                cell(f.tracking.rms, 12, 6),
                cell(f.tracking.max, 12, 6),
                cell(f.sync.rms, 12, 6),
                cell(f.sync.max, 12, 6),
                cell(f.control.rms, 10, 3),
                cell(f.control.max, 10, 3),
                f.control.samples
            );
        }
    }
    if s.edges.is_empty() {
        out += "edges: no network data (simulated run, or no agent file)\n";
    } else {
        out += &format!(
            "{:>6} {:>8} {:>8} {:>7} {:>7} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}  fates\n",
            "edge",
            "sent",
            "recv",
            "lost",
            "missed",
            "rate_hz",
            "lat_p50",
            "lat_p90",
            "lat_p99",
            "lat_max",
            "age_p50",
            "age_p99"
        );
        for e in &s.edges {
            let fates: Vec<String> = e.fates.iter().map(|(k, v)| format!("{k}={v}")).collect();
            out += &format!(
                "{:>6} {:>8} {:>8} {:>7} {:>7} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}  {}\n",
                format!("{}->{}", e.from, e.to),
                e.sent.map_or("-".into(), |v| v.to_string()),
                e.received.map_or("-".into(), |v| v.to_string()),
                e.lost.map_or("-".into(), |v| v.to_string()),
                e.missed.map_or("-".into(), |v| v.to_string()),
                e.rate_hz.map_or("-".into(), |v| format!("{v:.1}")),
                opt_ms(&e.latency, |d| d.p50_ms),
                opt_ms(&e.latency, |d| d.p90_ms),
                opt_ms(&e.latency, |d| d.p99_ms),
                opt_ms(&e.latency, |d| d.max_ms),
                opt_ms(&e.age_used, |d| d.p50_ms),
                opt_ms(&e.age_used, |d| d.p99_ms),
                fates.join(" ")
            );
        }
        out += "(latency and age in ms)\n";
        let impaired: Vec<_> = s
            .edges
            .iter()
            .filter_map(|e| e.netem.as_ref().map(|n| (e, n)))
            .collect();
        if !impaired.is_empty() {
            out += &format!(
                "{:>6} {:>9} {:>9} {:>8} {:>10} {:>10} {:>10} {:>9}  (netem: configured | measured)\n",
                "edge", "delay_ms", "jitter_ms", "loss", "added_mean", "added_p50", "added_p99", "loss"
            );
            for (e, n) in impaired {
                out += &format!(
                    "{:>6} {:>9.3} {:>9.3} {:>8.4} {:>10} {:>10} {:>10} {:>9}\n",
                    format!("{}->{}", e.from, e.to),
                    n.delay_ms,
                    n.jitter_ms,
                    n.loss,
                    n.added_delay_mean_ms
                        .map_or("-".into(), |m| format!("{m:.3}")),
                    opt_ms(&n.added_delay, |d| d.p50_ms),
                    opt_ms(&n.added_delay, |d| d.p99_ms),
                    n.measured_loss.map_or("-".into(), |l| format!("{l:.4}"))
                );
            }
        }
    }
    if !s.processes.is_empty() {
        out += &format!(
            "{:>5} {:>6} {:>8} {:>8} {:>8} {:>10} {:>10} {:>10} {:>10} {:>9} {:>11} {:>7}\n",
            "node",
            "final",
            "ticks",
            "overrun",
            "skipped",
            "late_p99",
            "late_max",
            "comp_p99",
            "comp_max",
            "steal",
            "steal_max/s",
            "allocs"
        );
        for p in &s.processes {
            out += &format!(
                "{:>5} {:>6} {:>8} {:>8} {:>8} {:>10.3} {:>10.3} {:>10.3} {:>10.3} {:>9.1} {:>11.1} {:>7}\n",
                p.node,
                p.is_final,
                p.ticks,
                p.overruns,
                p.skipped_ticks,
                p.lateness.p99_ms,
                p.lateness.max_ms,
                p.compute.p99_ms,
                p.compute.max_ms,
                p.steal_ms,
                p.steal_max_per_s_ms,
                p.allocations.map_or("-".into(), |n| n.to_string())
            );
        }
        out += "(lateness, compute and the host's steal time in ms; steal is machine-wide: \
                overruns with steal are a stalled host, without it a slow step; allocs: heap \
                allocations of the loop thread, - where not counted)\n";
        let allocated = s
            .processes
            .iter()
            .filter_map(|p| Some((p.node, p.allocations?)));
        for (node, n) in allocated.filter(|&(_, n)| n > 0) {
            out += &format!(
                "WARNING: node {node}'s loop thread allocated {n} times while it ran \
                 (real-time rule: never)\n"
            );
        }
    }
    out
}
