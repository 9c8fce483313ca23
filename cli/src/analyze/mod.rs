//! `coop analyze`: reads the MCAP files of a run (one per process, or the simulator's
//! single file), merges them on scenario time and reports tracking, synchronisation,
//! control effort, network and loop figures as tables, `summary.json`, a CSV time series
//! and PNG figures; `--compare A B` sets two runs side by side. See `cli/ANALYZE.md`.

mod compare;
mod figures;
pub(crate) mod load;
mod network;
pub(crate) mod plots;
mod report;
mod series;

use crate::EXIT_BAD_INPUT;
use anyhow::Context;
use figures::{SettleRule, Window};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Prints `text` to stdout; a closed pipe (`coop analyze ... | head`) is not an error.
pub(crate) fn emit(text: &str) -> anyhow::Result<()> {
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}

/// Arguments of `coop analyze`.
#[derive(clap::Args)]
pub struct AnalyzeArgs {
    /// Run directories (every `*.mcap` in them) or MCAP files, together one run.
    #[arg(value_name = "RUN_DIR|FILE", required_unless_present = "compare")]
    inputs: Vec<PathBuf>,
    /// Output directory [default: `<first input's directory>/analysis`, or
    /// `<A's directory>/compare` with `--compare`].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Also report figures over this window of scenario time, seconds (repeatable).
    #[arg(long = "window", value_name = "START:END")]
    windows: Vec<Window>,
    /// Fraction of the horizon the tail figures cover [default: the scenario's
    /// `metrics.tail_fraction`, 0.25 unless set].
    #[arg(long, value_name = "F")]
    tail_fraction: Option<f64>,
    /// Settling threshold on |x_i - x_0|, position units [default: --settle-fraction of the
    /// agent's peak].
    #[arg(long, value_name = "X")]
    settle_threshold: Option<f64>,
    /// Settling threshold as a fraction of each agent's peak |x_i - x_0|.
    #[arg(long, value_name = "F", default_value_t = 0.02)]
    settle_fraction: f64,
    /// Compare two runs (directories or files): overlaid tracking errors, side-by-side table.
    #[arg(long, num_args = 2, value_names = ["A", "B"], conflicts_with = "inputs")]
    compare: Vec<PathBuf>,
    /// Skip the PNG figures.
    #[arg(long)]
    no_plots: bool,
}

/// A problem with the command line or the inputs (exit status 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

/// Runs the command.
pub fn run(args: AnalyzeArgs) -> ExitCode {
    match analyze(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coop analyze: {e:#}");
            // Every file that cannot be read (missing, not MCAP, cut before its first
            // records) is the user's input, like bad options.
            let bad = e.downcast_ref::<BadInput>().is_some()
                || e.downcast_ref::<load::LoadError>().is_some();
            if bad {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

fn options(args: &AnalyzeArgs) -> anyhow::Result<report::Options> {
    let bad = |m: String| anyhow::Error::new(BadInput(m));
    if let Some(f) = args.tail_fraction {
        // Written so that NaN fails.
        if !(f > 0.0 && f <= 1.0) {
            return Err(bad(format!("--tail-fraction must be in (0, 1] (got {f})")));
        }
    }
    let settle = match args.settle_threshold {
        Some(x) if x > 0.0 && x.is_finite() => SettleRule::Absolute(x),
        Some(x) => {
            return Err(bad(format!(
                "--settle-threshold must be a positive number (got {x})"
            )))
        }
        None if args.settle_fraction > 0.0 && args.settle_fraction < 1.0 => {
            SettleRule::FractionOfPeak(args.settle_fraction)
        }
        None => {
            return Err(bad(format!(
                "--settle-fraction must be in (0, 1) (got {})",
                args.settle_fraction
            )))
        }
    };
    Ok(report::Options {
        tail_fraction: args.tail_fraction,
        windows: args.windows.clone(),
        settle,
    })
}

/// The directory an input lives in (itself for a directory).
fn home(input: &Path) -> PathBuf {
    if input.is_dir() {
        input.to_path_buf()
    } else {
        input
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
    }
}

fn create_out(out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create the output directory {}", out.display()))
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(value)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

fn analyze(args: &AnalyzeArgs) -> anyhow::Result<()> {
    let opts = options(args)?;
    if let [a, b] = args.compare.as_slice() {
        return compare_runs(a, b, args, &opts);
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| home(&args.inputs[0]).join("analysis"));
    let analysis = report::analyse(load::load(&args.inputs)?, &opts);
    emit(&report::tables(&analysis))?;
    create_out(&out)?;
    write_json(&out.join("summary.json"), &analysis.summary)?;
    let csv = out.join("timeseries.csv");
    report::write_csv(&analysis, &csv).with_context(|| format!("writing {}", csv.display()))?;
    let mut written = vec!["summary.json".to_owned(), "timeseries.csv".to_owned()];
    if !args.no_plots {
        for (file, (w, h)) in plots::write_all(&analysis, &out)? {
            written.push(format!("{file} ({w}x{h})"));
        }
    }
    emit(&format!(
        "wrote into {}: {}\n",
        out.display(),
        written.join(", ")
    ))
}

fn compare_runs(
    a: &Path,
    b: &Path,
    args: &AnalyzeArgs,
    opts: &report::Options,
) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| home(a).join("compare"));
    let ra = report::analyse(load::load(&[a.to_path_buf()])?, opts);
    let rb = report::analyse(load::load(&[b.to_path_buf()])?, opts);
    for (tag, r) in [("A", &ra), ("B", &rb)] {
        if !r.summary.complete {
            emit(&format!(
                "{tag} is INCOMPLETE: analysed horizon {:.3} s of {} s\n",
                r.summary.run.duration_s, r.summary.scenario_duration_s
            ))?;
        }
        if !r.summary.missing_nodes.is_empty() {
            emit(&format!(
                "{tag} is MISSING follower(s) {:?} of its scenario: no control step in its \
                 files\n",
                r.summary.missing_nodes
            ))?;
        }
    }
    let c = compare::compare(&ra, &rb);
    emit(&compare::table(&c))?;
    create_out(&out)?;
    write_json(&out.join("compare.json"), &c)?;
    let mut written = vec!["compare.json".to_owned()];
    if !args.no_plots {
        let (w, h) = plots::write_compare(&ra, &rb, &out)?;
        written.push(format!("compare_tracking.png ({w}x{h})"));
    }
    emit(&format!(
        "wrote into {}: {}\n",
        out.display(),
        written.join(", ")
    ))
}
