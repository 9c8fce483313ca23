//! Per-agent time series on the control grid: the control steps of each follower joined
//! with its own and the leader's published samples by scenario time.
//!
//! Files of different processes share no clock, but every record carries scenario time:
//! a NodeState its `t`, a ControlStep its `t`. Both lie on the grid `t = k * dt`, so two
//! records refer to the same instant when `round(t / dt)` is equal (the nearest grid
//! point, i.e. within `dt / 2`).

use super::load::RunData;
use common::sample::{Sample, MAX_DIM};
use std::collections::{BTreeMap, HashMap};

/// A vector of position components (only the first `dim` are meaningful).
pub type Vector = [f64; MAX_DIM];

/// Euclidean norm of the first `dim` components.
pub fn norm(v: &Vector, dim: usize) -> f64 {
    v[..dim].iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// One follower's series, one entry per recorded control step, ascending time.
pub struct AgentSeries {
    /// Follower id.
    pub node: u32,
    /// Position components.
    pub dim: usize,
    /// Scenario time of each step, s.
    pub t: Vec<f64>,
    /// Position part of `x_i - o_i - x_0` at the step (`o_i` the formation offset, 0
    /// outside a formation), when known.
    pub tracking: Vec<Option<Vector>>,
    /// Position part of the synchronisation error (ControlStep `e`).
    pub e: Vec<Vector>,
    /// Control input (ControlStep `u`).
    pub u: Vec<Vector>,
    /// Chapter-3 indicator (NaN for other controllers).
    pub indicator: Vec<f64>,
    /// Own position from its published sample at the step's time, when found.
    pub position: Vec<Option<Vector>>,
    /// Steps whose tracking came from the ControlStep rather than from samples.
    pub from_control_step: u64,
    /// Steps with no tracking error at all (left out of the tracking figures).
    pub without_tracking: u64,
}

/// The leader's position over time, from its published samples.
pub struct LeaderSeries {
    /// Position components.
    pub dim: usize,
    /// Scenario time, s.
    pub t: Vec<f64>,
    /// Position.
    pub x: Vec<Vector>,
}

/// Grid index of scenario time `t` for period `dt`.
pub fn grid_index(t: f64, dt: f64) -> i64 {
    (t / dt).round() as i64
}

/// Samples of every node by grid index: first the node's own sent samples, then any
/// received copy (another process's Rx record of it) fills instants the sender's file
/// does not have (lost or truncated file).
fn samples_by_grid(run: &RunData, dt: f64) -> BTreeMap<u32, HashMap<i64, Sample>> {
    let mut by_node: BTreeMap<u32, HashMap<i64, Sample>> = BTreeMap::new();
    for (&node, v) in &run.tx {
        let m = by_node.entry(node).or_default();
        for s in v {
            m.entry(grid_index(s.sample.t, dt)).or_insert(s.sample);
        }
    }
    for (&(_, source), v) in &run.rx {
        let m = by_node.entry(source).or_default();
        for s in v {
            m.entry(grid_index(s.sample.t, dt)).or_insert(s.sample);
        }
    }
    by_node
}

fn position(s: &Sample) -> Vector {
    let mut v = [0.0; MAX_DIM];
    v[..s.dim as usize].copy_from_slice(&s.x[0][..s.dim as usize]);
    v
}

/// Builds the leader's and every follower's series.
pub fn build(run: &RunData) -> (LeaderSeries, Vec<AgentSeries>) {
    let dt = run.scenario.spec.time.control_dt_s;
    let samples = samples_by_grid(run, dt);
    let empty = HashMap::new();
    let leader_by_k = samples.get(&0).unwrap_or(&empty);
    let mut leader_k: Vec<(&i64, &Sample)> = leader_by_k.iter().collect();
    leader_k.sort_by_key(|(k, _)| **k);
    let leader = LeaderSeries {
        dim: leader_k.first().map_or(0, |(_, s)| s.dim as usize),
        t: leader_k.iter().map(|(_, s)| s.t).collect(),
        x: leader_k.iter().map(|(_, s)| position(s)).collect(),
    };
    let agents = run
        .steps
        .iter()
        .filter(|(&node, _)| node != 0)
        .map(|(&node, steps)| {
            let own = samples.get(&node).unwrap_or(&empty);
            let offset = run.scenario.offset(node);
            let dim = steps.first().map_or(0, |s| s.value.u.len());
            let mut a = AgentSeries {
                node,
                dim,
                t: Vec::with_capacity(steps.len()),
                tracking: Vec::with_capacity(steps.len()),
                e: Vec::with_capacity(steps.len()),
                u: Vec::with_capacity(steps.len()),
                indicator: Vec::with_capacity(steps.len()),
                position: Vec::with_capacity(steps.len()),
                from_control_step: 0,
                without_tracking: 0,
            };
            let vector = |v: &[f64]| {
                let mut out = [0.0; MAX_DIM];
                let n = v.len().min(dim);
                out[..n].copy_from_slice(&v[..n]);
                out
            };
            for step in steps {
                let c = &step.value;
                let k = grid_index(c.t, dt);
                let mine = own.get(&k).map(position);
                let tracking = match (mine, leader_by_k.get(&k)) {
                    (Some(x), Some(l)) => {
                        let l = position(l);
                        let mut d = [0.0; MAX_DIM];
                        for (c, d) in d.iter_mut().enumerate().take(dim) {
                            *d = x[c] - offset[c] - l[c];
                        }
                        Some(d)
                    }
                    _ if c.tracking.len() == dim && c.tracking.iter().all(|v| v.is_finite()) => {
                        a.from_control_step += 1;
                        Some(vector(&c.tracking))
                    }
                    _ => {
                        a.without_tracking += 1;
                        None
                    }
                };
                a.t.push(c.t);
                a.tracking.push(tracking);
                a.e.push(vector(&c.e));
                a.u.push(vector(&c.u));
                a.indicator.push(c.indicator);
                a.position.push(mine);
            }
            a
        })
        .collect();
    (leader, agents)
}
