//! `coop analyze --compare A B`: two runs side by side (e.g. with and without the IP
//! filter), judged on the tracking error over the tail.

use super::report::Analysis;
use common::metrics::cell;
use serde::Serialize;

/// One agent in both runs.
#[derive(Clone, Debug, Serialize)]
pub struct AgentComparison {
    /// Follower id.
    pub node: u32,
    /// Tail RMS of `|x_i - x_0|` in A and B (`null`, NaN, where the run tracked no tail
    /// step of the agent: not measured).
    pub tracking_error_rms_tail: [f64; 2],
    /// Tail max of the same (NaN likewise).
    pub tracking_error_max_tail: [f64; 2],
    /// Tail RMS of `|e_i|`.
    pub sync_error_rms_tail: [f64; 2],
    /// Max `|u_i|`.
    pub u_max: [f64; 2],
    /// `"A"`, `"B"` or `"equal"`: lower tail tracking RMS; `"unmeasured"` when either run
    /// has no tracked tail step of the agent.
    pub better: &'static str,
}

/// The comparison document (`compare.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// The two runs as named.
    pub runs: [String; 2],
    /// Per agent present in both.
    pub agents: Vec<AgentComparison>,
    /// Followers analysed in only one of the runs, A's then B's (not compared: named in
    /// the table, so that a run missing agents is not judged on the others alone).
    pub only_in: [Vec<u32>; 2],
    /// Horizons analysed, A and B, s (the tails compared are the last fraction of each).
    pub duration_s: [f64; 2],
    /// Mean over the agents measured in both runs of the tail tracking RMS, A and B (NaN
    /// when there is none).
    pub mean_tracking_error_rms_tail: [f64; 2],
    /// `"A"`, `"B"` or `"equal"` on that mean; `"unmeasured"` without one; `"incomplete"`
    /// when either run's files were not all closed (its tail is wherever its files stop,
    /// not the run's end: the per-agent figures stand, the verdict is withheld).
    pub better: &'static str,
    /// Whether each run's files were all closed properly, A and B.
    pub complete: [bool; 2],
}

fn better(a: f64, b: f64) -> &'static str {
    if a.is_nan() || b.is_nan() {
        "unmeasured"
    } else if a < b {
        "A"
    } else if b < a {
        "B"
    } else {
        "equal"
    }
}

/// Compares the analyses of two runs.
pub fn compare(a: &Analysis, b: &Analysis) -> Comparison {
    let agents: Vec<AgentComparison> = a
        .summary
        .run
        .agents
        .iter()
        .filter_map(|x| {
            let y = b.summary.run.agents.iter().find(|y| y.node == x.node)?;
            // Figures not measured are NaN: never a 0 that would win the comparison.
            let (x, y) = (x.nan_if_unmeasured(), y.nan_if_unmeasured());
            let rms = [x.tracking_error_rms_tail, y.tracking_error_rms_tail];
            Some(AgentComparison {
                node: x.node,
                tracking_error_rms_tail: rms,
                tracking_error_max_tail: [x.tracking_error_max_tail, y.tracking_error_max_tail],
                sync_error_rms_tail: [x.sync_error_rms_tail, y.sync_error_rms_tail],
                u_max: [x.u_max, y.u_max],
                better: better(rms[0], rms[1]),
            })
        })
        .collect();
    let both: Vec<&AgentComparison> = agents.iter().filter(|c| c.better != "unmeasured").collect();
    // NaN (0 / 0) without an agent measured in both.
    let mean = |i: usize| {
        both.iter()
            .map(|c| c.tracking_error_rms_tail[i])
            .sum::<f64>()
            / both.len() as f64
    };
    let means = [mean(0), mean(1)];
    let only = |x: &Analysis, y: &Analysis| -> Vec<u32> {
        let nodes = |r: &Analysis| r.summary.run.agents.iter().map(|g| g.node).collect();
        let (xs, ys): (Vec<u32>, Vec<u32>) = (nodes(x), nodes(y));
        xs.into_iter().filter(|n| !ys.contains(n)).collect()
    };
    Comparison {
        runs: [a.run.label.clone(), b.run.label.clone()],
        better: if a.run.complete() && b.run.complete() {
            better(means[0], means[1])
        } else {
            "incomplete"
        },
        complete: [a.run.complete(), b.run.complete()],
        mean_tracking_error_rms_tail: means,
        agents,
        only_in: [only(a, b), only(b, a)],
        duration_s: [a.summary.run.duration_s, b.summary.run.duration_s],
    }
}

/// The printed side-by-side table and verdict.
pub fn table(c: &Comparison) -> String {
    let mut out = format!("A: {}\nB: {}\n", c.runs[0], c.runs[1]);
    out += &format!(
        "{:>5} {:>14} {:>14} {:>14} {:>14} {:>12} {:>12} {:>7}\n",
        "node",
        "track_rms_A",
        "track_rms_B",
        "track_max_A",
        "track_max_B",
        "u_max_A",
        "u_max_B",
        "better"
    );
    for a in &c.agents {
        out += &format!(
            "{:>5} {} {} {} {} {} {} {:>7}\n",
            a.node,
            cell(a.tracking_error_rms_tail[0], 14, 6),
            cell(a.tracking_error_rms_tail[1], 14, 6),
            cell(a.tracking_error_max_tail[0], 14, 6),
            cell(a.tracking_error_max_tail[1], 14, 6),
            cell(a.u_max[0], 12, 3),
            cell(a.u_max[1], 12, 3),
            a.better
        );
    }
    for (run, only) in ["A", "B"].iter().zip(&c.only_in) {
        if !only.is_empty() {
            out += &format!("ONLY IN {run}: follower(s) {only:?} (not compared)\n");
        }
    }
    if c.duration_s[0] != c.duration_s[1] {
        out += &format!(
            "NOTE: the horizons differ, A {} s and B {} s: each tail is the last part of its own\n",
            c.duration_s[0], c.duration_s[1]
        );
    }
    let [ma, mb] = c.mean_tracking_error_rms_tail;
    out += &match c.better {
        "equal" => format!("A and B are equal: mean tail tracking RMS {ma:.6}\n"),
        "unmeasured" => "no agent has tracked tail steps in both runs: no verdict\n".to_owned(),
        "incomplete" => {
            let cut: Vec<&str> = ["A", "B"]
                .into_iter()
                .zip(c.complete)
                .filter_map(|(r, done)| (!done).then_some(r))
                .collect();
            format!(
                "{} not complete (files not closed: its tail is where they stop, not the run's \
                 end): no verdict (mean tail tracking RMS A {ma:.6}, B {mb:.6})\n",
                cut.join(" and ")
            )
        }
        w => {
            let (win, lose) = if w == "A" { (ma, mb) } else { (mb, ma) };
            format!(
                "{w} is better: mean tail tracking RMS {win:.6} vs {lose:.6} ({:.2}x lower)\n",
                lose / win.max(f64::MIN_POSITIVE)
            )
        }
    };
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::metrics::AgentSummary;

    /// An agent the run tracked no tail step of (its figures read 0) never wins, and its
    /// cells print `-`.
    #[test]
    fn an_unmeasured_figure_never_wins() {
        let mut a = AgentSummary {
            node: 1,
            tracking_error_rms_tail: 0.0,
            tracking_error_max_tail: 0.0,
            sync_error_rms_tail: 0.1,
            sync_error_max_tail: 0.2,
            u_max: 3.0,
            tail_steps: 10,
            tail_tracked_steps: 0,
        };
        let unmeasured = a.nan_if_unmeasured().tracking_error_rms_tail;
        assert!(unmeasured.is_nan());
        assert_eq!(better(unmeasured, 0.1), "unmeasured");
        assert_eq!(better(0.1, unmeasured), "unmeasured");
        assert_eq!(cell(unmeasured, 6, 2).trim(), "-");
        a.tail_tracked_steps = 10;
        a.tracking_error_rms_tail = 0.05;
        assert_eq!(
            better(a.nan_if_unmeasured().tracking_error_rms_tail, 0.1),
            "A"
        );
        assert_eq!(cell(0.05, 6, 2), "  0.05");
    }
}
