//! `--set key=value` overrides, applied to the TOML tree before it is typed, so that any
//! field can be changed without editing the file (`controller.ip_filter=false`,
//! `seed=7`, `agents.0.initial=[0.1, 0]`).

use super::ScenarioError;

/// Most segments an override's key may have: no scenario field is nested deeper, and a
/// key nested without bound would build (and re-serialise) a tree as deep.
pub const MAX_KEY_SEGMENTS: usize = 16;

/// Applies one `dotted.key=value` override. The value is read as TOML (`3`, `false`,
/// `[1, 2]`, `"text"`, `{ kind = "none" }`); anything that is not valid TOML is taken as a
/// string. Numeric path segments index arrays; missing tables are created.
pub fn apply_override(root: &mut toml::Table, assignment: &str) -> Result<(), ScenarioError> {
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| ScenarioError::new(assignment, "an override must look like key=value"))?;
    let key = key.trim();
    let value = parse_value(raw.trim());
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(ScenarioError::new(
            key,
            format!("empty segment in the key of the override `{assignment}`"),
        ));
    }
    if parts.len() > MAX_KEY_SEGMENTS {
        let head: String = key.chars().take(40).collect();
        return Err(ScenarioError::new(
            format!("{head}..."),
            format!(
                "the key has {} segments; a scenario's keys have at most {MAX_KEY_SEGMENTS}",
                parts.len()
            ),
        ));
    }
    let (first, rest) = parts.split_first().expect("split yields one part at least");
    let mut value = Some(value);
    if rest.is_empty() {
        root.insert(first.to_string(), value.take().expect("set once"));
        return Ok(());
    }
    // A missing table is made on the way; a missing list cannot be (an entry of it set
    // alone would be a table with a key `0`, which no list field reads).
    let missing_list = |here: &str, next: &str| {
        ScenarioError::new(
            here,
            format!(
                "is not in the file, so its entry `{next}` cannot be set alone: set the list \
                 whole (--set '{here}=[...]')"
            ),
        )
    };
    if !root.contains_key(*first) && rest[0].parse::<usize>().is_ok() {
        return Err(missing_list(first, rest[0]));
    }
    let mut node = root
        .entry(first.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let mut here = first.to_string();
    for (i, part) in rest.iter().enumerate() {
        let last = i + 1 == rest.len();
        node = match node {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), value.take().expect("set once"));
                    return Ok(());
                }
                let next = rest[i + 1];
                if !t.contains_key(*part) && next.parse::<usize>().is_ok() {
                    return Err(missing_list(&format!("{here}.{part}"), next));
                }
                t.entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(items) => {
                let len = items.len();
                let slot = part
                    .parse::<usize>()
                    .ok()
                    .and_then(|k| items.get_mut(k))
                    .ok_or_else(|| {
                        ScenarioError::new(
                            &here,
                            format!("is an array of {len} entries: `{part}` is not an index below {len}"),
                        )
                    })?;
                if last {
                    *slot = value.take().expect("set once");
                    return Ok(());
                }
                slot
            }
            other => {
                return Err(ScenarioError::new(
                    &here,
                    format!("is a {} and has no field `{part}`", other.type_str()),
                ))
            }
        };
        here = format!("{here}.{part}");
    }
    Ok(())
}

fn parse_value(raw: &str) -> toml::Value {
    format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_nested_fields_with_typed_values() {
        let mut t: toml::Table = "seed = 1\n[controller]\nip_filter = true\n"
            .parse()
            .unwrap();
        apply_override(&mut t, "controller.ip_filter=false").unwrap();
        apply_override(&mut t, "seed=7").unwrap();
        apply_override(&mut t, "time.duration_s=2.5").unwrap();
        apply_override(&mut t, "name=hello").unwrap();
        assert_eq!(t["controller"]["ip_filter"], toml::Value::Boolean(false));
        assert_eq!(t["seed"], toml::Value::Integer(7));
        assert_eq!(t["time"]["duration_s"], toml::Value::Float(2.5));
        assert_eq!(t["name"], toml::Value::String("hello".into()));
    }

    #[test]
    fn bad_overrides_are_errors() {
        let mut t: toml::Table = "seed = 1\n".parse().unwrap();
        assert!(apply_override(&mut t, "seed").is_err());
        assert!(apply_override(&mut t, "seed.x=1").is_err());
        assert!(apply_override(&mut t, "a..b=1").is_err());
        let mut t: toml::Table = "[[agents]]\nnode = 1\n".parse().unwrap();
        apply_override(&mut t, "agents.0.initial=[0.5, 0]").unwrap();
        assert_eq!(t["agents"][0]["initial"][0], toml::Value::Float(0.5));
        assert!(apply_override(&mut t, "agents.3.node=2").is_err());
        // An entry of a list the file lacks: refused, saying to set the list whole.
        let e = apply_override(&mut t, "netem.edges.0.delay_ms=3").unwrap_err();
        assert_eq!(e.field, "netem.edges", "{e}");
        assert!(e.message.contains("set the list whole"), "{e}");
        let mut bare: toml::Table = "seed = 1\n".parse().unwrap();
        let e = apply_override(&mut bare, "agents.0.initial=[1.0]").unwrap_err();
        assert_eq!(e.field, "agents", "{e}");
        assert!(!bare.contains_key("agents"));
        // A key nested without bound is refused before any tree is built.
        let deep = vec!["a"; 20_000].join(".") + "=1";
        let e = apply_override(&mut t, &deep).unwrap_err();
        assert!(e.message.contains("20000 segments"), "{e}");
        assert!(!t.contains_key("a"));
    }
}
