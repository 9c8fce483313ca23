//! Corruption stage: with probability `corrupt`, names one bit of the message to flip.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::loss::bernoulli::Bernoulli;
use crate::verdict::BitFlip;

/// Draws, per message copy, whether it is corrupted and which bit.
pub(crate) struct Corruptor {
    fires: Bernoulli,
    rng: ChaCha8Rng,
}

impl Corruptor {
    /// `p` a validated probability; `rng` this stage's own stream.
    pub(crate) fn new(p: f64, rng: ChaCha8Rng) -> Self {
        Self {
            fires: Bernoulli::new(p),
            rng,
        }
    }

    /// The bit to flip in a message of `size_bytes`, or `None`. Draws nothing when
    /// `corrupt = 0`; one uniform per message otherwise, and one bit index per corrupted
    /// message (uniform over `[0, 8·size_bytes)`). An empty message is never corrupted.
    pub(crate) fn draw(&mut self, size_bytes: usize) -> Option<BitFlip> {
        if !self.fires.draw(&mut self.rng) || size_bytes == 0 {
            return None;
        }
        let bits = 8 * size_bytes as u64;
        Some(BitFlip {
            bit: self.rng.random_range(0..bits),
        })
    }
}
