//! Bounded hand-off queue from the loop thread to a worker thread (publisher, MCAP writer).
//!
//! The producer side ([`Handoff::push`]) never blocks and never allocates: when the queue is full
//! the new item is dropped and counted, so a slow consumer costs data (visible in
//! [`Handoff::dropped`]) but never time on the loop. The consumer waits with
//! [`Handoff::pop_wait`], which parks its thread; a producer wakes it with `Thread::unpark` (a
//! futex wake, no allocation) only when the consumer is actually parked.

use std::sync::atomic::{fence, AtomicBool, AtomicU64, Ordering};
use std::sync::OnceLock;
use std::thread::Thread;
use std::time::{Duration, Instant};

use crossbeam_queue::ArrayQueue;

/// Error from [`Handoff::new`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HandoffError {
    /// A queue must hold at least one item.
    #[error("handoff queue capacity must be at least 1 (got 0)")]
    ZeroCapacity,
}

/// Bounded lock-free queue, many producers, one consumer thread, with drop accounting.
///
/// `T` should be plain data: an item rejected by a full queue is dropped on the pushing thread,
/// and an item owning heap memory would free it there (the loop thread).
pub struct Handoff<T> {
    queue: ArrayQueue<T>,
    /// Items accepted into the queue.
    pushed: AtomicU64,
    /// Items rejected because the queue was full or closed.
    dropped: AtomicU64,
    /// The consumer thread, registered by its first call to `pop_wait`.
    consumer: OnceLock<Thread>,
    /// Set by the consumer just before it parks; cleared by whoever wakes it.
    consumer_waiting: AtomicBool,
    /// Set by `close`: no more items will be accepted.
    closed: AtomicBool,
}

impl<T: Send> Handoff<T> {
    /// An empty queue holding at most `capacity` items.
    pub fn new(capacity: usize) -> Result<Handoff<T>, HandoffError> {
        if capacity == 0 {
            return Err(HandoffError::ZeroCapacity);
        }
        Ok(Handoff {
            queue: ArrayQueue::new(capacity),
            pushed: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            consumer: OnceLock::new(),
            consumer_waiting: AtomicBool::new(false),
            closed: AtomicBool::new(false),
        })
    }

    /// Enqueue `v`; `false` (and `dropped` + 1) if the queue is full or closed. Never blocks,
    /// never allocates: safe on the loop thread. Wakes the consumer if it is parked.
    pub fn push(&self, v: T) -> bool {
        if self.closed.load(Ordering::Acquire) || self.queue.push(v).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        self.pushed.fetch_add(1, Ordering::Relaxed);
        // Pairs with the fence in `pop_wait`: either we see `consumer_waiting` or the consumer's
        // pop after setting it sees our item.
        fence(Ordering::SeqCst);
        self.wake_consumer();
        true
    }

    /// Dequeue the oldest item, if any, without waiting.
    pub fn pop(&self) -> Option<T> {
        self.queue.pop()
    }

    /// Dequeue the oldest item, parking the calling thread for at most `timeout` while the queue
    /// is empty. `None` when the timeout expired, or at once when the queue is closed and empty
    /// (the consumer should then finish).
    ///
    /// Call it from one consumer thread: the first caller is the one producers wake. Another
    /// thread calling it still gets correct results but polls every millisecond instead.
    pub fn pop_wait(&self, timeout: Duration) -> Option<T> {
        if let Some(v) = self.queue.pop() {
            return Some(v);
        }
        let me = std::thread::current();
        let registered = self.consumer.get_or_init(|| me.clone()).id() == me.id();
        let deadline = Instant::now() + timeout;
        loop {
            self.consumer_waiting.store(true, Ordering::SeqCst);
            fence(Ordering::SeqCst);
            if let Some(v) = self.queue.pop() {
                self.consumer_waiting.store(false, Ordering::Relaxed);
                return Some(v);
            }
            let now = Instant::now();
            if self.closed.load(Ordering::Acquire) || now >= deadline {
                self.consumer_waiting.store(false, Ordering::Relaxed);
                return None;
            }
            let remaining = deadline - now;
            if registered {
                std::thread::park_timeout(remaining);
            } else {
                std::thread::sleep(remaining.min(Duration::from_millis(1)));
            }
        }
    }

    /// Refuse further items (they count as dropped) and wake the consumer so that it drains the
    /// queue and sees [`Handoff::is_closed`]. Called by the producing side when it is finished.
    /// A [`Handoff::push`] already past its check of the flag still lands: a consumer that
    /// must see everything drains again once no producer can run.
    pub fn close(&self) {
        self.closed.store(true, Ordering::Release);
        fence(Ordering::SeqCst);
        self.wake_consumer();
    }

    /// Whether [`Handoff::close`] was called.
    pub fn is_closed(&self) -> bool {
        self.closed.load(Ordering::Acquire)
    }

    /// Items accepted so far.
    pub fn pushed(&self) -> u64 {
        self.pushed.load(Ordering::Relaxed)
    }

    /// Items rejected so far because the queue was full (or closed). `pushed + dropped` is the
    /// number of `push` calls.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Items waiting in the queue now.
    pub fn len(&self) -> usize {
        self.queue.len()
    }

    /// Whether the queue is empty now.
    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }

    /// Maximum number of items the queue holds.
    pub fn capacity(&self) -> usize {
        self.queue.capacity()
    }

    /// Unpark the consumer if it announced it is about to park (or is parked).
    fn wake_consumer(&self) {
        if self.consumer_waiting.load(Ordering::SeqCst)
            && self.consumer_waiting.swap(false, Ordering::SeqCst)
        {
            if let Some(consumer) = self.consumer.get() {
                consumer.unpark();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn zero_capacity_is_an_error() {
        assert_eq!(
            Handoff::<u32>::new(0).err(),
            Some(HandoffError::ZeroCapacity)
        );
    }

    #[test]
    fn full_queue_drops_and_counts_new_items() {
        let q = Handoff::new(2).unwrap();
        assert!(q.push(1));
        assert!(q.push(2));
        assert!(!q.push(3));
        assert_eq!((q.pushed(), q.dropped(), q.len()), (2, 1, 2));
        assert_eq!(q.pop(), Some(1));
        assert_eq!(q.pop(), Some(2));
        assert_eq!(q.pop(), None);
        q.close();
        assert!(!q.push(4));
        assert_eq!(q.dropped(), 2);
        assert_eq!(q.pop_wait(Duration::from_secs(60)), None);
    }

    #[test]
    fn every_item_is_either_received_or_counted_as_dropped() {
        const PRODUCERS: u64 = 2;
        const ITEMS: u64 = 50_000;
        let q = Arc::new(Handoff::new(64).unwrap());
        let consumer = {
            let q = Arc::clone(&q);
            std::thread::spawn(move || {
                let mut received = 0u64;
                let mut last = [0u64; PRODUCERS as usize];
                loop {
                    match q.pop_wait(Duration::from_millis(100)) {
                        Some((p, k)) => {
                            // FIFO per producer.
                            assert!(k > last[p as usize]);
                            last[p as usize] = k;
                            received += 1;
                        }
                        None if q.is_closed() && q.is_empty() => return received,
                        None => {}
                    }
                }
            })
        };
        let producers: Vec<_> = (0..PRODUCERS)
            .map(|p| {
                let q = Arc::clone(&q);
                std::thread::spawn(move || {
                    for k in 1..=ITEMS {
                        q.push((p, k));
                    }
                })
            })
            .collect();
        for p in producers {
            p.join().expect("producer panicked");
        }
        q.close();
        let received = consumer.join().expect("consumer panicked");
        assert_eq!(q.pushed() + q.dropped(), PRODUCERS * ITEMS);
        assert_eq!(received, q.pushed());
    }
}
