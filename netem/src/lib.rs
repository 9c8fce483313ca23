//! Per-edge network impairment for coop, independent of the control code.
//!
//! A [`Link`] sits on one directed edge (source node -> destination node, node 0 being the
//! leader) between a receiver's network callback and the slot its control loop reads; the
//! in-process simulator uses the same code with virtual time. A [`Netem`] table holds the
//! links of many edges built from one [`NetemConfig`] and one master seed.
//!
//! # Time
//!
//! Time is passed in as `now_s`, seconds (f64) of the caller's monotonic clock; netem never
//! reads a clock and never sleeps. `offer` says when a message will be released, `poll(now_s)`
//! hands out what is due, `next_release()` says when to wake next.
//!
//! # Model: the stages, in order
//!
//! 1. **Topology** — an edge switched down ([`TopologySwitch`], [`Link::set_up`]) drops
//!    everything offered: [`DropReason::TopologyDown`].
//! 2. **Outage** — inside an outage window `[start_s, end_s)` or the off part of the
//!    intermittent cycle (`period_s`, `up_s`, `phase_s`, all s): [`DropReason::Outage`].
//! 3. **Loss** — none; Bernoulli (`p`, optionally correlated with the previous message:
//!    a two-state Markov chain that keeps the rate `p`, or netem's distorted form);
//!    Gilbert-Elliott (two-state Markov chain); or tc's 4-state model (`four_state`,
//!    `loss state p13 p31 p32 p23 p14`). Every chain advances once per message reaching
//!    this stage: [`DropReason::Loss`].
//! 4. **Duplicate** — with probability `duplicate` a copy is made; it goes through the next
//!    stages with its own draws and is counted in [`LinkStats::duplicated`].
//! 5. **Corrupt** — with probability `corrupt` (drawn per copy) the message is queued with a
//!    bit to flip: [`Verdict::Corrupted`] and [`Delivered::corrupt`] carry a [`BitFlip`],
//!    uniform over the `8·size_bytes` bits of the offered size. netem never sees the bytes
//!    of a generic `T`; the caller flips the bit ([`BitFlip::apply`]) so the receiver's
//!    validation can reject the message. Counted in [`LinkStats::corrupted`].
//! 6. **Delay + jitter** — `delay_ms` plus an offset `jitter_ms · Q(p)` with `Q` the
//!    quantile of the `jitter` distribution ([`JitterDist::quantile`]: uniform on ±1,
//!    normal truncated at ±[`NORMAL_JITTER_SIGMAS`], tc's pareto, tc's paretonormal),
//!    truncated (by conditioning) so the delay is never negative. Successive `p` are
//!    independent, or correlated with `delay_correlation` = ρ: the Gaussian AR(1) copula
//!    (default; keeps the distribution) or netem's approximation (shrinks it). With
//!    `reorder = false` the release time is `max(own, previous release)` so the order stays
//!    FIFO; with `reorder = true` a later message may overtake.
//! 7. **Rate / queue** — with `rate_msgs_per_s` and/or `rate_bytes_per_s` a single
//!    serializer (as in Linux netem `rate`): a message reaching it at offer time + delay
//!    starts when the previous one is done and occupies it `max(1/rate_msgs_per_s,
//!    bytes/rate_bytes_per_s)` s, so releases are FIFO and spaced. The serializer takes
//!    messages in the order they were offered, so a message queues behind every earlier
//!    one not yet released, even one whose larger jitter has it reach the stage later. A
//!    message that finds `queue_limit` of those ahead of it (being serialized, waiting,
//!    or still delayed on the way to the stage) is dropped: [`DropReason::RateLimit`].
//! 8. **Release** — the message waits in the link's preallocated queue (capacity fixed at
//!    construction; when full: [`DropReason::QueueFull`]) until `poll(now_s)` with
//!    `now_s >= release_s`.
//!
//! Every drop is counted; a link's [`LinkStats`] always satisfy
//! `offered + duplicated == delivered + dropped.total() + queued`.
//!
//! # Determinism
//!
//! All randomness comes from ChaCha8 seeded from the link seed, one stream per stage (loss,
//! duplicate, jitter, corrupt); a correlated model draws its start state from its stage's
//! stream at construction. Same seed and same calls give bit-identical verdicts, and enabling
//! one stage leaves the sequence of each other stage's draws unchanged; the messages take
//! those draws in order, so a stage before another (loss, duplication) changes which
//! message gets which draw of the later one (a lost message takes no jitter draw, a
//! duplicate takes one of its own). Configs that use none of the options added
//! for tc-netem parity give the same draws as before them. A table seeds
//! edge `e` with [`edge_seed`]`(master_seed, e)`.
//!
//! # Payload
//!
//! `Link<T>` holds any `T`; `offer` needs `T: Clone` for the duplicate stage. Nothing
//! allocates after construction as long as `T::clone` does not (e.g. any `Copy` type).
//!
//! # Configuration (TOML)
//!
//! Units: ms for delays, s for instants and windows, msgs/s and bytes/s for rates.
//! Unknown fields are errors; omitted fields mean a perfect link.
//!
//! ```
//! let text = r#"
//! [default]                       # every edge without a rule
//! delay_ms = 20.0
//! jitter_ms = 5.0
//! jitter = "normal"               # "uniform" (default), "normal", "pareto", "paretonormal"
//! delay_correlation = 0.25        # ρ in [0, 1]; 0 (default): independent jitter
//! delay_correlation_model = "copula"   # (default, keeps the distribution) or "netem"
//! corrupt = 0.001                 # probability of one flipped bit per message
//! loss = { model = "bernoulli", p = 0.01, correlation = 0.3 }  # markov (default) or netem
//!
//! [[edges]]                       # override for edge 0 -> 1 (unset fields: perfect)
//! from = 0
//! to = 1
//! delay_ms = 50.0
//! reorder = true
//! duplicate = 0.001
//! loss = { model = "gilbert_elliott", p_good_to_bad = 0.01, p_bad_to_good = 0.2, loss_good = 0.0, loss_bad = 0.5 }
//! rate_msgs_per_s = 200.0
//! rate_bytes_per_s = 125000.0
//! queue_limit = 10
//! outages = [{ start_s = 10.0, end_s = 12.5 }]
//! intermittent = { period_s = 4.0, up_s = 3.0, phase_s = 0.0 }
//!
//! [[edges]]                       # tc's `loss state 1% 30% 5% 40% 0.1%` on edge 1 -> 2
//! from = 1
//! to = 2
//! loss = { model = "four_state", p13 = 0.01, p31 = 0.3, p32 = 0.05, p23 = 0.4, p14 = 0.001 }
//!
//! [[switches]]                    # edge 1 -> 2 goes down at t = 30 s, back up at 40 s
//! at_s = 30.0
//! edge = { from = 1, to = 2 }
//! up = false
//!
//! [[switches]]
//! at_s = 40.0
//! edge = { from = 1, to = 2 }
//! up = true
//! "#;
//! let cfg: netem::NetemConfig = toml::from_str(text).unwrap();
//! cfg.validate().unwrap();
//! let edges = [netem::EdgeId::new(0, 1), netem::EdgeId::new(1, 2)];
//! cfg.check_edges(&edges).unwrap();
//! let mut net: netem::Netem<u32> = netem::Netem::new(&cfg, 42, 1024, &edges).unwrap();
//! let v = net.offer(netem::EdgeId::new(0, 1), 0.0, 64, 7).unwrap();
//! assert!(matches!(v, netem::Verdict::Queued { release_s } if release_s >= 0.05));
//! ```
//!
//! # Differences from Linux tc-netem
//!
//! The models follow `sch_netem.c` and iproute2's `tc/q_netem.c` and `netem/*.c`; where they
//! differ, it is on purpose:
//!
//! - **Units.** Probabilities and correlations are fractions in [0, 1], not percentages;
//!   delays are ms (f64), instants s. tc's `delay 100ms 10ms 25%` is `delay_ms = 100`,
//!   `jitter_ms = 10`, `delay_correlation = 0.25`.
//! - **Default jitter distribution.** Without a distribution table the kernel's
//!   `tabledist` draws a uniform offset in `[-jitter, +jitter)`; so do we
//!   (`jitter = "uniform"`).
//! - **Distributions are continuous.** tc loads a table of 4096 signed 16-bit quantiles
//!   (at `p = k/4096`, scale 8192 per `jitter` unit) and indexes it with `rnd % 4096`. We
//!   evaluate the quantile the tables sample, at a continuous `p`: `pareto` is
//!   `4/3 · ((1-p)^(-1/3) - 3/2)` capped at 32767/8192 as the 16-bit table is (so 1.1 % of
//!   draws sit at the cap, the mean is `-0.033·jitter` and the standard deviation
//!   `0.821·jitter`, not `jitter`: the "sigma" of tc's pareto is a scale); `paretonormal`
//!   is `0.25 · normal(p) + 0.75 · pareto(p)` at the same `p`, as tc's generator sums the
//!   two tables entry by entry (a comonotone sum, not the mixture its comment suggests);
//!   `normal` keeps this crate's ±4σ truncation (tc's table spans about -4.0σ to +3.5σ
//!   because its last entry is at `p = 4095/4096`).
//! - **Negative delays.** tc clamps a negative jittered delay to "send now"; we truncate
//!   the distribution at `-delay_ms` by conditioning, so there is no spike at zero delay.
//! - **Delay correlation.** tc's `get_crandom` mixes successive uniforms,
//!   `u_k = (1-ρ)v_k + ρu_{k-1}`, which is not a correlation of the delays with an
//!   unchanged law: the spread shrinks (variance of `u` times `(1-ρ)/(1+ρ)`). In the
//!   kernel the mixed value is then reduced modulo the table size (or `2·jitter`), which
//!   scrambles most of the dependence; `delay_correlation_model = "netem"` implements the
//!   mixing *without* the modulo, i.e. the approximation tc documents, for comparison.
//!   The default `"copula"` is an AR(1) on a Gaussian copula that keeps the distribution
//!   exactly and has lag-1 correlation ρ on the normal scale, `(6/π)·asin(ρ/2)` on ranks.
//! - **Correlated loss.** tc's `loss random P CORR` thresholds the same mixed uniform,
//!   which lowers the loss rate for `P < 50 %` (10 % at CORR 25 % loses 1.75 %);
//!   `correlation_model = "netem"` reproduces that, the default `"markov"` keeps `P` with
//!   lag-1 correlation exactly ρ.
//! - **4-state loss** is the kernel's `loss_4state` as corrected upstream (contiguous
//!   probability ranges; state 4 = isolated loss returns to 1), with tc's defaults for
//!   omitted parameters (`p31 = 1 - p13`, `p32 = 0`, `p23 = 1`, `p14 = 0`). tc's
//!   `loss gemodel p r 1-h 1-k` is our `gilbert_elliott` with `p_good_to_bad = p`,
//!   `p_bad_to_good = r`, `loss_bad = 1-h`, `loss_good = 1-k` (both decide the loss with
//!   the state the message finds, and move the chain with an independent draw).
//! - **Corruption** flips one uniformly drawn bit of the whole message (tc: a random bit of
//!   a random byte of the linear header part), has no correlation option (tc's `corrupt P
//!   CORR`), and the flip is carried out by the caller.
//! - **Order of stages.** tc draws duplication before loss (so a packet may be "lost" yet
//!   have its duplicate delivered) and corrupts after cloning; we apply loss first, then
//!   duplicate the survivors, then corrupt each copy independently. tc's `reorder`/`gap`
//!   (send some packets immediately) is not modelled; our `reorder = true` lets jitter
//!   reorder, as tc does when the jitter exceeds the spacing.
//! - **Rate.** tc's `rate` adds the transmission time to the delay of the packet behind
//!   the last queued one; ours is a serializer after the delay (see stage 7); tc's
//!   per-packet overhead and cell sizes are not modelled. ECN marking and slot-based
//!   delivery (`slot`) are not modelled.

pub mod config;
mod correlation;
mod corrupt;
mod delay;
pub mod dist;
pub mod link;
mod loss;
mod outage;
mod queue;
mod rate;
pub mod seed;
pub mod stats;
pub mod table;
pub mod verdict;

pub use config::{
    ConfigError, DelayCorrelation, EdgeConfig, EdgeId, EdgeRule, FourStateParams, Intermittent,
    JitterDist, LossConfig, LossCorrelation, NetemConfig, OutageWindow, TopologySwitch,
    NORMAL_JITTER_SIGMAS,
};
pub use link::{Delivered, Link};
pub use seed::edge_seed;
pub use stats::{DropCounts, LinkStats};
pub use table::{Netem, NetemError};
pub use verdict::{BitFlip, DropReason, Verdict};
