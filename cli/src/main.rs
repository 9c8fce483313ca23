//! `coop`: the user-facing command (sim, launch, analyze, replay, sweep, router, top).

mod analyze;
mod foxglove;
mod launch;
mod replay;
mod router;
mod sim_cmd;
mod status_line;
mod sweep;
mod top;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Networked cooperative control runtime.
#[derive(Parser)]
#[command(name = "coop", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in-process in virtual time, deterministically.
    Sim(sim_cmd::SimArgs),
    /// Run a scenario for real: a leader process and one agent process per node on Zenoh.
    Launch(launch::LaunchArgs),
    /// Analyse recorded runs (MCAP): tables, summary.json, CSV, PNG plots, comparisons.
    Analyze(analyze::AnalyzeArgs),
    /// Re-run recorded agents on exactly their recorded inputs and check every control step
    /// bit for bit.
    Replay(replay::ReplayArgs),
    /// Sweep a grid of scenario overrides: verdicts, table, CSV, JSON and PNG plots.
    Sweep(sweep::SweepArgs),
    /// Run a Zenoh router, for processes on several hosts.
    Router(router::RouterArgs),
    /// Watch a running experiment: a terminal dashboard of every node, as a passive observer.
    Top(top::TopArgs),
}

/// Exit status of a command that failed on its input (bad scenario, bad flag).
pub const EXIT_BAD_INPUT: u8 = 2;

fn main() -> ExitCode {
    // Output into a pipe closed early (`coop sim ... | head`) ends the process quietly, as
    // for any Unix tool, instead of a panic in `println!`.
    // SAFETY: resetting SIGPIPE to its default disposition, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    match cli.command {
        Command::Sim(args) => sim_cmd::run(args),
        Command::Launch(args) => launch::run(args),
        Command::Analyze(args) => analyze::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Router(args) => router::run(args),
        Command::Top(args) => top::run(args),
    }
}
