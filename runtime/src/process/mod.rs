//! What the `agent` and `leader` processes share around their loop: the command line,
//! opening the transport and the recorder, stopping on signals, and the end-of-run
//! report that `coop launch` collects.

pub mod args;
pub mod faults;
pub mod lifecycle;
pub mod live;
pub mod report;
pub mod signals;
pub mod tx_log;

pub use args::ProcessArgs;
pub use lifecycle::{Process, StateOut, StateTx};
pub use report::{EdgeReport, Ended, ProcessReport};

/// Exit status of an agent whose state diverged (NaN, infinite or beyond
/// [`common::node::follower::DIVERGED_BEYOND`]) (its report says where and
/// when, `ended: diverged`): the run reached no result, as `coop sim` exits 1 on one, but
/// the process itself ended as designed, so `coop launch` neither restarts it nor stops
/// the others for it, and reports the divergence at the end.
pub const EXIT_DIVERGED: u8 = 3;

/// What a process logs when `RUST_LOG` is not set: coop's own crates at `info`, every
/// dependency (Zenoh's session and link chatter among them) at `warn`.
pub const DEFAULT_LOG_FILTER: &str =
    "warn,agent=info,leader=info,coop=info,runtime=info,common=info,netem=info";

/// Process logs on stderr, filtered by `RUST_LOG` (default [`DEFAULT_LOG_FILTER`]), in
/// colour only on a terminal and without `NO_COLOR` set (a launcher's pipe or a file gets
/// plain text).
pub fn init_logging() {
    use std::io::IsTerminal;
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| DEFAULT_LOG_FILTER.into()),
        )
        .init();
}
