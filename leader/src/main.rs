//! `leader --scenario S`: the leader (node 0) as its own process. It waits until every
//! follower is alive, announces the common start time (scenario t = 0), then publishes
//! the reference state and its derivatives once per control period.

use clap::Parser;
use common::scenario::Scenario;
use runtime::process::live::{TickFigures, TickGauge};
use runtime::process::signals::{wait_unless_stopped, StopFlag};
use runtime::process::tx_log::start_logger;
use runtime::process::{Ended, Process, ProcessArgs, ProcessReport};
use runtime::record::ProcessRole;
use runtime::rt::histogram::HistogramSummary;
use runtime::rt::{spawn_loop, Flow};
use runtime::transport::start::{self, StartBeacon};
use runtime::transport::{keys, liveliness, wall_clock_ns};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Leader process.
#[derive(Parser, Debug)]
#[command(name = "leader", version, about)]
struct LeaderArgs {
    #[command(flatten)]
    common: ProcessArgs,
    /// Time between "everyone is alive" and scenario t = 0, ms (at most a day): long
    /// enough for the announcement and the initial states to reach every process.
    #[arg(long, default_value_t = 1000,
          value_parser = clap::value_parser!(u64).range(0..=start::MAX_START_DELAY_MS))]
    start_delay_ms: u64,
}

/// Counts each thread's heap allocations, so that the report shows what the loop thread
/// allocated (`loop_stats.allocations`: 0 by the real-time rule).
#[global_allocator]
static ALLOCATOR: runtime::rt::allocations::CountingAllocator =
    runtime::rt::allocations::CountingAllocator;

fn main() -> ExitCode {
    runtime::process::init_logging();
    let args = LeaderArgs::parse();
    let stop = match runtime::process::lifecycle::install_stop(&args.common) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("leader: {e:#}");
            return ExitCode::FAILURE;
        }
    };
    let scenario = match args.common.load_scenario() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("leader: {e}");
            return ExitCode::from(2);
        }
    };
    match run(&args, &scenario, stop) {
        Ok(None) => {
            println!("leader: stopped by a signal before the run started");
            ExitCode::SUCCESS
        }
        Ok(Some(r)) => {
            println!(
                "leader: {} at t = {:.3} s; ticks {}, overruns {}, published {} (dropped {})",
                r.ended.name(),
                r.t_end_s,
                r.loop_stats.ticks_run,
                r.loop_stats.overruns,
                r.published,
                r.publish_dropped
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("leader: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `Ok(None)`: stopped by a signal before the run started.
fn run(
    args: &LeaderArgs,
    scenario: &Scenario,
    stop: StopFlag,
) -> anyhow::Result<Option<ProcessReport>> {
    let common = &args.common;
    let process = Process::open(common, scenario, (ProcessRole::Leader, 0), stop)?;
    let (stop, key_scn, session) = (&process.stop, &process.key, &process.session);
    let _token = liveliness::announce(session, key_scn, 0)?;
    let followers: Vec<u32> = (1..=scenario.spec.graph.nodes as u32).collect();
    let roster = liveliness::Roster::declare(session, key_scn)?;
    let all_alive = wait_unless_stopped(stop, common.wait_timeout(), |t| {
        roster.wait_for(&followers, t)
    })?;
    // Its set of the ids seen would grow with any token a peer declares: done with.
    drop(roster);
    if all_alive.is_none() {
        return Ok(None);
    }

    // A run under way (this leader was restarted): its followers serve the start.
    let resumed = start::query_start(
        session,
        key_scn,
        scenario.spec.time.duration_s,
        Duration::from_millis(500),
    )?;
    let start_ns = match &resumed {
        Some(a) => a.start.as_ns(),
        None => wall_clock_ns() + (args.start_delay_ms as i64) * 1_000_000,
    };
    let _serve_start =
        start::serve_start(session, key_scn, start_ns, scenario.spec.time.duration_s)?;
    let beacon = StartBeacon::spawn(
        session,
        key_scn,
        (start_ns, scenario.spec.time.duration_s),
        Duration::from_millis(50),
        start_logger(process.record.clone(), keys::start(key_scn)),
    )?;
    let mut leader = scenario.build_leader();
    // Resuming: the reference advanced, period by period, to the period we join at.
    let join = start::join_period(start_ns, scenario.spec.time.control_dt_s, scenario.steps());
    leader.advance_periods(join, scenario.spec.time.control_dt_s);
    if resumed.is_some() {
        println!(
            "leader: resuming the run under way at t = {:.3} s",
            join as f64 * scenario.spec.time.control_dt_s
        );
    }
    let state_out = process.publish(common, leader.sample())?;
    let tx = state_out.tx();

    let dt = scenario.spec.time.control_dt_s;
    let steps = scenario.steps();
    let t_end = Arc::new(AtomicU64::new(0));
    let t_end_w = Arc::clone(&t_end);
    let completed = Arc::new(AtomicBool::new(false));
    let completed_w = Arc::clone(&completed);
    let loop_stop = stop.clone();
    let host = common.loop_host();
    let mut slow_step = common.faults.slow_step();
    let tick_gauge = TickGauge::default();
    let loop_tick = tick_gauge.clone();
    let handle = spawn_loop(
        common.loop_config("coop-leader", scenario, start_ns),
        move |tick| {
            if tick.index >= steps || loop_stop.raised() {
                let done = tick.index >= steps;
                if done && leader.period() < steps {
                    // Overruns skipped the last ticks: the reference still ends at the
                    // horizon, published there, as every agent's plant does.
                    leader.catch_up(steps, dt);
                    tx.publish(leader.sample());
                }
                // Where the reference is, not the tick's time (a late tick).
                t_end_w.store((leader.period() as f64 * dt).to_bits(), Ordering::Relaxed);
                // Said here, not inferred from the time: a horizon between two periods
                // ends the run at a time other than the horizon.
                completed_w.store(done, Ordering::Relaxed);
                return Flow::Stop;
            }
            // Advance to the end of this period and publish x_0(t_{k+1}): followers read it at
            // their next tick, as they read each other's states. Over skipped ticks the
            // reference is stepped period by period, as the simulator and every agent's
            // replica step it ([`common::node::leader::Leader::catch_up`]).
            leader.catch_up(tick.index + 1, dt);
            // The figures of the tick whose statistics the loop publishes next (the periodic
            // LoopStats record): the period it steps (the leader receives nothing).
            if tick.snapshot_due {
                let t_s = tick.index as f64 * dt;
                loop_tick.set(
                    tick.index,
                    TickFigures {
                        t_s,
                        ..TickFigures::default()
                    },
                );
            }
            if let Some(slow) = &mut slow_step {
                slow.step();
            }
            tx.publish(leader.sample());
            Flow::Continue
        },
    )?;
    let stats = process.wait_for_loop(
        handle,
        (dt, None, None, &tick_gauge),
        (&state_out, &host),
        || 0,
    )?;
    let host = host.finish();
    beacon.stop();
    let (published, publish_dropped) = state_out.shutdown();
    let t_end_s = f64::from_bits(t_end.load(Ordering::Relaxed));
    let report = ProcessReport {
        role: ProcessRole::Leader,
        node: 0,
        scenario: scenario.spec.name.clone(),
        // The loop thread was joined (`wait_for_loop`): its store is seen.
        ended: if completed.load(Ordering::Relaxed) {
            Ended::Completed
        } else {
            Ended::Signal
        },
        t_end_s,
        summary: None,
        loop_stats: stats.snapshot(runtime::rt::clock::monotonic_now_ns()),
        published,
        publish_dropped,
        rx_queue_dropped: 0,
        record_dropped: 0,
        edges: Vec::new(),
        leader_path: None,
        host,
    };
    // The leader receives nothing: no neighbour ages.
    let report = process.close(common, report, (&stats, HistogramSummary::default()))?;
    Ok(Some(report))
}
