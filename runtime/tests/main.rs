//! The integration tests of `runtime`, in one test binary (one link instead of one per
//! file: BENCHMARKS.md, "Build and CI time"). One module per concern.

mod no_alloc;
mod record;
mod transport;
