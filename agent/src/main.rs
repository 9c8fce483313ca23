//! `agent --scenario S --node I`: follower node I as its own process. It integrates the
//! node's plant, runs its controller and NN tuning in a fixed-step real-time loop, and
//! exchanges states over Zenoh with its in-neighbours only.

mod run;

use clap::Parser;
use common::metrics::cell;
use runtime::process::ProcessArgs;
use std::process::ExitCode;

/// Follower process.
#[derive(Parser, Debug)]
#[command(name = "agent", version, about)]
struct AgentArgs {
    #[command(flatten)]
    common: ProcessArgs,
    /// Which follower this process is (1..=N of the scenario's graph).
    #[arg(long)]
    node: u32,
}

/// Counts each thread's heap allocations, so that the report shows what the loop thread
/// allocated (`loop_stats.allocations`: 0 by the real-time rule).
#[global_allocator]
static ALLOCATOR: runtime::rt::allocations::CountingAllocator =
    runtime::rt::allocations::CountingAllocator;

/// Exit status for bad input (scenario, node id).
const EXIT_BAD_INPUT: u8 = 2;

fn main() -> ExitCode {
    runtime::process::init_logging();
    let args = AgentArgs::parse();
    let stop = match runtime::process::lifecycle::install_stop(&args.common) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("agent {}: {e:#}", args.node);
            return ExitCode::FAILURE;
        }
    };
    let scenario = match args.common.load_scenario() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("agent {}: {e}", args.node);
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    if args.node == 0 || args.node as usize > scenario.spec.graph.nodes {
        eprintln!(
            "agent: --node {} is not a follower of {} (1..={})",
            args.node, scenario.spec.name, scenario.spec.graph.nodes
        );
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    for w in scenario.warnings() {
        eprintln!("agent {}: WARNING: {w}", args.node);
    }
    match run::run(&args.common, &scenario, args.node, stop) {
        Ok(None) => {
            println!(
                "agent {}: stopped by a signal before the run started",
                args.node
            );
            ExitCode::SUCCESS
        }
        Ok(Some(report)) => {
            let s = report.summary.as_ref();
            println!(
                "agent {}: {} at t = {:.3} s; ticks {}, overruns {}, published {} (dropped {}), \
                 arrivals dropped {}; sync_rms_tail {}, u_max {:.3}",
                report.node,
                report.ended.name(),
                report.t_end_s,
                report.loop_stats.ticks_run,
                report.loop_stats.overruns,
                report.published,
                report.publish_dropped,
                report.rx_queue_dropped,
                // `-` when the run stopped before its tail (not measured, reads 0).
                cell(
                    s.map_or(f64::NAN, |s| s.nan_if_unmeasured().sync_error_rms_tail),
                    0,
                    6
                ),
                s.map_or(f64::NAN, |s| s.u_max),
            );
            if report.ended == runtime::process::Ended::Diverged {
                ExitCode::from(runtime::process::EXIT_DIVERGED)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("agent {}: {e:#}", args.node);
            ExitCode::FAILURE
        }
    }
}
