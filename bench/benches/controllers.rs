//! Cost of one control step of each controller, of one chapter-5 node step (controller
//! and RK4 plant) and of a whole `coop sim` of the chapter-5 scenario (40 s at 1 ms).
//!
//! `cargo bench -p coop-bench --bench controllers`. Criterion prints the wall time per
//! iteration; the simulator benchmark also prints its real-time factor (40 s / wall time)
//! and the thread's CPU time per run (from `/proc/thread-self/schedstat`), because on a
//! shared machine wall time includes time spent waiting for a core. Target: ch5 at least
//! 1000x faster than real time (BENCHMARKS.md, "Core (issue 2)" and "Simulator speed
//! (issue 8)").

use common::controllers::bcf::{self, BcfAdaptive, BcfGains};
use common::controllers::consensus::{self, ConsensusGains};
use common::controllers::pch_tracking::{
    self, L2Penalty, PchAdaptive, PchGains, PchLaw, Reference,
};
use common::controllers::{Neighbour, Neighbourhood};
use common::models::two_link::{TwoLink, TwoLinkParams};
use common::nn::tuning::BcfTuning;
use common::nn::{Basis, Flnn, FlnnConfig};
use common::sample::Sample;
use common::scenario::Scenario;
use common::sim::{self, NoObserver};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{SVector, Vector2};
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn ch5() -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/ch5_manipulators.toml");
    Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// A sample of `dim` components and `orders` derivative orders with smooth values.
fn sample(node: u32, dim: usize, orders: usize, phase: f64) -> Sample {
    let mut s = Sample::zeros(node, dim, orders);
    for k in 0..orders {
        for c in 0..dim {
            s.x[k][c] = (phase + 0.7 * k as f64 + 1.3 * c as f64).sin();
        }
    }
    s
}

fn link(weight: f64, s: Sample) -> Neighbour {
    Neighbour { weight, sample: s }
}

/// Example 3.4.1's gains (scenarios/ch3_ex1.toml) on an order-3 node with one neighbour and the leader.
fn bench_bcf(c: &mut Criterion) {
    let gains = BcfGains {
        lambda: vec![1.0, 2.0],
        c: 1000.0,
        gamma: 0.05,
        g_lower: 0.01,
        s: 400.0,
        mu: 1.0,
        kappa: 0.001,
        f_gain: 1.0,
        g_gain: 1.0,
    };
    let tuning = BcfTuning {
        p_i: 0.3,
        d_plus_b: 0.0,
        f_gain: gains.f_gain,
        g_gain: gains.g_gain,
        kappa: gains.kappa,
    };
    let net = |seed| FlnnConfig {
        neurons: 6,
        basis: Basis::Sigmoid,
        v_scale: 1.0,
        bias: true,
        seed,
    };
    let mut ad = BcfAdaptive::new(3, (&net(1), &net(2)), (0.0, 1.0));
    let neighbours = [link(1.0, sample(2, 1, 4, 0.3))];
    let leader = link(1.0, sample(0, 1, 4, 0.0));
    let nbh = Neighbourhood {
        neighbours: &neighbours,
        leader: Some(&leader),
    };
    let x = SVector::<f64, 3>::new(0.1, -0.2, 0.05);
    c.bench_function("bcf::step (M = 3, 2 x 6 sigmoid neurons)", |b| {
        b.iter(|| bcf::step(&gains, &tuning, black_box(&x), &nbh, &mut ad, 1e-3))
    });
}

/// The chapter-5 law on the Table 5.1 nominal arm, with and without the NN.
fn bench_pch(c: &mut Criterion) {
    let arm = TwoLink(TwoLinkParams {
        m1: 1.0,
        m2: 1.0,
        a1: 1.0,
        a2: 1.0,
        d1: 1.0,
        d2: 1.0,
    });
    let law = PchLaw::<2>::new(&PchGains {
        kp: vec![20.0],
        c: vec![20.0],
        gamma_l2: 0.1,
        l2_penalty: L2Penalty::PositionError,
        ip_filter: true,
        z: 0.25,
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let (q, v) = (Vector2::new(0.3, -0.8), Vector2::new(0.5, 0.2));
    let t = 1.1f64;
    let reference = Reference {
        q: Vector2::new(t.sin(), t.cos()),
        v: Vector2::new(t.cos(), -t.sin()),
        a: Vector2::new(-t.sin(), -t.cos()),
    };
    c.bench_function("pch_tracking::step (two-link, nominal, no NN)", |b| {
        b.iter(|| pch_tracking::step(&law, &arm, black_box(&q), &v, &reference, None, 1e-3))
    });
    let nets: Vec<FlnnConfig> = (0..2)
        .map(|k| FlnnConfig {
            neurons: 6,
            basis: Basis::Tanh,
            v_scale: 0.5,
            bias: true,
            seed: 9 + k,
        })
        .collect();
    let mut ad = PchAdaptive::new(&nets, 10.0, 0.001, false);
    c.bench_function("pch_tracking::step (two-link, 2 x 6 tanh neurons)", |b| {
        b.iter(|| {
            pch_tracking::step(
                &law,
                &arm,
                black_box(&q),
                &v,
                &reference,
                Some(&mut ad),
                1e-3,
            )
        })
    });
}

/// Pinned consensus of a double integrator with two neighbours.
fn bench_consensus(c: &mut Criterion) {
    let gains = ConsensusGains {
        gains: vec![1.0, 2.0],
    };
    let neighbours = [
        link(1.0, sample(2, 1, 3, 0.3)),
        link(0.5, sample(3, 1, 3, 0.9)),
    ];
    let leader = link(1.0, sample(0, 1, 3, 0.0));
    let nbh = Neighbourhood {
        neighbours: &neighbours,
        leader: Some(&leader),
    };
    let x = SVector::<f64, 2>::new(0.1, -0.2);
    c.bench_function("consensus::step (M = 2)", |b| {
        b.iter(|| consensus::step(&gains, black_box(&x), &nbh))
    });
}

/// `Node::step` of ch5's node 1 (pinned, one in-neighbour): NLSR, law with NN and IP
/// filter, noise draws, one RK4 step of the true arm and the published acceleration.
fn bench_mech_node(c: &mut Criterion) {
    let scenario = ch5();
    let mut node = scenario.build_node(1).unwrap_or_else(|e| panic!("{e}"));
    let neighbours = [link(1.0, scenario.build_node(3).unwrap().sample())];
    let leader = link(1.0, scenario.build_leader().sample());
    let nbh = Neighbourhood {
        neighbours: &neighbours,
        leader: Some(&leader),
    };
    let dt = scenario.spec.time.control_dt_s;
    let mut k = 0u64;
    c.bench_function("MechNode::step (ch5 node 1, law + NN + RK4)", |b| {
        b.iter(|| {
            k += 1;
            node.step(k as f64 * dt, dt, black_box(&nbh))
        })
    });
    c.bench_function("MechNode::sample (ch5 node 1)", |b| {
        b.iter(|| node.sample())
    });
}

/// CPU time this thread has run, from the scheduler's accounting.
fn thread_cpu_time() -> Option<Duration> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns = text.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

/// The whole ch5 run as `coop sim` does it, without loading the file each time.
fn bench_sim(c: &mut Criterion) {
    let scenario = ch5();
    let horizon = scenario.spec.time.duration_s;
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    group.bench_function("ch5_manipulators (40 s at 1 ms, 5 arms)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let cpu0 = thread_cpu_time();
                let t0 = Instant::now();
                let summary =
                    sim::run(&scenario, &mut NoObserver).unwrap_or_else(|e| panic!("{e}"));
                let dt = t0.elapsed();
                black_box(summary);
                total += dt;
                wall.push(dt.as_secs_f64());
                if let (Some(a), Some(b)) = (cpu0, thread_cpu_time()) {
                    cpu.push((b - a).as_secs_f64());
                }
            }
            total
        })
    });
    group.finish();
    for (what, runs) in [("wall", &mut wall), ("thread CPU", &mut cpu)] {
        if runs.is_empty() {
            continue;
        }
        runs.sort_by(f64::total_cmp);
        let (min, median) = (runs[0], runs[runs.len() / 2]);
        println!(
            "ch5 {what} time over {} runs: median {:.1} ms ({:.0}x real time), min {:.1} ms ({:.0}x)",
            runs.len(),
            median * 1e3,
            horizon / median,
            min * 1e3,
            horizon / min
        );
    }
}

/// The elementary functions of the hot loops (`common::math`) against libm, and one
/// hidden layer of the chapter-5 net (8 inputs, 6 tanh neurons).
fn bench_math(c: &mut Criterion) {
    let angles: Vec<f64> = (0..64).map(|i| -3.0 + 0.1 * i as f64).collect();
    c.bench_function("math::sin_cos (64 angles in [-3, 3.3])", |b| {
        b.iter(|| {
            angles
                .iter()
                .map(|&x| common::math::sin_cos(black_box(x)).0)
                .sum::<f64>()
        })
    });
    c.bench_function("libm sin_cos (64 angles in [-3, 3.3])", |b| {
        b.iter(|| {
            angles
                .iter()
                .map(|&x| black_box(x).sin_cos().0)
                .sum::<f64>()
        })
    });
    let args: [f64; 8] = std::array::from_fn(|i| -2.0 + 0.6 * i as f64);
    c.bench_function("math::exp_lanes (8 lanes)", |b| {
        b.iter(|| common::math::exp_lanes(black_box(args)))
    });
    c.bench_function("libm exp (8 values)", |b| {
        b.iter(|| black_box(args).map(f64::exp))
    });
    let mut net = Flnn::new(
        8,
        &FlnnConfig {
            neurons: 6,
            basis: Basis::Tanh,
            v_scale: 0.5,
            bias: true,
            seed: 9,
        },
    );
    let x = [0.1, -0.2, 0.3, 0.05, 1.0, -1.0, 0.5, 0.2];
    c.bench_function("Flnn::features (8 inputs, 6 tanh neurons)", |b| {
        b.iter(|| net.features(black_box(&x))[0])
    });
}

criterion_group!(
    benches,
    bench_math,
    bench_bcf,
    bench_pch,
    bench_consensus,
    bench_mech_node,
    bench_sim
);
criterion_main!(benches);
