//! SIGINT/SIGTERM end a process cleanly: the handler only sets a flag that the loop
//! checks at every tick and the waiting phases poll. A second signal while the first is
//! being handled ends the process at once (exit status 128 + signal number), for a user
//! who does not want to wait: its MCAP file then lacks its summary section (readers that
//! recover chunks still get what was written).

use crate::transport::TransportError;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A flag raised by SIGINT or SIGTERM.
#[derive(Clone)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// Installs the handlers (async-signal-safe: they only store to the flag, or exit on
    /// the second signal). With `ignore_sigterm` (a test hook) SIGTERM is ignored instead.
    pub fn install(ignore_sigterm: bool) -> std::io::Result<StopFlag> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [SIGINT, SIGTERM] {
            if sig == SIGTERM && ignore_sigterm {
                // SAFETY: setting a signal's disposition to SIG_IGN installs no handler code.
                unsafe { libc::signal(SIGTERM, libc::SIG_IGN) };
                continue;
            }
            // Registered first, so that it sees the flag as the previous signal left it.
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&flag))?;
            signal_hook::flag::register(sig, Arc::clone(&flag))?;
        }
        Ok(StopFlag(flag))
    }

    /// True once a stop was asked for.
    #[inline]
    pub fn raised(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Runs a bounded transport wait in slices of at most 200 ms until it succeeds, `timeout`
/// has passed (the last error is returned, naming the whole timeout) or a stop was asked
/// for (`Ok(None)`), so that a process still waiting for its neighbours or its start ends
/// promptly on SIGINT/SIGTERM.
pub fn wait_unless_stopped<T>(
    stop: &StopFlag,
    timeout: std::time::Duration,
    mut attempt: impl FnMut(std::time::Duration) -> Result<T, TransportError>,
) -> Result<Option<T>, TransportError> {
    let slice = std::time::Duration::from_millis(200);
    let deadline = std::time::Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        match attempt(left.min(slice)) {
            Ok(v) => return Ok(Some(v)),
            Err(_) if stop.raised() => return Ok(None),
            Err(mut e) if left <= slice => {
                if let TransportError::MissingNodes { timeout: t, .. }
                | TransportError::NoStart { timeout: t, .. } = &mut e
                {
                    *t = timeout;
                }
                return Err(e);
            }
            Err(_) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A start that never comes: the last slice's error, naming the whole timeout.
    #[test]
    fn a_wait_in_slices_names_the_whole_timeout() {
        let stop = StopFlag(Arc::new(AtomicBool::new(false)));
        let mut attempts = 0u64;
        let timeout = Duration::from_millis(500);
        let e = wait_unless_stopped(&stop, timeout, |slice| -> Result<(), _> {
            attempts += 1;
            std::thread::sleep(slice);
            Err(TransportError::NoStart {
                scenario: "s".into(),
                timeout: slice,
                ignored: 2,
                last: String::new(),
            })
        })
        .unwrap_err();
        assert!(attempts >= 2, "{attempts} slices");
        match e {
            TransportError::NoStart {
                ignored,
                timeout: t,
                ..
            } => assert_eq!((ignored, t), (2, timeout)),
            other => panic!("{other}"),
        }
    }
}
