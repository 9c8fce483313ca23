//! The agent's life: join the Zenoh network, wait for the in-neighbours and the leader's
//! start, run the real-time loop, report.
//!
//! The receive path is the simulator's: the Zenoh callbacks only validate and push each
//! sample into one bounded queue ([`QueueStage`]); the loop thread drains it into the
//! node's [`Inbox`](common::node::inbox::Inbox) (netem links seeded from the scenario,
//! staleness, link timeouts) at the sample's arrival time, reads the neighbourhood and
//! steps the node through the same [`Follower`] as `coop sim`, so every sample's fate is
//! decided on one thread and recorded. Scenario time (wall clock minus the leader's start
//! instant) is the time base of the inbox, as virtual time is in the simulator.
//!
//! The loop is a function of its inputs ([`common::node::ticked`]), and it records them
//! (`LoopInput`: its start period, each sample it takes from the queue, each liveliness
//! change of a sender), so that `coop replay` runs it again on exactly them.

use anyhow::Context;
use common::node::inbox::FateEvent;
use common::node::ticked::{scenario_seconds, TickedFollower};
use common::scenario::Scenario;
use runtime::process::live::{EdgeGauges, StepGauge, TickFigures, TickGauge};
use runtime::process::signals::{wait_unless_stopped, StopFlag};
use runtime::process::{EdgeReport, Ended, Process, ProcessArgs, ProcessReport};
use runtime::record::{
    Direction, Fate, InputKind, LoopInput, MessageSchema, ProcessRole, RefusedPayload, RxReport,
    RxTotals,
};
use runtime::rt::handoff::Handoff;
use runtime::rt::histogram::Histogram;
use runtime::rt::sample_age::AgeStats;
use runtime::rt::{spawn_loop, Flow};
use runtime::transport::liveliness::{self, NeighbourWatch};
use runtime::transport::stage::{Arrival, QueueStage, RxStage};
use runtime::transport::start::{self, StartWait};
use runtime::transport::subscriber::{Edge, Fate as RxFate, Inbox, Observer};
use runtime::transport::{keys, wall_clock_ns};
use std::sync::{Arc, Mutex};

/// Samples per incoming edge the arrival queue holds between two ticks before it drops
/// (and records) one: a tick normally finds one per edge; 256 cover a loop stalled for
/// 256 periods.
const ARRIVALS_PER_EDGE: usize = 256;

/// What the loop hands back when it ends: its follower and the ages of the samples its
/// steps used, as the run left them, with where and how it ended. The main thread builds
/// the reports from them (which allocates: the loop thread does not).
struct LoopOutcome {
    follower: TickedFollower,
    ages: Box<AgeStats>,
    t_end_s: f64,
    ended: Ended,
}

/// Runs follower `id` of `scenario` to the end of the run or a signal.
/// `Ok(None)`: stopped by a signal before the run started.
pub fn run(
    args: &ProcessArgs,
    scenario: &Scenario,
    id: u32,
    stop: StopFlag,
) -> anyhow::Result<Option<ProcessReport>> {
    let process = Process::open(args, scenario, (ProcessRole::Agent, id), stop)?;
    let (stop, key_scn, session) = (&process.stop, &process.key, &process.session);
    let record = process.record.clone();
    let steps_sink = process.step_sink();
    // The graph and its switches: the inbox holds the union of the in-edges.
    let topology = scenario.topology();
    // The follower, its receive side (in-edges and the leader if pinned, netem links) and
    // its reference replica, as a function of the loop's inputs (which are recorded).
    let mut follower = TickedFollower::new(scenario, id)?;
    let sources: Vec<u32> = follower
        .follower()
        .inbox()
        .edges()
        .iter()
        .chain(follower.follower().inbox().leader())
        .map(|e| e.source())
        .collect();
    let arrivals = Arc::new(Handoff::<Arrival>::new(
        ARRIVALS_PER_EDGE * sources.len().max(1),
    )?);
    let stage = Arc::new(QueueStage::new(
        Arc::clone(&arrivals),
        id,
        &sources,
        record.clone(),
    ));
    let edges = sources
        .iter()
        .map(|&source| Edge {
            source,
            stage: Arc::clone(&stage) as Arc<dyn RxStage>,
        })
        .collect();
    let observer: Option<Observer> = record.clone().map(|rec| {
        Arc::new(move |ev: &runtime::transport::subscriber::RxEvent<'_>| {
            let log_ns = ev.rx_wall_ns.max(0) as u64;
            match ev.fate {
                RxFate::Accepted(s) => {
                    rec.message(
                        Direction::Rx,
                        Arc::clone(ev.edge_key),
                        MessageSchema::NODE_STATE,
                        log_ns,
                        s.stamp_ns.max(0) as u64,
                        ev.payload.to_vec(),
                    );
                }
                // Not a NodeState: kept as it came on the node's `refused` channel (cut when
                // longer than any NodeState; the full size is in both records), its reason
                // in `rx_events` at the same log time, one record for both.
                RxFate::Rejected { reason, detail } => {
                    let why = format!("{}: {detail}", reason.name());
                    let payload_size = ev.payload.len().try_into().unwrap_or(u32::MAX);
                    let report = RxReport {
                        node: id,
                        source: ev.source,
                        seq: 0,
                        fate: Fate::DroppedInvalid,
                        netem_delay_ns: 0,
                        age_used_ns: -1,
                        payload_size,
                    };
                    let kept = (id, ev.source);
                    let refused = RefusedPayload::of(kept, ev.key, why, ev.payload, ev.attachment);
                    rec.refused(log_ns, &report, refused);
                }
            }
        }) as Observer
    });
    // Every node of a scenario publishes the same shape: this node's own.
    let own = follower.follower().published();
    let shape = (own.dim as usize, own.orders as usize);
    let bound = scenario.spec.robustness.max_abs_state;
    let inbox = Inbox::declare(session, key_scn, (edges, shape, bound), observer)?;
    let watch = Arc::new(NeighbourWatch::declare(session, key_scn, &sources)?);
    // Announce only now that the subscriptions are declared: Zenoh sends a session's
    // declarations to a peer in order, so a node that sees this token also knows where to
    // route its samples to us, and its first one (sent before t = 0) is not lost.
    let _token = liveliness::announce(session, key_scn, id)?;
    // Wait for the out-neighbours too: once their tokens are here their subscriptions are
    // known, so our first sample reaches them.
    let mut peers = sources.clone();
    peers.extend(topology.out_neighbours(id));

    let timeout = args.wait_timeout();
    let roster = liveliness::Roster::declare(session, key_scn)?;
    let waited = wait_unless_stopped(stop, timeout, |t| roster.wait_for(&peers, t))?;
    // Its set of the ids seen would grow with any token a peer declares: done with.
    drop(roster);
    let announcement = match waited {
        Some(()) => {
            let start = StartWait::declare(session, key_scn, scenario.spec.time.duration_s)?;
            wait_unless_stopped(stop, timeout, |t| start.wait(t))?
        }
        None => None,
    };
    let Some(announcement) = announcement else {
        return Ok(None);
    };
    if let Some(rec) = &record {
        let now = wall_clock_ns().max(0) as u64;
        rec.message(
            Direction::Rx,
            keys::start(key_scn),
            MessageSchema::START_ANNOUNCEMENT,
            now,
            announcement.stamp.as_ns().max(0) as u64,
            announcement.encode(),
        );
    }
    let start_ns = announcement.start.as_ns();
    // Whoever knows the start serves it, so that a restarted leader finds it again.
    let _serve_start = start::serve_start(session, key_scn, start_ns, announcement.duration_s)?;

    let dt = scenario.spec.time.control_dt_s;
    // A run under way (this agent was restarted): enter at the current period, the
    // reference replica advanced to it period by period, and the first sample numbered
    // and timed there (published below).
    let join = start::join_period(start_ns, dt, scenario.steps());
    if join > 0 {
        follower.join_at(join);
        println!(
            "agent {id}: joining the run under way at t = {:.3} s",
            join as f64 * dt
        );
    }

    // Publish path, with every sent message recorded by the publisher thread.
    let first = *follower.follower().published();
    let state_out = process.publish(args, first)?;
    let tx = state_out.tx();

    // From now on the transport refuses numbers beyond this node's clock (the inbox
    // does the same to what it stores).
    inbox.set_clock(start_ns, dt);
    let steps = scenario.steps();
    let outcome: Arc<Mutex<Option<LoopOutcome>>> = Arc::new(Mutex::new(None));
    let outcome_w = Arc::clone(&outcome);
    let loop_arrivals = Arc::clone(&arrivals);
    let drain_per_tick = arrivals.capacity();
    let loop_watch = Arc::clone(&watch);
    let loop_sources = sources.clone();
    if let Some(s) = &steps_sink {
        let log_ns = wall_clock_ns().max(0) as u64;
        s.push_input(log_ns, &LoopInput::new(id, join, InputKind::Start, 0));
    }
    // The senders' liveliness as the loop last saw it (changes are recorded inputs).
    let mut alive = vec![true; sources.len()];
    let loop_stop = stop.clone();
    let host = args.loop_host();
    // Wire size of a state sample (the shape never changes), for the fate records.
    let sample_bytes = scenario.family().sample_bytes() as u32;
    let scenario_s = move |wall_ns: i64| scenario_seconds(wall_ns, start_ns);
    // The loop's own state, handed to the main thread at the end ([`finish`]).
    let mut held = Some((follower, Box::new(AgeStats::new(sources.len())?)));
    let mut slow_step = args.faults.slow_step();
    let gauge = StepGauge::default();
    // The incoming edges as the loop sees them, for the live statistics (`coop top`), and
    // the transport's counters of each, in the same order, for the samples that never
    // arrived (gaps in the sender's sequence numbers).
    let edge_gauges = Arc::new(EdgeGauges::new(&sources));
    let transport_edges = inbox.stats().to_vec();
    let loop_edges = Arc::clone(&edge_gauges);
    let loop_gauge = gauge.clone();
    let tick_gauge = TickGauge::default();
    let (loop_tick, loop_stage) = (tick_gauge.clone(), Arc::clone(&stage));

    let handle = spawn_loop(
        args.loop_config(&format!("coop-agent-{id}"), scenario, start_ns),
        move |tick| {
            let Some((follower, ages)) = held.as_mut() else {
                return Flow::Stop;
            };
            // The period this tick executes: its own, or the run's last when overruns
            // skipped the ticks before the horizon (its step carries the plant there);
            // none once the plant is at the horizon.
            let period = follower.period_at(tick.index, steps);
            let index = period.unwrap_or(tick.index);
            let t = index as f64 * dt;
            let now = wall_clock_ns();
            let now_s = scenario_s(now);
            let log_ns = now.max(0) as u64;
            let mut sink = |ev: &FateEvent| {
                if let Some(s) = &steps_sink {
                    let (report, reason) = RxReport::of_fate(ev, sample_bytes);
                    s.push_rx(log_ns, &report, reason);
                }
            };
            // Phase "read": what arrived since the last tick enters the edges' netem links
            // at its arrival time, then the inbox releases what is due now.
            // Each is a recorded input, in the order offered. At most a queue's worth per
            // tick: a flood that keeps the queue full cannot hold the tick in this loop
            // (what is left waits for the next tick, or is dropped by the full queue,
            // counted).
            for a in std::iter::from_fn(|| loop_arrivals.pop()).take(drain_per_tick) {
                if let Some(s) = &steps_sink {
                    let input = LoopInput {
                        seq: a.sample.seq,
                        rx_wall_ns: a.rx_wall_ns,
                        bytes: a.bytes,
                        ..LoopInput::new(id, index, InputKind::Arrival, a.sample.node)
                    };
                    s.push_input(log_ns, &input);
                }
                follower.offer(&a.sample, a.bytes, scenario_s(a.rx_wall_ns), &mut sink);
            }
            // The run ends where the plant is (a late tick is not a time it reached).
            let ended = if period.is_none() {
                Some(Ended::Completed)
            } else {
                loop_stop.raised().then_some(Ended::Signal)
            };
            if let Some(ended) = ended {
                let t_end = follower.plant_time();
                let end = (t_end, now_s, ended);
                finish(&loop_watch, &mut held, &outcome_w, end, &mut sink);
                return Flow::Stop;
            }
            // A follower that vanishes drops out at once; the leader's last sample is kept
            // (held or extrapolated, until the link timeout if one is set), so that a
            // leader loss leaves the reference as the policy says (THEORY.md 5). Each
            // change of a sender's liveliness is a recorded input. Past the horizon (a tick
            // catching up the last period) neighbours that ended on time drop their tokens
            // as they finish, not as losses: the last period is stepped over the links it
            // had.
            let past_horizon = tick.index >= steps;
            for (k, &source) in loop_sources.iter().enumerate().filter(|_| !past_horizon) {
                let now_alive =
                    source == 0 || loop_watch.neighbour(source).is_none_or(|l| l.is_alive());
                if now_alive != alive[k] {
                    alive[k] = now_alive;
                    if let Some(s) = &steps_sink {
                        let kind = if now_alive {
                            InputKind::Back
                        } else {
                            InputKind::Gone
                        };
                        s.push_input(log_ns, &LoopInput::new(id, index, kind, source));
                    }
                }
            }
            follower.read(now_s, |s| is_alive(&loop_sources, &alive, s), &mut sink);
            let inbox = follower.follower().inbox();
            // On a tick whose statistics the loop publishes next (the periodic LoopStats
            // record), the receive totals as the final record counts them.
            let mut totals = RxTotals::default();
            for (k, e) in inbox.edges().iter().chain(inbox.leader()).enumerate() {
                let (age, counts) = (e.age(now_s).filter(|_| e.is_live()), e.counts());
                ages.record(k, age.map(|a| (a.max(0.0) * 1e9) as u64));
                loop_edges.set(k, age, counts.lost() + transport_edges[k].missed());
                if tick.snapshot_due {
                    totals.add_edge(&counts, transport_edges[k].rejected_total());
                }
            }
            if tick.snapshot_due {
                totals.queue = loop_stage.dropped();
                loop_tick.set(tick.index, TickFigures { t_s: t, rx: totals });
            }
            // Phase "step" (over the periods since the last executed tick: skipped ticks
            // lengthen the step).
            // Phase "log" inside: the step record goes to the recorder as it is made.
            let log = |tel: &common::telemetry::StepTelemetry| {
                loop_gauge.set(tel);
                if let Some(sink) = &steps_sink {
                    sink.push(log_ns, tel);
                }
            };
            if follower.step(index, now_s, log).is_err() {
                // Reported as the run's end; the state it reached is in the log.
                let end = (t, now_s, Ended::Diverged);
                finish(&loop_watch, &mut held, &outcome_w, end, &mut sink);
                return Flow::Stop;
            }
            if let Some(slow) = &mut slow_step {
                slow.step();
            }
            // Phase "publish": hand off, never touch Zenoh here.
            tx.publish(*follower.follower().published());
            Flow::Continue
        },
    )?;
    let stats = process.wait_for_loop(
        handle,
        (dt, Some(&gauge), Some(&edge_gauges), &tick_gauge),
        (&state_out, &host),
        || arrivals.dropped(),
    )?;
    let host = host.finish();
    let (published, publish_dropped) = state_out.shutdown();
    let LoopOutcome {
        follower,
        ages,
        t_end_s,
        ended,
    } = outcome
        .lock()
        .expect("outcome lock")
        .take()
        .context("the loop ended without an outcome")?;
    let follower = follower.follower();
    let inbox_edges = || {
        follower
            .inbox()
            .edges()
            .iter()
            .chain(follower.inbox().leader())
    };
    let mut age = Histogram::new();
    for k in 0..ages.len() {
        if let Some(h) = ages.age(k) {
            age.merge(h);
        }
    }

    // No more arrivals for the loop: what reached the queue after its last drain is
    // recorded and counted as lost there, and what arrives from now on is refused by the
    // closed queue (and recorded by the stage).
    stage.close_and_drain();
    // The subscriptions go; a callback that saw the queue open just before it closed may
    // still have pushed, so drain once more after undeclaring them, and read the edges'
    // counts only then. (Zenoh's undeclaration does not wait for a callback already
    // running: one that started in the last instant can still count after this.)
    let edge_stats = inbox.stats().to_vec();
    drop(inbox);
    stage.close_and_drain();
    let edges: Vec<EdgeReport> = edge_stats
        .iter()
        .map(|e| EdgeReport {
            source: e.source(),
            received: e.received(),
            accepted: e.accepted(),
            rejected: runtime::transport::subscriber::Reject::ALL
                .iter()
                .filter(|r| e.rejected(**r) > 0)
                .map(|r| (r.name().to_string(), e.rejected(*r)))
                .collect(),
            missed: e.missed(),
            out_of_order: e.out_of_order(),
            queue_dropped: stage.dropped_from(e.source()),
            left: watch.neighbour(e.source()).map_or(0, |l| l.losses()),
            fates: inbox_edges()
                .find(|f| f.source() == e.source())
                .map(|f| common::network_report::EdgeReport::of(id, f))
                .unwrap_or_default(),
        })
        .collect();
    let report = ProcessReport {
        role: ProcessRole::Agent,
        node: id,
        scenario: scenario.spec.name.clone(),
        ended,
        t_end_s,
        summary: Some(follower.summary()),
        loop_stats: stats.snapshot(runtime::rt::clock::monotonic_now_ns()),
        published,
        publish_dropped,
        rx_queue_dropped: stage.dropped(),
        record_dropped: 0,
        edges,
        leader_path: Some(follower.leader_path()),
        host,
    };
    let report = process.close(args, report, (&stats, age.summary()))?;
    Ok(Some(report))
}

/// The loop's last act: the liveliness watch closes (from here on a neighbour whose token
/// goes is ending its own run, not lost: closing only once the loop thread was joined left
/// a window of up to a main-thread poll in which neighbours finishing at the same
/// deadline counted as losses), every sample still unread or on a link gets its fate,
/// and the loop's state moves into `outcome` for the main thread, with the run's end
/// `(t, now_s, ended)`: `t` where the plant is (s), `now_s` the scenario time of the
/// fates (s). Allocation-free, as every tick (the report is built by the main thread).
fn finish(
    watch: &NeighbourWatch,
    held: &mut Option<(TickedFollower, Box<AgeStats>)>,
    outcome: &Mutex<Option<LoopOutcome>>,
    (t, now_s, ended): (f64, f64, Ended),
    sink: &mut dyn FnMut(&FateEvent),
) {
    let Some((mut follower, ages)) = held.take() else {
        return;
    };
    watch.close();
    follower.follower_mut().inbox_mut().finish(now_s, sink);
    *outcome
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(LoopOutcome {
        follower,
        ages,
        t_end_s: t,
        ended,
    });
}

/// Whether `source` counts as alive: its entry in `alive` (parallel to `sources`), and
/// alive when it is not a sender of this node. Allocation-free.
fn is_alive(sources: &[u32], alive: &[bool], source: u32) -> bool {
    sources
        .iter()
        .position(|&s| s == source)
        .is_none_or(|k| alive[k])
}
