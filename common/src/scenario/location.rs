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

/// `err` at a `[[netem.edges]]` rule as a whole (`netem.edges[2]`: serde loses the path
/// inside the rule's flattened edge settings) made precise when the settings alone show
/// it: `netem.edges[2].delay_ms`, with serde's message for that field. Any other error,
/// or one the settings alone do not reproduce (in `from` or `to`), is `err` unchanged.
pub fn inside_edge_rule(root: &toml::Table, err: ScenarioError) -> ScenarioError {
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

/// One step of a field path.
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
}
