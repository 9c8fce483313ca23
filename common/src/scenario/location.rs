//! Where in the scenario file a field is: the line a [`super::ScenarioError`] names next to
//! the file and the field path, so that an editor jumps to it.

use super::ScenarioError;
use toml_edit::{ImDocument, Item};

/// The 1-based line of the deepest part of `field` (a dotted path as the errors give it:
/// `time.duration_s`, `agents.0.node`, `agents[0].node`, `graph.schedule[1].at_s`,
/// `netem.edges[0] (1->2).loss.p`) found in `text`; `None` when even its first segment is
/// not in the file (a missing field, or text that does not parse).
pub fn line_of_field(text: &str, field: &str) -> Option<usize> {
    let doc = ImDocument::parse(text).ok()?;
    let mut item: &Item = doc.as_item();
    let mut span = None;
    for step in steps(field) {
        let next = match step {
            Step::Key(k) => item.get(k),
            Step::Index(i) => item.get(i),
        };
        let Some(next) = next else {
            break;
        };
        item = next;
        span = item.span().or(span);
    }
    span.map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
}

/// serde's error `err` (at the path serde gave) made as precise as the scenario's tree
/// `root` shows, by each of the three places where serde loses the path:
/// inside a `[[netem.edges]]` rule ([`inside_edge_rule`]), inside the controller table
/// ([`path_in_message`]) and inside a table chosen by its `kind` ([`inside_tagged`]).
pub fn precise(root: &toml::Table, err: ScenarioError) -> ScenarioError {
    inside_tagged(root, path_in_message(inside_edge_rule(root, err)))
}

/// `err` at a `[[netem.edges]]` rule as a whole (`netem.edges[2]`: serde loses the path
/// inside the rule's flattened edge settings) made precise when the settings alone show
/// it: `netem.edges[2].delay_ms`, with serde's message for that field. Any other error,
/// or one the settings alone do not reproduce (in `from` or `to`), is `err` unchanged.
fn inside_edge_rule(root: &toml::Table, err: ScenarioError) -> ScenarioError {
    let Some(k) = err
        .field
        .strip_prefix("netem.edges[")
        .and_then(|rest| rest.strip_suffix(']'))
        .and_then(|k| k.parse::<usize>().ok())
    else {
        return err;
    };
    let rule = root
        .get("netem")
        .and_then(|n| n.get("edges"))
        .and_then(|e| e.get(k))
        .and_then(toml::Value::as_table);
    let Some(mut settings) = rule.cloned() else {
        return err;
    };
    settings.remove("from");
    settings.remove("to");
    match serde_path_to_error::deserialize::<_, netem::EdgeConfig>(toml::Value::Table(settings)) {
        Err(inner) if inner.path().iter().next().is_some() => ScenarioError::new(
            format!("{}.{}", err.field, inner.path()),
            inner.into_inner().message().to_owned(),
        ),
        _ => err,
    }
}

/// `err` whose message starts with the path inside its field where it is (`nn.neurons:
/// invalid type: ...` at `controller`, as the controller table's own parser writes it)
/// with that path moved into the field (`controller.nn.neurons`). serde's own messages
/// never start with a bare path and a colon.
fn path_in_message(err: ScenarioError) -> ScenarioError {
    let inner = err.message.split_once(": ").filter(|(path, _)| {
        !path.is_empty()
            && path
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '[' | ']'))
    });
    match inner {
        Some((path, message)) if !err.field.is_empty() => {
            ScenarioError::new(format!("{}.{path}", err.field), message)
        }
        _ => err,
    }
}

/// `err` at a table chosen by its `kind` (`model`, `leader`, `disturbance`,
/// `agents[1].model`: serde reads such a table whole and loses the path inside it) made
/// precise when exactly one setting inside the table is what the message describes: the
/// value of an "invalid type", "invalid value" or "unknown variant" (`model.nominal.m1`
/// for `invalid type: string "a"`), the key of an "unknown field". Any other error, or one
/// that more than one setting (or none) could be, is `err` unchanged.
fn inside_tagged(root: &toml::Table, err: ScenarioError) -> ScenarioError {
    let table = resolve(root, &err.field)
        .and_then(toml::Value::as_table)
        .filter(|t| t.contains_key("kind"));
    let Some(table) = table else {
        return err;
    };
    let mut found = Vec::new();
    for (key, value) in table {
        search(&format!(".{key}"), key, value, &err.message, &mut found);
    }
    match found.as_slice() {
        [inner] => ScenarioError::new(format!("{}{inner}", err.field), err.message),
        _ => err,
    }
}

/// The value at `field` (a dotted path as [`line_of_field`] takes it) in `root`.
fn resolve<'a>(root: &'a toml::Table, field: &str) -> Option<&'a toml::Value> {
    let mut steps = steps(field).into_iter();
    let Some(Step::Key(first)) = steps.next() else {
        return None;
    };
    steps.try_fold(root.get(first)?, |v, step| match step {
        Step::Key(k) => v.get(k),
        Step::Index(i) => v.get(i),
    })
}

/// Pushes onto `found` every path under `path` (`key` = `value`, the path's last key)
/// that serde's `message` describes: `key` for an unknown field, `value` (or one inside
/// it) for an invalid type or value or an unknown variant.
fn search(path: &str, key: &str, value: &toml::Value, message: &str, found: &mut Vec<String>) {
    use serde::de::Unexpected;
    // The value as serde describes what it did not expect (its own Display).
    let unexpected = match value {
        toml::Value::String(v) => Some(Unexpected::Str(v)),
        toml::Value::Integer(v) => Some(Unexpected::Signed(*v)),
        toml::Value::Float(v) => Some(Unexpected::Float(*v)),
        toml::Value::Boolean(v) => Some(Unexpected::Bool(*v)),
        toml::Value::Array(_) => Some(Unexpected::Seq),
        toml::Value::Table(_) => Some(Unexpected::Map),
        toml::Value::Datetime(_) => None,
    };
    let described = unexpected.is_some_and(|u| {
        ["invalid type: ", "invalid value: "]
            .iter()
            .any(|p| message.starts_with(&format!("{p}{u},")))
    });
    let hit = described
        || message.starts_with(&format!("unknown field `{key}`,"))
        || value
            .as_str()
            .is_some_and(|v| message.starts_with(&format!("unknown variant `{v}`,")));
    if hit {
        found.push(path.to_owned());
    }
    match value {
        toml::Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                search(&format!("{path}[{i}]"), "", v, message, found);
            }
        }
        toml::Value::Table(t) => {
            for (k, v) in t {
                search(&format!("{path}.{k}"), k, v, message, found);
            }
        }
        _ => {}
    }
}

/// Whether `field` (as an error names it: `agents[0].node`, `netem.edges[0] (1->2).loss.p`)
/// is `key` (as an override writes it: `agents.0.node`) or inside it, compared step by step.
pub fn is_within(field: &str, key: &str) -> bool {
    let (field, key) = (steps(field), steps(key));
    !key.is_empty() && field.starts_with(&key)
}

/// One step of a field path.
#[derive(PartialEq)]
enum Step<'a> {
    Key(&'a str),
    Index(usize),
}

/// The steps of a dotted path: keys, `[k]` or bare-number indices; annotations such as
/// ` (1->2)` are skipped.
fn steps(field: &str) -> Vec<Step<'_>> {
    let mut out = Vec::new();
    for segment in field.split('.') {
        let segment = segment.split(' ').next().unwrap_or("");
        let (name, rest) = segment.split_at(segment.find('[').unwrap_or(segment.len()));
        match name.parse::<usize>() {
            Ok(i) => out.push(Step::Index(i)),
            Err(_) if !name.is_empty() => out.push(Step::Key(name)),
            Err(_) => {}
        }
        for index in rest.split('[').filter_map(|s| s.strip_suffix(']')) {
            if let Ok(i) = index.parse() {
                out.push(Step::Index(i));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// serde's message for `field` of `text`, made precise by [`inside_tagged`].
    fn inside(text: &str, field: &str, message: &str) -> String {
        let root: toml::Table = text.parse().unwrap();
        inside_tagged(&root, ScenarioError::new(field, message)).field
    }

    #[test]
    fn an_error_in_a_kind_table_names_the_setting_it_describes() {
        let text = "[model]\nkind = \"two_link\"\nnominal = { m1 = \"a\", m2 = 1.0, d1 = 2 }\ninitial = [1.0, 1.5, true]\n\n[[agents]]\nnode = 2\nmodel = { kind = \"pendulum\", nominal = { m = 1.0, mm = 1.0 } }\n";
        let at = |field, message| inside(text, field, message);
        assert_eq!(
            at("model", "invalid type: string \"a\", expected f64"),
            "model.nominal.m1"
        );
        assert_eq!(
            at("model", "invalid type: integer `2`, expected f64"),
            "model.nominal.d1"
        );
        assert_eq!(
            at("model", "invalid type: floating point `1.5`, expected u8"),
            "model.initial[1]"
        );
        assert_eq!(
            at("model", "invalid type: boolean `true`, expected f64"),
            "model.initial[2]"
        );
        assert_eq!(
            at("model", "unknown variant `two_link`, expected `x`"),
            "model.kind"
        );
        assert_eq!(
            at("agents[0].model", "unknown field `mm`, expected `m`"),
            "agents[0].model.nominal.mm"
        );
        // Two settings of value 1.0, a missing field, a table without a kind: unchanged.
        assert_eq!(
            at("model", "invalid type: floating point `1.0`, expected u8"),
            "model"
        );
        assert_eq!(at("model", "missing field `uncertainty`"), "model");
        assert_eq!(
            at("agents[0]", "unknown field `mm`, expected `m`"),
            "agents[0]"
        );
        assert_eq!(line_of_field(text, "model.initial[1]"), Some(4));
        assert_eq!(line_of_field(text, "agents[0].model.nominal.mm"), Some(8));
    }

    const TEXT: &str = "name = \"x\"\n\n[time]\nduration_s = -4.0\n\n[[agents]]\nnode = 1\n\n[[agents]]\nnode = 9\n\n[graph]\nedges = [\n  { from = 1, to = 2 },\n  { from = 2, to = 7 },\n]\n";

    #[test]
    fn fields_are_found_on_their_lines() {
        assert_eq!(line_of_field(TEXT, "name"), Some(1));
        assert_eq!(line_of_field(TEXT, "time.duration_s"), Some(4));
        assert_eq!(line_of_field(TEXT, "agents.1.node"), Some(10));
        assert_eq!(line_of_field(TEXT, "agents[1].node"), Some(10));
        assert_eq!(line_of_field(TEXT, "graph.edges[1] (2->7).to"), Some(15));
        // A missing leaf: the line of the deepest part that exists.
        assert_eq!(line_of_field(TEXT, "time.control_dt_s"), Some(3));
        assert_eq!(line_of_field(TEXT, "controller.c"), None);
    }

    #[test]
    fn a_path_at_the_start_of_a_message_moves_into_the_field() {
        let moved = |field, message| {
            let e = path_in_message(ScenarioError::new(field, message));
            (e.field, e.message)
        };
        assert_eq!(
            moved(
                "controller",
                "nn.neurons: invalid type: string \"x\", expected usize"
            ),
            (
                "controller.nn.neurons".to_owned(),
                "invalid type: string \"x\", expected usize".to_owned()
            )
        );
        let serde = "invalid type: string \"x\", expected usize";
        assert_eq!(moved("time", serde), ("time".to_owned(), serde.to_owned()));
        let missing = "missing field `kp`";
        assert_eq!(
            moved("controller", missing),
            ("controller".to_owned(), missing.to_owned())
        );
    }

    #[test]
    fn a_field_is_within_the_key_that_set_it_however_each_writes_it() {
        assert!(is_within("agents[0].node", "agents.0.node"));
        assert!(is_within("agents[0].node", "agents"));
        assert!(is_within(
            "netem.edges[0] (1->2).loss.p",
            "netem.edges.0.loss"
        ));
        assert!(!is_within("netem.edges[1] (2->3).loss.p", "netem.edges.0"));
        assert!(!is_within("agents_extra", "agents"));
        assert!(!is_within("time", "time.duration_s"));
        assert!(!is_within("time", ""));
    }
}
