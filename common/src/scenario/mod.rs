//! The TOML scenario format: graph, agents (model, true and nominal parameters, initial
//! state), leader trajectory, controller and NN parameters, disturbance, step sizes,
//! duration and seed. Loading checks everything a run needs and names the file, the
//! field and what is wrong.
//!
//! Every choice the thesis leaves open is a field here with its value and the reason in
//! the shipped scenario files (`scenarios/*.toml`).

mod build;
mod location;
mod overrides;
mod spec;
mod validate;

pub use build::Family;
pub use overrides::apply_override;
pub use spec::*;

use std::path::Path;

/// A scenario problem: which file (and line, when the field is in it), which field, what
/// is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{file}{at}: {field}{sep}{message}",
    at = .line.map(|l| format!(":{l}")).unwrap_or_default(),
    sep = if .field.is_empty() { "" } else { ": " }
)]
pub struct ScenarioError {
    /// Scenario file (or `<inline>`).
    pub file: String,
    /// 1-based line in the file of the field, or of the syntax error; `None` when the
    /// field is missing from the file or was set by an override.
    pub line: Option<usize>,
    /// Dotted field path (`controller.nn.neurons`, `graph`, ...).
    pub field: String,
    /// What is wrong, with the offending value.
    pub message: String,
}

impl ScenarioError {
    pub(crate) fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        ScenarioError {
            file: String::new(),
            line: None,
            field: field.into(),
            message: message.into(),
        }
    }

    fn in_file(mut self, file: &str) -> Self {
        self.file = file.to_owned();
        self
    }
}

/// A loaded, validated scenario and the text it came from.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The typed content, as validated (its graph is also held built, in
    /// [`Scenario::topology`]: a changed `spec.graph` needs a new load).
    pub spec: ScenarioSpec,
    /// The TOML text after overrides (what a log records as the configuration).
    pub text: String,
    /// Where it came from.
    pub source: String,
    /// The digraph and its switching schedule, as validation built them from
    /// `spec.graph` ([`Scenario::topology`]).
    topology: crate::topology::Topology,
}

impl Scenario {
    /// Reads `path`, applies `key=value` overrides in order, parses and validates.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| {
            ScenarioError::new("", format!("cannot read the scenario: {e}")).in_file(&file)
        })?;
        Self::from_str(&text, &file, overrides)
    }

    /// Parses scenario `text` named `source` (for messages), with overrides.
    pub fn from_str(
        text: &str,
        source: &str,
        overrides: &[String],
    ) -> Result<Scenario, ScenarioError> {
        // A field an override set has no line in the file.
        let overridden = |field: &str| {
            overrides
                .iter()
                .any(|o| location::is_within(field, o.split('=').next().unwrap_or("").trim()))
        };
        let fail = |mut e: ScenarioError| {
            if e.line.is_none() && !overridden(&e.field) {
                e.line = location::line_of_field(text, &e.field);
            }
            e.in_file(source)
        };
        let mut value: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let mut err = ScenarioError::new("(syntax)", e.message());
            err.line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            fail(err)
        })?;
        for o in overrides {
            apply_override(&mut value, o).map_err(fail)?;
        }
        validate::reject_non_finite(&value).map_err(fail)?;
        // Keep the file's own text (comments and all) unless overrides changed it.
        let text = if overrides.is_empty() {
            text.to_owned()
        } else {
            toml::to_string(&value).map_err(|e| fail(ScenarioError::new("", e.to_string())))?
        };
        let spec: ScenarioSpec =
            serde_path_to_error::deserialize(toml::Value::Table(value.clone())).map_err(|e| {
                // The root's path prints as `.`: a missing top-level field names itself.
                let field = e.path().to_string();
                let field = if field == "." { String::new() } else { field };
                let err = ScenarioError::new(field, e.into_inner().message().to_owned());
                fail(location::precise(&value, err))
            })?;
        let topology = validate::check(&spec).map_err(fail)?;
        Ok(Scenario {
            spec,
            text,
            source: source.to_owned(),
            topology,
        })
    }
}
