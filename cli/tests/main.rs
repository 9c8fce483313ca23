//! The integration tests of `cli`, in one test binary (one link instead of one per
//! file: BENCHMARKS.md, "Build and CI time"). One module per concern.

mod analyze;
mod sim_cli;
mod support;
mod sweep;
