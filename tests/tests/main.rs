//! The integration tests of `tests`, in one test binary (one link instead of one per
//! file: BENCHMARKS.md, "Build and CI time"). One module per concern.

mod faults;
mod foxglove;
mod hosts;
mod launch;
mod locality;
mod mcap_external;
mod netem_launch;
mod reliability;
mod replay;
mod security;
mod sweep;
mod top;
