//! Behaviour of one link, stage by stage, in virtual time.

use netem::{
    DropReason, EdgeConfig, Intermittent, JitterDist, Link, LossConfig, OutageWindow, Verdict,
};

fn link(cfg: EdgeConfig) -> Link<u32> {
    Link::new(&cfg, 1234, 4096).expect("valid config")
}

fn drain(l: &mut Link<u32>, now_s: f64) -> Vec<netem::Delivered<u32>> {
    std::iter::from_fn(|| l.poll(now_s)).collect()
}

#[test]
fn perfect_link_releases_immediately() {
    let mut l = link(EdgeConfig::default());
    assert_eq!(l.offer(3.5, 10, 1), Verdict::Queued { release_s: 3.5 });
    let d = l.poll(3.5).expect("due now");
    assert_eq!(
        (d.item, d.sent_s, d.delay_s(), d.duplicate),
        (1, 3.5, 0.0, false)
    );
}

#[test]
fn constant_delay_is_exact() {
    let mut l = link(EdgeConfig {
        delay_ms: 25.0,
        ..EdgeConfig::default()
    });
    for k in 0..100u32 {
        let now = f64::from(k) * 0.1;
        let due = now + 25.0 / 1000.0;
        assert_eq!(l.offer(now, 8, k), Verdict::Queued { release_s: due });
        assert_eq!(l.next_release(), Some(due));
        assert!(l.poll(due - 1e-9).is_none(), "released early");
        let d = l.poll(due).expect("due");
        assert_eq!((d.item, d.sent_s, d.release_s), (k, now, due));
    }
    assert!(l.next_release().is_none());
}

#[test]
fn jitter_stays_within_bounds_and_is_never_negative() {
    for (dist, bound_ms) in [(JitterDist::Uniform, 8.0), (JitterDist::Normal, 32.0)] {
        let mut l = link(EdgeConfig {
            delay_ms: 10.0,
            jitter_ms: 8.0,
            jitter: dist,
            reorder: true,
            ..EdgeConfig::default()
        });
        for k in 0..4000u32 {
            let now = f64::from(k) * 0.001;
            let Verdict::Queued { release_s } = l.offer(now, 8, k) else {
                panic!("perfect link dropped");
            };
            let d_ms = (release_s - now) * 1000.0;
            assert!(
                d_ms >= -1e-9 && d_ms >= 10.0 - bound_ms - 1e-9 && d_ms <= 10.0 + bound_ms + 1e-9,
                "{dist:?}: delay {d_ms} ms"
            );
            drain(&mut l, now);
        }
    }
}

fn delivery_order(reorder: bool) -> Vec<u32> {
    let mut l = link(EdgeConfig {
        delay_ms: 50.0,
        jitter_ms: 50.0,
        reorder,
        ..EdgeConfig::default()
    });
    let mut order = Vec::new();
    for k in 0..1000u32 {
        let now = f64::from(k) * 0.001;
        assert!(matches!(l.offer(now, 8, k), Verdict::Queued { .. }));
        order.extend(drain(&mut l, now).iter().map(|d| d.item));
    }
    order.extend(drain(&mut l, 10.0).iter().map(|d| d.item));
    assert_eq!(order.len(), 1000);
    order
}

#[test]
fn fifo_kept_without_reorder_even_with_large_jitter() {
    let order = delivery_order(false);
    assert!(order.windows(2).all(|w| w[0] < w[1]));
}

/// A link that keeps order holds a sample released early behind the one ahead of it, so
/// jitter comparable to the period lengthens the mean delay (README, "Network impairment
/// in the scenario": 20 +- 5 ms at 1 kHz gives 21.9 ms on average; with `reorder` the mean
/// is the configured 20 ms).
#[test]
fn fifo_order_lengthens_the_mean_delay_under_jitter() {
    let mean_ms = |reorder: bool| {
        let mut l = link(EdgeConfig {
            delay_ms: 20.0,
            jitter_ms: 5.0,
            reorder,
            ..EdgeConfig::default()
        });
        let (mut sum, mut n) = (0.0, 0u32);
        for k in 0..20_000u32 {
            let now = f64::from(k) * 0.001;
            assert!(matches!(l.offer(now, 8, k), Verdict::Queued { .. }));
            for d in drain(&mut l, now + 0.001 - 1e-9) {
                sum += d.delay_s();
                n += 1;
            }
        }
        sum / f64::from(n) * 1e3
    };
    let (fifo, reordered) = (mean_ms(false), mean_ms(true));
    eprintln!("mean delay {fifo:.2} ms in order, {reordered:.2} ms reordered");
    assert!(
        (fifo - 21.9).abs() < 0.2,
        "in order: {fifo} ms, README 21.9"
    );
    assert!((reordered - 20.0).abs() < 0.2, "reordered: {reordered} ms");
}

#[test]
fn large_jitter_reorders_when_allowed() {
    let order = delivery_order(true);
    let inversions = order.windows(2).filter(|w| w[0] > w[1]).count();
    assert!(inversions > 100, "only {inversions} inversions");
}

#[test]
fn bernoulli_loss_rate_within_tolerance() {
    let mut l = link(EdgeConfig {
        loss: LossConfig::bernoulli(0.1),
        ..EdgeConfig::default()
    });
    for k in 0..100_000u32 {
        let _ = l.offer(f64::from(k) * 1e-3, 8, k);
        drain(&mut l, f64::from(k) * 1e-3);
    }
    let s = l.stats();
    let rate = s.dropped.loss as f64 / 100_000.0;
    // Fixed seed, so deterministic; 0.005 is about 5 standard deviations.
    assert!((rate - 0.1).abs() < 0.005, "loss rate {rate}");
    assert_eq!(s.delivered + s.dropped.loss, 100_000);
}

#[test]
fn gilbert_elliott_mean_loss_near_stationary_value() {
    let loss = LossConfig::GilbertElliott {
        p_good_to_bad: 0.02,
        p_bad_to_good: 0.25,
        loss_good: 0.0,
        loss_bad: 0.6,
    };
    let mut l = link(EdgeConfig {
        loss,
        ..EdgeConfig::default()
    });
    let n = 200_000u32;
    for k in 0..n {
        let _ = l.offer(f64::from(k) * 1e-3, 8, k);
        drain(&mut l, f64::from(k) * 1e-3);
    }
    let rate = l.stats().dropped.loss as f64 / f64::from(n);
    assert!(
        (rate - loss.mean_loss()).abs() < 0.01,
        "rate {rate} vs {}",
        loss.mean_loss()
    );
}

#[test]
fn outage_windows_drop_exactly_in_window() {
    let mut l = link(EdgeConfig {
        outages: vec![
            OutageWindow {
                start_s: 1.0,
                end_s: 2.0,
            },
            OutageWindow {
                start_s: 5.0,
                end_s: f64::INFINITY,
            },
        ],
        ..EdgeConfig::default()
    });
    for (t, dropped) in [
        (0.0, false),
        (0.999_999_9, false),
        (1.0, true),
        (1.5, true),
        (1.999_999_9, true),
        (2.0, false),
        (4.9, false),
        (5.0, true),
        (1e9, true),
    ] {
        let v = l.offer(t, 8, 0);
        assert_eq!(
            v == Verdict::Dropped(DropReason::Outage),
            dropped,
            "t = {t}: {v:?}"
        );
    }
    assert_eq!(l.stats().dropped.outage, 5);
}

#[test]
fn intermittent_link_is_down_in_the_off_part() {
    let mut l = link(EdgeConfig {
        intermittent: Some(Intermittent {
            period_s: 1.0,
            up_s: 0.75,
            phase_s: 0.0,
        }),
        ..EdgeConfig::default()
    });
    let mut down = 0;
    for k in 0..1000u32 {
        let t = f64::from(k) * 0.01;
        let v = l.offer(t, 8, k);
        // On the grid of 10 ms steps: the last 25 of each 100.
        let expect_down = k % 100 >= 75;
        assert_eq!(
            v == Verdict::Dropped(DropReason::Outage),
            expect_down,
            "t = {t}"
        );
        down += u32::from(expect_down);
    }
    assert_eq!(l.stats().dropped.outage, u64::from(down));
}

/// The times a simulator offers at, `(k + 1) dt` rounded, fall in the same part of every
/// cycle: 5 up and 5 down of each 10 for a 0.1 s cycle half up at 10 ms (by the remainder
/// alone, rounding put 0.15 in the up part and 0.3 in the down part). Always up with
/// `up_s = period_s`, also just before a phase; never up with `up_s = 0`.
#[test]
fn an_intermittent_cycle_switches_at_the_same_step_of_every_cycle() {
    let cycle = |up_s: f64, phase_s: f64| Intermittent {
        period_s: 0.1,
        up_s,
        phase_s,
    };
    let half = cycle(0.05, 0.0);
    for k in 0..10_000u32 {
        let t = f64::from(k + 1) * 0.01;
        assert_eq!(half.is_up(t), (k + 1) % 10 < 5, "t = {t:e}");
    }
    let always = Intermittent {
        period_s: 4.0,
        up_s: 4.0,
        phase_s: 0.7,
    };
    assert!(always.is_up(0.7f64.next_down()) && always.is_up(0.7) && always.is_up(123.4));
    let never = cycle(0.0, 0.0);
    assert!((0..100).all(|k| !never.is_up(f64::from(k) * 0.01)));
}

#[test]
fn message_rate_spaces_releases() {
    let mut l = link(EdgeConfig {
        delay_ms: 5.0,
        rate_msgs_per_s: Some(100.0),
        reorder: true, // the rate serializes anyway
        ..EdgeConfig::default()
    });
    let releases: Vec<f64> = (0..10)
        .map(|k| match l.offer(0.0, 8, k) {
            Verdict::Queued { release_s } => release_s,
            v => panic!("{v:?}"),
        })
        .collect();
    for (k, r) in releases.iter().enumerate() {
        let expected = 0.005 + 0.01 * (k as f64 + 1.0);
        assert!((r - expected).abs() < 1e-12, "msg {k}: {r} vs {expected}");
    }
}

#[test]
fn byte_rate_depends_on_size() {
    let mut l = link(EdgeConfig {
        rate_bytes_per_s: Some(1000.0),
        ..EdgeConfig::default()
    });
    let Verdict::Queued { release_s: a } = l.offer(0.0, 100, 0) else {
        panic!()
    };
    let Verdict::Queued { release_s: b } = l.offer(0.0, 300, 1) else {
        panic!()
    };
    assert!(
        (a - 0.1).abs() < 1e-12 && (b - 0.4).abs() < 1e-12,
        "{a} {b}"
    );
    // An idle serializer starts at once.
    let Verdict::Queued { release_s: c } = l.offer(10.0, 50, 2) else {
        panic!()
    };
    assert!((c - 10.05).abs() < 1e-12, "{c}");
}

#[test]
fn queue_limit_drops_with_rate_limit_reason() {
    let mut l = link(EdgeConfig {
        rate_msgs_per_s: Some(10.0),
        queue_limit: Some(3),
        ..EdgeConfig::default()
    });
    let verdicts: Vec<Verdict> = (0..6).map(|k| l.offer(0.0, 8, k)).collect();
    assert!(verdicts[..3]
        .iter()
        .all(|v| matches!(v, Verdict::Queued { .. })));
    assert!(verdicts[3..]
        .iter()
        .all(|v| *v == Verdict::Dropped(DropReason::RateLimit)));
    // At 0.15 s the first (released at 0.1 s) has left the stage: room for one more,
    // which waits behind the third (0.3 s).
    assert_eq!(l.offer(0.15, 8, 6), Verdict::Queued { release_s: 0.4 });
    assert_eq!(l.offer(0.15, 8, 7), Verdict::Dropped(DropReason::RateLimit));
    assert_eq!(l.stats().dropped.rate_limit, 4);
}

#[test]
fn full_queue_drops_with_queue_full_reason() {
    let mut l: Link<u32> = Link::new(
        &EdgeConfig {
            delay_ms: 1000.0,
            ..EdgeConfig::default()
        },
        0,
        2,
    )
    .expect("valid");
    assert!(matches!(l.offer(0.0, 8, 0), Verdict::Queued { .. }));
    assert!(matches!(l.offer(0.0, 8, 1), Verdict::Queued { .. }));
    assert_eq!(l.offer(0.0, 8, 2), Verdict::Dropped(DropReason::QueueFull));
    assert_eq!(drain(&mut l, 1.0).len(), 2);
    assert!(matches!(l.offer(1.0, 8, 3), Verdict::Queued { .. }));
    let s = l.stats();
    assert_eq!(
        (s.offered, s.delivered, s.dropped.queue_full, s.queued),
        (4, 2, 1, 1)
    );
}

#[test]
fn duplicates_are_delivered_and_counted() {
    let mut l = link(EdgeConfig {
        delay_ms: 1.0,
        duplicate: 1.0,
        ..EdgeConfig::default()
    });
    for k in 0..10 {
        let _ = l.offer(f64::from(k), 8, k);
    }
    let got = drain(&mut l, 100.0);
    assert_eq!(got.len(), 20);
    assert_eq!(got.iter().filter(|d| d.duplicate).count(), 10);
    // FIFO: each copy right after its original.
    assert!(got
        .chunks(2)
        .all(|p| p[0].item == p[1].item && !p[0].duplicate));
    let s = l.stats();
    assert_eq!((s.offered, s.duplicated, s.delivered), (10, 10, 20));
}

#[test]
fn topology_down_drops_new_messages_but_delivers_held_ones() {
    let mut l = link(EdgeConfig {
        delay_ms: 100.0,
        ..EdgeConfig::default()
    });
    assert!(matches!(l.offer(0.0, 8, 1), Verdict::Queued { .. }));
    l.set_up(false);
    assert!(!l.is_up());
    assert_eq!(
        l.offer(0.01, 8, 2),
        Verdict::Dropped(DropReason::TopologyDown)
    );
    assert_eq!(l.poll(0.2).map(|d| d.item), Some(1));
    l.set_up(true);
    assert!(matches!(l.offer(0.3, 8, 3), Verdict::Queued { .. }));
}

#[test]
fn time_going_backwards_is_clamped() {
    let mut l = link(EdgeConfig {
        delay_ms: 10.0,
        ..EdgeConfig::default()
    });
    let _ = l.offer(5.0, 8, 1);
    // An earlier (or NaN) now is taken as 5.0.
    assert_eq!(l.offer(4.0, 8, 2), Verdict::Queued { release_s: 5.01 });
    assert_eq!(l.offer(f64::NAN, 8, 3), Verdict::Queued { release_s: 5.01 });
    assert!(l.poll(5.02).is_some());
    assert!(l.poll(1.0).is_some(), "clock stays at 5.02");
}

fn loss_pattern(seed: u64) -> Vec<bool> {
    let mut l: Link<u32> = Link::new(
        &EdgeConfig {
            loss: LossConfig::bernoulli(0.3),
            ..EdgeConfig::default()
        },
        seed,
        16,
    )
    .expect("valid");
    (0..1000)
        .map(|k| {
            let lost = l.offer(f64::from(k), 8, k) == Verdict::Dropped(DropReason::Loss);
            drain(&mut l, f64::from(k));
            lost
        })
        .collect()
}

#[test]
fn different_seeds_give_different_loss_patterns() {
    assert_eq!(loss_pattern(1), loss_pattern(1));
    assert_ne!(loss_pattern(1), loss_pattern(2));
}

#[test]
fn enabling_jitter_keeps_the_loss_pattern() {
    let pattern = |jitter_ms| -> Vec<bool> {
        let mut l: Link<u32> = Link::new(
            &EdgeConfig {
                jitter_ms,
                loss: LossConfig::bernoulli(0.3),
                ..EdgeConfig::default()
            },
            5,
            2048,
        )
        .expect("valid");
        (0..1000)
            .map(|k| l.offer(f64::from(k), 8, k) == Verdict::Dropped(DropReason::Loss))
            .collect()
    };
    assert_eq!(pattern(0.0), pattern(20.0));
}

#[test]
fn zero_capacity_is_a_config_error() {
    let err = Link::<u32>::new(&EdgeConfig::default(), 0, 0)
        .err()
        .expect("rejected");
    assert_eq!(err.field, "capacity");
}
