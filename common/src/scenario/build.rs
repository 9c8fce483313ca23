//! Turning a validated scenario into nodes, a leader and a graph.

use super::validate::shown;
use super::{AuvNominal, ControllerSpec, LeaderSpec, ModelSpec, NnSpec, Scenario, ScenarioError};
use crate::controllers::bcf::BcfAdaptive;
use crate::controllers::pch_tracking::{PchAdaptive, PchLaw};
use crate::disturbance::Disturbance;
use crate::graph::Digraph;
use crate::models::auv::Auv;
use crate::models::cart_pole::CartPole;
use crate::models::dc_motor::DcMotor;
use crate::models::integrator::Integrator;
use crate::models::mass_spring_damper::MassSpringDamper;
use crate::models::pendulum::Pendulum;
use crate::models::two_link::TwoLink;
use crate::models::{bcf_ex1, Brunovsky, MechState, Mechanical};
use crate::nn::flnn::FlnnConfig;
use crate::nn::tuning::BcfTuning;
use crate::node::brunovsky::{BrunovskyLaw, BrunovskyNode};
use crate::node::inbox::{Inbox, Network};
use crate::node::leader::{Leader, LeaderMotion, Sinusoid};
use crate::node::mechanical::MechNode;
use crate::node::Node;
use crate::sample::MAX_DIM;
use crate::seed;
use crate::topology::Topology;
use nalgebra::{SVector, Vector3};
use serde::{de::DeserializeOwned, Serialize};
use std::fmt;

/// The shape of what neighbours exchange: every follower of a scenario is of one family.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// `dof`-DOF mechanical systems: samples carry q, q', q''.
    Mechanical {
        /// Degrees of freedom.
        dof: usize,
    },
    /// Brunovsky systems of order `order`: samples carry x_1..x_M and x_M'.
    Brunovsky {
        /// M.
        order: usize,
    },
}

impl Family {
    /// Wire size of a state sample of this shape, bytes (every node of a scenario
    /// publishes the one shape): what netem's byte rate and the fate records count.
    pub fn sample_bytes(&self) -> usize {
        crate::wire::NodeState::encoded_len(self.dim() * self.orders())
    }

    /// The family of a model.
    pub fn of(m: &ModelSpec) -> Family {
        match m {
            ModelSpec::BcfEx1 { .. } => Family::Brunovsky { order: 3 },
            ModelSpec::CartPole { .. } | ModelSpec::DcMotor { .. } => {
                Family::Brunovsky { order: 2 }
            }
            ModelSpec::Integrator { order, .. } => Family::Brunovsky { order: *order },
            ModelSpec::Pendulum { .. } | ModelSpec::MassSpringDamper { .. } => {
                Family::Mechanical { dof: 1 }
            }
            ModelSpec::TwoLink { .. } => Family::Mechanical { dof: 2 },
            ModelSpec::Auv { .. } => Family::Mechanical { dof: 6 },
        }
    }

    /// What a sample carries, `(dim, orders)`: nodes of different families can be
    /// neighbours when this is equal (a 1-DOF mechanical system's q, q', q'' and a
    /// second-order Brunovsky system's x1, x2, x2').
    pub fn shape(self) -> (usize, usize) {
        (self.dim(), self.orders())
    }

    /// Position components per sample.
    pub fn dim(self) -> usize {
        match self {
            Family::Mechanical { dof } => dof,
            Family::Brunovsky { .. } => 1,
        }
    }

    /// Derivative orders per sample.
    pub fn orders(self) -> usize {
        match self {
            Family::Mechanical { .. } => 3,
            Family::Brunovsky { order } => order + 1,
        }
    }

    /// Plant states per node.
    pub fn state_len(self) -> usize {
        match self {
            Family::Mechanical { dof } => 2 * dof,
            Family::Brunovsky { order } => order,
        }
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Family::Mechanical { dof } => write!(f, "{dof}-DOF mechanical system"),
            Family::Brunovsky { order } => write!(f, "Brunovsky system of order {order}"),
        }
    }
}

impl ModelSpec {
    /// The initial state given in the model (may be empty = zeros).
    pub fn initial(&self) -> &[f64] {
        match self {
            ModelSpec::BcfEx1 { initial, .. }
            | ModelSpec::CartPole { initial, .. }
            | ModelSpec::DcMotor { initial, .. }
            | ModelSpec::Integrator { initial, .. }
            | ModelSpec::Pendulum { initial, .. }
            | ModelSpec::TwoLink { initial, .. }
            | ModelSpec::Auv { initial, .. }
            | ModelSpec::MassSpringDamper { initial, .. } => initial,
        }
    }
}

/// True parameters: every numeric field of `nominal` times `1 + uncertainty`.
fn perturbed<T: Serialize + DeserializeOwned>(nominal: &T, uncertainty: &T) -> T {
    let mut n = toml::Table::try_from(nominal).expect("parameter structs are tables of numbers");
    let u = toml::Table::try_from(uncertainty).expect("parameter structs are tables of numbers");
    for (k, v) in n.iter_mut() {
        if let (Some(x), Some(f)) = (v.as_float(), u.get(k).and_then(toml::Value::as_float)) {
            *v = toml::Value::Float(x * (1.0 + f));
        }
    }
    toml::Value::Table(n)
        .try_into()
        .expect("same shape as the nominal parameters")
}

impl Scenario {
    /// The communication digraph (validated at load); with a switching schedule, the one
    /// in force from t = 0 until the first switch.
    pub fn graph(&self) -> &Digraph {
        &self.topology().phases()[0].graph
    }

    /// The graph and its switching schedule (`[[graph.schedule]]`), as loading built and
    /// checked them from `spec.graph`.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }

    /// What loading found worth a warning but not a refusal: phases of the switching
    /// schedule without a spanning tree rooted at the leader, a
    /// `robustness.max_abs_state` that the leader's own samples pass, netem corruption
    /// without that bound, and times that are likely not what was meant.
    pub fn warnings(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .topology()
            .without_spanning_tree()
            .into_iter()
            .map(|(at_s, e)| {
                format!(
                    "graph.schedule: the digraph in force from {at_s} s has no spanning tree \
                     rooted at the leader ({e}); the followers it cuts off drift until the \
                     next switch"
                )
            })
            .collect();
        out.extend(self.state_bound_warning());
        out.extend(self.corruption_warning());
        out.extend(self.time_warnings());
        out
    }

    /// Times that loading takes as given though they are likely not what was meant: a
    /// horizon that is not a whole number of periods (the run is [`Scenario::steps`]
    /// periods), a tail window shorter than a period (every tail figure unmeasured), and
    /// a link timeout shorter than a period (links time out between two samples).
    fn time_warnings(&self) -> Vec<String> {
        let t = &self.spec.time;
        let periods = t.duration_s / t.control_dt_s;
        let mut out = Vec::new();
        if (periods - periods.round()).abs() > 1e-9 * periods.max(1.0) {
            out.push(format!(
                "time.duration_s = {} s is not a whole number of {} s periods: the run is {} \
                 periods, {} s",
                shown(t.duration_s),
                shown(t.control_dt_s),
                self.steps(),
                self.steps() as f64 * t.control_dt_s
            ));
        }
        if self.spec.metrics.tail_fraction * periods < 1.0 {
            out.push(format!(
                "metrics.tail_fraction = {} of {} s holds no {} s period: every tail figure \
                 will be unmeasured",
                shown(self.spec.metrics.tail_fraction),
                shown(t.duration_s),
                shown(t.control_dt_s)
            ));
        }
        if let Some(timeout) = self.spec.robustness.link_timeout_s {
            if timeout < t.control_dt_s {
                out.push(format!(
                    "robustness.link_timeout_s = {} s is shorter than a period ({} s): \
                     every link times out between two of its samples",
                    shown(timeout),
                    shown(t.control_dt_s)
                ));
            }
        }
        out
    }

    /// Netem corrupting the samples of some edge while `robustness.max_abs_state` is not
    /// set: most flipped bits are refused, but one in a value's exponent decodes to a
    /// finite, huge state that validation takes, and a law that uses it diverges (README,
    /// "Corruption and the state bound").
    fn corruption_warning(&self) -> Option<String> {
        let netem = self.spec.netem.as_ref()?;
        if self.spec.robustness.max_abs_state.is_some() {
            return None;
        }
        let corrupting: Vec<String> = super::validate::netem_edges(&self.spec)
            .into_iter()
            .filter(|&e| netem.edge_config(e).corrupt > 0.0)
            .map(|e| e.to_string())
            .collect();
        if corrupting.is_empty() {
            return None;
        }
        const SHOWN: usize = 6;
        let more = match corrupting.len().saturating_sub(SHOWN) {
            0 => String::new(),
            n => format!(" and {n} more"),
        };
        Some(format!(
            "netem corrupts the samples of {}{more} and robustness.max_abs_state is not set: \
             a bit flipped in a value's exponent decodes to a finite, huge state that \
             validation takes, and a law that uses it diverges; set the bound above the \
             largest state of the run (README, \"Corruption and the state bound\")",
            corrupting[..corrupting.len().min(SHOWN)].join(", ")
        ))
    }

    /// `robustness.max_abs_state` below the largest value the leader publishes over the
    /// run (any component and order; plus the largest formation offset, which the
    /// followers' positions carry): genuine samples would be refused as implausible. The
    /// reference is stepped over the horizon as the leader process steps it.
    fn state_bound_warning(&self) -> Option<String> {
        let bound = self.spec.robustness.max_abs_state?;
        let dt = self.spec.time.control_dt_s;
        let mut leader = self.build_leader();
        let mut peak = (0.0f64, 0.0f64);
        for k in 0..=self.steps() {
            let largest = leader.sample().flat().map(f64::abs).fold(0.0, f64::max);
            if largest > peak.0 {
                peak = (largest, k as f64 * dt);
            }
            leader.advance(dt);
        }
        let offset = (1..=self.spec.graph.nodes as u32)
            .flat_map(|id| self.offset(id))
            .map(f64::abs)
            .fold(0.0, f64::max);
        let (largest, at_s) = peak;
        (largest + offset > bound).then(|| {
            format!(
                "robustness.max_abs_state = {} is below what the leader publishes \
                 ({largest:.4} at t = {at_s:.3} s, plus formation offsets up to {offset}): \
                 genuine samples will be refused as implausible",
                shown(bound)
            )
        })
    }

    /// The shape every node's samples have.
    pub fn family(&self) -> Family {
        Family::of(&self.spec.model)
    }

    /// Number of control periods in the run.
    pub fn steps(&self) -> u64 {
        (self.spec.time.duration_s / self.spec.time.control_dt_s).round() as u64
    }

    fn model_of(&self, id: u32) -> (&ModelSpec, Vec<f64>) {
        let over = self.spec.agents.iter().find(|a| a.node == id);
        let model = over
            .and_then(|a| a.model.as_ref())
            .unwrap_or(&self.spec.model);
        let initial = over
            .and_then(|a| a.initial.clone())
            .unwrap_or_else(|| model.initial().to_vec());
        let n = Family::of(model).state_len();
        (
            model,
            if initial.is_empty() {
                vec![0.0; n]
            } else {
                initial
            },
        )
    }

    /// Formation offset `o_i` of node `id` (`[[agents]] offset`), zero-padded to
    /// [`MAX_DIM`] components; zero for the leader (id 0) and for nodes without one.
    pub fn offset(&self, id: u32) -> [f64; MAX_DIM] {
        let mut o = [0.0; MAX_DIM];
        if let Some(v) = self
            .spec
            .agents
            .iter()
            .find(|a| a.node == id)
            .and_then(|a| a.offset.as_ref())
        {
            for (o, v) in o.iter_mut().zip(v) {
                *o = *v;
            }
        }
        o
    }

    /// Whether any node has a formation offset.
    pub fn has_formation(&self) -> bool {
        self.spec.agents.iter().any(|a| a.offset.is_some())
    }

    /// The controller node `id` runs: its `[[agents]] controller`, else the default.
    fn controller_of(&self, id: u32) -> &ControllerSpec {
        self.spec
            .agents
            .iter()
            .find(|a| a.node == id)
            .and_then(|a| a.controller.as_ref())
            .unwrap_or(&self.spec.controller)
    }

    /// The draw of node `id`'s net for `purpose` (its seed derived from both).
    fn flnn_config(nn: &NnSpec, id: u32, purpose: &[u8]) -> FlnnConfig {
        FlnnConfig {
            neurons: nn.neurons,
            basis: nn.basis,
            v_scale: nn.v_scale,
            bias: nn.bias,
            seed: seed::derive(nn.feature_seed, id, purpose),
        }
    }

    /// Builds follower `id` (1..=N): true plant, controller with its nominal model and NN,
    /// initial state and seeded disturbance.
    pub fn build_node(&self, id: u32) -> Result<Box<dyn Node>, ScenarioError> {
        if id == 0 || id as usize > self.spec.graph.nodes {
            return Err(ScenarioError::new(
                "node",
                format!(
                    "{id} is not a follower of this scenario (1..={})",
                    self.spec.graph.nodes
                ),
            ));
        }
        let (model, x0) = self.model_of(id);
        let substeps = self.spec.time.plant_substeps;
        let disturbance = Disturbance::new(
            self.spec.disturbance,
            seed::derive(self.spec.seed, id, b"noise"),
        );
        Ok(match model {
            ModelSpec::BcfEx1 { variant, .. } => {
                let plant = bcf_ex1::follower(*variant)
                    .map_err(|e| ScenarioError::new("model.variant", e))?;
                self.brunovsky::<3>(id, Box::new(plant), &x0, substeps, disturbance)?
            }
            ModelSpec::CartPole { params, .. } => {
                self.brunovsky::<2>(id, Box::new(CartPole(*params)), &x0, substeps, disturbance)?
            }
            ModelSpec::DcMotor { params, .. } => {
                self.brunovsky::<2>(id, Box::new(DcMotor(*params)), &x0, substeps, disturbance)?
            }
            ModelSpec::Integrator { order, .. } => match order {
                1 => self.brunovsky::<1>(id, Box::new(Integrator), &x0, substeps, disturbance)?,
                2 => self.brunovsky::<2>(id, Box::new(Integrator), &x0, substeps, disturbance)?,
                _ => self.brunovsky::<3>(id, Box::new(Integrator), &x0, substeps, disturbance)?,
            },
            ModelSpec::Pendulum {
                nominal,
                uncertainty,
                ..
            } => self.mechanical::<1, _>(
                id,
                (
                    Pendulum(perturbed(nominal, uncertainty)),
                    Pendulum(*nominal),
                ),
                &x0,
                disturbance,
            )?,
            ModelSpec::MassSpringDamper {
                nominal,
                uncertainty,
                ..
            } => self.mechanical::<1, _>(
                id,
                (
                    MassSpringDamper(perturbed(nominal, uncertainty)),
                    MassSpringDamper(*nominal),
                ),
                &x0,
                disturbance,
            )?,
            ModelSpec::TwoLink {
                nominal,
                uncertainty,
                ..
            } => self.mechanical::<2, _>(
                id,
                (TwoLink(perturbed(nominal, uncertainty)), TwoLink(*nominal)),
                &x0,
                disturbance,
            )?,
            ModelSpec::Auv {
                params, nominal, ..
            } => {
                let known = match nominal {
                    AuvNominal::RigidBody => params.rigid_body(),
                    AuvNominal::Exact => *params,
                };
                self.mechanical::<6, _>(id, (Auv::new(*params), Auv::new(known)), &x0, disturbance)?
            }
        })
    }

    fn brunovsky<const M: usize>(
        &self,
        id: u32,
        plant: Box<dyn Brunovsky<M>>,
        x0: &[f64],
        substeps: u32,
        disturbance: Disturbance,
    ) -> Result<Box<dyn Node>, ScenarioError> {
        let law = match self.controller_of(id) {
            ControllerSpec::BcfNeuroAdaptive { gains, nn } => {
                let q = self
                    .graph()
                    .lyapunov_q()
                    .map_err(|e| ScenarioError::new("graph", e.to_string()))?;
                BrunovskyLaw::NeuroAdaptive {
                    gains: gains.clone(),
                    tuning: BcfTuning {
                        p_i: 1.0 / q[id as usize - 1],
                        d_plus_b: 0.0,
                        f_gain: gains.f_gain,
                        g_gain: gains.g_gain,
                        kappa: gains.kappa,
                    },
                    adaptive: Box::new(BcfAdaptive::new(
                        M,
                        (
                            &Self::flnn_config(nn, id, b"bcf_f"),
                            &Self::flnn_config(nn, id, b"bcf_g"),
                        ),
                        (nn.w_f0, nn.w_g0),
                    )),
                }
            }
            ControllerSpec::Consensus(g) => BrunovskyLaw::Consensus(g.clone()),
            _ => {
                return Err(ScenarioError::new(
                    "controller.kind",
                    "a Brunovsky model needs bcf_neuro_adaptive or consensus",
                ))
            }
        };
        Ok(Box::new(BrunovskyNode::<M>::new(
            id,
            plant,
            law,
            SVector::from_column_slice(x0),
            substeps,
            disturbance,
        )))
    }

    fn mechanical<const N: usize, P: Mechanical<N> + 'static>(
        &self,
        id: u32,
        models: (P, P),
        x0: &[f64],
        disturbance: Disturbance,
    ) -> Result<Box<dyn Node>, ScenarioError> {
        let (law, nn) = match self.controller_of(id) {
            ControllerSpec::PchNeuroAdaptive { gains, nn } => (PchLaw::<N>::new(gains), Some(nn)),
            ControllerSpec::PchNominal { gains } => (PchLaw::<N>::nominal(gains), None),
            _ => {
                return Err(ScenarioError::new(
                    "controller.kind",
                    "a mechanical model needs pch_neuro_adaptive or pch_nominal",
                ))
            }
        };
        let law = law.map_err(|e| ScenarioError::new("controller", e))?;
        let adaptive = nn.map(|nn| {
            let nets: Vec<FlnnConfig> = (0..N)
                .map(|k| Self::flnn_config(nn, id, format!("pch_{k}").as_bytes()))
                .collect();
            PchAdaptive::new(
                &nets,
                nn.learning_rate,
                nn.kappa,
                nn.include_reference_acceleration,
            )
        });
        let state = MechState {
            q: SVector::from_column_slice(&x0[..N]),
            v: SVector::from_column_slice(&x0[N..2 * N]),
        };
        Ok(Box::new(MechNode::new(
            id,
            models,
            law,
            adaptive,
            state,
            self.spec.time.plant_substeps,
            disturbance,
        )))
    }

    /// The network the followers' inboxes sit on: the `[netem]` section with its master
    /// seed, derived from the scenario seed (same seed, same verdicts bit for bit).
    pub fn network(&self) -> Option<Network<'_>> {
        self.spec.netem.as_ref().map(|netem| Network {
            netem,
            seed: seed::derive(self.spec.seed, 0, b"netem"),
        })
    }

    /// The receive side of follower `id` (1..=N): its in-edges and pin over the whole
    /// switching schedule (weights switched at each switch), netem links when the scenario
    /// has a `[netem]` section, and the `[robustness]` policy.
    pub fn build_inbox(&self, id: u32) -> Result<Inbox, ScenarioError> {
        let graph = self.graph();
        if id == 0 || id as usize > graph.n() {
            return Err(ScenarioError::new(
                "node",
                format!(
                    "{id} is not a follower of this scenario (1..={})",
                    graph.n()
                ),
            ));
        }
        let f = self.family();
        let topology = self.topology();
        let (edges, pin) = topology.in_edges(id);
        Inbox::new(
            id,
            (&edges, pin),
            (f.dim(), f.orders()),
            self.spec.time.control_dt_s,
            self.network(),
            self.spec.robustness.policy(),
        )
        .map(|inbox| {
            let inbox = inbox.with_weight_switches(topology.weight_switches(id));
            if self.has_formation() {
                inbox.with_formation(self.offset(id), |j| self.offset(j))
            } else {
                inbox
            }
        })
        .map_err(|e| ScenarioError::new(format!("netem.{}", e.field), e.to_string()))
    }

    /// The leader, publishing samples of this scenario's shape.
    pub fn build_leader(&self) -> Leader {
        let f = self.family();
        let motion = match &self.spec.leader {
            LeaderSpec::Sinusoids { components } => LeaderMotion::Sinusoids(components.clone()),
            LeaderSpec::Constant { value } => LeaderMotion::Sinusoids(
                value
                    .iter()
                    .map(|&offset| Sinusoid {
                        amplitude: 0.0,
                        omega: 0.0,
                        phase: 0.0,
                        offset,
                        rate: 0.0,
                    })
                    .collect(),
            ),
            LeaderSpec::Ex1 { initial } => LeaderMotion::Ex1 {
                x: Vector3::from_column_slice(initial),
            },
        };
        Leader::new(motion, f.dim(), f.orders(), self.spec.time.plant_substeps)
    }
}
