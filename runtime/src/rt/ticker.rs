//! The fixed-period loop: one dedicated thread ticking on absolute `CLOCK_MONOTONIC` deadlines
//! `start + index * period`.
//!
//! Every tick goes through the same phases, in this order:
//!
//! 1. **Wait** (the [`SleepPolicy`]): block until the tick's deadline. Nothing else belongs here.
//! 2. **Body** (the closure given to [`spawn_loop`]), which in an agent does, in order:
//!    - *read slots*: [`Slot::read`](super::slot::Slot::read) each in-neighbour's latest
//!      sample (lock-free copy) and note its age in an
//!      [`AgeStats`](super::sample_age::AgeStats);
//!    - *step*: run the pure control step with `tick.measured_period_ns` as the step length,
//!      and integrate the plant;
//!    - *publish*: [`Handoff::push`](super::handoff::Handoff::push) the new state to the
//!      publisher thread;
//!    - *log*: push the telemetry record to the MCAP writer thread.
//!
//!    The body must not allocate, take a contended lock or do blocking I/O (no `println!`, no
//!    `tracing` events that reach a writer, no channel send that can block); everything slow
//!    belongs to another thread behind a handoff.
//! 3. **Account** (the loop itself): record wake lateness and step compute time, detect an
//!    overrun and pick the next deadline, and once per second copy a fixed-size
//!    [`LoopStatsSnapshot`] into a slot that other threads read.
//!
//! Overruns follow ros2_control: if the body ends after the next tick's deadline, the loop
//! counts one overrun, skips every deadline that has already passed (it never runs ticks back
//! to back to catch up) and continues on the grid; the skipped count is passed to the next tick
//! in [`Tick::skipped_before`]. A monitor thread (not the loop thread) reads the snapshot once a
//! second and emits a throttled `tracing` warning when overruns were counted.
//!
//! The loop reads and waits on its clock through [`TimeSource`]: `CLOCK_MONOTONIC` in
//! production ([`Monotonic`]), a fake clock in the tests, so that the wait, overrun and skip
//! logic is tested tick by tick without depending on how the test machine schedules threads.

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::allocations;
use super::clock::{monotonic_now_ns, sleep_until};
use super::histogram::{Histogram, HistogramSummary};
use super::sched::{
    lock_all_memory, minimal_timer_slack, pin_current_thread, request_realtime, Grant,
    RealtimeReport,
};
use super::sleep_policy::SleepPolicy;
use super::slot::Slot;

/// How often the loop publishes a [`LoopStatsSnapshot`] and the monitor checks it, in ns.
const SNAPSHOT_INTERVAL_NS: u64 = 1_000_000_000;

/// Before the first tick the loop sleeps in slices of this many ns, checking for
/// [`LoopHandle::stop`] between them, so that a loop waiting for a distant start can be stopped.
const START_SLICE_NS: u64 = 100_000_000;

/// Configuration of one loop thread.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    /// Thread name, also used in warnings (the OS sees its first 15 bytes).
    pub name: String,
    /// Tick period in ns (1 kHz = 1_000_000). Must be positive.
    pub period_ns: u64,
    /// `CLOCK_MONOTONIC` ns of the first deadline (see
    /// [`monotonic_from_unix_ns`](super::clock::monotonic_from_unix_ns) for an announced
    /// wall-clock start); `None` starts one period after the thread is set up. If the start has
    /// already passed, the loop joins the grid at its next deadline and counts the missed ones
    /// as skipped.
    pub start_ns: Option<u64>,
    /// How to wait for each deadline.
    pub sleep: SleepPolicy,
    /// SCHED_FIFO priority (1..=99) to request for the loop thread; `None` keeps the default
    /// scheduler.
    pub realtime: Option<i32>,
    /// Lock the process's memory (`mlockall`) before the first tick.
    pub lock_memory: bool,
    /// Pin the loop thread to this CPU (0-based).
    pub cpu: Option<usize>,
    /// Stop after this many executed ticks (body calls); `None` runs until stopped.
    pub max_ticks: Option<u64>,
}

impl LoopConfig {
    /// A loop named `name` ticking every `period_ns`, starting one period from now, with the
    /// default sleep policy and no real-time requests.
    pub fn new(name: impl Into<String>, period_ns: u64) -> LoopConfig {
        LoopConfig {
            name: name.into(),
            period_ns,
            start_ns: None,
            sleep: SleepPolicy::default(),
            realtime: None,
            lock_memory: false,
            cpu: None,
            max_ticks: None,
        }
    }

    /// Check the fields, naming the loop, the field and the value on error.
    pub fn validate(&self) -> Result<(), String> {
        let name = &self.name;
        if name.contains('\0') {
            return Err(format!("loop {name:?}: name must not contain a NUL byte"));
        }
        if self.period_ns == 0 {
            return Err(format!("loop {name:?}: period_ns must be positive (got 0)"));
        }
        if let Some(p) = self.realtime {
            if !(1..=99).contains(&p) {
                return Err(format!(
                    "loop {name:?}: realtime priority must be in 1..=99 (got {p})"
                ));
            }
        }
        Ok(())
    }
}

/// What the body learns about the tick it runs in. All times are `CLOCK_MONOTONIC` ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Tick number since the start, counting skipped ticks: this tick's deadline is
    /// `start + index * period`.
    pub index: u64,
    /// When this tick was due.
    pub deadline_ns: u64,
    /// When the loop thread woke up for it.
    pub woke_ns: u64,
    /// `woke_ns - deadline_ns` (0 if it woke early, which the policies never do).
    pub lateness_ns: u64,
    /// Time since the previous executed tick woke, in ns: the step length to integrate over.
    /// The nominal period on the first tick.
    pub measured_period_ns: u64,
    /// Deadlines skipped right before this tick because of an overrun (or a start in the past).
    pub skipped_before: u64,
    /// The nominal period, in ns.
    pub period_ns: u64,
    /// Whether this tick's statistics become the loop's published snapshot
    /// ([`LoopHandle::snapshot`], about once per second) right after its body: a body that
    /// publishes figures of its own for the same instant does it on such ticks.
    pub snapshot_due: bool,
}

/// What the body tells the loop after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Run the next tick.
    Continue,
    /// Stop the loop after this tick.
    Stop,
}

/// Why a loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// [`LoopHandle::stop`] was called (or the handle dropped).
    Requested,
    /// The body returned [`Flow::Stop`].
    Body,
    /// [`LoopConfig::max_ticks`] ticks ran.
    MaxTicks,
}

/// Counters and histograms of a loop, kept by the loop thread.
#[derive(Debug, Clone)]
pub struct LoopStats {
    /// Ticks executed (body calls).
    pub ticks_run: u64,
    /// Ticks whose body ended after the next deadline (for [`SleepPolicy::Naive`], which has no
    /// deadlines: whose body took longer than a period).
    pub overruns: u64,
    /// Deadlines skipped, after overruns or because the start had passed.
    pub skipped: u64,
    /// Index of the last executed tick.
    pub last_index: u64,
    /// Wake lateness: woke minus deadline, ns.
    pub lateness: Histogram,
    /// Step compute time: body end minus wake, ns.
    pub compute: Histogram,
    /// Period jitter: |measured period - (skipped + 1) * period|, ns, from the second tick.
    pub period_jitter: Histogram,
    /// What the loop thread was granted.
    pub realtime: RealtimeReport,
    /// Why the loop ended (`None` while running).
    pub stop: Option<StopReason>,
    /// Heap allocations the loop thread made from its first tick on (the real-time rule:
    /// 0), brought up to date once per second and at the end; `None` where the process
    /// does not count them (its global allocator is not
    /// [`super::allocations::CountingAllocator`], as in runtime's unit tests).
    pub allocations: Option<u64>,
}

/// Fixed-size copy of a loop's statistics, published once per second (and at the end) for
/// other threads. `Copy`, so it travels through a [`Slot`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LoopStatsSnapshot {
    /// `CLOCK_MONOTONIC` ns when the snapshot was taken (0: none yet).
    pub taken_ns: u64,
    /// See [`LoopStats::ticks_run`].
    pub ticks_run: u64,
    /// See [`LoopStats::overruns`].
    pub overruns: u64,
    /// See [`LoopStats::skipped`].
    pub skipped: u64,
    /// See [`LoopStats::last_index`].
    pub last_index: u64,
    /// Wake lateness digest, ns.
    pub lateness: HistogramSummary,
    /// Step compute time digest, ns.
    pub compute: HistogramSummary,
    /// Period jitter digest, ns.
    pub period_jitter: HistogramSummary,
    /// See [`LoopStats::allocations`] (absent from reports written before it existed).
    #[serde(default)]
    pub allocations: Option<u64>,
}

impl LoopStats {
    fn new(realtime: RealtimeReport) -> LoopStats {
        LoopStats {
            ticks_run: 0,
            overruns: 0,
            skipped: 0,
            last_index: 0,
            lateness: Histogram::new(),
            compute: Histogram::new(),
            period_jitter: Histogram::new(),
            realtime,
            stop: None,
            allocations: None,
        }
    }

    /// The fixed-size digest of these statistics, stamped `taken_ns`.
    pub fn snapshot(&self, taken_ns: u64) -> LoopStatsSnapshot {
        LoopStatsSnapshot {
            taken_ns,
            ticks_run: self.ticks_run,
            overruns: self.overruns,
            skipped: self.skipped,
            last_index: self.last_index,
            lateness: self.lateness.summary(),
            compute: self.compute.summary(),
            period_jitter: self.period_jitter.summary(),
            allocations: self.allocations,
        }
    }
}

/// The loop thread panicked (in the body); the message is the panic payload if it was text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("loop {name:?} panicked: {message}")]
pub struct LoopPanicked {
    /// The loop's name.
    pub name: String,
    /// The panic message.
    pub message: String,
}

/// State shared between the loop thread, its monitor and the handle.
struct Shared {
    stop: AtomicBool,
    start_now: AtomicBool,
    finished: AtomicBool,
    snapshot: Slot<LoopStatsSnapshot>,
}

/// Handle to a running loop. Dropping it stops the loop and waits for it.
pub struct LoopHandle {
    name: String,
    shared: Arc<Shared>,
    realtime: RealtimeReport,
    thread: Option<JoinHandle<LoopStats>>,
    monitor: Option<JoinHandle<()>>,
}

impl LoopHandle {
    /// Ask the loop to stop. It stops at its next wake-up (within one period, or within 0.1 s
    /// while waiting for a distant start) without running the body again; a body already
    /// running finishes. Does not wait; call [`LoopHandle::join`] for that.
    pub fn stop(&self) {
        self.shared.stop.store(true, Ordering::Release);
    }

    /// Ask a loop still waiting for a start more than 0.1 s ahead to run its first tick
    /// now (within 0.1 s), its grid starting there; from then on it changes nothing. A
    /// process's signal: its body, which sees the signal, then ends the run at that first
    /// tick, with its outcome and report, instead of at a distant t = 0.
    pub fn start_now(&self) {
        self.shared.start_now.store(true, Ordering::Release);
    }

    /// Whether the loop thread has ended.
    pub fn is_finished(&self) -> bool {
        self.shared.finished.load(Ordering::Acquire)
    }

    /// The latest statistics snapshot (at most about a second old; all zero before the first).
    pub fn snapshot(&self) -> LoopStatsSnapshot {
        self.shared.snapshot.read().value
    }

    /// What the loop thread asked the OS for and got (also logged by [`spawn_loop`]).
    pub fn realtime_report(&self) -> &RealtimeReport {
        &self.realtime
    }

    /// Wait for the loop to end (by itself, or after [`LoopHandle::stop`]) and return its
    /// statistics; an error if the body panicked.
    pub fn join(mut self) -> Result<LoopStats, LoopPanicked> {
        self.join_threads()
    }

    fn join_threads(&mut self) -> Result<LoopStats, LoopPanicked> {
        let result = match self.thread.take() {
            Some(t) => t.join().map_err(|payload| LoopPanicked {
                name: self.name.clone(),
                message: payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "non-text panic payload".into()),
            }),
            None => Err(LoopPanicked {
                name: self.name.clone(),
                message: "already joined".into(),
            }),
        };
        if let Some(m) = self.monitor.take() {
            // The monitor only reads and logs; a panic there has nothing to report beyond
            // its own message, which the panic hook already printed.
            let _ = m.join();
        }
        result
    }
}

impl Drop for LoopHandle {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.stop();
            // Dropping without `join` discards the statistics; a panic was already printed.
            let _ = self.join_threads();
        }
    }
}

/// Sets `finished` and wakes the monitor when the loop thread ends, even by a panic.
struct FinishGuard {
    shared: Arc<Shared>,
    monitor: Thread,
}

impl Drop for FinishGuard {
    fn drop(&mut self) {
        self.shared.finished.store(true, Ordering::Release);
        self.monitor.unpark();
    }
}

/// Start a loop thread calling `body` once per tick (see the module doc for the phases).
///
/// Returns once the thread has made its real-time requests (logged here, on the caller's
/// thread: `warn` for refusals, `info` otherwise). Errors: an invalid `cfg` (`InvalidInput`,
/// naming the field) or a thread that could not be spawned.
pub fn spawn_loop<F>(cfg: LoopConfig, body: F) -> io::Result<LoopHandle>
where
    F: FnMut(&Tick) -> Flow + Send + 'static,
{
    cfg.validate()
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    let shared = Arc::new(Shared {
        stop: AtomicBool::new(false),
        start_now: AtomicBool::new(false),
        finished: AtomicBool::new(false),
        snapshot: Slot::new(LoopStatsSnapshot::default()),
    });

    let monitor = {
        let shared = Arc::clone(&shared);
        let name = cfg.name.clone();
        std::thread::Builder::new()
            .name(format!("{}-mon", truncate(&cfg.name, 11)))
            .spawn(move || monitor(&name, &shared))?
    };

    let (ready_tx, ready_rx) = mpsc::sync_channel(1);
    let name = cfg.name.clone();
    let thread = {
        let shared = Arc::clone(&shared);
        let monitor = monitor.thread().clone();
        std::thread::Builder::new()
            .name(truncate(&cfg.name, 15).to_owned())
            .spawn(move || {
                let guard = FinishGuard { shared, monitor };
                run(cfg, body, &guard.shared, ready_tx)
            })
    };
    let thread = match thread {
        Ok(t) => t,
        Err(e) => {
            // Let the monitor end before reporting the error.
            shared.finished.store(true, Ordering::Release);
            monitor.thread().unpark();
            let _ = monitor.join();
            return Err(e);
        }
    };
    // The loop thread sends its report before its first tick; if it died first, `join` in the
    // handle's drop reports nothing more than this error does.
    let realtime = ready_rx.recv().map_err(|_| {
        io::Error::other(format!("loop {name:?}: thread ended before its first tick"))
    })?;
    if realtime.any_refused() {
        tracing::warn!(loop_name = %name, "real-time requests refused, timing will suffer: {realtime}");
    } else {
        tracing::debug!(loop_name = %name, "real-time setup: {realtime}");
    }
    Ok(LoopHandle {
        name,
        shared,
        realtime,
        thread: Some(thread),
        monitor: Some(monitor),
    })
}

/// The longest prefix of `s` of at most `max` bytes ending on a char boundary.
fn truncate(s: &str, max: usize) -> &str {
    let mut end = s.len().min(max);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

/// Shortest time between two overrun warnings of one loop, ns: the first overrun is
/// reported at once, later ones summarised at most this often (every one is counted in the
/// `LoopStats` records and the end-of-run report).
const OVERRUN_WARNING_INTERVAL_NS: u64 = 30_000_000_000;

/// Monitor thread: warn when the loop counted new overruns, at once for the first and then
/// at most every [`OVERRUN_WARNING_INTERVAL_NS`]. This is the throttled overrun warning,
/// kept off the loop thread because logging does I/O.
fn monitor(name: &str, shared: &Shared) {
    let mut reported = LoopStatsSnapshot::default();
    let mut since_warning_ns = OVERRUN_WARNING_INTERVAL_NS;
    loop {
        let finished = shared.finished.load(Ordering::Acquire);
        let now = shared.snapshot.read().value;
        if now.overruns > reported.overruns && since_warning_ns >= OVERRUN_WARNING_INTERVAL_NS {
            since_warning_ns = 0;
            tracing::warn!(
                loop_name = %name,
                "{} overrun(s) since the last report ({} in total, {} ticks skipped of {}); \
                 worst step so far {:.1} µs, worst wake lateness {:.1} µs",
                now.overruns - reported.overruns,
                now.overruns,
                now.skipped,
                now.last_index + 1,
                now.compute.max_ns as f64 / 1e3,
                now.lateness.max_ns as f64 / 1e3,
            );
            reported = now;
        }
        if finished {
            return;
        }
        std::thread::park_timeout(Duration::from_nanos(SNAPSHOT_INTERVAL_NS));
        since_warning_ns += SNAPSHOT_INTERVAL_NS;
    }
}

/// The loop's time source: what the loop reads and waits on, in ns. The loop is generic over
/// it (static dispatch: no indirection, allocation or lock on the production path).
pub(crate) trait TimeSource {
    /// The current time.
    fn now_ns(&self) -> u64;
    /// Block until `deadline_ns` (or return at once if it has passed). Used while waiting for a
    /// distant start, in slices, and for the naive policy's first deadline.
    fn sleep_until(&self, deadline_ns: u64);
    /// The wait phase: block until the tick due at `deadline_ns` should run, as `policy` says
    /// ([`SleepPolicy::Naive`]: `period_ns` from now, ignoring the deadline).
    fn wait(&self, policy: SleepPolicy, deadline_ns: u64, period_ns: u64);
}

/// The production time source: `CLOCK_MONOTONIC` through the vDSO and absolute
/// `clock_nanosleep` ([`super::clock`]), waits by [`SleepPolicy::wait`].
pub(crate) struct Monotonic;

impl TimeSource for Monotonic {
    #[inline]
    fn now_ns(&self) -> u64 {
        monotonic_now_ns()
    }

    #[inline]
    fn sleep_until(&self, deadline_ns: u64) {
        sleep_until(deadline_ns);
    }

    #[inline]
    fn wait(&self, policy: SleepPolicy, deadline_ns: u64, period_ns: u64) {
        policy.wait(deadline_ns, period_ns);
    }
}

/// The loop thread: setup (real-time requests), then the ticks on `CLOCK_MONOTONIC`.
fn run<F>(
    cfg: LoopConfig,
    body: F,
    shared: &Shared,
    ready: mpsc::SyncSender<RealtimeReport>,
) -> LoopStats
where
    F: FnMut(&Tick) -> Flow,
{
    // Setup, before the first tick: the only place on this thread that may allocate.
    let mut realtime = match cfg.realtime {
        Some(priority) => request_realtime(priority, cfg.lock_memory),
        None => RealtimeReport {
            memory_lock: if cfg.lock_memory {
                lock_all_memory()
            } else {
                Grant::NotRequested
            },
            ..RealtimeReport::not_requested()
        },
    };
    // Every loop sleeps to absolute deadlines: no timer slack (it matters without FIFO).
    realtime.timer_slack = minimal_timer_slack();
    if let Some(cpu) = cfg.cpu {
        realtime.cpu = Some(cpu);
        realtime.cpu_pinning = pin_current_thread(cpu);
    }
    let mut stats = LoopStats::new(realtime.clone());
    stats.allocations = allocations::counting().then_some(0);
    // The receiver lives until `spawn_loop` has received this, which it waits for.
    let _ = ready.send(realtime);
    tick_loop(&cfg, body, shared, &Monotonic, stats)
}

/// The ticks of a loop on `clock`, from the wait for the start to the final snapshot (the
/// phases of the module doc), accumulating into `stats`.
fn tick_loop<C, F>(
    cfg: &LoopConfig,
    mut body: F,
    shared: &Shared,
    clock: &C,
    mut stats: LoopStats,
) -> LoopStats
where
    C: TimeSource,
    F: FnMut(&Tick) -> Flow,
{
    let period = cfg.period_ns;
    let naive = cfg.sleep == SleepPolicy::Naive;
    let start = cfg.start_ns.unwrap_or_else(|| clock.now_ns() + period);
    // A start in the past joins the grid at its next deadline.
    let mut index = clock.now_ns().saturating_sub(start).div_ceil(period);
    let mut skipped_before = index;
    stats.skipped = index;
    let mut deadline = start + index * period;
    let mut previous_woke: Option<u64> = None;
    let mut next_snapshot = 0;

    // Wait for the start in slices, honouring `stop` and `start_now`; the tick's wait
    // phase does the last one. `start_now` moves the first deadline (and the grid) to now.
    loop {
        let now = clock.now_ns();
        if shared.stop.load(Ordering::Acquire) || deadline.saturating_sub(now) <= START_SLICE_NS {
            break;
        }
        if shared.start_now.load(Ordering::Acquire) {
            deadline = now;
            break;
        }
        clock.sleep_until(now + START_SLICE_NS);
    }

    let allocations_before = allocations::this_thread();
    let count_allocations = |stats: &mut LoopStats| {
        if let Some(n) = &mut stats.allocations {
            *n = allocations::this_thread() - allocations_before;
        }
    };
    let reason = loop {
        if shared.stop.load(Ordering::Acquire) {
            break StopReason::Requested;
        }
        // Phase 1, wait. The naive baseline aligns its first tick on the grid like the others,
        // then sleeps one period after each body.
        match previous_woke {
            None if naive => clock.sleep_until(deadline),
            _ => clock.wait(cfg.sleep, deadline, period),
        }
        let woke = clock.now_ns();
        if shared.stop.load(Ordering::Acquire) {
            break StopReason::Requested;
        }
        let tick = Tick {
            index,
            deadline_ns: deadline,
            woke_ns: woke,
            lateness_ns: woke.saturating_sub(deadline),
            measured_period_ns: previous_woke.map_or(period, |p| woke - p),
            skipped_before,
            period_ns: period,
            snapshot_due: woke >= next_snapshot,
        };

        // Phase 2, body.
        let flow = body(&tick);
        let end = clock.now_ns();

        // Phase 3, account.
        stats.ticks_run += 1;
        stats.last_index = index;
        stats.lateness.record(tick.lateness_ns);
        stats.compute.record(end - woke);
        if previous_woke.is_some() {
            let expected = (skipped_before + 1) * period;
            stats
                .period_jitter
                .record(tick.measured_period_ns.abs_diff(expected));
        }
        previous_woke = Some(woke);
        if naive {
            if end - woke > period {
                stats.overruns += 1;
            }
            index += 1;
            deadline += period;
            skipped_before = 0;
        } else if end > deadline + period {
            // Overrun: resume at the first deadline not before `end` (like a start in the past;
            // a body ending exactly on a deadline runs that tick on time), skipping the rest.
            // `end - deadline > period`, so `ahead >= 2`.
            let ahead = (end - deadline).div_ceil(period);
            stats.overruns += 1;
            skipped_before = ahead - 1;
            stats.skipped += skipped_before;
            index += ahead;
            deadline += ahead * period;
        } else {
            index += 1;
            deadline += period;
            skipped_before = 0;
        }
        if tick.snapshot_due {
            count_allocations(&mut stats);
            shared.snapshot.write(stats.snapshot(end));
            next_snapshot = end + SNAPSHOT_INTERVAL_NS;
        }
        if flow == Flow::Stop {
            break StopReason::Body;
        }
        if cfg.max_ticks.is_some_and(|m| stats.ticks_run >= m) {
            break StopReason::MaxTicks;
        }
    };
    stats.stop = Some(reason);
    count_allocations(&mut stats);
    shared.snapshot.write(stats.snapshot(clock.now_ns()));
    stats
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::{Cell, RefCell};
    use std::collections::VecDeque;

    // Tests of the loop on a fake clock: exact, whatever the machine's load.

    /// Period of the fake-clock tests, ns (1 kHz).
    const P: u64 = 1_000_000;
    /// First deadline of the fake-clock tests (an arbitrary instant on the fake clock).
    const START: u64 = 7_000 * P;

    /// A fake [`TimeSource`]: its time moves only when the loop waits (to the deadline, plus
    /// a scripted wake lateness) and when a test body says how long its step took.
    struct FakeClock {
        now: Cell<u64>,
        /// Wake lateness of each wait phase in order, ns (0 once used up).
        late: RefCell<VecDeque<u64>>,
    }

    impl FakeClock {
        fn new(now: u64, late: &[u64]) -> FakeClock {
            FakeClock {
                now: Cell::new(now),
                late: RefCell::new(late.iter().copied().collect()),
            }
        }

        /// A step taking `ns`.
        fn advance(&self, ns: u64) {
            self.now.set(self.now.get() + ns);
        }
    }

    impl TimeSource for FakeClock {
        fn now_ns(&self) -> u64 {
            self.now.get()
        }

        fn sleep_until(&self, deadline_ns: u64) {
            self.now.set(self.now.get().max(deadline_ns));
        }

        fn wait(&self, policy: SleepPolicy, deadline_ns: u64, period_ns: u64) {
            let late = self.late.borrow_mut().pop_front().unwrap_or(0);
            let woke = match policy {
                SleepPolicy::Naive => self.now.get() + period_ns,
                _ => self.now.get().max(deadline_ns),
            };
            self.now.set(woke + late);
        }
    }

    fn shared() -> Shared {
        Shared {
            stop: AtomicBool::new(false),
            start_now: AtomicBool::new(false),
            finished: AtomicBool::new(false),
            snapshot: Slot::new(LoopStatsSnapshot::default()),
        }
    }

    /// `ticks` ticks of period [`P`] from [`START`].
    fn fake_config(ticks: u64) -> LoopConfig {
        LoopConfig {
            start_ns: Some(START),
            max_ticks: Some(ticks),
            ..LoopConfig::new("fake", P)
        }
    }

    /// Runs `cfg` on `clock` with a body whose step takes `compute(tick)` ns; returns the
    /// ticks the body saw, the statistics and the last published snapshot.
    fn run_fake(
        cfg: &LoopConfig,
        clock: &FakeClock,
        compute: impl Fn(&Tick) -> u64,
    ) -> (Vec<Tick>, LoopStats, LoopStatsSnapshot) {
        let shared = shared();
        let mut ticks = Vec::new();
        let body = |tick: &Tick| {
            ticks.push(*tick);
            clock.advance(compute(tick));
            Flow::Continue
        };
        let stats = tick_loop(
            cfg,
            body,
            &shared,
            clock,
            LoopStats::new(RealtimeReport::not_requested()),
        );
        (ticks, stats, shared.snapshot.read().value)
    }

    /// A histogram holding exactly `values`.
    fn histogram(values: &[u64]) -> Histogram {
        let mut h = Histogram::new();
        for &v in values {
            h.record(v);
        }
        h
    }

    #[test]
    fn on_time_ticks_run_on_the_grid_with_the_nominal_period() {
        // 250 ms before the start: the loop waits for it in 100 ms slices, then the wait phase.
        let clock = FakeClock::new(START - 250 * P, &[]);
        let (ticks, stats, snapshot) = run_fake(&fake_config(6), &clock, |_| 200_000);
        for (k, t) in (0..).zip(&ticks) {
            let deadline = START + k * P;
            assert_eq!(
                *t,
                Tick {
                    index: k,
                    deadline_ns: deadline,
                    woke_ns: deadline,
                    lateness_ns: 0,
                    measured_period_ns: P,
                    skipped_before: 0,
                    period_ns: P,
                    snapshot_due: k == 0,
                },
                "tick {k}"
            );
        }
        assert_eq!(
            (
                stats.ticks_run,
                stats.overruns,
                stats.skipped,
                stats.last_index
            ),
            (6, 0, 0, 5)
        );
        assert_eq!(stats.stop, Some(StopReason::MaxTicks));
        assert_eq!(stats.lateness, histogram(&[0; 6]));
        assert_eq!(stats.compute, histogram(&[200_000; 6]));
        assert_eq!(stats.period_jitter, histogram(&[0; 5]));
        // The final snapshot: the returned statistics, stamped when the loop ended.
        assert_eq!(snapshot, stats.snapshot(START + 5 * P + 200_000));
    }

    #[test]
    fn start_now_runs_the_first_tick_at_once_unless_the_start_is_near() {
        let run = |ahead_ns: u64| {
            let now = START - ahead_ns;
            let clock = FakeClock::new(now, &[]);
            let shared = shared();
            shared.start_now.store(true, Ordering::Release);
            let mut first = None;
            let stats = tick_loop(
                &fake_config(3),
                |t: &Tick| {
                    first.get_or_insert(t.woke_ns);
                    Flow::Stop
                },
                &shared,
                &clock,
                LoopStats::new(RealtimeReport::not_requested()),
            );
            (first.map(|w| w - now), stats.ticks_run, stats.stop)
        };
        // 250 ms ahead: the first tick runs at once (the body then stops the run).
        assert_eq!(run(250 * P), (Some(0), 1, Some(StopReason::Body)));
        // Within the last 100 ms slice it waits for the start as usual.
        assert_eq!(run(50 * P), (Some(50 * P), 1, Some(StopReason::Body)));
    }

    #[test]
    fn a_late_wake_within_the_period_is_lateness_and_the_grid_stays() {
        let clock = FakeClock::new(START, &[0, 300_000, 0, 0]);
        let (ticks, stats, _) = run_fake(&fake_config(4), &clock, |_| 100_000);
        let (t1, t2) = (ticks[1], ticks[2]);
        assert_eq!(
            (t1.deadline_ns, t1.woke_ns, t1.lateness_ns),
            (START + P, START + P + 300_000, 300_000)
        );
        assert_eq!(t1.measured_period_ns, P + 300_000);
        // The next tick is back on its deadline: lateness does not shift the grid.
        assert_eq!(
            (t2.index, t2.deadline_ns, t2.woke_ns, t2.skipped_before),
            (2, START + 2 * P, START + 2 * P, 0)
        );
        assert_eq!(t2.measured_period_ns, P - 300_000);
        assert_eq!((stats.overruns, stats.skipped, stats.ticks_run), (0, 0, 4));
        assert_eq!(stats.lateness, histogram(&[0, 300_000, 0, 0]));
        assert_eq!(stats.period_jitter, histogram(&[300_000, 300_000, 0]));
    }

    #[test]
    fn a_step_overrunning_by_k_periods_skips_k_ticks_and_keeps_the_grid() {
        for k in 1..=4u64 {
            // Tick 2's step ends half a period after deadline 2 + k: deadlines 3 ..= 2 + k
            // have passed.
            let step = k * P + P / 2;
            let clock = FakeClock::new(START, &[]);
            let (ticks, stats, _) = run_fake(&fake_config(5), &clock, |t| {
                if t.index == 2 {
                    step
                } else {
                    10_000
                }
            });
            let indices: Vec<u64> = ticks.iter().map(|t| t.index).collect();
            assert_eq!(indices, [0, 1, 2, 3 + k, 4 + k], "k = {k}");
            let after = ticks[3];
            assert_eq!(
                (after.skipped_before, after.deadline_ns, after.woke_ns),
                (k, START + (3 + k) * P, START + (3 + k) * P),
                "k = {k}: resumes on the original grid"
            );
            assert_eq!(after.lateness_ns, 0, "k = {k}");
            assert_eq!(after.measured_period_ns, (k + 1) * P, "k = {k}");
            assert_eq!(ticks[4].skipped_before, 0, "k = {k}");
            assert_eq!(
                (
                    stats.overruns,
                    stats.skipped,
                    stats.ticks_run,
                    stats.last_index
                ),
                (1, k, 5, 4 + k),
                "k = {k}"
            );
            // The period jitter allows for the skipped ticks: none here.
            assert_eq!(stats.period_jitter, histogram(&[0; 4]), "k = {k}");
            assert_eq!(stats.compute.max(), Some(step), "k = {k}");
        }
    }

    #[test]
    fn the_next_deadline_is_the_overrun_boundary() {
        // (lateness of tick 1, its step, expected index of the tick after it, overruns,
        // skipped): a late wake plus a step ending exactly on the next deadline is on time,
        // one ns later is an overrun skipping that deadline; a step ending exactly on a later
        // deadline runs that one.
        for (late, step, next, overruns, skipped) in [
            (600_000, 400_000, 2, 0, 0),
            (600_000, 400_001, 3, 1, 1),
            (0, 2 * P, 3, 1, 1),
            (0, 3 * P, 4, 1, 2),
        ] {
            let clock = FakeClock::new(START, &[0, late]);
            let (ticks, stats, _) =
                run_fake(
                    &fake_config(3),
                    &clock,
                    |t| {
                        if t.index == 1 {
                            step
                        } else {
                            0
                        }
                    },
                );
            let case = format!("late {late}, step {step}");
            let t = ticks[2];
            assert_eq!(t.index, next, "{case}");
            // Never a deadline before the step's end, and woken on it.
            assert!(t.deadline_ns >= START + P + late + step, "{case}");
            assert_eq!(
                (t.deadline_ns, t.woke_ns),
                (START + next * P, START + next * P),
                "{case}"
            );
            assert_eq!(
                (stats.overruns, stats.skipped),
                (overruns, skipped),
                "{case}"
            );
        }
    }

    #[test]
    fn the_lateness_histogram_holds_every_wake() {
        let late = [0, 10, 63, 5_000, 20_000, 999_999];
        let clock = FakeClock::new(START, &late);
        let (ticks, stats, snapshot) = run_fake(&fake_config(6), &clock, |_| 0);
        let seen: Vec<u64> = ticks.iter().map(|t| t.lateness_ns).collect();
        assert_eq!(seen, late);
        assert_eq!(
            stats.overruns, 0,
            "999.999 us late, no step: not an overrun"
        );
        assert_eq!(stats.lateness, histogram(&late));
        let summary = stats.lateness.summary();
        assert_eq!(
            (summary.count, summary.min_ns, summary.max_ns),
            (6, 0, 999_999)
        );
        assert_eq!(snapshot.lateness, summary);
    }

    #[test]
    fn the_snapshot_is_published_once_per_second_of_loop_time() {
        let clock = FakeClock::new(START, &[]);
        let shared = shared();
        let (mut taken, mut due) = (Vec::new(), Vec::new());
        let body = |tick: &Tick| {
            let snap = shared.snapshot.read().value;
            if taken.last() != Some(&snap.taken_ns) {
                taken.push(snap.taken_ns);
                // A new snapshot is the statistics of the tick announced as due.
                if snap.taken_ns != 0 {
                    assert_eq!(due.last(), Some(&snap.last_index), "tick {}", tick.index);
                }
            }
            if tick.snapshot_due {
                due.push(tick.index);
            }
            Flow::Continue
        };
        let stats = tick_loop(
            &fake_config(2_500),
            body,
            &shared,
            &clock,
            LoopStats::new(RealtimeReport::not_requested()),
        );
        // None before the first tick, then after the first and every 1000th tick (1 s).
        let second = SNAPSHOT_INTERVAL_NS;
        assert_eq!(taken, [0, START, START + second, START + 2 * second]);
        assert_eq!(due, [0, 1000, 2000]);
        let last = shared.snapshot.read().value;
        assert_eq!(last, stats.snapshot(START + 2_499 * P));
        assert_eq!(last.ticks_run, 2_500);
    }

    #[test]
    fn a_start_in_the_past_joins_the_grid_at_its_next_deadline() {
        // (now, first index): 10.5 periods late joins at 11; exactly on deadline 10, at 10.
        for (now, first) in [(START + 10 * P + P / 2, 11), (START + 10 * P, 10)] {
            let clock = FakeClock::new(now, &[]);
            let (ticks, stats, _) = run_fake(&fake_config(2), &clock, |_| 0);
            let t = ticks[0];
            assert_eq!(
                (t.index, t.skipped_before, t.deadline_ns),
                (first, first, START + first * P)
            );
            assert_eq!(ticks[1].index, first + 1);
            assert_eq!((stats.skipped, stats.overruns), (first, 0));
        }
    }

    #[test]
    fn the_naive_policy_counts_a_long_step_and_never_skips() {
        let cfg = LoopConfig {
            sleep: SleepPolicy::Naive,
            ..fake_config(5)
        };
        let clock = FakeClock::new(START - 3 * P, &[]);
        let (ticks, stats, _) =
            run_fake(
                &cfg,
                &clock,
                |t| {
                    if t.index == 2 {
                        3 * P / 2
                    } else {
                        100_000
                    }
                },
            );
        let indices: Vec<u64> = ticks.iter().map(|t| t.index).collect();
        assert_eq!(indices, [0, 1, 2, 3, 4]);
        // The first tick is aligned on the grid; then a period after each step (drift).
        assert_eq!(ticks[0].woke_ns, START);
        assert_eq!(ticks[1].measured_period_ns, P + 100_000);
        assert_eq!(ticks[3].measured_period_ns, P + 3 * P / 2);
        assert!(ticks
            .windows(2)
            .all(|w| w[1].lateness_ns > w[0].lateness_ns));
        assert_eq!((stats.overruns, stats.skipped), (1, 0));
    }

    // Tests of the loop thread on the real clock: what they assert holds however late the
    // thread wakes (no timing, no count that depends on scheduling).

    /// Period of the real-clock tests.
    const PERIOD_NS: u64 = 2_000_000;

    fn config(max_ticks: Option<u64>) -> LoopConfig {
        LoopConfig {
            max_ticks,
            ..LoopConfig::new("test-loop", PERIOD_NS)
        }
    }

    #[test]
    fn runs_the_requested_number_of_ticks_and_passes_the_measured_period() {
        let (tx, rx) = mpsc::channel();
        let handle = spawn_loop(config(Some(5)), move |tick: &Tick| {
            tx.send(*tick).unwrap();
            Flow::Continue
        })
        .unwrap();
        let stats = handle.join().unwrap();
        let ticks: Vec<Tick> = rx.iter().collect();
        assert_eq!(stats.ticks_run, 5);
        assert_eq!(stats.stop, Some(StopReason::MaxTicks));
        assert_eq!(ticks.len(), 5);
        assert_eq!(ticks[0].measured_period_ns, PERIOD_NS);
        for pair in ticks.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            assert!(b.deadline_ns - a.deadline_ns == (b.index - a.index) * PERIOD_NS);
            assert_eq!(b.measured_period_ns, b.woke_ns - a.woke_ns);
            assert_eq!(b.lateness_ns, b.woke_ns - b.deadline_ns);
            // Absolute deadlines: never woken before the deadline.
            assert!(b.woke_ns >= b.deadline_ns);
        }
        assert_eq!(stats.lateness.count(), 5);
        assert_eq!(stats.compute.count(), 5);
        assert_eq!(stats.period_jitter.count(), 4);
    }

    #[test]
    fn the_body_and_the_handle_can_stop_the_loop() {
        // Counted in body calls, not tick indices: an overrun may skip an index.
        let mut calls = 0;
        let handle = spawn_loop(config(None), move |_: &Tick| {
            calls += 1;
            if calls == 3 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })
        .unwrap();
        let stats = handle.join().unwrap();
        assert_eq!((stats.ticks_run, stats.stop), (3, Some(StopReason::Body)));

        let handle = spawn_loop(config(None), |_: &Tick| Flow::Continue).unwrap();
        handle.stop();
        let stats = handle.join().unwrap();
        assert_eq!(stats.stop, Some(StopReason::Requested));
    }

    #[test]
    fn the_final_snapshot_matches_the_returned_statistics() {
        let handle = spawn_loop(config(Some(3)), |_: &Tick| Flow::Continue).unwrap();
        while !handle.is_finished() {
            std::thread::sleep(Duration::from_millis(5));
        }
        let snapshot = handle.snapshot();
        let stats = handle.join().unwrap();
        assert_eq!(snapshot.ticks_run, 3);
        assert_eq!(snapshot.lateness, stats.lateness.summary());
        // This test binary's allocator counts nothing: not counted, rather than 0.
        assert_eq!((snapshot.allocations, stats.allocations), (None, None));
    }

    #[test]
    fn a_loop_waiting_for_a_distant_start_can_be_stopped() {
        let cfg = LoopConfig {
            start_ns: Some(monotonic_now_ns() + 3_600_000_000_000),
            ..config(None)
        };
        let handle = spawn_loop(cfg, |_: &Tick| Flow::Continue).unwrap();
        handle.stop();
        let stats = handle.join().unwrap();
        assert_eq!(
            (stats.ticks_run, stats.stop),
            (0, Some(StopReason::Requested))
        );
    }

    #[test]
    fn a_panicking_body_is_reported_by_join() {
        let handle = spawn_loop(config(None), |_: &Tick| -> Flow { panic!("boom") }).unwrap();
        let err = handle.join().unwrap_err();
        assert_eq!(err.message, "boom");
        assert_eq!(err.name, "test-loop");
    }

    #[test]
    fn invalid_configs_are_rejected_with_the_field_named() {
        let zero = LoopConfig::new("a", 0);
        let err = spawn_loop(zero, |_: &Tick| Flow::Stop).err().unwrap();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        assert!(err.to_string().contains("period_ns"), "{err}");
        let prio = LoopConfig {
            realtime: Some(0),
            ..LoopConfig::new("b", 1000)
        };
        let err = spawn_loop(prio, |_: &Tick| Flow::Stop).err().unwrap();
        assert!(err.to_string().contains("realtime priority"), "{err}");
    }
}
