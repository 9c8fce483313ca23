//! Reading a run: every MCAP file of a run directory (closed, unclosed or truncated),
//! decoded and merged per node on the common scenario time.

use common::sample::Sample;
use common::scenario::Scenario;
use runtime::record::{
    ControlStep, Decoded, Fate, LoopStats, RecordError, Recording, RxEvent, PROCESS_METADATA,
    SCENARIO_ATTACHMENT, STATS_METADATA,
};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Why a run could not be loaded. Every variant names the path.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// A named input does not exist or holds no `.mcap` file.
    #[error("{}: {reason}", path.display())]
    Input {
        /// The input.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A file could not be read at all (missing, not MCAP, I/O error).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The scenario attachment is missing, does not parse, or differs between files.
    #[error("{}: {reason}", path.display())]
    Scenario {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// One recorded file as found: who wrote it and whether it was closed.
#[derive(Clone, Debug, Serialize)]
pub struct FileInfo {
    /// The file.
    pub path: PathBuf,
    /// `coop.process` role (`leader`, `agent`, `sim`; empty when the record lacks it).
    pub role: String,
    /// Node id of the writing process (none for the simulator).
    pub node: Option<u32>,
    /// What `log_time` counts: `wall` or `virtual`.
    pub clock: String,
    /// True when the file was closed properly (summary and footer present).
    pub complete: bool,
    /// Why reading stopped early, for an incomplete file.
    pub truncated_reason: Option<String>,
    /// Messages read.
    pub messages: u64,
    /// Messages whose payload did not decode (counted, not used); the first reason.
    pub undecodable: u64,
    /// First decode error, if any.
    pub first_decode_error: Option<String>,
    /// Records that decode but cannot belong to the run its scenario describes (a node
    /// outside the graph, a time outside the horizon, a control step of another shape):
    /// counted, shown and not used ([`foreign`]).
    pub foreign: u64,
    /// Why the first of them cannot, if any.
    pub first_foreign: Option<String>,
    /// Received wire messages that could not be attributed to a receiver (the file has no
    /// node id), counted and not used.
    pub unattributed_rx: u64,
    /// The final `coop.recorder_stats` record (empty for a file that was not closed).
    pub recorder_stats: BTreeMap<String, String>,
    /// Records its recorder lost ([`runtime::record::Recording::lost_records`]): what the
    /// file shows is short by them.
    pub records_lost: u64,
}

/// A wire sample with the two times its record carries.
#[derive(Clone, Copy, Debug)]
pub struct Stamped {
    /// When the recording process saw it, ns (its clock).
    pub log_ns: u64,
    /// The sender's stamp, ns.
    pub publish_ns: u64,
    /// The decoded sample.
    pub sample: Sample,
}

impl Stamped {
    /// Log time minus the sender's stamp, ns (negative when the sender's clock is ahead),
    /// saturated: the two are any 64-bit values in a file.
    pub fn latency_ns(&self) -> i64 {
        (i128::from(self.log_ns) - i128::from(self.publish_ns))
            .clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64
    }
}

/// A record with the log time it was written at, ns.
#[derive(Clone, Debug)]
pub struct Logged<T> {
    /// Log time, ns (wall or virtual, see [`FileInfo::clock`]).
    pub log_ns: u64,
    /// The record.
    pub value: T,
}

/// Everything of one run, merged across its files.
pub struct RunData {
    /// The inputs as named on the command line (for messages).
    pub label: String,
    /// The scenario from the files' `scenario.toml` attachment (after the run's overrides).
    pub scenario: Scenario,
    /// The files, in the order read.
    pub files: Vec<FileInfo>,
    /// Samples each node sent (`Direction::Tx`), by sender, sorted by sample time.
    pub tx: BTreeMap<u32, Vec<Stamped>>,
    /// Samples received, by (receiver, sender), in file order; not those refused on
    /// arrival (see `refused_on_arrival`).
    pub rx: BTreeMap<(u32, u32), Vec<Stamped>>,
    /// Control steps by node, sorted by scenario time.
    pub steps: BTreeMap<u32, Vec<Logged<ControlStep>>>,
    /// Reception events by receiving node.
    pub rx_events: BTreeMap<u32, Vec<Logged<RxEvent>>>,
    /// The latest loop statistics of each node in scenario time (a restarted agent's last
    /// incarnation's), the final one at a tie: a process that did not finish has only its
    /// periodic ones.
    pub loop_stats: BTreeMap<u32, LoopStats>,
    /// Last log time of each receiving node's file, ns: messages sent after it cannot have
    /// been recorded as received.
    pub file_end_ns: BTreeMap<u32, u64>,
    /// Log times of the `dropped_invalid` RxEvents of samples refused on arrival (by the
    /// receiver's transport, before its netem link), by receiver. An agent records every
    /// payload it refuses on its `refused` channel (files before that channel: on the key's
    /// channel, with its arrival as publish time), the event at the same instant: such a
    /// record is no reception (its seq may be forged or from the future), so it is not in
    /// `rx`, and the sample never reached the link.
    pub refused_on_arrival: BTreeMap<u32, BTreeSet<u64>>,
}

impl RunData {
    /// True when every file was closed properly.
    pub fn complete(&self) -> bool {
        self.files.iter().all(|f| f.complete)
    }
}

/// The `.mcap` files named by `inputs`: a file as is, a directory's `*.mcap` sorted by name;
/// each file once, however many inputs name it (a directory and a file in it, say), since
/// a file read twice would count its steps and samples twice.
pub fn mcap_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, LoadError> {
    let mut files = Vec::new();
    for input in inputs {
        let bad = |reason: String| LoadError::Input {
            path: input.clone(),
            reason,
        };
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .map_err(|e| bad(format!("cannot list the directory: {e}")))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "mcap"))
                .collect();
            if found.is_empty() {
                return Err(bad("the directory holds no .mcap file".into()));
            }
            found.sort();
            files.extend(found);
        } else if input.is_file() {
            files.push(input.clone());
        } else {
            return Err(bad("no such file or directory".into()));
        }
    }
    let mut seen = BTreeSet::new();
    files.retain(|f| seen.insert(std::fs::canonicalize(f).unwrap_or_else(|_| f.clone())));
    Ok(files)
}

/// Reads and merges the files named by `inputs`. They must be one run: the same scenario
/// after overrides in every file (a field that differs is named), the same run id where
/// files record one (`coop launch` gives every process of a run one), and a simulator's
/// recording (which holds every node) alone.
pub fn load(inputs: &[PathBuf]) -> Result<RunData, LoadError> {
    let label = inputs
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(" ");
    let files = mcap_files(inputs)?;
    let mut first: Option<(Scenario, serde_json::Value, PathBuf)> = None;
    let mut run_id: Option<(String, PathBuf)> = None;
    let mut run = RunDataBuilder::default();
    for path in files.iter().cloned() {
        let rec = Recording::read(&path)?;
        let s = scenario_of(&path, &rec)?;
        let mismatch = |reason: String| LoadError::Scenario {
            path: path.clone(),
            reason: format!("{reason}: analyse one run at a time"),
        };
        if files.len() > 1 && role_of(&rec) == "sim" {
            return Err(mismatch(format!(
                "a simulator's recording holds a whole run, named with {} other file(s)",
                files.len() - 1
            )));
        }
        if let Some(id) = rec
            .metadata(PROCESS_METADATA)
            .and_then(|m| m.get("extra.run_id"))
        {
            match &run_id {
                None => run_id = Some((id.clone(), path.clone())),
                Some((other, at)) if other != id => {
                    return Err(mismatch(format!(
                        "recorded by run {id}, {} by run {other}",
                        at.display()
                    )))
                }
                Some(_) => {}
            }
        }
        let spec = serde_json::to_value(&s.spec).map_err(|e| mismatch(e.to_string()))?;
        match &first {
            None => first = Some((s, spec, path.clone())),
            Some((_, first_spec, first_path)) => {
                if let Some((field, here, there)) = first_difference(&spec, first_spec, "") {
                    return Err(mismatch(format!(
                        "scenario field {field} is {here} here and {there} in {}",
                        first_path.display()
                    )));
                }
            }
        }
        // Every file's scenario is the first's (checked above).
        let (scenario, _, _) = first.as_ref().expect("the first file's scenario is set");
        run.add(path, &rec, scenario);
    }
    let (scenario, _, _) = first.expect("mcap_files returns at least one file");
    Ok(run.finish(label, scenario))
}

/// The `coop.process` role a file's writer recorded (empty without the record).
fn role_of(rec: &Recording) -> String {
    rec.metadata(PROCESS_METADATA)
        .and_then(|m| m.get("role"))
        .cloned()
        .unwrap_or_default()
}

/// The first field (dotted path under `at`, in key order) where `a` and `b` differ, with
/// the two values as JSON.
fn first_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    at: &str,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    let key = |k: &dyn std::fmt::Display| {
        if at.is_empty() {
            k.to_string()
        } else {
            format!("{at}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(u), Some(v)) => first_difference(u, v, &key(k)),
                (u, v) => Some((key(k), shown(u), shown(v))),
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (u, v))| first_difference(u, v, &key(&i))),
        _ if a == b => None,
        _ => Some((
            if at.is_empty() {
                "(root)".into()
            } else {
                at.into()
            },
            a.to_string(),
            b.to_string(),
        )),
    }
}

fn shown(v: Option<&serde_json::Value>) -> String {
    v.map_or_else(|| "absent".into(), serde_json::Value::to_string)
}

/// The scenario attached to a file.
fn scenario_of(path: &Path, rec: &Recording) -> Result<Scenario, LoadError> {
    let bad = |reason: String| LoadError::Scenario {
        path: path.to_path_buf(),
        reason,
    };
    let a = rec.attachment(SCENARIO_ATTACHMENT).ok_or_else(|| {
        bad(format!(
            "no {SCENARIO_ATTACHMENT} attachment: not a coop recording, or cut before it"
        ))
    })?;
    let text = std::str::from_utf8(&a.data)
        .map_err(|e| bad(format!("{SCENARIO_ATTACHMENT} is not UTF-8: {e}")))?;
    // The file's path prefixes the message already (`LoadError::Scenario`).
    let scenario =
        Scenario::from_str(text, SCENARIO_ATTACHMENT, &[]).map_err(|e| bad(e.to_string()))?;
    if rec.metadata(PROCESS_METADATA).is_none() {
        return Err(bad(format!(
            "no {PROCESS_METADATA} metadata (the writer's role, node and clock): not a coop \
             recording, or its header is damaged"
        )));
    }
    Ok(scenario)
}

/// Why a decoded record (`direction` its channel's, `rx` for what a process received)
/// cannot belong to a run of `scenario`, or `None` when it can: a control step, reception
/// event or loop record of a node outside the graph, a control step or sent sample at a
/// time outside the run's periods (`0` to `steps dt`), a control step whose inputs or
/// tracking errors are not the scenario's dimension. A received sample is what arrived,
/// foreign or not, and is left to the receiver's own refusals (`refused_on_arrival`).
fn foreign(d: &Decoded, direction: Option<&str>, scenario: &Scenario) -> Option<String> {
    let n = scenario.spec.graph.nodes as u32;
    let dt = scenario.spec.time.control_dt_s;
    let horizon = scenario.steps() as f64 * dt;
    let dim = scenario.family().dim();
    let outside = |what: &str, node: u32, first: u32| {
        (node < first || node > n)
            .then(|| format!("a {what} of node {node}, not a node of the graph ({first}..={n})"))
    };
    let off_time = |what: &str, t: f64| {
        // Half a period of slack: times on the grid are multiples of dt, rounded.
        (!(t >= -0.5 * dt && t <= horizon + 0.5 * dt))
            .then(|| format!("a {what} at t = {t:e} s, outside the run's 0 to {horizon} s"))
    };
    match d {
        Decoded::ControlStep(c) => outside("control step", c.node, 1)
            .or_else(|| off_time("control step", c.t))
            .or_else(|| {
                (c.u.len() != dim || c.tracking.len() != dim).then(|| {
                    format!(
                        "a control step of node {} with {} inputs and {} tracking errors, \
                         not the scenario's {dim}",
                        c.node,
                        c.u.len(),
                        c.tracking.len()
                    )
                })
            }),
        Decoded::NodeState(sample) if direction != Some("rx") => {
            outside("sent sample", sample.node, 0).or_else(|| off_time("sent sample", sample.t))
        }
        Decoded::RxEvent(e) => outside("reception event", e.node, 1),
        Decoded::LoopStats(l) => outside("loop record", l.node, 0),
        _ => None,
    }
}

#[derive(Default)]
struct RunDataBuilder {
    files: Vec<FileInfo>,
    tx: BTreeMap<u32, Vec<Stamped>>,
    rx: BTreeMap<(u32, u32), Vec<Stamped>>,
    steps: BTreeMap<u32, Vec<Logged<ControlStep>>>,
    rx_events: BTreeMap<u32, Vec<Logged<RxEvent>>>,
    loop_stats: BTreeMap<u32, LoopStats>,
    file_end_ns: BTreeMap<u32, u64>,
    /// Log times of every Rx message, decodable or not, by receiver.
    arrivals: BTreeMap<u32, BTreeSet<u64>>,
}

impl RunDataBuilder {
    fn add(&mut self, path: PathBuf, rec: &Recording, scenario: &Scenario) {
        let process = rec.metadata(PROCESS_METADATA);
        let get = |k: &str| process.and_then(|m| m.get(k)).cloned().unwrap_or_default();
        let node: Option<u32> = get("node").parse().ok();
        let mut info = FileInfo {
            path,
            role: role_of(rec),
            node,
            clock: get("clock"),
            complete: rec.is_complete(),
            truncated_reason: match &rec.end {
                runtime::record::FileEnd::Truncated { reason } => Some(reason.clone()),
                runtime::record::FileEnd::Complete { .. } => None,
            },
            messages: rec.messages.len() as u64,
            undecodable: 0,
            first_decode_error: None,
            foreign: 0,
            first_foreign: None,
            unattributed_rx: 0,
            recorder_stats: rec.metadata(STATS_METADATA).cloned().unwrap_or_default(),
            records_lost: rec.lost_records(),
        };
        let mut end_ns = 0u64;
        for m in &rec.messages {
            end_ns = end_ns.max(m.log_time);
            if let (Some(receiver), Some("rx")) = (
                node,
                m.channel.metadata.get("direction").map(String::as_str),
            ) {
                self.arrivals
                    .entry(receiver)
                    .or_default()
                    .insert(m.log_time);
            }
            let decoded = match m.decode() {
                Ok(d) => d,
                Err(e) => {
                    info.undecodable += 1;
                    info.first_decode_error.get_or_insert_with(|| e.to_string());
                    continue;
                }
            };
            let direction = m.channel.metadata.get("direction").map(String::as_str);
            if let Some(why) = foreign(&decoded, direction, scenario) {
                info.foreign += 1;
                info.first_foreign.get_or_insert(why);
                continue;
            }
            match decoded {
                Decoded::NodeState(sample) => {
                    let st = Stamped {
                        log_ns: m.log_time,
                        publish_ns: m.publish_time,
                        sample,
                    };
                    match m.channel.metadata.get("direction").map(String::as_str) {
                        Some("rx") => match node {
                            Some(receiver) => {
                                self.rx.entry((receiver, sample.node)).or_default().push(st)
                            }
                            None => info.unattributed_rx += 1,
                        },
                        _ => self.tx.entry(sample.node).or_default().push(st),
                    }
                }
                Decoded::ControlStep(c) => self.steps.entry(c.node).or_default().push(Logged {
                    log_ns: m.log_time,
                    value: c,
                }),
                Decoded::RxEvent(e) => self.rx_events.entry(e.node).or_default().push(Logged {
                    log_ns: m.log_time,
                    value: e,
                }),
                Decoded::LoopStats(l) => {
                    // The latest report of the node (of its last incarnation, when it
                    // was restarted and more than one wrote a final one); at the same
                    // time, a final one.
                    let keep = self.loop_stats.get(&l.node).is_none_or(|old| {
                        l.t > old.t || (l.t == old.t && (l.is_final || !old.is_final))
                    });
                    if keep {
                        self.loop_stats.insert(l.node, *l);
                    }
                }
                // An arrival too (a refusal on arrival: see `refused_on_arrival`); files
                // before the `refused` channel have it on the key's channel instead.
                Decoded::RefusedPayload(_) => {
                    if let Some(receiver) = node {
                        self.arrivals
                            .entry(receiver)
                            .or_default()
                            .insert(m.log_time);
                    }
                }
                Decoded::StartAnnouncement(_)
                | Decoded::RecorderStats(_)
                | Decoded::LoopInput(_) => {}
            }
        }
        if let Some(n) = node {
            let e = self.file_end_ns.entry(n).or_insert(0);
            *e = (*e).max(end_ns);
        }
        self.files.push(info);
    }

    fn finish(mut self, label: String, scenario: Scenario) -> RunData {
        let refused_on_arrival = self.refused_on_arrival();
        for (&(receiver, _), rx) in self.rx.iter_mut() {
            if let Some(at) = refused_on_arrival.get(&receiver) {
                rx.retain(|r| !(r.publish_ns == r.log_ns && at.contains(&r.log_ns)));
            }
        }
        for v in self.tx.values_mut() {
            v.sort_by(|a, b| a.sample.t.total_cmp(&b.sample.t));
        }
        for v in self.steps.values_mut() {
            v.sort_by(|a, b| a.value.t.total_cmp(&b.value.t));
        }
        RunData {
            label,
            scenario,
            files: self.files,
            tx: self.tx,
            rx: self.rx,
            steps: self.steps,
            rx_events: self.rx_events,
            loop_stats: self.loop_stats,
            file_end_ns: self.file_end_ns,
            refused_on_arrival,
        }
    }

    /// The log times of the samples each receiver's transport refused on arrival: its
    /// `dropped_invalid` RxEvents logged at the instant of an Rx message (an agent records
    /// every payload it receives and, for one refused, the event at the same time). The
    /// inbox's own refusals (netem corruption, a number beyond the clock) come at a step,
    /// after the link, and are not among them.
    fn refused_on_arrival(&self) -> BTreeMap<u32, BTreeSet<u64>> {
        let none = BTreeSet::new();
        self.rx_events
            .iter()
            .map(|(&node, events)| {
                let arrivals = self.arrivals.get(&node).unwrap_or(&none);
                let at = events
                    .iter()
                    .filter(|e| {
                        e.value.fate() == Some(Fate::DroppedInvalid) && arrivals.contains(&e.log_ns)
                    })
                    .map(|e| e.log_ns)
                    .collect();
                (node, at)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::telemetry::StepTelemetry;

    /// Records that cannot be of the run are told apart from those that can: a node
    /// outside the graph, a time outside the horizon, a step of another dimension; a
    /// received sample is left to the receiver's refusals.
    #[test]
    fn records_that_cannot_be_of_the_run_are_foreign() {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/ch5_manipulators.toml");
        let s = Scenario::load(&path, &["time.duration_s=0.5".into()]).unwrap();
        let step = |node: u32, t: f64, dim: usize| {
            let mut tel = StepTelemetry::new(node, dim, 2 * dim);
            tel.t = t;
            Decoded::ControlStep(ControlStep::from_telemetry(&tel))
        };
        assert_eq!(foreign(&step(1, 0.0, 2), None, &s), None);
        assert_eq!(foreign(&step(5, 0.499, 2), None, &s), None);
        let why = |d: &Decoded| foreign(d, None, &s).unwrap_or_default();
        assert!(why(&step(999, 0.2, 2)).contains("node 999, not a node of the graph (1..=5)"));
        assert!(why(&step(0, 0.2, 2)).contains("node 0"));
        assert!(why(&step(1, 1e12, 2)).contains("outside the run's 0 to 0.5 s"));
        assert!(why(&step(1, f64::NAN, 2)).contains("outside the run's"));
        assert!(why(&step(1, 0.2, 5)).contains("with 5 inputs"));
        let mut sample = Sample::zeros(0, 2, 3);
        sample.t = 0.5;
        assert_eq!(foreign(&Decoded::NodeState(sample), Some("tx"), &s), None);
        sample.t = 1e12;
        assert!(foreign(&Decoded::NodeState(sample), Some("tx"), &s).is_some());
        assert_eq!(foreign(&Decoded::NodeState(sample), Some("rx"), &s), None);
    }
}
