//! Agreeing on t = 0: the leader repeats a `StartAnnouncement` (the wall-clock instant of
//! scenario time 0 and the run's duration) on the [`start`](keys::start) key until that
//! instant; each agent waits for one before starting its loop. Repeating it means an agent
//! whose subscription arrives after the first put still learns the start in time.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use common::wire::StartAnnouncement;
use zenoh::{Session, Wait};

use super::keys::{self, Scenario};
use super::{wall_clock_ns, worth_logging, TransportError};

/// Valid announcements buffered between the Zenoh callback and [`StartWait::wait`] (the
/// callback judges them, so garbage never takes a place); any one suffices, so extra
/// ones are discarded when the buffer is full.
const WAIT_BUFFER: usize = 16;

/// Longest time a leader may put between "every follower is alive" and t = 0 (its
/// `--start-delay-ms`), ms: a day.
pub const MAX_START_DELAY_MS: u64 = 86_400_000;

/// Latest start an announcement may give, s after the receiver's wall clock: the leader's
/// [`MAX_START_DELAY_MS`] plus a minute for clocks that disagree. A later one (forged, or
/// from a clock years off) is ignored rather than waited for.
const MAX_START_LEAD_S: f64 = MAX_START_DELAY_MS as f64 / 1000.0 + 60.0;

/// How long [`StartWait::declare`]'s query waits for replies (they come in the
/// background: the wait itself is on the subscription as well).
const START_QUERY_TIMEOUT: Duration = Duration::from_secs(2);

/// How long after its end a run's announcement is still taken, s (clocks that disagree).
const ENDED_SLACK_S: f64 = 1.0;

/// Whether announcement `a` starts the run this process belongs to, judged at wall clock
/// `now_ns`: the scenario's name, its `duration_s` (s), a start at most
/// [`MAX_START_LEAD_S`] ahead, and a run not over. `Err` says why not.
fn fits(
    a: &StartAnnouncement,
    scenario: &Scenario,
    duration_s: f64,
    now_ns: i64,
) -> Result<(), Misfit> {
    if a.scenario != scenario.as_str() {
        return Err(Misfit::other(format!(
            "announcement names scenario {}",
            shown(&a.scenario)
        )));
    }
    let ahead_s = a.start.as_ns().saturating_sub(now_ns) as f64 * 1e-9;
    if ahead_s > MAX_START_LEAD_S {
        return Err(Misfit::other(format!(
            "announcement of a start {ahead_s:.0} s ahead (at most {MAX_START_LEAD_S} s)"
        )));
    }
    if -ahead_s > a.duration_s + ENDED_SLACK_S {
        return Err(Misfit::other(format!(
            "announcement of a run that ended {:.0} s ago",
            -ahead_s - a.duration_s
        )));
    }
    if (a.duration_s - duration_s).abs() > 1e-9 {
        return Err(Misfit {
            reason: format!(
                "announcement of a {} s run of this scenario, but this process's says \
                 {duration_s} s: give every process the same --set overrides",
                a.duration_s
            ),
            other_duration: true,
        });
    }
    Ok(())
}

/// Why an announcement is not this process's run.
struct Misfit {
    reason: String,
    /// The announcement is of this scenario, in time, and differs only in its duration:
    /// a run set up with other overrides.
    other_duration: bool,
}

impl Misfit {
    fn other(reason: String) -> Misfit {
        Misfit {
            reason,
            other_duration: false,
        }
    }
}

/// Text from the network for a log line: at most 120 characters, quoted.
fn shown(text: &str) -> String {
    let cut: String = text.chars().take(120).collect();
    if cut.len() < text.len() {
        format!("{cut:?}...")
    } else {
        format!("{cut:?}")
    }
}

/// Announcements a wait or a query refused: how many, and the last reason.
#[derive(Default)]
struct Ignored {
    count: u64,
    last: String,
}

impl Ignored {
    fn note(&mut self, reason: String) {
        self.count += 1;
        self.last = reason;
    }

    /// A warning when any was refused (the caller found a valid one: the others were
    /// noise, but not silent).
    fn warn(&self, what: &str) {
        if self.count > 0 {
            tracing::warn!(
                ignored = self.count,
                "{what}: ignored {} unusable start announcement(s); the last: {}",
                self.count,
                self.last
            );
        }
    }
}

/// `bytes` as an announcement of this process's run ([`fits`]), or why not.
fn judge(bytes: &[u8], scenario: &Scenario, duration_s: f64) -> Result<StartAnnouncement, Misfit> {
    let a = StartAnnouncement::decode(bytes).map_err(|e| Misfit::other(e.to_string()))?;
    fits(&a, scenario, duration_s, wall_clock_ns())?;
    Ok(a)
}

/// What [`StartBeacon::spawn`] calls after each put: the announcement and its exact bytes.
pub type AnnouncementObserver = Box<dyn Fn(&StartAnnouncement, &[u8]) + Send>;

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
    /// `stamp`, and is handed with its bytes to `sent_observer` (the recorder's, when
    /// recording).
    /// `duration_s` must be finite and positive and `period` non-zero.
    pub fn spawn(
        session: &Session,
        scenario: &Scenario,
        (start_ns, duration_s): (i64, f64),
        period: Duration,
        sent_observer: Option<AnnouncementObserver>,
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
                        let bytes = a.encode();
                        match publisher.put(bytes.as_slice()).wait() {
                            Ok(()) => {
                                sent.fetch_add(1, Ordering::Relaxed);
                                if let Some(observe) = &sent_observer {
                                    observe(&a, &bytes);
                                }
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

/// A wait for the start announcement of this run (scenario `scenario`, lasting
/// `duration_s` seconds: [`fits`]) from one subscription that a process declares once and
/// keeps while it waits (a wait is cut into slices to notice signals, like
/// [`Roster`](super::liveliness::Roster)). The others (malformed, of another wire
/// version, scenario or duration, a start beyond [`MAX_START_LEAD_S`], a run over) are
/// ignored in the subscriber's callback, so that a flood of them cannot crowd out the
/// leader's, and counted over the whole wait: in the timeout error with the last reason,
/// in a warning when a valid one came.
pub struct StartWait {
    scenario: Scenario,
    valid: mpsc::Receiver<StartAnnouncement>,
    ignored: Arc<Mutex<Ignored>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl StartWait {
    /// Subscribes to the start key of `scenario`, and asks it once too: a process that
    /// joins a run under way (a restarted agent) learns the start at once from those that
    /// serve it ([`serve_start`]) instead of at the leader's next beacon put (every 0.5 s
    /// once the run is under way), while its arrival queues fill with samples it cannot
    /// use yet. Replies are judged like the puts and go the same way.
    pub fn declare(
        session: &Session,
        scenario: &Scenario,
        duration_s: f64,
    ) -> Result<StartWait, TransportError> {
        let (tx, valid) = mpsc::sync_channel::<StartAnnouncement>(WAIT_BUFFER);
        let ignored = Arc::new(Mutex::new(Ignored::default()));
        let key = keys::start(scenario);
        let (name, tally) = (scenario.clone(), Arc::clone(&ignored));
        let take = Arc::new(move |bytes: &[u8]| match judge(bytes, &name, duration_s) {
            // A full buffer means valid announcements are already waiting.
            Ok(a) => {
                let _ = tx.try_send(a);
            }
            Err(misfit) => tally
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .note(misfit.reason),
        });
        let on_put = Arc::clone(&take);
        let subscriber = session
            .declare_subscriber(key.clone())
            .callback(move |s| on_put(&s.payload().to_bytes()))
            .wait()
            .map_err(|e| TransportError::zenoh(format!("declare subscriber on {key}"), e))?;
        session
            .get(key.clone())
            .timeout(START_QUERY_TIMEOUT)
            .callback(move |reply| {
                // An error reply is no announcement: the subscription still waits.
                if let Ok(sample) = reply.result() {
                    take(&sample.payload().to_bytes());
                }
            })
            .wait()
            .map_err(|e| TransportError::zenoh(format!("query {key}"), e))?;
        Ok(StartWait {
            scenario: scenario.clone(),
            valid,
            ignored,
            _subscriber: subscriber,
        })
    }

    /// Blocks until a start announcement of this run has arrived, or `timeout` passes: the
    /// error then counts every announcement ignored since [`StartWait::declare`].
    pub fn wait(&self, timeout: Duration) -> Result<StartAnnouncement, TransportError> {
        let got = self.valid.recv_timeout(timeout);
        let ignored = self.ignored.lock().unwrap_or_else(PoisonError::into_inner);
        match got {
            Ok(a) => {
                ignored.warn("waiting for the start");
                Ok(a)
            }
            Err(_) => Err(TransportError::NoStart {
                scenario: self.scenario.to_string(),
                timeout,
                ignored: ignored.count,
                last: if ignored.last.is_empty() {
                    String::new()
                } else {
                    format!(": {}", ignored.last)
                },
            }),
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

/// Asks the processes of a run under way for its start ([`serve_start`]): the first
/// announcement of this run (scenario `scenario`, lasting `duration_s` s: [`fits`]) among
/// the replies, or `None` when no process answers within `timeout` (a run that has not
/// started: nobody serves it yet, and the query returns as soon as the network says
/// so). Error replies and unusable announcements are ignored, counted and warned about;
/// but when no reply fits and one is of this scenario's run under way with another
/// duration (processes set up with other `--set`s), that is an error: starting a second
/// run beside it would mix two runs on one network.
pub fn query_start(
    session: &Session,
    scenario: &Scenario,
    duration_s: f64,
    timeout: Duration,
) -> Result<Option<StartAnnouncement>, TransportError> {
    let key = keys::start(scenario);
    let replies = session
        .get(key.clone())
        .timeout(timeout)
        .wait()
        .map_err(|e| TransportError::zenoh(format!("query {key}"), e))?;
    let mut ignored = Ignored::default();
    let mut conflict = None;
    let mut found = None;
    while let Ok(reply) = replies.recv() {
        let judged = match reply.result() {
            Ok(sample) => judge(&sample.payload().to_bytes(), scenario, duration_s),
            Err(e) => Err(Misfit::other(format!(
                "error reply: {}",
                shown(&String::from_utf8_lossy(&e.payload().to_bytes()))
            ))),
        };
        match judged {
            Ok(a) => {
                found = Some(a);
                break;
            }
            Err(misfit) => {
                if misfit.other_duration {
                    conflict = Some(misfit.reason.clone());
                }
                ignored.note(misfit.reason);
            }
        }
    }
    if let (None, Some(reason)) = (&found, conflict) {
        return Err(TransportError::Config {
            field: "time.duration_s",
            value: duration_s.to_string(),
            reason: format!(
                "a run is under way (its processes answered the start query): {reason}"
            ),
        });
    }
    ignored.warn("asking for the start of a run under way");
    Ok(found)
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
