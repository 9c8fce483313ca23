//! Opening the Zenoh session of a coop process.
//!
//! The embedded default needs nothing installed: a Zenoh *peer* with multicast scouting off
//! (so that nothing leaks onto the LAN and parallel test runs do not find each other), that
//! listens on the given endpoints and connects to the given ones. With multicast scouting off
//! Zenoh peers do not relay for other peers, so every process must both listen (a
//! `tcp/127.0.0.1:0` listener is enough) and connect to at least one known peer; gossip then
//! tells each peer the others' listeners and they connect directly. The launcher therefore
//! gives the leader a fixed listen endpoint and every agent `connect = [that endpoint]`.
//!
//! Anything else (a router, TLS, several machines) is a standard Zenoh JSON5 file, used as is.

use std::path::PathBuf;
use std::str::FromStr;

use zenoh::{Session, Wait};

use super::TransportError;

/// Listen endpoint of an embedded process that has not been given one: loopback, any port.
pub const EPHEMERAL_LISTEN: &str = "tcp/127.0.0.1:0";

/// Retry period of an embedded peer's connections to its `connect` endpoints, first and
/// largest, ms. Zenoh's defaults (1 s, 4 s) would make an agent started just before the
/// leader wait a second; connecting on loopback costs nothing, so retry faster.
const CONNECT_RETRY_MS: (u32, u32) = (100, 1000);

/// Batches in the real-time lane's transmission queue of each link (Zenoh's default is 2,
/// its largest 16). State is put `express`, and an express message takes a batch of its
/// own, so with 2 a sender whose Zenoh transmit task runs 2 ms late drops a sample (the
/// `Drop` congestion control of state puts; the receivers count it as missed). The
/// README's main job for 20 s beside two busy loops, two runs each: 16 and 73 samples
/// missed with 2 batches, none with 16 (and 20 of 320 000 in one of three idle 40 s runs
/// with 2). 16 rides out a 16 ms stall of one sender's link (a router's link toward a
/// node that hears k senders, 16/k ms), and bounds what a cut link's queue holds to 16
/// samples; the processes' resident size stayed 68 to 78 MB. Only in the configs coop
/// makes: a `--zenoh-config` file is used as given, with a warning when its queue is
/// shorter.
const REAL_TIME_QUEUE_BATCHES: u32 = 16;

/// The Zenoh config key of that queue's length, batches.
const REAL_TIME_QUEUE_KEY: &str = "transport/link/tx/queue/size/real_time";

/// How a process joins the Zenoh network.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TransportConfig {
    /// Embedded peer, multicast scouting off, gossip on.
    Embedded {
        /// Endpoints to listen on (e.g. `tcp/127.0.0.1:7447`); empty means
        /// [`EPHEMERAL_LISTEN`].
        listen: Vec<String>,
        /// Endpoints of peers to connect to (retried in the background until they answer).
        connect: Vec<String>,
    },
    /// A Zenoh JSON5 configuration file (`--zenoh-config`), loaded with
    /// `zenoh::Config::from_file` and used unchanged.
    File(PathBuf),
    /// A Zenoh *router* (`coop router`) listening on `listen`, multicast scouting off:
    /// processes on other hosts connect to it and it routes between them.
    Router {
        /// Endpoints to listen on (e.g. `tcp/0.0.0.0:7447`).
        listen: Vec<String>,
    },
}

/// The Zenoh configuration `cfg` stands for.
pub fn zenoh_config(cfg: &TransportConfig) -> Result<zenoh::Config, TransportError> {
    match cfg {
        TransportConfig::File(path) => {
            let c = zenoh::Config::from_file(path).map_err(|e| TransportError::ConfigFile {
                path: path.clone(),
                reason: e.to_string(),
            })?;
            if let Some(advice) = real_time_queue_advice(&c) {
                tracing::warn!("{}: {advice}", path.display());
            }
            Ok(c)
        }
        TransportConfig::Router { listen } => {
            let mut c = zenoh::Config::default();
            set(&mut c, "mode", "\"router\"")?;
            set(&mut c, "scouting/multicast/enabled", "false")?;
            set_real_time_queue(&mut c)?;
            set(
                &mut c,
                "listen/endpoints",
                &endpoint_list("listen", listen)?,
            )?;
            Ok(c)
        }
        TransportConfig::Embedded { listen, connect } => {
            let listen = if listen.is_empty() {
                vec![EPHEMERAL_LISTEN.to_owned()]
            } else {
                listen.clone()
            };
            let mut c = zenoh::Config::default();
            set(&mut c, "mode", "\"peer\"")?;
            set(&mut c, "scouting/multicast/enabled", "false")?;
            set(&mut c, "scouting/gossip/enabled", "true")?;
            set_real_time_queue(&mut c)?;
            set(
                &mut c,
                "listen/endpoints",
                &endpoint_list("listen", &listen)?,
            )?;
            set(
                &mut c,
                "connect/endpoints",
                &endpoint_list("connect", connect)?,
            )?;
            set(
                &mut c,
                "connect/retry",
                &format!(
                    "{{ period_init_ms: {}, period_max_ms: {}, period_increase_factor: 2 }}",
                    CONNECT_RETRY_MS.0, CONNECT_RETRY_MS.1
                ),
            )?;
            Ok(c)
        }
    }
}

/// Opens the session described by `cfg`. Blocks until Zenoh's listeners are bound and its
/// first connections are attempted; unreachable `connect` peers are retried in the background.
pub fn open(cfg: &TransportConfig) -> Result<Session, TransportError> {
    let config = zenoh_config(cfg)?;
    zenoh::open(config)
        .wait()
        .map_err(|e| TransportError::zenoh(format!("open session ({})", describe(cfg)), e))
}

/// A free TCP port on loopback as a Zenoh endpoint (`tcp/127.0.0.1:<port>`), for a launcher
/// or test that must tell several processes where the first one listens. The port is free
/// when this returns; another program could take it before Zenoh binds it, in which case
/// [`open`] fails with "address in use" rather than connecting somewhere unexpected.
pub fn free_loopback_endpoint() -> Result<String, TransportError> {
    let probe = std::net::TcpListener::bind("127.0.0.1:0").map_err(|e| TransportError::Config {
        field: "listen",
        value: "tcp/127.0.0.1:0".into(),
        reason: format!("cannot find a free loopback port: {e}"),
    })?;
    let port = probe
        .local_addr()
        .map_err(|e| TransportError::Config {
            field: "listen",
            value: "tcp/127.0.0.1:0".into(),
            reason: format!("cannot read the probe port: {e}"),
        })?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// One-line description of `cfg` for error messages.
fn describe(cfg: &TransportConfig) -> String {
    match cfg {
        TransportConfig::Router { listen } => format!("router, listen {listen:?}"),
        TransportConfig::Embedded { listen, connect } => {
            format!("embedded peer, listen {listen:?}, connect {connect:?}")
        }
        TransportConfig::File(p) => format!("config file {}", p.display()),
    }
}

/// JSON list of endpoints, each checked by Zenoh's endpoint parser.
fn endpoint_list(field: &'static str, endpoints: &[String]) -> Result<String, TransportError> {
    for e in endpoints {
        zenoh::config::EndPoint::from_str(e).map_err(|err| TransportError::Config {
            field,
            value: e.clone(),
            reason: format!("not a Zenoh endpoint (e.g. tcp/127.0.0.1:7447): {err}"),
        })?;
    }
    Ok(serde_json::Value::from(endpoints.to_vec()).to_string())
}

/// The real-time lane's queue at [`REAL_TIME_QUEUE_BATCHES`].
fn set_real_time_queue(c: &mut zenoh::Config) -> Result<(), TransportError> {
    set(c, REAL_TIME_QUEUE_KEY, &REAL_TIME_QUEUE_BATCHES.to_string())
}

/// What to add to a user's config (`--zenoh-config`, used as given) whose real-time queue
/// is shorter than [`REAL_TIME_QUEUE_BATCHES`], so that the user hears why state samples
/// may go missing on a short stall, and how to prevent it; `None` when it is long enough.
fn real_time_queue_advice(c: &zenoh::Config) -> Option<String> {
    let batches: u32 = c
        .get_json(REAL_TIME_QUEUE_KEY)
        .ok()
        .and_then(|v| v.parse().ok())?;
    (batches < REAL_TIME_QUEUE_BATCHES).then(|| {
        format!(
            "{REAL_TIME_QUEUE_KEY} is {batches} batches: a link whose transmit task falls \
             {batches} state samples behind (at 1 kHz, {batches} ms) drops the next ones \
             (receivers count them as missed); coop's own configs use \
             {REAL_TIME_QUEUE_BATCHES}: add transport: {{ link: {{ tx: {{ queue: {{ size: \
             {{ real_time: {REAL_TIME_QUEUE_BATCHES} }} }} }} }} }}"
        )
    })
}

/// Sets one key of a Zenoh config from JSON5 text.
fn set(c: &mut zenoh::Config, key: &'static str, json5: &str) -> Result<(), TransportError> {
    c.insert_json5(key, json5)
        .map_err(|e| TransportError::Config {
            field: key,
            value: json5.to_owned(),
            reason: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_config_is_a_loopback_peer_without_multicast() {
        let c = zenoh_config(&TransportConfig::Embedded {
            listen: vec![],
            connect: vec!["tcp/127.0.0.1:7447".into()],
        })
        .unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(
            c.get_json(REAL_TIME_QUEUE_KEY).unwrap(),
            REAL_TIME_QUEUE_BATCHES.to_string()
        );
        assert!(c
            .get_json("listen/endpoints")
            .unwrap()
            .contains("tcp/127.0.0.1:0"));
        assert!(c
            .get_json("connect/endpoints")
            .unwrap()
            .contains("tcp/127.0.0.1:7447"));
    }

    #[test]
    fn bad_endpoint_is_an_error_naming_field_and_value() {
        let e = zenoh_config(&TransportConfig::Embedded {
            listen: vec![],
            connect: vec!["127.0.0.1:7447".into()],
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("connect") && e.contains("127.0.0.1:7447"), "{e}");
    }

    #[test]
    fn a_user_config_with_a_short_real_time_queue_gets_the_line_to_add() {
        let dir = std::env::temp_dir().join(format!("coop-session-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let load = |name: &str, text: &str| {
            let path = dir.join(name);
            std::fs::write(&path, text).unwrap();
            zenoh_config(&TransportConfig::File(path)).unwrap()
        };
        // Zenoh's default (2 batches): the advice names the value and the line.
        let stock = load("stock.json5", "{ mode: \"client\" }");
        let advice = real_time_queue_advice(&stock).expect("2 batches is short");
        assert!(advice.contains("is 2 batches"), "{advice}");
        assert!(advice.contains("real_time: 16"), "{advice}");
        let deep = load(
            "deep.json5",
            "{ transport: { link: { tx: { queue: { size: { real_time: 16 } } } } } }",
        );
        assert_eq!(real_time_queue_advice(&deep), None);
        // Used as given either way.
        assert_eq!(stock.get_json(REAL_TIME_QUEUE_KEY).unwrap(), "2");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_config_file_is_an_error_naming_the_file() {
        let e = zenoh_config(&TransportConfig::File("/nonexistent/zenoh.json5".into()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/zenoh.json5"), "{e}");
    }
}
