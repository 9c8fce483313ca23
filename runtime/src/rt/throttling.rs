//! Linux's real-time throttling, as the host has it set: `SCHED_FIFO` threads may run at
//! most `kernel.sched_rt_runtime_us` of every `kernel.sched_rt_period_us`. Past that, while
//! normal tasks wait for a CPU, the kernel preempts the real-time threads for the rest of
//! the period: up to `period - runtime` (50 ms with the defaults of 950 000 of 1 000 000
//! us) at a time, in every period the starvation lasts. A loop on a busy machine then
//! stalls without being slow itself and without any steal time (BENCHMARKS.md, "Build and
//! CI time": steps of 50 to 250 ms, gone with the throttling off). Each process reads it
//! at start and writes it into its report, next to the steal time, so that a reader can
//! tell such a stall from a slow step.

use std::fmt;

use serde::{Deserialize, Serialize};

/// The throttling settings read from `/proc/sys/kernel`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RtThrottling {
    /// `kernel.sched_rt_runtime_us`: the real-time budget per period, us; -1 is no limit.
    pub runtime_us: i64,
    /// `kernel.sched_rt_period_us`: the period the budget refills over, us.
    pub period_us: i64,
}

const RUNTIME: &str = "/proc/sys/kernel/sched_rt_runtime_us";
const PERIOD: &str = "/proc/sys/kernel/sched_rt_period_us";

impl RtThrottling {
    /// The host's settings; `None` where `/proc` does not have them (not Linux, a
    /// sandbox) or they do not parse.
    pub fn read() -> Option<RtThrottling> {
        let runtime = std::fs::read_to_string(RUNTIME).ok()?;
        let period = std::fs::read_to_string(PERIOD).ok()?;
        Self::parse(&runtime, &period)
    }

    /// The settings from the two files' text (a decimal integer each).
    fn parse(runtime: &str, period: &str) -> Option<RtThrottling> {
        Some(RtThrottling {
            runtime_us: runtime.trim().parse().ok()?,
            period_us: period.trim().parse().ok()?,
        })
    }

    /// The longest a real-time thread can be held off per period, us: 0 when throttling is
    /// off (`runtime_us` -1, or a budget of the whole period).
    pub fn max_stall_us(&self) -> i64 {
        if self.runtime_us < 0 {
            0
        } else {
            (self.period_us - self.runtime_us).max(0)
        }
    }
}

impl fmt::Display for RtThrottling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.max_stall_us() {
            0 => f.write_str("RT throttling off"),
            stall => write!(
                f,
                "RT throttling on ({} of every {} us): while normal tasks starve, the kernel \
                 holds SCHED_FIFO loops off for up to {:.1} ms per period \
                 (`sysctl kernel.sched_rt_runtime_us=-1` turns it off; see the README)",
                self.runtime_us,
                self.period_us,
                stall as f64 / 1e3
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_allow_a_50_ms_stall_and_minus_one_none() {
        let on = RtThrottling::parse("950000\n", "1000000\n").unwrap();
        assert_eq!(on.max_stall_us(), 50_000);
        assert!(on.to_string().contains("up to 50.0 ms"), "{on}");
        let off = RtThrottling::parse("-1\n", "1000000\n").unwrap();
        assert_eq!(off.max_stall_us(), 0);
        assert_eq!(off.to_string(), "RT throttling off");
        let whole = RtThrottling::parse("1000000", "1000000").unwrap();
        assert_eq!(whole.max_stall_us(), 0);
        assert_eq!(RtThrottling::parse("", "1000000"), None);
        assert_eq!(RtThrottling::parse("950000", "x"), None);
    }

    /// On Linux the files exist and read back as a budget within the period (or -1).
    #[test]
    fn this_host_has_a_setting() {
        let Some(t) = RtThrottling::read() else {
            eprintln!("SKIPPED: no {RUNTIME} on this host");
            return;
        };
        assert!(t.period_us > 0, "{t:?}");
        assert!(
            t.runtime_us == -1 || (0..=t.period_us).contains(&t.runtime_us),
            "{t:?}"
        );
    }
}
