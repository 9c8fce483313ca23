//! `coop sweep SCENARIO --grid KEY=V1,V2,... --out DIR`: runs the cartesian grid of
//! `--set` overrides (in-process and in parallel, or as real launches with `--runtime`),
//! each point `--reps` times with derived seeds, and reports per point a stability
//! verdict and the worst agent's figures: a table on stdout, `DIR/sweep.csv`,
//! `DIR/sweep.json` and `DIR/<metric>_vs_<param>.png`. See `cli/SWEEP.md`.

mod grid;
mod metrics;
mod plots;
mod progress;
mod report;
mod run;
mod verdict;

use crate::analyze::emit;
use crate::EXIT_BAD_INPUT;
use anyhow::Context;
use common::scenario::Scenario;
use grid::{Axis, Grid};
use progress::Progress;
use report::{PointResult, SweepInfo};
use run::Run;
use std::path::PathBuf;
use std::process::ExitCode;
use verdict::Thresholds;

/// Arguments of `coop sweep`.
#[derive(clap::Args)]
#[command(after_help = verdict::RULE)]
pub struct SweepArgs {
    /// Scenario TOML file.
    scenario: PathBuf,
    /// A swept field and its values, e.g. `--grid netem.default.delay_ms=0,10,20`
    /// (repeatable: the points are the cartesian product). Each value is applied as
    /// `--set KEY=VALUE` is by `coop sim`; commas inside [..], {..} or quotes do not split.
    #[arg(long = "grid", value_name = "KEY=V1,V2,...", required = true)]
    grid: Vec<Axis>,
    /// Override a field in every run, as `coop sim --set` (repeatable), e.g.
    /// `--set netem.default.loss.model=bernoulli` to sweep `netem.default.loss.p`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Runs per point. Rep 0 uses the scenario's `seed`, rep r > 0 a seed derived from it
    /// and r (recorded in sweep.json).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    reps: u32,
    /// Runs at once, in-process [default: the available parallelism].
    #[arg(long, conflicts_with = "runtime", value_parser = clap::value_parser!(u32).range(1..))]
    jobs: Option<u32>,
    /// Run every point as a real `coop launch` (leader and agent processes on Zenoh, which
    /// apply `[netem]` and `[robustness]` as the simulator does), one at a time, into
    /// DIR/runs/pNNN-rR/; an agent whose report says it diverged makes the run diverged.
    #[arg(long)]
    runtime: bool,
    /// Converged when the worst tail RMS tracking error is below this, position units
    /// [default: 0.1 R, see below].
    #[arg(long, value_name = "X")]
    converged_below: Option<f64>,
    /// Diverged when the worst tail max tracking error is above this, position units
    /// [default: 10 R, see below].
    #[arg(long, value_name = "X")]
    diverged_above: Option<f64>,
    /// Output directory (created): sweep.csv, sweep.json, the PNG plots.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// A problem with the command line or the scenario (exit status 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// Runs the command.
pub fn run(args: SweepArgs) -> ExitCode {
    match sweep(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coop sweep: {e:#}");
            if e.downcast_ref::<BadInput>().is_some() {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Most runs (points x reps) a sweep may plan.
const MAX_RUNS: usize = 1_000_000;

/// Every run of the sweep and each point's thresholds, after loading every point's
/// scenario once (so bad keys and values are refused before anything runs).
fn plan(
    args: &SweepArgs,
    text: &str,
    source: &str,
    grid: &Grid,
) -> Result<(Vec<Run>, Vec<Thresholds>, Scenario), BadInput> {
    let total = grid.point_count().checked_mul(args.reps as usize);
    if total.is_none_or(|n| n > MAX_RUNS) {
        return Err(BadInput(format!(
            "{} points x {} reps is more than the {MAX_RUNS} runs a sweep takes: sweep fewer \
             values or reps",
            grid.point_count(),
            args.reps
        )));
    }
    let (mut runs, mut thresholds, mut first) = (Vec::new(), Vec::new(), None);
    for p in grid.points() {
        let point = grid.overrides(&p);
        let overrides = [args.set.clone(), point.clone()].concat();
        let scenario = Scenario::from_str(text, source, &overrides)
            .map_err(|e| BadInput(format!("point {} ({}): {e}", p.index, point.join(", "))))?;
        thresholds.push(
            Thresholds::for_scenario(&scenario, args.converged_below, args.diverged_above)
                .map_err(BadInput)?,
        );
        for rep in 0..args.reps {
            let seed = run::rep_seed(scenario.spec.seed, rep);
            runs.push(Run {
                point: p.index,
                rep,
                seed,
                overrides: [overrides.clone(), vec![format!("seed={seed}")]].concat(),
            });
        }
        first.get_or_insert(scenario);
    }
    let first = first.ok_or_else(|| BadInput("the grid has no points".into()))?;
    Ok((runs, thresholds, first))
}

fn sweep(args: SweepArgs) -> anyhow::Result<()> {
    let source = args.scenario.display().to_string();
    let text = std::fs::read_to_string(&args.scenario)
        .map_err(|e| BadInput(format!("{source}: cannot read the scenario: {e}")))?;
    let grid = Grid::new(args.grid.clone(), &args.set).map_err(BadInput)?;
    let (runs, thresholds, first) = plan(&args, &text, &source, &grid)?;
    for w in first.warnings() {
        eprintln!("coop sweep: WARNING: {w}");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create the output directory {}", args.out.display()))?;
    let jobs = match (args.runtime, args.jobs) {
        (true, _) => 1,
        (false, Some(j)) => j as usize,
        (false, None) => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let mut progress = Progress::new(runs.len());
    let outcomes = if args.runtime {
        run::execute(&runs, jobs, &mut progress, |r| {
            run::launched(&args.scenario, &args.out, r)
        })?
    } else {
        run::execute(&runs, jobs, &mut progress, |r| {
            run::in_process(&text, &source, r)
        })?
    };
    let wall = progress.elapsed().as_secs_f64();
    let points: Vec<PointResult> = grid
        .points()
        .into_iter()
        .zip(thresholds)
        .map(|(p, t)| PointResult::new(p, t, &runs, &outcomes))
        .collect();

    emit(&report::table(&grid, &points, args.reps))?;
    let info = SweepInfo {
        scenario: &first.spec.name,
        source: &source,
        mode: if args.runtime {
            "runtime"
        } else {
            "in_process"
        },
        set: &args.set,
        grid: &grid,
        reps: args.reps,
    };
    let write = |file: &str, content: String| {
        let path = args.out.join(file);
        std::fs::write(&path, content).with_context(|| format!("cannot write {}", path.display()))
    };
    write("sweep.csv", report::csv(&grid, &points))?;
    write("sweep.json", report::json(&info, &points)?)?;
    let figures = plots::write_all(&first.spec.name, &grid, &points, args.reps, &args.out)?;
    emit(&format!(
        "swept {} points x {} rep(s) = {} runs, in {wall:.2} s wall for the runs with {jobs} job(s): \
         {:.1} points/min, {:.1} runs/min\n\
         wrote into {}: sweep.csv, sweep.json and {} plots ({})\n",
        points.len(),
        args.reps,
        runs.len(),
        points.len() as f64 * 60.0 / wall.max(1e-9),
        runs.len() as f64 * 60.0 / wall.max(1e-9),
        args.out.display(),
        figures.len(),
        figures
            .first()
            .map_or_else(String::new, |(f, (w, h))| format!("{f} {w}x{h}, ...")),
    ))
}
