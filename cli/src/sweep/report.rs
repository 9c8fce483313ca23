//! The results of a sweep, point by point (verdicts, spreads over the reps), and their
//! forms: the table on stdout, `sweep.csv` and `sweep.json`. Nothing here depends on the
//! wall clock or the number of jobs, so the same sweep gives the same files byte for byte.

use super::grid::{Grid, Point};
use super::metrics::{Metric, RunMetrics, Spread};
use super::run::{Outcome, Run};
use super::verdict::{Thresholds, Verdict, RULE};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;

/// One rep of a point.
#[derive(Clone, Debug)]
pub struct RepResult {
    /// Rep index.
    pub rep: u32,
    /// Scenario seed it ran with.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Its verdict.
    pub verdict: Verdict,
}

/// One point: its reps, their worst verdict and each figure's spread.
#[derive(Clone, Debug)]
pub struct PointResult {
    /// Where in the grid.
    pub point: Point,
    /// The verdict rule's thresholds for this point.
    pub thresholds: Thresholds,
    /// The worst verdict of the reps.
    pub verdict: Verdict,
    /// In rep order.
    pub reps: Vec<RepResult>,
}

impl PointResult {
    /// Gathers the reps of `point` from `runs` and their `outcomes` (same order).
    pub fn new(
        point: Point,
        thresholds: Thresholds,
        runs: &[Run],
        outcomes: &[Outcome],
    ) -> PointResult {
        let reps: Vec<RepResult> = runs
            .iter()
            .zip(outcomes)
            .filter(|(r, _)| r.point == point.index)
            .map(|(r, o)| RepResult {
                rep: r.rep,
                seed: r.seed,
                verdict: Verdict::of_run(o, &thresholds),
                outcome: o.clone(),
            })
            .collect();
        let verdict = reps
            .iter()
            .map(|r| r.verdict)
            .max()
            .unwrap_or(Verdict::Diverged);
        PointResult {
            point,
            thresholds,
            verdict,
            reps,
        }
    }

    /// The spread of `metric` over the reps that have it.
    pub fn spread(&self, metric: Metric) -> Option<Spread> {
        let values: Vec<f64> = self
            .reps
            .iter()
            .filter_map(|r| match &r.outcome {
                Outcome::Finished(m) => metric.of(m),
                Outcome::Diverged { .. } => None,
            })
            .collect();
        Spread::of(&values)
    }

    /// Reps the simulator stopped on a non-finite state.
    pub fn reps_stopped(&self) -> usize {
        self.reps
            .iter()
            .filter(|r| matches!(r.outcome, Outcome::Diverged { .. }))
            .count()
    }
}

/// What the sweep was: for the header of the JSON.
pub struct SweepInfo<'a> {
    /// Scenario name.
    pub scenario: &'a str,
    /// Scenario file as given.
    pub source: &'a str,
    /// `in_process` or `runtime`.
    pub mode: &'static str,
    /// The `--set` assignments applied to every run.
    pub set: &'a [String],
    /// The axes.
    pub grid: &'a Grid,
    /// Reps per point.
    pub reps: u32,
}

/// A grid value as JSON: a number, boolean or array when it reads as JSON, else the text
/// as given.
pub fn json_value(raw: &str) -> Value {
    serde_json::from_str(raw).unwrap_or_else(|_| Value::String(raw.to_owned()))
}

/// The figures that at least one point has (the network's only in-process).
pub fn present_metrics(points: &[PointResult]) -> Vec<Metric> {
    Metric::ALL
        .into_iter()
        .filter(|&m| points.iter().any(|p| p.spread(m).is_some()))
        .collect()
}

/// A table cell for a figure: 4 decimals, or scientific notation for small ones.
fn cell(x: Option<f64>) -> String {
    match x {
        None => "-".into(),
        Some(x) if x != 0.0 && x.abs() < 0.01 => format!("{x:.3e}"),
        Some(x) => format!("{x:.4}"),
    }
}

/// The table printed on stdout: one row per point, the mean of each figure over the reps.
pub fn table(grid: &Grid, points: &[PointResult], reps: u32) -> String {
    let metrics = present_metrics(points);
    let mut header: Vec<String> = vec!["point".into()];
    header.extend(grid.axes.iter().map(|a| a.key.clone()));
    header.push("verdict".into());
    header.extend(metrics.iter().map(|m| m.name().to_owned()));
    let rows: Vec<Vec<String>> = points
        .iter()
        .map(|p| {
            let mut row = vec![p.point.index.to_string()];
            row.extend((0..grid.axes.len()).map(|a| grid.value(&p.point, a).to_owned()));
            row.push(p.verdict.name().into());
            row.extend(metrics.iter().map(|&m| cell(p.spread(m).map(|s| s.mean))));
            row
        })
        .collect();
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].len())
                .chain([header[c].len()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |cells: &[String]| {
        let mut s = cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect::<Vec<_>>()
            .join("  ");
        s.push('\n');
        s
    };
    let mut out =
        format!("figures: worst agent, mean over {reps} rep(s) (sweep.csv: also min and max)\n");
    out += &line(&header);
    for r in &rows {
        out += &line(r);
    }
    out
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// `sweep.csv`: one row per point, the grid values, the verdict, the reps stopped by
/// divergence, then `<figure>_mean,<figure>_min,<figure>_max` per figure (empty when no
/// rep has it). Numbers in full precision.
pub fn csv(grid: &Grid, points: &[PointResult]) -> String {
    let metrics = present_metrics(points);
    let mut header: Vec<String> = vec!["point".into()];
    header.extend(grid.axes.iter().map(|a| csv_field(&a.key)));
    header.extend(["verdict".into(), "reps".into(), "reps_stopped".into()]);
    for m in &metrics {
        header.extend(["mean", "min", "max"].map(|s| format!("{}_{s}", m.name())));
    }
    let mut out = header.join(",") + "\n";
    for p in points {
        let mut row = vec![p.point.index.to_string()];
        row.extend((0..grid.axes.len()).map(|a| csv_field(grid.value(&p.point, a))));
        row.push(p.verdict.name().into());
        row.push(p.reps.len().to_string());
        row.push(p.reps_stopped().to_string());
        for &m in &metrics {
            match p.spread(m) {
                Some(s) => row.extend([s.mean, s.min, s.max].map(|x| x.to_string())),
                None => row.extend([String::new(), String::new(), String::new()]),
            }
        }
        out += &(row.join(",") + "\n");
    }
    out
}

#[derive(Serialize)]
struct SweepJson<'a> {
    scenario: &'a str,
    source: &'a str,
    mode: &'static str,
    set: &'a [String],
    grid: Vec<AxisJson<'a>>,
    reps: u32,
    verdict_rule: &'static str,
    spread: &'static str,
    metrics: Vec<MetricJson>,
    points: Vec<PointJson<'a>>,
}

#[derive(Serialize)]
struct AxisJson<'a> {
    key: &'a str,
    values: Vec<Value>,
}

#[derive(Serialize)]
struct MetricJson {
    name: &'static str,
    description: &'static str,
}

#[derive(Serialize)]
struct PointJson<'a> {
    index: usize,
    params: serde_json::Map<String, Value>,
    verdict: Verdict,
    thresholds: Thresholds,
    reps_stopped: usize,
    metrics: BTreeMap<&'static str, Spread>,
    reps: Vec<RepJson<'a>>,
}

#[derive(Serialize)]
struct RepJson<'a> {
    rep: u32,
    seed: u64,
    verdict: Verdict,
    /// Where the simulator stopped on a non-finite state.
    stopped: Option<StoppedJson>,
    metrics: Option<&'a RunMetrics>,
}

#[derive(Serialize)]
struct StoppedJson {
    node: u32,
    t_s: f64,
}

/// `sweep.json`: what was swept, the rule, and per point its parameters, verdict,
/// thresholds, figure spreads and every rep (seed, verdict, figures).
pub fn json(info: &SweepInfo, points: &[PointResult]) -> anyhow::Result<String> {
    let grid = info.grid;
    let doc = SweepJson {
        scenario: info.scenario,
        source: info.source,
        mode: info.mode,
        set: info.set,
        grid: grid
            .axes
            .iter()
            .map(|a| AxisJson {
                key: &a.key,
                values: a.values.iter().map(|v| json_value(v)).collect(),
            })
            .collect(),
        reps: info.reps,
        verdict_rule: RULE,
        spread: "mean, min and max over the reps that have the figure (a rep the simulator \
                 stopped on a non-finite state has none)",
        metrics: Metric::ALL
            .iter()
            .map(|m| MetricJson {
                name: m.name(),
                description: m.description(),
            })
            .collect(),
        points: points
            .iter()
            .map(|p| PointJson {
                index: p.point.index,
                params: (0..grid.axes.len())
                    .map(|a| {
                        (
                            grid.axes[a].key.clone(),
                            json_value(grid.value(&p.point, a)),
                        )
                    })
                    .collect(),
                verdict: p.verdict,
                thresholds: p.thresholds,
                reps_stopped: p.reps_stopped(),
                metrics: Metric::ALL
                    .iter()
                    .filter_map(|&m| Some((m.name(), p.spread(m)?)))
                    .collect(),
                reps: p
                    .reps
                    .iter()
                    .map(|r| RepJson {
                        rep: r.rep,
                        seed: r.seed,
                        verdict: r.verdict,
                        stopped: match r.outcome {
                            Outcome::Diverged { node, t_s } => Some(StoppedJson { node, t_s }),
                            Outcome::Finished(_) => None,
                        },
                        metrics: match &r.outcome {
                            Outcome::Finished(m) => Some(m),
                            Outcome::Diverged { .. } => None,
                        },
                    })
                    .collect(),
            })
            .collect(),
    };
    Ok(serde_json::to_string_pretty(&doc)? + "\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_read_as_json_when_they_can() {
        assert_eq!(json_value("0.1"), serde_json::json!(0.1));
        assert_eq!(json_value("false"), serde_json::json!(false));
        assert_eq!(json_value("[1, 2]"), serde_json::json!([1, 2]));
        assert_eq!(json_value("bernoulli"), serde_json::json!("bernoulli"));
    }

    #[test]
    fn csv_fields_with_commas_are_quoted() {
        assert_eq!(csv_field("[1,2]"), "\"[1,2]\"");
        assert_eq!(csv_field("a\"b"), "\"a\"\"b\"");
        assert_eq!(csv_field("0.5"), "0.5");
    }
}
