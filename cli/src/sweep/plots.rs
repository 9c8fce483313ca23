//! The sweep's figures, drawn with `coop analyze`'s plotting ([`crate::analyze::plots`]):
//! `<metric>_vs_<param>.png`, each figure against each swept parameter, one curve per
//! combination of the other parameters' values, the mean over the reps as a line with
//! markers and the min-max range over the reps as a band.

use super::grid::Grid;
use super::metrics::Metric;
use super::report::{json_value, present_metrics, PointResult};
use crate::analyze::plots::{draw, Legend, Panel, Series, Style};
use std::collections::BTreeMap;
use std::path::Path;

/// File name of the figure of `metric` against the parameter `key` (characters other
/// than letters, digits, `.`, `-` and `_` become `_`).
pub fn file_name(metric: Metric, key: &str) -> String {
    let key: String = key
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{}_vs_{key}.png", metric.name())
}

/// The last two segments of a dotted key (`loss.p`), or the whole key if another key of
/// the grid ends the same way.
fn short_key(grid: &Grid, axis: usize) -> &str {
    let short = |k: &str| -> usize {
        k.match_indices('.')
            .map(|(i, _)| i + 1)
            .rev()
            .nth(1)
            .unwrap_or(0)
    };
    let key = &grid.axes[axis].key;
    let cut = &key[short(key)..];
    let clash = grid
        .axes
        .iter()
        .enumerate()
        .any(|(b, other)| b != axis && other.key[short(&other.key)..] == *cut);
    if clash {
        key
    } else {
        cut
    }
}

/// Writes every figure into `out`; returns `(file name, size)` of each.
pub fn write_all(
    scenario: &str,
    grid: &Grid,
    points: &[PointResult],
    reps: u32,
    out: &Path,
) -> anyhow::Result<Vec<(String, (u32, u32))>> {
    let mut written = Vec::new();
    for metric in present_metrics(points) {
        for axis in 0..grid.axes.len() {
            let file = file_name(metric, &grid.axes[axis].key);
            let panel = panel(grid, points, reps, metric, axis);
            let title = format!("{scenario}: {} vs {}", metric.name(), grid.axes[axis].key);
            let size = draw(&out.join(&file), &title, &[panel])?;
            written.push((file, size));
        }
    }
    Ok(written)
}

/// The panel of `metric` against axis `axis`.
fn panel(grid: &Grid, points: &[PointResult], reps: u32, metric: Metric, axis: usize) -> Panel {
    let values = &grid.axes[axis].values;
    let numeric: Option<Vec<f64>> = values.iter().map(|v| json_value(v).as_f64()).collect();
    let x_of = |choice: usize| numeric.as_ref().map_or(choice as f64, |xs| xs[choice]);
    // Points grouped by the values of the other axes, in grid order.
    let mut curves: BTreeMap<Vec<usize>, Vec<&PointResult>> = BTreeMap::new();
    for p in points {
        let mut others = p.point.choice.clone();
        others.remove(axis);
        curves.entry(others).or_default().push(p);
    }
    let (mut bands, mut lines) = (Vec::new(), Vec::new());
    for (i, members) in curves.values().enumerate() {
        let first = &members[0].point;
        let label: Vec<String> = (0..grid.axes.len())
            .filter(|&a| a != axis)
            .map(|a| format!("{}={}", short_key(grid, a), grid.value(first, a)))
            .collect();
        let label = if label.is_empty() {
            format!("mean over {reps} rep(s)")
        } else {
            label.join(", ")
        };
        // In x order, whatever order the grid lists the values in (`40,0,20` is drawn
        // 0, 20, 40, not zig-zagging back).
        let mut spreads: Vec<(f64, _)> = members
            .iter()
            .filter_map(|p| Some((x_of(p.point.choice[axis]), p.spread(metric)?)))
            .collect();
        spreads.sort_by(|a, b| a.0.total_cmp(&b.0));
        if spreads.iter().any(|(_, s)| s.min < s.max) {
            let upper = spreads.iter().map(|(x, s)| (*x, s.max));
            let lower = spreads.iter().rev().map(|(x, s)| (*x, s.min));
            bands.push(Series {
                label: String::new(),
                style: Style::Band(i),
                points: upper.chain(lower).collect(),
            });
        }
        let label = if spreads.is_empty() {
            format!("{label} (no figures: the simulator stopped)")
        } else {
            label
        };
        lines.push(Series {
            label,
            style: Style::Marked(i),
            points: spreads.iter().map(|(x, s)| (*x, s.mean)).collect(),
        });
    }
    let mut series = bands;
    series.append(&mut lines);
    if metric == Metric::TrackingRmsTail {
        let c = points[0].thresholds.converged_below;
        let xs = (0..values.len()).map(x_of);
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
        if points.iter().all(|p| p.thresholds.converged_below == c) {
            series.push(Series {
                label: format!("converged below {c}"),
                style: Style::Reference,
                points: vec![(lo, c), (hi, c)],
            });
        }
    }
    let spread = if reps > 1 {
        format!("line: mean over {reps} reps, band: min-max")
    } else {
        "one rep per point".to_owned()
    };
    Panel {
        title: metric.description().to_owned(),
        x_desc: format!("{}   ({spread})", grid.axes[axis].key),
        x_categories: numeric.is_none().then(|| values.clone()),
        y_desc: metric.name().to_owned(),
        log_y: false,
        series,
        empty_text: "no data",
        legend: Legend::Right,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::grid::Point;
    use crate::sweep::metrics::RunMetrics;
    use crate::sweep::report::RepResult;
    use crate::sweep::run::Outcome;
    use crate::sweep::verdict::{Thresholds, Verdict};

    /// A curve is drawn in x order whatever order the grid lists the values in: `40,0,20`
    /// gives the points at 0, 20, 40 (drawn in grid order they had zig-zagged back).
    #[test]
    fn curves_run_in_x_order() {
        let grid = Grid::new(vec!["netem.default.delay_ms=40,0,20".parse().unwrap()], &[]).unwrap();
        let points: Vec<PointResult> = (0..3)
            .map(|k| PointResult {
                point: Point {
                    index: k,
                    choice: vec![k],
                },
                thresholds: Thresholds {
                    converged_below: 0.1,
                    diverged_above: 10.0,
                },
                verdict: Verdict::Bounded,
                reps: vec![RepResult {
                    rep: 0,
                    seed: 1,
                    outcome: Outcome::Finished(RunMetrics {
                        tracking_rms_tail: [3.0, 1.0, 2.0][k],
                        tracking_max_tail: 1.0,
                        sync_rms_tail: 1.0,
                        u_max: 1.0,
                        delivered_fraction: None,
                        dropped_fraction: None,
                    }),
                    verdict: Verdict::Bounded,
                }],
            })
            .collect();
        let p = panel(&grid, &points, 1, Metric::TrackingRmsTail, 0);
        let line = p
            .series
            .iter()
            .find(|s| matches!(s.style, Style::Marked(_)))
            .unwrap();
        assert_eq!(line.points, [(0.0, 1.0), (20.0, 2.0), (40.0, 3.0)]);
    }

    #[test]
    fn file_names_and_short_keys() {
        assert_eq!(
            file_name(Metric::UMax, "netem.default.delay_ms"),
            "u_max_vs_netem.default.delay_ms.png"
        );
        assert_eq!(file_name(Metric::UMax, "a/b c"), "u_max_vs_a_b_c.png");
        let axes = [
            "netem.default.loss.p=0",
            "controller.ip_filter=true",
            "seed=1",
        ]
        .map(|a| a.parse().unwrap())
        .to_vec();
        let g = Grid::new(axes, &[]).unwrap();
        assert_eq!(short_key(&g, 0), "loss.p");
        assert_eq!(short_key(&g, 1), "controller.ip_filter");
        assert_eq!(short_key(&g, 2), "seed");
        let axes = ["a.x.p=0", "b.x.p=1"].map(|a| a.parse().unwrap()).to_vec();
        let g = Grid::new(axes, &[]).unwrap();
        assert_eq!(short_key(&g, 0), "a.x.p");
    }
}
