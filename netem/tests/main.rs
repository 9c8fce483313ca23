//! The integration tests of `netem`, in one test binary (one link instead of one per
//! file: BENCHMARKS.md, "Build and CI time"). One module per concern.

mod config;
mod link;
mod models;
mod no_alloc;
mod props;
mod table;
