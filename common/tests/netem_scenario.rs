//! The scenario's `[netem]` and `[robustness]` sections: refusals that name the file, the
//! field and the value, and overrides reaching the section.

use crate::support::load;
use common::sim::run;

#[test]
fn a_bad_netem_section_names_the_field_and_the_value() {
    for (set, field, value) in [
        (
            "netem.edges=[{from=1,to=4,delay_ms=5.0}]",
            "netem.edges[0]",
            "1->4",
        ),
        (
            "netem.default.loss={model=\"bernoulli\",p=1.5}",
            "netem.default.loss.p",
            "1.5",
        ),
        ("netem.default.delay_ms=-5", "netem.default.delay_ms", "-5"),
        (
            "netem.switches=[{at_s=45.0,edge={from=2,to=3},up=false}]",
            "netem.switches[0].at_s",
            "45",
        ),
        ("netem.default.delay_msec=5", "netem.default", "delay_msec"),
        (
            "robustness.link_timeout_s=0",
            "robustness.link_timeout_s",
            "0",
        ),
    ] {
        let e = load("consensus_integrators.toml", &[set]).expect_err(set);
        let text = e.to_string();
        eprintln!("{text}");
        assert!(text.contains("consensus_integrators.toml"), "{set}: {text}");
        assert!(
            e.field.contains(field) || text.contains(field),
            "{set}: {text}"
        );
        assert!(text.contains(value), "{set}: {text}");
    }
}

#[test]
fn overrides_reach_the_netem_section_and_an_empty_one_changes_nothing() {
    let s = load("consensus_integrators.toml", &["netem.default.delay_ms=20"]).unwrap();
    assert_eq!(s.spec.netem.as_ref().unwrap().default.delay_ms, 20.0);
    let plain = run(
        &load("consensus_integrators.toml", &[]).unwrap(),
        &mut common::sim::NoObserver,
    )
    .unwrap();
    let perfect = run(
        &load("consensus_integrators.toml", &["netem.default.delay_ms=0"]).unwrap(),
        &mut common::sim::NoObserver,
    )
    .unwrap();
    assert_eq!(plain, perfect, "a perfect netem link is no link");
}
