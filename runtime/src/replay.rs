//! Deterministic replay of an agent's recorded run (issue 11): the node's controller,
//! plant, NN tuning and receive side (netem links, staleness, link timeouts) run again
//! off-line on exactly the inputs its MCAP file recorded, and every recomputed control
//! step is compared, bit for bit, with the recorded one.
//!
//! An agent's loop is a function of its inputs ([`common::node::ticked`]): the scenario
//! (the file's `scenario.toml` attachment, overrides applied, with every seed), the start
//! instant (the start announcement it received), the period it started at, and per
//! executed tick its index and wall time (the `control` record's `t` and log time), the
//! samples it took from the arrival queue (the `inputs` channel names each by sender,
//! sequence number and receive time; the payload is the received message with that key and
//! log time) and the liveliness changes of its senders (also on `inputs`). [`ReplayInputs`]
//! gathers them from a file, [`replay`] runs them.
//!
//! A file whose recorder lost records cannot be replayed exactly and is refused, as is one
//! without an `inputs` channel (a simulator file, which `coop sim` reproduces by itself, a
//! leader's, or one from a coop version before replay).

use crate::record::{
    topics, ControlStep, Decoded, FileEnd, InputKind, LoopInput, ProcessRole, RecordError,
    Recording, PROCESS_METADATA, SCENARIO_ATTACHMENT,
};
use common::node::ticked::{scenario_seconds, TickedFollower};
use common::sample::Sample;
use common::scenario::{Scenario, ScenarioError};
use common::wire::{check_state, NodeState, StartAnnouncement};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Why a file cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be read.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The scenario attachment does not load.
    #[error("{path}: the recorded scenario does not load: {source}")]
    Scenario {
        /// The file.
        path: PathBuf,
        /// The scenario's complaint.
        source: ScenarioError,
    },
    /// The file lacks what a replay needs, or contradicts itself.
    #[error("{path}: {reason}")]
    Unusable {
        /// The file.
        path: PathBuf,
        /// What is missing or wrong.
        reason: String,
    },
}

/// One sample a tick took from the arrival queue, as the loop offered it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplayArrival {
    /// The validated sample (its `node` is the sender).
    pub sample: Sample,
    /// Receive wall clock, ns since the UNIX epoch.
    pub rx_wall_ns: i64,
    /// Payload length, bytes.
    pub bytes: u32,
}

/// One executed tick: its inputs and the control step it recorded.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayTick {
    /// Tick index (control period).
    pub index: u64,
    /// Wall clock of the tick, ns since the UNIX epoch.
    pub now_ns: i64,
    /// What it took from the arrival queue, in order.
    pub arrivals: Vec<ReplayArrival>,
    /// Senders whose liveliness changed at this tick: `(source, alive)`.
    pub liveliness: Vec<(u32, bool)>,
    /// The recorded control step, CDR bytes as in the file.
    pub recorded: Vec<u8>,
}

/// Everything one agent file holds for a replay.
#[derive(Clone, Debug)]
pub struct ReplayInputs {
    /// The file.
    pub path: PathBuf,
    /// The scenario as the process ran it.
    pub scenario: Scenario,
    /// Node id.
    pub node: u32,
    /// Wall-clock instant of scenario time 0, ns since the UNIX epoch.
    pub start_ns: i64,
    /// The period the loop started at (0, or the one a restarted agent joined at).
    pub start_period: u64,
    /// The executed ticks, in order (at least one).
    pub ticks: Vec<ReplayTick>,
    /// Why reading stopped early, for a file that was not closed (a killed process): the
    /// ticks are those it holds. `None` for a complete file.
    pub truncated: Option<String>,
}

/// The first control step a replay computed differently from the recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Difference {
    /// Tick index.
    pub index: u64,
    /// Scenario time at the start of that step, s.
    pub t: f64,
    /// Which field differs first (e.g. `u[1]`), with both values.
    pub what: String,
}

/// What a replay found.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayOutcome {
    /// Control steps recomputed (up to and including the first difference).
    pub steps: usize,
    /// `None`: every step equal to the recorded one, bit for bit.
    pub difference: Option<Difference>,
}

impl ReplayInputs {
    /// Reads the replay inputs of an agent's file.
    pub fn read(path: &Path) -> Result<ReplayInputs, ReplayError> {
        let unusable = |reason: String| ReplayError::Unusable {
            path: path.to_path_buf(),
            reason,
        };
        let rec = Recording::read(path)?;
        let meta = rec
            .metadata(PROCESS_METADATA)
            .ok_or_else(|| unusable(format!("no {PROCESS_METADATA} metadata")))?;
        if meta.get("role").map(String::as_str) != Some(ProcessRole::Agent.name()) {
            return Err(unusable(format!(
                "recorded by a {} process: only agents have loop inputs to replay (a coop sim \
                 run is reproduced by running it again, a leader's states are its scenario's \
                 reference)",
                meta.get("role").map_or("(unknown)", String::as_str)
            )));
        }
        let node: u32 = meta
            .get("node")
            .and_then(|n| n.parse().ok())
            .ok_or_else(|| unusable("no node id in the process metadata".into()))?;
        let lost = rec.lost_records();
        if lost > 0 {
            return Err(unusable(format!(
                "the recorder lost {lost} records in this run, so its inputs are incomplete and \
                 it cannot be replayed exactly"
            )));
        }
        let text = rec
            .attachment(SCENARIO_ATTACHMENT)
            .ok_or_else(|| unusable(format!("no {SCENARIO_ATTACHMENT} attachment")))?;
        let text = String::from_utf8_lossy(&text.data).into_owned();
        let source = format!("{}:{SCENARIO_ATTACHMENT}", path.display());
        let scenario =
            Scenario::from_str(&text, &source, &[]).map_err(|source| ReplayError::Scenario {
                path: path.to_path_buf(),
                source,
            })?;
        let name = scenario.spec.name.clone();
        let family = scenario.family();
        let shape = (family.dim(), family.orders());
        let dt = scenario.spec.time.control_dt_s;

        let mut start_ns = None;
        let mut received: HashMap<(u32, u64, i64), &[u8]> = HashMap::new();
        for m in &rec.messages {
            if m.channel.metadata.get("direction").map(String::as_str) != Some("rx") {
                continue;
            }
            match m.schema_name() {
                StartAnnouncement::SCHEMA_NAME if start_ns.is_none() => {
                    if let Decoded::StartAnnouncement(a) = m.decode()? {
                        start_ns = Some(a.start.as_ns());
                    }
                }
                NodeState::SCHEMA_NAME => {
                    // Malformed payloads (refused on reception) never reached the loop.
                    if let Ok(s) = NodeState::decode_sample(&m.data) {
                        received.insert((s.node, s.seq, m.log_time as i64), &m.data);
                    }
                }
                _ => {}
            }
        }
        let start_ns =
            start_ns.ok_or_else(|| unusable("no start announcement was received".into()))?;

        // The recorded steps (wall time, payload) and the inputs, by tick.
        let mut steps: BTreeMap<u64, (i64, Vec<u8>)> = BTreeMap::new();
        let mut entered: BTreeMap<u64, Entered> = BTreeMap::new();
        let (control, inputs) = (topics::control(&name, node), topics::inputs(&name, node));
        let mut start_period = None;
        for m in &rec.messages {
            if m.channel.topic == control {
                if let Decoded::ControlStep(step) = m.decode()? {
                    let index = (step.t / dt).round() as u64;
                    steps.insert(index, (m.log_time as i64, m.data.clone()));
                }
            } else if m.channel.topic == inputs {
                let Decoded::LoopInput(i) = m.decode()? else {
                    continue;
                };
                let tick = i.period;
                match i.kind() {
                    Some(InputKind::Start) => start_period = Some(tick),
                    Some(InputKind::Arrival) => {
                        let a = arrival(&i, &received, shape).map_err(unusable)?;
                        entered.entry(tick).or_default().arrivals.push(a);
                    }
                    Some(InputKind::Gone) => entered
                        .entry(tick)
                        .or_default()
                        .liveliness
                        .push((i.source, false)),
                    Some(InputKind::Back) => entered
                        .entry(tick)
                        .or_default()
                        .liveliness
                        .push((i.source, true)),
                    None => {}
                }
            }
        }
        let start_period = start_period.ok_or_else(|| {
            unusable(format!(
                "no loop inputs on {inputs} (recorded by a coop version before replay, or \
                 the loop never started)"
            ))
        })?;
        // Inputs of a tick without a control step: only the last tick may have them (the
        // loop stopped there before stepping); before it, a step record is missing.
        let last = steps.keys().next_back().copied();
        if steps.is_empty() {
            return Err(unusable(format!(
                "no control step on {control}: nothing to replay"
            )));
        }
        if let Some(k) = entered
            .keys()
            .find(|k| !steps.contains_key(k) && Some(**k) < last)
        {
            return Err(unusable(format!(
                "tick {k} has loop inputs but no control step"
            )));
        }
        let ticks = steps
            .into_iter()
            .map(|(index, (now_ns, recorded))| {
                let Entered {
                    arrivals,
                    liveliness,
                } = entered.remove(&index).unwrap_or_default();
                ReplayTick {
                    index,
                    now_ns,
                    arrivals,
                    liveliness,
                    recorded,
                }
            })
            .collect();
        Ok(ReplayInputs {
            truncated: match &rec.end {
                FileEnd::Truncated { reason } => Some(reason.clone()),
                FileEnd::Complete { .. } => None,
            },
            path: path.to_path_buf(),
            scenario,
            node,
            start_ns,
            start_period,
            ticks,
        })
    }
}

/// The inputs recorded for one tick, as they are gathered.
#[derive(Default)]
struct Entered {
    arrivals: Vec<ReplayArrival>,
    liveliness: Vec<(u32, bool)>,
}

/// The received sample an arrival input names, validated as the receive callback did.
fn arrival(
    input: &LoopInput,
    received: &HashMap<(u32, u64, i64), &[u8]>,
    shape: (usize, usize),
) -> Result<ReplayArrival, String> {
    let key = (input.source, input.seq, input.rx_wall_ns);
    let payload = received.get(&key).ok_or_else(|| {
        format!(
            "tick {}: the sample of node {} (seq {}) received at {} ns is not in the file",
            input.period, input.source, input.seq, input.rx_wall_ns
        )
    })?;
    let sample = check_state(payload, input.source, shape).map_err(|(_, detail)| {
        format!(
            "tick {}: the recorded sample of node {} (seq {}) does not validate: {detail}",
            input.period, input.source, input.seq
        )
    })?;
    Ok(ReplayArrival {
        sample,
        rx_wall_ns: input.rx_wall_ns,
        bytes: input.bytes,
    })
}

/// Runs the node again on `inputs` and compares each control step with the recorded one;
/// stops at the first difference.
pub fn replay(inputs: &ReplayInputs) -> Result<ReplayOutcome, ReplayError> {
    let mut node = TickedFollower::new(&inputs.scenario, inputs.node).map_err(|source| {
        ReplayError::Scenario {
            path: inputs.path.clone(),
            source,
        }
    })?;
    node.join_at(inputs.start_period);
    let seconds = |ns: i64| scenario_seconds(ns, inputs.start_ns);
    let mut alive: HashMap<u32, bool> = HashMap::new();
    let mut buf = Vec::new();
    for (k, tick) in inputs.ticks.iter().enumerate() {
        for a in &tick.arrivals {
            node.offer(&a.sample, a.bytes, seconds(a.rx_wall_ns), &mut |_| {});
        }
        alive.extend(tick.liveliness.iter().copied());
        let now_s = seconds(tick.now_ns);
        node.read(
            now_s,
            |s| alive.get(&s).copied().unwrap_or(true),
            &mut |_| {},
        );
        let mut replayed = None;
        let stepped = node.step(tick.index, now_s, |tel| {
            replayed = Some(ControlStep::from_telemetry(tel));
        });
        let replayed = replayed.expect("a step reports its telemetry");
        replayed
            .encode_into(&mut buf)
            .map_err(|e| ReplayError::Unusable {
                path: inputs.path.clone(),
                reason: format!("cannot encode a control step: {e}"),
            })?;
        if buf != tick.recorded {
            let recorded =
                ControlStep::decode(&tick.recorded).map_err(|e| ReplayError::Unusable {
                    path: inputs.path.clone(),
                    reason: format!("tick {}: {e}", tick.index),
                })?;
            return Ok(ReplayOutcome {
                steps: k + 1,
                difference: Some(Difference {
                    index: tick.index,
                    t: recorded.t,
                    what: first_difference(&recorded, &replayed),
                }),
            });
        }
        if stepped.is_err() {
            // The recorded run diverged here too (the step record was equal) and ended.
            return Ok(ReplayOutcome {
                steps: k + 1,
                difference: None,
            });
        }
    }
    Ok(ReplayOutcome {
        steps: inputs.ticks.len(),
        difference: None,
    })
}

/// The first field where `replayed` differs from `recorded` (by bits, so NaN equals NaN),
/// with both values.
fn first_difference(recorded: &ControlStep, replayed: &ControlStep) -> String {
    let fields: [(&str, &[f64], &[f64]); 7] = [
        ("t", &[recorded.t], &[replayed.t]),
        ("u", &recorded.u, &replayed.u),
        ("e", &recorded.e, &replayed.e),
        ("r", &recorded.r, &replayed.r),
        ("tracking", &recorded.tracking, &replayed.tracking),
        ("nn_norms", &recorded.nn_norms, &replayed.nn_norms),
        ("state", &recorded.state, &replayed.state),
    ];
    for (name, a, b) in fields {
        if a.len() != b.len() {
            return format!("{name}: {} values recorded, {} replayed", a.len(), b.len());
        }
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            if x.to_bits() != y.to_bits() {
                return format!("{name}[{i}]: recorded {x:e}, replayed {y:e}");
            }
        }
    }
    if recorded.indicator.to_bits() != replayed.indicator.to_bits() {
        return format!(
            "indicator: recorded {:e}, replayed {:e}",
            recorded.indicator, replayed.indicator
        );
    }
    if recorded.leader_hops != replayed.leader_hops {
        return format!(
            "leader_hops: recorded {}, replayed {}",
            recorded.leader_hops, replayed.leader_hops
        );
    }
    format!(
        "node: recorded {}, replayed {}",
        recorded.node, replayed.node
    )
}
