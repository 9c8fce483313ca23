//! Host steal time: how long the hypervisor kept this machine's virtual CPUs from running
//! while they had work, from the `steal` column of `/proc/stat`.
//!
//! On a VM a loop can overrun because its own step is slow, or because the host did not
//! run the vCPU at all: the second shows up as steal time, the first does not. Each process
//! samples it once per second on a helper thread (never on the loop thread: reading
//! `/proc/stat` is file I/O) and reports it next to its overruns, so a user can tell a
//! stalled host from a slow step. The figures are machine-wide (all vCPUs), in ns; the
//! kernel counts in `USER_HZ` ticks (10 ms on Linux), so totals below 10 ms per CPU read 0.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// How often the monitor reads `/proc/stat`: the resolution of [`StealStats::max_per_s_ns`].
pub const SAMPLE_INTERVAL: Duration = Duration::from_secs(1);

/// Steal time seen while a monitor ran. All-`Copy`, readable on the loop thread.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StealStats {
    /// Whether `/proc/stat` had a steal column (false: not Linux, or no permission).
    pub available: bool,
    /// Steal time summed over all CPUs since the monitor started, ns.
    pub total_ns: u64,
    /// The largest steal time (all CPUs) within one sampling interval, ns.
    pub max_per_s_ns: u64,
    /// Sampling intervals with any steal time.
    pub intervals_with_steal: u64,
    /// Sampling intervals completed.
    pub intervals: u64,
}

/// The machine-wide steal time in `/proc/stat` text, in `USER_HZ` ticks: the 8th number of
/// the aggregate `cpu` line (`user nice system idle iowait irq softirq steal ...`). `None`
/// when there is no such line or column (kernels before 2.6.11).
pub fn parse_steal_ticks(proc_stat: &str) -> Option<u64> {
    let line = proc_stat.lines().find(|l| l.starts_with("cpu "))?;
    line.split_ascii_whitespace().nth(8)?.parse().ok()
}

/// Nanoseconds per `USER_HZ` tick of `/proc/stat`.
fn ns_per_tick() -> u64 {
    // SAFETY: sysconf only reads a constant.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    1_000_000_000 / u64::try_from(hz).ok().filter(|&h| h > 0).unwrap_or(100)
}

fn read_steal_ticks() -> Option<u64> {
    parse_steal_ticks(&std::fs::read_to_string("/proc/stat").ok()?)
}

#[derive(Default)]
struct Shared {
    available: AtomicBool,
    total_ns: AtomicU64,
    max_per_s_ns: AtomicU64,
    intervals_with_steal: AtomicU64,
    intervals: AtomicU64,
    stop: AtomicBool,
}

impl Shared {
    fn stats(&self) -> StealStats {
        StealStats {
            available: self.available.load(Ordering::Relaxed),
            total_ns: self.total_ns.load(Ordering::Relaxed),
            max_per_s_ns: self.max_per_s_ns.load(Ordering::Relaxed),
            intervals_with_steal: self.intervals_with_steal.load(Ordering::Relaxed),
            intervals: self.intervals.load(Ordering::Relaxed),
        }
    }

    /// Adds one interval whose steal was `ns`.
    fn add(&self, ns: u64) {
        self.total_ns.fetch_add(ns, Ordering::Relaxed);
        self.max_per_s_ns.fetch_max(ns, Ordering::Relaxed);
        if ns > 0 {
            self.intervals_with_steal.fetch_add(1, Ordering::Relaxed);
        }
        self.intervals.fetch_add(1, Ordering::Relaxed);
    }
}

/// A helper thread sampling the host's steal time every [`SAMPLE_INTERVAL`].
pub struct StealMonitor {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl StealMonitor {
    /// Starts the thread `coop-steal`. Where `/proc/stat` has no steal column the monitor
    /// runs no thread and reports `available: false`.
    pub fn start() -> StealMonitor {
        let shared = Arc::new(Shared::default());
        let Some(first) = read_steal_ticks() else {
            return StealMonitor {
                shared,
                thread: None,
            };
        };
        shared.available.store(true, Ordering::Relaxed);
        let thread = {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new()
                .name("coop-steal".into())
                .spawn(move || {
                    let ns_per_tick = ns_per_tick();
                    let mut last = first;
                    while !shared.stop.load(Ordering::Acquire) {
                        std::thread::park_timeout(SAMPLE_INTERVAL);
                        let Some(now) = read_steal_ticks() else { break };
                        shared.add(now.saturating_sub(last) * ns_per_tick);
                        last = now;
                    }
                })
                .ok()
        };
        StealMonitor { shared, thread }
    }

    /// The figures so far (whole intervals only), readable while the monitor runs.
    pub fn now(&self) -> StealStats {
        self.shared.stats()
    }

    /// Stops the thread (counting the partial last interval) and returns the final figures.
    pub fn stop(mut self) -> StealStats {
        self.halt();
        self.shared.stats()
    }

    fn halt(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            // The thread only reads a file; a panic there loses figures, nothing else.
            let _ = t.join();
        }
    }
}

impl Drop for StealMonitor {
    fn drop(&mut self) {
        self.halt();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_steal_column_is_the_eighth_number_of_the_cpu_line() {
        let text = "cpu  28360 0 2684 36826 168 0 30 113 0 0\n\
                    cpu0 14000 0 1300 18000 80 0 15 60 0 0\n\
                    intr 1 2 3\n";
        assert_eq!(parse_steal_ticks(text), Some(113));
        // Too old a kernel: no steal column.
        assert_eq!(parse_steal_ticks("cpu  1 2 3 4 5 6 7\n"), None);
        assert_eq!(parse_steal_ticks("intr 1 2\n"), None);
        assert_eq!(parse_steal_ticks("cpu  1 2 3 4 5 6 7 x\n"), None);
    }

    #[test]
    fn intervals_accumulate_total_maximum_and_count() {
        let s = Shared::default();
        for ns in [0, 20_000_000, 0, 10_000_000] {
            s.add(ns);
        }
        let st = s.stats();
        assert_eq!(st.total_ns, 30_000_000);
        assert_eq!(st.max_per_s_ns, 20_000_000);
        assert_eq!(st.intervals_with_steal, 2);
        assert_eq!(st.intervals, 4);
    }

    #[test]
    fn a_monitor_stops_at_once_and_reports_whether_it_could_read() {
        let m = StealMonitor::start();
        let st = m.stop();
        assert_eq!(st.available, read_steal_ticks().is_some());
        assert!(st.intervals <= 1, "{st:?}");
    }
}
