//! Parsing and validation of the configuration.

use netem::{EdgeConfig, EdgeId, Intermittent, LossConfig, NetemConfig, OutageWindow};

fn parse(text: &str) -> Result<NetemConfig, toml::de::Error> {
    toml::from_str(text)
}

#[test]
fn empty_config_is_a_perfect_network() {
    let cfg = parse("").expect("parses");
    assert_eq!(cfg, NetemConfig::default());
    assert_eq!(cfg.default, EdgeConfig::default());
    cfg.validate().expect("valid");
}

#[test]
fn toml_example_parses_with_every_field() {
    let cfg = parse(
        r#"
        [default]
        delay_ms = 20
        jitter_ms = 5.0
        jitter = "normal"
        loss = { model = "bernoulli", p = 0.01 }

        [[edges]]
        from = 0
        to = 1
        delay_ms = 50.0
        reorder = true
        duplicate = 0.001
        loss = { model = "gilbert_elliott", p_good_to_bad = 0.01, p_bad_to_good = 0.2, loss_good = 0.0, loss_bad = 0.5 }
        rate_msgs_per_s = 200.0
        rate_bytes_per_s = 125000.0
        queue_limit = 10
        outages = [{ start_s = 10.0, end_s = 12.5 }, { start_s = 20.0, end_s = inf }]
        intermittent = { period_s = 4.0, up_s = 3.0 }

        [[switches]]
        at_s = 30.0
        edge = { from = 1, to = 2 }
        up = false
        "#,
    )
    .expect("parses");
    cfg.validate().expect("valid");
    assert_eq!(cfg.default.delay_ms, 20.0);
    assert_eq!(cfg.default.loss, LossConfig::bernoulli(0.01));
    let rule = cfg.edge_config(EdgeId::new(0, 1));
    assert_eq!(rule.queue_limit, Some(10));
    assert_eq!(rule.outages[1].end_s, f64::INFINITY);
    assert_eq!(
        rule.intermittent,
        Some(Intermittent {
            period_s: 4.0,
            up_s: 3.0,
            phase_s: 0.0
        })
    );
    assert_eq!(cfg.edge_config(EdgeId::new(1, 0)), &cfg.default);
    assert_eq!(cfg.switches[0].edge, EdgeId::new(1, 2));
    assert!(!cfg.switches[0].up);
    // Round trip through TOML.
    let back = parse(&toml::to_string(&cfg).expect("serializes")).expect("reparses");
    assert_eq!(back, cfg);
}

#[test]
fn unknown_fields_are_rejected_everywhere() {
    for (text, field) in [
        ("[default]\ndelay = 5.0", "delay"),
        (
            "[[edges]]\nfrom = 0\nto = 1\nrate_msg_per_s = 5.0",
            "rate_msg_per_s",
        ),
        ("[default]\nloss = { model = \"bernoulli\", q = 0.1 }", "q"),
        (
            "[default]\noutages = [{ start_s = 1.0, stop_s = 2.0 }]",
            "stop_s",
        ),
        (
            "[[switches]]\nat_s = 1.0\nedge = { from = 0, to = 1 }\nup = true\nwhen = 3",
            "when",
        ),
        ("seed = 3", "seed"),
    ] {
        let err = parse(text).expect_err(text).to_string();
        assert!(err.contains(field), "{text}: {err}");
    }
}

#[test]
fn unknown_loss_model_is_rejected() {
    let err = parse("[default]\nloss = { model = \"burst\" }").expect_err("rejected");
    assert!(err.to_string().contains("burst"), "{err}");
}

fn edge_err(cfg: EdgeConfig) -> netem::ConfigError {
    cfg.validate().expect_err("invalid")
}

#[test]
fn validation_errors_name_field_and_value() {
    let base = EdgeConfig::default;
    let cases = [
        (
            EdgeConfig {
                delay_ms: f64::NAN,
                ..base()
            },
            "delay_ms",
            "NaN",
        ),
        (
            EdgeConfig {
                jitter_ms: -3.0,
                ..base()
            },
            "jitter_ms",
            "-3",
        ),
        (
            EdgeConfig {
                delay_ms: f64::INFINITY,
                ..base()
            },
            "delay_ms",
            "inf",
        ),
        (
            EdgeConfig {
                loss: LossConfig::bernoulli(1.5),
                ..base()
            },
            "loss.p",
            "1.5",
        ),
        (
            EdgeConfig {
                loss: LossConfig::GilbertElliott {
                    p_good_to_bad: 0.1,
                    p_bad_to_good: f64::NAN,
                    loss_good: 0.0,
                    loss_bad: 1.0,
                },
                ..base()
            },
            "loss.p_bad_to_good",
            "NaN",
        ),
        (
            EdgeConfig {
                duplicate: -0.1,
                ..base()
            },
            "duplicate",
            "-0.1",
        ),
        (
            EdgeConfig {
                rate_msgs_per_s: Some(0.0),
                ..base()
            },
            "rate_msgs_per_s",
            "0",
        ),
        (
            EdgeConfig {
                rate_bytes_per_s: Some(f64::NAN),
                ..base()
            },
            "rate_bytes_per_s",
            "NaN",
        ),
        (
            EdgeConfig {
                queue_limit: Some(5),
                ..base()
            },
            "queue_limit",
            "5",
        ),
        (
            EdgeConfig {
                queue_limit: Some(0),
                rate_msgs_per_s: Some(1.0),
                ..base()
            },
            "queue_limit",
            "0",
        ),
        (
            EdgeConfig {
                outages: vec![OutageWindow {
                    start_s: 2.0,
                    end_s: 1.0,
                }],
                ..base()
            },
            "outages[0].end_s",
            "1",
        ),
        (
            EdgeConfig {
                outages: vec![OutageWindow {
                    start_s: -1.0,
                    end_s: 1.0,
                }],
                ..base()
            },
            "outages[0].start_s",
            "-1",
        ),
        (
            EdgeConfig {
                intermittent: Some(Intermittent {
                    period_s: 1.0,
                    up_s: 2.0,
                    phase_s: 0.0,
                }),
                ..base()
            },
            "intermittent.up_s",
            "2",
        ),
        (
            EdgeConfig {
                intermittent: Some(Intermittent {
                    period_s: f64::NAN,
                    up_s: 0.0,
                    phase_s: 0.0,
                }),
                ..base()
            },
            "intermittent.period_s",
            "NaN",
        ),
    ];
    for (cfg, field, got) in cases {
        let err = edge_err(cfg);
        assert_eq!(err.field, field);
        assert_eq!(err.got, got, "{err}");
        let msg = err.to_string();
        assert!(msg.starts_with(field) && msg.contains(got), "{msg}");
    }
}

#[test]
fn network_errors_give_the_path() {
    let mut cfg = parse("[[edges]]\nfrom = 2\nto = 3\njitter_ms = -1.0").expect("parses");
    let err = cfg.validate().expect_err("invalid");
    assert_eq!(err.field, "edges[0] (2->3).jitter_ms");
    assert_eq!(
        err.to_string(),
        "edges[0] (2->3).jitter_ms must be a finite number >= 0 (got -1)"
    );

    cfg.edges[0].config.jitter_ms = 1.0;
    cfg.edges.push(cfg.edges[0].clone());
    let err = cfg.validate().expect_err("duplicate rule");
    assert_eq!(err.field, "edges[1]");
    assert!(err.to_string().contains("2->3"), "{err}");

    let cfg = parse("[default]\ndelay_ms = -5").expect("parses");
    assert_eq!(
        cfg.validate().expect_err("invalid").field,
        "default.delay_ms"
    );

    let cfg =
        parse("[[switches]]\nat_s = nan\nedge = { from = 0, to = 1 }\nup = false").expect("parses");
    assert_eq!(
        cfg.validate().expect_err("invalid").field,
        "switches[0].at_s"
    );
}

#[test]
fn check_edges_rejects_rules_and_switches_outside_the_topology() {
    let cfg = parse(
        "[[edges]]\nfrom = 0\nto = 1\n[[switches]]\nat_s = 1.0\nedge = { from = 1, to = 2 }\nup = false",
    )
    .expect("parses");
    let both = [EdgeId::new(0, 1), EdgeId::new(1, 2)];
    cfg.check_edges(&both).expect("all known");
    let err = cfg
        .check_edges(&both[..1])
        .expect_err("switch edge unknown");
    assert_eq!(
        (err.field.as_str(), err.got.as_str()),
        ("switches[0].edge", "1->2")
    );
    let err = cfg.check_edges(&both[1..]).expect_err("rule edge unknown");
    assert_eq!((err.field.as_str(), err.got.as_str()), ("edges[0]", "0->1"));
}

#[test]
fn mean_loss_of_each_model() {
    assert_eq!(LossConfig::None.mean_loss(), 0.0);
    assert_eq!(LossConfig::bernoulli(0.2).mean_loss(), 0.2);
    let never_bad = LossConfig::GilbertElliott {
        p_good_to_bad: 0.0,
        p_bad_to_good: 0.0,
        loss_good: 0.05,
        loss_bad: 1.0,
    };
    assert_eq!(never_bad.mean_loss(), 0.05);
}
