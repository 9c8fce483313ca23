//! Asking the OS for real-time treatment of the loop thread: `SCHED_FIFO`, locked memory, a
//! pinned CPU, a 1 ns timer slack, and CPUs kept out of deep idle states while the process
//! runs ([`CpuLatencyHold`]). Each request may be refused (no privilege, a container, a bad value); that is
//! never fatal, and the report says what was refused, why (the OS error) and what to do about it.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Outcome of one privilege request.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Grant {
    /// The configuration did not ask for it.
    NotRequested,
    /// The OS granted it.
    Granted,
    /// The OS refused it; the loop runs without it.
    Refused {
        /// The OS error number.
        errno: i32,
        /// The OS error text.
        error: String,
        /// What the user can do to get it granted.
        hint: String,
    },
}

impl Grant {
    /// Whether the request was made and refused.
    pub fn is_refused(&self) -> bool {
        matches!(self, Grant::Refused { .. })
    }

    pub(crate) fn refused(errno: i32, hint: String) -> Grant {
        Grant::Refused {
            errno,
            error: std::io::Error::from_raw_os_error(errno).to_string(),
            hint,
        }
    }
}

/// What the loop thread asked the OS for and got.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RealtimeReport {
    /// The requested SCHED_FIFO priority (1..=99), if any.
    pub priority: Option<i32>,
    /// SCHED_FIFO for the calling thread.
    pub fifo: Grant,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: note this locks the whole process's memory.
    pub memory_lock: Grant,
    /// The CPU the thread was asked to be pinned to, if any.
    pub cpu: Option<usize>,
    /// Pinning the calling thread to `cpu`.
    pub cpu_pinning: Grant,
    /// A 1 ns timer slack ([`minimal_timer_slack`]).
    pub timer_slack: Grant,
}

impl RealtimeReport {
    /// A report for a thread that asked for nothing.
    pub fn not_requested() -> RealtimeReport {
        RealtimeReport {
            priority: None,
            fifo: Grant::NotRequested,
            memory_lock: Grant::NotRequested,
            cpu: None,
            cpu_pinning: Grant::NotRequested,
            timer_slack: Grant::NotRequested,
        }
    }

    /// Whether any request was refused.
    pub fn any_refused(&self) -> bool {
        self.fifo.is_refused()
            || self.memory_lock.is_refused()
            || self.cpu_pinning.is_refused()
            || self.timer_slack.is_refused()
    }
}

impl fmt::Display for RealtimeReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let item = |f: &mut fmt::Formatter<'_>, what: &str, g: &Grant| match g {
            Grant::NotRequested => write!(f, "{what}: not requested"),
            Grant::Granted => write!(f, "{what}: granted"),
            Grant::Refused { error, hint, .. } => write!(f, "{what}: REFUSED ({error}); {hint}"),
        };
        match self.priority {
            Some(p) => item(f, &format!("SCHED_FIFO priority {p}"), &self.fifo)?,
            None => item(f, "SCHED_FIFO", &self.fifo)?,
        }
        f.write_str("; ")?;
        item(f, "memory lock", &self.memory_lock)?;
        f.write_str("; ")?;
        match self.cpu {
            Some(c) => item(f, &format!("pin to CPU {c}"), &self.cpu_pinning)?,
            None => item(f, "CPU pinning", &self.cpu_pinning)?,
        }
        f.write_str("; ")?;
        item(f, "1 ns timer slack", &self.timer_slack)
    }
}

/// Put the calling thread under SCHED_FIFO at `priority` (1..=99) and, if `lock_memory`, lock
/// the process's current and future memory so that page faults cannot stall the loop. Never
/// fails: refusals are in the report. Call it from the thread to make real-time.
pub fn request_realtime(priority: i32, lock_memory: bool) -> RealtimeReport {
    RealtimeReport {
        priority: Some(priority),
        fifo: set_fifo(priority),
        memory_lock: if lock_memory {
            lock_all_memory()
        } else {
            Grant::NotRequested
        },
        cpu: None,
        cpu_pinning: Grant::NotRequested,
        timer_slack: Grant::NotRequested,
    }
}

/// SCHED_FIFO at `priority` for the calling thread.
pub fn set_fifo(priority: i32) -> Grant {
    // SAFETY: plain queries of constants.
    let (min, max) = unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    };
    if priority < min || priority > max {
        return Grant::refused(
            libc::EINVAL,
            format!("the SCHED_FIFO priority must be in {min}..={max} (got {priority})"),
        );
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pthread_self is always a valid thread.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    match rc {
        0 => Grant::Granted,
        libc::EPERM => Grant::refused(
            rc,
            format!(
                "SCHED_FIFO needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority}: run as \
                 root, or `setcap cap_sys_nice+ep <binary>`, or add `<user> - rtprio 99` to \
                 /etc/security/limits.conf and log in again; in a container add \
                 --cap-add=SYS_NICE (and a nonzero cpu.rt_runtime_us under cgroup v1)"
            ),
        ),
        _ => Grant::refused(rc, "check the priority and the kernel's RT support".into()),
    }
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)` for the whole process. Refused, without trying,
/// under a finite `RLIMIT_MEMLOCK` without `CAP_IPC_LOCK`: `MCL_FUTURE` would make every
/// allocation past the limit fail, and a failed allocation aborts the process mid-run.
pub fn lock_all_memory() -> Grant {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the rlimit it is given.
    let got = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) } == 0;
    if got && !future_locks_safe(limit.rlim_cur, has_cap_ipc_lock) {
        return Grant::refused(
            libc::ENOMEM,
            format!(
                "RLIMIT_MEMLOCK is {} bytes, and without CAP_IPC_LOCK locking future \
                 allocations would make each one past it fail (aborting the process): \
                 memory left unlocked; `ulimit -l unlimited`, or `<user> - memlock unlimited` \
                 in /etc/security/limits.conf, to lock it",
                limit.rlim_cur
            ),
        );
    }
    // SAFETY: mlockall takes only flags.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        return Grant::Granted;
    }
    let errno = std::io::Error::last_os_error().raw_os_error().unwrap_or(0);
    Grant::refused(
        errno,
        "locking memory needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK: run as root, or \
         `ulimit -l unlimited`, or add `<user> - memlock unlimited` to \
         /etc/security/limits.conf; in docker use --cap-add=IPC_LOCK --ulimit memlock=-1"
            .into(),
    )
}

/// Whether locking future allocations cannot make them fail: no limit (`RLIM_INFINITY`),
/// or `CAP_IPC_LOCK` (asked only under a limit), which lifts it.
fn future_locks_safe(limit: libc::rlim_t, cap_ipc_lock: impl FnOnce() -> bool) -> bool {
    limit == libc::RLIM_INFINITY || cap_ipc_lock()
}

/// Whether the process holds `CAP_IPC_LOCK` (bit 14 of `CapEff` in `/proc/self/status`),
/// which lifts `RLIMIT_MEMLOCK`.
fn has_cap_ipc_lock() -> bool {
    const CAP_IPC_LOCK: u32 = 14;
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|status| {
            let hex = status.lines().find_map(|l| l.strip_prefix("CapEff:"))?;
            u64::from_str_radix(hex.trim(), 16).ok()
        })
        .is_some_and(|caps| caps & (1 << CAP_IPC_LOCK) != 0)
}

/// Timer slack of the calling thread set to 1 ns (`prctl(PR_SET_TIMERSLACK)`). Linux lets
/// a `SCHED_OTHER` thread's timers fire up to its slack late (50 us by default) to batch
/// wake-ups; a loop that sleeps to absolute deadlines wants none. (`SCHED_FIFO` threads get
/// no slack anyway; this matters when real-time priority is refused or not asked for.)
pub fn minimal_timer_slack() -> Grant {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument; the rest are ignored.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) } == 0 {
        return Grant::Granted;
    }
    let errno = std::io::Error::last_os_error().raw_os_error().unwrap_or(0);
    Grant::refused(errno, "the kernel refused PR_SET_TIMERSLACK".into())
}

/// A PM QoS request that keeps every CPU out of idle states slower to leave than
/// `max_us` microseconds, held while this value lives (the kernel drops the request when
/// the file is closed, also when the process dies).
///
/// Why: an idle CPU that halts must be woken when the loop's timer fires, and on a VM a
/// halted vCPU is woken by the host, which takes tens to hundreds of microseconds (the
/// dominant wake-up lateness of an idle 2-vCPU VM; BENCHMARKS.md "On-time loops"). With
/// `max_us = 0` the kernel's cpuidle governor picks only the polling state, so a timer or
/// an incoming packet runs at once. The cost: idle CPUs poll instead of halting, i.e. the
/// machine's cores stay busy (for the host) while a loop runs. Several processes may hold
/// requests; the kernel applies the smallest.
#[derive(Debug)]
pub struct CpuLatencyHold {
    /// The open `/dev/cpu_dma_latency` carrying the request; `None` when refused.
    _file: Option<std::fs::File>,
    /// The requested bound, us.
    pub max_us: u32,
    /// Whether the request was granted.
    pub grant: Grant,
}

/// The PM QoS device (`Documentation/power/pm_qos_interface.rst`).
const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

impl CpuLatencyHold {
    /// Opens `/dev/cpu_dma_latency` and writes `max_us` (a 32-bit integer). Never fails:
    /// a refusal (not root, no such device) is in [`CpuLatencyHold::grant`].
    pub fn request(max_us: u32) -> CpuLatencyHold {
        use std::io::Write;
        let attempt = std::fs::OpenOptions::new()
            .write(true)
            .open(CPU_DMA_LATENCY)
            .and_then(|mut f| f.write_all(&(max_us as i32).to_ne_bytes()).map(|()| f));
        match attempt {
            Ok(f) => CpuLatencyHold {
                _file: Some(f),
                max_us,
                grant: Grant::Granted,
            },
            Err(e) => CpuLatencyHold {
                _file: None,
                max_us,
                grant: Grant::refused(
                    e.raw_os_error().unwrap_or(0),
                    format!(
                        "writing {CPU_DMA_LATENCY} needs root (the device is mode 0600) and a \
                         kernel with PM QoS; without it idle CPUs may halt and wake the loop \
                         late, most of all on a VM (--cpu-latency-us off silences this)"
                    ),
                ),
            },
        }
    }
}

/// Restrict the calling thread to CPU `cpu` (0-based), so that the loop does not migrate.
pub fn pin_current_thread(cpu: usize) -> Grant {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Grant::refused(
            libc::EINVAL,
            format!(
                "CPU {cpu} is beyond the largest CPU number {}",
                libc::CPU_SETSIZE - 1
            ),
        );
    }
    // SAFETY: cpu_set_t is plain data, zero is the empty set; `cpu` is in range (checked).
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        return Grant::Granted;
    }
    let errno = std::io::Error::last_os_error().raw_os_error().unwrap_or(0);
    Grant::refused(
        errno,
        format!(
            "CPU {cpu} must exist and be in the process's allowed set (see `taskset -p $$`, \
             `nproc`, the container's cpuset)"
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Memory is locked for the future only where no allocation can fail for it.
    #[test]
    fn future_locking_needs_no_limit_or_the_capability() {
        assert!(future_locks_safe(libc::RLIM_INFINITY, || panic!(
            "not asked"
        )));
        assert!(future_locks_safe(8 << 20, || true));
        assert!(!future_locks_safe(8 << 20, || false));
        // The capability is read without failing (whatever this machine grants).
        let _ = has_cap_ipc_lock();
    }

    #[test]
    fn a_report_is_produced_whether_or_not_privileges_are_granted() {
        // Run in a scratch thread so that the test runner's threads keep their policy.
        let report = std::thread::spawn(|| request_realtime(10, false))
            .join()
            .expect("request_realtime panicked");
        assert_eq!(report.priority, Some(10));
        assert_eq!(report.memory_lock, Grant::NotRequested);
        match &report.fifo {
            Grant::Granted => {}
            Grant::Refused { error, hint, .. } => {
                assert!(!error.is_empty() && !hint.is_empty())
            }
            Grant::NotRequested => panic!("FIFO was requested"),
        }
        let text = report.to_string();
        assert!(text.contains("SCHED_FIFO priority 10"), "{text}");
    }

    #[test]
    fn bad_values_are_refused_with_a_reason() {
        let fifo = std::thread::spawn(|| set_fifo(1000)).join().unwrap();
        match fifo {
            Grant::Refused { errno, hint, .. } => {
                assert_eq!(errno, libc::EINVAL);
                assert!(hint.contains("1000"), "{hint}");
            }
            other => panic!("priority 1000 accepted: {other:?}"),
        }
        let pin = std::thread::spawn(|| pin_current_thread(1 << 20))
            .join()
            .unwrap();
        assert!(pin.is_refused());
        let report = RealtimeReport {
            cpu_pinning: pin,
            ..RealtimeReport::not_requested()
        };
        assert!(report.any_refused());
        assert!(report.to_string().contains("REFUSED"));
    }
}
