//! A follower's receive side: what arrived over each incoming edge, how old it is, and
//! whether the edge counts as live, turned into the [`Neighbourhood`] a control step reads.
//!
//! One [`Inbox`] per follower, used by the simulator (virtual time) and by the agent
//! loop (real time) alike: no threads, no clock (time is the caller's `now_s`, scenario
//! seconds), and no allocation after [`Inbox::new`] (a corrupted message is re-encoded
//! on the stack to flip its bit: see [`Inbox::refresh`]). The data path it holds is
//! `sender publishes -> offer -> netem link (optional) -> poll -> validation -> slot ->
//! refresh -> Neighbourhood`, with every sample's fate counted per edge ([`EdgeCounts`])
//! and reported, one [`FateEvent`] per sample, to the caller's sink (the recorder).
//!
//! The leader is a named field ([`Inbox::leader`]), not a position in the edge list.
//!
//! The robustness options of THEORY.md 5 that act on received data live here
//! ([`RxPolicy`]): hold or extrapolate stale samples, a link timeout after which an edge
//! counts as absent (so `d_i + b_i` and the NLSR (5.8) are formed over live links only,
//! which [`Neighbourhood`] does by itself for weight-0 links), and the node's own state
//! delayed by the age of its neighbours' (processing delay).

use crate::controllers::{Neighbour, Neighbourhood};
use crate::sample::{Sample, MAX_DIM, MAX_ORDER, NO_LEADER_PATH};
use crate::topology::WeightSwitch;
use crate::wire::{
    check_magnitude, check_seq, check_state_reason, check_time, seq_horizon, NodeState, StateReject,
};
use netem::{ConfigError, DropReason, EdgeConfig, EdgeId, JitterDist, Link, NetemConfig, Verdict};
use serde::{Deserialize, Serialize};

/// What a control step does with a neighbour's latest sample, which is `age` seconds old.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StalePolicy {
    /// Use the sample as received (zero-order hold of the neighbour's state, THEORY.md 5).
    /// The law then sees `x_j(t - age)` in (3.5), (5.3) and the NLSR (5.8).
    #[default]
    Hold,
    /// Extrapolate each derivative order over the age with the higher orders the sender
    /// published (Taylor: `x^(k)(t) ~ sum_m x^(k+m)(t - age) age^m / m!`; for a mechanical
    /// agent `q + q' age + q'' age^2 / 2`, `q' + q'' age`, `q''`). Exact for a sender
    /// whose highest published derivative stayed constant over the age.
    Extrapolate,
}

/// What became of one sample offered to an edge: each sample (and each netem duplicate)
/// gets exactly one, reported once through the sink of [`Inbox::offer`],
/// [`Inbox::refresh`] or [`Inbox::finish`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SampleFate {
    /// A refresh read it for the first time (it reached the control step), `age_s` (s)
    /// after the sender's scenario time `t`.
    Used {
        /// Age when first read, s.
        age_s: f64,
    },
    /// Replaced by a newer sample before any refresh read it.
    Superseded,
    /// Released after a newer sample of the same sender (reordered by jitter, or a netem
    /// duplicate): the edge kept the newer one. Order is by the sender's sequence number
    /// as the transport carries it (a corrupted payload cannot reorder), which therefore
    /// must not be from beyond the receiver's clock ([`StateReject::Ahead`]).
    Stale,
    /// Dropped by netem, for this reason.
    Dropped(DropReason),
    /// Released by netem with a flipped bit and refused by validation, for this reason.
    Rejected(StateReject),
    /// Never read: still in the edge's slot (`in_flight: false`) or still held by the
    /// netem link (`in_flight: true`) when the run ended.
    UnusedAtEnd {
        /// Held by the link rather than the slot.
        in_flight: bool,
    },
}

impl SampleFate {
    /// Short snake_case reason for records: the drop or rejection reason, or what the
    /// fate means.
    pub fn reason(&self) -> &'static str {
        match self {
            SampleFate::Used { .. } => "",
            SampleFate::Superseded => "replaced before a step read it",
            SampleFate::Stale => "older than the sample already held",
            SampleFate::Dropped(r) => r.as_str(),
            SampleFate::Rejected(r) => r.name(),
            SampleFate::UnusedAtEnd { in_flight: false } => "still in the slot when the run ended",
            SampleFate::UnusedAtEnd { in_flight: true } => {
                "still on the netem link when the run ended"
            }
        }
    }
}

/// One sample's fate on the edge `source -> node`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FateEvent {
    /// Receiving follower.
    pub node: u32,
    /// Sending node (0 = leader).
    pub source: u32,
    /// The sender's sequence number.
    pub seq: u64,
    /// What became of it.
    pub fate: SampleFate,
    /// Delay the netem link added (release minus offer), s; 0 without a link or when
    /// dropped on offer.
    pub netem_delay_s: f64,
    /// When it was decided, s of the inbox's clock (scenario time).
    pub at_s: f64,
}

/// Where an inbox reports each [`FateEvent`] (the recorder, a test, or nothing).
pub type FateSink<'a> = &'a mut dyn FnMut(&FateEvent);

/// The receive-side robustness options (THEORY.md 5), one set per scenario.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RxPolicy {
    /// Hold or extrapolate stale samples.
    pub stale: StalePolicy,
    /// Age (s, scenario time) beyond which an edge's latest sample no longer counts: the
    /// edge gets weight 0, so `d_i + b_i` and the NLSR (5.8) are formed over the live links
    /// only. `None`: a sample counts however old it is.
    pub link_timeout_s: Option<f64>,
    /// Processing delay: the node's own state is read as old as its neighbours' samples
    /// (their weighted mean age), so the law sees `x_j(t - tau) - x_i(t - tau)` (THEORY.md 6).
    pub processing_delay: bool,
    /// Largest magnitude of a stored sample's state values ([`check_magnitude`]), in the
    /// state's units; beyond it a sample is refused as [`StateReject::Implausible`].
    /// `None`: no bound.
    pub max_abs_state: Option<f64>,
}

/// Fates of the samples offered on one edge. They balance ([`EdgeCounts::balanced`]):
/// `offered + duplicated = delivered + dropped + in_flight + flushed`,
/// `delivered = accepted + rejected + stale`, and every accepted sample is `used` by a
/// refresh, `superseded` by a newer one before any refresh read it, still `pending`, or
/// `unused` at the end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EdgeCounts {
    /// Samples offered to the edge.
    pub offered: u64,
    /// Extra copies made by netem's duplicate stage.
    pub duplicated: u64,
    /// Dropped by netem, per reason (in [`DropReason::ALL`] order).
    pub dropped: [u64; 5],
    /// Held by the link now.
    pub in_flight: u64,
    /// Taken off the link unreleased by [`Inbox::finish`] (fate "unused at end").
    pub flushed: u64,
    /// Released by the link (or, without one, handed over at once).
    pub delivered: u64,
    /// Delivered with a flipped bit (`Verdict::Corrupted`), accepted or rejected.
    pub corrupted: u64,
    /// Delivered, then refused by validation, per reason (in [`StateReject::ALL`] order).
    pub rejected: [u64; StateReject::ALL.len()],
    /// Delivered and valid, so stored in the edge's slot (corrupted ones included).
    pub accepted: u64,
    /// Accepted samples read by at least one refresh.
    pub used: u64,
    /// Accepted samples replaced by a newer arrival before any refresh read them.
    pub superseded: u64,
    /// Delivered after a newer sample of the same sender, so not stored.
    pub stale: u64,
    /// Accepted, not yet read, not yet replaced (0 or 1).
    pub pending: u64,
    /// Accepted and never read: still in the slot at [`Inbox::finish`].
    pub unused: u64,
}

impl EdgeCounts {
    /// Dropped by netem for `reason`.
    pub fn dropped(&self, reason: DropReason) -> u64 {
        let i = DropReason::ALL
            .iter()
            .position(|&r| r == reason)
            .unwrap_or(0);
        self.dropped[i]
    }

    /// Refused by validation for `reason`.
    pub fn rejected(&self, reason: StateReject) -> u64 {
        self.rejected[reason.index()]
    }

    /// Copies (samples and their netem duplicates) that never reached a step because
    /// netem dropped them or validation refused them (what a live view calls lost on this
    /// edge; a dropped duplicate of a sample that arrived counts too).
    pub fn lost(&self) -> u64 {
        self.dropped.iter().chain(&self.rejected).sum()
    }

    /// Whether every offered sample is accounted for (see the type's doc).
    pub fn balanced(&self) -> bool {
        let dropped: u64 = self.dropped.iter().sum();
        let rejected: u64 = self.rejected.iter().sum();
        self.offered + self.duplicated == self.delivered + dropped + self.in_flight + self.flushed
            && self.delivered == self.accepted + rejected + self.stale
            && self.accepted == self.used + self.superseded + self.pending + self.unused
    }
}

/// One incoming edge `source -> node` and what arrived over it.
pub struct InEdge {
    source: u32,
    weight: f64,
    /// Latest accepted sample (meaningful once `arrived`).
    latest: Sample,
    /// The sender's sequence number of `latest`, as the transport carried it.
    latest_seq: u64,
    /// Delay netem added to `latest`, s.
    latest_delay_s: f64,
    /// Release instant of `latest`, s.
    arrived_s: f64,
    arrived: bool,
    /// `latest` not yet read by a refresh.
    unread: bool,
    live: bool,
    link: Option<Link<Sample>>,
    counts: EdgeCounts,
    /// Formation: `o_i - o_j`, added to the positions of what the law reads
    /// ([`Inbox::with_formation`]); `None` outside a formation.
    shift: Option<[f64; MAX_DIM]>,
    /// The run's period, s: how far ahead of the clock a sequence number may be
    /// ([`seq_horizon`]).
    period_s: f64,
    /// A sequence number up to which [`seq_horizon`] was found to reach at an earlier
    /// release (the clock only moves on, so it still does): numbers at most this are
    /// believed without forming the horizon again, which a store then does about once a
    /// second instead of at every sample.
    believed_seq: u64,
    /// [`RxPolicy::max_abs_state`], infinite without a bound.
    max_abs_state: f64,
}

impl InEdge {
    fn new(
        source: u32,
        weight: f64,
        link: Option<Link<Sample>>,
        (period_s, max_abs_state): (f64, f64),
    ) -> Self {
        InEdge {
            source,
            weight,
            latest: Sample::zeros(source, 0, 0),
            latest_seq: 0,
            latest_delay_s: 0.0,
            arrived_s: f64::NEG_INFINITY,
            arrived: false,
            unread: false,
            live: false,
            link,
            counts: EdgeCounts::default(),
            shift: None,
            period_s,
            believed_seq: 0,
            max_abs_state,
        }
    }

    /// Sending node (0 = leader).
    pub fn source(&self) -> u32 {
        self.source
    }

    /// `a_ij` (or `b_i` for the leader), the weight while the edge is live.
    pub fn weight(&self) -> f64 {
        self.weight
    }

    /// The latest accepted sample, if any arrived.
    pub fn latest(&self) -> Option<&Sample> {
        self.arrived.then_some(&self.latest)
    }

    /// Age of the latest sample at `now_s`: `now_s - t` of the sender's scenario time, s.
    pub fn age(&self, now_s: f64) -> Option<f64> {
        self.arrived.then_some(now_s - self.latest.t)
    }

    /// Release instant of the latest sample, s (NEG_INFINITY before the first).
    pub fn arrived_s(&self) -> f64 {
        self.arrived_s
    }

    /// Whether the last refresh counted this edge (a sample arrived, the sender is alive,
    /// and the sample is younger than the link timeout).
    pub fn is_live(&self) -> bool {
        self.live
    }

    /// The fates of this edge's samples so far.
    pub fn counts(&self) -> EdgeCounts {
        let mut c = self.counts;
        if let Some(link) = &self.link {
            let s = link.stats();
            c.duplicated = s.duplicated;
            c.in_flight = s.queued;
            for (slot, r) in c.dropped.iter_mut().zip(DropReason::ALL) {
                *slot = s.dropped.get(r);
            }
        }
        c.pending = u64::from(self.arrived && self.unread);
        c
    }

    /// Stores a released sample (`seq` as the transport carried it, `delay_s` added by
    /// netem), unless it is numbered beyond the clock at its release `arrived_s`
    /// ([`StateReject::Ahead`], refused), carries a time its number and the clock rule out
    /// or a state value beyond the policy's bound ([`StateReject::Implausible`], refused:
    /// [`check_time`], [`check_magnitude`]) or is older than the one held
    /// ([`SampleFate::Stale`]); the one it replaces is superseded if nobody read it. The
    /// only copy of the sample on its way into the slot.
    fn store(
        &mut self,
        (s, seq): (&Sample, u64),
        (arrived_s, delay_s): (f64, f64),
        node: u32,
        sink: FateSink,
    ) {
        let mut event = FateEvent {
            node,
            source: self.source,
            seq,
            fate: SampleFate::Stale,
            netem_delay_s: delay_s,
            at_s: arrived_s,
        };
        let refused = if seq > self.believed_seq && !self.believes(seq, arrived_s) {
            Err(StateReject::Ahead)
        } else {
            check_time(s.t, seq, arrived_s, self.period_s)
                .and_then(|()| check_magnitude(s, self.max_abs_state))
        };
        if let Err(reason) = refused {
            self.counts.rejected[reason.index()] += 1;
            event.fate = SampleFate::Rejected(reason);
            sink(&event);
            return;
        }
        if self.arrived && seq <= self.latest_seq {
            self.counts.stale += 1;
            sink(&event);
            return;
        }
        if self.arrived && self.unread {
            self.counts.superseded += 1;
            event.seq = self.latest_seq;
            event.netem_delay_s = self.latest_delay_s;
            event.fate = SampleFate::Superseded;
            sink(&event);
        }
        self.counts.accepted += 1;
        self.latest = *s;
        self.latest_seq = seq;
        self.latest_delay_s = delay_s;
        self.arrived_s = arrived_s;
        self.arrived = true;
        self.unread = true;
    }

    /// Whether `seq` is within [`seq_horizon`] at `arrived_s` (then remembered in
    /// `believed_seq`). Out of line: a store needs it about once a second.
    #[cold]
    #[inline(never)]
    fn believes(&mut self, seq: u64, arrived_s: f64) -> bool {
        let horizon = seq_horizon(arrived_s, self.period_s);
        if check_seq(seq, horizon).is_err() {
            return false;
        }
        // `as` truncates towards 0 and saturates: at most the horizon itself.
        self.believed_seq = horizon as u64;
        true
    }

    /// A fate of the latest sample.
    fn latest_event(&self, node: u32, fate: SampleFate, at_s: f64) -> FateEvent {
        FateEvent {
            node,
            source: self.source,
            seq: self.latest_seq,
            fate,
            netem_delay_s: self.latest_delay_s,
            at_s,
        }
    }
}

/// Periods of messages a link holds beyond its worst delay: a real-time loop that wakes
/// late offers what arrived meanwhile in one burst (a full link drops with `QueueFull`,
/// counted).
pub const LINK_SLACK_PERIODS: usize = 64;

/// Periods of messages a link of worst delay `worst_delay_s` holds at `period_s` (s): its
/// delay's worth plus [`LINK_SLACK_PERIODS`]; its queue holds twice as many messages
/// (duplicates). What the scenario's bound on all links together counts.
pub fn link_periods(worst_delay_s: f64, period_s: f64) -> usize {
    (worst_delay_s / period_s).ceil() as usize + LINK_SLACK_PERIODS
}

/// How far back the own-state history of [`RxPolicy::processing_delay`] reaches at least
/// when there is no link timeout, s ([`own_history_span_s`]). Older requests get the
/// oldest sample held and are counted ([`Inbox::own_history_short`]).
pub const OWN_HISTORY_S: f64 = 1.0;

/// How far back the own-state history of [`RxPolicy::processing_delay`] reaches, s: the
/// longest of the in-links' worst delay `worst_link_s` and the link timeout
/// ([`OWN_HISTORY_S`] without one), so that the own sample as old as any neighbour's a
/// live link can hand over is held. The scenario checks bound it by this same span.
pub fn own_history_span_s(worst_link_s: f64, link_timeout_s: Option<f64>) -> f64 {
    worst_link_s.max(link_timeout_s.unwrap_or(OWN_HISTORY_S))
}

/// Ring of the node's own published samples, for [`RxPolicy::processing_delay`].
struct OwnHistory {
    ring: Vec<Sample>,
    /// Index of the newest entry.
    head: usize,
    len: usize,
    /// Requests older than the oldest sample held.
    short: u64,
}

impl OwnHistory {
    fn new(capacity: usize) -> Self {
        OwnHistory {
            ring: vec![Sample::zeros(0, 0, 0); capacity.max(1)],
            head: 0,
            len: 0,
            short: 0,
        }
    }

    fn push(&mut self, s: Sample) {
        self.head = (self.head + 1) % self.ring.len();
        self.ring[self.head] = s;
        self.len = (self.len + 1).min(self.ring.len());
    }

    /// Index of the newest sample with `t <= at_s` (up to rounding of the time grid), or
    /// of the oldest held (counted as short) if none is that old. By bisection over the
    /// entries' ages: they were pushed in time order, and the ring may hold 1e5 of them
    /// (a long link timeout), too many to scan on every step.
    fn at(&mut self, at_s: f64) -> Option<usize> {
        let n = self.ring.len();
        let index = |age: usize| (self.head + n - age) % n;
        let old_enough = |age: usize| self.ring[index(age)].t <= at_s + 1e-9;
        // Entries younger than `lo` are too new; from `hi` on they are old enough.
        let (mut lo, mut hi) = (0, self.len);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if old_enough(mid) {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        match self.len {
            0 => None,
            len if lo < len => Some(index(lo)),
            len => {
                self.short += 1;
                Some(index(len - 1))
            }
        }
    }
}

/// A follower's receive side (see the module doc).
pub struct Inbox {
    node: u32,
    dim: usize,
    orders: usize,
    policy: RxPolicy,
    /// In-edges from followers, ascending source id.
    edges: Vec<InEdge>,
    /// The leader's pin edge, if the node is pinned.
    leader: Option<InEdge>,
    /// Topology switches of this node's edges, by time; `next_switch` is the first not
    /// yet applied.
    switches: Vec<netem::TopologySwitch>,
    next_switch: usize,
    /// Weight changes of the in-edges at the switches of a switching topology, by time;
    /// `next_weight` is the first not yet applied.
    weights: Vec<WeightSwitch>,
    next_weight: usize,
    /// The time of the next switch of either kind, s (infinity when none is left).
    next_due_s: f64,
    /// What the last refresh handed to the law, one per entry of `edges`.
    neighbours: Vec<Neighbour>,
    leader_out: Neighbour,
    /// Weighted mean age of the live links at the last refresh, s.
    mean_age_s: f64,
    /// `1 +` the least [`Sample::hops`] over the live links at the last refresh
    /// (saturating; [`NO_LEADER_PATH`] with none).
    leader_hops: u8,
    /// One Jacobi step of `(L+B) q = 1` over the live links at the last refresh (infinite
    /// with none live), see [`Inbox::lyapunov_q`].
    lyapunov_q: f64,
    own: Option<OwnHistory>,
}

/// Worst delay a link with `cfg` adds, s (delay plus the largest jitter offset; a rate
/// stage may hold messages longer, which then drop as `QueueFull`, counted).
pub fn worst_delay_s(cfg: &EdgeConfig) -> f64 {
    let jitter_span = match cfg.jitter {
        JitterDist::Uniform => 1.0,
        JitterDist::Normal => netem::NORMAL_JITTER_SIGMAS,
        JitterDist::Pareto | JitterDist::ParetoNormal => netem::dist::PARETO_CAP,
    };
    (cfg.delay_ms + jitter_span * cfg.jitter_ms) / 1e3
}

/// The network an inbox sits on: netem's configuration and the master seed its links'
/// seeds are derived from ([`netem::edge_seed`], as the runtime does).
#[derive(Clone, Copy, Debug)]
pub struct Network<'a> {
    /// Impairments of every edge.
    pub netem: &'a NetemConfig,
    /// Master seed of the links.
    pub seed: u64,
}

impl Inbox {
    /// The receive side of follower `node` with in-edges `in_edges` (`(j, a_ij)`, weight 0
    /// for an edge not in the graph until a switch), the leader's pin edge with gain `pin`
    /// (`None`: never pinned; `Some(0.0)`: pinned only after a switch), samples of `dim` components and `orders` derivative
    /// orders, published every `period_s` seconds. With `network`, each edge gets a netem
    /// link sized for the messages its worst delay holds; without, samples are handed over
    /// at once. Allocates everything the loop will need.
    pub fn new(
        node: u32,
        (in_edges, pin): (&[(u32, f64)], Option<f64>),
        (dim, orders): (usize, usize),
        period_s: f64,
        network: Option<Network>,
        policy: RxPolicy,
    ) -> Result<Inbox, ConfigError> {
        let mut worst_s: f64 = 0.0;
        let mut edge = |source: u32, weight: f64| -> Result<InEdge, ConfigError> {
            let link = match network {
                Some(net) => {
                    let id = EdgeId::new(source, node);
                    let cfg = net.netem.edge_config(id);
                    let delay_s = worst_delay_s(cfg);
                    worst_s = worst_s.max(delay_s);
                    // Two messages per period at most (duplicates), plus slack for a
                    // burst of offers after a loop that woke late (`LINK_SLACK_PERIODS`).
                    let capacity = 2 * link_periods(delay_s, period_s);
                    Some(
                        Link::new(cfg, netem::edge_seed(net.seed, id), capacity)
                            .map_err(|e| e.within(format!("link {id}")))?,
                    )
                }
                None => None,
            };
            let bound = policy.max_abs_state.unwrap_or(f64::INFINITY);
            Ok(InEdge::new(source, weight, link, (period_s, bound)))
        };
        let edges = in_edges
            .iter()
            .map(|&(j, a)| edge(j, a))
            .collect::<Result<Vec<_>, _>>()?;
        let leader = pin.map(|b| edge(0, b)).transpose()?;
        let mut switches: Vec<netem::TopologySwitch> = network
            .map(|net| {
                net.netem
                    .switches
                    .iter()
                    .filter(|s| s.edge.to == node)
                    .copied()
                    .collect()
            })
            .unwrap_or_default();
        switches.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let horizon_s = own_history_span_s(worst_s, policy.link_timeout_s);
        let own = policy
            .processing_delay
            .then(|| OwnHistory::new((horizon_s / period_s).ceil() as usize + 4));
        let neighbours = edges
            .iter()
            .map(|e| Neighbour {
                weight: 0.0,
                sample: Sample::zeros(e.source, dim, orders),
            })
            .collect();
        Ok(Inbox {
            node,
            dim,
            orders,
            policy,
            edges,
            leader,
            switches,
            next_switch: 0,
            weights: Vec::new(),
            next_weight: 0,
            next_due_s: f64::NEG_INFINITY,
            neighbours,
            leader_out: Neighbour {
                weight: 0.0,
                sample: Sample::zeros(0, dim, orders),
            },
            mean_age_s: 0.0,
            leader_hops: NO_LEADER_PATH,
            lyapunov_q: f64::INFINITY,
            own,
        })
    }

    /// The inbox with the weight changes of a switching topology
    /// ([`crate::topology::Topology::weight_switches`]), applied as time reaches them.
    pub fn with_weight_switches(mut self, mut weights: Vec<WeightSwitch>) -> Inbox {
        weights.sort_by(|a, b| a.0.total_cmp(&b.0));
        self.weights = weights;
        self.next_due_s = f64::NEG_INFINITY;
        self
    }

    /// The inbox of a node in formation (THEORY.md 5, thesis 6.3.1) with offset `own`
    /// whose senders have offsets `of(j)` (the leader, 0, none): every sample read from
    /// `j` has its positions moved by `own - of(j)` into this node's frame, so that the
    /// laws, unchanged, form (3.5), (5.3) and the NLSR (5.8) on `x_j - o_j` against
    /// `x_i - o_i`. Constant offsets leave the derivatives as they are.
    pub fn with_formation(
        mut self,
        own: [f64; MAX_DIM],
        of: impl Fn(u32) -> [f64; MAX_DIM],
    ) -> Inbox {
        for e in self.edges.iter_mut().chain(self.leader.as_mut()) {
            let theirs = of(e.source);
            e.shift = Some(std::array::from_fn(|c| own[c] - theirs[c]));
        }
        self
    }

    /// The follower this inbox belongs to.
    pub fn node(&self) -> u32 {
        self.node
    }

    /// The in-edges from followers, ascending source id.
    pub fn edges(&self) -> &[InEdge] {
        &self.edges
    }

    /// The leader's pin edge, if the node is pinned.
    pub fn leader(&self) -> Option<&InEdge> {
        self.leader.as_ref()
    }

    fn edge_mut(&mut self, source: u32) -> Option<&mut InEdge> {
        if source == 0 {
            return self.leader.as_mut();
        }
        self.edges
            .binary_search_by_key(&source, |e| e.source)
            .ok()
            .map(|k| &mut self.edges[k])
    }

    /// Applies the topology switches due at `now_s` to the links and the edge weights.
    #[inline]
    fn apply_switches(&mut self, now_s: f64) {
        if now_s >= self.next_due_s {
            self.apply_due_switches(now_s);
        }
    }

    /// [`Inbox::apply_switches`] once one is due; sets the next due time.
    fn apply_due_switches(&mut self, now_s: f64) {
        while let Some(&(at_s, source, weight)) = self.weights.get(self.next_weight) {
            if at_s > now_s {
                break;
            }
            if let Some(e) = self.edge_mut(source) {
                e.weight = weight;
            }
            self.next_weight += 1;
        }
        while let Some(&sw) = self.switches.get(self.next_switch) {
            if sw.at_s > now_s {
                break;
            }
            if let Some(link) = self.edge_mut(sw.edge.from).and_then(|e| e.link.as_mut()) {
                link.set_up(sw.up);
            }
            self.next_switch += 1;
        }
        self.next_due_s = self.next_due();
    }

    /// When the next weight or link switch is due, s (infinity when none is left).
    fn next_due(&self) -> f64 {
        let w = self
            .weights
            .get(self.next_weight)
            .map_or(f64::INFINITY, |w| w.0);
        let l = self
            .switches
            .get(self.next_switch)
            .map_or(f64::INFINITY, |s| s.at_s);
        w.min(l)
    }

    /// A sample `source` published at `now_s` (s), `bytes` long on the wire (for netem's
    /// byte rate and corruption), offered to the edge `source -> node`. Without a link it
    /// is delivered at once; with one, netem decides (the verdict is also counted in the
    /// edge's [`EdgeCounts`], and a drop reported to `sink`). `None` when `source` does
    /// not send to this node.
    pub fn offer(
        &mut self,
        source: u32,
        sample: &Sample,
        bytes: usize,
        now_s: f64,
        sink: FateSink,
    ) -> Option<Verdict> {
        self.apply_switches(now_s);
        let (node, dim, orders) = (self.node, self.dim, self.orders);
        let edge = self.edge_mut(source)?;
        edge.counts.offered += 1;
        let seq = sample.seq;
        // What the link holds that is due by now leaves it first, so that a burst of
        // offers between two reads (a loop that woke late) cannot fill a link sized for
        // its delay.
        if edge.link.is_some() {
            drain(edge, now_s, (node, dim, orders), &mut *sink);
        }
        Some(match &mut edge.link {
            Some(link) => {
                let verdict = link.offer(now_s, bytes, *sample);
                // The original's drop, then its duplicate's (each copy has one fate).
                let original = match verdict {
                    Verdict::Dropped(reason) => Some(reason),
                    _ => None,
                };
                for reason in original.into_iter().chain(link.copy_dropped()) {
                    sink(&FateEvent {
                        node,
                        source,
                        seq,
                        fate: SampleFate::Dropped(reason),
                        netem_delay_s: 0.0,
                        at_s: now_s,
                    });
                }
                verdict
            }
            None => {
                edge.counts.delivered += 1;
                edge.store((sample, seq), (now_s, 0.0), node, sink);
                Verdict::Queued { release_s: now_s }
            }
        })
    }

    /// Records the node's own published sample (for [`RxPolicy::processing_delay`]; a
    /// no-op without it).
    pub fn record_own(&mut self, sample: &Sample) {
        if let Some(own) = &mut self.own {
            own.push(*sample);
        }
    }

    /// With [`RxPolicy::processing_delay`], the node's own sample as old as its live
    /// neighbours' at the last refresh (their weighted mean age); `None` without the
    /// option or before any own sample was recorded.
    pub fn own_delayed(&mut self, now_s: f64) -> Option<&Sample> {
        let at_s = now_s - self.mean_age_s;
        let own = self.own.as_mut()?;
        let i = own.at(at_s)?;
        Some(&own.ring[i])
    }

    /// How many [`Inbox::own_delayed`] requests reached past the own-state history (they
    /// got the oldest sample held, which is younger than asked).
    pub fn own_history_short(&self) -> u64 {
        self.own.as_ref().map_or(0, |o| o.short)
    }

    /// Phase "read": releases what the links hold for `now_s` (s), validates it, and
    /// returns the neighbourhood for the control step. An edge is live when a sample has
    /// arrived, `alive(source)` (the sender's liveliness, always true in the simulator),
    /// and the sample is no older than the link timeout; a dead edge gets weight 0, so the
    /// laws form `d_i + b_i` and the NLSR (5.8) over the live links only.
    ///
    /// A message netem corrupted is encoded as the CDR `NodeState` it would be on the
    /// wire (into a buffer on the stack), its bit flipped, and judged by the runtime's
    /// validation ([`crate::wire::check_state_reason`], the subscriber's verdict without
    /// its words or the heap): refused ones are counted under their [`StateReject`],
    /// accepted ones (the flip still decodes) are used as a real network would. Every fate
    /// decided here (used, superseded, stale, rejected) goes to `sink`.
    pub fn refresh(
        &mut self,
        now_s: f64,
        alive: impl Fn(u32) -> bool,
        sink: FateSink,
    ) -> Neighbourhood<'_> {
        self.apply_switches(now_s);
        let (node, dim, orders) = (self.node, self.dim, self.orders);
        let policy = self.policy;
        let (mut weight_sum, mut age_sum) = (0.0, 0.0);
        let mut hops = NO_LEADER_PATH;
        // Row i of (L+B) q = 1 over the live links: (d_i + b_i) q_i = 1 + sum a_ij q_j,
        // q_j of the senders with a live path only (as (L+B)_RR over the reached set R).
        let (mut q_den, mut q_num) = (0.0, 1.0);
        let mut read = |e: &mut InEdge, out: &mut Neighbour| {
            drain(e, now_s, (node, dim, orders), &mut *sink);
            let age = e.age(now_s).unwrap_or(f64::INFINITY);
            e.live = e.arrived
                && alive(e.source)
                && policy.link_timeout_s.is_none_or(|timeout| age <= timeout);
            if e.live && e.unread {
                e.unread = false;
                e.counts.used += 1;
                sink(&e.latest_event(node, SampleFate::Used { age_s: age }, now_s));
            }
            out.weight = if e.live { e.weight } else { 0.0 };
            // Assigned in each arm: one copy of the sample, not two through a temporary.
            match policy.stale {
                StalePolicy::Hold => out.sample = e.latest,
                StalePolicy::Extrapolate => out.sample = extrapolate(&e.latest, age),
            }
            if let Some(shift) = &e.shift {
                for (x, s) in out.sample.x[0].iter_mut().zip(shift).take(dim) {
                    *x += s;
                }
            }
            if e.live {
                weight_sum += e.weight;
                age_sum += e.weight * age;
                if e.weight > 0.0 {
                    hops = hops.min(e.latest.hops.saturating_add(1));
                    q_den += e.weight;
                    if e.source != 0 && e.latest.hops != NO_LEADER_PATH {
                        q_num += e.weight * e.latest.q;
                    }
                }
            }
        };
        for (e, out) in self.edges.iter_mut().zip(&mut self.neighbours) {
            read(e, out);
        }
        if let Some(l) = &mut self.leader {
            read(l, &mut self.leader_out);
        }
        self.mean_age_s = if weight_sum > 0.0 {
            age_sum / weight_sum
        } else {
            0.0
        };
        self.leader_hops = hops;
        self.lyapunov_q = q_num / q_den;
        self.neighbourhood()
    }

    /// Replaces the acceleration (order 2) of what the last refresh handed over from
    /// follower `source` by `acc` (a no-op for a source that does not send here): the
    /// simulator's simultaneous NLSR solution puts its iterates here
    /// ([`crate::sim::NlsrMode::Simultaneous`]).
    pub fn set_acceleration(&mut self, source: u32, acc: &[f64; MAX_DIM]) {
        if let Ok(k) = self.edges.binary_search_by_key(&source, |e| e.source) {
            let sample = &mut self.neighbours[k].sample;
            if sample.orders > 2 {
                let dim = sample.dim as usize;
                sample.x[2][..dim].copy_from_slice(&acc[..dim]);
            }
        }
    }

    /// The node's distance from the leader over the links live at the last refresh, in
    /// links: `1 +` the least [`Sample::hops`] its live in-neighbours (weight > 0)
    /// published, [`NO_LEADER_PATH`] when none is live. Not clamped: a cycle that lost
    /// its path counts up (see [`crate::node::follower::Follower::step`]).
    pub fn leader_hops(&self) -> u8 {
        self.leader_hops
    }

    /// One Jacobi step of Lemma 3.1's `(L+B) q = 1` over the links live at the last
    /// refresh: `q_i = (1 + sum_j a_ij q_j) / (d_i + b_i)`, with the `q_j` the live
    /// in-neighbours that have a path published and `d_i + b_i` over every live link
    /// (weight > 0); infinite when none is live.
    pub fn lyapunov_q(&self) -> f64 {
        self.lyapunov_q
    }

    /// The end of the run at `now_s`: reports every sample no refresh read, still in a
    /// slot or still on a link, as [`SampleFate::UnusedAtEnd`] (links are emptied, counted
    /// in [`EdgeCounts::flushed`]), so that every offered sample has had its fate.
    pub fn finish(&mut self, now_s: f64, sink: FateSink) {
        let node = self.node;
        for e in self.edges.iter_mut().chain(self.leader.as_mut()) {
            if e.arrived && e.unread {
                e.unread = false;
                e.counts.unused += 1;
                sink(&e.latest_event(node, SampleFate::UnusedAtEnd { in_flight: false }, now_s));
            }
            while let Some(d) = e.link.as_mut().and_then(|l| l.poll(f64::INFINITY)) {
                e.counts.flushed += 1;
                sink(&FateEvent {
                    node,
                    source: e.source,
                    seq: d.item.seq,
                    fate: SampleFate::UnusedAtEnd { in_flight: true },
                    netem_delay_s: d.delay_s(),
                    at_s: now_s,
                });
            }
        }
    }

    /// The neighbourhood the last [`Inbox::refresh`] formed (live links with their weights,
    /// dead ones with weight 0, the leader only while its pin is live), without reading
    /// the links again.
    pub fn neighbourhood(&self) -> Neighbourhood<'_> {
        let leader_live = self.leader.as_ref().is_some_and(|l| l.live);
        Neighbourhood {
            neighbours: &self.neighbours,
            leader: leader_live.then_some(&self.leader_out),
        }
    }
}

/// Moves what `e`'s link releases by `now_s` into its slot, validating corrupted ones.
fn drain(e: &mut InEdge, now_s: f64, (node, dim, orders): (u32, usize, usize), sink: FateSink) {
    while let Some(d) = e.link.as_mut().and_then(|l| l.poll(now_s)) {
        e.counts.delivered += 1;
        let seq = d.item.seq;
        let sample = match d.corrupt {
            None => Ok(d.item),
            Some(flip) => {
                e.counts.corrupted += 1;
                let mut wire = [0; NodeState::MAX_ENCODED_LEN];
                let len = NodeState::encode_sample_into(&d.item, &mut wire);
                let bytes = &mut wire[..len];
                flip.apply(bytes);
                check_state_reason(bytes, e.source, (dim, orders))
            }
        };
        match sample {
            Ok(s) => e.store((&s, seq), (d.release_s, d.delay_s()), node, &mut *sink),
            Err(reason) => {
                e.counts.rejected[reason.index()] += 1;
                sink(&FateEvent {
                    node,
                    source: e.source,
                    seq,
                    fate: SampleFate::Rejected(reason),
                    netem_delay_s: d.delay_s(),
                    at_s: d.release_s,
                });
            }
        }
    }
}

/// [`StalePolicy::Extrapolate`]: each order advanced over `age` (s) with the higher ones.
fn extrapolate(s: &Sample, age: f64) -> Sample {
    if !(age > 0.0 && age.is_finite()) {
        return *s;
    }
    let (orders, dim) = (s.orders as usize, s.dim as usize);
    let mut out = *s;
    for k in 0..orders.min(MAX_ORDER) {
        for c in 0..dim {
            let (mut term, mut sum) = (1.0, s.x[k][c]);
            for m in 1..orders - k {
                term *= age / m as f64;
                sum += term * s.x[k + m][c];
            }
            out.x[k][c] = sum;
        }
    }
    out.t = s.t + age;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(node: u32, t: f64, x: f64) -> Sample {
        let mut s = Sample::zeros(node, 1, 2);
        s.t = t;
        s.seq = (t * 100.0).round() as u64;
        s.x[0][0] = x;
        s.x[1][0] = 2.0;
        s
    }

    fn inbox(netem: Option<&NetemConfig>, policy: RxPolicy) -> Inbox {
        let network = netem.map(|n| Network { netem: n, seed: 7 });
        Inbox::new(
            3,
            (&[(1, 1.0), (2, 0.5)], Some(1.0)),
            (1, 2),
            0.01,
            network,
            policy,
        )
        .unwrap()
    }

    #[test]
    fn without_netem_the_latest_offer_is_used_and_fates_balance() {
        let mut ib = inbox(None, RxPolicy::default());
        assert_eq!(
            ib.refresh(0.0, |_| true, &mut |_| {}).total_weight(),
            0.0,
            "nothing arrived"
        );
        ib.offer(1, &sample(1, 0.0, 1.0), 60, 0.0, &mut |_| {});
        ib.offer(1, &sample(1, 0.01, 2.0), 60, 0.01, &mut |_| {});
        ib.offer(0, &sample(0, 0.01, 5.0), 60, 0.01, &mut |_| {});
        assert_eq!(
            ib.offer(4, &sample(4, 0.0, 0.0), 60, 0.0, &mut |_| {}),
            None
        );
        let nbh = ib.refresh(0.01, |_| true, &mut |_| {});
        assert_eq!(nbh.total_weight(), 2.0);
        assert_eq!(nbh.neighbours[0].sample.x[0][0], 2.0);
        assert_eq!(nbh.leader.map(|l| l.sample.x[0][0]), Some(5.0));
        let c = ib.edges()[0].counts();
        assert_eq!((c.offered, c.used, c.superseded), (2, 1, 1));
        assert!(c.balanced(), "{c:?}");
        assert!(!ib.edges()[1].is_live());
    }

    /// A sample numbered beyond the clock (period 0.01 s here: 1 s ahead is 100 periods)
    /// is refused with its reason and counted; kept, it would have made the sender's
    /// genuine samples after it stale for good.
    #[test]
    fn a_sequence_number_from_beyond_the_clock_is_refused_and_the_edge_runs_on() {
        let mut ib = inbox(None, RxPolicy::default());
        let mut events = Vec::new();
        let mut sink = |e: &FateEvent| events.push(*e);
        ib.offer(1, &sample(1, 0.5, 1.0), 60, 0.5, &mut sink);
        let mut forged = sample(1, 0.5, 9.0);
        forged.seq = 1 << 40;
        ib.offer(1, &forged, 60, 0.5, &mut sink);
        // Just inside the lead: 0.5 s + 1 s of periods (+2) is the most believed.
        let mut near = sample(1, 1.51, 3.0);
        near.seq = 152;
        ib.offer(1, &near, 60, 0.5, &mut sink);
        let nbh = ib.refresh(0.5, |_| true, &mut sink);
        assert_eq!(nbh.neighbours[0].sample.x[0][0], 3.0);
        let c = ib.edges()[0].counts();
        assert_eq!((c.rejected(StateReject::Ahead), c.accepted), (1, 2));
        assert!(c.balanced(), "{c:?}");
        // One past it is refused too, and the genuine stream is used again once its
        // numbers pass the one just inside.
        let mut past = near;
        past.seq = 153;
        ib.offer(1, &past, 60, 0.5, &mut sink);
        assert_eq!(ib.edges()[0].counts().rejected(StateReject::Ahead), 2);
        ib.offer(1, &sample(1, 1.53, 4.0), 60, 1.53, &mut sink);
        let nbh = ib.refresh(1.53, |_| true, &mut sink);
        assert_eq!(nbh.neighbours[0].sample.x[0][0], 4.0);
        let refused: Vec<_> = events
            .iter()
            .filter(|e| e.fate == SampleFate::Rejected(StateReject::Ahead))
            .map(|e| e.seq)
            .collect();
        assert_eq!(refused, [1 << 40, 153]);
        assert_eq!(
            SampleFate::Rejected(StateReject::Ahead).reason(),
            "ahead_of_clock"
        );
    }

    /// A sample with a state value beyond `max_abs_state` (a corrupted exponent, say) is
    /// refused as implausible and counted; the one held stays in use. Without a bound the
    /// same sample is stored; one with an impossible time is not.
    #[test]
    fn a_state_beyond_the_bound_is_refused_as_implausible() {
        let policy = RxPolicy {
            max_abs_state: Some(100.0),
            ..RxPolicy::default()
        };
        let mut ib = inbox(None, policy);
        let mut events = Vec::new();
        let mut sink = |e: &FateEvent| events.push(*e);
        ib.offer(1, &sample(1, 0.0, 1.0), 60, 0.0, &mut sink);
        let huge = sample(1, 0.01, 3.0e300);
        ib.offer(1, &huge, 60, 0.01, &mut sink);
        let nbh = ib.refresh(0.01, |_| true, &mut sink);
        assert_eq!(nbh.neighbours[0].sample.x[0][0], 1.0);
        let c = ib.edges()[0].counts();
        assert_eq!((c.rejected(StateReject::Implausible), c.accepted), (1, 1));
        assert!(c.balanced(), "{c:?}");
        let fates: Vec<_> = events.iter().map(|e| (e.seq, e.fate)).collect();
        assert!(fates.contains(&(huge.seq, SampleFate::Rejected(StateReject::Implausible))));
        assert_eq!(
            SampleFate::Rejected(StateReject::Implausible).reason(),
            "implausible"
        );
        let mut unbounded = inbox(None, RxPolicy::default());
        unbounded.offer(1, &huge, 60, 0.01, &mut |_| {});
        let nbh = unbounded.refresh(0.01, |_| true, &mut |_| {});
        assert_eq!(nbh.neighbours[0].sample.x[0][0], 3.0e300);
        // A time the sample's number rules out (an exponent bit of t flipped: 1.5 s to
        // 8e-20 s, an age of the whole run) is refused with or without a bound.
        let mut early = sample(1, 1.5, 5.0);
        early.t = 1.5 * 2f64.powi(-64);
        unbounded.offer(1, &early, 60, 1.5, &mut |_| {});
        let nbh = unbounded.refresh(1.5, |_| true, &mut |_| {});
        assert_eq!(nbh.neighbours[0].sample.x[0][0], 3.0e300);
        let c = unbounded.edges()[0].counts();
        assert_eq!(c.rejected(StateReject::Implausible), 1);
    }

    #[test]
    fn timeout_and_extrapolation() {
        let policy = RxPolicy {
            stale: StalePolicy::Extrapolate,
            link_timeout_s: Some(0.05),
            processing_delay: false,
            max_abs_state: None,
        };
        let mut ib = inbox(None, policy);
        ib.offer(1, &sample(1, 0.0, 1.0), 60, 0.0, &mut |_| {});
        let nbh = ib.refresh(0.04, |_| true, &mut |_| {});
        assert_eq!(nbh.total_weight(), 1.0);
        assert!((nbh.neighbours[0].sample.x[0][0] - (1.0 + 2.0 * 0.04)).abs() < 1e-12);
        assert_eq!(
            ib.refresh(0.06, |_| true, &mut |_| {}).total_weight(),
            0.0,
            "timed out"
        );
        ib.offer(1, &sample(1, 0.06, 1.0), 60, 0.06, &mut |_| {});
        assert_eq!(
            ib.refresh(0.06, |s| s != 1, &mut |_| {}).total_weight(),
            0.0,
            "not alive"
        );
    }

    /// 2000 periods of offers from the leader and nodes 1, 2 at 100 Hz through `cfg`,
    /// each step calling `each(inbox, t)` after the refresh, then the end of the run; with
    /// every fate reported.
    fn drive(
        cfg: &NetemConfig,
        policy: RxPolicy,
        mut each: impl FnMut(&mut Inbox, f64),
    ) -> (Inbox, Vec<FateEvent>) {
        let mut ib = inbox(Some(cfg), policy);
        let mut events = Vec::new();
        let mut sink = |e: &FateEvent| events.push(*e);
        let bytes = NodeState::from_sample(&sample(1, 0.0, 0.0)).encode().len();
        for k in 0..2000 {
            let t = k as f64 * 0.01;
            for j in [0, 1, 2] {
                let _ = ib.offer(j, &sample(j, t, t), bytes, t, &mut sink);
            }
            ib.record_own(&sample(3, t, t));
            let _ = ib.refresh(t, |_| true, &mut sink);
            each(&mut ib, t);
        }
        ib.finish(20.0, &mut sink);
        (ib, events)
    }

    #[test]
    fn netem_delays_drops_and_corrupts_countably() {
        let cfg: NetemConfig = toml::from_str(
            "[default]\ndelay_ms = 30.0\nloss = { model = \"bernoulli\", p = 0.2 }\ncorrupt = 0.3\n",
        )
        .unwrap();
        let cfg_jitter: NetemConfig = toml::from_str(
            "[default]\ndelay_ms = 30.0\njitter_ms = 20.0\nduplicate = 0.1\nloss = { model = \"bernoulli\", p = 0.2 }\ncorrupt = 0.3\n",
        )
        .unwrap();
        // Duplicates behind a rate stage of one message in the queue: a copy that finds
        // its original still serialising is dropped, and has its fate too.
        let cfg_rate: NetemConfig = toml::from_str(
            "[default]\ndelay_ms = 5.0\nduplicate = 0.5\nrate_msgs_per_s = 200.0\nqueue_limit = 1\n",
        )
        .unwrap();
        let (ib, events) = drive(&cfg, RxPolicy::default(), |_, _| {});
        let (jittered, jitter_events) = drive(&cfg_jitter, RxPolicy::default(), |_, _| {});
        let (limited, rate_events) = drive(&cfg_rate, RxPolicy::default(), |_, _| {});
        let stale = jittered.edges()[0].counts().stale;
        assert!(stale > 100, "jitter reorders and duplicates: {stale} stale");
        let c = limited.edges()[0].counts();
        assert!(
            c.duplicated > 100 && c.dropped(DropReason::RateLimit) > 100,
            "{c:?}"
        );
        for (ib, events) in [
            (&ib, &events),
            (&jittered, &jitter_events),
            (&limited, &rate_events),
        ] {
            for e in ib.edges().iter().chain(ib.leader()) {
                let c = e.counts();
                assert!(c.balanced(), "{c:?}");
                assert_eq!((c.in_flight, c.pending), (0, 0), "all decided at the end");
                let fates = events.iter().filter(|f| f.source == e.source()).count() as u64;
                assert_eq!(fates, c.offered + c.duplicated, "one fate per copy: {c:?}");
            }
        }
        for e in ib.edges().iter().chain(ib.leader()) {
            let c = e.counts();
            assert!(c.dropped(DropReason::Loss) > 300, "{c:?}");
            assert!(c.corrupted > 300, "{c:?}");
            let rejected: u64 = c.rejected.iter().sum();
            assert!(rejected > 0 && rejected < c.corrupted, "{c:?}");
        }
    }

    #[test]
    fn processing_delay_reads_the_own_state_as_old_as_the_neighbours() {
        let cfg: NetemConfig = toml::from_str(
            "[default]\ndelay_ms = 30.0\nloss = { model = \"bernoulli\", p = 0.2 }\n",
        )
        .unwrap();
        let policy = RxPolicy {
            processing_delay: true,
            link_timeout_s: Some(0.5),
            ..RxPolicy::default()
        };
        let (ib, _) = drive(&cfg, policy, |ib, t| {
            let live = ib.edges().iter().chain(ib.leader()).filter(|e| e.is_live());
            let (youngest, oldest) = live
                .filter_map(|e| e.age(t))
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), a| {
                    (lo.min(a), hi.max(a))
                });
            assert!(youngest >= 0.03 - 1e-9, "delayed by 30 ms at {t}");
            if oldest > 0.0 {
                let own = ib.own_delayed(t).unwrap().t;
                assert!(
                    own <= t - youngest + 1e-9,
                    "at least as old as the youngest"
                );
                assert!(own >= t - oldest - 1e-9, "not older than the oldest");
            }
        });
        assert_eq!(ib.own_history_short(), 0);
    }

    /// The own-state history finds, by bisection, the sample a scan from the newest would:
    /// the newest at or before the asked time (ties and skipped periods included), the
    /// oldest held (counted short) for a time before it, across the ring's wrap.
    #[test]
    fn the_own_history_finds_the_newest_sample_at_or_before_a_time() {
        let mut h = OwnHistory::new(20);
        assert_eq!(h.at(1.0), None);
        // Periods of 10 ms with two skipped (0.25 follows 0.22) and one repeated time.
        let times: Vec<f64> = (0..50)
            .map(|k| match k {
                0..=22 => k as f64 * 0.01,
                23 => 0.22,
                k => (k + 2) as f64 * 0.01,
            })
            .collect();
        for (pushed, &t) in times.iter().enumerate() {
            let mut s = Sample::zeros(1, 1, 1);
            (s.t, s.seq) = (t, pushed as u64);
            h.push(s);
            let held = &times[(pushed + 1).saturating_sub(20)..=pushed];
            for q in 0..60 {
                let at_s = q as f64 * 0.01 - 0.005;
                let short = h.short;
                let got = h.at(at_s).map(|i| h.ring[i].seq);
                let scan = held.iter().rposition(|&t| t <= at_s + 1e-9);
                let first = (pushed + 1).saturating_sub(20) as u64;
                assert_eq!(
                    got,
                    Some(scan.map_or(first, |k| first + k as u64)),
                    "at {at_s}"
                );
                assert_eq!(h.short - short, u64::from(scan.is_none()), "at {at_s}");
            }
        }
    }
}
