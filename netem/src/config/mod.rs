//! Serde configuration of the impairments: [`EdgeConfig`] for one directed edge and
//! [`NetemConfig`] for a whole network (default, per-edge overrides, topology switches).
//!
//! Every type is TOML-friendly and rejects unknown fields, so a typo is an error instead of a
//! silently perfect link. `validate()` checks ranges with comparisons that NaN fails, and its
//! [`ConfigError`] names the field (as a path such as `edges[1] (0->2).jitter_ms`) and the value.

mod edge;
mod network;

pub use edge::{
    DelayCorrelation, EdgeConfig, FourStateParams, Intermittent, JitterDist, LossConfig,
    LossCorrelation, OutageWindow, NORMAL_JITTER_SIGMAS,
};
pub use network::{EdgeId, EdgeRule, NetemConfig, TopologySwitch};

use std::fmt::Display;

/// A configuration value that is out of range or inconsistent with another one.
///
/// Displays as `<field> <requirement> (got <value>)`, e.g.
/// `default.jitter_ms must be a finite number >= 0 (got -3)`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} {requirement} (got {got})")]
pub struct ConfigError {
    /// Path of the offending field, e.g. `edges[0] (0->1).loss.p`.
    pub field: String,
    /// What the field must satisfy, e.g. `must be a probability in [0, 1]`.
    pub requirement: String,
    /// The value that was found, formatted for a human.
    pub got: String,
}

impl ConfigError {
    /// Builds an error for `field`, which must satisfy `requirement` but holds `got`.
    pub fn new(
        field: impl Into<String>,
        requirement: impl Into<String>,
        got: impl Display,
    ) -> Self {
        Self {
            field: field.into(),
            requirement: requirement.into(),
            got: got.to_string(),
        }
    }

    /// Prefixes the field path with `prefix` (e.g. `default` or `edges[2] (1->0)`), so errors
    /// from a nested validation say where in the whole configuration they are.
    pub fn within(mut self, prefix: impl Display) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

/// Checks `v` is finite and `>= 0` (NaN fails).
pub(crate) fn check_non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(field, "must be a finite number >= 0", v))
    }
}

/// Checks `v` is finite and `> 0` (NaN fails).
pub(crate) fn check_positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(field, "must be a finite number > 0", v))
    }
}

/// Checks `v` is a probability in `[0, 1]` (NaN fails).
pub(crate) fn check_probability(field: &str, v: f64) -> Result<(), ConfigError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::new(
            field,
            "must be a probability in [0, 1]",
            v,
        ))
    }
}
