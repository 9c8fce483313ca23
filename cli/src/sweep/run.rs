//! Executing the runs of a sweep (every point times every rep): in-process in the
//! virtual-time simulator, several at once, or as real `coop launch` runs one at a time.

use super::metrics::RunMetrics;
use super::progress::Progress;
use super::BadInput;
use anyhow::Context;
use common::metrics::RunSummary;
use common::scenario::Scenario;
use common::sim::{self, NoObserver, SimError};
use runtime::process::report::{Ended, ProcessReport};
use runtime::record::ProcessRole;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// One run: a point's overrides plus the rep's seed.
#[derive(Clone, Debug)]
pub struct Run {
    /// Index of the point.
    pub point: usize,
    /// Rep index, from 0.
    pub rep: u32,
    /// The scenario seed of this rep ([`rep_seed`]).
    pub seed: u64,
    /// `--set` assignments, then the point's grid values, then `seed=<seed>`.
    pub overrides: Vec<String>,
}

/// Seed of rep `rep` of a point whose scenario seed is `base`: rep 0 runs the scenario's
/// own seed (so it is the run `coop sim --set ...` gives), rep r > 0 a seed derived from
/// `base` and `r` ([`common::seed::derive`]), cut to 63 bits to fit a TOML integer.
pub fn rep_seed(base: u64, rep: u32) -> u64 {
    if rep == 0 {
        base
    } else {
        common::seed::derive(base, rep, b"sweep_rep") >> 1
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// To the horizon, with its figures.
    Finished(RunMetrics),
    /// The simulator stopped on a non-finite state (`SimError::Diverged`), or, in a
    /// launch, an agent's report says it diverged.
    Diverged {
        /// The node whose state went non-finite.
        node: u32,
        /// Scenario time it happened, s.
        t_s: f64,
    },
}

/// Runs `run` in-process on the scenario `text` read from `source`.
pub fn in_process(text: &str, source: &str, run: &Run) -> anyhow::Result<Outcome> {
    let scenario = Scenario::from_str(text, source, &run.overrides)
        .map_err(|e| BadInput(format!("point {}: {e}", run.point)))?;
    match sim::run_report(&scenario, &mut NoObserver) {
        Ok(r) => Ok(Outcome::Finished(RunMetrics::new(
            &r.summary,
            Some(&r.network),
        ))),
        Err(SimError::Diverged(d)) => Ok(Outcome::Diverged {
            node: d.node,
            t_s: d.t,
        }),
        Err(SimError::Scenario(e)) => Err(BadInput(format!("point {}: {e}", run.point)).into()),
        // Sweeps run the sampled NLSR, which has no fixed point to miss.
        Err(e @ (SimError::Nlsr(_) | SimError::NlsrRefused(_))) => Err(e.into()),
    }
}

/// Directory of a run under the sweep's output directory, for `--runtime`.
pub fn run_dir(out: &Path, run: &Run) -> PathBuf {
    out.join("runs")
        .join(format!("p{:03}-r{}", run.point, run.rep))
}

/// Runs `run` as a real launch: `coop launch SCENARIO --set ... --out DIR` of this
/// executable, its output into `DIR/launch.log`, and reads the summary it writes
/// (`DIR/summary.json`). A launch that fails is an error naming its log.
pub fn launched(scenario: &Path, out: &Path, run: &Run) -> anyhow::Result<Outcome> {
    let dir = run_dir(out, run);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    // What a launch of an earlier sweep into this directory left is not this run's.
    let _ = std::fs::remove_file(dir.join("summary.json"));
    let log_path = dir.join("launch.log");
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("cannot create {}", log_path.display()))?;
    let exe = std::env::current_exe().context("cannot find the coop executable")?;
    let mut cmd = Command::new(&exe);
    cmd.arg("launch").arg(scenario).arg("--out").arg(&dir);
    for o in &run.overrides {
        cmd.args(["--set", o]);
    }
    let status = cmd
        .stdin(Stdio::null())
        .stdout(
            log.try_clone()
                .with_context(|| format!("cannot share {}", log_path.display()))?,
        )
        .stderr(log)
        .status()
        .with_context(|| format!("cannot start {} launch", exe.display()))?;
    let failed = || {
        let text = std::fs::read_to_string(&log_path).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(5).collect();
        anyhow::anyhow!(
            "point {} rep {}: coop launch ended with {status} (log {}):\n{}",
            run.point,
            run.rep,
            log_path.display(),
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        )
    };
    // A launch in which an agent diverged fails, but writes its summary first.
    let path = dir.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Err(failed());
    };
    let summary: RunSummary =
        serde_json::from_str(&text).with_context(|| format!("cannot parse {}", path.display()))?;
    // An agent that diverged stopped at its last finite state, so its figures can look
    // settled: its report says how it ended, and the run is diverged as in the simulator.
    for a in &summary.agents {
        let report = ProcessReport::read(&dir, ProcessRole::Agent, a.node)?;
        if report.ended == Ended::Diverged {
            return Ok(Outcome::Diverged {
                node: a.node,
                t_s: report.t_end_s,
            });
        }
    }
    if !status.success() {
        return Err(failed());
    }
    Ok(Outcome::Finished(RunMetrics::new(&summary, None)))
}

/// Runs every run of `runs` with `exec` on `jobs` threads (each takes the next run not
/// started), showing `progress`. The outcomes come back in the order of `runs` whatever
/// the order they finished in. The first error stops the runs not yet started and is
/// returned (the one of the earliest run among those that failed).
pub fn execute<F>(
    runs: &[Run],
    jobs: usize,
    progress: &mut Progress,
    exec: F,
) -> anyhow::Result<Vec<Outcome>>
where
    F: Fn(&Run) -> anyhow::Result<Outcome> + Sync,
{
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let mut results: Vec<Option<anyhow::Result<Outcome>>> = runs.iter().map(|_| None).collect();
    let mut done = 0;
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel();
        for _ in 0..jobs.clamp(1, runs.len().max(1)) {
            let tx = tx.clone();
            let (next, stop, exec) = (&next, &stop, &exec);
            scope.spawn(move || loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= runs.len() || stop.load(Ordering::Relaxed) {
                    break;
                }
                let r = exec(&runs[i]);
                if r.is_err() {
                    stop.store(true, Ordering::Relaxed);
                }
                if tx.send((i, r)).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        progress.update(0);
        loop {
            match rx.recv_timeout(Duration::from_millis(250)) {
                Ok((i, r)) => {
                    results[i] = Some(r);
                    done += 1;
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            progress.update(done);
        }
    });
    progress.finish(done);
    let mut outcomes = Vec::with_capacity(runs.len());
    for r in results.into_iter().flatten() {
        outcomes.push(r?);
    }
    anyhow::ensure!(
        outcomes.len() == runs.len(),
        "{} of {} runs did not finish",
        runs.len() - outcomes.len(),
        runs.len()
    );
    Ok(outcomes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rep_seeds_are_the_base_then_distinct_toml_integers() {
        assert_eq!(rep_seed(7, 0), 7);
        let seeds: Vec<u64> = (0..50).map(|r| rep_seed(7, r)).collect();
        for (i, s) in seeds.iter().enumerate() {
            assert!(*s <= i64::MAX as u64);
            assert!(!seeds[..i].contains(s), "rep {i} repeats a seed");
        }
        assert_eq!(rep_seed(7, 3), rep_seed(7, 3));
        assert_ne!(rep_seed(7, 3), rep_seed(8, 3));
    }

    #[test]
    fn outcomes_come_back_in_run_order_and_errors_stop_the_rest() {
        let runs: Vec<Run> = (0..20)
            .map(|point| Run {
                point,
                rep: 0,
                seed: 0,
                overrides: vec![],
            })
            .collect();
        let metrics = |x: f64| RunMetrics {
            tracking_rms_tail: x,
            tracking_max_tail: x,
            sync_rms_tail: x,
            u_max: x,
            delivered_fraction: None,
            dropped_fraction: None,
        };
        let out = execute(&runs, 3, &mut Progress::new(runs.len()), |r| {
            std::thread::sleep(Duration::from_millis((20 - r.point as u64) % 7));
            Ok(Outcome::Finished(metrics(r.point as f64)))
        })
        .unwrap();
        let got: Vec<Outcome> = (0..20)
            .map(|p| Outcome::Finished(metrics(p as f64)))
            .collect();
        assert_eq!(out, got);
        let err = execute(&runs, 2, &mut Progress::new(runs.len()), |r| {
            anyhow::ensure!(r.point != 4, "point four");
            Ok(Outcome::Finished(metrics(0.0)))
        })
        .unwrap_err();
        assert!(err.to_string().contains("point four"), "{err}");
    }
}
