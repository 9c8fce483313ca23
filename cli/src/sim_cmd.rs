//! `coop sim SCENARIO`: virtual-time run, summary table, optional JSON, CSV and MCAP
//! recording (the same file layout as the distributed processes, in scenario time).

use crate::EXIT_BAD_INPUT;
use common::node::inbox::FateEvent;
use common::sample::Sample;
use common::scenario::Scenario;
use common::sim::{self, SimObserver};
use common::telemetry::StepTelemetry;
use common::wire::NodeState;
use runtime::record::{
    scenario_time_ns, Clock, Direction, MessageSchema, ProcessRole, RecordHandle, Recorder,
    RecorderConfig, RecorderMeta, RxReport, StepSink,
};
use runtime::transport::keys;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

/// Name of the file `coop sim --record DIR` writes into `DIR`.
pub const SIM_RECORDING: &str = "sim.mcap";

/// Arguments of `coop sim`.
#[derive(clap::Args)]
pub struct SimArgs {
    /// Scenario TOML file.
    scenario: PathBuf,
    /// Override a scenario field, e.g. `--set controller.ip_filter=false` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write the summary as JSON to this file.
    #[arg(long, value_name = "PATH")]
    summary_json: Option<PathBuf>,
    /// Write the per-step time series as CSV to this file.
    #[arg(long, value_name = "PATH")]
    csv: Option<PathBuf>,
    /// Record the run as MCAP into `DIR/sim.mcap` (created with `DIR`): every control step
    /// and every published NodeState, log time = scenario time; read it with `coop analyze`.
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    /// How the neighbours' accelerations in the NLSR (5.8) are formed: `sampled` (the
    /// latest published ones, one period old, as the distributed runtime does) or
    /// `simultaneous` (the algebraic loop solved at every step by fixed-point iteration;
    /// PCH laws on perfect links only).
    #[arg(long, value_enum, default_value_t = Nlsr::Sampled)]
    nlsr: Nlsr,
}

/// `--nlsr` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Nlsr {
    /// One period old, as in the runtime.
    Sampled,
    /// Solved at every step.
    Simultaneous,
}

/// Writes one CSV row per node and step.
struct CsvObserver<W: Write> {
    out: W,
    error: Option<std::io::Error>,
}

impl<W: Write> CsvObserver<W> {
    fn new(mut out: W, dim: usize, state_len: usize) -> std::io::Result<Self> {
        let mut header = vec!["t".to_string(), "node".into()];
        for prefix in ["u", "e", "r", "tracking"] {
            header.extend((0..dim).map(|c| format!("{prefix}{c}")));
        }
        header.extend(["nn_norm_0".into(), "nn_norm_1".into(), "indicator".into()]);
        header.extend((0..state_len).map(|c| format!("x{c}")));
        writeln!(out, "{}", header.join(","))?;
        Ok(CsvObserver { out, error: None })
    }
}

impl<W: Write> SimObserver for CsvObserver<W> {
    fn on_step(&mut self, tel: &StepTelemetry) {
        if self.error.is_some() {
            return;
        }
        let dim = tel.dim as usize;
        let mut row = format!("{},{}", tel.t, tel.node);
        for v in [&tel.u, &tel.e, &tel.r, &tel.tracking] {
            for x in &v[..dim] {
                row += &format!(",{x}");
            }
        }
        row += &format!(",{},{},{}", tel.nn_norms[0], tel.nn_norms[1], tel.indicator);
        for x in &tel.state[..tel.state_len as usize] {
            row += &format!(",{x}");
        }
        if let Err(e) = writeln!(self.out, "{row}") {
            self.error = Some(e);
        }
    }
}

/// Runs the command.
pub fn run(args: SimArgs) -> ExitCode {
    let scenario = match Scenario::load(&args.scenario, &args.set) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("coop sim: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    for w in scenario.warnings() {
        eprintln!("coop sim: WARNING: {w}");
    }
    match simulate(&scenario, &args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coop sim: {e:#}");
            // A scenario the simulator refuses is bad input, as one the loader refuses.
            match e.downcast_ref::<sim::SimError>() {
                Some(sim::SimError::Scenario(_) | sim::SimError::NlsrRefused(_)) => {
                    ExitCode::from(EXIT_BAD_INPUT)
                }
                _ => ExitCode::FAILURE,
            }
        }
    }
}

/// Writes every step, every published sample and every sample's fate into a
/// [`Recorder`] in scenario time: the ControlStep of each node and step on
/// `coop/<scenario>/<node>/control`, each NodeState as `Direction::Tx` on the sender's
/// state key, `log_time = publish_time =` [`scenario_time_ns`]`(t)`, and each fate the
/// receiving inbox decided (netem verdicts included) as an RxEvent on
/// `coop/<scenario>/<node>/rx_events` at the time it was decided, as the agents record
/// theirs.
struct McapObserver {
    sink: StepSink,
    handle: RecordHandle,
    /// State key of node `i` at index `i` (0 = leader), shared so a message allocates
    /// only its payload.
    state_topics: Vec<Arc<str>>,
    /// Wire size of a state sample, bytes (the shape never changes).
    sample_bytes: u32,
    /// Records the recorder refused (only when its writer thread died: the simulator's
    /// recorder blocks instead of dropping).
    refused: u64,
}

impl McapObserver {
    fn new(recorder: &Recorder, scenario: &Scenario) -> anyhow::Result<Self> {
        let name = keys::Scenario::new(&scenario.spec.name)?;
        let state_topics = (0..=scenario.spec.graph.nodes as u32)
            .map(|n| Arc::from(keys::state(&name, n)))
            .collect();
        Ok(McapObserver {
            sink: recorder.step_sink(),
            handle: recorder.handle(),
            state_topics,
            sample_bytes: scenario.family().sample_bytes() as u32,
            refused: 0,
        })
    }
}

impl SimObserver for McapObserver {
    fn on_step(&mut self, tel: &StepTelemetry) {
        if !self.sink.push(scenario_time_ns(tel.t), tel) {
            self.refused += 1;
        }
    }

    fn on_sample(&mut self, s: &Sample) {
        let Some(topic) = self.state_topics.get(s.node as usize) else {
            self.refused += 1;
            return;
        };
        let ns = scenario_time_ns(s.t);
        // Stamped with the file's clock, scenario time (the simulator's samples carry 0):
        // a viewer shows the message at its time, not in 1970.
        let stamped = Sample {
            stamp_ns: ns as i64,
            ..*s
        };
        let data = NodeState::from_sample(&stamped).encode();
        let topic = Arc::clone(topic);
        if !self.handle.message(
            Direction::Tx,
            topic,
            MessageSchema::NODE_STATE,
            ns,
            ns,
            data,
        ) {
            self.refused += 1;
        }
    }

    fn on_fate(&mut self, ev: &FateEvent) {
        let (report, reason) = RxReport::of_fate(ev, self.sample_bytes);
        if !self
            .sink
            .push_rx(scenario_time_ns(ev.at_s), &report, reason)
        {
            self.refused += 1;
        }
    }
}

/// Every observer the flags asked for; with none, each callback is two `None` checks.
struct Observers<W: Write> {
    csv: Option<CsvObserver<W>>,
    mcap: Option<McapObserver>,
}

impl<W: Write> SimObserver for Observers<W> {
    fn on_step(&mut self, tel: &StepTelemetry) {
        if let Some(c) = &mut self.csv {
            c.on_step(tel);
        }
        if let Some(m) = &mut self.mcap {
            m.on_step(tel);
        }
    }

    fn on_sample(&mut self, s: &Sample) {
        if let Some(m) = &mut self.mcap {
            m.on_sample(s);
        }
    }

    fn on_fate(&mut self, ev: &FateEvent) {
        if let Some(m) = &mut self.mcap {
            m.on_fate(ev);
        }
    }
}

/// Creates `dir` and a simulator recorder writing `dir/sim.mcap`.
fn create_recorder(dir: &Path, scenario: &Scenario) -> anyhow::Result<Recorder> {
    use anyhow::Context;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the record directory {}", dir.display()))?;
    let meta = RecorderMeta {
        role: ProcessRole::Sim,
        node: None,
        scenario_name: scenario.spec.name.clone(),
        scenario_toml: scenario.text.clone(),
        command_line: std::env::args().collect(),
        clock: Clock::Virtual,
        extra: Default::default(),
    };
    Ok(Recorder::create(
        dir.join(SIM_RECORDING),
        meta,
        RecorderConfig::simulator(),
    )?)
}

fn simulate(scenario: &Scenario, args: &SimArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    let started = std::time::Instant::now();
    // Every output is created before the run, so that a path that cannot be written fails
    // at once rather than after the whole simulation.
    let summary_file = match &args.summary_json {
        Some(path) => Some(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?,
        ),
        None => None,
    };
    let csv = match &args.csv {
        Some(path) => {
            let file = std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?;
            let f = scenario.family();
            Some(CsvObserver::new(
                std::io::BufWriter::new(file),
                f.dim(),
                f.state_len(),
            )?)
        }
        None => None,
    };
    let recorder = match &args.record {
        Some(dir) => Some(create_recorder(dir, scenario)?),
        None => None,
    };
    let mcap = match &recorder {
        Some(r) => Some(McapObserver::new(r, scenario)?),
        None => None,
    };
    let mut observers = Observers { csv, mcap };
    let mode = match args.nlsr {
        Nlsr::Sampled => sim::NlsrMode::Sampled,
        Nlsr::Simultaneous => sim::NlsrMode::Simultaneous,
    };
    let report = match sim::run_report_with(scenario, mode, &mut observers) {
        Ok(report) => report,
        Err(e) => {
            // No summary of a run that did not finish: not an empty file either.
            if let Some(path) = &args.summary_json {
                drop(summary_file);
                let _ = std::fs::remove_file(path);
            }
            return Err(e.into());
        }
    };
    let summary = &report.summary;
    if let (Some(c), Some(path)) = (&mut observers.csv, &args.csv) {
        if let Some(e) = c.error.take() {
            return Err(e).with_context(|| format!("writing {}", path.display()));
        }
        c.out
            .flush()
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(r) = recorder {
        let path = r.path().to_path_buf();
        let stats = r.close()?;
        let refused = observers.mcap.as_ref().map_or(0, |m| m.refused);
        let lost = refused + stats.loop_records_dropped + stats.messages_dropped;
        if lost > 0 {
            anyhow::bail!(
                "{}: {lost} records lost while recording (the recorder's writer stopped)",
                path.display()
            );
        }
        println!(
            "recorded {} steps and {} messages into {}",
            stats.loop_records_written,
            stats.messages_written,
            path.display()
        );
    }
    let wall = started.elapsed().as_secs_f64();
    print!("{}", summary.table());
    println!(
        "simulated {} s in {:.3} s wall ({:.0}x real time)",
        summary.duration_s,
        wall,
        summary.duration_s / wall
    );
    // The network's part only for runs that have one, so the JSON contract of a run
    // without impairment stays as it was.
    let impaired =
        scenario.spec.netem.is_some() || scenario.spec.robustness.link_timeout_s.is_some();
    if impaired {
        print!("{}", report.network.table());
    }
    if let Some(n) = &report.nlsr {
        println!(
            "simultaneous NLSR: {} steps solved, {:.1} fixed-point iterations per step on average, {} at most",
            n.steps, n.mean_iterations, n.max_iterations
        );
    }
    if let (Some(mut file), Some(path)) = (summary_file, &args.summary_json) {
        use std::io::Write;
        let json = if impaired || report.nlsr.is_some() {
            serde_json::to_string_pretty(&report)?
        } else {
            serde_json::to_string_pretty(summary)?
        };
        file.write_all(json.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
