//! Every Zenoh key expression coop uses, each built by one function.
//!
//! All keys live under `coop/<scenario>/`, so that runs of different scenarios on one Zenoh
//! network never see each other's data, and a node's keys sit under `coop/<scenario>/<node>/`
//! so that one subscription names exactly one source (locality: an agent subscribes only to
//! its in-neighbours). Node ids are written in decimal without leading zeros.
//!
//! | key                             | payload                                  | function     |
//! |---------------------------------|------------------------------------------|--------------|
//! | `coop/<scenario>/<node>/state`  | CDR `NodeState` + 16-byte [attachment]   | [`state`]    |
//! | `coop/<scenario>/start`         | CDR `StartAnnouncement`                  | [`start`]    |
//! | `coop/<scenario>/<node>/alive`  | liveliness token (no payload)            | [`alive`]    |
//! | `coop/<scenario>/<node>/control` | CDR `ControlStep`, an agent's latest step, 20 Hz | [`control`] |
//! | `coop/<scenario>/<node>/stats`  | UTF-8 JSON live statistics, once a second | [`stats`]   |
//!
//! [attachment]: super::attachment

use super::TransportError;

/// Root of every coop key.
const ROOT: &str = "coop";

/// A scenario name checked to be usable as one chunk of a Zenoh key expression.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Scenario(String);

impl Scenario {
    /// Checks `name`: non-empty, none of `/ * $ ? #` (key separators and wildcards), not
    /// starting with `@` (Zenoh's verbatim/admin chunks), and accepted by Zenoh itself.
    pub fn new(name: &str) -> Result<Scenario, TransportError> {
        let bad = |reason| TransportError::ScenarioName {
            name: name.to_owned(),
            reason,
        };
        if name.is_empty() {
            return Err(bad("it is empty"));
        }
        if let Some(c) = name.chars().find(|c| "/*$?#".contains(*c)) {
            return Err(bad(match c {
                '/' => "it contains '/', the key separator",
                '*' => "it contains '*', a key wildcard",
                '$' => "it contains '$', a key wildcard",
                '?' => "it contains '?', reserved in Zenoh selectors",
                _ => "it contains '#', reserved in Zenoh keys",
            }));
        }
        if name.starts_with('@') {
            return Err(bad(
                "it starts with '@', reserved for Zenoh verbatim chunks",
            ));
        }
        let key = format!("{ROOT}/{name}/0/state");
        if zenoh::key_expr::keyexpr::new(key.as_str()).is_err() {
            return Err(bad("Zenoh rejects it as a key chunk"));
        }
        Ok(Scenario(name.to_owned()))
    }

    /// The name as given.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// `coop/<scenario>/<node>/state`: node `node`'s `NodeState`, one put per control period.
/// One key per source so that a subscriber names its source and sees nothing else.
pub fn state(s: &Scenario, node: u32) -> String {
    format!("{ROOT}/{}/{node}/state", s.0)
}

/// `coop/<scenario>/*/state`: every node's state, for a live viewer (`coop launch
/// --foxglove`).
pub fn state_any(s: &Scenario) -> String {
    format!("{ROOT}/{}/*/state", s.0)
}

/// `coop/<scenario>/<node>/control`: agent `node`'s latest control step
/// (`coop_msgs/msg/ControlStep`, CDR, as in its MCAP file), put by its process's main
/// thread at most every [`CONTROL_INTERVAL`](crate::process::live::CONTROL_INTERVAL) while
/// its loop runs: for live viewers, never read by a controller.
pub fn control(s: &Scenario, node: u32) -> String {
    format!("{ROOT}/{}/{node}/control", s.0)
}

/// `coop/<scenario>/*/control`: every agent's latest control step.
pub fn control_any(s: &Scenario) -> String {
    format!("{ROOT}/{}/*/control", s.0)
}

/// `coop/<scenario>/start`: the leader's `StartAnnouncement`, repeated until t = 0. Not under
/// a node id: there is one start per run, whoever sends it.
pub fn start(s: &Scenario) -> String {
    format!("{ROOT}/{}/start", s.0)
}

/// `coop/<scenario>/<node>/alive`: node `node`'s liveliness token, held for the life of its
/// process; Zenoh deletes it when the process ends or loses the network.
pub fn alive(s: &Scenario, node: u32) -> String {
    format!("{ROOT}/{}/{node}/alive", s.0)
}

/// `coop/<scenario>/*/alive`: every node's liveliness token, for waiting until all are up.
pub fn alive_any(s: &Scenario) -> String {
    format!("{ROOT}/{}/*/alive", s.0)
}

/// The node id in an [`alive`] key of scenario `s`, or `None` if `key` is not one.
pub fn node_of_alive(s: &Scenario, key: &str) -> Option<u32> {
    node_of(s, key, "alive")
}

/// The node id in a key `coop/<s>/<node>/<leaf>` of scenario `s` (e.g. leaf `state`), or
/// `None` if `key` is not one.
pub fn node_of(s: &Scenario, key: &str, leaf: &str) -> Option<u32> {
    let id = key
        .strip_prefix(ROOT)?
        .strip_prefix('/')?
        .strip_prefix(s.0.as_str())?
        .strip_prefix('/')?
        .strip_suffix(leaf)?
        .strip_suffix('/')?;
    // Only the canonical decimal form names a node ("01" or "+1" would alias "1").
    let node: u32 = id.parse().ok()?;
    (node.to_string() == id).then_some(node)
}

/// `coop/<scenario>/<node>/stats`: node `node`'s live statistics
/// ([`LiveStats`](crate::process::live::LiveStats)), one put per second while its loop
/// runs, JSON like the report: for `coop launch`'s status line and other observers.
pub fn stats(s: &Scenario, node: u32) -> String {
    format!("{ROOT}/{}/{node}/stats", s.0)
}

/// `coop/<scenario>/*/stats`: every node's live statistics.
pub fn stats_any(s: &Scenario) -> String {
    format!("{ROOT}/{}/*/stats", s.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_have_the_documented_shape() {
        let s = Scenario::new("ch5-formation_2").unwrap();
        assert_eq!(state(&s, 3), "coop/ch5-formation_2/3/state");
        assert_eq!(start(&s), "coop/ch5-formation_2/start");
        assert_eq!(alive(&s, 0), "coop/ch5-formation_2/0/alive");
        assert_eq!(alive_any(&s), "coop/ch5-formation_2/*/alive");
        assert_eq!(stats(&s, 2), "coop/ch5-formation_2/2/stats");
        assert_eq!(stats_any(&s), "coop/ch5-formation_2/*/stats");
        for k in [
            state(&s, 3),
            start(&s),
            alive(&s, 0),
            alive_any(&s),
            control(&s, 1),
            stats(&s, 1),
            stats_any(&s),
        ] {
            assert!(zenoh::key_expr::keyexpr::new(k.as_str()).is_ok(), "{k}");
        }
    }

    #[test]
    fn bad_scenario_names_are_errors_naming_the_problem() {
        for (name, needle) in [
            ("", "empty"),
            ("a/b", "'/'"),
            ("a*", "'*'"),
            ("x$y", "'$'"),
            ("q?", "'?'"),
            ("h#", "'#'"),
            ("@admin", "'@'"),
        ] {
            let e = Scenario::new(name).unwrap_err().to_string();
            assert!(e.contains(needle), "{name:?}: {e}");
            assert!(e.contains(&format!("{name:?}")), "{e}");
        }
    }

    #[test]
    fn node_of_alive_accepts_only_canonical_alive_keys() {
        let s = Scenario::new("run").unwrap();
        assert_eq!(node_of_alive(&s, &alive(&s, 7)), Some(7));
        assert_eq!(node_of_alive(&s, "coop/run/07/alive"), None);
        assert_eq!(node_of_alive(&s, "coop/run/x/alive"), None);
        assert_eq!(node_of_alive(&s, "coop/other/7/alive"), None);
        assert_eq!(node_of_alive(&s, "coop/run/7/state"), None);
        assert_eq!(node_of_alive(&s, "coop/runner/7/alive"), None);
        assert_eq!(node_of(&s, &state(&s, 3), "state"), Some(3));
        assert_eq!(node_of(&s, &control(&s, 12), "control"), Some(12));
        assert_eq!(node_of(&s, &control(&s, 12), "state"), None);
        assert_eq!(node_of(&s, "coop/run/5control", "control"), None);
    }
}
