//! Helpers shared by the test modules: loading a shipped scenario with overrides.

use common::scenario::{Scenario, ScenarioError};
use std::path::PathBuf;

/// `scenarios/<name>` of the repository.
pub fn scenario_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// Loads `scenarios/<name>` with `key=value` overrides.
pub fn load(name: &str, overrides: &[&str]) -> Result<Scenario, ScenarioError> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::load(&scenario_path(name), &o)
}
