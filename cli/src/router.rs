//! `coop router`: a Zenoh router from the zenoh crate, so that processes on several hosts
//! (or network namespaces) can meet without a separate Zenoh install. Every `agent` and
//! `leader` connects to it (`--connect tcp/<router host>:7447`, or a Zenoh JSON5 file with
//! `--zenoh-config`) and it routes their traffic. It runs until SIGINT or SIGTERM.

use runtime::transport::session::{self, TransportConfig};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Arguments of `coop router`.
#[derive(clap::Args)]
pub struct RouterArgs {
    /// Endpoint(s) to listen on.
    #[arg(long, value_name = "ENDPOINT", default_value = "tcp/0.0.0.0:7447")]
    listen: Vec<String>,
    /// A Zenoh JSON5 configuration instead (its `mode` should be `router`), used unchanged.
    #[arg(long, value_name = "FILE", conflicts_with = "listen")]
    zenoh_config: Option<PathBuf>,
}

/// Runs the command.
pub fn run(args: RouterArgs) -> ExitCode {
    // Zenoh's own log (refused links and access-control denials among it), RUST_LOG-filtered.
    runtime::process::init_logging();
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(sig, Arc::clone(&stop)) {
            eprintln!("coop router: cannot install signal handlers: {e}");
            return ExitCode::FAILURE;
        }
    }
    let cfg = match args.zenoh_config {
        Some(path) => TransportConfig::File(path),
        None => TransportConfig::Router {
            listen: args.listen.clone(),
        },
    };
    let listening = match session::zenoh_config(&cfg) {
        Ok(c) => c.get_json("listen/endpoints").unwrap_or_default(),
        Err(e) => {
            eprintln!("coop router: {e}");
            return ExitCode::from(crate::EXIT_BAD_INPUT);
        }
    };
    let session = match session::open(&cfg) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("coop router: {e}");
            return ExitCode::from(crate::EXIT_BAD_INPUT);
        }
    };
    println!(
        "coop router: Zenoh router {} listening on {listening}",
        session.zid()
    );
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
    }
    drop(session);
    println!("coop router: stopped");
    ExitCode::SUCCESS
}
