//! PNG figures (plotters, bitmap backend), mirroring the thesis figures: positions against
//! the leader, tracking errors, synchronisation errors, control inputs, the chapter-3
//! indicator, and a network panel (latency and data age per edge).
//!
//! The drawing part ([`draw`] of [`Panel`]s of [`Series`]) knows nothing about runs: any
//! x axis (time, a numeric parameter, or named categories), lines, dots, lines with
//! markers and filled bands. `coop sweep` draws its metric-against-parameter figures
//! with it.
//!
//! Text is drawn with a font compiled into the binary (Hack, from `epaint_default_fonts`,
//! through plotters' `ab_glyph` feature), so figures look the same on any machine and
//! need no system fonts. Every figure is [`WIDTH`] pixels wide and [`PANEL_HEIGHT`] per
//! panel plus [`TITLE_HEIGHT`] high (panels with a [`Legend::Right`] column of many series
//! grow to fit it).

use super::report::Analysis;
use super::series::norm;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Figure width, px.
pub const WIDTH: u32 = 1200;
/// Height of one panel, px.
pub const PANEL_HEIGHT: u32 = 320;
/// Where a legend column starts below the panel's top, px.
const LEGEND_TOP: u32 = 40;
/// Height of one entry of a legend column, px.
const LEGEND_ROW: u32 = 20;
/// Height of the figure title band, px.
pub const TITLE_HEIGHT: u32 = 40;
/// x axis description of the time plots.
const TIME_DESC: &str = "t [s]";
/// Most points drawn per line: longer series are thinned to every n-th step.
const MAX_POINTS: usize = 4000;
/// Largest magnitude of a coordinate drawn. What a diverging run reaches beyond it (up
/// to f64::MAX) is left out like a non-finite value: an axis over such values spans more
/// than an f64 holds, and plotters then never finishes laying out its ticks.
const MAX_DRAWN: f64 = 1e300;
/// Font family name the embedded font is registered under.
const FONT: &str = "sans-serif";

/// Line colours (the matplotlib "tab10" cycle), by series index.
const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// How a line is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Style {
    /// A line in palette colour `i`.
    Line(usize),
    /// A thicker black line (the leader).
    Reference,
    /// Dots in palette colour `i` (network samples).
    Dots(usize),
    /// A line with a marker at every point, in palette colour `i` (few points, such as
    /// one per swept parameter value).
    Marked(usize),
    /// A translucent filled polygon in palette colour `i` whose vertices are the points
    /// (a spread: the upper edge left to right, then the lower edge back); no legend entry.
    Band(usize),
}

/// One named series of a panel.
pub struct Series {
    /// Legend text.
    pub label: String,
    /// How to draw it.
    pub style: Style,
    /// `(x, y)` points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
}

/// One panel (a chart) of a figure.
pub struct Panel {
    /// Panel caption.
    pub title: String,
    /// x axis description.
    pub x_desc: String,
    /// Names of the x positions 0, 1, 2, ... for an axis of categories (`None`: numeric
    /// ticks).
    pub x_categories: Option<Vec<String>>,
    /// y axis description.
    pub y_desc: String,
    /// Logarithmic y axis (non-positive values skipped).
    pub log_y: bool,
    /// What to draw.
    pub series: Vec<Series>,
    /// Text shown instead when there is no data.
    pub empty_text: &'static str,
    /// Where the legend goes.
    pub legend: Legend,
}

impl Panel {
    /// The series with a legend entry (a [`Style::Band`] or an empty label has none).
    fn labelled(&self) -> impl Iterator<Item = &Series> {
        self.series
            .iter()
            .filter(|s| !s.label.is_empty() && !matches!(s.style, Style::Band(_)))
    }

    /// Height a [`Legend::Right`] column needs, px (a row of room below the last entry).
    fn legend_column_height(&self) -> u32 {
        LEGEND_TOP + LEGEND_ROW * (self.labelled().count() as u32 + 1)
    }
}

/// Where a panel's legend goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Legend {
    /// In the upper right corner of the chart (over the data).
    UpperRight,
    /// In a column right of the chart, as wide as the longest label (for many series).
    Right,
}

/// Width of a legend column right of the chart for `labels`, px: the 14 px Hack font is
/// about 8.5 px a character, plus the line sample and margins.
fn legend_width<'a>(labels: impl Iterator<Item = &'a str>) -> u32 {
    let chars = labels.map(|l| l.chars().count()).max().unwrap_or(0);
    (chars as f64 * 8.5) as u32 + 60
}

fn register_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::HACK_REGULAR)
            .is_ok()
    });
    anyhow::ensure!(ok, "the embedded plot font does not parse");
    Ok(())
}

/// Axis tick text: up to 4 significant decimals for ordinary magnitudes, scientific
/// notation for very small or large ones (plotters' default prints float noise).
fn tick(v: &f64) -> String {
    let a = v.abs();
    // Linear ticks at zero come out as float noise such as -1.1e-16.
    if a < 1e-12 {
        return "0".to_owned();
    }
    if (1e-3..1e4).contains(&a) {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".to_owned()
        } else {
            s.to_owned()
        }
    } else {
        format!("{v:.1e}")
    }
}

fn thinned(points: &[(f64, f64)], log_y: bool) -> Vec<(f64, f64)> {
    let stride = points.len().div_ceil(MAX_POINTS).max(1);
    points
        .iter()
        .step_by(stride)
        .copied()
        .filter(|&(x, y)| x.abs() <= MAX_DRAWN && y.abs() <= MAX_DRAWN && (!log_y || y > 0.0))
        .collect()
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> Option<(f64, f64)> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        return None;
    }
    Some(if log {
        // Whole decades: plotters' log ticks crowd on ranges that are not.
        (
            10f64.powf(lo.log10().floor()),
            10f64.powf((hi * 1.01).log10().ceil()),
        )
    } else if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        (lo - 1.0, hi + 1.0)
    } else {
        // Each half padded on its own, so that the width of a wide range never overflows.
        let pad = 0.05 * hi - 0.05 * lo;
        (lo - pad, hi + pad)
    })
}

/// Draws `panels` stacked into `path`; returns the image size.
pub fn draw(path: &Path, title: &str, panels: &[Panel]) -> anyhow::Result<(u32, u32)> {
    register_font()?;
    // Panels grow to fit a legend column of many series.
    let column = panels
        .iter()
        .filter(|p| p.legend == Legend::Right)
        .map(Panel::legend_column_height)
        .max()
        .unwrap_or(0);
    let size = (
        WIDTH,
        TITLE_HEIGHT + PANEL_HEIGHT.max(column) * panels.len().max(1) as u32,
    );
    let fail = |e: &dyn std::fmt::Display| anyhow::anyhow!("drawing {}: {e}", path.display());
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let body = root
        .titled(title, (FONT, 24).into_font())
        .map_err(|e| fail(&e))?;
    for (area, panel) in body.split_evenly((panels.len(), 1)).iter().zip(panels) {
        draw_panel(area, panel).map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))?;
    Ok(size)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult<'a> =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'a> as DrawingBackend>::ErrorType>>;

fn draw_panel<'a>(area: &Area<'a>, panel: &Panel) -> DrawResult<'a> {
    let series: Vec<(&Series, Vec<(f64, f64)>)> = panel
        .series
        .iter()
        .map(|s| (s, thinned(&s.points, panel.log_y)))
        .collect();
    let xs = range(
        series.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)),
        false,
    );
    let ys = range(
        series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)),
        panel.log_y,
    );
    let (Some((x0, x1)), Some((y0, y1))) = (xs, ys) else {
        let (w, h) = area.dim_in_pixel();
        let style = TextStyle::from((FONT, 20).into_font()).color(&BLACK);
        area.draw_text(&panel.title, &style, (20, 10))?;
        return area.draw_text(panel.empty_text, &style, (w as i32 / 2 - 150, h as i32 / 2));
    };
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, (FONT, 18))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(90);
    if panel.legend == Legend::Right {
        let labels = panel.labelled().map(|s| s.label.as_str());
        builder.margin_right(8 + legend_width(labels));
    }
    if panel.log_y {
        let chart = builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
        fill(chart, panel, &series)?;
    } else {
        let chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;
        fill(chart, panel, &series)?;
    }
    if panel.legend == Legend::Right {
        legend_column(area, panel)?;
    }
    Ok(())
}

/// Colour and line width of a style.
fn color_of(style: Style) -> (RGBColor, u32) {
    match style {
        Style::Line(i) | Style::Dots(i) | Style::Band(i) => (COLORS[i % COLORS.len()], 1),
        Style::Marked(i) => (COLORS[i % COLORS.len()], 2),
        Style::Reference => (BLACK, 2),
    }
}

/// The [`Legend::Right`] column: a line sample and the label of every labelled series,
/// top down, in the margin right of the chart (drawn on the panel's area: the chart's
/// own legend is clipped to the plotting area).
fn legend_column<'a>(area: &Area<'a>, panel: &Panel) -> DrawResult<'a> {
    let width = legend_width(panel.labelled().map(|s| s.label.as_str()));
    let x = area.dim_in_pixel().0 as i32 - width as i32;
    let style = TextStyle::from((FONT, 14).into_font()).color(&BLACK);
    for (k, s) in panel.labelled().enumerate() {
        let y = (LEGEND_TOP + LEGEND_ROW * k as u32) as i32;
        let (color, _) = color_of(s.style);
        area.draw(&PathElement::new(
            vec![(x, y), (x + 20, y)],
            color.stroke_width(3),
        ))?;
        area.draw_text(&s.label, &style, (x + 28, y - 7))?;
    }
    Ok(())
}

/// Axes, series and legend of one panel, whatever the y scale.
fn fill<'a, Y>(
    mut chart: ChartContext<
        'a,
        BitMapBackend<'a>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, Y>,
    >,
    panel: &Panel,
    series: &[(&Series, Vec<(f64, f64)>)],
) -> DrawResult<'a>
where
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let category = |v: &f64| -> String {
        let names = panel.x_categories.as_deref().unwrap_or_default();
        let i = v.round();
        match names.get(i as usize) {
            Some(name) if (v - i).abs() < 1e-6 && i >= 0.0 => name.clone(),
            _ => String::new(),
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(&panel.x_desc)
        .y_desc(&panel.y_desc)
        .y_label_formatter(&tick)
        .label_style((FONT, 14));
    match &panel.x_categories {
        Some(names) => mesh
            .x_label_formatter(&category)
            .x_labels(names.len().max(2)),
        None => mesh.x_label_formatter(&tick),
    };
    mesh.draw()?;
    for (s, points) in series {
        add_series(&mut chart, s.label.clone(), s.style, points.clone())?;
    }
    if panel.legend == Legend::UpperRight {
        legend(&mut chart)?;
    }
    Ok(())
}

fn add_series<'a, Y>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'a>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, Y>,
    >,
    label: String,
    style: Style,
    points: Vec<(f64, f64)>,
) -> DrawResult<'a>
where
    Y: Ranged<ValueType = f64>,
{
    let (color, width) = color_of(style);
    let legend_color = color;
    let ann = match style {
        Style::Dots(_) => chart.draw_series(
            points
                .into_iter()
                .map(move |p| Circle::new(p, 2, color.filled())),
        )?,
        Style::Marked(_) => {
            chart.draw_series(LineSeries::new(points, color.stroke_width(width)).point_size(4))?
        }
        Style::Band(_) => {
            chart.draw_series(std::iter::once(Polygon::new(
                points,
                color.mix(0.15).filled(),
            )))?;
            return Ok(());
        }
        _ => chart.draw_series(LineSeries::new(points, color.stroke_width(width)))?,
    };
    ann.label(label).legend(move |(x, y)| {
        PathElement::new(vec![(x, y), (x + 20, y)], legend_color.stroke_width(3))
    });
    Ok(())
}

fn legend<'a, Y>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'a>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, Y>,
    >,
) -> DrawResult<'a>
where
    Y: Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
}

/// Panels, one per position component, of one per-agent vector quantity.
fn per_component(
    a: &Analysis,
    what: &str,
    y_desc: &str,
    value: impl Fn(&super::series::AgentSeries, usize, usize) -> Option<f64>,
) -> Vec<Panel> {
    let dim = a.agents.iter().map(|s| s.dim).max().unwrap_or(0);
    (0..dim.max(1))
        .map(|c| Panel {
            title: format!("{what}, component {}", c + 1),
            x_desc: TIME_DESC.into(),
            x_categories: None,
            y_desc: y_desc.to_owned(),
            log_y: false,
            series: a
                .agents
                .iter()
                .enumerate()
                .map(|(i, s)| Series {
                    label: format!("agent {}", s.node),
                    style: Style::Line(i),
                    points: (0..s.t.len())
                        .filter_map(|k| value(s, k, c).map(|v| (s.t[k], v)))
                        .collect(),
                })
                .collect(),
            empty_text: "no data",
            legend: Legend::UpperRight,
        })
        .collect()
}

/// Writes every figure of one run into `out`; returns `(file name, size)` of each.
pub fn write_all(a: &Analysis, out: &Path) -> anyhow::Result<Vec<(String, (u32, u32))>> {
    let name = &a.summary.run.scenario;
    let mut written = Vec::new();
    let mut figure = |file: &str, title: String, panels: Vec<Panel>| -> anyhow::Result<()> {
        let size = draw(&out.join(file), &title, &panels)?;
        written.push((file.to_owned(), size));
        Ok(())
    };

    let mut states = per_component(a, "position", "x_i", |s, k, c| s.position[k].map(|x| x[c]));
    for (c, p) in states.iter_mut().enumerate() {
        if c < a.leader.dim {
            p.series
                .insert(0, leader_series(a, f64::NEG_INFINITY, |t, x| (t, x[c])));
        }
    }
    figure(
        "states.png",
        format!("{name}: positions against the leader"),
        states,
    )?;
    // In a formation an agent tracks the leader plus its offset (ANALYZE.md).
    let err = if a.run.scenario.has_formation() {
        "x_i - o_i - x_0"
    } else {
        "x_i - x_0"
    };
    figure(
        "tracking.png",
        format!("{name}: tracking errors {err}"),
        per_component(a, "tracking error", err, |s, k, c| {
            s.tracking[k].map(|x| x[c])
        }),
    )?;
    figure(
        "sync.png",
        format!("{name}: synchronisation errors e_i"),
        per_component(a, "synchronisation error", "e_i", |s, k, c| Some(s.e[k][c])),
    )?;
    figure(
        "control.png",
        format!("{name}: control inputs u_i"),
        per_component(a, "control input", "u_i", |s, k, c| Some(s.u[k][c])),
    )?;
    if a.agents
        .iter()
        .any(|s| s.indicator.iter().any(|v| v.is_finite()))
    {
        let panel = Panel {
            title: "indicator I_i, Eq. (3.26)".into(),
            x_desc: TIME_DESC.into(),
            x_categories: None,
            y_desc: "I_i".into(),
            log_y: false,
            series: a
                .agents
                .iter()
                .enumerate()
                .map(|(i, s)| Series {
                    label: format!("agent {}", s.node),
                    style: Style::Line(i),
                    points: s
                        .t
                        .iter()
                        .copied()
                        .zip(s.indicator.iter().copied())
                        .collect(),
                })
                .collect(),
            empty_text: "no data",
            legend: Legend::UpperRight,
        };
        figure(
            "indicator.png",
            format!("{name}: chapter-3 indicator"),
            vec![panel],
        )?;
    }
    if a.run.scenario.has_formation() && a.leader.dim >= 2 {
        figure(
            "formation.png",
            format!("{name}: formation, components 1 and 2 of every position"),
            formation_panels(a),
        )?;
    }
    figure("network.png", format!("{name}: network"), network_panels(a))?;
    Ok(written)
}

/// The leader's samples from `from_s` (s) on, drawn as the reference line at
/// `point(t, x)`.
fn leader_series(
    a: &Analysis,
    from_s: f64,
    point: impl Fn(f64, &super::series::Vector) -> (f64, f64),
) -> Series {
    Series {
        label: "leader".into(),
        style: Style::Reference,
        points: a
            .leader
            .t
            .iter()
            .zip(&a.leader.x)
            .filter(|(&t, _)| t >= from_s)
            .map(|(&t, x)| point(t, x))
            .collect(),
    }
}

/// The plane of position components 1 and 2 seen from above (a top view for vehicles,
/// the joint plane for arms): the leader's path and each follower's track over the whole
/// run, then over the tail only, each panel closed by the formation's shape at its last
/// instant (the followers' final positions joined in node order).
fn formation_panels(a: &Analysis) -> Vec<Panel> {
    let from_s = [0.0, a.summary.tail_start_s];
    let captions = ["whole run", "tail"];
    from_s
        .iter()
        .zip(captions)
        .map(|(&from, caption)| {
            let mut series = vec![leader_series(a, from, |_, x| (x[0], x[1]))];
            let mut shape = Vec::new();
            for (i, s) in a.agents.iter().enumerate() {
                let track: Vec<(f64, f64)> =
                    s.t.iter()
                        .zip(&s.position)
                        .filter(|(&t, _)| t >= from)
                        .filter_map(|(_, p)| p.map(|x| (x[0], x[1])))
                        .collect();
                shape.extend(track.last().copied());
                series.push(Series {
                    label: format!("agent {}", s.node),
                    style: Style::Line(i),
                    points: track,
                });
            }
            if let Some(&first) = shape.first() {
                shape.push(first);
            }
            series.push(Series {
                label: "formation at the end".into(),
                style: Style::Marked(7),
                points: shape,
            });
            Panel {
                title: format!("component 2 against component 1, {caption} (t >= {from:.1} s)"),
                x_desc: "x_1".into(),
                x_categories: None,
                y_desc: "x_2".into(),
                log_y: false,
                series,
                empty_text: "no positions",
                legend: Legend::Right,
            }
        })
        .collect()
}

/// Latency against the sample's scenario time, and age-when-used against the scenario
/// time of the reception event (its log time shifted by the receiver's clock offset,
/// taken from its first control step).
fn network_panels(a: &Analysis) -> Vec<Panel> {
    let run = &a.run;
    let empty = "no network data (simulated run, or no agent file)";
    let mut latency = Vec::new();
    let mut age = Vec::new();
    for (i, e) in a.summary.edges.iter().enumerate() {
        let label = format!("{} -> {}", e.from, e.to);
        if let Some(rx) = run.rx.get(&(e.to, e.from)) {
            latency.push(Series {
                label: label.clone(),
                style: Style::Dots(i),
                points: rx
                    .iter()
                    .map(|r| (r.sample.t, r.latency_ns() as f64 * 1e-6))
                    .collect(),
            });
        }
        let offset = run
            .steps
            .get(&e.to)
            .and_then(|s| s.first())
            .map(|s| s.log_ns as f64 - s.value.t * 1e9);
        if let (Some(offset), Some(evs)) = (offset, run.rx_events.get(&e.to)) {
            age.push(Series {
                label,
                style: Style::Dots(i),
                points: evs
                    .iter()
                    .filter(|ev| ev.value.source == e.from && ev.value.age_used_ns >= 0)
                    .map(|ev| {
                        (
                            (ev.log_ns as f64 - offset) * 1e-9,
                            ev.value.age_used_ns as f64 * 1e-6,
                        )
                    })
                    .collect(),
            });
        }
    }
    vec![
        Panel {
            title: "end-to-end latency per edge (receiver log time - sender stamp)".into(),
            x_desc: TIME_DESC.into(),
            x_categories: None,
            y_desc: "latency [ms]".into(),
            log_y: false,
            series: latency,
            empty_text: empty,
            legend: Legend::UpperRight,
        },
        Panel {
            title: "age of the sample when a step used it".into(),
            x_desc: TIME_DESC.into(),
            x_categories: None,
            y_desc: "age [ms]".into(),
            log_y: false,
            series: age,
            empty_text: empty,
            legend: Legend::UpperRight,
        },
    ]
}

/// The comparison figure: `|x_i - x_0|` of two runs, one panel per agent of either run,
/// log scale.
pub fn write_compare(a: &Analysis, b: &Analysis, out: &Path) -> anyhow::Result<(u32, u32)> {
    let nodes: std::collections::BTreeSet<u32> =
        a.agents.iter().chain(&b.agents).map(|s| s.node).collect();
    let panels = nodes
        .iter()
        .map(|&node| {
            let series = [(a, "A", 0), (b, "B", 3)]
                .iter()
                .filter_map(|&(run, tag, color)| {
                    let s = run.agents.iter().find(|s| s.node == node)?;
                    Some(Series {
                        label: format!("{tag}: {}", run.run.label),
                        style: Style::Line(color),
                        points: (0..s.t.len())
                            .filter_map(|k| s.tracking[k].map(|x| (s.t[k], norm(&x, s.dim))))
                            .collect(),
                    })
                })
                .collect();
            Panel {
                title: format!("agent {node}: |x_i - x_0|"),
                x_desc: TIME_DESC.into(),
                x_categories: None,
                y_desc: "|x_i - x_0|".into(),
                log_y: true,
                series,
                empty_text: "no data",
                legend: Legend::UpperRight,
            }
        })
        .collect::<Vec<_>>();
    draw(
        &out.join("compare_tracking.png"),
        &format!("tracking errors: A vs B ({})", a.summary.run.scenario),
        &panels,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A diverging run's values as large as an f64 holds give a finite axis: those beyond
    /// [`MAX_DRAWN`] are not drawn, and the padding of what is left does not overflow.
    #[test]
    fn the_axes_of_a_diverging_run_stay_finite() {
        let points: Vec<(f64, f64)> = [-f64::MAX, -1e300, 0.5, 1e300, 8e307, f64::INFINITY]
            .iter()
            .enumerate()
            .map(|(k, &y)| (k as f64, y))
            .collect();
        let drawn = thinned(&points, false);
        assert_eq!(drawn, [(1.0, -1e300), (2.0, 0.5), (3.0, 1e300)]);
        let (y0, y1) = range(drawn.iter().map(|p| p.1), false).unwrap();
        assert!(y0.is_finite() && y1.is_finite() && y0 < -1e300 && y1 > 1e300);
        let (y0, y1) = range(drawn.iter().map(|p| p.1).filter(|&y| y > 0.0), true).unwrap();
        assert!(y0.is_finite() && y1.is_finite() && y0 <= 0.5 && y1 >= 1e300);
    }
}
