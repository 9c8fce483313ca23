//! `coop launch`'s live status line: how far the run is and how it goes, from the live
//! statistics every process publishes once a second (`runtime::process::live`). The
//! launcher joins the run's Zenoh network as a passive observer: it subscribes to the
//! statistics keys only, so no state traffic is routed to it and nothing it does reaches
//! the loops. On a terminal the line is redrawn in place; otherwise a plain line is
//! printed every interval (and never an escape code).

use runtime::process::live::{LiveStats, LiveWatch, STALE_AFTER};
use runtime::transport::keys;
use runtime::transport::session::TransportConfig;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Refresh period on a terminal.
const TTY_INTERVAL: Duration = Duration::from_millis(500);
/// Period of the plain lines when the output is not a terminal.
const PLAIN_INTERVAL: Duration = Duration::from_secs(10);

/// Clears the terminal line the status is drawn on (only ever written to a terminal).
pub const CLEAR_LINE: &str = "\r\x1b[2K";

/// The latest statistics of each node, with when they arrived.
type Latest = Arc<Mutex<BTreeMap<u32, (Instant, LiveStats)>>>;

/// A running status line; [`StatusLine::finish`] ends it.
pub struct StatusLine {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    tty: bool,
    _watch: LiveWatch,
}

/// What the line is about: the scenario's key name, its horizon and its process count.
pub struct Run<'a> {
    /// The scenario's key prefix.
    pub key: &'a keys::Scenario,
    /// Horizon, s.
    pub duration_s: f64,
    /// Processes (the leader and the agents).
    pub processes: usize,
}

impl StatusLine {
    /// Joins the network described by `net` and starts printing on stderr every
    /// `interval` (default: 0.5 s on a terminal, 10 s otherwise).
    pub fn start(
        net: &TransportConfig,
        run: Run<'_>,
        interval: Option<Duration>,
    ) -> Result<StatusLine, String> {
        let tty = std::io::stderr().is_terminal();
        let interval = interval.unwrap_or(if tty { TTY_INTERVAL } else { PLAIN_INTERVAL });
        let latest: Latest = Arc::default();
        let sink = Arc::clone(&latest);
        let watch = LiveWatch::open(net, run.key, move |live| {
            let mut m = sink.lock().unwrap_or_else(PoisonError::into_inner);
            m.insert(live.node, (Instant::now(), live));
        })
        .map_err(|e| e.to_string())?;
        let stop = Arc::new(AtomicBool::new(false));
        let (flag, duration_s, processes) = (Arc::clone(&stop), run.duration_s, run.processes);
        let thread = std::thread::Builder::new()
            .name("status-line".into())
            .spawn(move || {
                let mut next = Instant::now() + interval;
                while !flag.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(50));
                    if Instant::now() < next {
                        continue;
                    }
                    next += interval;
                    let line = {
                        let m = latest.lock().unwrap_or_else(PoisonError::into_inner);
                        render(&m, Instant::now(), duration_s, processes)
                    };
                    let mut err = std::io::stderr().lock();
                    let _ = if tty {
                        write!(err, "{CLEAR_LINE}{line}")
                    } else {
                        writeln!(err, "{line}")
                    };
                    let _ = err.flush();
                }
            })
            .map_err(|e| format!("cannot start the status thread: {e}"))?;
        Ok(StatusLine {
            stop,
            thread: Some(thread),
            tty,
            _watch: watch,
        })
    }

    /// Stops the line (and clears it on a terminal).
    pub fn finish(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if self.tty {
            eprint!("{CLEAR_LINE}");
        }
    }
}

/// The status text: scenario time and progress with an ETA, the processes whose
/// statistics are fresh, the worst current tracking error, overruns and queue drops so far.
fn render(
    latest: &BTreeMap<u32, (Instant, LiveStats)>,
    now: Instant,
    duration_s: f64,
    processes: usize,
) -> String {
    let fresh = latest
        .values()
        .filter(|(at, _)| now.duration_since(*at) <= STALE_AFTER)
        .count();
    let t = latest.values().map(|(_, s)| s.t_s).fold(0.0, f64::max);
    let progress = if duration_s > 0.0 {
        (100.0 * t / duration_s).clamp(0.0, 100.0)
    } else {
        100.0
    };
    let worst = latest
        .values()
        .filter_map(|(_, s)| s.tracking_error.map(|e| (e, s.node)))
        .max_by(|a, b| a.0.total_cmp(&b.0));
    let worst = match worst {
        Some((e, node)) => format!("worst tracking error {e:.3} (agent {node})"),
        None => "no tracking error yet".into(),
    };
    let overruns: u64 = latest.values().map(|(_, s)| s.loop_stats.overruns).sum();
    let dropped: u64 = latest.values().map(|(_, s)| s.queue_dropped).sum();
    format!(
        "coop launch: t = {t:.1} of {duration_s:.1} s ({progress:.0} %), ETA {:.0} s; {} of {processes} processes reporting; {worst}; overruns {overruns}; queue drops {dropped}",
        (duration_s - t).max(0.0),
        fresh,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(node: u32, t_s: f64, e: Option<f64>, overruns: u64) -> LiveStats {
        let mut s = LiveStats {
            node,
            t_s,
            tracking_error: e,
            queue_dropped: 1,
            ..Default::default()
        };
        s.loop_stats.overruns = overruns;
        s
    }

    #[test]
    fn the_line_says_progress_freshness_the_worst_node_and_totals() {
        let now = Instant::now();
        let old = now - Duration::from_secs(10);
        let m: BTreeMap<_, _> = [
            (0, (now, stats(0, 10.0, None, 2))),
            (1, (now, stats(1, 9.0, Some(0.25), 1))),
            (2, (old, stats(2, 3.0, Some(0.5), 0))),
        ]
        .into_iter()
        .collect();
        let line = render(&m, now, 40.0, 3);
        assert_eq!(
            line,
            "coop launch: t = 10.0 of 40.0 s (25 %), ETA 30 s; 2 of 3 processes reporting; worst tracking error 0.500 (agent 2); overruns 3; queue drops 3"
        );
        let empty = render(&BTreeMap::new(), now, 40.0, 6);
        assert!(
            empty.contains("0 of 6") && empty.contains("no tracking error yet"),
            "{empty}"
        );
    }
}
