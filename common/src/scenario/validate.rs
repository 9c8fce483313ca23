//! Semantic checks of a scenario, each naming the field and the offending value. Range
//! checks are written so that NaN fails them.

use super::{ControllerSpec, Family, LeaderSpec, ModelSpec, ScenarioError, ScenarioSpec};
use crate::controllers::pch_tracking::PchGains;
use crate::disturbance::DisturbanceSpec;
use crate::graph::{Digraph, GraphError};
use crate::node::inbox::{
    link_periods, own_history_span_s, worst_delay_s, LINK_SLACK_PERIODS, OWN_HISTORY_S,
};
use crate::scenario::NnSpec;
use crate::topology::Topology;

type Check = Result<(), ScenarioError>;

/// Rejects NaN anywhere in the tree, naming where (a NaN gain would otherwise pass
/// through every later check silently).
pub fn reject_non_finite(t: &toml::Table) -> Check {
    fn walk(v: &toml::Value, path: &str) -> Check {
        match v {
            toml::Value::Float(f) if f.is_nan() => {
                Err(ScenarioError::new(path, "is NaN; give a number"))
            }
            toml::Value::Table(t) => t.iter().try_for_each(|(k, v)| {
                walk(
                    v,
                    &if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    },
                )
            }),
            toml::Value::Array(a) => a
                .iter()
                .enumerate()
                .try_for_each(|(i, v)| walk(v, &format!("{path}.{i}"))),
            _ => Ok(()),
        }
    }
    t.iter().try_for_each(|(k, v)| walk(v, k))
}

/// `v` as a message shows it: as written when short, in exponent form when its decimal
/// expansion would be long (`1e-300`, not three hundred digits).
pub fn shown(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= 16 {
        plain
    } else {
        format!("{v:e}")
    }
}

fn positive(field: &str, v: f64) -> Check {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ScenarioError::new(
            field,
            format!("must be a positive finite number (got {})", shown(v)),
        ))
    }
}

fn non_negative(field: &str, v: f64) -> Check {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ScenarioError::new(
            field,
            format!("must be a finite number >= 0 (got {})", shown(v)),
        ))
    }
}

fn finite(field: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ScenarioError::new(
            field,
            format!("must be finite (got {})", shown(v)),
        ))
    }
}

/// Longest scenario name: it is part of Zenoh key expressions and of file names.
pub const MAX_NAME_LEN: usize = 64;

/// Most control periods a run may have (`time.duration_s / time.control_dt_s`): about 28
/// hours at 1 kHz, and a bound on what loading and a run can be asked to do.
pub const MAX_PERIODS: u64 = 100_000_000;

/// Most RK4 steps of the plant per control period (`time.plant_substeps`).
pub const MAX_SUBSTEPS: u32 = 10_000;

/// Most RK4 steps of a plant over the run (periods x `time.plant_substeps`): each bound
/// alone allows 1e12.
pub const MAX_PLANT_STEPS: f64 = 1e9;

/// Most control periods a buffer sized by a time may hold: a netem link's worst delay, or
/// the own-state history of `robustness.processing_delay`, over `time.control_dt_s`. Each
/// is allocated when the node is built (nothing grows in the loop), about 200 bytes per
/// period, twice for a link (duplicates): 100 s at 1 kHz.
pub const MAX_BUFFERED_PERIODS: f64 = 100_000.0;

/// Most control periods all the links of a run may hold together, each link's worst delay
/// plus its [`LINK_SLACK_PERIODS`] (the simulator builds them all in one process, about
/// 460 MB at this bound, two 232-byte samples a period; each link alone may hold
/// [`MAX_BUFFERED_PERIODS`], and a 30-node complete digraph has 870 links). Checked for
/// every binary, as every check is, though an agent holds only its own in-links.
pub const MAX_BUFFERED_PERIODS_TOTAL: f64 = 1_000_000.0;

/// Most phases of `[[graph.schedule]]`.
pub const MAX_PHASES: usize = 10_000;

/// Most entries of the dense weight matrices the phases keep (phases x nodes^2): 80 MB.
pub const MAX_PHASE_ENTRIES: usize = 10_000_000;

/// Largest `controller.nn.v_scale`, the bound of the random input weights and biases.
pub const MAX_V_SCALE: f64 = 1e6;

/// Index of the pitch angle `theta` in a 6-DOF vehicle's state `[x, y, z, phi, theta,
/// psi, ...]`.
const AUV_PITCH: usize = 4;

/// Largest |pitch| of a 6-DOF vehicle's initial attitude, rad: `J(eta)` (4.7) is singular
/// at +-pi/2 (`cos theta = 0`).
pub const MAX_PITCH_RAD: f64 = std::f64::consts::FRAC_PI_2 - 1e-3;

/// Every check that needs more than the types; gives the digraph and its switching
/// schedule it built on the way, which the scenario keeps (built once, not once per
/// follower: a schedule of 150 phases of 254 nodes took 20 s to build 254 times).
pub fn check(s: &ScenarioSpec) -> Result<Topology, ScenarioError> {
    if s.name.is_empty()
        || s.name.len() > MAX_NAME_LEN
        || !s
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(ScenarioError::new(
            "name",
            format!("`{}` must be 1 to {MAX_NAME_LEN} letters, digits, `_` or `-` (it is part of key expressions and file names)", s.name.chars().take(80).collect::<String>()),
        ));
    }
    positive("time.duration_s", s.time.duration_s)?;
    positive("time.control_dt_s", s.time.control_dt_s)?;
    if s.time.control_dt_s > s.time.duration_s {
        return Err(ScenarioError::new(
            "time.control_dt_s",
            format!(
                "{} s is longer than the run ({} s)",
                shown(s.time.control_dt_s),
                shown(s.time.duration_s)
            ),
        ));
    }
    let periods = s.time.duration_s / s.time.control_dt_s;
    if periods > MAX_PERIODS as f64 {
        return Err(ScenarioError::new(
            "time.duration_s",
            format!(
                "{} s of {} s periods is {periods:.3e} periods; at most {MAX_PERIODS:.0e} are \
                 supported (about 28 h at 1 kHz)",
                shown(s.time.duration_s),
                shown(s.time.control_dt_s)
            ),
        ));
    }
    if !(1..=MAX_SUBSTEPS).contains(&s.time.plant_substeps) {
        return Err(ScenarioError::new(
            "time.plant_substeps",
            format!(
                "must be 1 to {MAX_SUBSTEPS} (got {})",
                s.time.plant_substeps
            ),
        ));
    }
    let plant_steps = periods * f64::from(s.time.plant_substeps);
    if plant_steps > MAX_PLANT_STEPS {
        return Err(ScenarioError::new(
            "time.plant_substeps",
            format!(
                "{} substeps in each of {periods:.3e} periods is {plant_steps:.3e} plant steps \
                 per node; at most {MAX_PLANT_STEPS:.0e} are supported",
                s.time.plant_substeps
            ),
        ));
    }
    if !(s.metrics.tail_fraction > 0.0 && s.metrics.tail_fraction <= 1.0) {
        return Err(ScenarioError::new(
            "metrics.tail_fraction",
            format!("must be in (0, 1] (got {})", s.metrics.tail_fraction),
        ));
    }
    let g = Digraph::new(s.graph.nodes, &s.graph.edges, &s.graph.pins)
        .map_err(|e| graph_error("graph", &e))?;
    g.lyapunov_q()
        .map_err(|e| ScenarioError::new("graph", e.to_string()))?;
    let switches = check_schedule(s)?;

    let family = check_model("model", &s.model)?;
    let mut seen = std::collections::BTreeSet::new();
    for (k, a) in s.agents.iter().enumerate() {
        let field = format!("agents.{k}");
        if a.node == 0 || a.node as usize > s.graph.nodes {
            return Err(ScenarioError::new(
                format!("{field}.node"),
                format!("{} is not a follower (1..={})", a.node, s.graph.nodes),
            ));
        }
        if !seen.insert(a.node) {
            return Err(ScenarioError::new(
                format!("{field}.node"),
                format!("node {} is listed twice", a.node),
            ));
        }
        let model = a.model.as_ref().unwrap_or(&s.model);
        let f = check_model(&format!("{field}.model"), model)?;
        if f.shape() != family.shape() {
            return Err(ScenarioError::new(
                format!("{field}.model"),
                format!(
                    "is a {f}, whose samples carry {}, but the default model is a {family}, \
                     whose samples carry {}: neighbours must exchange states of one shape",
                    shape_text(f),
                    shape_text(family)
                ),
            ));
        }
        match &a.controller {
            Some(c) => check_controller(c, f).map_err(|e| ScenarioError {
                field: e
                    .field
                    .replacen("controller", &format!("{field}.controller"), 1),
                ..e
            })?,
            None if f != family => check_controller(&s.controller, f).map_err(|e| {
                ScenarioError::new(
                    format!("{field}.controller"),
                    format!(
                        "missing: the default controller does not fit this node's {f} ({})",
                        e.message
                    ),
                )
            })?,
            None => {}
        }
        if let Some(init) = &a.initial {
            check_initial(&format!("{field}.initial"), init, model)?;
        }
        if let Some(offset) = &a.offset {
            check_offset(&format!("{field}.offset"), offset, family)?;
        }
    }
    check_leader(&s.leader, &s.model, s.time.duration_s)?;
    check_controller(&s.controller, family)?;
    check_netem(s)?;
    if let Some(timeout) = s.robustness.link_timeout_s {
        positive("robustness.link_timeout_s", timeout)?;
        if timeout > s.time.duration_s {
            return Err(ScenarioError::new(
                "robustness.link_timeout_s",
                format!(
                    "{timeout} s is longer than the run (time.duration_s = {} s): it never \
                     fires; leave it out for no timeout",
                    s.time.duration_s
                ),
            ));
        }
    }
    check_own_history(s)?;
    if let Some(bound) = s.robustness.max_abs_state {
        positive("robustness.max_abs_state", bound)?;
    }
    match s.disturbance {
        DisturbanceSpec::None => {}
        DisturbanceSpec::Gaussian { std } => non_negative("disturbance.std", std)?,
        DisturbanceSpec::Uniform { amplitude } => non_negative("disturbance.amplitude", amplitude)?,
    }
    Ok(Topology::new(g, switches))
}

/// What a sample of `family` carries, in words.
fn shape_text(family: Family) -> String {
    let (dim, orders) = family.shape();
    format!("{dim} position component(s) with {orders} derivative orders")
}

fn check_offset(field: &str, offset: &[f64], family: Family) -> Check {
    let want = family.dim();
    if offset.len() != want {
        return Err(ScenarioError::new(
            field,
            format!(
                "has {} values; a {family} has {want} position component(s)",
                offset.len()
            ),
        ));
    }
    if let Some(k) = offset.iter().position(|v| !v.is_finite()) {
        return Err(ScenarioError::new(
            field,
            format!("value {k} is not finite ({})", offset[k]),
        ));
    }
    Ok(())
}

/// An initial state of model `m`: empty (zeros) or one finite value per state, and a
/// 6-DOF vehicle's pitch inside (-pi/2, pi/2), where the Euler-angle transformation
/// `J(eta)` (thesis 4.7, `models::auv`) is regular.
fn check_initial(field: &str, init: &[f64], m: &ModelSpec) -> Check {
    let family = Family::of(m);
    let want = family.state_len();
    if !init.is_empty() && init.len() != want {
        return Err(ScenarioError::new(
            field,
            format!("has {} values; a {family} has {want} states", init.len()),
        ));
    }
    init.iter().try_for_each(|v| finite(field, *v))?;
    match (m, init.get(AUV_PITCH)) {
        (ModelSpec::Auv { .. }, Some(&pitch)) => check_pitch(
            field,
            pitch.abs(),
            &format!("pitch (value {AUV_PITCH}) is {pitch} rad"),
        ),
        _ => Ok(()),
    }
}

fn check_params<T: serde::Serialize>(
    field: &str,
    nominal: &T,
    uncertainty: &T,
    may_be_zero: &[&str],
) -> Check {
    let n = toml::Table::try_from(nominal).map_err(|e| ScenarioError::new(field, e.to_string()))?;
    let u =
        toml::Table::try_from(uncertainty).map_err(|e| ScenarioError::new(field, e.to_string()))?;
    for (k, v) in &n {
        let v = v.as_float().unwrap_or(f64::NAN);
        let f = format!("{field}.nominal.{k}");
        if may_be_zero.contains(&k.as_str()) {
            non_negative(&f, v)?;
        } else {
            positive(&f, v)?;
        }
    }
    for (k, v) in &u {
        let v = v.as_float().unwrap_or(f64::NAN);
        if !(v > -1.0 && v.is_finite()) {
            return Err(ScenarioError::new(
                format!("{field}.uncertainty.{k}"),
                format!("must be a fraction > -1 (true = nominal x (1 + fraction)); got {v}"),
            ));
        }
        let nominal = n.get(k).and_then(toml::Value::as_float).unwrap_or(0.0);
        let truth = nominal * (1.0 + v);
        if !truth.is_finite() {
            return Err(ScenarioError::new(
                format!("{field}.uncertainty.{k}"),
                format!("makes the true value nominal x (1 + {v}) = {truth}: not finite"),
            ));
        }
    }
    Ok(())
}

/// [`check_params`] of a model given by its true parameters alone (`params`, no nominal
/// and uncertainty: a chapter-3 plant the controller does not know).
fn check_true_params<T: serde::Serialize + Default>(
    field: &str,
    params: &T,
    may_be_zero: &[&str],
) -> Check {
    check_params(field, params, &T::default(), may_be_zero).map_err(|e| ScenarioError {
        field: e.field.replace(".nominal.", ".params."),
        ..e
    })
}

fn check_model(field: &str, m: &ModelSpec) -> Result<Family, ScenarioError> {
    let family = Family::of(m);
    match m {
        ModelSpec::BcfEx1 { variant, .. } => {
            crate::models::bcf_ex1::follower(*variant)
                .map_err(|e| ScenarioError::new(format!("{field}.variant"), e))?;
        }
        ModelSpec::CartPole { params, .. } => check_true_params(field, params, &[])?,
        ModelSpec::DcMotor { params, .. } => check_true_params(field, params, &["friction"])?,
        ModelSpec::Auv { params, .. } => check_true_params(
            field,
            params,
            &[
                "zg", "added_u", "added_v", "added_w", "added_p", "added_q", "added_r", "added_vr",
                "added_wq", "drag_u", "drag_v", "drag_w", "drag_p", "drag_q", "drag_r",
            ],
        )?,
        ModelSpec::Integrator { order, .. } => {
            if !(1..=3).contains(order) {
                return Err(ScenarioError::new(
                    format!("{field}.order"),
                    format!("must be 1, 2 or 3 (got {order})"),
                ));
            }
        }
        ModelSpec::Pendulum {
            nominal,
            uncertainty,
            ..
        } => check_params(field, nominal, uncertainty, &["damping"])?,
        ModelSpec::TwoLink {
            nominal,
            uncertainty,
            ..
        } => check_params(field, nominal, uncertainty, &["d1", "d2"])?,
        ModelSpec::MassSpringDamper {
            nominal,
            uncertainty,
            ..
        } => check_params(field, nominal, uncertainty, &["damping", "stiffness"])?,
    }
    check_initial(&format!("{field}.initial"), m.initial(), m)?;
    Ok(family)
}

/// A 6-DOF vehicle's pitch that reaches `reach` rad at most (an initial attitude or the
/// leader's reference, `field`; `said` what it is, for the message) stays off +-pi/2.
fn check_pitch(field: &str, reach: f64, said: &str) -> Check {
    if reach > MAX_PITCH_RAD {
        return Err(ScenarioError::new(
            field,
            format!(
                "{said}; |pitch| must be below pi/2 (at most {MAX_PITCH_RAD:.4}), where the \
                 Euler-angle transformation J(eta) is singular"
            ),
        ));
    }
    Ok(())
}

/// [`check_pitch`] of the leader's reference pitch, which reaches `reach` rad.
fn leader_pitch(field: &str, reach: f64) -> Check {
    let said = format!("the reference pitch (component {AUV_PITCH}) reaches {reach:.4} rad");
    check_pitch(field, reach, &said)
}

/// The leader's reference: one component per position component of the followers,
/// finite, and for a 6-DOF vehicle (`model`) a pitch that stays off +-pi/2 over the run
/// (`duration_s`, s).
fn check_leader(l: &LeaderSpec, model: &ModelSpec, duration_s: f64) -> Check {
    let family = Family::of(model);
    let dim = family.dim();
    let count = |n: usize, field: &str| {
        if n == dim {
            Ok(())
        } else {
            Err(ScenarioError::new(
                field,
                format!("has {n} components; the followers have {dim} position components"),
            ))
        }
    };
    match l {
        LeaderSpec::Sinusoids { components } => {
            count(components.len(), "leader.components")?;
            for (k, c) in components.iter().enumerate() {
                for (name, v) in [
                    ("amplitude", c.amplitude),
                    ("omega", c.omega),
                    ("phase", c.phase),
                    ("offset", c.offset),
                    ("rate", c.rate),
                ] {
                    finite(&format!("leader.components.{k}.{name}"), v)?;
                }
            }
            match (model, components.get(AUV_PITCH)) {
                (ModelSpec::Auv { .. }, Some(c)) => {
                    // The largest the reference pitch can reach over the run: its ramp's
                    // larger end plus the sinusoid's amplitude.
                    let ramp_end = c.offset + c.rate * duration_s;
                    let reach = c.offset.abs().max(ramp_end.abs()) + c.amplitude.abs();
                    leader_pitch(&format!("leader.components.{AUV_PITCH}"), reach)
                }
                _ => Ok(()),
            }
        }
        LeaderSpec::Constant { value } => {
            count(value.len(), "leader.value")?;
            value.iter().try_for_each(|v| finite("leader.value", *v))?;
            match (model, value.get(AUV_PITCH)) {
                (ModelSpec::Auv { .. }, Some(pitch)) => leader_pitch("leader.value", pitch.abs()),
                _ => Ok(()),
            }
        }
        LeaderSpec::Ex1 { initial } => {
            if family != (Family::Brunovsky { order: 3 }) {
                return Err(ScenarioError::new(
                    "leader.kind",
                    format!("`ex1` leads third-order Brunovsky followers, not a {family}"),
                ));
            }
            if initial.len() != 3 {
                return Err(ScenarioError::new(
                    "leader.initial",
                    format!("needs 3 values (got {})", initial.len()),
                ));
            }
            initial
                .iter()
                .try_for_each(|v| finite("leader.initial", *v))
        }
    }
}

fn check_nn(nn: &NnSpec) -> Check {
    if !(1..=64).contains(&nn.neurons) {
        return Err(ScenarioError::new(
            "controller.nn.neurons",
            format!("must be 1..=64 (got {})", nn.neurons),
        ));
    }
    positive("controller.nn.v_scale", nn.v_scale)?;
    if nn.v_scale > MAX_V_SCALE {
        return Err(ScenarioError::new(
            "controller.nn.v_scale",
            format!(
                "{:e} is beyond {MAX_V_SCALE:e}: input weights that large saturate every \
                 neuron at any input (the features are then constants)",
                nn.v_scale
            ),
        ));
    }
    non_negative("controller.nn.learning_rate", nn.learning_rate)?;
    non_negative("controller.nn.kappa", nn.kappa)?;
    finite("controller.nn.w_f0", nn.w_f0)?;
    finite("controller.nn.w_g0", nn.w_g0)
}

fn check_pch_shaping(kp: &[f64], c: &[f64], family: Family) -> Check {
    let Family::Mechanical { dof } = family else {
        return Err(ScenarioError::new(
            "controller.kind",
            format!("the PCH tracking law needs a mechanical model, not a {family}"),
        ));
    };
    for (name, v, must_be_positive) in [("kp", kp, true), ("c", c, false)] {
        let field = format!("controller.{name}");
        if v.len() != 1 && v.len() != dof {
            return Err(ScenarioError::new(
                field,
                format!("has {} entries; give 1 or {dof}", v.len()),
            ));
        }
        for x in v {
            if must_be_positive {
                positive(&field, *x)?
            } else {
                non_negative(&field, *x)?
            }
        }
    }
    Ok(())
}

fn check_pch(g: &PchGains, family: Family) -> Check {
    check_pch_shaping(&g.kp, &g.c, family)?;
    positive("controller.gamma_l2", g.gamma_l2)?;
    non_negative("controller.z", g.z)?;
    if let crate::controllers::pch_tracking::L2Penalty::Constant(w) = g.l2_penalty {
        finite("controller.l2_penalty.constant", w)?;
    }
    Ok(())
}

fn check_controller(c: &ControllerSpec, family: Family) -> Check {
    match c {
        ControllerSpec::BcfNeuroAdaptive { gains, nn } => {
            let Family::Brunovsky { order } = family else {
                return Err(ScenarioError::new(
                    "controller.kind",
                    format!("the BCF law needs a Brunovsky model, not a {family}"),
                ));
            };
            if gains.lambda.len() + 1 < order {
                return Err(ScenarioError::new(
                    "controller.lambda",
                    format!(
                        "needs {} entries for order {order} (got {})",
                        order - 1,
                        gains.lambda.len()
                    ),
                ));
            }
            // Positive coefficients: necessary for a Hurwitz sliding surface (3.8), and
            // sufficient up to order 3.
            for l in &gains.lambda {
                positive("controller.lambda", *l)?;
            }
            positive("controller.c", gains.c)?;
            positive("controller.gamma", gains.gamma)?;
            positive("controller.g_lower", gains.g_lower)?;
            positive("controller.s", gains.s)?;
            non_negative("controller.mu", gains.mu)?;
            non_negative("controller.kappa", gains.kappa)?;
            non_negative("controller.f_gain", gains.f_gain)?;
            non_negative("controller.g_gain", gains.g_gain)?;
            check_nn(nn)?;
            // The law divides by g^ = W_g^T phi(x) in u_c (3.21), which starts at w_g0
            // sum(phi).
            positive("controller.nn.w_g0", nn.w_g0).map_err(|mut e| {
                e.message += ": the law divides by the estimate of g, W_g^T phi(x), which \
                              starts at w_g0 times the sum of the features";
                e
            })
        }
        ControllerSpec::PchNeuroAdaptive { gains, nn } => {
            check_pch(gains, family)?;
            check_nn(nn)
        }
        ControllerSpec::PchNominal { gains } => check_pch_shaping(&gains.kp, &gains.c, family),
        ControllerSpec::Consensus(g) => {
            let Family::Brunovsky { order } = family else {
                return Err(ScenarioError::new(
                    "controller.kind",
                    format!("consensus needs an integrator model, not a {family}"),
                ));
            };
            if g.gains.is_empty() || g.gains.len() > order {
                return Err(ScenarioError::new(
                    "controller.gains",
                    format!(
                        "has {} gains: order {order} takes 1 to {order} (missing ones are 0)",
                        g.gains.len()
                    ),
                ));
            }
            // u = sum_k gains[k] e^(k), e the local neighbourhood error of (3.5) (the
            // neighbours' states minus the node's own): a negative gain feeds the
            // disagreement back positively.
            // A zero one is a protocol (velocity alignment has no position gain), all
            // zero is none.
            g.gains
                .iter()
                .try_for_each(|k| non_negative("controller.gains", *k))?;
            if g.gains.iter().all(|k| *k == 0.0) {
                return Err(ScenarioError::new(
                    "controller.gains",
                    "are all 0: the law would apply no input",
                ));
            }
            Ok(())
        }
    }
}

/// `e`, an error of the graph described at `table` (`graph`, `graph.schedule[2]`), at the
/// entry it is about when it is about one (`graph.edges[12]`, whose line the error then
/// names).
fn graph_error(table: &str, e: &GraphError) -> ScenarioError {
    let field = match e.entry() {
        Some(entry) => format!("{table}.{}", entry.field()),
        None => table.to_owned(),
    };
    ScenarioError::new(field, e.to_string())
}

/// `[[graph.schedule]]`: every phase a valid digraph of the same followers, switching
/// times increasing within (0, horizon], at most [`MAX_PHASES`] phases and
/// [`MAX_PHASE_ENTRIES`] matrix entries in all. A phase without a spanning tree is allowed
/// (the loader warns, [`super::Scenario::warnings`]). Gives each phase's switching time
/// and digraph.
fn check_schedule(s: &ScenarioSpec) -> Result<Vec<(f64, Digraph)>, ScenarioError> {
    let phases = s.graph.schedule.len();
    let entries = phases.saturating_mul(s.graph.nodes.saturating_mul(s.graph.nodes));
    if phases > MAX_PHASES || entries > MAX_PHASE_ENTRIES {
        return Err(ScenarioError::new(
            "graph.schedule",
            format!(
                "has {phases} phases of {} nodes; at most {MAX_PHASES} phases, and phases x \
                 nodes^2 at most {MAX_PHASE_ENTRIES:.0e} (each phase keeps its weight matrix)",
                s.graph.nodes
            ),
        ));
    }
    let mut last = 0.0;
    let mut switches = Vec::with_capacity(phases);
    for (k, phase) in s.graph.schedule.iter().enumerate() {
        let field = format!("graph.schedule[{k}]");
        if !(phase.at_s > last && phase.at_s <= s.time.duration_s) {
            return Err(ScenarioError::new(
                format!("{field}.at_s"),
                format!(
                    "must be after the previous switch ({last} s) and within the horizon \
                     time.duration_s = {} s (got {})",
                    s.time.duration_s, phase.at_s
                ),
            ));
        }
        last = phase.at_s;
        let graph = Digraph::new(s.graph.nodes, &phase.edges, &phase.pins)
            .map_err(|e| graph_error(&field, &e))?;
        // A phase may lack a spanning tree (warned), not be singular with one.
        if let Err(e @ GraphError::Singular) = graph.lyapunov_q() {
            return Err(ScenarioError::new(field, e.to_string()));
        }
        switches.push((phase.at_s, graph));
    }
    Ok(switches)
}

/// The `[netem]` section: netem's own checks (ranges, one rule per edge), every rule and
/// switch on an edge of the graph or a leader pin (`0 -> i`), and every switch inside the
/// horizon. Field paths are netem's (`netem.edges[0] (1->2).loss.p`).
/// Every edge and leader pin of the graph and of its switching schedule, each once, in
/// order: the edges a `[netem]` section may name.
pub(super) fn netem_edges(s: &ScenarioSpec) -> Vec<netem::EdgeId> {
    let phases = std::iter::once((&s.graph.edges, &s.graph.pins))
        .chain(s.graph.schedule.iter().map(|p| (&p.edges, &p.pins)));
    let mut edges: Vec<netem::EdgeId> = phases
        .flat_map(|(edges, pins)| {
            edges
                .iter()
                .map(|e| netem::EdgeId::new(e.from, e.to))
                .chain(pins.iter().map(|p| netem::EdgeId::new(0, p.node)))
        })
        .collect();
    edges.sort_by_key(|e| (e.from, e.to));
    edges.dedup();
    edges
}

fn check_netem(s: &ScenarioSpec) -> Check {
    let Some(cfg) = &s.netem else {
        return Ok(());
    };
    let fail = |e: netem::ConfigError| {
        ScenarioError::new(
            format!("netem.{}", e.field),
            format!("{} (got {})", e.requirement, e.got),
        )
    };
    cfg.validate().map_err(fail)?;
    let topology = netem_edges(s);
    cfg.check_edges(&topology).map_err(|e| {
        let known: Vec<String> = topology.iter().map(ToString::to_string).collect();
        let mut err = fail(e);
        err.message += &format!(
            "; the graph's edges and leader pins are {}",
            known.join(", ")
        );
        err
    })?;
    // A link is sized for the messages its worst delay holds: one that delays beyond the
    // run delivers nothing in it (and would be sized for periods the run does not have).
    let mut total = 0.0;
    let sample_bytes = Family::of(&s.model).sample_bytes() as f64;
    for id in &topology {
        let edge = cfg.edge_config(*id);
        // A rate limit too low for one sample in the whole run delivers nothing.
        let per_run = [
            (edge.rate_msgs_per_s, 1.0, "rate_msgs_per_s", "message"),
            (
                edge.rate_bytes_per_s,
                sample_bytes,
                "rate_bytes_per_s",
                "sample's bytes",
            ),
        ];
        for (rate, unit, name, what) in per_run {
            if let Some(r) = rate.filter(|r| r * s.time.duration_s < unit) {
                return Err(ScenarioError::new(
                    format!("netem (link {id}).{name}"),
                    format!(
                        "{} passes less than one {what} in the run (time.duration_s = {} s): \
                         nothing it carries would arrive (loss = 1 is a link that delivers \
                         nothing)",
                        shown(r),
                        shown(s.time.duration_s)
                    ),
                ));
            }
        }
        let worst = worst_delay_s(edge);
        if worst > s.time.duration_s {
            return Err(ScenarioError::new(
                format!("netem (link {id})"),
                format!(
                    "the link's worst delay, delay_ms plus the jitter's span, is {worst} s, \
                     beyond the run's time.duration_s = {} s: nothing it carries would \
                     arrive (loss = 1 is a link that delivers nothing)",
                    s.time.duration_s
                ),
            ));
        }
        buffered(
            &format!("netem (link {id})"),
            "the link's worst delay (delay_ms plus the jitter's span)",
            worst,
            s.time.control_dt_s,
        )?;
        total += link_periods(worst, s.time.control_dt_s) as f64;
    }
    if total > MAX_BUFFERED_PERIODS_TOTAL {
        return Err(ScenarioError::new(
            "netem",
            format!(
                "the {} links' buffers (each its worst delay plus {LINK_SLACK_PERIODS} periods \
                 of slack) hold {total:.3e} periods of time.control_dt_s = {} s together; at \
                 most {MAX_BUFFERED_PERIODS_TOTAL:.0e} are supported (shorter delays, fewer \
                 links or a longer period)",
                topology.len(),
                s.time.control_dt_s
            ),
        ));
    }
    for (i, sw) in cfg.switches.iter().enumerate() {
        if sw.at_s > s.time.duration_s {
            return Err(ScenarioError::new(
                format!("netem.switches[{i}].at_s"),
                format!(
                    "must be within the horizon time.duration_s = {} s (got {})",
                    s.time.duration_s, sw.at_s
                ),
            ));
        }
    }
    Ok(())
}

/// A buffer of `span_s` seconds of `dt_s` periods is within [`MAX_BUFFERED_PERIODS`].
fn buffered(field: &str, what: &str, span_s: f64, dt_s: f64) -> Check {
    let periods = span_s / dt_s;
    if periods > MAX_BUFFERED_PERIODS {
        return Err(ScenarioError::new(
            field,
            format!(
                "{what} is {span_s} s, {periods:.3e} periods of time.control_dt_s = {dt_s} s \
                 to hold; at most {MAX_BUFFERED_PERIODS:.0e} are supported (a shorter time or \
                 a longer period)"
            ),
        ));
    }
    Ok(())
}

/// `robustness.processing_delay`: each follower keeps its own samples over
/// [`own_history_span_s`] of its links' worst delays (bounded here by the worst of all
/// links), within [`MAX_BUFFERED_PERIODS`].
fn check_own_history(s: &ScenarioSpec) -> Check {
    if !s.robustness.processing_delay {
        return Ok(());
    }
    let worst = s.netem.as_ref().map_or(0.0, |cfg| {
        let rules = cfg.edges.iter().map(|r| worst_delay_s(&r.config));
        rules.fold(worst_delay_s(&cfg.default), f64::max)
    });
    buffered(
        "robustness.processing_delay",
        &format!(
            "the own-state history it keeps (the longest of the links' worst delays and \
             robustness.link_timeout_s, or {OWN_HISTORY_S} s without a timeout)"
        ),
        own_history_span_s(worst, s.robustness.link_timeout_s),
        s.time.control_dt_s,
    )
}
