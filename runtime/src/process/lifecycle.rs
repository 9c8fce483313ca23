//! The life of an `agent` or `leader` process around its loop, shared by both: open
//! ([`install_stop`]: the signal handlers, before anything else; [`Process::open`]: the
//! Zenoh session, the MCAP recorder), publish
//! ([`Process::publish`]: the state publisher thread, fed through a bounded queue the loop
//! pushes into without blocking), and close ([`Process::close`]: the final loop statistics
//! on the record, the recorder closed, the report written). What differs (waiting for the
//! peers or announcing the start, the loop body, the report's contents) stays in the
//! binaries.

use crate::process::args::LoopHost;
use crate::process::live::{self, EdgeGauges, LiveStats, StepGauge, TickGauge};
use crate::process::signals::StopFlag;
use crate::process::{tx_log, ProcessArgs, ProcessReport};
use crate::record::{
    EdgeRxStats, LoopStats, ProcessRole, RecordHandle, Recorder, RxTotals, StepSink,
};
use crate::rt::handoff::Handoff;
use crate::rt::histogram::HistogramSummary;
use crate::transport::publisher::StatePublisher;
use crate::transport::{keys, wall_clock_ns};
use anyhow::Context;
use common::sample::Sample;
use common::scenario::Scenario;
use std::sync::Arc;
use zenoh::Session;

/// Samples the loop may hand to the publisher before it has to drop (and count) one.
const PUBLISH_QUEUE: usize = 256;

/// An open process: its stop flag, session and recorder.
pub struct Process {
    /// Raised by SIGINT / SIGTERM.
    pub stop: StopFlag,
    /// The scenario's key prefix.
    pub key: keys::Scenario,
    /// The Zenoh session.
    pub session: Session,
    /// Where other threads record (None without `--out`).
    pub record: Option<RecordHandle>,
    recorder: Option<Recorder>,
    node: u32,
}

/// Installs the SIGINT/SIGTERM handlers for a process with `args` ([`StopFlag::install`]):
/// the first thing a binary does after parsing its arguments, before it loads the
/// scenario, so that no signal finds the default action (death without a report).
pub fn install_stop(args: &ProcessArgs) -> anyhow::Result<StopFlag> {
    StopFlag::install(args.faults.fault_ignore_sigterm).context("installing signal handlers")
}

impl Process {
    /// Opens the session and, with `--out`, the recorder `<out>/<role>-<node>.mcap` (see
    /// [`ProcessArgs::recorder`] for a restarted process), under the stop flag the binary
    /// installed first thing ([`install_stop`]), so that a signal at any moment of the
    /// start-up is honoured.
    pub fn open(
        args: &ProcessArgs,
        scenario: &Scenario,
        (role, node): (ProcessRole, u32),
        stop: StopFlag,
    ) -> anyhow::Result<Process> {
        let key = keys::Scenario::new(&scenario.spec.name)?;
        let session = crate::transport::session::open(&args.transport())?;
        let recorder = args.recorder(scenario, role, node)?;
        Ok(Process {
            stop,
            key,
            session,
            record: recorder.as_ref().map(Recorder::handle),
            recorder,
            node,
        })
    }

    /// The loop thread's recording handle (None without `--out`).
    pub fn step_sink(&self) -> Option<StepSink> {
        self.recorder.as_ref().map(Recorder::step_sink)
    }

    /// Starts the publisher of this node's state, every sent message recorded, and
    /// publishes `first` (stamped now).
    pub fn publish(&self, args: &ProcessArgs, first: Sample) -> anyhow::Result<StateOut> {
        let queue = Arc::new(Handoff::<Sample>::new(PUBLISH_QUEUE)?);
        let publisher = StatePublisher::spawn(
            &self.session,
            &self.key,
            self.node,
            Arc::clone(&queue),
            args.publish_options(),
            tx_log::tx_logger(self.record.clone(), keys::state(&self.key, self.node)),
        )?;
        let out = StateOut { queue, publisher };
        out.tx().publish(first);
        Ok(out)
    }

    /// Waits for the loop of `handle` to end, publishing this process's live statistics
    /// every second meanwhile ([`live::publish_until_done`]): the scenario time at `dt` s
    /// per tick, the error and input norms of `gauge` and the incoming edges of `edges`
    /// (agents), the drops of `out`'s queue and `more_dropped` (an agent's receive queue);
    /// and an agent's control steps from `gauge` at 20 Hz. The loop's snapshots (about one
    /// a second) also go on the record as non-final [`LoopStats`]: the loop statistics and
    /// the [`TickFigures`](live::TickFigures) (scenario time, receive totals) the body
    /// stored in `figures` at the same tick, with the publisher's drops and `host`'s steal
    /// time so far, and without the per-edge counts of the final one; so a process killed
    /// before its end leaves its loop's figures up to its last second.
    pub fn wait_for_loop(
        &self,
        handle: crate::rt::LoopHandle,
        (dt, gauge, edges, figures): (f64, Option<&StepGauge>, Option<&EdgeGauges>, &TickGauge),
        (out, host): (&StateOut, &LoopHost),
        more_dropped: impl Fn() -> u64,
    ) -> anyhow::Result<crate::rt::LoopStats> {
        let stats = |snap: &crate::rt::LoopStatsSnapshot| {
            let norms = gauge.and_then(StepGauge::norms);
            LiveStats {
                node: self.node,
                t_s: snap.last_index as f64 * dt,
                loop_stats: *snap,
                tracking_error: norms.map(|n| n.tracking),
                sync_error: norms.map(|n| n.sync),
                control_effort: norms.map(|n| n.effort),
                queue_dropped: out.queue.dropped() + more_dropped(),
                edges: edges.map(EdgeGauges::snapshot).unwrap_or_default(),
            }
        };
        let record = |snap: &crate::rt::LoopStatsSnapshot| {
            let Some(rec) = &self.record else {
                return true;
            };
            // None: the loop has stored a later tick's figures (its next snapshot is that
            // tick's), or the snapshot is not of a tick announced due (the loop's last).
            let Some(tick) = figures.at(snap.last_index) else {
                return false;
            };
            let mut ls =
                LoopStats::from_loop(self.node, tick.t_s, false, snap, &tick.rx, &host.steal());
            ls.publish_dropped = out.dropped();
            // A full recorder queue refuses it (counted in the file's dropped records): the
            // next one, and the final one, follow.
            let _ = rec.loop_stats(wall_clock_ns().max(0) as u64, &ls);
            true
        };
        live::publish_until_done(
            &self.session,
            (&self.key, self.node),
            (handle, &self.stop),
            gauge,
            (stats, record),
        )
        .map_err(|e| anyhow::anyhow!("loop thread: {e}"))
    }

    /// The end of the run: the final loop statistics on the record (with the receive
    /// totals and per-edge counts of `report`'s edges, and the neighbour ages of an
    /// agent), the recorder closed (what it lost, if anything, warned about and put in
    /// the report), `report` written into `--out` and given back.
    pub fn close(
        self,
        args: &ProcessArgs,
        mut report: ProcessReport,
        (stats, neighbour_age): (&crate::rt::LoopStats, HistogramSummary),
    ) -> anyhow::Result<ProcessReport> {
        if let Some(n) = stats.allocations.filter(|&n| n > 0) {
            tracing::warn!(
                "the loop thread allocated {n} times while it ran (real-time rule: never)"
            );
        }
        if let Some(rec) = &self.record {
            let mut ls = LoopStats::from_loop(
                self.node,
                report.t_end_s,
                true,
                &stats.snapshot(0),
                &rx_totals(&report),
                &report.host.steal,
            );
            ls.neighbour_age_ns = neighbour_age;
            ls.publish_dropped = report.publish_dropped;
            ls.set_edges(report.edges.iter().map(|e| {
                EdgeRxStats::of(e.source, (e.missed, e.rejected.values().sum()), &e.fates)
            }));
            if !rec.loop_stats(wall_clock_ns().max(0) as u64, &ls) {
                tracing::warn!(
                    "the final loop statistics were refused by the recorder's full queue \
                     (counted in its dropped records); the report has them"
                );
            }
        }
        if let Some(r) = self.recorder {
            let path = r.path().to_owned();
            let kept = r.close().context("closing the MCAP log")?;
            report.record_dropped = kept.loop_records_dropped + kept.messages_dropped;
            if report.record_dropped > 0 {
                tracing::warn!(
                    "{} lost {} loop records and {} messages to full queues (counted in its \
                     coop.recorder_stats): what it shows of the run is short by them",
                    path.display(),
                    kept.loop_records_dropped,
                    kept.messages_dropped
                );
            }
        }
        report.write(args.out.as_deref())?;
        Ok(report)
    }
}

/// Totals over a report's edges: samples used, dropped by netem, refused by validation
/// (on arrival or after corruption), stale; and the process's arrival-queue losses.
fn rx_totals(r: &ProcessReport) -> RxTotals {
    let mut totals = RxTotals {
        queue: r.rx_queue_dropped,
        ..RxTotals::default()
    };
    for e in &r.edges {
        let f = &e.fates;
        totals.delivered += f.used;
        totals.netem += f.dropped.values().sum::<u64>();
        totals.invalid += e.rejected.values().sum::<u64>() + f.rejected.values().sum::<u64>();
        totals.stale += f.stale;
    }
    totals
}

/// The publish path: the queue and the publisher thread draining it.
pub struct StateOut {
    queue: Arc<Handoff<Sample>>,
    publisher: StatePublisher,
}

/// The loop thread's end of the publish path.
pub struct StateTx(Arc<Handoff<Sample>>);

impl StateTx {
    /// Stamps `s` with the wall clock and hands it to the publisher: never blocks, never
    /// allocates; a full queue drops it (counted).
    pub fn publish(&self, mut s: Sample) {
        s.stamp_ns = wall_clock_ns();
        self.0.push(s);
    }
}

impl StateOut {
    /// A handle for the loop thread.
    pub fn tx(&self) -> StateTx {
        StateTx(Arc::clone(&self.queue))
    }

    /// Own samples not sent so far: refused by the queue, or put and failed.
    pub fn dropped(&self) -> u64 {
        self.queue.dropped() + self.publisher.stats().failed()
    }

    /// Stops the publisher after it sent what is queued: `(published, dropped)`, the
    /// samples sent and those never sent: refused by the queue, or put and failed (Zenoh
    /// returned an error; each is also logged, throttled).
    pub fn shutdown(self) -> (u64, u64) {
        self.queue.close();
        let stats = self.publisher.shutdown();
        (stats.published(), self.queue.dropped() + stats.failed())
    }
}
