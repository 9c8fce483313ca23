//! The receive path: one Zenoh subscriber per incoming edge.
//!
//! Agent i subscribes only to `coop/<scenario>/<j>/state` for each in-neighbour j (and the
//! leader's key if pinned), so data of other nodes never reaches it. Each sample that does
//! arrive is judged on the Zenoh receive thread:
//! 1. its key must be exactly the edge's key (a put on a wildcard key that happens to match
//!    is [`Reject::ForeignSource`]);
//! 2. the payload must decode and validate as `NodeState` ([`Reject::Malformed`],
//!    [`Reject::Version`], [`Reject::Shape`], [`Reject::NonFinite`]);
//! 3. the node id inside must be the edge's source ([`Reject::NodeMismatch`]);
//! 4. the [attachment](super::attachment) must be present and agree with the payload
//!    ([`Reject::Attachment`]);
//! 5. its sequence number must not be beyond what this node's clock allows at arrival
//!    ([`Reject::Ahead`], [`common::wire::seq_horizon`]), once the node knows the run's
//!    start ([`Inbox::set_clock`]): a number from the future would make the gap
//!    accounting, and the inbox's order, take every genuine sample after it as old. (A
//!    sample before that instant is not judged so here, and does not enter the gap
//!    accounting; the inbox applies the same check to what it stores);
//! 6. no state value may be larger in magnitude than the scenario's
//!    `robustness.max_abs_state`, if it sets one ([`Reject::Implausible`],
//!    [`common::wire::check_magnitude`]; the inbox checks what it stores too, so that what
//!    netem corrupts after this point is judged alike).
//!
//! An accepted sample goes to the edge's [`RxStage`]. Every sample, accepted or not, is
//! counted in the edge's [`EdgeStats`] (atomics, readable from any thread) and shown to the
//! optional [`Observer`] with its raw bytes and fate, for the recorder. A bad payload never
//! panics: it is counted, its reason kept, and logged (throttled).

use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use common::node::ticked::scenario_seconds;
use common::sample::Sample;
use common::wire::{check_magnitude, check_seq, check_state, seq_horizon, StateReject, SEQ_LEAD_S};
use zenoh::pubsub::Subscriber;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use super::attachment::Attachment;
use super::keys::{self, Scenario};
use super::stage::RxStage;
use super::{wall_clock_ns, worth_logging, TransportError};

/// Why a received sample was not delivered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reject {
    /// Not a CDR `NodeState` (truncated, corrupted, another type), or a delete.
    Malformed,
    /// A `NodeState` of another wire version.
    Version,
    /// Decodes, but the shape is impossible (`dim`, number of values).
    Shape,
    /// `t` or a component of `x` is NaN or infinite.
    NonFinite,
    /// The node id inside the payload is not the source the key names.
    NodeMismatch,
    /// The sample's key is not this edge's key (a put on a wildcard key expression).
    ForeignSource,
    /// The attachment is missing, not 16 bytes, or disagrees with the payload's seq/stamp.
    Attachment,
    /// The sequence number is beyond the receiver's clock ([`StateReject::Ahead`]).
    Ahead,
    /// A state value beyond the scenario's `robustness.max_abs_state`
    /// ([`StateReject::Implausible`]).
    Implausible,
}

impl Reject {
    /// Every reason, in the order of [`Reject::index`].
    pub const ALL: [Reject; 9] = [
        Reject::Malformed,
        Reject::Version,
        Reject::Shape,
        Reject::NonFinite,
        Reject::NodeMismatch,
        Reject::ForeignSource,
        Reject::Attachment,
        Reject::Ahead,
        Reject::Implausible,
    ];

    /// Position in [`Reject::ALL`], for per-reason counter arrays.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Short snake_case name, for logs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Reject::Malformed => "malformed",
            Reject::Version => "wrong_version",
            Reject::Shape => "bad_shape",
            Reject::NonFinite => "non_finite",
            Reject::NodeMismatch => "node_id_mismatch",
            Reject::ForeignSource => "foreign_source",
            Reject::Attachment => "bad_attachment",
            Reject::Ahead => StateReject::Ahead.name(),
            Reject::Implausible => StateReject::Implausible.name(),
        }
    }
}

impl From<StateReject> for Reject {
    /// The payload checks shared with the simulator ([`check_state`]) under the runtime's
    /// reasons.
    fn from(r: StateReject) -> Reject {
        match r {
            StateReject::Malformed => Reject::Malformed,
            StateReject::Version => Reject::Version,
            StateReject::Shape => Reject::Shape,
            StateReject::NonFinite => Reject::NonFinite,
            StateReject::NodeMismatch => Reject::NodeMismatch,
            StateReject::Ahead => Reject::Ahead,
            StateReject::Implausible => Reject::Implausible,
        }
    }
}

/// What became of one received sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fate<'a> {
    /// Validated and handed to the edge's stage.
    Accepted(&'a Sample),
    /// Not delivered.
    Rejected {
        /// Category, as counted in [`EdgeStats`].
        reason: Reject,
        /// Human-readable detail (the decoder's message, the ids that disagree, ...).
        detail: &'a str,
    },
}

/// One received sample as the [`Observer`] sees it; borrows Zenoh's buffers, so copy what
/// you keep.
#[derive(Clone, Copy, Debug)]
pub struct RxEvent<'a> {
    /// Source node of the edge whose subscriber received it.
    pub source: u32,
    /// The edge's key expression, shared: what an accepted sample came on (a recorder's
    /// channel name, without a copy per sample).
    pub edge_key: &'a Arc<str>,
    /// The sample's key expression.
    pub key: &'a str,
    /// Wall clock at arrival, ns since the UNIX epoch.
    pub rx_wall_ns: i64,
    /// Raw payload bytes (CDR `NodeState` when well-formed).
    pub payload: &'a [u8],
    /// Raw attachment bytes, if any.
    pub attachment: Option<&'a [u8]>,
    /// Accepted or why not.
    pub fate: Fate<'a>,
}

/// Sees every received sample with its fate, on the Zenoh receive thread, after the stage.
/// Meant for the recorder: it should copy the bytes into its own queue and return.
pub type Observer = Arc<dyn Fn(&RxEvent<'_>) + Send + Sync>;

/// One incoming edge to subscribe to.
#[derive(Clone)]
pub struct Edge {
    /// Source node whose state this node receives.
    pub source: u32,
    /// Where accepted samples go (the neighbour slot, or netem in front of it).
    pub stage: Arc<dyn RxStage>,
}

/// Counters of one incoming edge, updated on the Zenoh receive thread, readable anywhere.
#[derive(Debug)]
pub struct EdgeStats {
    source: u32,
    received: AtomicU64,
    accepted: AtomicU64,
    rejected: [AtomicU64; Reject::ALL.len()],
    /// Accepted samples skipped over: sum of (seq jump - 1) between successive accepted seqs.
    missed: AtomicU64,
    /// Jumps that skipped samples (each one a loss on the way), to throttle their warnings.
    gaps: AtomicU64,
    /// Accepted samples whose seq is not above every seq accepted before (still delivered).
    out_of_order: AtomicU64,
    /// One more than the highest seq accepted once the clock was set; 0 before the first.
    next_seq: AtomicU64,
    /// The run's start, ns since the UNIX epoch, and period (`f64` bits, s; NaN until
    /// [`Inbox::set_clock`]): this node's clock, for [`common::wire::seq_horizon`].
    start_ns: AtomicI64,
    period_s: AtomicU64,
    last_rejection: Mutex<Option<String>>,
}

impl EdgeStats {
    fn new(source: u32) -> EdgeStats {
        EdgeStats {
            source,
            received: AtomicU64::new(0),
            accepted: AtomicU64::new(0),
            rejected: Default::default(),
            missed: AtomicU64::new(0),
            gaps: AtomicU64::new(0),
            out_of_order: AtomicU64::new(0),
            next_seq: AtomicU64::new(0),
            start_ns: AtomicI64::new(0),
            period_s: AtomicU64::new(f64::NAN.to_bits()),
            last_rejection: Mutex::new(None),
        }
    }

    /// [`Inbox::set_clock`] for this edge.
    fn set_clock(&self, start_ns: i64, period_s: f64) {
        self.start_ns.store(start_ns, Ordering::Relaxed);
        self.period_s.store(period_s.to_bits(), Ordering::Release);
    }

    /// The highest sequence number (as `f64`) this node's clock allows for a sample that
    /// arrived at `rx_wall_ns` (ns since the UNIX epoch); NaN (allows any) before
    /// [`Inbox::set_clock`].
    fn horizon(&self, rx_wall_ns: i64) -> f64 {
        let period_s = f64::from_bits(self.period_s.load(Ordering::Acquire));
        if period_s.is_nan() {
            return f64::NAN;
        }
        let start_ns = self.start_ns.load(Ordering::Relaxed);
        seq_horizon(scenario_seconds(rx_wall_ns, start_ns), period_s)
    }

    /// The edge's source node.
    pub fn source(&self) -> u32 {
        self.source
    }

    /// Samples that arrived on the edge's subscription, accepted or not.
    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }

    /// Samples validated and handed to the stage.
    pub fn accepted(&self) -> u64 {
        self.accepted.load(Ordering::Relaxed)
    }

    /// Samples rejected for `reason`.
    pub fn rejected(&self, reason: Reject) -> u64 {
        self.rejected[reason.index()].load(Ordering::Relaxed)
    }

    /// Samples rejected for any reason.
    pub fn rejected_total(&self) -> u64 {
        self.rejected
            .iter()
            .map(|c| c.load(Ordering::Relaxed))
            .sum()
    }

    /// Sequence numbers skipped between accepted samples (lost upstream of this node: dropped
    /// by a full Zenoh queue of the sender or a router, or by the sender's hand-off queue;
    /// or never sent, by a sender that restarted and joined at the current period), each
    /// jump logged as a warning (the 1st, 10th, 100th, ...). A sample refused by validation
    /// leaves a gap too, so it is counted here as well as in [`EdgeStats::rejected`].
    /// Samples before the first one received once the node knows its clock
    /// ([`Inbox::set_clock`]), or after the last, do not count: joining late is not a
    /// loss, and a drop at the end leaves no gap. A skipped sample that turns
    /// up later stays counted here and is also counted in [`EdgeStats::out_of_order`].
    pub fn missed(&self) -> u64 {
        self.missed.load(Ordering::Relaxed)
    }

    /// Accepted samples that arrived after a sample with a higher seq (once the node knows
    /// its clock, as for [`EdgeStats::missed`]).
    pub fn out_of_order(&self) -> u64 {
        self.out_of_order.load(Ordering::Relaxed)
    }

    /// `"<reason>: <detail>"` of the latest rejection, if any.
    pub fn last_rejection(&self) -> Option<String> {
        self.last_rejection
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Counts an accepted sample, and its place in the sequence when it was `judged`
    /// against this node's clock (the horizon its verdict used was not NaN): a sample
    /// accepted before the clock could be numbered anywhere, and one from far ahead would
    /// make every later genuine sample count as out of order and no gap as missed for the
    /// rest of the run. (The verdict's own horizon decides, not the clock at counting
    /// time, which [`Inbox::set_clock`] may have set in between.)
    fn count_accepted(&self, seq: u64, judged: bool) {
        self.accepted.fetch_add(1, Ordering::Relaxed);
        if !judged {
            return;
        }
        let next = seq.saturating_add(1);
        let prev = self.next_seq.fetch_max(next, Ordering::Relaxed);
        if next <= prev {
            self.out_of_order.fetch_add(1, Ordering::Relaxed);
        } else if prev > 0 && seq > prev {
            let skipped = seq - prev;
            let missed = self.missed.fetch_add(skipped, Ordering::Relaxed) + skipped;
            let gaps = self.gaps.fetch_add(1, Ordering::Relaxed) + 1;
            if worth_logging(gaps) {
                tracing::warn!(
                    source = self.source,
                    missed,
                    gaps,
                    "state samples missing: seq {} to {seq} skipped {skipped} (dropped by a \
                     full queue on the way, or never sent: the sender restarted)",
                    prev - 1
                );
            }
        }
    }

    fn count_rejected(&self, reason: Reject, detail: &str) {
        let n = self.rejected[reason.index()].fetch_add(1, Ordering::Relaxed) + 1;
        let line = format!("{}: {detail}", reason.name());
        if worth_logging(n) {
            tracing::warn!(
                source = self.source,
                count = n,
                "rejected state sample: {line}"
            );
        }
        *self
            .last_rejection
            .lock()
            .unwrap_or_else(PoisonError::into_inner) = Some(line);
    }
}

/// The subscriptions of one node's incoming edges. Dropping it undeclares them.
pub struct Inbox {
    stats: Vec<Arc<EdgeStats>>,
    _subscribers: Vec<Subscriber<()>>,
}

impl Inbox {
    /// Declares one subscriber per edge on `session`, for scenario `scenario`, every edge
    /// carrying samples of `shape` (`(dim, orders)`: other shapes are refused as
    /// [`Reject::Shape`]) with state values at most `max_abs_state` in magnitude (the
    /// scenario's `robustness.max_abs_state`; `None`: no bound; beyond it:
    /// [`Reject::Implausible`]). Each source may appear once; `observer`, if given, sees every
    /// received sample. Sequence numbers are judged, and gaps and reordering counted, only
    /// from [`Inbox::set_clock`] on: an owner that never sets the clock gets every
    /// well-formed sample and no [`EdgeStats::missed`] or [`EdgeStats::out_of_order`].
    pub fn declare(
        session: &Session,
        scenario: &Scenario,
        (edges, shape, max_abs_state): (Vec<Edge>, (usize, usize), Option<f64>),
        observer: Option<Observer>,
    ) -> Result<Inbox, TransportError> {
        let mut stats = Vec::with_capacity(edges.len());
        let mut subscribers = Vec::with_capacity(edges.len());
        for (i, edge) in edges.iter().enumerate() {
            if edges[..i].iter().any(|e| e.source == edge.source) {
                return Err(TransportError::Config {
                    field: "edges",
                    value: edge.source.to_string(),
                    reason: "source node listed twice".into(),
                });
            }
        }
        for edge in edges {
            let key = keys::state(scenario, edge.source);
            let edge_stats = Arc::new(EdgeStats::new(edge.source));
            let receiver = EdgeReceiver {
                key: Arc::from(key.as_str()),
                source: edge.source,
                shape,
                max_abs_state: max_abs_state.unwrap_or(f64::INFINITY),
                stats: Arc::clone(&edge_stats),
                stage: edge.stage,
                observer: observer.clone(),
            };
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |s| receiver.on_sample(&s))
                .wait()
                .map_err(|e| TransportError::zenoh(format!("declare subscriber on {key}"), e))?;
            stats.push(edge_stats);
            subscribers.push(sub);
        }
        Ok(Inbox {
            stats,
            _subscribers: subscribers,
        })
    }

    /// This node's clock, once the run's start is known: t = 0 at `start_ns` (ns since the
    /// UNIX epoch, as announced), one sequence number per `period_s` (s). From then on a
    /// sample numbered beyond [`common::wire::seq_horizon`] of its arrival is refused
    /// ([`Reject::Ahead`]).
    pub fn set_clock(&self, start_ns: i64, period_s: f64) {
        for e in &self.stats {
            e.set_clock(start_ns, period_s);
        }
    }

    /// Counters of every edge, in the order given to [`Inbox::declare`]; clone an `Arc` to
    /// read them from another thread.
    pub fn stats(&self) -> &[Arc<EdgeStats>] {
        &self.stats
    }

    /// Counters of the edge from `source`, if subscribed.
    pub fn edge(&self, source: u32) -> Option<&Arc<EdgeStats>> {
        self.stats.iter().find(|s| s.source == source)
    }
}

/// What the callback of one edge's subscriber holds.
struct EdgeReceiver {
    key: Arc<str>,
    source: u32,
    /// `(dim, orders)` of the samples the edge carries.
    shape: (usize, usize),
    /// The largest state magnitude believed ([`check_magnitude`]); infinite: no bound.
    max_abs_state: f64,
    stats: Arc<EdgeStats>,
    stage: Arc<dyn RxStage>,
    observer: Option<Observer>,
}

impl EdgeReceiver {
    fn on_sample(&self, s: &zenoh::sample::Sample) {
        let rx_wall_ns = wall_clock_ns();
        let payload = s.payload().to_bytes();
        let attachment = s.attachment().map(|a| a.to_bytes());
        let key = s.key_expr().as_str();
        let horizon = self.stats.horizon(rx_wall_ns);
        let verdict = judge(
            &self.key,
            (self.source, self.shape, (horizon, self.max_abs_state)),
            key,
            s.kind(),
            &payload,
            attachment.as_deref(),
        );
        let fate = match &verdict {
            Ok(sample) => {
                self.stage
                    .deliver(self.source, *sample, rx_wall_ns, &payload);
                Fate::Accepted(sample)
            }
            Err((reason, detail)) => Fate::Rejected {
                reason: *reason,
                detail,
            },
        };
        if let Some(observer) = &self.observer {
            observer(&RxEvent {
                source: self.source,
                edge_key: &self.key,
                key,
                rx_wall_ns,
                payload: &payload,
                attachment: attachment.as_deref(),
                fate,
            });
        }
        // Counted after the observer has recorded it: a report (counts read at the end)
        // never claims a sample the recording lacks.
        self.stats.received.fetch_add(1, Ordering::Relaxed);
        match &verdict {
            Ok(sample) => self.stats.count_accepted(sample.seq, !horizon.is_nan()),
            Err((reason, detail)) => self.stats.count_rejected(*reason, detail),
        }
    }
}

/// Decides the fate of one sample received on the subscription of edge `source` (key
/// `edge_key`); see the module doc for the order of the checks.
fn judge(
    edge_key: &str,
    (source, shape, (horizon, max_abs)): (u32, (usize, usize), (f64, f64)),
    key: &str,
    kind: SampleKind,
    payload: &[u8],
    attachment: Option<&[u8]>,
) -> Result<Sample, (Reject, String)> {
    if key != edge_key {
        return Err((
            Reject::ForeignSource,
            format!("key {key} is not the subscribed key {edge_key}"),
        ));
    }
    if kind == SampleKind::Delete {
        return Err((Reject::Malformed, "delete on a state key".into()));
    }
    let sample =
        check_state(payload, source, shape).map_err(|(r, detail)| (Reject::from(r), detail))?;
    let bytes = attachment.ok_or((Reject::Attachment, "no attachment".to_owned()))?;
    let att = Attachment::decode(bytes).map_err(|e| (Reject::Attachment, e.to_string()))?;
    if att != Attachment::of(&sample) {
        return Err((
            Reject::Attachment,
            format!(
                "attachment (seq {}, stamp {} ns) disagrees with payload (seq {}, stamp {} ns)",
                att.seq, att.stamp_ns, sample.seq, sample.stamp_ns
            ),
        ));
    }
    check_seq(sample.seq, horizon).map_err(|r| {
        (
            Reject::from(r),
            format!(
                "seq {} is beyond {}, the last this node's clock allows ({SEQ_LEAD_S} s \
                 ahead): forged, from another run, or a host clock that is fast",
                sample.seq,
                horizon.floor()
            ),
        )
    })?;
    check_magnitude(&sample, max_abs).map_err(|r| {
        let largest = sample.flat().map(f64::abs).fold(0.0, f64::max);
        (
            Reject::from(r),
            format!("a state value of magnitude {largest:e} is beyond robustness.max_abs_state = {max_abs}"),
        )
    })?;
    Ok(sample)
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::wire::NodeState;

    const KEY: &str = "coop/t/2/state";
    const SHAPE: (usize, usize) = (2, 2);

    fn sample(node: u32) -> Sample {
        let mut s = Sample::zeros(node, 2, 2);
        s.seq = 5;
        s.stamp_ns = 1_700_000_000_000_000_000;
        s.x[0][0] = 1.5;
        s
    }

    /// `judge` on edge 2 -> this node, whose clock allows seqs up to `horizon`, without
    /// a state bound.
    fn judge_at(
        horizon: f64,
        (key, kind): (&str, SampleKind),
        payload: &[u8],
        attachment: Option<&[u8]>,
    ) -> Result<Sample, (Reject, String)> {
        judge(
            KEY,
            (2, SHAPE, (horizon, f64::INFINITY)),
            key,
            kind,
            payload,
            attachment,
        )
    }

    fn judge_put(payload: &[u8], attachment: Option<&[u8]>) -> Result<Sample, Reject> {
        judge_at(f64::NAN, (KEY, SampleKind::Put), payload, attachment).map_err(|(r, _)| r)
    }

    #[test]
    fn a_good_sample_is_accepted() {
        let s = sample(2);
        let payload = NodeState::from_sample(&s).encode();
        let att = Attachment::of(&s).encode();
        assert_eq!(judge_put(&payload, Some(&att)), Ok(s));
    }

    #[test]
    fn each_fault_has_its_reason() {
        let s = sample(2);
        let good = NodeState::from_sample(&s).encode();
        let att = Attachment::of(&s).encode();

        assert_eq!(
            judge_at(
                f64::NAN,
                ("coop/t/*/state", SampleKind::Put),
                &good,
                Some(&att)
            )
            .map_err(|e| e.0),
            Err(Reject::ForeignSource)
        );
        assert_eq!(
            judge_at(f64::NAN, (KEY, SampleKind::Delete), &[], None).map_err(|e| e.0),
            Err(Reject::Malformed)
        );
        assert_eq!(
            judge_put(b"\xff\x00junk", Some(&att)),
            Err(Reject::Malformed)
        );

        let mut m = NodeState::from_sample(&s);
        m.version += 1;
        assert_eq!(judge_put(&m.encode(), Some(&att)), Err(Reject::Version));

        let mut m = NodeState::from_sample(&s);
        m.dim = 3;
        assert_eq!(judge_put(&m.encode(), Some(&att)), Err(Reject::Shape));

        let mut m = NodeState::from_sample(&s);
        m.x[1] = f64::INFINITY;
        assert_eq!(judge_put(&m.encode(), Some(&att)), Err(Reject::NonFinite));
        let mut m = NodeState::from_sample(&s);
        m.t = f64::NAN;
        assert_eq!(judge_put(&m.encode(), Some(&att)), Err(Reject::NonFinite));

        let other = sample(3);
        let payload = NodeState::from_sample(&other).encode();
        assert_eq!(
            judge_put(&payload, Some(&Attachment::of(&other).encode())),
            Err(Reject::NodeMismatch)
        );

        assert_eq!(judge_put(&good, None), Err(Reject::Attachment));
        assert_eq!(judge_put(&good, Some(&att[..15])), Err(Reject::Attachment));
        let mut wrong = Attachment::of(&s);
        wrong.seq += 1;
        assert_eq!(
            judge_put(&good, Some(&wrong.encode())),
            Err(Reject::Attachment)
        );

        // seq 5 against the clock's horizon: refused past it, accepted up to it.
        let at = |horizon| judge_at(horizon, (KEY, SampleKind::Put), &good, Some(&att));
        let (reason, detail) = at(4.5).unwrap_err();
        assert_eq!(reason, Reject::Ahead);
        assert!(detail.contains("seq 5 is beyond 4"), "{detail}");
        assert_eq!(at(5.0), Ok(s));

        // x[0][0] = 1.5 against a state bound: refused beyond it, accepted within.
        let bounded = |max_abs| {
            let edge = (2, SHAPE, (f64::NAN, max_abs));
            judge(KEY, edge, KEY, SampleKind::Put, &good, Some(&att))
        };
        let (reason, detail) = bounded(1.0).unwrap_err();
        assert_eq!(reason, Reject::Implausible);
        assert!(
            detail.contains("1.5e0 is beyond robustness.max_abs_state = 1"),
            "{detail}"
        );
        assert_eq!(bounded(1.5), Ok(s));
    }

    #[test]
    fn reasons_index_their_position() {
        for (i, r) in Reject::ALL.iter().enumerate() {
            assert_eq!(r.index(), i);
        }
    }

    #[test]
    fn the_clock_judges_by_arrival_once_the_start_is_known() {
        let st = EdgeStats::new(1);
        assert!(st.horizon(5_000_000_000).is_nan(), "no clock yet");
        // Started at 2 s (epoch), 1 kHz: a sample arriving at 5 s may be up to 4002.
        st.set_clock(2_000_000_000, 1e-3);
        let h = st.horizon(5_000_000_000);
        assert!((h - 4002.0).abs() < 1e-6, "{h}");
        // Before the start it is that of t = 0.
        assert!((st.horizon(0) - 1002.0).abs() < 1e-6);
    }

    #[test]
    fn seq_accounting_counts_gaps_and_reordering() {
        let st = EdgeStats::new(1);
        // Before the clock a sample is not judged: a number far ahead must not become the
        // edge's highest, or every genuine sample after it would be out of order.
        st.count_accepted(1 << 40, false);
        for seq in [10, 11, 14, 12, 15] {
            st.count_accepted(seq, true);
        }
        // 10 is the first (joining late is no loss), 14 skips 12 and 13, 12 comes late.
        assert_eq!(st.accepted(), 6);
        assert_eq!(st.missed(), 2);
        assert_eq!(st.out_of_order(), 1);
    }

    #[test]
    fn rejections_are_counted_per_reason_with_the_last_detail() {
        let st = EdgeStats::new(1);
        st.count_rejected(Reject::Malformed, "first");
        st.count_rejected(Reject::Malformed, "second");
        st.count_rejected(Reject::Version, "v9");
        assert_eq!(st.rejected(Reject::Malformed), 2);
        assert_eq!(st.rejected(Reject::Version), 1);
        assert_eq!(st.rejected_total(), 3);
        assert_eq!(st.last_rejection().as_deref(), Some("wrong_version: v9"));
    }
}
