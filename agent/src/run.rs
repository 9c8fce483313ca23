//! The agent's life: join the Zenoh network, wait for the in-neighbours and the leader's
//! start, run the real-time loop, report.

use crate::inputs::{Input, RecordingSlotStage};
use anyhow::{bail, Context};
use common::controllers::{Neighbour, Neighbourhood};
use common::metrics::SummaryAccumulator;
use common::sample::Sample;
use common::scenario::Scenario;
use runtime::process::signals::{wait_unless_stopped, StopFlag};
use runtime::process::{EdgeReport, ProcessArgs, ProcessReport};
use runtime::record::{Direction, Fate, MessageSchema, ProcessRole, RxReport};
use runtime::rt::handoff::Handoff;
use runtime::rt::sample_age::AgeStats;
use runtime::rt::{spawn_loop, Flow};
use runtime::transport::liveliness::{self, NeighbourWatch};
use runtime::transport::publisher::StatePublisher;
use runtime::transport::subscriber::{Edge, Fate as RxFate, Inbox, Observer};
use runtime::transport::{keys, start, wall_clock_ns};
use std::sync::{Arc, Mutex};

/// Samples the loop may hand to the publisher before it has to drop (and count) one.
const PUBLISH_QUEUE: usize = 256;

/// What the loop hands back when it ends.
struct LoopOutcome {
    summary: common::metrics::AgentSummary,
    t_end_s: f64,
    by_signal: bool,
    used: Vec<(u32, u64)>,
}

/// Runs follower `id` of `scenario` to the end of the run or a signal.
/// `Ok(None)`: stopped by a signal before the run started.
pub fn run(
    args: &ProcessArgs,
    scenario: &Scenario,
    id: u32,
) -> anyhow::Result<Option<ProcessReport>> {
    let stop = StopFlag::install().context("installing signal handlers")?;
    let graph = scenario.graph();
    let family = scenario.family();
    let (dim, orders) = (family.dim(), family.orders());
    let mut node = scenario.build_node(id)?;
    // The scenario's reference trajectory, regenerated here for telemetry only (the
    // tracking error in the logs); the controller sees x_0 only through the leader's
    // messages, and only when pinned.
    let mut reference = scenario.build_leader();
    let key_scn = keys::Scenario::new(&scenario.spec.name)?;

    let session = runtime::transport::session::open(&args.transport())?;
    let recorder = args.recorder(
        scenario,
        ProcessRole::Agent,
        id,
        &format!("agent-{id}.mcap"),
    )?;
    let record = recorder.as_ref().map(|r| r.handle());
    let steps_sink = recorder.as_ref().map(|r| r.step_sink());

    // Incoming edges: in-neighbours, then the leader if pinned.
    let mut inputs: Vec<Input> = graph
        .in_neighbours(id)
        .iter()
        .map(|&(j, a)| Input::new(j, a, dim, orders))
        .collect();
    let pin = graph.pin(id);
    if pin > 0.0 {
        inputs.push(Input::new(0, pin, dim, orders));
    }
    let sources: Vec<u32> = inputs.iter().map(|i| i.source).collect();
    // Kept for the end of the run: what is still unread in each slot then.
    let slots_at_end: Vec<SlotAtEnd> = inputs
        .iter()
        .map(|i| (i.source, Arc::clone(&i.slot), Arc::clone(&i.claimed)))
        .collect();
    let edges = inputs
        .iter()
        .map(|i| Edge {
            source: i.source,
            stage: Arc::new(RecordingSlotStage {
                node: id,
                slot: Arc::clone(&i.slot),
                claimed: Arc::clone(&i.claimed),
                record: record.clone(),
            }),
        })
        .collect();
    let observer: Option<Observer> = record.clone().map(|rec| {
        Arc::new(move |ev: &runtime::transport::subscriber::RxEvent<'_>| {
            let log_ns = ev.rx_wall_ns.max(0) as u64;
            let (publish_ns, seq) = match ev.fate {
                RxFate::Accepted(s) => (s.stamp_ns.max(0) as u64, s.seq),
                RxFate::Rejected { .. } => (log_ns, 0),
            };
            rec.message(
                Direction::Rx,
                ev.key,
                MessageSchema::NODE_STATE,
                log_ns,
                publish_ns,
                ev.payload.to_vec(),
            );
            if let RxFate::Rejected { reason, detail } = ev.fate {
                let report = RxReport {
                    node: id,
                    source: ev.source,
                    seq,
                    fate: Fate::DroppedInvalid,
                    netem_delay_ns: 0,
                    age_used_ns: -1,
                    payload_size: ev.payload.len() as u32,
                };
                rec.rx_event(log_ns, &report, format!("{}: {detail}", reason.name()));
            }
        }) as Observer
    });
    let inbox = Inbox::declare(&session, &key_scn, edges, observer)?;
    let watch = NeighbourWatch::declare(&session, &key_scn, &sources)?;
    // Announce only now that the subscriptions are declared: Zenoh sends a session's
    // declarations to a peer in order, so a node that sees this token also knows where to
    // route its samples to us, and its first one (sent before t = 0) is not lost.
    let _token = liveliness::announce(&session, &key_scn, id)?;
    // Wait for the out-neighbours too: once their tokens are here their subscriptions are
    // known, so our first sample reaches them.
    let mut peers = sources.clone();
    peers.extend(
        (1..=graph.n() as u32).filter(|&k| graph.in_neighbours(k).iter().any(|&(j, _)| j == id)),
    );

    let timeout = args.wait_timeout();
    let waited = wait_unless_stopped(&stop, timeout, |t| {
        liveliness::wait_for_nodes(&session, &key_scn, &peers, t)
    })?;
    let announcement = match waited {
        Some(()) => wait_unless_stopped(&stop, timeout, |t| {
            start::wait_for_start(&session, &key_scn, t)
        })?,
        None => None,
    };
    let Some(announcement) = announcement else {
        return Ok(None);
    };
    if let Some(rec) = &record {
        let now = wall_clock_ns().max(0) as u64;
        rec.message(
            Direction::Rx,
            keys::start(&key_scn),
            MessageSchema::START_ANNOUNCEMENT,
            now,
            announcement.stamp.as_ns().max(0) as u64,
            announcement.encode(),
        );
    }
    let start_ns = announcement.start.as_ns();
    if (announcement.duration_s - scenario.spec.time.duration_s).abs() > 1e-9 {
        bail!(
            "the leader runs {} s but this scenario says {} s: give every process the same --set overrides",
            announcement.duration_s,
            scenario.spec.time.duration_s
        );
    }

    // Publish path, with every sent message recorded by the publisher thread.
    let queue = Arc::new(Handoff::<Sample>::new(PUBLISH_QUEUE)?);
    let tx_record = runtime::process::tx_log::tx_logger(record.clone(), keys::state(&key_scn, id));
    let publisher = StatePublisher::spawn(
        &session,
        &key_scn,
        id,
        Arc::clone(&queue),
        args.publish_options(),
        tx_record,
    )?;
    let mut first = node.sample();
    first.stamp_ns = wall_clock_ns();
    queue.push(first);

    let dt = scenario.spec.time.control_dt_s;
    let steps = scenario.steps();
    let mut acc = SummaryAccumulator::for_horizon(
        scenario.spec.time.duration_s,
        scenario.spec.metrics.tail_fraction,
    );
    let mut ages = AgeStats::new(inputs.len())?;
    let mut nbrs: Vec<Neighbour> = inputs
        .iter()
        .map(|i| Neighbour {
            weight: 0.0,
            sample: Sample::zeros(i.source, dim, orders),
        })
        .collect();
    let has_leader = pin > 0.0;
    let outcome: Arc<Mutex<Option<LoopOutcome>>> = Arc::new(Mutex::new(None));
    let outcome_w = Arc::clone(&outcome);
    let out_queue = Arc::clone(&queue);
    let mut last_index = 0u64;
    let loop_stop = stop.clone();
    let host = args.loop_host();

    let handle = spawn_loop(
        args.loop_config(&format!("coop-agent-{id}"), scenario, start_ns),
        move |tick| {
            let t = tick.index as f64 * dt;
            let ended = tick.index >= steps || loop_stop.raised();
            if ended {
                let used = inputs.iter().map(|i| (i.source, i.used)).collect();
                *outcome_w.lock().expect("outcome lock") = Some(LoopOutcome {
                    summary: acc.finish(id),
                    t_end_s: t,
                    by_signal: tick.index < steps,
                    used,
                });
                return Flow::Stop;
            }
            // Periods since the last executed tick: skipped ticks lengthen the step.
            let step_dt = (tick.index - last_index).max(1) as f64 * dt;
            if tick.index > last_index {
                reference.advance((tick.index - last_index) as f64 * dt);
            }
            last_index = tick.index;
            let now = wall_clock_ns();
            // Phase "read slots".
            for (k, (input, slot)) in inputs.iter_mut().zip(nbrs.iter_mut()).enumerate() {
                let alive = watch.neighbour(input.source).is_none_or(|l| l.is_alive());
                let (nb, fresh) = input.read(alive);
                *slot = nb;
                let age = (nb.weight > 0.0).then(|| (now - nb.sample.stamp_ns).max(0) as u64);
                ages.record(k, age);
                if let (Some(seq), Some(sink)) = (fresh, &steps_sink) {
                    let report = RxReport {
                        node: id,
                        source: input.source,
                        seq,
                        fate: Fate::Delivered,
                        netem_delay_ns: 0,
                        age_used_ns: age.map_or(-1, |a| a as i64),
                        payload_size: 0,
                    };
                    sink.push_rx(now.max(0) as u64, &report);
                }
            }
            let (leader, neighbours) = if has_leader {
                let (last, rest) = nbrs.split_last().expect("pinned node has a leader input");
                (Some(last), rest)
            } else {
                (None, &nbrs[..])
            };
            let nbh = Neighbourhood {
                neighbours,
                leader: leader.filter(|l| l.weight > 0.0),
            };
            // Phase "step".
            let mut tel = node.step(t, step_dt, &nbh);
            let x0 = reference.sample();
            let d = tel.dim as usize;
            for c in 0..d {
                tel.tracking[c] = tel.state[c] - x0.x[0][c];
            }
            acc.record(t, &tel.tracking[..d], &tel.e[..d], &tel.u[..d]);
            // Phase "publish": hand off, never touch Zenoh here.
            let mut s = node.sample();
            s.stamp_ns = wall_clock_ns();
            out_queue.push(s);
            // Phase "log".
            if let Some(sink) = &steps_sink {
                sink.push(now.max(0) as u64, &tel);
            }
            Flow::Continue
        },
    )?;
    let stats = handle
        .join()
        .map_err(|e| anyhow::anyhow!("loop thread: {e}"))?;
    let (steal, cpu_latency) = host.finish();
    queue.close();
    let pub_stats = publisher.shutdown();
    let outcome = outcome
        .lock()
        .expect("outcome lock")
        .take()
        .context("the loop ended without an outcome")?;

    let edges: Vec<EdgeReport> = inbox
        .stats()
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
            used: outcome
                .used
                .iter()
                .find(|(s, _)| *s == e.source())
                .map_or(0, |u| u.1),
        })
        .collect();
    // No more arrivals: every sample that reached a slot has its fate once this is done.
    drop(inbox);
    if let Some(rec) = &record {
        record_unused_at_end(rec, id, &slots_at_end);
    }
    let report = ProcessReport {
        role: "agent".into(),
        node: id,
        scenario: scenario.spec.name.clone(),
        ended: if outcome.by_signal {
            "signal".into()
        } else {
            "completed".into()
        },
        t_end_s: outcome.t_end_s,
        summary: Some(outcome.summary),
        loop_stats: stats.snapshot(runtime::rt::clock::monotonic_now_ns()),
        published: pub_stats.published(),
        publish_dropped: queue.dropped(),
        edges,
        steal,
        cpu_latency,
    };
    if let Some(rec) = &record {
        let t_ns = wall_clock_ns().max(0) as u64;
        rec.loop_stats(
            t_ns,
            &runtime::record::LoopStats::from_loop(
                id,
                outcome.t_end_s,
                true,
                &stats,
                &report_rx(&report),
                &report.steal,
            ),
        );
    }
    if let Some(r) = recorder {
        r.close().context("closing the MCAP log")?;
    }
    report.write(args.out.as_deref())?;
    Ok(Some(report))
}

/// Delivered / invalid counts for the loop-stats record.
fn report_rx(r: &ProcessReport) -> (u64, u64) {
    let delivered = r.edges.iter().map(|e| e.accepted).sum();
    let invalid = r
        .edges
        .iter()
        .map(|e| e.rejected.values().sum::<u64>())
        .sum();
    (delivered, invalid)
}

/// An edge's source, slot and fate counter, kept for the end-of-run check.
type SlotAtEnd = (
    u32,
    Arc<runtime::rt::slot::Slot<Sample>>,
    Arc<std::sync::atomic::AtomicU64>,
);

/// Records the sample still in each slot that no step read, as "unused at end".
fn record_unused_at_end(rec: &runtime::record::RecordHandle, id: u32, slots: &[SlotAtEnd]) {
    use std::sync::atomic::Ordering;
    for (source, slot, claimed) in slots {
        let v = slot.read();
        if v.version != 0 && claimed.fetch_max(v.version, Ordering::AcqRel) < v.version {
            let report = RxReport {
                node: id,
                source: *source,
                seq: v.value.seq,
                fate: Fate::UnusedAtEnd,
                netem_delay_ns: 0,
                age_used_ns: -1,
                payload_size: 0,
            };
            rec.rx_event(
                wall_clock_ns().max(0) as u64,
                &report,
                "still in the slot when the run ended".into(),
            );
        }
    }
}
