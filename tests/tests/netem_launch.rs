//! Issue 7 acceptance, real processes: a `[netem]` impairment on one edge of a `coop
//! launch` does what it says, `coop analyze` measures it from the MCAP files, and the
//! link draws the same verdicts as in `coop sim --record` (one inbox, one seeding, both
//! clocks).

use common::sample::NO_LEADER_PATH;
use common::sim::NoObserver;
use coop_tests::{
    coop_analyze, coop_launch, coop_sim, final_loop_stats, read_json, read_report, serial,
    simulate, RunDir,
};
use runtime::record::{topics, Decoded, Fate, ProcessRole, Recording};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

const SCENARIO: &str = "ch5_manipulators.toml";
const NAME: &str = "ch5_manipulators";
const DURATION_S: f64 = 10.0;
/// 20 ms +- 5 ms (uniform, reordering as tc-netem does with jitter) and 10 % loss on 2->3.
const IMPAIRMENT: &str = "netem.edges=[{from=2,to=3,delay_ms=20.0,jitter_ms=5.0,reorder=true,\
                          loss={model=\"bernoulli\",p=0.1}}]";

/// What the link of node `to` from `from` drew, read from a recording.
struct Draws {
    /// `(fate, netem_delay_ns)` of every RxEvent, by sequence number (several for a
    /// duplicate).
    by_seq: BTreeMap<u64, Vec<(Fate, i64)>>,
    /// Where the draws shift: the first sequence number missing after the first one seen
    /// (lost on the way to the link, by a full Zenoh queue, so it has no event at all, or
    /// by the queue to the loop), or the first refused by the link's full queue (a loop
    /// stalled by a loaded machine); from there on the draws are shifted.
    first_shifted: u64,
}

impl Draws {
    /// The first sequence number the link saw: its first draw. The link draws in the order
    /// of its offers, so when a launch's first samples never reached it (published before
    /// the route to the subscriber was up), its first draw is that of a later sample than
    /// in the simulator, and the two are compared from their first draws on.
    fn first(&self) -> u64 {
        self.by_seq.keys().next().copied().unwrap_or(0)
    }
}

/// The draws of the link of node `to` from `from` in the recording at `path`.
fn fates(path: &Path, to: u32, from: u32) -> Draws {
    let rec = Recording::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let mut out: BTreeMap<u64, Vec<(Fate, i64)>> = BTreeMap::new();
    let mut first_shifted = u64::MAX;
    for m in rec.messages_on(&topics::rx_events(NAME, to)) {
        let Ok(Decoded::RxEvent(e)) = m.decode() else {
            panic!("{}: bad RxEvent", path.display())
        };
        if e.source == from {
            let fate = e.fate().expect("known fate");
            if fate == Fate::DroppedQueue || e.reason == "queue_full" {
                first_shifted = first_shifted.min(e.seq);
            }
            out.entry(e.seq).or_default().push((fate, e.netem_delay_ns));
        }
    }
    if let Some((a, _)) = out
        .keys()
        .zip(out.keys().skip(1))
        .find(|(a, b)| **b != **a + 1)
    {
        first_shifted = first_shifted.min(a + 1);
    }
    Draws {
        by_seq: out,
        first_shifted,
    }
}

#[test]
fn netem_on_one_edge_is_applied_measured_and_drawn_as_in_the_simulator() {
    let _serial = serial();
    let dir = RunDir::new("netem-launch");
    let out = coop_launch(SCENARIO, DURATION_S, &dir, &["--set", IMPAIRMENT])
        .wait(Duration::from_secs(120));
    assert!(out.status.success(), "coop launch failed:\n{}", out.text());
    // Delays, drops and reordering are the loop's inbox work: still no allocation.
    coop_tests::assert_loops_never_allocated(dir.path(), 5);

    // `coop analyze` from the files alone: the configured impairment next to the measured.
    let (text, analysis) = coop_analyze(&dir);
    assert!(text.contains("netem: configured | measured"), "{text}");
    let summary = read_json(&analysis.join("summary.json"));
    let edges = summary["edges"].as_array().expect("edges[]");
    assert_eq!(edges.len(), 8, "ch5 has 8 edges with the pins: {summary}");
    for e in edges {
        let (from, to) = (e["from"].as_u64().unwrap(), e["to"].as_u64().unwrap());
        let n = &e["netem"];
        let mean = n["added_delay_mean_ms"].as_f64().expect("added delay");
        let loss = n["measured_loss"].as_f64().expect("measured loss");
        eprintln!("{from}->{to}: added delay mean {mean:.3} ms, loss {loss:.4}");
        if (from, to) == (2, 3) {
            assert_eq!(n["delay_ms"], 20.0);
            assert!((mean - 20.0).abs() <= 1.0, "2->3 added delay {mean} ms");
            assert!((loss - 0.1).abs() <= 0.01, "2->3 loss {loss}");
            let fates = &e["fates"];
            assert!(fates["dropped_netem"].as_u64().unwrap() > 500, "{fates}");
        } else {
            assert!(mean.abs() < 1e-6, "{from}->{to} unimpaired: {mean} ms");
            assert_eq!(loss, 0.0, "{from}->{to} unimpaired");
            assert!(e["fates"].get("dropped_netem").is_none(), "{e}");
        }
    }

    // The agent's final LoopStats carries the same per-edge counts as its report.
    let rec = Recording::read(dir.join("agent-3.mcap")).expect("read agent-3.mcap");
    let stats = final_loop_stats(&rec, NAME, 3);
    let report = read_report(dir.path(), ProcessRole::Agent, 3);
    assert_eq!(stats.edge_count, 1, "node 3 hears node 2 only");
    let edge = &stats.edges[0];
    let counts = &report.edges[0].fates;
    assert_eq!((edge.source, edge.used), (2, counts.used));
    assert_eq!(edge.dropped_netem, counts.dropped.values().sum::<u64>());
    assert_eq!(stats.rx_dropped_netem, edge.dropped_netem);
    assert!(edge.stale > 0 && edge.offered >= 9000, "{edge:?}");

    // The same draws in both clocks: `coop sim --record` of the same scenario and seed.
    let sim_dir = RunDir::new("netem-sim");
    coop_sim(
        SCENARIO,
        DURATION_S,
        &[
            "--set".as_ref(),
            IMPAIRMENT.as_ref(),
            "--record".as_ref(),
            sim_dir.path().as_os_str(),
        ],
    );
    let simulated = fates(&sim_dir.join("sim.mcap"), 3, 2);
    let launched = fates(&dir.join("agent-3.mcap"), 3, 2);
    // Samples the launch's link never saw at the start: its draw k is the simulator's k.
    let late_start = launched.first().saturating_sub(simulated.first());
    let shifted = launched.first_shifted;
    let (mut compared, mut dropped, mut worst_ns) = (0, 0, 0i64);
    for (seq, real) in launched.by_seq.range(..shifted) {
        let Some(virt) = simulated.by_seq.get(&(seq - late_start)) else {
            continue;
        };
        let netem_of = |f: &[(Fate, i64)]| -> (bool, i64) {
            let drop = f.iter().any(|(fate, _)| *fate == Fate::DroppedNetem);
            (drop, f.iter().map(|(_, d)| *d).max().unwrap_or(0))
        };
        let ((real_drop, real_delay), (virt_drop, virt_delay)) = (netem_of(real), netem_of(virt));
        assert_eq!(
            real_drop, virt_drop,
            "seq {seq}: launch {real:?} vs sim {virt:?}"
        );
        dropped += usize::from(real_drop);
        worst_ns = worst_ns.max((real_delay - virt_delay).abs());
        compared += 1;
    }
    eprintln!(
        "2->3: {compared} samples compared (from seq {} up to {shifted}, {late_start} never \
         reached the link at the start), {dropped} dropped in both, worst delay difference \
         {worst_ns} ns",
        launched.first()
    );
    // On an idle machine every sample reaches the link (measured: all 10000); a loaded
    // one may stall the loop long enough to lose some before it, which ends the comparison.
    assert!(compared >= 1000, "{compared} compared");
    // The delay draws are the same numbers; they differ only where the link's clock
    // (never backwards) held an offer a little later in real time.
    assert!(worst_ns < 1_000_000, "delay draws differ by {worst_ns} ns");

    // Issue 11: the same run replayed off-line, bit for bit.
    super::replay::replays_bit_for_bit_and_detects_a_changed_input(
        &dir,
        5,
        DURATION_S,
        &sim_dir.join("sim.mcap"),
    );
}

/// THEORY.md 5, "no live path to the leader", in real processes: the leader's pin of node 1
/// is cut from 1 s to 2.5 s with a 0.1 s link timeout, so the cycle 1 -> 2 -> 3 loses its
/// path (nodes 4 and 5 keep theirs through the pin of 4). Each agent learns it from its
/// in-neighbours' published hop counts alone: its report counts one loss and the steps
/// without a path, as `coop sim` counts them for the same scenario, its ControlStep
/// records mark them (`leader_hops` 255), and its stderr says so.
#[test]
fn agents_that_lose_their_path_to_the_leader_report_it_as_the_simulator_does() {
    let _serial = serial();
    let cut = "netem.edges=[{from=0,to=1,outages=[{start_s=1.0,end_s=2.5}]}]";
    let timeout = "robustness.link_timeout_s=0.1";
    let duration_s = 4.0;
    let dir = RunDir::new("leader-path");
    let out = coop_launch(
        SCENARIO,
        duration_s,
        &dir,
        &["--set", cut, "--set", timeout],
    )
    .wait(Duration::from_secs(120));
    assert!(out.status.success(), "coop launch failed:\n{}", out.text());

    let overrides = [
        format!("time.duration_s={duration_s}"),
        cut.into(),
        timeout.into(),
    ];
    let sim = simulate(SCENARIO, &overrides, &mut NoObserver);
    coop_tests::assert_loops_never_allocated(dir.path(), 5);
    for i in 1..=5u32 {
        let report = read_report(dir.path(), ProcessRole::Agent, i);
        let real = report
            .leader_path
            .expect("an agent reports its leader path");
        let virt = sim.network.node(i).expect("node in the sim report");
        let skipped = report.loop_stats.skipped;
        eprintln!("node {i}: launch {real:?} ({skipped} periods skipped), sim {virt:?}");
        let (steps, lost) = (real.steps_without_leader_path, real.leader_path_lost);
        if i <= 3 {
            // 1.5 s of cut less the 0.1 s timeout: ~1400 steps at 1 kHz (measured: 1398,
            // 1398, 1401, equal to the sim's); the clocks may differ by the network's
            // latency (20 steps), and a stalled host's skipped periods are steps not run
            // (measured: 1369 against 1398 with 37 skipped, in a run with up to 70 ms of
            // steal per second).
            assert_eq!(lost, 1, "node {i}: one loss");
            let want = virt.steps_without_leader_path;
            // The simulator's own count, as the README publishes it (deterministic).
            assert!(
                (1390..=1410).contains(&want),
                "node {i}: {want} steps without a path in the simulator, README 1398 to 1401"
            );
            assert!(
                steps <= want + 20 && steps + skipped + 20 >= want,
                "node {i}: {steps} steps without a path ({skipped} periods skipped), sim {want}"
            );
        } else {
            assert_eq!((steps, lost), (0, 0), "node {i} keeps its path");
        }
        let hops: Vec<(f64, u8)> = Recording::read(dir.join(&format!("agent-{i}.mcap")))
            .expect("read the agent's MCAP")
            .messages_on(&topics::control(NAME, i))
            .filter_map(|m| match m.decode() {
                Ok(Decoded::ControlStep(c)) => Some((c.t, c.leader_hops)),
                _ => None,
            })
            .collect();
        let without = hops.iter().filter(|(_, h)| *h == NO_LEADER_PATH).count() as u64;
        assert_eq!(
            without, steps,
            "node {i}: ControlStep records mark the same steps"
        );
        let at = |t_s: f64| hops.iter().find(|(t, _)| *t >= t_s).map(|(_, h)| *h);
        // Before and after the cut: the static graph's shortest paths (1 pinned, 1 -> 2
        // -> 3, 4 pinned, 4 -> 5).
        let static_hops = [1, 2, 3, 1, 2][i as usize - 1];
        assert_eq!(at(0.5), Some(static_hops), "node {i} before the cut");
        assert_eq!(at(3.5), Some(static_hops), "node {i} after the cut");
    }
    let text = out.text();
    assert!(
        text.contains("no live path to the leader"),
        "the agents warn on stderr:\n{text}"
    );
}
