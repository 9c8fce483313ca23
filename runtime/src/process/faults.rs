//! Test hooks that inject faults into a real process (issue 9): a control step made slow
//! on purpose (overload) and a process that ignores SIGTERM (the launcher's escalation).
//! Both are off by default; the reliability tests turn them on through `coop launch
//! --process-arg`.

use std::time::{Duration, Instant};

/// The fault-injection flags of `agent` and `leader`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct FaultArgs {
    /// Test hook: busy-wait this many microseconds in a control step, to overload the
    /// loop (0: off).
    #[arg(long, default_value_t = 0, value_name = "US")]
    pub fault_slow_step_us: u64,
    /// Test hook: make only every N-th step slow (with `--fault-slow-step-us`).
    #[arg(long, default_value_t = 1, value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..))]
    pub fault_slow_step_every: u64,
    /// Test hook: ignore SIGTERM (SIGINT still stops the process), to test that `coop
    /// launch` kills a child that does not stop within its grace period.
    #[arg(long)]
    pub fault_ignore_sigterm: bool,
}

impl FaultArgs {
    /// The slow-step hook: `None` when off.
    pub fn slow_step(&self) -> Option<SlowStep> {
        (self.fault_slow_step_us > 0).then(|| SlowStep {
            spin: Duration::from_micros(self.fault_slow_step_us),
            every: self.fault_slow_step_every,
            steps: 0,
        })
    }
}

/// A busy-wait of fixed length run inside every `every`-th step (no sleep: a slow
/// computation).
#[derive(Clone, Copy, Debug)]
pub struct SlowStep {
    spin: Duration,
    every: u64,
    steps: u64,
}

impl SlowStep {
    /// Called once per step: spins for the hook's duration on every `every`-th call.
    /// Allocation-free.
    pub fn step(&mut self) {
        self.steps += 1;
        if self.steps.is_multiple_of(self.every) {
            let start = Instant::now();
            while start.elapsed() < self.spin {
                std::hint::spin_loop();
            }
        }
    }
}
