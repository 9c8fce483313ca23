//! [`Netem`]: the links of a set of directed edges, built from one [`NetemConfig`] and one
//! master seed, with the config's topology switches applied as time passes.

use crate::config::{ConfigError, EdgeId, NetemConfig, TopologySwitch};
use crate::link::{Delivered, Link};
use crate::seed::edge_seed;
use crate::stats::LinkStats;
use crate::verdict::Verdict;

/// A call named an edge this table does not hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NetemError {
    /// The edge was not in the list given to [`Netem::new`].
    #[error("edge {0} is not registered in this netem table")]
    UnknownEdge(EdgeId),
}

/// One [`Link`] per registered directed edge. Link `e` is built from
/// `cfg.edge_config(e)` with seed [`edge_seed`]`(master_seed, e)`, so a link's draws depend
/// only on the master seed, its edge and the calls made on it.
///
/// After [`Netem::new`], no method allocates (for `T` whose `clone` does not): lookups are
/// binary searches in a sorted `Vec`, switches are a precomputed sorted list with a cursor.
pub struct Netem<T> {
    /// Sorted by edge.
    links: Vec<(EdgeId, Link<T>)>,
    /// Switches of registered edges, sorted by time (stable: list order within an instant).
    switches: Vec<TopologySwitch>,
    next_switch: usize,
}

impl<T> Netem<T> {
    /// Validates `cfg` and builds a link for each edge in `edges`, each able to hold
    /// `capacity_per_edge` messages. Rules and switches for edges not in `edges` are for other
    /// tables (e.g. other agents) and are not used here; see [`NetemConfig::check_edges`].
    pub fn new(
        cfg: &NetemConfig,
        master_seed: u64,
        capacity_per_edge: usize,
        edges: &[EdgeId],
    ) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let mut sorted = edges.to_vec();
        sorted.sort_unstable();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            return Err(ConfigError::new(
                "edges",
                "must list each registered edge once",
                format!("{} twice", w[0]),
            ));
        }
        let links = sorted
            .iter()
            .map(|&e| {
                Link::new(
                    cfg.edge_config(e),
                    edge_seed(master_seed, e),
                    capacity_per_edge,
                )
                .map(|l| (e, l))
                .map_err(|err| err.within(format!("link {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut switches: Vec<TopologySwitch> = cfg
            .switches
            .iter()
            .filter(|s| sorted.binary_search(&s.edge).is_ok())
            .copied()
            .collect();
        switches.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        Ok(Self {
            links,
            switches,
            next_switch: 0,
        })
    }

    /// The registered edges, in increasing `(from, to)` order.
    pub fn edges(&self) -> impl Iterator<Item = EdgeId> + '_ {
        self.links.iter().map(|(e, _)| *e)
    }

    /// The link of `edge`.
    pub fn link(&self, edge: EdgeId) -> Result<&Link<T>, NetemError> {
        self.index(edge).map(|i| &self.links[i].1)
    }

    /// The link of `edge`, e.g. to switch it by hand with [`Link::set_up`].
    pub fn link_mut(&mut self, edge: EdgeId) -> Result<&mut Link<T>, NetemError> {
        self.index(edge).map(|i| &mut self.links[i].1)
    }

    /// Counters of the link of `edge`.
    pub fn stats(&self, edge: EdgeId) -> Result<&LinkStats, NetemError> {
        self.link(edge).map(Link::stats)
    }

    /// Applies the switches due at `now_s`, then releases the due message with the earliest
    /// release time over all edges (ties: lowest edge), with the edge it travelled.
    pub fn poll(&mut self, now_s: f64) -> Option<(EdgeId, Delivered<T>)> {
        self.apply_switches(now_s);
        let (i, _) = self
            .links
            .iter()
            .enumerate()
            .filter_map(|(i, (_, l))| l.next_release().map(|t| (i, t)))
            .filter(|&(_, t)| t <= now_s)
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let (edge, link) = &mut self.links[i];
        link.poll(now_s).map(|d| (*edge, d))
    }

    /// Earliest release time held over all edges, s.
    pub fn next_release(&self) -> Option<f64> {
        self.links
            .iter()
            .filter_map(|(_, l)| l.next_release())
            .min_by(f64::total_cmp)
    }

    fn index(&self, edge: EdgeId) -> Result<usize, NetemError> {
        self.links
            .binary_search_by_key(&edge, |(e, _)| *e)
            .map_err(|_| NetemError::UnknownEdge(edge))
    }

    /// Applies the switches due by `now_s`; a NaN time applies none (written so that a
    /// NaN does not count as past every switch and apply them all for good).
    fn apply_switches(&mut self, now_s: f64) {
        while let Some(&sw) = self.switches.get(self.next_switch) {
            let due = sw.at_s <= now_s;
            if !due {
                break;
            }
            if let Ok(i) = self.index(sw.edge) {
                self.links[i].1.set_up(sw.up);
            }
            self.next_switch += 1;
        }
    }
}

impl<T: Clone> Netem<T> {
    /// Applies the switches due at `now_s`, then offers the message to the link of `edge`
    /// (see [`Link::offer`]). An unregistered edge is an error and counts nowhere.
    pub fn offer(
        &mut self,
        edge: EdgeId,
        now_s: f64,
        size_bytes: usize,
        item: T,
    ) -> Result<Verdict, NetemError> {
        let i = self.index(edge)?;
        self.apply_switches(now_s);
        Ok(self.links[i].1.offer(now_s, size_bytes, item))
    }
}
