//! Property tests: counters balance, timing invariants, FIFO, determinism.

use netem::{
    DelayCorrelation, EdgeConfig, Intermittent, JitterDist, Link, LossConfig, LossCorrelation,
    OutageWindow, Verdict,
};
use proptest::prelude::*;

fn loss() -> impl Strategy<Value = LossConfig> {
    prop_oneof![
        Just(LossConfig::None),
        (0.0..=1.0f64).prop_map(LossConfig::bernoulli),
        (0.0..=1.0f64, 0.0..=1.0f64, any::<bool>()).prop_map(|(p, correlation, netem)| {
            LossConfig::Bernoulli {
                p,
                correlation,
                correlation_model: if netem {
                    LossCorrelation::Netem
                } else {
                    LossCorrelation::Markov
                },
            }
        }),
        (
            0.0..=0.5f64,
            0.0..=0.5f64,
            0.0..=0.5f64,
            0.0..=1.0f64,
            0.0..=0.5f64
        )
            .prop_map(|(p13, p31, p32, p23, p14)| LossConfig::FourState {
                p13,
                p31: Some(p31),
                p32: Some(p32),
                p23: Some(p23),
                p14: Some(p14),
            }),
        (0.0..=1.0f64, 0.0..=1.0f64, 0.0..=1.0f64, 0.0..=1.0f64).prop_map(|(a, b, c, d)| {
            LossConfig::GilbertElliott {
                p_good_to_bad: a,
                p_bad_to_good: b,
                loss_good: c,
                loss_bad: d,
            }
        }),
    ]
}

fn edge_config() -> impl Strategy<Value = EdgeConfig> {
    (
        (0.0..100.0f64, 0.0..50.0f64, 0usize..4, any::<bool>()),
        loss(),
        (0.0..=0.5f64, 0.0..=0.5f64, 0.0..=1.0f64, any::<bool>()),
        (
            proptest::option::of(1.0..2000.0f64),
            proptest::option::of(100.0..100_000.0f64),
            proptest::option::of(1usize..20),
        ),
        proptest::collection::vec((0.0..5.0f64, 0.01..1.0f64), 0..3),
        proptest::option::of((0.1..2.0f64, 0.0..=1.0f64, -1.0..1.0f64)),
    )
        .prop_map(
            |((delay_ms, jitter_ms, dist, reorder), loss, probs, rates, outages, im)| {
                let (duplicate, corrupt, delay_correlation, netem_corr) = probs;
                let (rate_msgs_per_s, rate_bytes_per_s, queue_limit) = rates;
                let has_rate = rate_msgs_per_s.is_some() || rate_bytes_per_s.is_some();
                EdgeConfig {
                    delay_ms,
                    jitter_ms,
                    jitter: [
                        JitterDist::Uniform,
                        JitterDist::Normal,
                        JitterDist::Pareto,
                        JitterDist::ParetoNormal,
                    ][dist],
                    delay_correlation,
                    delay_correlation_model: if netem_corr {
                        DelayCorrelation::Netem
                    } else {
                        DelayCorrelation::Copula
                    },
                    loss,
                    reorder,
                    duplicate,
                    corrupt,
                    rate_msgs_per_s,
                    rate_bytes_per_s,
                    queue_limit: queue_limit.filter(|_| has_rate),
                    outages: outages
                        .into_iter()
                        .map(|(start_s, len)| OutageWindow {
                            start_s,
                            end_s: start_s + len,
                        })
                        .collect(),
                    intermittent: im.map(|(period_s, up_frac, phase_s)| Intermittent {
                        period_s,
                        up_s: period_s * up_frac,
                        phase_s,
                    }),
                }
            },
        )
}

#[derive(Debug, Clone, Copy)]
enum Op {
    /// Advance the clock by `dt` s and offer a message of `size` bytes.
    Offer { dt: f64, size: usize },
    /// Advance the clock by `dt` s and drain what is due.
    Poll { dt: f64 },
    /// Switch the edge.
    SetUp(bool),
}

fn ops() -> impl Strategy<Value = Vec<Op>> {
    proptest::collection::vec(
        prop_oneof![
            6 => (0.0..0.02f64, 1usize..1500).prop_map(|(dt, size)| Op::Offer { dt, size }),
            3 => (0.0..0.1f64).prop_map(|dt| Op::Poll { dt }),
            1 => any::<bool>().prop_map(Op::SetUp),
        ],
        1..300,
    )
}

/// Runs `ops`, checking invariants after each step; returns every verdict and delivery.
fn run(
    cfg: &EdgeConfig,
    seed: u64,
    capacity: usize,
    ops: &[Op],
) -> (Vec<Verdict>, Vec<(u32, f64, f64)>) {
    let mut l: Link<u32> = Link::new(cfg, seed, capacity).expect("generated configs are valid");
    let (mut now, mut next_id) = (0.0f64, 0u32);
    let (mut verdicts, mut delivered) = (Vec::new(), Vec::new());
    for op in ops {
        match *op {
            Op::Offer { dt, size } => {
                now += dt;
                let v = l.offer(now, size, next_id);
                if let Verdict::Queued { release_s } = v {
                    assert!(release_s >= now, "release {release_s} before send {now}");
                }
                verdicts.push(v);
                next_id += 1;
            }
            Op::Poll { dt } => {
                now += dt;
                while let Some(d) = l.poll(now) {
                    assert!(
                        d.release_s <= now && d.sent_s <= d.release_s,
                        "{d:?} at {now}"
                    );
                    delivered.push((d.item, d.sent_s, d.release_s));
                }
                if let Some(t) = l.next_release() {
                    assert!(t > now, "{t} due but not polled at {now}");
                }
            }
            Op::SetUp(up) => l.set_up(up),
        }
        let s = l.stats();
        assert!(s.balanced(), "{s:?}");
        assert_eq!(s.offered, u64::from(next_id));
        assert!(s.queued <= capacity as u64);
    }
    (verdicts, delivered)
}

/// Every verdict and delivery as raw bits, so equal means bit-identical (not just `==`).
fn fingerprint(trace: &(Vec<Verdict>, Vec<(u32, f64, f64)>)) -> Vec<u64> {
    let verdicts = trace.0.iter().map(|v| match v {
        Verdict::Queued { release_s } => release_s.to_bits(),
        Verdict::Corrupted { release_s, flip } => release_s.to_bits() ^ flip.bit.rotate_left(17),
        Verdict::Dropped(r) => u64::MAX - *r as u64,
    });
    let delivered = trace
        .1
        .iter()
        .flat_map(|&(id, sent, release)| [u64::from(id), sent.to_bits(), release.to_bits()]);
    verdicts.chain(delivered).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn counters_add_up_and_times_are_sane(cfg in edge_config(), seed: u64, cap in 1usize..64, ops in ops()) {
        run(&cfg, seed, cap, &ops);
    }

    #[test]
    fn fifo_without_reorder_or_with_rate(mut cfg in edge_config(), seed: u64, ops in ops()) {
        if cfg.rate_msgs_per_s.is_none() && cfg.rate_bytes_per_s.is_none() {
            cfg.reorder = false;
        }
        let (_, delivered) = run(&cfg, seed, 64, &ops);
        // Ids are offer order; a duplicate repeats its original's id.
        prop_assert!(delivered.windows(2).all(|w| w[0].0 <= w[1].0), "{delivered:?}");
    }

    #[test]
    fn same_seed_same_calls_same_bits(cfg in edge_config(), seed: u64, ops in ops()) {
        let a = run(&cfg, seed, 32, &ops);
        let b = run(&cfg, seed, 32, &ops);
        prop_assert_eq!(&a.0, &b.0);
        prop_assert_eq!(fingerprint(&a), fingerprint(&b));
    }

    #[test]
    fn any_valid_toml_roundtrip_is_identical(cfg in edge_config()) {
        let text = toml::to_string(&cfg).expect("serializes");
        let back: EdgeConfig = toml::from_str(&text).expect("reparses");
        prop_assert_eq!(back, cfg);
    }
}
