//! The per-edge table: overrides, seeds, switches, unknown edges.

use netem::{
    edge_seed, DropReason, EdgeConfig, EdgeId, Link, LossConfig, Netem, NetemConfig, NetemError,
    Verdict,
};

const A: EdgeId = EdgeId::new(0, 1);
const B: EdgeId = EdgeId::new(1, 0);
const C: EdgeId = EdgeId::new(1, 2);

fn config() -> NetemConfig {
    toml::from_str(
        r#"
        [default]
        delay_ms = 10.0
        [[edges]]
        from = 0
        to = 1
        delay_ms = 30.0
        [[edges]]
        from = 7
        to = 8
        delay_ms = 1.0
        [[switches]]
        at_s = 5.0
        edge = { from = 1, to = 2 }
        up = false
        [[switches]]
        at_s = 8.0
        edge = { from = 1, to = 2 }
        up = true
        [[switches]]
        at_s = 1.0
        edge = { from = 7, to = 8 }
        up = false
        "#,
    )
    .expect("parses")
}

#[test]
fn overrides_and_default_apply_per_edge() {
    let mut net: Netem<u32> = Netem::new(&config(), 1, 64, &[C, A, B]).expect("valid");
    assert_eq!(net.edges().collect::<Vec<_>>(), vec![A, B, C]);
    assert_eq!(
        net.offer(A, 0.0, 8, 1),
        Ok(Verdict::Queued { release_s: 0.03 })
    );
    assert_eq!(
        net.offer(B, 0.0, 8, 2),
        Ok(Verdict::Queued { release_s: 0.01 })
    );
    assert_eq!(net.next_release(), Some(0.01));
    // Released across edges in release-time order.
    assert!(net.poll(0.005).is_none());
    let (e, d) = net.poll(0.05).expect("due");
    assert_eq!((e, d.item), (B, 2));
    let (e, d) = net.poll(0.05).expect("due");
    assert_eq!((e, d.item), (A, 1));
    assert!(net.poll(0.05).is_none());
    assert_eq!(net.stats(A).map(|s| s.delivered), Ok(1));
}

#[test]
fn unknown_edge_is_an_error_value() {
    let mut net: Netem<u32> = Netem::new(&config(), 1, 64, &[A]).expect("valid");
    let x = EdgeId::new(3, 4);
    assert_eq!(net.offer(x, 0.0, 8, 1), Err(NetemError::UnknownEdge(x)));
    assert!(net.stats(x).is_err());
    assert_eq!(
        NetemError::UnknownEdge(x).to_string(),
        "edge 3->4 is not registered in this netem table"
    );
}

#[test]
fn duplicate_registration_and_bad_capacity_are_config_errors() {
    let err = Netem::<u32>::new(&config(), 1, 64, &[A, B, A])
        .err()
        .expect("rejected");
    assert_eq!(err.field, "edges");
    assert!(err.got.contains("0->1"), "{err}");
    let err = Netem::<u32>::new(&config(), 1, 0, &[A])
        .err()
        .expect("rejected");
    assert_eq!(err.field, "link 0->1.capacity");
}

#[test]
fn topology_switches_apply_as_time_passes() {
    let mut net: Netem<u32> = Netem::new(&config(), 1, 64, &[A, C]).expect("valid");
    let at = |net: &mut Netem<u32>, t: f64| net.offer(C, t, 8, 0).expect("known edge");
    assert!(matches!(at(&mut net, 4.999), Verdict::Queued { .. }));
    // A NaN time applies no switch (it had applied them all, the down at 5 s lost).
    let _ = at(&mut net, f64::NAN);
    assert_eq!(
        at(&mut net, 5.0),
        Verdict::Dropped(DropReason::TopologyDown)
    );
    assert_eq!(
        at(&mut net, 7.9),
        Verdict::Dropped(DropReason::TopologyDown)
    );
    // A poll also advances the switches.
    while net.poll(8.0).is_some() {}
    assert!(net.link(C).expect("known").is_up());
    assert!(matches!(at(&mut net, 8.0), Verdict::Queued { .. }));
    assert_eq!(net.stats(C).map(|s| s.dropped.topology_down), Ok(2));
    // Switching by hand.
    net.link_mut(A).expect("known").set_up(false);
    assert_eq!(
        net.offer(A, 9.0, 8, 0),
        Ok(Verdict::Dropped(DropReason::TopologyDown))
    );
}

#[test]
fn edge_links_are_seeded_from_master_seed_and_edge() {
    let lossy = NetemConfig {
        default: EdgeConfig {
            loss: LossConfig::bernoulli(0.5),
            ..EdgeConfig::default()
        },
        ..NetemConfig::default()
    };
    let pattern = |net: &mut Netem<u32>, e: EdgeId| -> Vec<bool> {
        (0..256)
            .map(|k| net.offer(e, f64::from(k), 8, k) == Ok(Verdict::Dropped(DropReason::Loss)))
            .collect()
    };
    let mut net: Netem<u32> = Netem::new(&lossy, 99, 512, &[A, B]).expect("valid");
    let (pa, pb) = (pattern(&mut net, A), pattern(&mut net, B));
    assert_ne!(pa, pb, "edges must not share a random stream");
    // Same as a lone link with the documented seed, whatever else is registered.
    let mut lone: Link<u32> = Link::new(&lossy.default, edge_seed(99, A), 512).expect("valid");
    let pl: Vec<bool> = (0..256)
        .map(|k| lone.offer(f64::from(k), 8, k) == Verdict::Dropped(DropReason::Loss))
        .collect();
    assert_eq!(pa, pl);
    let mut other: Netem<u32> = Netem::new(&lossy, 100, 512, &[A]).expect("valid");
    assert_ne!(pattern(&mut other, A), pa, "master seed must matter");
}
