//! The real-time loop layer: a dedicated thread ticking on absolute deadlines
//! ([`ticker::spawn_loop`]), and the plumbing that keeps that thread free of allocation, lock
//! contention and blocking I/O:
//!
//! - [`slot::Slot`]: latest sample of each in-neighbour, written by transport callbacks, read
//!   lock-free by the loop;
//! - [`handoff::Handoff`]: bounded queue from the loop to the publisher and recorder threads,
//!   counting what it drops;
//! - [`histogram::Histogram`] and [`sample_age::AgeStats`]: fixed-size statistics updated every
//!   tick;
//! - [`sleep_policy::SleepPolicy`], [`sched`] and [`clock`]: how the thread waits, what it asks
//!   the OS for, and the time base;
//! - [`steal::StealMonitor`]: the host's steal time beside the loop, to tell a stalled VM
//!   from a slow step;
//! - [`allocations`]: heap allocations counted per thread, so that a process reports what
//!   its loop thread allocated (nothing, by the rule above).

pub mod allocations;
pub mod clock;
pub mod handoff;
pub mod histogram;
pub mod sample_age;
pub mod sched;
pub mod sleep_policy;
pub mod slot;
pub mod steal;
pub mod throttling;
pub mod ticker;

pub use ticker::{spawn_loop, Flow, LoopConfig, LoopHandle, LoopStats, LoopStatsSnapshot, Tick};
