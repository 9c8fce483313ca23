//! The Zenoh transport with real sessions on loopback, several in this one process (each a
//! separate Zenoh runtime talking TCP to the others), bootstrapped as coop does it: the
//! leader listens on a given port, agents listen on port 0 and connect to the leader.
//!
//! Waits are bounded (`eventually`), never asserted on: each assertion is about what
//! arrived, not how fast.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::sample::Sample;
use common::wire::{NodeState, StartAnnouncement};
use runtime::rt::handoff::Handoff;
use runtime::rt::slot::Slot;
use runtime::transport::attachment::Attachment;
use runtime::transport::keys::{self, Scenario};
use runtime::transport::liveliness::{self, NeighbourWatch};
use runtime::transport::publisher::{PublishOptions, StatePublisher};
use runtime::transport::session::{self, TransportConfig};
use runtime::transport::stage::SlotStage;
use runtime::transport::start::{self, StartBeacon, StartWait};
use runtime::transport::subscriber::{Edge, Fate, Inbox, Observer, Reject};
use runtime::transport::{wall_clock_ns, TransportError};
use zenoh::{Session, Wait};

/// Upper bound of every wait for something that should happen.
const PATIENCE: Duration = Duration::from_secs(20);

/// Polls `cond` every 5 ms until it holds or [`PATIENCE`] passes; returns its last value.
fn eventually(mut cond: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + PATIENCE;
    loop {
        if cond() {
            return true;
        }
        if Instant::now() > deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A leader session on a free port, and its endpoint for the agents.
fn leader() -> (Session, String) {
    let ep = session::free_loopback_endpoint().unwrap();
    let s = session::open(&TransportConfig::Embedded {
        listen: vec![ep.clone()],
        connect: vec![],
    })
    .unwrap();
    (s, ep)
}

/// An agent session: port-0 listener, connected to the leader only.
fn agent(leader: &str) -> Session {
    session::open(&TransportConfig::Embedded {
        listen: vec![],
        connect: vec![leader.to_owned()],
    })
    .unwrap()
}

fn sample(node: u32, seq: u64) -> Sample {
    let mut s = Sample::zeros(node, 1, 2);
    s.seq = seq;
    s.t = seq as f64 * 1e-3;
    s.stamp_ns = wall_clock_ns();
    s.x[0][0] = node as f64 + 0.5;
    s
}

/// A node: its publisher and its inbox with one slot per in-neighbour.
struct Node {
    queue: Arc<Handoff<Sample>>,
    publisher: StatePublisher,
    inbox: Inbox,
    slots: Vec<(u32, Arc<Slot<Sample>>)>,
    observed: Arc<Mutex<Vec<String>>>,
}

impl Node {
    fn new(session: &Session, scenario: &Scenario, id: u32, sources: &[u32]) -> Node {
        let queue = Arc::new(Handoff::new(16).unwrap());
        let publisher = StatePublisher::spawn(
            session,
            scenario,
            id,
            Arc::clone(&queue),
            PublishOptions::default(),
            None,
        )
        .unwrap();
        let slots: Vec<_> = sources
            .iter()
            .map(|&j| (j, Arc::new(Slot::new(Sample::zeros(j, 1, 2)))))
            .collect();
        let edges = slots
            .iter()
            .map(|(j, slot)| Edge {
                source: *j,
                stage: Arc::new(SlotStage::new(Arc::clone(slot))),
            })
            .collect();
        let observed = Arc::new(Mutex::new(Vec::new()));
        let observer: Observer = {
            let observed = Arc::clone(&observed);
            Arc::new(move |e| observed.lock().unwrap().push(e.key.to_owned()))
        };
        let inbox =
            Inbox::declare(session, scenario, (edges, (1, 2), None), Some(observer)).unwrap();
        Node {
            queue,
            publisher,
            inbox,
            slots,
            observed,
        }
    }

    fn slot(&self, source: u32) -> &Slot<Sample> {
        &self.slots.iter().find(|(j, _)| *j == source).unwrap().1
    }
}

#[test]
fn samples_flow_along_the_configured_edges_only() {
    let scenario = Scenario::new("flow").unwrap();
    let (s0, ep) = leader();
    let (s1, s2) = (agent(&ep), agent(&ep));
    // Digraph: 0 -> 1, 2 -> 1, 1 -> 2. Node 2 does not hear node 0; node 0 hears nobody.
    let nodes = [
        Node::new(&s0, &scenario, 0, &[]),
        Node::new(&s1, &scenario, 1, &[0, 2]),
        Node::new(&s2, &scenario, 2, &[1]),
    ];

    // Every node publishes at ~200 Hz until each edge delivered.
    let stop = Arc::new(AtomicBool::new(false));
    let pumps: Vec<_> = nodes
        .iter()
        .enumerate()
        .map(|(id, n)| {
            let (queue, stop) = (Arc::clone(&n.queue), Arc::clone(&stop));
            std::thread::spawn(move || {
                let mut seq = 0;
                while !stop.load(Ordering::Acquire) {
                    queue.push(sample(id as u32, seq));
                    seq += 1;
                    std::thread::sleep(Duration::from_millis(5));
                }
            })
        })
        .collect();
    let delivered = eventually(|| {
        nodes[1].slot(0).read().version > 0
            && nodes[1].slot(2).read().version > 0
            && nodes[2].slot(1).read().version > 0
    });
    stop.store(true, Ordering::Release);
    for p in pumps {
        p.join().unwrap();
    }
    assert!(
        delivered,
        "leader->agent and agent<->agent samples must flow"
    );

    // Each slot holds its source's sample, intact.
    for (node, source) in [(1, 0), (1, 2), (2, 1)] {
        let v = nodes[node].slot(source).read().value;
        assert_eq!(v.node, source);
        assert_eq!(v.x[0][0], source as f64 + 0.5);
    }
    // Nothing rejected, and each inbox saw only its sources' keys.
    for (node, sources) in [(1usize, vec![0, 2]), (2, vec![1])] {
        let inbox = &nodes[node].inbox;
        assert_eq!(inbox.stats().len(), sources.len());
        for st in inbox.stats() {
            assert!(st.accepted() > 0);
            assert_eq!(st.rejected_total(), 0, "{:?}", st.last_rejection());
            assert_eq!(st.received(), st.accepted());
        }
        let allowed: Vec<String> = sources.iter().map(|&j| keys::state(&scenario, j)).collect();
        let observed = nodes[node].observed.lock().unwrap();
        assert!(!observed.is_empty());
        assert!(observed.iter().all(|k| allowed.contains(k)), "{observed:?}");
    }
    assert!(
        nodes[2].inbox.edge(0).is_none(),
        "node 2 must not hear node 0"
    );
    assert!(nodes[0].observed.lock().unwrap().is_empty());
    for n in nodes {
        let stats = n.publisher.shutdown();
        assert!(stats.published() > 0);
        assert_eq!(stats.failed(), 0);
    }
}

#[test]
fn foreign_forged_and_malformed_samples_are_counted_not_delivered() {
    let scenario = Scenario::new("locality").unwrap();
    let (s_agent, ep) = leader();
    let foreign = agent(&ep);
    // The agent hears node 1 only.
    let me = Node::new(&s_agent, &scenario, 5, &[1]);
    let edge = Arc::clone(me.inbox.edge(1).unwrap());
    let put = |key: &str, payload: Vec<u8>, att: Option<[u8; 16]>| {
        let b = foreign.put(key, payload);
        match att {
            Some(a) => b.attachment(a).wait(),
            None => b.wait(),
        }
        .unwrap()
    };
    let genuine = |seq| {
        let s = sample(1, seq);
        (
            NodeState::from_sample(&s).encode(),
            Some(Attachment::of(&s).encode()),
        )
    };

    // Until the agent's subscription is known to the foreign session, puts go nowhere:
    // repeat a genuine sample until one is accepted.
    let mut seq = 0;
    assert!(eventually(|| {
        let (p, a) = genuine(seq);
        seq += 1;
        put(&keys::state(&scenario, 1), p, a);
        edge.accepted() > 0
    }));

    // A valid sample of node 3 on node 3's key: not subscribed, never arrives.
    let s3 = sample(3, 0);
    put(
        &keys::state(&scenario, 3),
        NodeState::from_sample(&s3).encode(),
        Some(Attachment::of(&s3).encode()),
    );
    // Node 3's state on node 1's key.
    put(
        &keys::state(&scenario, 1),
        NodeState::from_sample(&s3).encode(),
        Some(Attachment::of(&s3).encode()),
    );
    // Garbage, NaN, a foreign wire version, no attachment, a lying attachment.
    let key1 = keys::state(&scenario, 1);
    put(&key1, b"definitely not CDR".to_vec(), None);
    let mut nan = NodeState::from_sample(&sample(1, 1000));
    nan.x[0] = f64::NAN;
    put(
        &key1,
        nan.encode(),
        Some(Attachment::of(&sample(1, 1000)).encode()),
    );
    let mut v9 = NodeState::from_sample(&sample(1, 1001));
    v9.version = 9;
    put(&key1, v9.encode(), None);
    put(&key1, genuine(1002).0, None);
    put(
        &key1,
        genuine(1003).0,
        Some(
            Attachment {
                seq: 7,
                stamp_ns: 7,
            }
            .encode(),
        ),
    );
    // A put on a wildcard key that covers node 1's key.
    let (p, a) = genuine(1004);
    put(&format!("coop/{scenario}/*/state"), p, a);
    // Marker: once this genuine sample is in, everything put before it arrived (one link,
    // one priority: in order).
    let (p, a) = genuine(2000);
    put(&key1, p, a);
    assert!(eventually(|| me.slot(1).read().value.seq == 2000));

    assert_eq!(edge.rejected(Reject::NodeMismatch), 1);
    assert_eq!(edge.rejected(Reject::Malformed), 1);
    assert_eq!(edge.rejected(Reject::NonFinite), 1);
    assert_eq!(edge.rejected(Reject::Version), 1);
    assert_eq!(edge.rejected(Reject::Attachment), 2);
    assert_eq!(edge.rejected(Reject::ForeignSource), 1);
    assert_eq!(edge.rejected_total(), 7);
    assert_eq!(edge.received(), edge.accepted() + edge.rejected_total());
    assert!(edge.last_rejection().unwrap().starts_with("foreign_source"));
    // Node 3's key never reached the agent.
    let observed = me.observed.lock().unwrap();
    assert!(!observed.contains(&keys::state(&scenario, 3)));
    // The slot only ever held genuine node-1 samples.
    assert_eq!(me.slot(1).read().value.node, 1);
}

#[test]
fn observer_sees_each_fate_with_the_raw_bytes() {
    let scenario = Scenario::new("observer").unwrap();
    let (s_agent, ep) = leader();
    let foreign = agent(&ep);
    let slot = Arc::new(Slot::new(Sample::zeros(1, 1, 2)));
    // (payload, rejection reason if rejected) of every received sample.
    type Log = Mutex<Vec<(Vec<u8>, Option<Reject>)>>;
    let log: Arc<Log> = Arc::default();
    let observer: Observer = {
        let log = Arc::clone(&log);
        Arc::new(move |e| {
            let fate = match e.fate {
                Fate::Accepted(_) => None,
                Fate::Rejected { reason, .. } => Some(reason),
            };
            log.lock().unwrap().push((e.payload.to_vec(), fate));
        })
    };
    let _inbox = Inbox::declare(
        &s_agent,
        &scenario,
        (
            vec![Edge {
                source: 1,
                stage: Arc::new(SlotStage::new(Arc::clone(&slot))),
            }],
            (1, 2),
            None,
        ),
        Some(observer),
    )
    .unwrap();
    let key = keys::state(&scenario, 1);
    let s = sample(1, 0);
    let good = NodeState::from_sample(&s).encode();
    assert!(eventually(|| {
        foreign
            .put(&key, good.clone())
            .attachment(Attachment::of(&s).encode())
            .wait()
            .unwrap();
        slot.read().version > 0
    }));
    foreign.put(&key, b"junk".to_vec()).wait().unwrap();
    assert!(eventually(|| log
        .lock()
        .unwrap()
        .iter()
        .any(|(p, _)| p == b"junk")));
    let log = log.lock().unwrap();
    assert!(log.iter().any(|(p, f)| p == &good && f.is_none()));
    assert!(log
        .iter()
        .any(|(p, f)| p == b"junk" && *f == Some(Reject::Malformed)));
}

#[test]
fn waiting_for_nodes_names_the_missing_ones() {
    let scenario = Scenario::new("alive").unwrap();
    let (s0, ep) = leader();
    let s1 = agent(&ep);
    let _t0 = liveliness::announce(&s0, &scenario, 0).unwrap();
    let _t1 = liveliness::announce(&s1, &scenario, 1).unwrap();
    let roster = liveliness::Roster::declare(&s0, &scenario).unwrap();
    roster.wait_for(&[0, 1], PATIENCE).unwrap();
    let e = roster
        .wait_for(&[0, 1, 2, 7], Duration::from_millis(300))
        .unwrap_err();
    match &e {
        TransportError::MissingNodes { nodes, .. } => assert_eq!(nodes, &[2, 7]),
        other => panic!("expected MissingNodes, got {other}"),
    }
    let msg = e.to_string();
    assert!(msg.contains("[2, 7]") && msg.contains("alive"), "{msg}");

    // Tokens whose key names no node (not a canonical decimal id) are counted, never a node.
    let _forged: Vec<_> = ["coop/alive/01/alive", "coop/alive/x/alive"]
        .into_iter()
        .map(|k| s1.liveliness().declare_token(k).wait().unwrap())
        .collect();
    assert!(eventually(|| roster.ignored() == 2), "{}", roster.ignored());
    assert_eq!(roster.alive().into_iter().collect::<Vec<_>>(), [0, 1]);
}

#[test]
fn a_closed_session_is_seen_as_a_lost_neighbour() {
    let scenario = Scenario::new("loss").unwrap();
    let (s0, ep) = leader();
    let s1 = agent(&ep);
    let s2 = agent(&ep);
    let watch = NeighbourWatch::declare(&s0, &scenario, &[1, 2]).unwrap();
    let _t1 = liveliness::announce(&s1, &scenario, 1).unwrap();
    let _t2 = liveliness::announce(&s2, &scenario, 2).unwrap();
    assert!(eventually(|| watch
        .neighbours()
        .iter()
        .all(|n| n.is_alive())));
    assert_eq!(watch.losses(), 0);

    s1.close().wait().unwrap();
    assert!(eventually(|| watch.losses() == 1));
    let n1 = watch.neighbour(1).unwrap();
    assert!(n1.was_lost() && !n1.is_alive());
    assert_eq!((n1.appeared(), n1.losses()), (1, 1));
    let n2 = watch.neighbour(2).unwrap();
    assert!(!n2.was_lost() && n2.is_alive());
    assert!(watch.neighbour(3).is_none());
}

#[test]
fn agents_learn_the_start_instant_from_the_leader() {
    let scenario = Scenario::new("start").unwrap();
    let (s0, ep) = leader();
    let s1 = agent(&ep);
    let start_ns = wall_clock_ns() + 60_000_000_000;
    let beacon = StartBeacon::spawn(
        &s0,
        &scenario,
        (start_ns, 12.5),
        Duration::from_millis(20),
        None,
    )
    .unwrap();
    let a = StartWait::declare(&s1, &scenario, 12.5)
        .unwrap()
        .wait(PATIENCE)
        .unwrap();
    assert_eq!(a.start.as_ns(), start_ns);
    assert_eq!(a.scenario, "start");
    assert_eq!(a.duration_s, 12.5);
    assert!(beacon.stop() >= 1);

    let e = StartBeacon::spawn(
        &s0,
        &scenario,
        (start_ns, f64::NAN),
        Duration::from_millis(20),
        None,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("duration_s"), "{e}");
}

/// A process that joins a run under way (a restarted agent) learns the start from those
/// that serve it, at once: no beacon runs here, so before the wait asked, it waited for a
/// put that never came (and a real restart for the leader's next one, up to 0.5 s, while
/// its arrival queues filled).
#[test]
fn a_joining_agent_asks_for_the_start_of_a_run_under_way() {
    let scenario = Scenario::new("joining").unwrap();
    let (s0, ep) = leader();
    let s1 = agent(&ep);
    let start_ns = wall_clock_ns() - 2_000_000_000;
    let _serve = start::serve_start(&s0, &scenario, start_ns, 10.0).unwrap();
    let mut found = None;
    // Each wait asks once, when declared; the first may go before the route to s0's
    // queryable is known.
    assert!(eventually(|| {
        let wait = StartWait::declare(&s1, &scenario, 10.0).unwrap();
        found = wait.wait(Duration::from_millis(300)).ok();
        found.is_some()
    }));
    let a = found.unwrap();
    assert_eq!((a.start.as_ns(), a.duration_s), (start_ns, 10.0));
    // A server of another duration's run is no start for this one.
    let wait = StartWait::declare(&s1, &scenario, 40.0).unwrap();
    assert!(wait.wait(Duration::from_millis(500)).is_err());
}

/// Garbage and announcements of another run (scenario, duration), of a start two days
/// ahead or of a run long over are ignored and counted; the wait times out saying so, and
/// with the noise still flowing the leader's announcement gets through.
#[test]
fn waiting_for_start_ignores_bad_announcements_and_says_so() {
    let scenario = Scenario::new("nostart").unwrap();
    let (s0, ep) = leader();
    let s1 = agent(&ep);
    let stop = Arc::new(AtomicBool::new(false));
    let puts = Arc::new(AtomicU64::new(0));
    let noise = {
        let (stop, puts, s0, key) = (
            Arc::clone(&stop),
            Arc::clone(&puts),
            s0.clone(),
            keys::start(&scenario),
        );
        std::thread::spawn(move || {
            let now = wall_clock_ns();
            let day_ns = 86_400_000_000_000;
            let unusable = [
                b"garbage".to_vec(),
                StartAnnouncement::new(now, now, "other", 1.0).encode(),
                StartAnnouncement::new(now, now, "nostart", 2.0).encode(),
                StartAnnouncement::new(now, now + 2 * day_ns, "nostart", 1.0).encode(),
                StartAnnouncement::new(now, 1, "nostart", 1.0).encode(),
            ];
            while !stop.load(Ordering::Acquire) {
                for bytes in &unusable {
                    s0.put(&key, bytes.clone()).wait().unwrap();
                }
                puts.fetch_add(unusable.len() as u64, Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(5));
            }
        })
    };
    // One wait in slices (as a process waits, to notice signals): each slice's error
    // counts what every slice before it ignored too.
    let wait = StartWait::declare(&s1, &scenario, 1.0).unwrap();
    let ignored = |e: TransportError| match e {
        TransportError::NoStart { ignored, .. } => ignored,
        other => panic!("expected NoStart, got {other}"),
    };
    let first = ignored(wait.wait(Duration::from_millis(1500)).unwrap_err());
    let e = wait.wait(Duration::from_millis(1500)).unwrap_err();
    assert!(e.to_string().contains("nostart"), "{e}");
    let second = ignored(e);
    assert!(first >= 5 && second > first, "{first}, then {second}");
    // The genuine announcement, among the noise.
    let start_ns = wall_clock_ns() + 60_000_000_000;
    let beacon = StartBeacon::spawn(
        &s0,
        &scenario,
        (start_ns, 1.0),
        Duration::from_millis(20),
        None,
    )
    .unwrap();
    let a = wait.wait(PATIENCE).unwrap();
    assert_eq!((a.start.as_ns(), a.duration_s), (start_ns, 1.0));
    beacon.stop();
    stop.store(true, Ordering::Release);
    noise.join().unwrap();
    assert!(puts.load(Ordering::Relaxed) > 0);
}

/// A restarted leader asks the run's processes for its start: it gets the run's t = 0;
/// nothing when none serves it; and an error naming both durations when the run under way
/// lasts another time (processes set up with other overrides), rather than a second run.
#[test]
fn a_restarted_leader_learns_the_start_and_refuses_a_run_of_another_duration() {
    let scenario = Scenario::new("query").unwrap();
    let (s0, ep) = leader();
    let s1 = agent(&ep);
    let quick = Duration::from_millis(500);
    assert!(start::query_start(&s0, &scenario, 10.0, quick)
        .unwrap()
        .is_none());
    let start_ns = wall_clock_ns() + 5_000_000_000;
    let _serve = start::serve_start(&s1, &scenario, start_ns, 10.0).unwrap();
    let mut found = None;
    assert!(eventually(|| {
        found = start::query_start(&s0, &scenario, 10.0, quick).unwrap();
        found.is_some()
    }));
    assert_eq!(found.unwrap().start.as_ns(), start_ns);
    let e = start::query_start(&s0, &scenario, 40.0, quick).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("duration_s") && msg.contains("a 10 s run"),
        "{msg}"
    );
}

#[test]
fn the_sent_observer_sees_every_put_payload() {
    let scenario = Scenario::new("sent").unwrap();
    let (s0, _) = leader();
    let queue = Arc::new(Handoff::new(8).unwrap());
    let seen: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
    let observer = {
        let seen = Arc::clone(&seen);
        Box::new(move |_: &Sample, bytes: &[u8]| seen.lock().unwrap().push(bytes.to_vec()))
    };
    let publisher = StatePublisher::spawn(
        &s0,
        &scenario,
        4,
        Arc::clone(&queue),
        PublishOptions::default(),
        Some(observer),
    )
    .unwrap();
    for seq in 0..3 {
        assert!(queue.push(sample(4, seq)));
    }
    let stats = publisher.shutdown();
    assert_eq!((stats.published(), stats.failed()), (3, 0));
    let seqs: Vec<u64> = seen
        .lock()
        .unwrap()
        .iter()
        .map(|b| NodeState::decode_sample(b).unwrap().seq)
        .collect();
    assert_eq!(seqs, [0, 1, 2]);
}
