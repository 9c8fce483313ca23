//! The loop's clock: `CLOCK_MONOTONIC` in nanoseconds (read through the vDSO, no system call),
//! absolute sleeps on it, and the conversion from the wall-clock start instant that the leader
//! announces to a local monotonic deadline.

/// Nanoseconds in one second.
const NS_PER_S: u64 = 1_000_000_000;

fn now_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec. clock_gettime cannot fail for these clock ids
    // on Linux; if it did, `ts` stays zero.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * NS_PER_S + ts.tv_nsec as u64
}

/// Current `CLOCK_MONOTONIC` time in ns (time since boot, never jumps).
pub fn monotonic_now_ns() -> u64 {
    now_ns(libc::CLOCK_MONOTONIC)
}

/// Current `CLOCK_REALTIME` time in ns since the UNIX epoch (wall clock; may jump).
pub fn unix_now_ns() -> u64 {
    now_ns(libc::CLOCK_REALTIME)
}

/// The `CLOCK_MONOTONIC` ns value at which this machine's wall clock will read `unix_ns`
/// (ns since the UNIX epoch), using the current offset between the two clocks. All processes
/// of an experiment start their loop on an announced wall-clock instant; each converts it once
/// with this function so that later wall-clock steps cannot move its deadlines. Saturates at 0
/// for instants before boot.
pub fn monotonic_from_unix_ns(unix_ns: u64) -> u64 {
    // Bracket the monotonic read between two wall-clock reads and use their midpoint, so a
    // preemption between reads shifts the offset by at most half the gap.
    let real_before = unix_now_ns();
    let mono = monotonic_now_ns();
    let real_after = unix_now_ns();
    let real = (i128::from(real_before) + i128::from(real_after)) / 2;
    let deadline = i128::from(unix_ns) - real + i128::from(mono);
    deadline.clamp(0, i128::from(u64::MAX)) as u64
}

/// Sleep until `CLOCK_MONOTONIC` reaches `deadline_ns` (`clock_nanosleep` with
/// `TIMER_ABSTIME`, restarted after signals). Returns at once if the deadline has passed.
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / NS_PER_S) as libc::time_t,
        tv_nsec: (deadline_ns % NS_PER_S) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            // 0, or EINVAL for an unrepresentable deadline: nothing left to wait for.
            return;
        }
    }
}

/// Busy-wait until `CLOCK_MONOTONIC` reaches `deadline_ns`, burning the core for the lowest
/// wake-up latency.
pub fn spin_until(deadline_ns: u64) {
    while monotonic_now_ns() < deadline_ns {
        std::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_advances_and_sleep_until_reaches_the_deadline() {
        let t0 = monotonic_now_ns();
        let deadline = t0 + 2_000_000;
        sleep_until(deadline);
        assert!(monotonic_now_ns() >= deadline);
        let deadline = monotonic_now_ns() + 100_000;
        spin_until(deadline);
        assert!(monotonic_now_ns() >= deadline);
    }

    #[test]
    fn unix_instant_maps_to_a_monotonic_deadline_with_the_same_distance_from_now() {
        // An hour ahead, so that "in the future" holds even if this thread is preempted for
        // a long time between the reads (short of an hour, or a step of the wall clock).
        let ahead = 3600 * NS_PER_S;
        let deadline = monotonic_from_unix_ns(unix_now_ns() + ahead);
        let now = monotonic_now_ns();
        // The converted deadline lies in the future and no further than the hour we asked for.
        assert!(deadline > now && deadline <= now + ahead);
        assert_eq!(monotonic_from_unix_ns(0), 0);
    }
}
