//! The integration tests of `common`, in one test binary (one link instead of one per
//! file: BENCHMARKS.md, "Build and CI time"). One module per concern.

mod auv;
mod bad_scenarios;
mod ch3;
mod dc_motors;
mod delay_margin;
mod formation;
mod link_cut;
mod mixed_fleet;
mod netem_scenario;
mod network_runs;
mod nlsr;
mod published;
mod support;
mod switching;
mod thesis_pch;
mod ticked;
mod wire_props;
