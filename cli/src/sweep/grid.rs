//! The swept grid: `--grid KEY=V1,V2,...` axes, their cartesian product (the points) and
//! each point's `KEY=VALUE` overrides, applied by the scenario loader exactly as
//! `coop sim --set` applies them.

use std::str::FromStr;

/// One swept scenario field and its values, as written on the command line.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Dotted scenario key, e.g. `netem.default.delay_ms`.
    pub key: String,
    /// The values in the order given; each is read as TOML by the override mechanism.
    pub values: Vec<String>,
}

impl FromStr for Axis {
    type Err = String;

    /// Parses `KEY=V1,V2,...`. Commas inside `[...]`, `{...}` or quotes do not split, so
    /// array and table values work: `agents.0.initial=[0,0],[1,0]`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (key, list) = s.split_once('=').ok_or_else(|| {
            format!(
                "--grid {s:?} must look like KEY=V1,V2,... (e.g. netem.default.delay_ms=0,10,20)"
            )
        })?;
        let key = key.trim();
        if key.is_empty() {
            return Err(format!("--grid {s:?}: empty key"));
        }
        let values = split_top_level(list);
        if values.iter().all(|v| v.is_empty()) {
            return Err(format!("--grid {key}: no values (empty grid)"));
        }
        if let Some(k) = values.iter().position(|v| v.is_empty()) {
            return Err(format!("--grid {key}: value {} of {s:?} is empty", k + 1));
        }
        if let Some(v) = values
            .iter()
            .enumerate()
            .find_map(|(i, v)| values[..i].contains(v).then_some(v))
        {
            return Err(format!("--grid {key}: value {v:?} is given twice"));
        }
        Ok(Axis {
            key: key.to_owned(),
            values,
        })
    }
}

/// Splits at the commas outside brackets, braces and quotes; trims every part.
fn split_top_level(list: &str) -> Vec<String> {
    let (mut parts, mut current, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for c in list.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth <= 0 => {
                parts.push(current.trim().to_owned());
                current.clear();
                continue;
            }
            _ => {}
        }
        current.push(c);
    }
    parts.push(current.trim().to_owned());
    parts
}

/// Most points a grid may have.
pub const MAX_POINTS: usize = 100_000;

/// A point of the grid: one value per axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Position in the grid's order (the first axis varies slowest).
    pub index: usize,
    /// Index into each axis's values, in axis order.
    pub choice: Vec<usize>,
}

/// The axes of a sweep.
#[derive(Clone, Debug)]
pub struct Grid {
    /// In command-line order.
    pub axes: Vec<Axis>,
}

/// Whether two override keys set the same value: equal, or one a table holding the other
/// (`netem.default` and `netem.default.delay_ms`).
fn overlap(a: &str, b: &str) -> bool {
    let inside = |outer: &str, inner: &str| {
        inner
            .strip_prefix(outer)
            .is_some_and(|rest| rest.starts_with('.'))
    };
    a == b || inside(a, b) || inside(b, a)
}

impl Grid {
    /// A grid of `axes`; refuses none, a key swept twice, or a key also fixed by `--set`
    /// (`fixed` are the `--set` assignments), counting a table and a key inside it as the
    /// same key (`time` and `time.duration_s`: one would silently undo the other).
    pub fn new(axes: Vec<Axis>, fixed: &[String]) -> Result<Grid, String> {
        if axes.is_empty() {
            return Err("no --grid KEY=V1,V2,...: the grid is empty".into());
        }
        for (i, a) in axes.iter().enumerate() {
            if let Some(b) = axes[..i].iter().find(|b| overlap(&b.key, &a.key)) {
                return Err(if b.key == a.key {
                    format!("--grid {}: the key is swept twice", a.key)
                } else {
                    format!(
                        "--grid {}: the key overlaps --grid {} (one is inside the other)",
                        a.key, b.key
                    )
                });
            }
            let set = |s: &&String| {
                s.split_once('=')
                    .is_some_and(|(k, _)| overlap(k.trim(), &a.key))
            };
            if let Some(s) = fixed.iter().find(set) {
                return Err(format!(
                    "--grid {}: the key is also fixed by --set {s}",
                    a.key
                ));
            }
        }
        let sizes = axes.iter().map(|a| a.values.len());
        if sizes
            .clone()
            .try_fold(1usize, usize::checked_mul)
            .is_none_or(|n| n > MAX_POINTS)
        {
            let sizes: Vec<String> = sizes.map(|n| n.to_string()).collect();
            return Err(format!(
                "the grid has {} points, more than the {MAX_POINTS} a sweep takes (each is a \
                 scenario loaded before anything runs): sweep fewer values",
                sizes.join(" x ")
            ));
        }
        Ok(Grid { axes })
    }

    /// The number of points (at most [`MAX_POINTS`]).
    pub fn point_count(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product()
    }

    /// Every point, the first axis varying slowest.
    pub fn points(&self) -> Vec<Point> {
        (0..self.point_count())
            .map(|index| {
                let mut rest = index;
                let mut choice = vec![0; self.axes.len()];
                for (slot, axis) in choice.iter_mut().zip(&self.axes).rev() {
                    *slot = rest % axis.values.len();
                    rest /= axis.values.len();
                }
                Point { index, choice }
            })
            .collect()
    }

    /// The value of axis `axis` at point `p`.
    pub fn value(&self, p: &Point, axis: usize) -> &str {
        &self.axes[axis].values[p.choice[axis]]
    }

    /// The point's `KEY=VALUE` overrides, in axis order.
    pub fn overrides(&self, p: &Point) -> Vec<String> {
        (0..self.axes.len())
            .map(|a| format!("{}={}", self.axes[a].key, self.value(p, a)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_parse_and_split_at_top_level_commas_only() {
        let a: Axis = "netem.default.delay_ms=0, 10,20".parse().unwrap();
        assert_eq!(a.key, "netem.default.delay_ms");
        assert_eq!(a.values, ["0", "10", "20"]);
        let a: Axis = "agents.0.initial=[0, 1],[2,3]".parse().unwrap();
        assert_eq!(a.values, ["[0, 1]", "[2,3]"]);
        let a: Axis = "x={a=1,b=\"p,q\"},'r,s'".parse().unwrap();
        assert_eq!(a.values, ["{a=1,b=\"p,q\"}", "'r,s'"]);
        for bad in ["delay", "=1,2", "k=", "k=1,,2", "k=1,1"] {
            assert!(bad.parse::<Axis>().is_err(), "{bad}");
        }
    }

    #[test]
    fn points_are_the_cartesian_product_first_axis_slowest() {
        let axes = vec!["a=1,2".parse().unwrap(), "b=x,y,z".parse::<Axis>().unwrap()];
        let g = Grid::new(axes, &[]).unwrap();
        let p = g.points();
        assert_eq!(p.len(), 6);
        assert_eq!(g.overrides(&p[0]), ["a=1", "b=x"]);
        assert_eq!(g.overrides(&p[2]), ["a=1", "b=z"]);
        assert_eq!(g.overrides(&p[3]), ["a=2", "b=x"]);
        assert_eq!(p[5].index, 5);
    }

    #[test]
    fn empty_repeated_or_fixed_keys_are_refused() {
        assert!(Grid::new(vec![], &[]).is_err());
        let a: Axis = "a=1,2".parse().unwrap();
        assert!(Grid::new(vec![a.clone(), a.clone()], &[]).is_err());
        let e = Grid::new(vec![a.clone()], &["a = 3".into()]).unwrap_err();
        assert!(e.contains("--set a = 3"), "{e}");
        // A table and a key inside it overlap, either way round; a longer name does not.
        let inner: Axis = "a.b=1,2".parse().unwrap();
        let e = Grid::new(vec![a.clone(), inner.clone()], &[]).unwrap_err();
        assert!(e.contains("overlaps --grid a"), "{e}");
        let e = Grid::new(vec![a.clone()], &["a.b=0.5".into()]).unwrap_err();
        assert!(e.contains("--set a.b=0.5"), "{e}");
        let e = Grid::new(vec![inner], &["a={b=3}".into()]).unwrap_err();
        assert!(e.contains("--set a={b=3}"), "{e}");
        let other: Axis = "ab=1,2".parse().unwrap();
        assert!(Grid::new(vec![a, other], &["abc=1".into()]).is_ok());
    }

    /// A grid too large to plan is refused by its size, even one whose point count
    /// overflows (16 axes of 16 values: 2^64 points).
    #[test]
    fn a_grid_too_large_is_refused_by_its_size() {
        let values = (0..16).map(|v| v.to_string()).collect::<Vec<_>>().join(",");
        let axes: Vec<Axis> = (0..16)
            .map(|k| format!("k{k}={values}").parse().unwrap())
            .collect();
        let e = Grid::new(axes.clone(), &[]).unwrap_err();
        assert!(e.contains("16 x 16"), "{e}");
        assert!(Grid::new(axes[..4].to_vec(), &[]).is_ok());
        assert!(Grid::new(axes[..5].to_vec(), &[]).is_err());
    }
}
