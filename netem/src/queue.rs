//! Release queue: a min-heap by release time with a fixed capacity, allocated once, so
//! pushing and popping never allocate.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::verdict::BitFlip;

/// A held message and its timing.
pub(crate) struct Entry<T> {
    /// Release instant, s.
    pub(crate) release_s: f64,
    /// Offer order; breaks ties so equal release times come out first-offered first.
    seq: u64,
    /// Offer instant, s.
    pub(crate) sent_s: f64,
    /// Whether this is the copy made by the duplicate stage.
    pub(crate) duplicate: bool,
    /// The bit the corruption stage chose, if it fired.
    pub(crate) corrupt: Option<BitFlip>,
    pub(crate) item: T,
}

impl<T> PartialEq for Entry<T> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl<T> Eq for Entry<T> {}

impl<T> PartialOrd for Entry<T> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<T> Ord for Entry<T> {
    /// Reversed, so std's max-heap pops the earliest release (then the lowest `seq`).
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .release_s
            .total_cmp(&self.release_s)
            .then(other.seq.cmp(&self.seq))
    }
}

/// Messages waiting for their release time; at most `capacity` of them.
pub(crate) struct ReleaseQueue<T> {
    heap: BinaryHeap<Entry<T>>,
    capacity: usize,
    next_seq: u64,
}

impl<T> ReleaseQueue<T> {
    pub(crate) fn with_capacity(capacity: usize) -> Self {
        Self {
            heap: BinaryHeap::with_capacity(capacity),
            capacity,
            next_seq: 0,
        }
    }

    pub(crate) fn is_full(&self) -> bool {
        self.heap.len() >= self.capacity
    }

    /// Holds `item` until `release_s`. The caller checks `is_full` first; a push beyond the
    /// capacity would be refused rather than grow the heap, so it returns the item back.
    pub(crate) fn push(
        &mut self,
        release_s: f64,
        sent_s: f64,
        duplicate: bool,
        corrupt: Option<BitFlip>,
        item: T,
    ) -> Result<(), T> {
        if self.is_full() {
            return Err(item);
        }
        let seq = self.next_seq;
        self.next_seq += 1;
        self.heap.push(Entry {
            release_s,
            seq,
            sent_s,
            duplicate,
            corrupt,
            item,
        });
        Ok(())
    }

    /// Earliest release time held, s.
    pub(crate) fn next_release(&self) -> Option<f64> {
        self.heap.peek().map(|e| e.release_s)
    }

    /// Removes and returns the earliest message if its release time is `<= now_s`.
    pub(crate) fn pop_due(&mut self, now_s: f64) -> Option<Entry<T>> {
        if self.heap.peek()?.release_s <= now_s {
            self.heap.pop()
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_release_order_then_offer_order_and_never_grows() {
        let mut q = ReleaseQueue::with_capacity(4);
        let cap = q.heap.capacity();
        for (t, item) in [(3.0, 'a'), (1.0, 'b'), (3.0, 'c'), (2.0, 'd')] {
            assert!(q.push(t, 0.0, false, None, item).is_ok());
        }
        assert!(q.is_full());
        assert_eq!(q.push(0.5, 0.0, false, None, 'e'), Err('e'));
        assert_eq!(q.heap.capacity(), cap);
        assert!(q.pop_due(0.9).is_none());
        let order: String = std::iter::from_fn(|| q.pop_due(10.0).map(|e| e.item)).collect();
        assert_eq!(order, "bdac");
    }
}
