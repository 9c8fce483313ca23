//! coop's benchmarks live in this crate, apart from the tests (`cargo test` never builds
//! criterion). See `benches/` (criterion), `examples/` (loop timing, Zenoh latency) and
//! `runtime.sh` (real processes), and BENCHMARKS.md for the figures.
