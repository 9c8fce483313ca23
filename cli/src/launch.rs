//! `coop launch SCENARIO`: spawns the leader and one agent process per node, streams their
//! output with a node prefix, shows a live status line (`status_line`), forwards
//! SIGINT/SIGTERM, notices a child that dies (and says which, with its exit status), stops
//! everything at the end and prints the run summary from the processes' reports.

use crate::status_line::{Run, StatusLine};
use crate::EXIT_BAD_INPUT;
use anyhow::Context;
use common::metrics::RunSummary;
use common::scenario::Scenario;
use runtime::process::{Ended, ProcessReport, EXIT_DIVERGED};
use runtime::transport::session::TransportConfig;
use std::io::{BufRead, BufReader};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Arguments of `coop launch`.
#[derive(clap::Args)]
pub struct LaunchArgs {
    /// Scenario TOML file.
    scenario: PathBuf,
    /// Run length, s (overrides `time.duration_s`).
    #[arg(long)]
    duration: Option<f64>,
    /// Run directory for MCAP logs and reports (default `runs/<scenario>-<unix time>`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Override a scenario field in every process (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write the summary as JSON (the `coop sim --summary-json` contract).
    #[arg(long, value_name = "PATH")]
    summary_json: Option<PathBuf>,
    /// Where the `agent` and `leader` binaries are (default: next to `coop`).
    #[arg(long, value_name = "DIR")]
    bin_dir: Option<PathBuf>,
    /// A Zenoh JSON5 config for every process instead of the embedded loopback default.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Time from "every follower is alive" to scenario t = 0, ms (at most a day; default
    /// 500 plus 40 per follower): long enough for the start announcement and the initial
    /// states to reach every process; longer to attach a viewer before the run starts.
    #[arg(long, value_name = "MS",
          value_parser = clap::value_parser!(u64).range(0..=runtime::transport::start::MAX_START_DELAY_MS))]
    start_delay_ms: Option<u64>,
    /// Extra flags passed to every agent and the leader (e.g. `--rt-priority=0`).
    #[arg(long = "process-arg", value_name = "ARG", allow_hyphen_values = true)]
    process_args: Vec<String>,
    /// `never`, or `on-failure[:N]`: start a child that dies (non-zero exit or a signal)
    /// again, at most N times (default 3), after a back-off of 0.5 s doubling up to 8 s;
    /// it rejoins the run under way and writes a new MCAP file with the same run id.
    #[arg(long, default_value = "never", value_parser = parse_restart)]
    restart: Restart,
    /// Seconds between two status lines (default 0.5 on a terminal, redrawn in place, and
    /// 10 otherwise); 0 turns the status line off.
    #[arg(long, value_name = "S", value_parser = parse_interval)]
    status_interval: Option<f64>,
    /// The processes log warnings and errors only (`RUST_LOG=warn` for them).
    #[arg(short, long, conflicts_with = "verbose")]
    quiet: bool,
    /// The processes log coop's debug lines too (the real-time setup among them).
    #[arg(short, long)]
    verbose: bool,
    /// Serve the run live to the Foxglove app over its WebSocket protocol, on ADDR:PORT
    /// (default 127.0.0.1:8765): states, control steps and loop statistics, named and typed
    /// as in the MCAP files (README, "Foxglove live").
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1,
          default_missing_value = crate::foxglove::DEFAULT_ADDR)]
    foxglove: Option<String>,
}

/// When the launcher starts a dead child again.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Restart {
    /// A dead child stops the run.
    Never,
    /// A child that fails is started again, at most `max` times.
    OnFailure { max: u32 },
}

fn parse_restart(s: &str) -> Result<Restart, String> {
    match s.split_once(':') {
        None if s == "never" => Ok(Restart::Never),
        None if s == "on-failure" => Ok(Restart::OnFailure { max: 3 }),
        Some(("on-failure", n)) => n
            .parse()
            .map(|max| Restart::OnFailure { max })
            .map_err(|_| format!("on-failure:N wants a whole number N, got {n:?}")),
        _ => Err(format!(
            "expected never, on-failure or on-failure:N, got {s:?}"
        )),
    }
}

fn parse_interval(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=3600.0).contains(&v) => Ok(v),
        _ => Err(format!("expected seconds between 0 and 3600, got {s:?}")),
    }
}

/// The back-off before restart number `k` (1, 2, ...): 0.5 s doubling, at most 8 s.
fn backoff(k: u32) -> Duration {
    Duration::from_millis(500 << (k.saturating_sub(1)).min(4))
}

/// A spawned process, its label, and how to start it again.
struct Proc {
    label: String,
    bin: PathBuf,
    args: Vec<String>,
    /// `RUST_LOG` for it (`None`: inherited, else the processes' default).
    log: Option<String>,
    child: Child,
    status: Option<ExitStatus>,
    /// Restarts so far, and when the pending one is due.
    restarts: u32,
    restart_at: Option<Instant>,
}

/// "exit status 1", "signal 9 (SIGKILL)".
fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(s)) => {
            let name = match s {
                libc::SIGKILL => " (SIGKILL)",
                libc::SIGTERM => " (SIGTERM)",
                libc::SIGINT => " (SIGINT)",
                libc::SIGSEGV => " (SIGSEGV)",
                libc::SIGABRT => " (SIGABRT)",
                _ => "",
            };
            format!("signal {s}{name}")
        }
        _ => "unknown status".into(),
    }
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on a pid we spawned and have not reaped.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

/// Copies a child's stream line by line to ours with a prefix (on a terminal, over the
/// status line, which is redrawn at its next refresh).
fn stream(label: String, pipe: impl std::io::Read + Send + 'static, to_stderr: bool) {
    use std::io::IsTerminal;
    let clear = if to_stderr {
        std::io::stderr().is_terminal()
    } else {
        std::io::stdout().is_terminal()
    };
    let clear = if clear {
        crate::status_line::CLEAR_LINE
    } else {
        ""
    };
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            if to_stderr {
                eprintln!("{clear}[{label}] {line}");
            } else {
                println!("{clear}[{label}] {line}");
            }
        }
    });
}

fn start_child(
    label: &str,
    bin: &Path,
    args: &[String],
    log: Option<&str>,
) -> anyhow::Result<Child> {
    let mut cmd = Command::new(bin);
    if let Some(filter) = log {
        cmd.env("RUST_LOG", filter);
    }
    // A process group of its own: a terminal's Ctrl-C (SIGINT to its foreground group)
    // reaches the launcher alone, which stops the children in order. Sent to both, a
    // child took the launcher's SIGTERM for a second signal and exited at once, without
    // its report.
    cmd.process_group(0);
    let launcher = std::process::id() as libc::pid_t;
    // SAFETY: between fork and exec the closure makes only async-signal-safe system calls
    // (prctl, getppid) and allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            // SIGTERM when the launcher ends without stopping it (killed, crashed): no
            // orphan runs its real-time loop on. If the launcher ended before this call,
            // it never comes: give up the start instead.
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != launcher {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
    let mut child = cmd
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {label} ({})", bin.display()))?;
    stream(label.to_owned(), child.stdout.take().expect("piped"), false);
    stream(label.to_owned(), child.stderr.take().expect("piped"), true);
    Ok(child)
}

fn spawn(label: &str, bin: &Path, args: &[String], log: Option<&str>) -> anyhow::Result<Proc> {
    Ok(Proc {
        label: label.to_owned(),
        bin: bin.to_path_buf(),
        args: args.to_vec(),
        log: log.map(str::to_owned),
        child: start_child(label, bin, args, log)?,
        status: None,
        restarts: 0,
        restart_at: None,
    })
}

/// Runs the command.
pub fn run(args: LaunchArgs) -> ExitCode {
    let mut set = args.set.clone();
    if let Some(d) = args.duration {
        set.push(format!("time.duration_s={d}"));
    }
    let scenario = match runtime::process::args::load_runnable(&args.scenario, &set) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("coop launch: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    for w in scenario.warnings() {
        eprintln!("coop launch: WARNING: {w}");
    }
    match launch(&args, &scenario, &set) {
        Ok((summary, diverged)) => {
            print!("{}", summary.table());
            for (node, t) in &diverged {
                eprintln!(
                    "coop launch: agent {node} DIVERGED at t = {t:.4} s (a state not finite \
                     or beyond 1e150; its figures above are those of its last state before)"
                );
            }
            if diverged.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            }
        }
        Err(e) => {
            eprintln!("coop launch: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// How long a child has after SIGTERM before the launcher kills it (SIGKILL).
const GRACE: Duration = Duration::from_secs(5);

/// A launch's summary and its agents that diverged, `(node, t_s)`.
type Launched = (RunSummary, Vec<(u32, f64)>);

fn launch(args: &LaunchArgs, scenario: &Scenario, set: &[String]) -> anyhow::Result<Launched> {
    // Signals received: the first stops every child (SIGTERM, then SIGKILL after GRACE),
    // a second one kills them at once. A terminal's hangup too: the children, in groups of
    // their own, do not get it.
    let signals = Arc::new(AtomicUsize::new(0));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        let count = Arc::clone(&signals);
        // SAFETY: the handler only increments an atomic, which is async-signal-safe.
        unsafe {
            signal_hook::low_level::register(sig, move || {
                count.fetch_add(1, Ordering::SeqCst);
            })
        }?;
    }
    let bin_dir = match &args.bin_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()?
            .parent()
            .context("coop has no parent directory")?
            .to_path_buf(),
    };
    let out = args.out.clone().unwrap_or_else(|| {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        PathBuf::from("runs").join(format!("{}-{secs}", scenario.spec.name))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;

    let mut common: Vec<String> = vec!["--scenario".into(), args.scenario.display().to_string()];
    for s in set {
        common.extend(["--set".into(), s.clone()]);
    }
    common.extend(["--out".into(), out.display().to_string()]);
    // One id for every process of the run and every restart of one, in their MCAP files.
    let run_id = format!(
        "{}-{:x}",
        scenario.spec.name,
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    );
    common.extend(["--run-id".into(), run_id]);
    common.extend(args.process_args.iter().cloned());
    // The status line's session joins as the agents do.
    let (leader_net, agent_net, observer_net) = match &args.zenoh_config {
        Some(f) => {
            let flag = vec!["--zenoh-config".to_string(), f.display().to_string()];
            (flag.clone(), flag, TransportConfig::File(f.clone()))
        }
        None => {
            let ep = runtime::transport::session::free_loopback_endpoint()?;
            let observer = TransportConfig::Embedded {
                listen: vec![],
                connect: vec![ep.clone()],
            };
            (
                vec!["--listen".into(), ep.clone()],
                vec!["--connect".into(), ep],
                observer,
            )
        }
    };
    println!(
        "coop launch: {} with {} agents, logs in {}",
        scenario.spec.name,
        scenario.spec.graph.nodes,
        out.display()
    );
    // Before the processes start, so that it sees the run from its first sample.
    let foxglove = match &args.foxglove {
        Some(addr) => {
            let live = crate::foxglove::FoxgloveLive::start(addr, &observer_net, scenario)?;
            println!(
                "coop launch: Foxglove live on {} (Foxglove app: Open connection)",
                live.url()
            );
            Some(live)
        }
        None => None,
    };
    // Scenario t = 0 comes this long after every follower is alive: enough for the
    // announcement and the initial states to reach all of them even when many processes
    // start at once on few cores (on 2 cores, the five agents of ch5 have their loops set
    // up within 130 ms of the leader seeing them all; each launch of the tests waits this).
    let delay_ms = args
        .start_delay_ms
        .unwrap_or(500 + 40 * scenario.spec.graph.nodes as u64);
    let leader_args = vec!["--start-delay-ms".to_string(), delay_ms.to_string()];
    let log = if args.quiet {
        Some("warn".to_owned())
    } else if args.verbose {
        Some(runtime::process::DEFAULT_LOG_FILTER.replace("=info", "=debug"))
    } else {
        None
    };
    let log = log.as_deref();
    let mut procs = vec![spawn(
        "leader",
        &bin_dir.join("leader"),
        &[common.clone(), leader_net, leader_args].concat(),
        log,
    )?];
    for i in 1..=scenario.spec.graph.nodes {
        let node = vec!["--node".to_string(), i.to_string()];
        procs.push(spawn(
            &format!("agent {i}"),
            &bin_dir.join("agent"),
            &[common.clone(), agent_net.clone(), node].concat(),
            log,
        )?);
    }

    let status = match args.status_interval {
        Some(s) if s <= 0.0 => None,
        interval => {
            let key = runtime::transport::keys::Scenario::new(&scenario.spec.name)?;
            let run = Run {
                key: &key,
                duration_s: scenario.spec.time.duration_s,
                processes: procs.len(),
            };
            let interval = interval.map(Duration::from_secs_f64);
            StatusLine::start(&observer_net, run, interval)
                .inspect_err(|e| eprintln!("coop launch: no status line: {e}"))
                .ok()
        }
    };
    let failure = supervise(&mut procs, &signals, args.restart);
    if let Some(s) = status {
        s.finish();
    }
    if let Some(live) = foxglove {
        live.stop("coop launch");
    }
    for p in procs.iter().filter(|p| p.restarts > 0) {
        println!(
            "coop launch: {} was restarted {} time(s)",
            p.label, p.restarts
        );
    }
    if let Some(msg) = failure {
        anyhow::bail!("{msg}");
    }
    if signals.load(Ordering::Relaxed) > 0 {
        println!("coop launch: stopped by signal; every process ended cleanly");
    }
    collect_summary(scenario, &out, args.summary_json.as_deref())
}

/// Waits for every process. A process that ends with a failure is started again if
/// `restart` allows (after its back-off); otherwise it, or a signal to the launcher, stops
/// the others: SIGTERM, then SIGKILL after [`GRACE`] (or at once on a second signal). A
/// child that had to be killed is a failure too. Returns what went wrong.
fn supervise(procs: &mut [Proc], signals: &AtomicUsize, restart: Restart) -> Option<String> {
    let mut failure: Option<String> = None;
    let mut terminating: Option<Instant> = None;
    let mut killed = false;
    loop {
        for p in procs.iter_mut() {
            if p.restart_at.is_some_and(|at| Instant::now() >= at) && terminating.is_none() {
                p.restart_at = None;
                match start_child(&p.label, &p.bin, &p.args, p.log.as_deref()) {
                    Ok(child) => {
                        p.child = child;
                        p.status = None;
                    }
                    Err(e) => {
                        failure.get_or_insert(format!("{e:#}"));
                    }
                }
            }
        }
        for p in procs.iter_mut().filter(|p| p.status.is_none()) {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
                // Once we are stopping everyone, an exit is expected, not a failure; a
                // divergence ends the agent as designed (reported at the end).
                let diverged = st.code() == Some(i32::from(EXIT_DIVERGED));
                if st.success() || diverged || failure.is_some() || terminating.is_some() {
                    continue;
                }
                let died = format!("{} died with {}", p.label, describe(&st));
                // Bad input (a scenario or argument it refused) fails again every time.
                let bad_input = st.code() == Some(i32::from(EXIT_BAD_INPUT));
                match restart {
                    Restart::OnFailure { max } if p.restarts < max && !bad_input => {
                        p.restarts += 1;
                        let wait = backoff(p.restarts);
                        eprintln!(
                            "coop launch: {died}; restarting it ({} of {max}) in {:.1} s",
                            p.restarts,
                            wait.as_secs_f64()
                        );
                        p.restart_at = Some(Instant::now() + wait);
                    }
                    _ => {
                        eprintln!("coop launch: {died}; stopping the others");
                        failure = Some(died);
                    }
                }
            }
        }
        // A pending restart is given up once the run is being stopped.
        if failure.is_some() || terminating.is_some() {
            for p in procs.iter_mut() {
                p.restart_at = None;
            }
        }
        if procs
            .iter()
            .all(|p| p.status.is_some() && p.restart_at.is_none())
        {
            break;
        }
        let received = signals.load(Ordering::Relaxed);
        if (failure.is_some() || received > 0) && terminating.is_none() {
            for p in procs.iter().filter(|p| p.status.is_none()) {
                signal(&p.child, libc::SIGTERM);
            }
            terminating = Some(Instant::now());
        }
        let why = if received > 1 {
            Some("a second signal came")
        } else if terminating.is_some_and(|t| t.elapsed() > GRACE) {
            Some("it did not stop within the grace period (5 s)")
        } else {
            None
        };
        if let (Some(why), false) = (why, killed) {
            let mut labels = Vec::new();
            for p in procs.iter_mut().filter(|p| p.status.is_none()) {
                eprintln!("coop launch: killing {} (SIGKILL): {why}", p.label);
                signal(&p.child, libc::SIGKILL);
                labels.push(p.label.clone());
            }
            failure.get_or_insert(format!("killed {} ({why})", labels.join(", ")));
            killed = true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    for p in procs.iter() {
        let st = p.status.as_ref().expect("all ended");
        if failure.is_some() {
            eprintln!("coop launch: {} ended with {}", p.label, describe(st));
        }
    }
    failure
}

/// The run summary from the agents' reports, and the agents whose reports say they
/// diverged, with when.
fn collect_summary(
    scenario: &Scenario,
    out: &Path,
    json: Option<&Path>,
) -> anyhow::Result<Launched> {
    let mut agents = Vec::new();
    let mut diverged = Vec::new();
    for i in 1..=scenario.spec.graph.nodes as u32 {
        let report = ProcessReport::read(out, runtime::record::ProcessRole::Agent, i)?;
        if report.ended == Ended::Diverged {
            diverged.push((i, report.t_end_s));
        }
        agents.push(
            report
                .summary
                .with_context(|| format!("agent {i}'s report has no summary"))?,
        );
    }
    let summary = RunSummary {
        scenario: scenario.spec.name.clone(),
        duration_s: scenario.spec.time.duration_s,
        agents,
    };
    let text = serde_json::to_string_pretty(&summary)?;
    std::fs::write(out.join("summary.json"), &text)?;
    if let Some(p) = json {
        std::fs::write(p, &text).with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok((summary, diverged))
}
