//! Switching topologies (THEORY.md 5): the scenario's digraph and a schedule of whole
//! digraphs that replace it at given scenario times. Each follower's inbox subscribes to
//! the union of its in-edges over the schedule and sets each edge's weight (`a_ij`, or
//! `b_i` for the leader's pin; 0 while the edge is not in the current graph) at every
//! switch, so `d_i + b_i` and the NLSR (5.8) are formed over the current graph, and the
//! followers' estimates of `p_i` (Lemma 3.1) follow it
//! ([`crate::node::follower::Follower::step`]).

use crate::graph::{Digraph, GraphError};

/// The digraph in force from `at_s` (s, scenario time) on.
#[derive(Clone, Debug)]
pub struct Phase {
    /// Switching time, s (0 for the scenario's own graph).
    pub at_s: f64,
    /// The digraph.
    pub graph: Digraph,
}

/// The base digraph and its switches, in time order.
#[derive(Clone, Debug)]
pub struct Topology {
    phases: Vec<Phase>,
}

/// A weight change of one in-edge of a follower at a switch: `(at_s, source, weight)`,
/// source 0 = the leader's pin.
pub type WeightSwitch = (f64, u32, f64);

impl Topology {
    /// The base graph alone (no switches).
    pub fn fixed(base: Digraph) -> Topology {
        Topology::new(base, Vec::new())
    }

    /// `base` from t = 0, then each `(at_s, graph)` of `switches` (ascending `at_s`).
    pub fn new(base: Digraph, switches: Vec<(f64, Digraph)>) -> Topology {
        let phase = |at_s: f64, graph: Digraph| Phase { at_s, graph };
        let mut phases = vec![phase(0.0, base)];
        phases.extend(switches.into_iter().map(|(t, g)| phase(t, g)));
        Topology { phases }
    }

    /// Every phase, the base first.
    pub fn phases(&self) -> &[Phase] {
        &self.phases
    }

    /// Whether the graph ever switches.
    pub fn switches(&self) -> bool {
        self.phases.len() > 1
    }

    /// Follower `i`'s in-edges over the whole schedule, ascending source, with their weight
    /// in the base graph (0 when absent from it), and its pin gain in the base graph if it
    /// is pinned in any phase.
    pub fn in_edges(&self, i: u32) -> (Vec<(u32, f64)>, Option<f64>) {
        let base = &self.phases[0].graph;
        let mut sources: Vec<u32> = self
            .phases
            .iter()
            .flat_map(|p| p.graph.in_neighbours(i).iter().map(|&(j, _)| j))
            .collect();
        sources.sort_unstable();
        sources.dedup();
        let edges = sources.iter().map(|&j| (j, base.weight(i, j))).collect();
        let pinned = self.phases.iter().any(|p| p.graph.pin(i) > 0.0);
        (edges, pinned.then(|| base.pin(i)))
    }

    /// The weight changes of follower `i`'s in-edges at each switch, in time order.
    pub fn weight_switches(&self, i: u32) -> Vec<WeightSwitch> {
        let (edges, pin) = self.in_edges(i);
        let mut out = Vec::new();
        for w in self.phases.windows(2) {
            let (before, after) = (&w[0].graph, &w[1].graph);
            for &(j, _) in &edges {
                if before.weight(i, j) != after.weight(i, j) {
                    out.push((w[1].at_s, j, after.weight(i, j)));
                }
            }
            if pin.is_some() && before.pin(i) != after.pin(i) {
                out.push((w[1].at_s, 0, after.pin(i)));
            }
        }
        out
    }

    /// Followers that receive from `j` in some phase (its out-neighbours over the schedule).
    pub fn out_neighbours(&self, j: u32) -> Vec<u32> {
        let n = self.phases[0].graph.n() as u32;
        (1..=n)
            .filter(|&i| self.in_edges(i).0.iter().any(|&(s, _)| s == j))
            .collect()
    }

    /// The switching times of the phases whose graph has no spanning tree rooted at the
    /// leader, with why (a warning: jointly connected switching can still synchronise).
    pub fn without_spanning_tree(&self) -> Vec<(f64, GraphError)> {
        self.phases
            .iter()
            .filter_map(|p| p.graph.check_spanning_tree().err().map(|e| (p.at_s, e)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{Edge, Pin};

    fn graph(edges: &[(u32, u32)], pins: &[u32]) -> Digraph {
        let edges: Vec<Edge> = edges
            .iter()
            .map(|&(from, to)| Edge {
                from,
                to,
                weight: 1.0,
            })
            .collect();
        let pins: Vec<Pin> = pins.iter().map(|&node| Pin { node, gain: 2.0 }).collect();
        Digraph::new(3, &edges, &pins).unwrap()
    }

    #[test]
    fn union_of_edges_and_the_weights_at_each_switch() {
        let t = Topology::new(
            graph(&[(1, 2), (2, 3)], &[1]),
            vec![
                (5.0, graph(&[(1, 2), (1, 3)], &[1])),
                (9.0, graph(&[(1, 2)], &[1, 3])),
            ],
        );
        assert_eq!(t.in_edges(3), (vec![(1, 0.0), (2, 1.0)], Some(0.0)));
        assert_eq!(
            t.weight_switches(3),
            vec![(5.0, 1, 1.0), (5.0, 2, 0.0), (9.0, 1, 0.0), (9.0, 0, 2.0)]
        );
        assert_eq!(t.in_edges(2), (vec![(1, 1.0)], None));
        assert!(t.weight_switches(2).is_empty());
        assert_eq!(t.out_neighbours(1), vec![2, 3]);
        // The last phase: 3 is pinned and 2 hears 1, so every node is reached; 1 -> 2 only
        // and no edge into 3 besides the pin.
        assert!(t.without_spanning_tree().is_empty());
        let broken = Topology::new(graph(&[(1, 2)], &[1]), Vec::new());
        assert_eq!(broken.without_spanning_tree().len(), 1);
    }
}
