//! The command line common to `agent` and `leader`.

use crate::process::report::HostReport;
use crate::record::MAX_EDGES;
use crate::record::{Clock, ProcessRole, Recorder, RecorderConfig, RecorderMeta};
use crate::rt::sample_age::MAX_NEIGHBOURS;
use crate::rt::sched::{CpuLatencyHold, Grant};
use crate::rt::sleep_policy::SleepPolicy;
use crate::rt::steal::{StealMonitor, StealStats};
use crate::rt::throttling::RtThrottling;
use crate::rt::LoopConfig;
use crate::transport::publisher::PublishOptions;
use crate::transport::session::TransportConfig;
use anyhow::Context;
use common::scenario::{Scenario, ScenarioError};
use std::path::PathBuf;
use std::time::Duration;
use zenoh::qos::CongestionControl;

/// Flags shared by both binaries (see the README's CLI reference for defaults).
#[derive(clap::Args, Debug, Clone)]
pub struct ProcessArgs {
    /// Scenario TOML file (the same file every process of the run uses).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Override a scenario field, e.g. `--set time.duration_s=5` (repeatable). Every
    /// process of a run must get the same overrides.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// A standard Zenoh JSON5 configuration (router, QUIC with TLS, several hosts), used unchanged;
    /// without it the embedded default is used: peer mode, loopback, no multicast scouting.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Embedded default: endpoint(s) to listen on (default `tcp/127.0.0.1:0`).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Embedded default: endpoint(s) of a known peer to connect to (e.g. the leader's).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Run directory: the MCAP log and the end-of-run report are written here.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// How the loop waits for each deadline: `sleep`, `sleep_then_spin:<ns>`, `spin`,
    /// `naive` (sleep one period after each step, drifting: a benchmark baseline).
    #[arg(long, default_value = "sleep_then_spin:50000")]
    pub sleep: SleepPolicy,
    /// SCHED_FIFO priority of the loop thread, 1 to 99 (0: do not ask). Refusal is
    /// reported, not fatal.
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(i32).range(0..=99))]
    pub rt_priority: i32,
    /// What a state put does when Zenoh's queue for a destination is full: `drop` it (the
    /// default: state is a latest-value signal, and a cut link then neither holds up the
    /// sender's other destinations nor leaves a backlog of old samples to drain; a dropped
    /// sample is a gap its receivers count as `missed` once a later one arrives) or `block`
    /// until there is room (the publisher thread waits; the loop never does, its hand-off
    /// queue refuses what does not fit, counted as `publish_dropped`).
    #[arg(long, value_enum, default_value_t = Congestion::Drop)]
    pub congestion: Congestion,
    /// Do not lock the process's memory (mlockall).
    #[arg(long)]
    pub no_mlock: bool,
    /// Keep every CPU out of idle states slower to leave than this many microseconds while
    /// the process runs (a PM QoS request on `/dev/cpu_dma_latency`, needs root), or `off`.
    /// 0 (the default) makes idle CPUs poll instead of halting: on a VM the host then need
    /// not wake a halted vCPU for each tick (BENCHMARKS.md "On-time loops").
    #[arg(long, default_value = "0", value_parser = parse_cpu_latency)]
    pub cpu_latency_us: CpuLatency,
    /// How long to wait for neighbours and for the start, s (0 to 86400).
    #[arg(long, default_value_t = 15.0, value_parser = parse_wait_timeout)]
    pub wait_timeout_s: f64,
    /// The run this process belongs to (`coop launch` gives every process, and every
    /// restart of one, the same id), recorded in the MCAP metadata as `extra.run_id`.
    #[arg(long, value_name = "ID")]
    pub run_id: Option<String>,
    /// Fault-injection test hooks (off by default).
    #[command(flatten)]
    pub faults: crate::process::faults::FaultArgs,
}

/// The scenario at `path` with `overrides`, as a process of this runtime (or the launcher
/// of them) loads it: [`Scenario::load`], then what a process can run (`check_runnable`).
pub fn load_runnable(
    path: &std::path::Path,
    overrides: &[String],
) -> Result<Scenario, ScenarioError> {
    let scenario = Scenario::load(path, overrides)?;
    check_runnable(&scenario)?;
    Ok(scenario)
}

/// Shortest control period a process runs, s: its loop keeps whole nanoseconds, and no
/// host wakes on time at a finer period.
pub const MIN_PERIOD_S: f64 = 1e-6;

/// Refuses, as bad input, a scenario that the simulator runs but the processes cannot: a
/// control period under [`MIN_PERIOD_S`], or a follower that hears more sources (its in-neighbours over every phase of the graph, and
/// the leader if pinned) than an agent keeps per-source figures for (its sample-age
/// histograms and the per-edge counts of its final `LoopStats`). Every binary checks it at
/// load, so such a run fails before any process starts rather than once it has.
fn check_runnable(scenario: &Scenario) -> Result<(), ScenarioError> {
    let bad = |field: &str, message: String| ScenarioError {
        file: scenario.source.clone(),
        line: None,
        field: field.into(),
        message,
    };
    let dt = scenario.spec.time.control_dt_s;
    if dt < MIN_PERIOD_S {
        return Err(bad(
            "time.control_dt_s",
            format!("{dt} s is shorter than the {MIN_PERIOD_S} s a process's loop can keep"),
        ));
    }
    let most = MAX_NEIGHBOURS.min(MAX_EDGES);
    let topology = scenario.topology();
    for i in 1..=scenario.spec.graph.nodes as u32 {
        let (edges, pin) = topology.in_edges(i);
        let sources = edges.len() + usize::from(pin.is_some());
        if sources > most {
            return Err(bad(
                "graph",
                format!(
                    "follower {i} hears {sources} sources (in-neighbours over every phase, and \
                     the leader if pinned); an agent process handles at most {most} (coop sim \
                     has no such limit)"
                ),
            ));
        }
    }
    Ok(())
}

/// The host conditions a process keeps while its loop runs ([`ProcessArgs::loop_host`]).
pub struct LoopHost {
    cpu_latency: Option<CpuLatencyHold>,
    steal: StealMonitor,
    rt_throttling: Option<RtThrottling>,
}

impl LoopHost {
    /// The host's steal time so far (the monitor's whole intervals).
    pub fn steal(&self) -> StealStats {
        self.steal.now()
    }

    /// Stops the steal monitor and drops the CPU-latency request; returns what the report
    /// carries: the steal time of the run, the request's bound (us) with its grant, and
    /// the real-time throttling read at the start.
    pub fn finish(self) -> HostReport {
        HostReport {
            steal: self.steal.stop(),
            cpu_latency: self.cpu_latency.map(|h| (h.max_us, h.grant)),
            rt_throttling: self.rt_throttling,
        }
    }
}

/// `--congestion` values: Zenoh's congestion control for state puts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Congestion {
    /// Drop a put that finds the queue full.
    Drop,
    /// Wait for room in the queue.
    Block,
}

/// The `--cpu-latency-us` setting: a bound in us, or no request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CpuLatency(pub Option<u32>);

/// Longest `--wait-timeout-s`, s: a day (deadlines are formed by adding it to clocks).
const MAX_WAIT_S: f64 = 86_400.0;

fn parse_wait_timeout(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if (0.0..=MAX_WAIT_S).contains(&v) => Ok(v),
        _ => Err(format!(
            "expected seconds from 0 to {MAX_WAIT_S}, got {s:?}"
        )),
    }
}

fn parse_cpu_latency(s: &str) -> Result<CpuLatency, String> {
    match s.trim() {
        "off" => Ok(CpuLatency(None)),
        v => v
            .parse()
            .map(|us| CpuLatency(Some(us)))
            .map_err(|_| format!("expected a whole number of microseconds or `off`, got {s:?}")),
    }
}

impl ProcessArgs {
    /// How the state publisher puts samples: the defaults, with `--congestion` and its
    /// thread one `SCHED_FIFO` level below the loop's (none when the loop asks for none,
    /// or for 1).
    pub fn publish_options(&self) -> PublishOptions {
        PublishOptions {
            thread_priority: (self.rt_priority > 1).then_some(self.rt_priority - 1),
            congestion: match self.congestion {
                Congestion::Drop => CongestionControl::Drop,
                Congestion::Block => CongestionControl::Block,
            },
            ..PublishOptions::default()
        }
    }

    /// What the process holds beside its loop: the `--cpu-latency-us` request (logged
    /// when refused), the steal-time monitor and the RT throttling setting, read here once
    /// (logged at debug level with `--rt-priority` above 0). Start it just before the loop
    /// and [`LoopHost::finish`] it once the loop thread has ended.
    pub fn loop_host(&self) -> LoopHost {
        let cpu_latency = self.cpu_latency_us.0.map(CpuLatencyHold::request);
        if let Some(Grant::Refused { error, hint, .. }) = cpu_latency.as_ref().map(|h| &h.grant) {
            tracing::warn!("CPU latency request refused ({error}); {hint}");
        }
        let rt_throttling = RtThrottling::read();
        if let Some(t) = rt_throttling.filter(|_| self.rt_priority > 0) {
            tracing::debug!("{t}");
        }
        LoopHost {
            cpu_latency,
            steal: StealMonitor::start(),
            rt_throttling,
        }
    }

    /// Loads the scenario with the overrides.
    pub fn load_scenario(&self) -> Result<Scenario, ScenarioError> {
        load_runnable(&self.scenario, &self.set)
    }

    /// Transport configuration from the flags.
    pub fn transport(&self) -> TransportConfig {
        match &self.zenoh_config {
            Some(f) => TransportConfig::File(f.clone()),
            None => TransportConfig::Embedded {
                listen: self.listen.clone(),
                connect: self.connect.clone(),
            },
        }
    }

    /// The wait timeout.
    pub fn wait_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.wait_timeout_s.max(0.0))
    }

    /// Loop configuration for the scenario's control period, first deadline at
    /// `start_unix_ns` (wall clock).
    pub fn loop_config(&self, name: &str, scenario: &Scenario, start_unix_ns: i64) -> LoopConfig {
        let mut cfg = LoopConfig::new(name, (scenario.spec.time.control_dt_s * 1e9).round() as u64);
        cfg.start_ns = Some(crate::rt::clock::monotonic_from_unix_ns(
            start_unix_ns.max(0) as u64,
        ));
        cfg.sleep = self.sleep;
        cfg.realtime = (self.rt_priority > 0).then_some(self.rt_priority);
        cfg.lock_memory = !self.no_mlock;
        cfg
    }

    /// Opens `<out>/<role>-<node>.mcap` for recording when `--out` is given. A process
    /// restarted into the same run directory does not overwrite its predecessor's file: it
    /// writes `<role>-<node>.<k>.mcap`, the first free `k` >= 1, and records `k` as
    /// `extra.incarnation` and the previous file as `extra.previous` next to
    /// `extra.run_id`, so that readers (`coop analyze`) link them.
    pub fn recorder(
        &self,
        scenario: &Scenario,
        role: ProcessRole,
        node: u32,
    ) -> anyhow::Result<Option<Recorder>> {
        let Some(dir) = &self.out else {
            return Ok(None);
        };
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let name = |k: u32| match k {
            0 => format!("{}-{node}.mcap", role.name()),
            k => format!("{}-{node}.{k}.mcap", role.name()),
        };
        let incarnation = (0..).find(|&k| !dir.join(name(k)).exists()).unwrap_or(0);
        let mut extra = std::collections::BTreeMap::new();
        extra.insert("incarnation".to_owned(), incarnation.to_string());
        if incarnation > 0 {
            extra.insert("previous".to_owned(), name(incarnation - 1));
        }
        if let Some(id) = &self.run_id {
            extra.insert("run_id".to_owned(), id.clone());
        }
        let meta = RecorderMeta {
            role,
            node: Some(node),
            scenario_name: scenario.spec.name.clone(),
            scenario_toml: scenario.text.clone(),
            command_line: std::env::args().collect(),
            clock: Clock::Wall,
            extra,
        };
        let path = dir.join(name(incarnation));
        Recorder::create(&path, meta, RecorderConfig::real_time())
            .map(Some)
            .with_context(|| format!("cannot record to {}", path.display()))
    }
}
