//! What the `agent` and `leader` processes share around their loop: the command line,
//! opening the transport and the recorder, stopping on signals, and the end-of-run
//! report that `coop launch` collects.

pub mod args;
pub mod faults;
pub mod lifecycle;
pub mod report;
pub mod signals;
pub mod tx_log;

pub use args::ProcessArgs;
pub use lifecycle::{Process, StateOut, StateTx};
pub use report::{EdgeReport, Ended, ProcessReport};

/// Process logs on stderr, filtered by `RUST_LOG` (default `info`).
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
}
