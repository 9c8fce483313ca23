//! `coop top SCENARIO`: a terminal dashboard of a running experiment. It joins the run's
//! Zenoh network as a passive observer ([`LiveWatch`]: the nodes' liveliness tokens and
//! live statistics, published once a second by every process; it publishes nothing and no
//! state traffic is routed to it) and shows, per node, refreshed four times a second:
//! alive or gone, scenario time, loop rate, tracking error with its recent history,
//! overruns, wake lateness p99 and queue drops. Keys: `q` quits, `p` pauses, `s` sorts.

use common::scenario::Scenario;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::widgets::{Block, Paragraph, Row, Table};
use runtime::process::live::{LiveStats, LiveWatch, STALE_AFTER};
use runtime::transport::keys;
use runtime::transport::session::TransportConfig;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

/// Arguments of `coop top`.
#[derive(clap::Args)]
pub struct TopArgs {
    /// Scenario TOML file of the run to watch (its name and its nodes).
    scenario: PathBuf,
    /// Endpoint of a process of the run (e.g. the leader's `--listen` endpoint).
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "zenoh_config")]
    connect: Vec<String>,
    /// A Zenoh JSON5 configuration to join with instead (a router client, say).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Also serve the run to the Foxglove app on ADDR:PORT (default 127.0.0.1:8765), as
    /// `coop launch --foxglove` does.
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1,
          default_missing_value = crate::foxglove::DEFAULT_ADDR)]
    foxglove: Option<String>,
}

/// Error history kept per node, one value per publication (s).
const HISTORY: usize = 30;
/// Screen refresh period.
const REFRESH: Duration = Duration::from_millis(250);

/// What the dashboard knows of one node.
#[derive(Clone, Debug)]
struct NodeView {
    last: LiveStats,
    at: Instant,
    /// Loop rate from the last two publications, Hz.
    rate_hz: Option<f64>,
    errors: VecDeque<f64>,
}

impl NodeView {
    /// The view after publication `live`, arrived at `at`, given the view before it.
    fn update(view: Option<NodeView>, live: LiveStats, at: Instant) -> NodeView {
        let rate_hz = view.as_ref().and_then(|v| {
            let dt = at.duration_since(v.at).as_secs_f64();
            let ticks = live
                .loop_stats
                .ticks_run
                .checked_sub(v.last.loop_stats.ticks_run)?;
            (dt > 0.0).then(|| ticks as f64 / dt)
        });
        let mut errors = view.map(|v| v.errors).unwrap_or_default();
        if let Some(e) = live.tracking_error {
            if errors.len() == HISTORY {
                errors.pop_front();
            }
            errors.push_back(e);
        }
        NodeView {
            last: live,
            at,
            rate_hz,
            errors,
        }
    }
}

/// Row order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SortBy {
    Node,
    Error,
    Lateness,
}

impl SortBy {
    fn next(self) -> SortBy {
        match self {
            SortBy::Node => SortBy::Error,
            SortBy::Error => SortBy::Lateness,
            SortBy::Lateness => SortBy::Node,
        }
    }

    fn name(self) -> &'static str {
        match self {
            SortBy::Node => "node",
            SortBy::Error => "tracking error",
            SortBy::Lateness => "lateness",
        }
    }
}

/// Column titles of the table: tracking error `|x_i - x_0|`, synchronisation error
/// `|e_i|`, control effort `|u_i|`, queue drops, and per incoming edge `source:age
/// ms/lost` (age of the sample the last step used; lost: dropped by netem, refused, or never
/// arrived).
const COLUMNS: [&str; 12] = [
    "node",
    "state",
    "t (s)",
    "rate (Hz)",
    "error",
    "sync",
    "|u|",
    "overruns",
    "late p99 (us)",
    "drops",
    "edges (age ms/lost)",
    "error history",
];

/// Widths of the columns, characters.
const WIDTHS: [u16; 12] = [8, 7, 7, 9, 9, 9, 8, 8, 13, 6, 30, HISTORY as u16];

/// An agent's incoming edges as `source:age/lost`, `-` for the age of an edge not live.
fn edges_cell(edges: &[runtime::process::live::LiveEdge]) -> String {
    edges
        .iter()
        .map(|e| {
            let age = e.age_ms.map_or("-".to_owned(), |a| format!("{a:.2}"));
            format!("{}:{age}/{}", e.source, e.lost)
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The table's rows for nodes `0..=followers`: `state` is `alive` or `gone` by the
/// liveliness token, `waiting` before a node's first statistics, `stale` when they stopped
/// coming while its token is there.
fn rows(
    board: &BTreeMap<u32, NodeView>,
    alive: &BTreeSet<u32>,
    (now, followers): (Instant, u32),
    sort: SortBy,
) -> Vec<[String; 12]> {
    let mut nodes: Vec<u32> = (0..=followers).collect();
    let key = |n: &u32| {
        board.get(n).map_or(0.0, |v| match sort {
            SortBy::Node => 0.0,
            SortBy::Error => -v.last.tracking_error.unwrap_or(0.0),
            SortBy::Lateness => -(v.last.loop_stats.lateness.p99_ns as f64),
        })
    };
    nodes.sort_by(|a, b| key(a).total_cmp(&key(b)).then(a.cmp(b)));
    nodes
        .into_iter()
        .map(|n| {
            let name = if n == 0 {
                "leader".to_owned()
            } else {
                format!("agent {n}")
            };
            let Some(v) = board.get(&n) else {
                let state = if alive.contains(&n) {
                    "waiting"
                } else {
                    "gone"
                };
                let mut row: [String; 12] = std::array::from_fn(|_| "-".to_owned());
                row[0] = name;
                row[1] = state.into();
                row[11] = String::new();
                return row;
            };
            let state = if !alive.contains(&n) {
                "gone"
            } else if now.duration_since(v.at) > STALE_AFTER {
                "stale"
            } else {
                "alive"
            };
            let s = &v.last;
            [
                name,
                state.into(),
                format!("{:.1}", s.t_s),
                v.rate_hz.map_or("-".into(), |r| format!("{r:.0}")),
                s.tracking_error.map_or("-".into(), |e| format!("{e:.4}")),
                s.sync_error.map_or("-".into(), |e| format!("{e:.4}")),
                s.control_effort.map_or("-".into(), |u| format!("{u:.2}")),
                s.loop_stats.overruns.to_string(),
                (s.loop_stats.lateness.p99_ns / 1000).to_string(),
                s.queue_dropped.to_string(),
                edges_cell(&s.edges),
                sparkline(&v.errors),
            ]
        })
        .collect()
}

/// `values` as block characters scaled to their maximum.
fn sparkline(values: &VecDeque<f64>) -> String {
    const BARS: [char; 8] = ['▁', '▂', '▃', '▄', '▅', '▆', '▇', '█'];
    let max = values.iter().copied().fold(0.0, f64::max);
    values
        .iter()
        .map(|&v| {
            if max > 0.0 {
                BARS[((v / max) * 7.0).round().clamp(0.0, 7.0) as usize]
            } else {
                BARS[0]
            }
        })
        .collect()
}

/// Runs the command.
pub fn run(args: TopArgs) -> ExitCode {
    let scenario = match Scenario::load(&args.scenario, &[]) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("coop top: {e}");
            return ExitCode::from(crate::EXIT_BAD_INPUT);
        }
    };
    let net = match (&args.zenoh_config, args.connect.is_empty()) {
        (Some(f), _) => TransportConfig::File(f.clone()),
        (None, false) => TransportConfig::Embedded {
            listen: vec![],
            connect: args.connect.clone(),
        },
        (None, true) => {
            eprintln!(
                "coop top: give --connect ENDPOINT (a process of the run) or --zenoh-config FILE"
            );
            return ExitCode::from(crate::EXIT_BAD_INPUT);
        }
    };
    let foxglove = match &args.foxglove {
        Some(addr) => match crate::foxglove::FoxgloveLive::start(addr, &net, &scenario) {
            Ok(live) => Some(live),
            Err(e) => {
                eprintln!("coop top: {e:#}");
                return ExitCode::FAILURE;
            }
        },
        None => None,
    };
    let watched = watch(&scenario, &net);
    if let Some(live) = foxglove {
        live.stop("coop top");
    }
    match watched {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coop top: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn watch(scenario: &Scenario, net: &TransportConfig) -> anyhow::Result<()> {
    let key = keys::Scenario::new(&scenario.spec.name)?;
    let board: Arc<Mutex<BTreeMap<u32, NodeView>>> = Arc::default();
    let sink = Arc::clone(&board);
    let live = LiveWatch::open(net, &key, move |s| {
        let mut b = sink.lock().unwrap_or_else(PoisonError::into_inner);
        let view = NodeView::update(b.remove(&s.node), s, Instant::now());
        b.insert(view.last.node, view);
    })?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }
    let followers = scenario.spec.graph.nodes as u32;
    let title = format!(" coop top: {} ({} agents) ", scenario.spec.name, followers);
    let mut terminal = ratatui::init();
    let (mut sort, mut paused) = (SortBy::Node, false);
    let mut shown = Vec::new();
    let result = loop {
        if stop.load(Ordering::Relaxed) {
            break Ok(());
        }
        if !paused {
            let b = board.lock().unwrap_or_else(PoisonError::into_inner);
            shown = rows(&b, &live.alive(), (Instant::now(), followers), sort);
        }
        let help = format!(
            " q quit  p {}  s sort (by {}) ",
            if paused { "resume" } else { "pause" },
            sort.name()
        );
        let drawn = terminal.draw(|frame| {
            let [table_area, help_area] =
                Layout::vertical([Constraint::Min(3), Constraint::Length(1)]).areas(frame.area());
            let widths = WIDTHS.map(Constraint::Length);
            let table = Table::new(shown.iter().map(|r| Row::new(r.clone())), widths)
                .header(Row::new(COLUMNS))
                .block(Block::bordered().title(title.as_str()));
            frame.render_widget(table, table_area);
            frame.render_widget(Paragraph::new(help.as_str()), help_area);
        });
        if let Err(e) = drawn {
            break Err(e.into());
        }
        match event::poll(REFRESH) {
            Ok(true) => {}
            Ok(false) => continue,
            Err(e) => break Err(e.into()),
        }
        if let Ok(Event::Key(k)) = event::read() {
            if k.kind != KeyEventKind::Press {
                continue;
            }
            match k.code {
                KeyCode::Char('q') | KeyCode::Esc => break Ok(()),
                KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => break Ok(()),
                KeyCode::Char('p') => paused = !paused,
                KeyCode::Char('s') => sort = sort.next(),
                _ => {}
            }
        }
    };
    ratatui::restore();
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use runtime::process::live::LiveEdge;

    fn live(node: u32, ticks: u64, error: Option<f64>, p99_us: u64) -> LiveStats {
        let mut s = LiveStats {
            node,
            t_s: ticks as f64 * 1e-3,
            tracking_error: error,
            sync_error: error.map(|e| e / 2.0),
            control_effort: error.map(|e| e * 100.0),
            edges: error.map_or(vec![], |_| {
                vec![
                    LiveEdge {
                        source: 0,
                        age_ms: Some(1.04),
                        lost: 0,
                    },
                    LiveEdge {
                        source: 2,
                        age_ms: None,
                        lost: 3,
                    },
                ]
            }),
            ..Default::default()
        };
        s.loop_stats.ticks_run = ticks;
        s.loop_stats.lateness.p99_ns = p99_us * 1000;
        s
    }

    #[test]
    fn rows_show_state_rate_and_history_and_sort() {
        let t0 = Instant::now();
        let t1 = t0 + Duration::from_secs(1);
        let mut board = BTreeMap::new();
        for (node, e, late) in [(0, None, 40), (1, Some(0.5), 90), (2, Some(0.1), 60)] {
            let first = NodeView::update(None, live(node, 1000, e.map(|e| e * 2.0), late), t0);
            board.insert(
                node,
                NodeView::update(Some(first), live(node, 2000, e, late), t1),
            );
        }
        // Node 2's token is gone; node 3 has not reported yet but is up.
        let alive: BTreeSet<u32> = [0, 1, 3].into_iter().collect();
        let r = rows(&board, &alive, (t1, 3), SortBy::Node);
        assert_eq!(
            r.iter().map(|r| r[0].as_str()).collect::<Vec<_>>(),
            ["leader", "agent 1", "agent 2", "agent 3"]
        );
        assert_eq!(r[0][1], "alive");
        assert_eq!(r[1][3], "1000");
        assert_eq!(r[1][11], "█▅");
        // Agent 1: sync error, control effort, and its edges from the leader and node 2.
        assert_eq!((r[1][5].as_str(), r[1][6].as_str()), ("0.2500", "50.00"));
        assert_eq!(r[1][10], "0:1.04/0 2:-/3");
        assert_eq!((r[0][5].as_str(), r[0][10].as_str()), ("-", ""));
        assert_eq!(r[2][1], "gone");
        assert_eq!(r[3][1], "waiting");
        let stale = rows(
            &board,
            &alive,
            (t1 + Duration::from_secs(5), 3),
            SortBy::Node,
        );
        assert_eq!(stale[0][1], "stale");
        let by_error = rows(&board, &alive, (t1, 3), SortBy::Error);
        assert_eq!(by_error[0][0], "agent 1");
        let by_lateness = rows(&board, &alive, (t1, 3), SortBy::Lateness);
        assert_eq!(by_lateness[0][0], "agent 1");
        assert_eq!(by_lateness[1][0], "agent 2");
    }
}
