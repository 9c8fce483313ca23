//! Foxglove live (`coop launch --foxglove`, `coop top --foxglove`): a Foxglove WebSocket
//! server (the `foxglove` crate) fed by a passive Zenoh observer, so that the Foxglove app
//! plots an experiment while it runs: connect to `ws://localhost:8765`, load
//! `docs/foxglove/ch5_manipulators.layout.json`.
//!
//! Channels, named and typed as in the MCAP files so that one layout serves both:
//!
//! | topic | encoding, schema | what, how often |
//! |---|---|---|
//! | `coop/<scenario>/<node>/state` | `cdr`, `coop_msgs/msg/NodeState` (ros2msg) | every node's published state, at most [`STATE_RATE_HZ`] per node |
//! | `coop/<scenario>/<node>/control` | `cdr`, `coop_msgs/msg/ControlStep` (ros2msg) | each agent's latest control step (u, e, r, tracking error, NN norms, state), 20 Hz |
//! | `coop/<scenario>/<node>/stats` | `json`, [`LIVE_STATS_SCHEMA`] | each process's live loop statistics, 1 Hz |
//!
//! The observer is passive: its session subscribes and publishes nothing into the agents'
//! key space. Payloads are validated before they are forwarded (a foreign or malformed one
//! is counted, not forwarded); states beyond the rate are skipped on purpose (a plot needs
//! no more), and the count of both is printed when the bridge stops.

use anyhow::Context;
use common::scenario::Scenario;
use common::wire::NodeState;
use foxglove::{ChannelBuilder, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use runtime::process::live::LiveStats;
use runtime::record::ControlStep;
use runtime::transport::keys;
use runtime::transport::session::{self, TransportConfig};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;
use zenoh::Wait;

/// Where the server listens by default (the Foxglove app's default connection).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// States forwarded per node and second, at most.
pub const STATE_RATE_HZ: u64 = 100;

/// JSON Schema of the `stats` channels ([`LiveStats`] as `serde_json` writes it), for
/// Foxglove's message-path completion; a test keeps it in step with the type.
pub const LIVE_STATS_SCHEMA: &str = r##"{
  "type": "object",
  "title": "coop LiveStats",
  "properties": {
    "node": { "type": "integer", "description": "node id, 0 = leader" },
    "t_s": { "type": "number", "description": "scenario time of the last tick, s" },
    "tracking_error": { "type": ["number", "null"], "description": "norm of x_i - o_i - x_0 (o_i the formation offset, 0 without)" },
    "sync_error": { "type": ["number", "null"], "description": "norm of e_i" },
    "control_effort": { "type": ["number", "null"], "description": "norm of u_i" },
    "queue_dropped": { "type": "integer", "description": "samples lost by the process's queues" },
    "edges": {
      "type": "array",
      "items": {
        "type": "object",
        "properties": {
          "source": { "type": "integer" },
          "age_ms": { "type": ["number", "null"], "description": "age of the latest sample used, ms" },
          "lost": { "type": "integer", "description": "dropped by netem, refused, or never arrived (sequence gaps)" }
        }
      }
    },
    "loop_stats": {
      "type": "object",
      "properties": {
        "taken_ns": { "type": "integer" },
        "ticks_run": { "type": "integer" },
        "overruns": { "type": "integer" },
        "skipped": { "type": "integer" },
        "last_index": { "type": "integer" },
        "lateness": { "$ref": "#/$defs/histogram" },
        "compute": { "$ref": "#/$defs/histogram" },
        "period_jitter": { "$ref": "#/$defs/histogram" },
        "allocations": { "type": ["integer", "null"], "description": "heap allocations of the loop thread since its first tick (0 by the real-time rule; null: not counted)" }
      }
    }
  },
  "$defs": {
    "histogram": {
      "type": "object",
      "properties": {
        "count": { "type": "integer" },
        "min_ns": { "type": "integer" },
        "p50_ns": { "type": "integer" },
        "p90_ns": { "type": "integer" },
        "p99_ns": { "type": "integer" },
        "max_ns": { "type": "integer" },
        "mean_ns": { "type": "number" }
      }
    }
  }
}"##;

/// What the bridge forwarded and refused so far.
#[derive(Default)]
struct Counts {
    forwarded: AtomicU64,
    /// States skipped to keep to [`STATE_RATE_HZ`].
    thinned: AtomicU64,
    /// Payloads that did not validate, or came from a node the scenario does not have.
    refused: AtomicU64,
}

/// A running bridge; [`FoxgloveLive::stop`] (or dropping it) leaves the network and stops
/// the server.
pub struct FoxgloveLive {
    server: Option<WebSocketServerHandle>,
    /// `ws://HOST:PORT` as bound.
    url: String,
    counts: Arc<Counts>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _session: zenoh::Session,
}

/// One kind of forwarded message: its key expression for every node, the keys' last
/// segment, its channels by node (named as each node's key), its check.
struct Feed {
    any: fn(&keys::Scenario) -> String,
    leaf: &'static str,
    channels: BTreeMap<u32, Arc<RawChannel>>,
    valid: fn(&[u8]) -> bool,
    /// Least time between two forwarded messages of one node, ns (0: every one).
    min_gap_ns: u64,
}

impl FoxgloveLive {
    /// Serves `scenario`'s live data on `addr` (`HOST:PORT`), observing the network `net`.
    pub fn start(
        addr: &str,
        net: &TransportConfig,
        scenario: &Scenario,
    ) -> anyhow::Result<FoxgloveLive> {
        let (host, port) = addr
            .rsplit_once(':')
            .and_then(|(h, p)| Some((h, p.parse::<u16>().ok()?)))
            .with_context(|| format!("--foxglove wants HOST:PORT, got {addr:?}"))?;
        let key = keys::Scenario::new(&scenario.spec.name)?;
        let n = scenario.spec.graph.nodes as u32;
        let ros2 = |name: &str, text: String| Schema::new(name, "ros2msg", text.into_bytes());
        // The channel of node i is named as its Zenoh key and its MCAP topic are.
        let channels = |nodes: std::ops::RangeInclusive<u32>,
                        topic: fn(&keys::Scenario, u32) -> String,
                        enc: &str,
                        schema: Schema| {
            nodes
                .map(|i| {
                    let topic = topic(&key, i);
                    ChannelBuilder::new(topic.clone())
                        .message_encoding(enc)
                        .schema(schema.clone())
                        .build_raw()
                        .map(|c| (i, c))
                        .with_context(|| format!("Foxglove channel {topic}"))
                })
                .collect::<anyhow::Result<BTreeMap<_, _>>>()
        };
        let feeds = [
            Feed {
                any: keys::state_any,
                leaf: "state",
                channels: channels(
                    0..=n,
                    keys::state,
                    "cdr",
                    ros2(NodeState::SCHEMA_NAME, NodeState::schema()),
                )?,
                valid: |b| NodeState::decode_sample(b).is_ok(),
                min_gap_ns: 1_000_000_000 / STATE_RATE_HZ,
            },
            Feed {
                any: keys::control_any,
                leaf: "control",
                channels: channels(
                    1..=n,
                    keys::control,
                    "cdr",
                    ros2(ControlStep::SCHEMA_NAME, ControlStep::SCHEMA.to_owned()),
                )?,
                valid: |b| ControlStep::decode(b).is_ok(),
                min_gap_ns: 0,
            },
            Feed {
                any: keys::stats_any,
                leaf: "stats",
                channels: channels(
                    0..=n,
                    keys::stats,
                    "json",
                    Schema::new("coop.LiveStats", "jsonschema", LIVE_STATS_SCHEMA.as_bytes()),
                )?,
                valid: |b| serde_json::from_slice::<LiveStats>(b).is_ok(),
                min_gap_ns: 0,
            },
        ];
        let server = WebSocketServer::new()
            .name(format!("coop {}", scenario.spec.name))
            .bind(host, port)
            .start_blocking()
            .with_context(|| format!("cannot serve Foxglove on {addr}"))?;
        let session = session::open(net)?;
        let counts = Arc::new(Counts::default());
        let epoch = Instant::now();
        let mut subscribers = Vec::new();
        for feed in feeds {
            let expr = (feed.any)(&key);
            let (key, counts) = (key.clone(), Arc::clone(&counts));
            let last: BTreeMap<u32, AtomicU64> = feed
                .channels
                .keys()
                .map(|&i| (i, AtomicU64::new(0)))
                .collect();
            let sub = session
                .declare_subscriber(expr.clone())
                .callback(move |s| {
                    let node = keys::node_of(&key, s.key_expr().as_str(), feed.leaf);
                    let payload = s.payload().to_bytes();
                    let target = node.and_then(|i| Some((feed.channels.get(&i)?, &last[&i])));
                    let Some((channel, last)) = target.filter(|_| (feed.valid)(&payload)) else {
                        counts.refused.fetch_add(1, Ordering::Relaxed);
                        return;
                    };
                    if feed.min_gap_ns > 0 {
                        // Offset by one gap, so that the first message always passes.
                        let now = epoch.elapsed().as_nanos() as u64 + feed.min_gap_ns;
                        if now < last.load(Ordering::Relaxed) + feed.min_gap_ns {
                            counts.thinned.fetch_add(1, Ordering::Relaxed);
                            return;
                        }
                        last.store(now, Ordering::Relaxed);
                    }
                    channel.log(&payload);
                    counts.forwarded.fetch_add(1, Ordering::Relaxed);
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("subscribe to {expr}: {e}"))?;
            subscribers.push(sub);
        }
        Ok(FoxgloveLive {
            url: format!("ws://{host}:{}", server.port()),
            server: Some(server),
            counts,
            _subscribers: subscribers,
            _session: session,
        })
    }

    /// `ws://HOST:PORT`, where the server listens.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Stops the server and says what was forwarded, thinned and refused.
    pub fn stop(mut self, who: &str) {
        self.shutdown();
        let c = &self.counts;
        println!(
            "{who}: Foxglove live forwarded {} messages ({} states thinned to {STATE_RATE_HZ} \
             per node and second, {} refused as malformed or foreign)",
            c.forwarded.load(Ordering::Relaxed),
            c.thinned.load(Ordering::Relaxed),
            c.refused.load(Ordering::Relaxed)
        );
    }

    fn shutdown(&mut self) {
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
    }
}

impl Drop for FoxgloveLive {
    fn drop(&mut self) {
        self.shutdown();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every field `serde_json` writes for a [`LiveStats`] is in the schema, at every level.
    #[test]
    fn the_stats_schema_names_every_field() {
        let schema: serde_json::Value = serde_json::from_str(LIVE_STATS_SCHEMA).unwrap();
        let stats = serde_json::to_value(LiveStats::default()).unwrap();
        let top = &schema["properties"];
        let edge = serde_json::to_value(runtime::process::live::LiveEdge::default()).unwrap();
        for k in edge.as_object().unwrap().keys() {
            assert!(
                top["edges"]["items"]["properties"].get(k).is_some(),
                "edges[].{k}"
            );
        }
        for (k, v) in stats.as_object().unwrap() {
            assert!(top.get(k).is_some(), "{k} not in the schema");
            if let Some(inner) = v.as_object() {
                for (k2, v2) in inner {
                    assert!(top[k]["properties"].get(k2).is_some(), "{k}.{k2}");
                    if let Some(h) = v2.as_object() {
                        for k3 in h.keys() {
                            let defs = &schema["$defs"]["histogram"]["properties"];
                            assert!(defs.get(k3).is_some(), "{k}.{k2}.{k3}");
                        }
                    }
                }
            }
        }
    }
}
