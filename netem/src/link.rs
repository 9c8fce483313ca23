//! [`Link`]: the impairment pipeline of one directed edge.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::{ConfigError, EdgeConfig};
use crate::corrupt::Corruptor;
use crate::delay::DelaySampler;
use crate::loss::bernoulli::Bernoulli;
use crate::loss::LossModel;
use crate::outage::OutageSchedule;
use crate::queue::ReleaseQueue;
use crate::rate::{Admission, RateLimiter};
use crate::stats::LinkStats;
use crate::verdict::{BitFlip, DropReason, Verdict};

/// ChaCha stream of each random stage, so one stage's draws do not depend on whether another
/// stage is enabled (e.g. adding jitter keeps the loss pattern).
const LOSS_STREAM: u64 = 1;
const DUPLICATE_STREAM: u64 = 2;
const JITTER_STREAM: u64 = 3;
const CORRUPT_STREAM: u64 = 4;

/// A message released by [`Link::poll`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delivered<T> {
    /// The payload as offered.
    pub item: T,
    /// Offer instant, s of the caller's clock.
    pub sent_s: f64,
    /// Scheduled release instant, s (`>= sent_s`); `poll` returns it at the first call with
    /// `now_s >= release_s`.
    pub release_s: f64,
    /// Whether this is the extra copy made by the duplicate stage.
    pub duplicate: bool,
    /// The bit to flip before handing the payload on, if the corruption stage fired (the
    /// same one its offer's `Verdict::Corrupted` named; a duplicate has its own draw).
    pub corrupt: Option<BitFlip>,
}

impl<T> Delivered<T> {
    /// Delay applied on the link (delay, jitter, FIFO hold and serialization), s.
    pub fn delay_s(&self) -> f64 {
        self.release_s - self.sent_s
    }
}

/// One directed edge's impairments: topology/outage -> loss -> duplicate -> corrupt ->
/// delay+jitter -> rate/queue -> release (see the crate doc).
///
/// All storage is allocated in [`Link::new`]; `offer`, `poll`, `next_release` and `set_up`
/// never allocate (as long as `T::clone` does not, e.g. any `Copy` type), never block, and
/// never read a clock: time is the caller's `now_s`. Time never goes backwards inside a link:
/// a `now_s` earlier than one already seen (or NaN) is taken as the latest one seen.
pub struct Link<T> {
    up: bool,
    clock_s: f64,
    outages: OutageSchedule,
    loss: LossModel,
    loss_rng: ChaCha8Rng,
    duplicate: Bernoulli,
    duplicate_rng: ChaCha8Rng,
    corrupt: Corruptor,
    delay: DelaySampler,
    reorder: bool,
    last_release_s: f64,
    rate: Option<RateLimiter>,
    queue: ReleaseQueue<T>,
    stats: LinkStats,
    /// Why the duplicate the last offer made was dropped, if it was ([`Link::copy_dropped`]).
    copy_drop: Option<DropReason>,
}

fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

impl<T> Link<T> {
    /// Builds the link from a config (validated here) and a seed; `capacity` (>= 1) is the
    /// most messages it can hold at once — one more is dropped with `QueueFull`. Size it for
    /// `message rate × worst delay`.
    pub fn new(cfg: &EdgeConfig, seed: u64, capacity: usize) -> Result<Self, ConfigError> {
        cfg.validate()?;
        if capacity == 0 {
            return Err(ConfigError::new("capacity", "must be >= 1", capacity));
        }
        let mut loss_rng = stream(seed, LOSS_STREAM);
        Ok(Self {
            up: true,
            clock_s: f64::NEG_INFINITY,
            outages: OutageSchedule::new(cfg),
            loss: LossModel::new(&cfg.loss, &mut loss_rng),
            loss_rng,
            duplicate: Bernoulli::new(cfg.duplicate),
            duplicate_rng: stream(seed, DUPLICATE_STREAM),
            corrupt: Corruptor::new(cfg.corrupt, stream(seed, CORRUPT_STREAM)),
            delay: DelaySampler::new(cfg, stream(seed, JITTER_STREAM)),
            reorder: cfg.reorder,
            last_release_s: f64::NEG_INFINITY,
            rate: RateLimiter::new(cfg, capacity),
            queue: ReleaseQueue::with_capacity(capacity),
            stats: LinkStats::default(),
            copy_drop: None,
        })
    }

    /// Releases the next message whose release time is `<= now_s` (earliest first, ties in
    /// offer order), or `None` if none is due. Call until `None` to drain.
    pub fn poll(&mut self, now_s: f64) -> Option<Delivered<T>> {
        let now_s = self.advance(now_s);
        let e = self.queue.pop_due(now_s)?;
        self.stats.delivered += 1;
        self.stats.queued -= 1;
        Some(Delivered {
            item: e.item,
            sent_s: e.sent_s,
            release_s: e.release_s,
            duplicate: e.duplicate,
            corrupt: e.corrupt,
        })
    }

    /// Earliest release time held, s, so a timer thread or simulator knows when to wake.
    pub fn next_release(&self) -> Option<f64> {
        self.queue.next_release()
    }

    /// Counters since construction.
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// Switches the edge up or down (topology switch). While down, everything offered is
    /// dropped with `TopologyDown`; messages already held are still released.
    pub fn set_up(&mut self, up: bool) {
        self.up = up;
    }

    /// Whether the edge is switched up (outage windows aside).
    pub fn is_up(&self) -> bool {
        self.up
    }

    fn advance(&mut self, now_s: f64) -> f64 {
        if now_s > self.clock_s {
            self.clock_s = now_s;
        }
        self.clock_s
    }

    /// Why the duplicate that the last [`Link::offer`] made was dropped (by the rate stage
    /// or a full queue; counted in `stats` like every drop), `None` when it made none or
    /// kept it: the copy's fate, for a caller that reports one per copy.
    pub fn copy_dropped(&self) -> Option<DropReason> {
        self.copy_drop
    }

    fn reject(&mut self, reason: DropReason) -> Verdict {
        self.stats.dropped.add(reason);
        Verdict::Dropped(reason)
    }

    /// Corruption, delay, rate and queue stages for one message (original or duplicate).
    /// Every stage draws for every copy in the same order, whatever the later verdict, so
    /// a stage's draws depend only on the seed and the messages reaching it.
    fn schedule(&mut self, now_s: f64, size_bytes: usize, duplicate: bool, item: T) -> Verdict {
        let corrupt = self.corrupt.draw(size_bytes);
        let arrival_s = now_s + self.delay.sample();
        let release_s = match &mut self.rate {
            Some(rate) => match rate.admit(now_s, arrival_s, size_bytes) {
                Admission::Release(t) => t,
                Admission::Full => return self.reject(DropReason::RateLimit),
            },
            None if self.reorder => arrival_s,
            None => arrival_s.max(self.last_release_s),
        };
        if self
            .queue
            .push(release_s, now_s, duplicate, corrupt, item)
            .is_err()
        {
            return self.reject(DropReason::QueueFull);
        }
        if let Some(rate) = &mut self.rate {
            rate.commit(release_s);
        }
        self.last_release_s = self.last_release_s.max(release_s);
        self.stats.queued += 1;
        match corrupt {
            Some(flip) => {
                self.stats.corrupted += 1;
                Verdict::Corrupted { release_s, flip }
            }
            None => Verdict::Queued { release_s },
        }
    }
}

impl<T: Clone> Link<T> {
    /// Offers a message of `size_bytes` (used by `rate_bytes_per_s`) sent at `now_s`.
    /// Returns when it will be released, or why it was dropped (counted in `stats`).
    /// If the duplicate stage fires, a copy follows the original through delay and rate
    /// with its own draws; the verdict is the original's, the copy shows in `stats` (and,
    /// dropped, in [`Link::copy_dropped`]).
    pub fn offer(&mut self, now_s: f64, size_bytes: usize, item: T) -> Verdict {
        let now_s = self.advance(now_s);
        self.stats.offered += 1;
        self.copy_drop = None;
        if !self.up {
            return self.reject(DropReason::TopologyDown);
        }
        if self.outages.is_down(now_s) {
            return self.reject(DropReason::Outage);
        }
        if self.loss.lose(&mut self.loss_rng) {
            return self.reject(DropReason::Loss);
        }
        if self.duplicate.draw(&mut self.duplicate_rng) {
            self.stats.duplicated += 1;
            let copy = item.clone();
            let verdict = self.schedule(now_s, size_bytes, false, item);
            if let Verdict::Dropped(reason) = self.schedule(now_s, size_bytes, true, copy) {
                self.copy_drop = Some(reason);
            }
            verdict
        } else {
            self.schedule(now_s, size_bytes, false, item)
        }
    }
}
