//! `coop replay`: re-runs recorded agents off-line on exactly the inputs their MCAP files
//! hold and checks that every control step comes out the same, bit for bit
//! ([`runtime::replay`]). A difference names the first tick and field that differ.

use crate::analyze::load::mcap_files;
use crate::EXIT_BAD_INPUT;
use runtime::replay::{replay, ReplayInputs};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `coop replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// A run directory (`coop launch --out`, or agents' `--out`) or agent MCAP files.
    #[arg(required = true, value_name = "RUN_DIR|FILE")]
    inputs: Vec<PathBuf>,
    /// Replay only this node (every agent file of it: a restarted agent has several).
    #[arg(long, value_name = "I")]
    node: Option<u32>,
}

/// `(node, incarnation)` of an agent file named `agent-<node>.mcap` (incarnation 0) or
/// `agent-<node>.<k>.mcap` (the k-th restart).
fn agent_file(path: &Path) -> Option<(u32, u32)> {
    let name = path.file_name()?.to_str()?.strip_suffix(".mcap")?;
    let mut parts = name.strip_prefix("agent-")?.split('.');
    let node = parts.next()?.parse().ok()?;
    let incarnation = parts.next().map_or(Some(0), |k| k.parse().ok())?;
    Some((node, incarnation))
}

/// Runs the command.
pub fn run(args: ReplayArgs) -> ExitCode {
    let files = match mcap_files(&args.inputs) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("coop replay: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    // In a directory, the agents' files; a file named on the command line is taken as is.
    // In node order, each node's incarnations in the order they ran.
    let mut files: Vec<(Option<(u32, u32)>, PathBuf)> = files
        .into_iter()
        .filter(|p| args.inputs.contains(p) || agent_file(p).is_some())
        .map(|p| (agent_file(&p), p))
        .filter(|(f, _)| args.node.is_none() || f.is_none_or(|(n, _)| Some(n) == args.node))
        .collect();
    files.sort();
    if files.is_empty() {
        eprintln!(
            "coop replay: no agent file{} in {} (only an agent's recording holds the inputs \
             its loop took; a `coop sim` file is replayed by running `coop sim` again)",
            args.node
                .map(|n| format!(" of node {n}"))
                .unwrap_or_default(),
            args.inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(" ")
        );
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let (mut differ, mut unusable, mut replayed) = (0, 0, 0);
    for (_, path) in &files {
        let name = path.display();
        let began = Instant::now();
        let inputs = match ReplayInputs::read(path) {
            Ok(i) => i,
            Err(e) => {
                eprintln!("coop replay: {e}");
                unusable += 1;
                continue;
            }
        };
        if let Some(n) = args.node.filter(|&n| n != inputs.node) {
            // Only a file named on the command line gets here (a directory's files are
            // chosen by their names).
            eprintln!(
                "coop replay: {name}: skipped, it records node {}, not --node {n}",
                inputs.node
            );
            continue;
        }
        replayed += 1;
        let read_s = began.elapsed().as_secs_f64();
        let began = Instant::now();
        let outcome = match replay(&inputs) {
            Ok(o) => o,
            Err(e) => {
                eprintln!("coop replay: {e}");
                unusable += 1;
                continue;
            }
        };
        let secs = began.elapsed().as_secs_f64();
        let dt = inputs.scenario.spec.time.control_dt_s;
        if let Some(why) = &inputs.truncated {
            println!(
                "{name}: INCOMPLETE (not closed: {why}): replaying the {} control steps it holds",
                inputs.ticks.len()
            );
        }
        match outcome.difference {
            None => println!(
                "{name}: node {}: {} control steps replayed, every one equal to the recording \
                 bit for bit (u, e, r, tracking, NN norms, state; file read in {read_s:.2} s, \
                 replayed in {secs:.3} s, {:.0}x real time)",
                inputs.node,
                outcome.steps,
                outcome.steps as f64 * dt / secs.max(1e-9)
            ),
            Some(d) => {
                differ += 1;
                println!(
                    "{name}: node {}: DIFFERS from the recording at tick {} (t = {:.4} s), \
                     after {} equal steps: {}",
                    inputs.node,
                    d.index,
                    d.t,
                    outcome.steps - 1,
                    d.what
                );
            }
        }
    }
    if unusable > 0 || replayed == 0 {
        if replayed == 0 && unusable == 0 {
            eprintln!("coop replay: nothing replayed: no file records the node asked for");
        }
        ExitCode::from(EXIT_BAD_INPUT)
    } else if differ > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
