//! Issue 9, bad input: every refusal of the scenario checks (`common/src/scenario/
//! validate.rs`), the type and key errors of the format, and syntax errors, each naming
//! the file, the field and what is wrong. One case per branch: a shipped scenario with one
//! override that breaks it, the field the error must name and a fragment of its message.
//! (The `[netem]` branches are in `netem_scenario.rs`, the schedule's in `switching.rs`.)

use crate::support::{load, scenario_path};
use common::scenario::Scenario;

const CH5: &str = "ch5_manipulators.toml";
const CH3: &str = "ch3_ex1.toml";
const CH4: &str = "ch4_pendulum.toml";
const CONS: &str = "consensus_integrators.toml";

/// `(scenario, override, field the error names, fragment of its message)`.
const CASES: &[(&str, &str, &str, &str)] = &[
    // Types, keys and missing fields (serde).
    (CH5, "time.duration_s=\"ten\"", "time.duration_s", "invalid type"),
    (CH5, "graph.bogus=1", "graph.bogus", "unknown field"),
    (CH5, "time={control_dt_s=0.001}", "time", "missing field `duration_s`"),
    (CH5, "model.kind=\"submarine\"", "model", "unknown variant"),
    // NaN anywhere.
    (CH5, "controller.z=nan", "controller.z", "is NaN"),
    // check()
    (CH5, "name=\"a b\"", "name", "must be 1 to 64 letters"),
    (CH5, "name=\"nnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnn\"", "name", "must be 1 to 64 letters"),
    (CH5, "time.duration_s=0", "time.duration_s", "positive finite"),
    (CH5, "time.control_dt_s=-1.0", "time.control_dt_s", "positive finite"),
    (CH5, "time.control_dt_s=100.0", "time.control_dt_s", "longer than the run"),
    (CH5, "time.plant_substeps=0", "time.plant_substeps", "must be 1 to 10000"),
    (CH5, "time.plant_substeps=4000000000", "time.plant_substeps", "must be 1 to 10000"),
    (CH5, "time.duration_s=1e308", "time.duration_s", "periods; at most 1e8"),
    (CH3, "time.plant_substeps=5000", "time.plant_substeps", "2.500e9 plant steps per node; at most 1e9"),
    (CH5, "graph.nodes=100000", "graph", "at most 254 are supported"),
    (CH5, "graph.pins=[{node=1,gain=1e-20}]", "graph", "numerically singular"),
    (CH5, "metrics.tail_fraction=1.5", "metrics.tail_fraction", "(0, 1]"),
    (CH5, "graph.edges=[{from=1,to=9}]", "graph", "9"),
    (CH5, "graph.pins=[]", "graph", "no spanning tree"),
    (CH5, "agents=[{node=0}]", "agents.0.node", "not a follower"),
    (CH5, "agents=[{node=2},{node=2}]", "agents.1.node", "listed twice"),
    (CH5, "agents=[{node=1,model={kind=\"integrator\",order=2}}]", "agents.0.model", "neighbours must exchange states of one shape"),
    (CH5, "agents=[{node=1,initial=[0.0]}]", "agents.0.initial", "has 1 values"),
    (CH5, "agents=[{node=1,initial=[inf,0.0,0.0,0.0]}]", "agents.0.initial", "finite"),
    (CH5, "agents=[{node=1,offset=[0.5]}]", "agents.0.offset", "has 1 values; a 2-DOF mechanical system has 2 position component(s)"),
    (CH5, "agents=[{node=1,offset=[0.5,nan]}]", "agents.0.offset", "is NaN"),
    (CH5, "agents=[{node=1,offset=[0.5,inf]}]", "agents.0.offset", "value 1 is not finite"),
    (CH5, "robustness.link_timeout_s=0.0", "robustness.link_timeout_s", "positive finite"),
    (CH5, "robustness.link_timeout_s=1e9", "robustness.link_timeout_s", "it never fires"),
    (CH5, "netem.default.delay_ms=1e12", "netem (link 0->1)", "nothing it carries would arrive"),
    (CH5, "netem.default={delay_ms=30000.0,jitter_ms=10001.0,jitter=\"uniform\"}", "netem (link", "is 40.001 s"),
    (CH3, "netem.default.delay_ms=3000.0", "netem (link", "is 3 s, 1.500e5 periods of time.control_dt_s = 0.00002 s to hold; at most 1e5"),
    (CH3, "robustness={processing_delay=true,link_timeout_s=5.0}", "robustness.processing_delay", "is 5 s, 2.500e5 periods"),
    (CH3, "disturbance={kind=\"gaussian\",std=-1.0}", "disturbance.std", ">= 0"),
    (CH3, "disturbance.amplitude=-1.0", "disturbance.amplitude", ">= 0"),
    // check_model() and check_params()
    (CH3, "model.variant=9", "model.variant", ""),
    (CONS, "model.order=4", "model.order", "1, 2 or 3"),
    (CH4, "model.nominal.mass=0.0", "model.nominal.mass", "positive finite"),
    (CH4, "model.nominal.damping=-1.0", "model.nominal.damping", ">= 0"),
    (CH4, "model.uncertainty.mass=-1.0", "model.uncertainty.mass", "fraction > -1"),
    (CH4, "model.nominal.mass=1e308", "model.uncertainty.mass", "= inf: not finite"),
    (CH5, "model.nominal.m1=-1.0", "model.nominal.m1", "positive finite"),
    ("dc_motors.toml", "model.params.inductance=0.0", "model.params.inductance", "positive finite"),
    ("dc_motors.toml", "model.params.friction=-0.1", "model.params.friction", ">= 0"),
    ("dc_motors.toml", "model.initial=[1.0]", "model.initial", "has 1 values"),
    (CH5, "model.initial=[0.0,0.0]", "model.initial", "has 2 values"),
    // check_leader()
    (CH5, "leader.components=[{amplitude=1.0,omega=1.0,phase=0.0}]", "leader.components", "has 1 components"),
    (CH5, "leader.components=[{amplitude=inf,omega=1.0,phase=0.0},{amplitude=1.0,omega=1.0,phase=0.0}]", "leader.components.0.amplitude", "finite"),
    (CH5, "leader.components=[{amplitude=1.0,omega=1.0,phase=0.0},{rate=inf}]", "leader.components.1.rate", "finite"),
    ("ch4_auv.toml", "model.params.mass=0.0", "model.params.mass", "positive finite"),
    ("ch4_auv.toml", "model.params.drag_v=-131.0", "model.params.drag_v", ">= 0"),
    ("ch4_auv.toml", "model.nominal=\"guessed\"", "model", "unknown variant `guessed`, expected `rigid_body` or `exact`"),
    ("ch4_auv.toml", "model.initial=[0.0,0.0,0.0,0.0,0.0,0.0]", "model.initial", "has 6 values; a 6-DOF mechanical system has 12 states"),
    ("ch4_auv.toml", "model.initial=[-100.0,0.0,10.0,0.0,1.5707963267948966,0.0,0.0,0.0,0.0,0.0,0.0,0.0]", "model.initial", "pitch (value 4) is 1.5707963267948966 rad"),
    ("ch4_auv.toml", "agents=[{node=1,initial=[0.0,0.0,0.0,0.0,-2.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0]}]", "agents.0.initial", "J(eta) is singular"),
    (CH4, "leader.value=[1.0,2.0]", "leader.value", "has 2 components"),
    (CH4, "leader.value=[inf]", "leader.value", "finite"),
    (CH5, "leader={kind=\"ex1\",initial=[0.0,0.0,0.0]}", "leader.kind", "third-order Brunovsky"),
    (CH3, "leader.initial=[0.0]", "leader.initial", "needs 3 values"),
    // check_nn()
    (CH5, "controller.nn.neurons=0", "controller.nn.neurons", "1..=64"),
    (CH5, "controller.nn.v_scale=0.0", "controller.nn.v_scale", "positive finite"),
    (CH5, "controller.nn.learning_rate=-1.0", "controller.nn.learning_rate", ">= 0"),
    (CH5, "controller.nn.kappa=-1.0", "controller.nn.kappa", ">= 0"),
    (CH3, "controller.nn.w_f0=inf", "controller.nn.w_f0", "finite"),
    (CH3, "controller.nn.w_g0=inf", "controller.nn.w_g0", "finite"),
    (CH3, "controller.nn.w_g0=0.0", "controller.nn.w_g0", "must be a positive finite number (got 0): the law divides"),
    (CH5, "controller.nn.v_scale=1e308", "controller.nn.v_scale", "1e308 is beyond 1e6"),
    // A value whose decimal expansion is long is shown in exponent form.
    (CONS, "time.control_dt_s=1e-300", "time.duration_s", "30 s of 1e-300 s periods"),
    (CONS, "controller.gains=[-1.0]", "controller.gains", ">= 0 (got -1)"),
    (CONS, "controller.gains=[0.0]", "controller.gains", "are all 0"),
    // A rate limit that passes nothing in the run, as a delay beyond it is refused.
    (CH5, "netem.default={rate_msgs_per_s=1e-300}", "netem (link 0->1).rate_msgs_per_s", "1e-300 passes less than one message"),
    (CH5, "netem.default={rate_bytes_per_s=1}", "netem (link 0->1).rate_bytes_per_s", "less than one sample's bytes"),
    // An entry of a list the file lacks.
    (CH5, "agents.0.initial=[1.0,0.0,0.0,0.0]", "agents", "set the list whole"),
    // check_pch_shaping() and check_pch()
    (CONS, "controller={kind=\"pch_nominal\",kp=[1.0],c=[1.0]}", "controller.kind", "needs a mechanical model"),
    (CH5, "controller.kp=[1.0,2.0,3.0]", "controller.kp", "give 1 or 2"),
    (CH5, "controller.kp=[0.0]", "controller.kp", "positive finite"),
    (CH5, "controller.c=[-1.0]", "controller.c", ">= 0"),
    (CH5, "controller.gamma_l2=0.0", "controller.gamma_l2", "positive finite"),
    (CH5, "controller.z=inf", "controller.z", "finite"),
    (CH5, "controller.z=-0.25", "controller.z", ">= 0"),
    (CH5, "controller.l2_penalty={constant=inf}", "controller.l2_penalty.constant", "finite"),
    // The BCF law (chapter 3) and consensus.
    (CH5, "controller={kind=\"consensus\",gains=[1.0]}", "controller.kind", "needs an integrator model"),
    (CH3, "controller.lambda=[1.0]", "controller.lambda", "needs 2 entries"),
    (CH3, "controller.lambda=[1.0,inf]", "controller.lambda", "finite"),
    (CH3, "controller.lambda=[1.0,-2.0]", "controller.lambda", "positive finite"),
    (CH3, "controller.c=0.0", "controller.c", "positive finite"),
    (CH3, "controller.gamma=0.0", "controller.gamma", "positive finite"),
    (CH3, "controller.g_lower=0.0", "controller.g_lower", "positive finite"),
    (CH3, "controller.s=0.0", "controller.s", "positive finite"),
    (CH3, "controller.mu=-1.0", "controller.mu", ">= 0"),
    (CH3, "controller.kappa=-1.0", "controller.kappa", ">= 0"),
    (CH3, "controller.f_gain=-1.0", "controller.f_gain", ">= 0"),
    (CH3, "controller.g_gain=-1.0", "controller.g_gain", ">= 0"),
    (CONS, "controller.gains=[inf]", "controller.gains", "finite"),
    (CONS, "controller.gains=[]", "controller.gains", "has 0 gains: order 1 takes 1 to 1"),
    (CONS, "controller.gains=[1.0,-50.0]", "controller.gains", "has 2 gains"),
    // overrides
    (CONS, " =3", "", "of the override ` =3`"),
];

#[test]
fn every_refusal_names_the_file_the_field_and_what_is_wrong() {
    let mut failures = Vec::new();
    for &(file, set, field, fragment) in CASES {
        match load(file, &[set]) {
            Ok(_) => failures.push(format!("{file} with {set}: accepted")),
            Err(e) => {
                let text = e.to_string();
                if !(e.field.starts_with(field)
                    && e.message.contains(fragment)
                    && text.starts_with(&scenario_path(file).display().to_string()))
                {
                    failures.push(format!(
                        "{file} with {set}: {text} (wanted {field}: ...{fragment}...)"
                    ));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n")
    );
}

/// Errors in the file itself (no override) carry its line.
#[test]
fn an_error_in_the_file_names_its_line() {
    let text = std::fs::read_to_string(scenario_path(CH5)).unwrap();
    let broken = text.replace("duration_s = 40.0", "duration_s = -40.0");
    let line = broken.lines().position(|l| l.contains("-40.0")).unwrap() + 1;
    let e = Scenario::from_str(&broken, "ch5.toml", &[]).unwrap_err();
    assert_eq!(e.line, Some(line), "{e}");
    assert!(
        e.to_string()
            .starts_with(&format!("ch5.toml:{line}: time.duration_s: ")),
        "{e}"
    );
    let broken = text.replace("nodes = 5", "nodes = 5\nbogus = true");
    let e = Scenario::from_str(&broken, "ch5.toml", &[]).unwrap_err();
    let line = broken.lines().position(|l| l.contains("bogus")).unwrap() + 1;
    assert_eq!(
        (e.field.as_str(), e.line),
        ("graph.bogus", Some(line)),
        "{e}"
    );
    // A field an override set has no line in the file, however the error writes its
    // indices.
    let e = Scenario::from_str(&text, "ch5.toml", &["time.duration_s=-1".into()]).unwrap_err();
    assert_eq!(e.line, None, "{e}");
    let cons = std::fs::read_to_string(scenario_path(CONS)).unwrap();
    let e = Scenario::from_str(&cons, "c.toml", &["agents.0.node=-3".into()]).unwrap_err();
    assert_eq!((e.field.as_str(), e.line), ("agents[0].node", None), "{e}");
    let rule = format!(
        "{text}\n[[netem.edges]]\nfrom = 1\nto = 2\nloss = {{ model = \"bernoulli\", p = 0.1 }}\n"
    );
    let e =
        Scenario::from_str(&rule, "ch5.toml", &["netem.edges.0.loss.p=2.0".into()]).unwrap_err();
    assert!(e.field.ends_with(".loss.p") && e.line.is_none(), "{e}");
    // A missing top-level field is named alone.
    let e = Scenario::from_str(&text.replace("seed = 1\n", ""), "ch5.toml", &[]).unwrap_err();
    assert_eq!(e.to_string(), "ch5.toml: missing field `seed`");
    // A bad setting inside a `[[netem.edges]]` rule is named, with its own line.
    for (setting, field, message) in [
        (
            "delay_ms = \"5\"",
            "netem.edges[0].delay_ms",
            "invalid type: string \"5\", expected f64",
        ),
        (
            "queue_limit = -1",
            "netem.edges[0].queue_limit",
            "invalid value: integer `-1`",
        ),
        (
            "loss = { model = \"bernouli\", p = 0.1 }",
            "netem.edges[0].loss.model",
            "unknown variant `bernouli`",
        ),
    ] {
        let broken = format!("{text}\n[[netem.edges]]\nfrom = 0\nto = 1\n{setting}\n");
        let line = broken.lines().position(|l| l == setting).unwrap() + 1;
        let e = Scenario::from_str(&broken, "ch5.toml", &[]).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), (field, Some(line)), "{e}");
        assert!(e.message.starts_with(message), "{e}");
    }
    // So is one inside a table chosen by its `kind` (serde reads it whole; the
    // controller's table is parsed by its own code).
    for (from, to, field, message) in [
        (
            "nominal = { m1 = 1.0,",
            "nominal = { m1 = \"a\",",
            "model.nominal.m1",
            "invalid type: string \"a\"",
        ),
        (
            "kind = \"gaussian\"",
            "kind = \"gauss\"",
            "disturbance.kind",
            "unknown variant `gauss`",
        ),
        (
            "neurons = 6",
            "neurons = \"x\"",
            "controller.nn.neurons",
            "invalid type: string \"x\", expected usize",
        ),
    ] {
        let broken = text.replacen(from, to, 1);
        let line = broken.lines().position(|l| l.contains(to)).unwrap() + 1;
        let e = Scenario::from_str(&broken, "ch5.toml", &[]).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), (field, Some(line)), "{e}");
        assert!(e.message.starts_with(message), "{e}");
    }
}

/// The complete digraph of `n` followers, node 1 pinned, as a `--set graph=...`.
fn complete_graph(n: u32) -> String {
    let edges: Vec<String> = (1..=n)
        .flat_map(|i| {
            (1..=n)
                .filter(move |&j| j != i)
                .map(move |j| format!("{{from={j},to={i}}}"))
        })
        .collect();
    format!(
        "graph={{nodes={n},edges=[{}],pins=[{{node=1}}]}}",
        edges.join(",")
    )
}

/// The links of a run together hold at most 1e6 periods, each its worst delay plus the 64
/// periods of slack the inbox gives it (the simulator builds them all; each link alone may
/// hold 1e5, and a 30-node complete digraph has 870): 132 links of 12 nodes, each within
/// its own bound at 10 s of 1 ms periods, are refused; and so are the 16 003 links of a
/// 127-node complete digraph without any delay, by their slack alone (64 periods each:
/// 1.02e6; counting the delays only, a 254-node one took 1.2 GB).
#[test]
fn the_links_of_a_run_hold_a_bounded_number_of_periods_together() {
    let graph = complete_graph(12);
    let delayed = |ms: u32| load(CH5, &[&graph, &format!("netem.default={{delay_ms={ms}}}")]);
    assert!(delayed(1000).is_ok());
    let e = delayed(10_000).unwrap_err();
    assert_eq!(e.field, "netem", "{e}");
    assert!(
        e.message.contains(
            "133 links' buffers (each its worst delay plus 64 periods of slack) hold 1.339e6 \
             periods"
        ),
        "{e}"
    );
    let large = complete_graph(127);
    assert!(load(CH5, &[&large]).is_ok());
    let e = load(CH5, &[&large, "netem.default={delay_ms=0}"]).unwrap_err();
    assert!(e.message.contains("16003 links' buffers"), "{e}");
}

/// Times loading takes but warns about: a horizon that is not a whole number of periods
/// (with the run it gives), a tail window shorter than a period, a link timeout shorter
/// than a period; the shipped scenario has none of them.
#[test]
fn times_that_are_likely_mistakes_are_warned_about() {
    let warned = |sets: &[&str]| load(CH5, sets).unwrap().warnings().join("\n");
    assert_eq!(warned(&[]), "");
    let w = warned(&["time.duration_s=1.0", "time.control_dt_s=0.6"]);
    assert!(
        w.contains("not a whole number of 0.6 s periods: the run is 2 periods, 1.2 s"),
        "{w}"
    );
    let w = warned(&["metrics.tail_fraction=1e-6"]);
    assert!(w.contains("holds no 0.001 s period"), "{w}");
    let w = warned(&["robustness.link_timeout_s=1e-4"]);
    assert!(w.contains("shorter than a period"), "{w}");
}
