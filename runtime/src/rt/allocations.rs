//! Heap allocations counted per thread, so that a process shows, run after run, that its
//! loop thread does not allocate (the real-time rule of [`super::ticker`]): the agent and
//! leader binaries install [`CountingAllocator`] as their global allocator, and the loop
//! reports what its thread allocated between its first tick and its end
//! ([`super::LoopStats::allocations`], in the process report).
//!
//! The count is a `const`-initialised thread-local `Cell`: no lock, no atomic, no cache
//! line shared between threads (Zenoh's threads allocate all the time), one add per
//! allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;

thread_local! {
    /// Heap allocations (alloc, alloc_zeroed, realloc) made by this thread so far. A
    /// `const`-initialised `Cell` has no destructor, so touching it never allocates.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

/// The system allocator, counting every allocation in the calling thread's counter
/// (`#[global_allocator] static A: CountingAllocator = CountingAllocator;`).
pub struct CountingAllocator;

fn count_one() {
    // `try_with`: during thread teardown the slot may be gone; such allocations are not
    // inside any measured region.
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged, so the
// `GlobalAlloc` contract is `System`'s; the counter is a thread-local `Cell`, which is
// neither allocated nor shared between threads.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged, see above.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged, see above.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged, see above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged, see above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Heap allocations the calling thread has made so far (0 forever where the process's
/// global allocator is not [`CountingAllocator`]: see [`counting`]).
pub fn this_thread() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// Whether this process counts allocations (its global allocator is
/// [`CountingAllocator`]), found by making one: call it where allocating is allowed.
pub fn counting() -> bool {
    let before = this_thread();
    drop(black_box(Box::new(0u8)));
    this_thread() != before
}

/// Allocations the calling thread made while `f` ran, and what `f` returned.
pub fn during<R>(f: impl FnOnce() -> R) -> (u64, R) {
    let before = this_thread();
    let r = f();
    (this_thread() - before, r)
}
