//! What happens to an offered message: [`Verdict`] and, for drops, [`DropReason`].

use std::fmt;

/// Outcome of offering one message to a link.
#[derive(Debug, Clone, Copy, PartialEq)]
#[must_use]
pub enum Verdict {
    /// The message is held and will be released by `poll` at `release_s` (seconds of the
    /// caller's clock, >= the offer time).
    Queued {
        /// Release instant, s.
        release_s: f64,
    },
    /// The message is held and will be released by `poll` at `release_s`, with one bit of
    /// its payload to be flipped by the caller (the corruption stage fired; netem cannot see
    /// the bytes of a generic payload). The same flip comes back in
    /// [`crate::Delivered::corrupt`], so the caller may flip it at either point.
    Corrupted {
        /// Release instant, s.
        release_s: f64,
        /// The bit to flip.
        flip: BitFlip,
    },
    /// The message was dropped and counted under this reason.
    Dropped(DropReason),
}

impl Verdict {
    /// Release instant, s, of a message that will be delivered (intact or corrupted);
    /// `None` if it was dropped.
    pub fn release_s(&self) -> Option<f64> {
        match *self {
            Verdict::Queued { release_s } | Verdict::Corrupted { release_s, .. } => Some(release_s),
            Verdict::Dropped(_) => None,
        }
    }
}

/// One bit of a message's payload to flip: bit `bit % 8` (least significant first) of
/// byte `bit / 8`, with `bit < 8 · size_bytes` of the size passed to `offer`.
/// Drawn uniformly over the message's bits from the link's own corruption stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BitFlip {
    /// Index of the bit in the payload, in `[0, 8 · size_bytes)`.
    pub bit: u64,
}

impl BitFlip {
    /// Index of the byte holding the bit.
    pub fn byte(self) -> usize {
        (self.bit / 8) as usize
    }

    /// Mask of the bit within its byte (`1 << (bit % 8)`).
    pub fn mask(self) -> u8 {
        1u8 << (self.bit % 8)
    }

    /// Flips the bit in `payload` (the bytes whose length was offered as `size_bytes`).
    /// Returns `false`, and changes nothing, if the payload is too short to hold the bit.
    pub fn apply(self, payload: &mut [u8]) -> bool {
        match payload.get_mut(self.byte()) {
            Some(b) => {
                *b ^= self.mask();
                true
            }
            None => false,
        }
    }
}

/// Why a message was dropped; each reason has its own counter in `DropCounts`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// Lost by the loss model (Bernoulli or Gilbert-Elliott).
    Loss,
    /// Offered during an outage window or the off part of the intermittent cycle.
    Outage,
    /// Offered while the edge is switched down (topology switch or `set_up(false)`).
    TopologyDown,
    /// The link's preallocated queue was at capacity.
    QueueFull,
    /// The rate stage already held `queue_limit` messages.
    RateLimit,
}

impl DropReason {
    /// Every reason, in a fixed order (for reports).
    pub const ALL: [DropReason; 5] = [
        DropReason::Loss,
        DropReason::Outage,
        DropReason::TopologyDown,
        DropReason::QueueFull,
        DropReason::RateLimit,
    ];

    /// Short snake_case name, stable for logs and column headers.
    pub const fn as_str(self) -> &'static str {
        match self {
            DropReason::Loss => "loss",
            DropReason::Outage => "outage",
            DropReason::TopologyDown => "topology_down",
            DropReason::QueueFull => "queue_full",
            DropReason::RateLimit => "rate_limit",
        }
    }
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}
