//! Rate stage: a single serializer (like Linux netem `rate`). A message reaching it at
//! `arrival_s` (offer time + delay) starts when the previous one is done and occupies it for
//! `max(1/rate_msgs_per_s, size/rate_bytes_per_s)` seconds; it is released when done. So the
//! release times are FIFO and spaced by the serialization time, in offer order: a message
//! waits behind every earlier one, even one whose jitter has it arrive later. With a
//! `queue_limit`, a message that finds that many messages ahead of it, offered before it
//! and not yet released (those still in the delay stage included), is dropped.

use crate::config::EdgeConfig;

/// Serializer state plus, with a queue limit, the release times of the messages in the stage.
pub(crate) struct RateLimiter {
    per_msg_s: f64,
    per_byte_s: f64,
    busy_until_s: f64,
    queue_limit: Option<usize>,
    in_stage: ReleaseRing,
}

/// What the rate stage decides for one message.
pub(crate) enum Admission {
    /// Accepted; released at this instant, s, once committed.
    Release(f64),
    /// The stage holds `queue_limit` messages already.
    Full,
}

impl RateLimiter {
    /// `None` when the config sets no rate. `link_capacity` bounds the ring: the messages
    /// still in the stage are still in the link's queue, so there are never more.
    pub(crate) fn new(cfg: &EdgeConfig, link_capacity: usize) -> Option<Self> {
        if cfg.rate_msgs_per_s.is_none() && cfg.rate_bytes_per_s.is_none() {
            return None;
        }
        // Only the most recent `queue_limit` release times are needed to tell whether the
        // stage holds `queue_limit` messages, since release times are increasing.
        let ring_len = cfg.queue_limit.map_or(0, |l| l.min(link_capacity));
        Some(Self {
            per_msg_s: cfg.rate_msgs_per_s.map_or(0.0, |r| 1.0 / r),
            per_byte_s: cfg.rate_bytes_per_s.map_or(0.0, |r| 1.0 / r),
            busy_until_s: f64::NEG_INFINITY,
            queue_limit: cfg.queue_limit,
            in_stage: ReleaseRing::with_capacity(ring_len),
        })
    }

    /// Decides for a message of `size_bytes` offered at `now_s` that reaches the stage at
    /// `arrival_s >= now_s`. Nothing changes until [`RateLimiter::commit`].
    pub(crate) fn admit(&mut self, now_s: f64, arrival_s: f64, size_bytes: usize) -> Admission {
        if let Some(limit) = self.queue_limit {
            // Later messages arrive no earlier than `now_s`, so these are gone for good.
            self.in_stage.drop_until(now_s);
            if self.in_stage.count_after(arrival_s) >= limit {
                return Admission::Full;
            }
        }
        let tx_s = self.per_msg_s.max(size_bytes as f64 * self.per_byte_s);
        Admission::Release(arrival_s.max(self.busy_until_s) + tx_s)
    }

    /// Records that the message admitted with `release_s` was queued.
    pub(crate) fn commit(&mut self, release_s: f64) {
        self.busy_until_s = release_s;
        if self.queue_limit.is_some() {
            self.in_stage.push(release_s);
        }
    }
}

/// Fixed-capacity ring of increasing release times, s; allocated once.
struct ReleaseRing {
    buf: Vec<f64>,
    head: usize,
    len: usize,
}

impl ReleaseRing {
    fn with_capacity(cap: usize) -> Self {
        Self {
            buf: vec![0.0; cap],
            head: 0,
            len: 0,
        }
    }

    fn at(&self, i: usize) -> f64 {
        self.buf[(self.head + i) % self.buf.len()]
    }

    /// Forgets the times `<= t_s`.
    fn drop_until(&mut self, t_s: f64) {
        while self.len > 0 && self.at(0) <= t_s {
            self.head = (self.head + 1) % self.buf.len();
            self.len -= 1;
        }
    }

    /// How many times are `> t_s` (binary search; the ring is sorted).
    fn count_after(&self, t_s: f64) -> usize {
        let (mut lo, mut hi) = (0, self.len);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.at(mid) > t_s {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        self.len - lo
    }

    /// Appends `t_s`, overwriting the oldest time when full (only the newest are needed).
    fn push(&mut self, t_s: f64) {
        let cap = self.buf.len();
        if cap == 0 {
            return;
        }
        let tail = (self.head + self.len) % cap;
        self.buf[tail] = t_s;
        if self.len == cap {
            self.head = (self.head + 1) % cap;
        } else {
            self.len += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_counts_and_forgets() {
        let mut r = ReleaseRing::with_capacity(3);
        for t in [1.0, 2.0, 3.0, 4.0] {
            r.push(t);
        }
        // Oldest (1.0) overwritten.
        assert_eq!(r.count_after(0.0), 3);
        assert_eq!(r.count_after(2.5), 2);
        assert_eq!(r.count_after(4.0), 0);
        r.drop_until(3.0);
        assert_eq!(r.count_after(0.0), 1);
    }

    #[test]
    fn serialization_time_is_the_longer_of_both_rates() {
        let cfg = EdgeConfig {
            rate_msgs_per_s: Some(100.0),
            rate_bytes_per_s: Some(1000.0),
            ..EdgeConfig::default()
        };
        let mut r = RateLimiter::new(&cfg, 8).expect("rate set");
        let Admission::Release(small) = r.admit(0.0, 0.0, 5) else {
            panic!("no queue limit")
        };
        assert!((small - 0.01).abs() < 1e-12, "msg rate dominates: {small}");
        r.commit(small);
        let Admission::Release(big) = r.admit(0.0, 0.0, 100) else {
            panic!("no queue limit")
        };
        assert!(
            (big - (small + 0.1)).abs() < 1e-12,
            "byte rate dominates: {big}"
        );
    }
}
