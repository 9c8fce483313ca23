//! After construction, stepping and sampling a node never touches the heap: the loop
//! thread of an agent runs `Node::step` and `Node::sample` once per control period and
//! must not allocate (real-time rule). The agent's counting global allocator
//! (`runtime::rt::allocations`, a per-thread counter) checks it over 1000 steps of a chapter-5 two-link node and of chapter-3 nodes
//! (neuro-adaptive BCF on the example 3.4.1 followers, and pinned consensus), fed through
//! the same neighbour slots as the simulator, and over 1000 periods of every follower and
//! the leader of every shipped scenario as an agent runs them.

use common::controllers::{Neighbour, Neighbourhood};
use common::node::follower::Follower;
use common::node::inbox::FateEvent;
use common::node::Node;
use common::sample::Sample;
use common::scenario::Scenario;
use runtime::record::{LoopStats, RxTotals};
use runtime::rt::allocations::{counting, during as allocations_during, CountingAllocator};
use std::hint::black_box;
use std::path::PathBuf;

/// The agent's and leader's allocator (runtime::rt::allocations), counting per thread.
#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const STEPS: u64 = 1000;

/// What the counter saw while stepping and sampling every follower of `scenario` for
/// [`STEPS`] control periods, with the simulator's data path (inbox slots refilled from
/// the published samples, the leader on pinned nodes) built before counting starts.
struct Counts {
    step: u64,
    sample: u64,
    /// The leader's advance and sample (every process replicates the reference).
    leader: u64,
    steps_run: u64,
}

fn count_node_allocations(scenario: &Scenario) -> Counts {
    let graph = scenario.graph();
    let dt = scenario.spec.time.control_dt_s;
    let mut leader = scenario.build_leader();
    let mut nodes: Vec<Box<dyn Node>> = (1..=graph.n() as u32)
        .map(|i| scenario.build_node(i).unwrap_or_else(|e| panic!("{e}")))
        .collect();
    let sources: Vec<Vec<(u32, f64)>> = (1..=graph.n() as u32)
        .map(|i| graph.in_neighbours(i).to_vec())
        .collect();
    let mut inboxes: Vec<Vec<Neighbour>> = sources
        .iter()
        .map(|s| {
            s.iter()
                .map(|&(j, a)| Neighbour {
                    weight: a,
                    sample: Sample::zeros(j, 0, 0),
                })
                .collect()
        })
        .collect();
    let pins: Vec<f64> = (1..=graph.n() as u32).map(|i| graph.pin(i)).collect();
    let mut published: Vec<Sample> = nodes.iter().map(|n| n.sample()).collect();
    let mut counts = Counts {
        step: 0,
        sample: 0,
        leader: 0,
        steps_run: 0,
    };
    for k in 0..STEPS {
        let t = k as f64 * dt;
        let (n, reference) = allocations_during(|| leader.sample());
        counts.leader += n;
        let leader_link = Neighbour {
            weight: 0.0,
            sample: reference,
        };
        for (i, node) in nodes.iter_mut().enumerate() {
            for (slot, &(j, _)) in inboxes[i].iter_mut().zip(&sources[i]) {
                slot.sample = published[j as usize - 1];
            }
            let pinned = Neighbour {
                weight: pins[i],
                ..leader_link
            };
            let nbh = Neighbourhood {
                neighbours: &inboxes[i],
                leader: (pins[i] > 0.0).then_some(&pinned),
            };
            let (n, tel) = allocations_during(|| node.step(t, dt, &nbh));
            black_box(tel);
            counts.step += n;
        }
        for (slot, node) in published.iter_mut().zip(&nodes) {
            let (n, s) = allocations_during(|| node.sample());
            counts.sample += n;
            assert!(s.is_finite(), "node {} diverged at t = {t}: {s:?}", s.node);
            *slot = s;
        }
        let (n, ()) = allocations_during(|| leader.advance(dt));
        counts.leader += n;
        counts.steps_run += 1;
    }
    counts
}

fn assert_allocation_free(scenario: &Scenario) {
    let c = count_node_allocations(scenario);
    assert_eq!(c.steps_run, STEPS);
    assert_eq!(
        (c.step, c.sample, c.leader),
        (0, 0, 0),
        "{}: heap allocations in Node::step, Node::sample, the leader's advance and sample \
         over {STEPS} steps",
        scenario.spec.name
    );
}

/// Every shipped scenario (every model, law, leader, formation and fleet among them):
/// each follower's periods as an agent runs them ([`TickedFollower`]: the inbox with the
/// scenario's formation, topology and links, the law, the plant), fed its in-neighbours'
/// and (pinned) the leader's samples, and the leader's reference, without allocating.
#[test]
fn every_shipped_scenario_runs_its_periods_without_allocating() {
    use common::node::ticked::TickedFollower;
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 12, "{files:?}");
    for path in files {
        let s = Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
        let (graph, dt) = (s.graph(), s.spec.time.control_dt_s);
        let mut leader = s.build_leader();
        let mut followers: Vec<TickedFollower> = (1..=graph.n() as u32)
            .map(|i| TickedFollower::new(&s, i).unwrap_or_else(|e| panic!("{e}")))
            .collect();
        let sources: Vec<Vec<u32>> = (1..=graph.n() as u32)
            .map(|i| {
                let mut from: Vec<u32> = graph.in_neighbours(i).iter().map(|&(j, _)| j).collect();
                if graph.pin(i) > 0.0 {
                    from.push(0);
                }
                from
            })
            .collect();
        let mut published: Vec<Sample> = followers
            .iter()
            .map(|f| *f.follower().published())
            .collect();
        let mut total = 0;
        for k in 0..STEPS {
            let (n, ()) = allocations_during(|| leader.advance(dt));
            total += n;
            let (n, reference) = allocations_during(|| leader.sample());
            total += n;
            let now_s = k as f64 * dt + 0.15 * dt;
            for (f, from) in followers.iter_mut().zip(&sources) {
                let (n, ()) = allocations_during(|| {
                    let mut sink = |_: &FateEvent| {};
                    for &j in from {
                        let x = if j == 0 {
                            &reference
                        } else {
                            &published[j as usize - 1]
                        };
                        f.offer(x, 100, now_s - 0.1 * dt, &mut sink);
                    }
                    f.read(now_s, |_| true, &mut sink);
                    f.step(k, now_s, |tel| {
                        black_box(tel);
                    })
                    .unwrap_or_else(|e| panic!("{}: {e}", s.spec.name));
                });
                total += n;
            }
            for (slot, f) in published.iter_mut().zip(&followers) {
                *slot = *f.follower().published();
            }
        }
        assert_eq!(total, 0, "{}: heap allocations in its periods", s.spec.name);
    }
}

/// The counter is live: an allocation made on purpose is seen, and so is a growth.
#[test]
fn the_counter_sees_allocations() {
    assert!(counting(), "the counting allocator is installed");
    let (n, v) = allocations_during(|| black_box(Vec::<f64>::with_capacity(16)));
    assert_eq!(n, 1);
    let (n, _) = allocations_during(|| {
        let mut v = v;
        v.extend((0..64).map(f64::from));
        black_box(v)
    });
    assert!(n >= 1, "growing a Vec reallocates");
    let (n, _) = allocations_during(|| black_box(1.0f64 + 2.0));
    assert_eq!(n, 0);
}

#[test]
fn ch5_two_link_nodes_step_and_sample_without_allocating() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/ch5_manipulators.toml");
    for overrides in [vec![], vec!["controller.ip_filter=false".to_string()]] {
        let s = Scenario::load(&path, &overrides).unwrap_or_else(|e| panic!("{e}"));
        assert_allocation_free(&s);
    }
}

/// Example 3.4.1's law and gains (scenarios/ch3_ex1.toml) on three of its followers.
const CH3_BCF: &str = r#"
name = "no_alloc_bcf"
seed = 3
[time]
duration_s = 0.02
control_dt_s = 0.00002
[graph]
nodes = 3
edges = [{ from = 1, to = 2 }, { from = 2, to = 3 }, { from = 3, to = 1, weight = 0.5 }]
pins = [{ node = 1 }]
[leader]
kind = "ex1"
initial = [0.0, 0.0, 0.0]
[model]
kind = "bcf_ex1"
variant = 1
initial = [2.5, -1.25, 0.3]
[[agents]]
node = 2
model = { kind = "bcf_ex1", variant = 2, initial = [-1.0, 0.5, -0.3] }
[[agents]]
node = 3
model = { kind = "bcf_ex1", variant = 3, initial = [1.5, -0.75, 0.2] }
[controller]
kind = "bcf_neuro_adaptive"
lambda = [1.0, 2.0]
c = 1000.0
gamma = 0.05
g_lower = 0.01
s = 400.0
mu = 1.0
kappa = 0.001
f_gain = 1.0
g_gain = 1.0
[controller.nn]
neurons = 6
basis = "sigmoid"
feature_seed = 1
[disturbance]
kind = "uniform"
amplitude = 1.0
"#;

#[test]
fn ch3_bcf_nodes_step_and_sample_without_allocating() {
    let s = Scenario::from_str(CH3_BCF, "<no_alloc_bcf>", &[]).unwrap_or_else(|e| panic!("{e}"));
    assert_allocation_free(&s);
}

#[test]
fn consensus_integrator_nodes_step_and_sample_without_allocating() {
    let s = Scenario::from_str(
        r#"
name = "no_alloc_consensus"
seed = 5
[time]
duration_s = 1.0
control_dt_s = 0.001
[graph]
nodes = 3
edges = [{ from = 1, to = 2 }, { from = 2, to = 3 }]
pins = [{ node = 1 }]
[leader]
kind = "constant"
value = [1.0]
[model]
kind = "integrator"
order = 2
[controller]
kind = "consensus"
gains = [1.0, 2.0]
"#,
        "<no_alloc_consensus>",
        &[],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_allocation_free(&s);
}

/// The receive side too: each follower's [`common::node::inbox::Inbox`] with netem links
/// (delay, jitter, loss, duplicates, an outage, a switch) and the robustness options, as
/// the simulator drives it: offer every published sample to its out-edges, read, step.
/// The delay is short because extrapolation over longer ages destabilises ch5 (measured:
/// with processing delay it diverges within 0.3 s from 5 ms on; README, "Network impairment
/// in the scenario").
/// Corruption too: a corrupted message is re-encoded on the stack, its bit flipped and
/// judged without the heap (`check_state_reason`), refused or used (a flipped exponent
/// beyond `max_abs_state` refused as implausible, as an experiment with corruption sets it).
#[test]
fn ch5_nodes_with_netem_inboxes_offer_refresh_and_step_without_allocating() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/ch5_manipulators.toml");
    let overrides = [
        "netem.default={delay_ms=2.0,jitter_ms=1.0,loss={model=\"bernoulli\",p=0.1},duplicate=0.05,corrupt=0.05}",
        "netem.edges=[{from=0,to=1,outages=[{start_s=0.3,end_s=0.6}]}]",
        "netem.switches=[{at_s=0.5,edge={from=2,to=3},up=false}]",
        "robustness={stale=\"extrapolate\",link_timeout_s=0.1,processing_delay=true,max_abs_state=100.0}",
    ]
    .map(String::from);
    let s = Scenario::load(&path, &overrides).unwrap_or_else(|e| panic!("{e}"));
    let graph = s.graph();
    let dt = s.spec.time.control_dt_s;
    let n = graph.n() as u32;
    let mut leader = s.build_leader();
    let mut followers: Vec<Follower> = (1..=n).map(|i| Follower::new(&s, i).unwrap()).collect();
    let links = graph.links();
    let bytes = 100;
    let (mut total, mut fates) = (0, 0u64);
    for k in 0..STEPS {
        let t = k as f64 * dt;
        let (allocs, ()) = allocations_during(|| {
            let reference = leader.sample();
            let published: [Sample; 6] = std::array::from_fn(|j| match j {
                0 => reference,
                j if j as u32 <= n => *followers[j - 1].published(),
                _ => Sample::zeros(0, 0, 0),
            });
            let mut sink = |_: &FateEvent| fates += 1;
            for &(from, to, _) in &links {
                let _ = followers[to as usize - 1].inbox_mut().offer(
                    from,
                    &published[from as usize],
                    bytes,
                    t,
                    &mut sink,
                );
            }
            for f in &mut followers {
                let _ = f.read(t, |_| true, &mut sink);
                f.step((t, dt), t, &reference, |tel| {
                    black_box(tel);
                })
                .unwrap();
            }
            leader.advance(dt);
        });
        total += allocs;
    }
    assert!(fates > 0, "fates were reported");
    assert_eq!(
        total, 0,
        "heap allocations in offer, read and step over {STEPS} steps"
    );
    let lost: u64 = followers
        .iter()
        .flat_map(|f| f.inbox().edges().iter().chain(f.inbox().leader()))
        .map(|e| e.counts().dropped.iter().sum::<u64>())
        .sum();
    assert!(lost > 0, "netem was on the path");
    // What only a flipped bit produces here: a payload that is no longer a sample of its
    // sender (malformed, another version, shape or node, a non-finite value).
    use common::wire::StateReject::{Malformed, NodeMismatch, NonFinite, Shape, Version};
    let (corrupted, refused) = followers
        .iter()
        .flat_map(|f| f.inbox().edges().iter().chain(f.inbox().leader()))
        .map(|e| {
            let r = &e.counts().rejected;
            let by_flip = [Malformed, Version, Shape, NonFinite, NodeMismatch];
            (
                e.counts().corrupted,
                by_flip.map(|k| r[k.index()]).iter().sum::<u64>(),
            )
        })
        .fold((0, 0), |(c, r), (dc, dr)| (c + dc, r + dr));
    assert!(
        corrupted > 0 && refused > 0 && refused < corrupted,
        "corrupted samples judged, some refused, some used: {corrupted} corrupted, {refused} refused"
    );
}

/// An agent's period ([`common::node::ticked::TickedFollower`], what the agent loop and
/// `coop replay` run): offer, read and step, with every 7th tick skipped (an overrun: the
/// next step covers two periods), allocation-free; and two followers fed the same inputs
/// compute the same bits, which is what `coop replay` relies on.
#[test]
fn ticked_followers_skip_ticks_deterministically_without_allocating() {
    use common::node::ticked::TickedFollower;
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/ch5_manipulators.toml");
    let s = Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
    let dt = s.spec.time.control_dt_s;
    // Node 1 is pinned: the leader's samples are its inputs (with its in-neighbour silent).
    let mut leader = s.build_leader();
    let mut twins = [
        TickedFollower::new(&s, 1).unwrap(),
        TickedFollower::new(&s, 1).unwrap(),
    ];
    let (mut total, mut steps) = (0, 0);
    let mut last = [[0u64; 2]; 2];
    for k in 0..STEPS {
        leader.advance(dt);
        if k % 7 == 6 {
            continue;
        }
        let now_s = k as f64 * dt + 1.5e-4;
        for (twin, bits) in twins.iter_mut().zip(&mut last) {
            let (allocs, ()) = allocations_during(|| {
                let mut sink = |_: &FateEvent| {};
                twin.offer(&leader.sample(), 100, now_s - 1e-4, &mut sink);
                twin.read(now_s, |_| true, &mut sink);
                twin.step(k, now_s, |tel| {
                    assert_eq!(tel.t, k as f64 * dt);
                    *bits = [tel.u[0].to_bits(), tel.state[0].to_bits()];
                })
                .unwrap();
            });
            total += allocs;
        }
        assert_eq!(last[0], last[1], "the twins differ at tick {k}");
        steps += 1;
    }
    assert_eq!(steps, STEPS - STEPS / 7);
    assert_eq!(total, 0, "heap allocations in a ticked follower's periods");
}

/// A real loop thread ([`runtime::rt::spawn_loop`]) reports what its ticks allocated, as an
/// agent's report does (`loop_stats.allocations`) and its MCAP `LoopStats` record:
/// nothing for a body that does not allocate, each allocation of one that does (its
/// setup, which may, not counted).
#[test]
fn a_loop_reports_the_allocations_of_its_ticks() {
    use runtime::rt::{spawn_loop, Flow, LoopConfig, Tick};
    let run = |allocating_tick: Option<u64>| {
        let cfg = LoopConfig {
            max_ticks: Some(20),
            ..LoopConfig::new("alloc-loop", 1_000_000)
        };
        let mut ticks = 0;
        let handle = spawn_loop(cfg, move |_: &Tick| {
            ticks += 1;
            if Some(ticks) == allocating_tick {
                black_box(Box::new(ticks));
            }
            Flow::Continue
        })
        .unwrap();
        let stats = handle.join().unwrap();
        assert_eq!(stats.ticks_run, 20);
        assert_eq!(stats.snapshot(0).allocations, stats.allocations);
        let steal = runtime::rt::steal::StealStats::default();
        let snap = stats.snapshot(0);
        let record = LoopStats::from_loop(1, 0.02, true, &snap, &RxTotals::default(), &steal);
        (stats.allocations, record.allocations)
    };
    assert_eq!(run(None), (Some(0), 0));
    assert_eq!(run(Some(7)), (Some(1), 1));
}
