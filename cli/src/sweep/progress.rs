//! The progress line on stderr: runs done, elapsed time and an ETA, redrawn in place
//! with `\r` on a terminal; elsewhere (a pipe, a log file) only the final line.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Redraws at most this often.
const REDRAW: Duration = Duration::from_millis(200);
/// Width of the bar, characters.
const BAR: usize = 30;

/// Progress over a known number of runs.
pub struct Progress {
    total: usize,
    started: Instant,
    tty: bool,
    drawn: Option<Instant>,
}

impl Progress {
    /// Starts the clock for `total` runs.
    pub fn new(total: usize) -> Progress {
        Progress {
            total,
            started: Instant::now(),
            tty: std::io::stderr().is_terminal(),
            drawn: None,
        }
    }

    /// Wall time since [`Progress::new`].
    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }

    /// Shows `done` runs finished (throttled; nothing when stderr is not a terminal).
    pub fn update(&mut self, done: usize) {
        if !self.tty || self.drawn.is_some_and(|t| t.elapsed() < REDRAW) {
            return;
        }
        self.drawn = Some(Instant::now());
        let elapsed = self.elapsed().as_secs_f64();
        let eta = if done == 0 {
            "eta --".to_owned()
        } else {
            let left = elapsed / done as f64 * (self.total - done) as f64;
            format!("eta {}", clock(left))
        };
        let filled = BAR * done / self.total.max(1);
        eprint!(
            "\rcoop sweep: [{}{}] {done}/{} runs, {} elapsed, {eta}   ",
            "#".repeat(filled),
            "-".repeat(BAR - filled),
            self.total,
            clock(elapsed),
        );
        let _ = std::io::stderr().flush();
    }

    /// The final line, always printed.
    pub fn finish(&self, done: usize) {
        let end = if self.tty { "\r" } else { "" };
        eprintln!(
            "{end}coop sweep: {done}/{} runs in {}{}",
            self.total,
            clock(self.elapsed().as_secs_f64()),
            " ".repeat(if self.tty { BAR + 20 } else { 0 }),
        );
    }
}

/// `m:ss` (or `h:mm:ss`) of `s` seconds.
fn clock(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match (s / 3600, s / 60 % 60, s % 60) {
        (0, m, s) => format!("{m}:{s:02}"),
        (h, m, s) => format!("{h}:{m:02}:{s:02}"),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn clock_reads_minutes_and_hours() {
        assert_eq!(super::clock(5.4), "0:05");
        assert_eq!(super::clock(125.0), "2:05");
        assert_eq!(super::clock(3725.0), "1:02:05");
    }
}
