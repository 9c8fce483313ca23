//! Which nodes are up: each process holds a Zenoh liveliness token on its
//! [`alive`](keys::alive) key for as long as it runs. Zenoh deletes the token when the process
//! ends, crashes or loses the network (on loopback about 2 ms after `kill -9`), so a
//! subscriber to the token sees a neighbour's loss at once, independently of its data.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use super::keys::{self, Scenario};
use super::{worth_logging, TransportError};

/// Declares node `node`'s liveliness token; keep it for the life of the process (dropping it
/// announces the node gone).
pub fn announce(
    session: &Session,
    scenario: &Scenario,
    node: u32,
) -> Result<LivelinessToken, TransportError> {
    let key = keys::alive(scenario, node);
    session
        .liveliness()
        .declare_token(key.clone())
        .wait()
        .map_err(|e| TransportError::zenoh(format!("declare liveliness token {key}"), e))
}

/// Which nodes of a run hold their liveliness token, from one subscription to
/// [`alive_any`](keys::alive_any) that a process declares once and keeps while it waits
/// (a wait is cut into slices to notice signals: one subscription for all of them, rather
/// than a declaration, a history query and an undeclaration on the network per slice).
pub struct Roster {
    scenario: Scenario,
    alive: Arc<(Mutex<BTreeSet<u32>>, Condvar)>,
    ignored: Arc<AtomicU64>,
    _subscriber: Subscriber<()>,
}

impl Roster {
    /// Subscribes to every node's token of `scenario` (with history, so tokens that already
    /// exist are seen at once).
    pub fn declare(session: &Session, scenario: &Scenario) -> Result<Roster, TransportError> {
        let alive = Arc::new((Mutex::new(BTreeSet::new()), Condvar::new()));
        let key = keys::alive_any(scenario);
        let (table, scn) = (Arc::clone(&alive), scenario.clone());
        let ignored = Arc::new(AtomicU64::new(0));
        let ignored_cb = Arc::clone(&ignored);
        let subscriber = session
            .liveliness()
            .declare_subscriber(key.clone())
            .history(true)
            .callback(move |s| {
                // `coop/<s>/01/alive` or `coop/<s>/x/alive`: no node's token (a node's key
                // is its id in canonical decimal), counted and said, never a node.
                let Some(node) = keys::node_of_alive(&scn, s.key_expr().as_str()) else {
                    if s.kind() == SampleKind::Delete {
                        return;
                    }
                    let n = ignored_cb.fetch_add(1, Ordering::Relaxed) + 1;
                    if worth_logging(n) {
                        tracing::warn!(
                            key = s.key_expr().as_str(),
                            "a liveliness token whose key names no node ignored ({n} so far)"
                        );
                    }
                    return;
                };
                let (set, changed) = &*table;
                let mut set = set.lock().unwrap_or_else(PoisonError::into_inner);
                match s.kind() {
                    SampleKind::Put => set.insert(node),
                    SampleKind::Delete => set.remove(&node),
                };
                changed.notify_all();
            })
            .wait()
            .map_err(|e| TransportError::zenoh(format!("subscribe to liveliness {key}"), e))?;
        Ok(Roster {
            scenario: scenario.clone(),
            alive,
            ignored,
            _subscriber: subscriber,
        })
    }

    /// The nodes that hold their token now.
    pub fn alive(&self) -> BTreeSet<u32> {
        self.alive
            .0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Liveliness tokens that appeared under the run's `alive` keys with a key that names
    /// no node (not the canonical decimal id), each ignored (their removal is not counted).
    pub fn ignored(&self) -> u64 {
        self.ignored.load(Ordering::Relaxed)
    }

    /// Blocks until every node in `nodes` holds its token, or `timeout` passes; the error
    /// then names the nodes still missing. A node that appeared and vanished again counts
    /// as missing.
    pub fn wait_for(&self, nodes: &[u32], timeout: Duration) -> Result<(), TransportError> {
        let deadline = Instant::now() + timeout;
        let (set, changed) = &*self.alive;
        let mut set = set.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            let missing: BTreeSet<u32> =
                nodes.iter().copied().filter(|n| !set.contains(n)).collect();
            if missing.is_empty() {
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(TransportError::MissingNodes {
                    scenario: self.scenario.to_string(),
                    nodes: missing.into_iter().collect(),
                    timeout,
                });
            }
            set = changed
                .wait_timeout(set, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }
}

/// Liveliness of one watched neighbour.
#[derive(Debug)]
pub struct NeighbourLiveness {
    node: u32,
    alive: AtomicBool,
    lost: AtomicBool,
    appeared: AtomicU64,
    losses: AtomicU64,
}

impl NeighbourLiveness {
    /// The neighbour's node id.
    pub fn node(&self) -> u32 {
        self.node
    }

    /// Whether its token is present now.
    pub fn is_alive(&self) -> bool {
        self.alive.load(Ordering::Acquire)
    }

    /// Whether its token was ever deleted since watching began (sticky: a neighbour that
    /// restarts stays flagged, because its state history was broken).
    pub fn was_lost(&self) -> bool {
        self.lost.load(Ordering::Acquire)
    }

    /// Times its token appeared.
    pub fn appeared(&self) -> u64 {
        self.appeared.load(Ordering::Relaxed)
    }

    /// Times its token went from present to deleted.
    pub fn losses(&self) -> u64 {
        self.losses.load(Ordering::Relaxed)
    }
}

/// Watches the liveliness tokens of a node's neighbours. The loop polls [`NeighbourWatch::losses`]
/// (one atomic load, no lock) each tick and looks closer when it changes.
pub struct NeighbourWatch {
    neighbours: Arc<[NeighbourLiveness]>,
    losses: Arc<AtomicU64>,
    /// Set when the run is over: neighbours ending their own runs are not losses.
    closed: Arc<AtomicBool>,
    _subscribers: Vec<Subscriber<()>>,
}

impl NeighbourWatch {
    /// Subscribes to the token of each node in `neighbours` (with history, so tokens that
    /// already exist are seen at once).
    pub fn declare(
        session: &Session,
        scenario: &Scenario,
        neighbours: &[u32],
    ) -> Result<NeighbourWatch, TransportError> {
        let nodes: BTreeSet<u32> = neighbours.iter().copied().collect();
        let table: Arc<[NeighbourLiveness]> = nodes
            .iter()
            .map(|&node| NeighbourLiveness {
                node,
                alive: AtomicBool::new(false),
                lost: AtomicBool::new(false),
                appeared: AtomicU64::new(0),
                losses: AtomicU64::new(0),
            })
            .collect();
        let losses = Arc::new(AtomicU64::new(0));
        let closed = Arc::new(AtomicBool::new(false));
        let mut subscribers = Vec::with_capacity(table.len());
        for i in 0..table.len() {
            let key = keys::alive(scenario, table[i].node);
            let (table_cb, losses_cb) = (Arc::clone(&table), Arc::clone(&losses));
            let closed_cb = Arc::clone(&closed);
            let sub = session
                .liveliness()
                .declare_subscriber(key.clone())
                .history(true)
                .callback(move |s| {
                    if closed_cb.load(Ordering::Acquire) {
                        return;
                    }
                    let n = &table_cb[i];
                    match s.kind() {
                        SampleKind::Put => {
                            n.alive.store(true, Ordering::Release);
                            if n.appeared.fetch_add(1, Ordering::Relaxed) > 0 {
                                tracing::info!(node = n.node, "neighbour back (liveliness token)");
                            }
                        }
                        // A loss is the token going from present to absent: a deletion
                        // repeated while it is absent (the mesh reporting one death over
                        // two routes) is not a second loss.
                        SampleKind::Delete => {
                            if n.alive.swap(false, Ordering::AcqRel) {
                                n.lost.store(true, Ordering::Release);
                                n.losses.fetch_add(1, Ordering::Relaxed);
                                losses_cb.fetch_add(1, Ordering::Release);
                                tracing::warn!(
                                    node = n.node,
                                    "neighbour lost (liveliness token deleted)"
                                );
                            }
                        }
                    }
                })
                .wait()
                .map_err(|e| TransportError::zenoh(format!("subscribe to liveliness {key}"), e))?;
            subscribers.push(sub);
        }
        Ok(NeighbourWatch {
            neighbours: table,
            losses,
            closed,
            _subscribers: subscribers,
        })
    }

    /// Stops watching at the end of the run: the neighbours then end their own runs, which
    /// is not a loss (no warning, no count).
    pub fn close(&self) {
        self.closed.store(true, Ordering::Release);
    }

    /// Token deletions seen so far, over all neighbours.
    pub fn losses(&self) -> u64 {
        self.losses.load(Ordering::Acquire)
    }

    /// Every watched neighbour, ascending by node id.
    pub fn neighbours(&self) -> &[NeighbourLiveness] {
        &self.neighbours
    }

    /// The watched neighbour `node`, if watched.
    pub fn neighbour(&self, node: u32) -> Option<&NeighbourLiveness> {
        self.neighbours.iter().find(|n| n.node == node)
    }
}
