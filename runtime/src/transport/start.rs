//! Agreeing on t = 0: the leader repeats a `StartAnnouncement` (the wall-clock instant of
//! scenario time 0 and the run's duration) on the [`start`](keys::start) key until that
//! instant; each agent waits for one before starting its loop. Repeating it means an agent
//! whose subscription arrives after the first put still learns the start in time.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use common::wire::StartAnnouncement;
use zenoh::{Session, Wait};

use super::keys::{self, Scenario};
use super::{wall_clock_ns, worth_logging, TransportError};

/// Announcements buffered between the Zenoh callback and [`wait_for_start`]; any one valid
/// announcement suffices, so extra ones are discarded when the buffer is full.
const WAIT_BUFFER: usize = 16;

/// The leader's thread repeating the start announcement.
pub struct StartBeacon {
    stop: Arc<AtomicBool>,
    sent: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl StartBeacon {
    /// Starts the thread `coop-start`, which puts the announcement of a run starting at wall
    /// clock `start_ns` (ns since the UNIX epoch) and lasting `duration_s` seconds every
    /// `period` until `start_ns`, then every 0.5 s (at most) until [`StartBeacon::stop`], so
    /// that a process that comes up late still learns the start and joins the run (its loop
    /// counts the ticks it missed as skipped). Each put carries a fresh
    /// `stamp`. `duration_s` must be finite and positive and `period` non-zero.
    pub fn spawn(
        session: &Session,
        scenario: &Scenario,
        start_ns: i64,
        duration_s: f64,
        period: Duration,
    ) -> Result<StartBeacon, TransportError> {
        // Written so that NaN fails it.
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(TransportError::Config {
                field: "duration_s",
                value: duration_s.to_string(),
                reason: "must be a finite number of seconds > 0".into(),
            });
        }
        if period.is_zero() {
            return Err(TransportError::Config {
                field: "start announcement period",
                value: format!("{period:?}"),
                reason: "must be > 0".into(),
            });
        }
        let key = keys::start(scenario);
        let publisher = session
            .declare_publisher(key.clone())
            .wait()
            .map_err(|e| TransportError::zenoh(format!("declare publisher on {key}"), e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let sent = Arc::new(AtomicU64::new(0));
        let thread = {
            let (stop, sent) = (Arc::clone(&stop), Arc::clone(&sent));
            let name = scenario.to_string();
            std::thread::Builder::new()
                .name("coop-start".into())
                .spawn(move || {
                    let mut failures = 0u64;
                    let late_period = period.max(Duration::from_millis(500));
                    while !stop.load(Ordering::Acquire) {
                        let now = wall_clock_ns();
                        let a = StartAnnouncement::new(now, start_ns, &name, duration_s);
                        match publisher.put(a.encode()).wait() {
                            Ok(()) => {
                                sent.fetch_add(1, Ordering::Relaxed);
                            }
                            Err(e) => {
                                failures += 1;
                                if worth_logging(failures) {
                                    tracing::warn!(
                                        count = failures,
                                        "start announcement put failed: {e}"
                                    );
                                }
                            }
                        }
                        std::thread::park_timeout(if now > start_ns {
                            late_period
                        } else {
                            period
                        });
                    }
                })
                .map_err(|source| TransportError::Thread {
                    what: "start announcement",
                    source,
                })?
        };
        Ok(StartBeacon {
            stop,
            sent,
            thread: Some(thread),
        })
    }

    /// Announcements put so far.
    pub fn sent(&self) -> u64 {
        self.sent.load(Ordering::Relaxed)
    }

    /// Stops repeating (if still running) and waits for the thread; returns the number sent.
    pub fn stop(mut self) -> u64 {
        self.halt();
        self.sent()
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            if t.join().is_err() {
                tracing::error!("start announcement thread panicked");
            }
        }
    }
}

impl Drop for StartBeacon {
    /// Same as [`StartBeacon::stop`].
    fn drop(&mut self) {
        self.halt();
    }
}

/// Blocks until a valid start announcement for `scenario` arrives, or `timeout` passes.
/// Announcements that are malformed, of another wire version or of another scenario are
/// ignored (and counted in the timeout error, with the last reason).
pub fn wait_for_start(
    session: &Session,
    scenario: &Scenario,
    timeout: Duration,
) -> Result<StartAnnouncement, TransportError> {
    let deadline = Instant::now() + timeout;
    let (tx, rx) = mpsc::sync_channel::<Vec<u8>>(WAIT_BUFFER);
    let key = keys::start(scenario);
    let _sub = session
        .declare_subscriber(key.clone())
        .callback(move |s| {
            // A full buffer means announcements are already waiting to be read.
            let _ = tx.try_send(s.payload().to_bytes().into_owned());
        })
        .wait()
        .map_err(|e| TransportError::zenoh(format!("declare subscriber on {key}"), e))?;
    let mut ignored = 0u64;
    let mut last = String::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let Ok(bytes) = rx.recv_timeout(left) else {
            return Err(TransportError::NoStart {
                scenario: scenario.to_string(),
                timeout,
                ignored,
                last,
            });
        };
        match StartAnnouncement::decode(&bytes) {
            Ok(a) if a.scenario == scenario.as_str() => return Ok(a),
            Ok(a) => {
                ignored += 1;
                last = format!(": announcement names scenario {:?}", a.scenario);
            }
            Err(e) => {
                ignored += 1;
                last = format!(": {e}");
            }
        }
    }
}

/// Answers queries on the start key with the run's announcement (start instant and
/// duration, freshly stamped), for as long as the returned queryable lives. Every process
/// that knows the start serves it, so that a process that comes back during the run (a
/// restarted leader, whose beacon died with it) learns the run's t = 0 from any of them
/// ([`query_start`]).
pub fn serve_start(
    session: &Session,
    scenario: &Scenario,
    start_ns: i64,
    duration_s: f64,
) -> Result<zenoh::query::Queryable<()>, TransportError> {
    let key = keys::start(scenario);
    let (reply_key, name) = (key.clone(), scenario.to_string());
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let a = StartAnnouncement::new(wall_clock_ns(), start_ns, &name, duration_s);
            if let Err(e) = query.reply(reply_key.clone(), a.encode()).wait() {
                tracing::warn!("start announcement reply failed: {e}");
            }
        })
        .wait()
        .map_err(|e| TransportError::zenoh(format!("declare queryable on {key}"), e))
}

/// Asks the processes of a run under way for its start ([`serve_start`]): the first valid
/// announcement for `scenario` among the replies, or `None` when no process answers within
/// `timeout` (a run that has not started: nobody serves it yet, and the query returns as
/// soon as the network says so).
pub fn query_start(
    session: &Session,
    scenario: &Scenario,
    timeout: Duration,
) -> Result<Option<StartAnnouncement>, TransportError> {
    let key = keys::start(scenario);
    let replies = session
        .get(key.clone())
        .timeout(timeout)
        .wait()
        .map_err(|e| TransportError::zenoh(format!("query {key}"), e))?;
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else {
            continue;
        };
        match StartAnnouncement::decode(&sample.payload().to_bytes()) {
            Ok(a) if a.scenario == scenario.as_str() => return Ok(Some(a)),
            Ok(_) | Err(_) => continue,
        }
    }
    Ok(None)
}

/// The control period a process entering the run now joins at, for a run of `steps`
/// periods whose t = 0 is wall clock `start_ns` and whose period is `dt_s` seconds: 0
/// before t = 0, else the first period whose deadline is still ahead (the loop skips the
/// ones that passed), and at most `steps`: a start announced long ago (a wrong clock, a
/// forged announcement) joins a run that is over at its end, instead of advancing the
/// reference period by period through the years in between.
pub fn join_period(start_ns: i64, dt_s: f64, steps: u64) -> u64 {
    let late_s = wall_clock_ns().saturating_sub(start_ns) as f64 * 1e-9;
    if late_s <= 0.0 {
        0
    } else {
        ((late_s / dt_s).ceil() as u64).min(steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_process_joins_at_the_first_period_ahead_and_never_past_the_end() {
        let now = wall_clock_ns();
        assert_eq!(
            join_period(now + 1_000_000_000, 1e-3, 40_000),
            0,
            "before t = 0"
        );
        let k = join_period(now - 1_000_000_000, 1e-3, 40_000);
        assert!((1000..1100).contains(&k), "1 s late at 1 kHz: {k}");
        // A start announced in 1970 joins the run at its end, at once.
        assert_eq!(join_period(0, 1e-3, 40_000), 40_000);
        assert_eq!(join_period(i64::MIN, 1e-3, 40_000), 40_000);
    }
}
