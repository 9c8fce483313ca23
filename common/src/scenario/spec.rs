//! The typed scenario: one struct per TOML table.

use crate::controllers::bcf::BcfGains;
use crate::controllers::consensus::ConsensusGains;
use crate::controllers::pch_tracking::{NominalPchGains, PchGains};
use crate::disturbance::DisturbanceSpec;
use crate::graph::{Edge, Pin};
use crate::models::auv::AuvParams;
use crate::models::cart_pole::CartPoleParams;
use crate::models::linear_pch::DcMotorParams;
use crate::models::mass_spring_damper::MassSpringDamperParams;
use crate::models::pendulum::PendulumParams;
use crate::models::two_link::TwoLinkParams;
use crate::nn::flnn::Basis;
use crate::node::inbox::{RxPolicy, StalePolicy};
use crate::node::leader::Sinusoid;
use serde::{Deserialize, Serialize};

/// A whole scenario file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Short name, used in Zenoh key expressions and file names (letters, digits, `_`, `-`).
    pub name: String,
    /// Free text: what the scenario reproduces.
    #[serde(default)]
    pub description: String,
    /// Master seed of every random stream (noise, NN features unless given apart).
    pub seed: u64,
    /// Horizon and step sizes.
    pub time: TimeSpec,
    /// Communication digraph.
    pub graph: GraphSpec,
    /// Leader trajectory.
    pub leader: LeaderSpec,
    /// Default follower model (per-node changes in `agents`).
    pub model: ModelSpec,
    /// Controller run by every follower.
    pub controller: ControllerSpec,
    /// Disturbance `xi_i` on every follower's input.
    #[serde(default)]
    pub disturbance: DisturbanceSpec,
    /// Per-node overrides of the model or the initial state.
    #[serde(default)]
    pub agents: Vec<AgentSpec>,
    /// How summaries are computed.
    #[serde(default)]
    pub metrics: MetricsSpec,
    /// Network impairment on the edges (`[netem]`, the netem crate's format: `default`,
    /// `[[netem.edges]]` rules, outages, intermittent, `[[netem.switches]]`); node 0 is the
    /// leader, so the pin of node i is edge `0 -> i`. Times are scenario seconds. Absent:
    /// perfect links, and results identical to a run without the section.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub netem: Option<netem::NetemConfig>,
    /// Receive-side robustness options (THEORY.md 5).
    #[serde(default)]
    pub robustness: RobustnessSpec,
}

/// What a follower does with late, missing or absent neighbour data (THEORY.md 5). The
/// defaults change nothing on a perfect network.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustnessSpec {
    /// `"hold"` (default): the law uses the latest sample as received, `x_j(t - age)`;
    /// `"extrapolate"`: each order advanced over the sample's age with the sender's
    /// published derivatives (`q + q' age + q'' age^2 / 2`, ...) before (3.5), (5.3), (5.8).
    pub stale: StalePolicy,
    /// Age (s) beyond which a link's latest sample no longer counts: the link is absent,
    /// and `d_i + b_i`, the NLSR (5.8) and the chapter-3 weight `p_i` of (3.31-3.32)
    /// (Lemma 3.1 on the live links) are formed over the live links only. Absent: a sample
    /// counts however old it is (the thesis's static graph).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link_timeout_s: Option<f64>,
    /// Processing delay: the controller reads its own state as old as its neighbours'
    /// samples (their weighted mean age), `x_j(t - tau) - x_i(t - tau)` as in the classical
    /// delay margin (THEORY.md 6). Default false: the own state is current.
    pub processing_delay: bool,
    /// Largest magnitude a neighbour's state value (any component, any order, in the
    /// state's units: rad, rad/s, rad/s^2 for an arm) may have: a sample beyond it is
    /// refused as `implausible` (counted and logged as rejected), as validation against
    /// the plant's envelope refuses a corrupted value that still decodes (a flipped
    /// exponent bit). It bounds the states as published (in a formation they include
    /// each agent's offset), the leader's pin samples too, every order (a sinusoid's third derivative is
    /// `A w^3`): set it above every state of the run, or a genuine sample is refused
    /// (counted, so a bound set too low shows in the rejections; loading warns when the
    /// leader's samples over the run, plus the formation offsets, pass it). Absent: no
    /// bound.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_abs_state: Option<f64>,
}

impl RobustnessSpec {
    /// The inbox policy these options select.
    pub fn policy(&self) -> RxPolicy {
        RxPolicy {
            stale: self.stale,
            link_timeout_s: self.link_timeout_s,
            processing_delay: self.processing_delay,
            max_abs_state: self.max_abs_state,
        }
    }
}

/// Horizon and step sizes.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    /// Run length, s.
    pub duration_s: f64,
    /// Control period: the controller runs and the state is published once per period, s.
    pub control_dt_s: f64,
    /// RK4 steps of the plant inside one control period (control held), >= 1.
    #[serde(default = "one_u32")]
    pub plant_substeps: u32,
}

fn one_u32() -> u32 {
    1
}

/// The digraph: `nodes` followers 1..=nodes, edges `from -> to`, leader pins.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSpec {
    /// Number of followers N.
    pub nodes: usize,
    /// Directed edges between followers.
    #[serde(default)]
    pub edges: Vec<Edge>,
    /// Followers the leader sends to, with gains `b_i`.
    pub pins: Vec<Pin>,
    /// Switching topology: whole digraphs (`[[graph.schedule]]`) that replace this one
    /// from their `at_s` on, in time order (THEORY.md 5). Empty: a fixed graph.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub schedule: Vec<GraphPhaseSpec>,
}

/// One entry of the switching schedule: from `at_s` (s, scenario time, in (0, horizon])
/// on, the followers communicate over `edges` and the leader pins `pins`. A phase without
/// a spanning tree rooted at the leader is allowed (jointly connected switching can still
/// synchronise); loading it warns.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphPhaseSpec {
    /// Switching time, s.
    pub at_s: f64,
    /// Directed edges between followers in this phase.
    #[serde(default)]
    pub edges: Vec<Edge>,
    /// Pinned followers in this phase.
    #[serde(default)]
    pub pins: Vec<Pin>,
}

/// The leader's motion.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LeaderSpec {
    /// One sinusoid per position component.
    Sinusoids {
        /// `offset + amplitude sin(omega t + phase)` per component.
        components: Vec<Sinusoid>,
    },
    /// A constant position per component.
    Constant {
        /// Positions.
        value: Vec<f64>,
    },
    /// The autonomous leader of example 3.4.1.
    Ex1 {
        /// `x_0(0)`, three values. **[choice]**: not given by the thesis.
        initial: Vec<f64>,
    },
}

/// A follower's plant.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSpec {
    /// One of the five followers of example 3.4.1 (state x1, x2, x3).
    BcfEx1 {
        /// 1..=5.
        variant: u8,
        /// Initial state (3 values; default zeros).
        #[serde(default)]
        initial: Vec<f64>,
    },
    /// Cart-pole of example 3.4.2 (state: angle rad, rate rad/s). The controller does
    /// not know these parameters: the NN learns `f` and `g`.
    CartPole {
        /// Table 3.2 parameters.
        params: CartPoleParams,
        /// Initial state (2 values).
        #[serde(default)]
        initial: Vec<f64>,
    },
    /// Permanent-magnet DC motor, speed-controlled (state: speed rad/s, its derivative
    /// rad/s^2; input the armature voltage, V), in the Brunovsky form of its linear PCH
    /// model (`common::models::dc_motor`). The controller does not know these
    /// parameters: the NN learns `f` and `g`.
    DcMotor {
        /// True motor parameters.
        params: DcMotorParams,
        /// Initial [w, w'] (default at rest, no current).
        #[serde(default)]
        initial: Vec<f64>,
    },
    /// Integrator chain `x^(order) = u`.
    Integrator {
        /// 1 (single) ..= 3.
        order: usize,
        /// Initial state (`order` values).
        #[serde(default)]
        initial: Vec<f64>,
    },
    /// Simple pendulum (4.6.1). State q (rad), q' (rad/s).
    Pendulum {
        /// Controller's parameters.
        nominal: PendulumParams,
        /// True = nominal x (1 + fraction), per parameter (1.0 = +100 %).
        #[serde(default)]
        uncertainty: PendulumParams,
        /// Initial [q, q'].
        #[serde(default)]
        initial: Vec<f64>,
    },
    /// Two-link planar arm (4.6.2, 5.6). State q1, q2 (rad), q1', q2' (rad/s).
    TwoLink {
        /// Controller's parameters.
        nominal: TwoLinkParams,
        /// True = nominal x (1 + fraction).
        #[serde(default)]
        uncertainty: TwoLinkParams,
        /// Initial [q1, q2, q1', q2'].
        #[serde(default)]
        initial: Vec<f64>,
    },
    /// 6-DOF underwater vehicle (4.7) in earth-fixed coordinates: state
    /// `eta = (x, y, z, phi, theta, psi)` (m, rad; NED, z down) and `eta'`; input the
    /// earth-frame generalised force `tau_eta` (N, N m), see `common::models::auv`.
    Auv {
        /// The true vehicle (REMUS 100: `common::models::auv::AuvParams::remus100`).
        params: AuvParams,
        /// What the controller's model of it is.
        #[serde(default)]
        nominal: AuvNominal,
        /// Initial `[eta, eta']` (12 values).
        #[serde(default)]
        initial: Vec<f64>,
    },
    /// Mass-spring-damper (2.3). State q (m), q' (m/s).
    MassSpringDamper {
        /// Controller's parameters.
        nominal: MassSpringDamperParams,
        /// True = nominal x (1 + fraction).
        #[serde(default)]
        uncertainty: MassSpringDamperParams,
        /// Initial [q, q'].
        #[serde(default)]
        initial: Vec<f64>,
    },
}

/// The model an AUV's controller uses for the canonical transformation's feedback
/// `beta` (section 4.7).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AuvNominal {
    /// The rigid body and its hydrostatics only, no added mass, no drag: the NN learns
    /// `F_beta`, which holds the rest of `beta` (section 4.7's NN-based canonical
    /// transformation).
    #[default]
    RigidBody,
    /// The vehicle exactly.
    Exact,
}

/// Per-node overrides. A node may have another model than the default, even of another
/// family (a mixed fleet), provided its samples have the same shape (position components
/// and derivative orders) so that neighbours can read each other, and a controller for
/// its family.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    /// Which follower, 1..=N.
    pub node: u32,
    /// Replaces the default model for this node.
    #[serde(default)]
    pub model: Option<ModelSpec>,
    /// Replaces the model's initial state for this node.
    #[serde(default)]
    pub initial: Option<Vec<f64>>,
    /// Replaces the default controller for this node: a mixed fleet, whose nodes run the
    /// law their plant needs (a chapter-3 cart-pole beside a chapter-4 pendulum). Same
    /// format as `[controller]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerSpec>,
    /// Formation offset `o_i` (THEORY.md 5, thesis 6.3.1): the node tracks the leader's
    /// position plus `o_i` (one value per position component, in the model's position
    /// units, rad or m), its errors (3.5), (5.3) formed on `x_i - o_i`. Absent: 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<Vec<f64>>,
}

/// Shape and initialisation of the NNs.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NnSpec {
    /// Hidden neurons per net (thesis: 6).
    #[serde(default = "six")]
    pub neurons: usize,
    /// Activation (chapter 3: sigmoid; chapters 4-5: tanh).
    pub basis: Basis,
    /// Random input weights (and biases) are uniform in `[-v_scale, v_scale]`.
    /// **[choice]**: the thesis only says "random".
    #[serde(default = "one_f64")]
    pub v_scale: f64,
    /// Random bias per neuron. **[choice]**.
    #[serde(default = "yes")]
    pub bias: bool,
    /// Seed of the random input weights, apart from the noise seed so that feature
    /// draws can be varied alone (THEORY.md: results depend on it).
    pub feature_seed: u64,
    /// PCH only: `Gamma = learning_rate I` of (4.17).
    #[serde(default = "one_f64")]
    pub learning_rate: f64,
    /// PCH only: e-modification `kappa` of (4.17).
    #[serde(default = "kappa")]
    pub kappa: f64,
    /// PCH only: feed `q_d''` into the NN input (see THEORY.md 4 for why the distributed
    /// scenarios do not).
    #[serde(default)]
    pub include_reference_acceleration: bool,
    /// BCF only: `W_f(0)` entries (3.4.1: 0).
    #[serde(default)]
    pub w_f0: f64,
    /// BCF only: `W_g(0)` entries (3.4.1: 1).
    #[serde(default = "one_f64")]
    pub w_g0: f64,
}

fn six() -> usize {
    6
}
fn one_f64() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}
fn kappa() -> f64 {
    0.001
}

/// The controller every follower runs. In TOML: a `kind` plus the law's gains at the
/// same level (so `--set controller.ip_filter=false` works) and an `nn` table.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "toml::Table", into = "toml::Table")]
pub enum ControllerSpec {
    /// `bcf_neuro_adaptive`: chapter 3.
    BcfNeuroAdaptive {
        /// Law constants.
        gains: BcfGains,
        /// NNs.
        nn: NnSpec,
    },
    /// `pch_neuro_adaptive`: chapters 4-5, L2 neuro-adaptive with optional IP filter.
    PchNeuroAdaptive {
        /// Law constants.
        gains: PchGains,
        /// NNs.
        nn: NnSpec,
    },
    /// `pch_nominal`: the nominal distributed PCH controller (5.18-5.19), no NN.
    PchNominal {
        /// Law constants.
        gains: NominalPchGains,
    },
    /// `consensus`: pinned consensus for integrators.
    Consensus(ConsensusGains),
}

impl TryFrom<toml::Table> for ControllerSpec {
    type Error = String;

    fn try_from(mut t: toml::Table) -> Result<Self, String> {
        let kind = match t.remove("kind") {
            Some(toml::Value::String(k)) => k,
            Some(other) => return Err(format!("`kind` must be a string (got {other})")),
            None => return Err(
                "missing `kind` (bcf_neuro_adaptive, pch_neuro_adaptive, pch_nominal, consensus)"
                    .into(),
            ),
        };
        let nn = t.remove("nn");
        // Errors inside the table start with the path they are at (`nn.neurons: ...`),
        // which the loader moves into the error's field (`controller.nn.neurons`).
        fn parse<T: serde::de::DeserializeOwned>(
            v: toml::Value,
            prefix: &str,
        ) -> Result<T, String> {
            serde_path_to_error::deserialize(v).map_err(|e| {
                let path = e.path().to_string();
                let message = e.inner().message();
                match (prefix, path.as_str()) {
                    ("", ".") => message.to_owned(),
                    (_, ".") => format!("{prefix}: {message}"),
                    ("", _) => format!("{path}: {message}"),
                    _ => format!("{prefix}.{path}: {message}"),
                }
            })
        }
        let parse_nn = |nn: Option<toml::Value>| -> Result<NnSpec, String> {
            parse(nn.ok_or("missing table `nn`")?, "nn")
        };
        fn gains<T: serde::de::DeserializeOwned>(t: toml::Table) -> Result<T, String> {
            parse(toml::Value::Table(t), "")
        }
        let no_nn = |nn: &Option<toml::Value>| {
            if nn.is_some() {
                Err(format!("kind `{kind}` has no NN: remove table `nn`"))
            } else {
                Ok(())
            }
        };
        match kind.as_str() {
            "bcf_neuro_adaptive" => Ok(ControllerSpec::BcfNeuroAdaptive {
                gains: gains(t)?,
                nn: parse_nn(nn)?,
            }),
            "pch_neuro_adaptive" => Ok(ControllerSpec::PchNeuroAdaptive {
                gains: gains(t)?,
                nn: parse_nn(nn)?,
            }),
            "pch_nominal" => {
                no_nn(&nn)?;
                Ok(ControllerSpec::PchNominal { gains: gains(t)? })
            }
            "consensus" => {
                no_nn(&nn)?;
                Ok(ControllerSpec::Consensus(gains(t)?))
            }
            other => Err(format!(
                "unknown controller kind `{other}` (expected bcf_neuro_adaptive, pch_neuro_adaptive, pch_nominal, consensus)"
            )),
        }
    }
}

impl From<ControllerSpec> for toml::Table {
    fn from(c: ControllerSpec) -> toml::Table {
        fn table<T: Serialize>(v: &T) -> toml::Table {
            toml::Table::try_from(v).unwrap_or_default()
        }
        let (kind, mut t, nn) = match &c {
            ControllerSpec::BcfNeuroAdaptive { gains, nn } => {
                ("bcf_neuro_adaptive", table(gains), Some(table(nn)))
            }
            ControllerSpec::PchNeuroAdaptive { gains, nn } => {
                ("pch_neuro_adaptive", table(gains), Some(table(nn)))
            }
            ControllerSpec::PchNominal { gains } => ("pch_nominal", table(gains), None),
            ControllerSpec::Consensus(g) => ("consensus", table(g), None),
        };
        t.insert("kind".into(), toml::Value::String(kind.into()));
        if let Some(nn) = nn {
            t.insert("nn".into(), toml::Value::Table(nn));
        }
        t
    }
}

/// How summaries are computed.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsSpec {
    /// The "tail" window is the last `tail_fraction` of the horizon (issue contract: 0.25).
    pub tail_fraction: f64,
}

impl Default for MetricsSpec {
    fn default() -> Self {
        MetricsSpec {
            tail_fraction: 0.25,
        }
    }
}
