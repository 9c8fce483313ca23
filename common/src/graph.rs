//! The communication digraph (thesis 2.4): weights, pinning gains, Laplacian, `L + B`,
//! the leader-rooted spanning-tree check of Assumption 3.1/5.1 and the graph Lyapunov
//! vector of Lemma 3.1.
//!
//! Node 0 is the leader; followers are 1..=N. `a_ij > 0` iff node i *receives* from node j.

use crate::sample::NO_LEADER_PATH;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Most followers a graph may have: a node's distance from the leader travels in one byte
/// ([`crate::sample::Sample::hops`]), and an estimate past N links must still fall short of
/// [`NO_LEADER_PATH`] for a lost path to be told from a long one.
pub const MAX_NODES: usize = NO_LEADER_PATH as usize - 1;

/// A directed edge `from -> to`: node `to` receives `from`'s state with weight `a_{to,from}`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Edge {
    /// Sending node (1..=N; the leader's links are pins, not edges).
    pub from: u32,
    /// Receiving node (1..=N).
    pub to: u32,
    /// Weight `a_{to,from} > 0` (dimensionless).
    #[serde(default = "one")]
    pub weight: f64,
}

/// A pinning gain: the leader sends to `node` with gain `b_node > 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pin {
    /// Pinned follower (1..=N).
    pub node: u32,
    /// Gain `b_i > 0` (dimensionless).
    #[serde(default = "one")]
    pub gain: f64,
}

fn one() -> f64 {
    1.0
}

/// What is wrong with a graph description.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GraphError {
    /// An edge or pin names a node outside 1..=N.
    #[error("{what} names node {node}, but the followers are 1..={n}")]
    UnknownNode {
        what: String,
        node: u32,
        n: usize,
        entry: GraphEntry,
    },
    /// A self-loop `i -> i`.
    #[error("edge {node} -> {node} is a self-loop")]
    SelfLoop { node: u32, entry: GraphEntry },
    /// The same edge or pin twice (`entry` the second).
    #[error("{what} is given twice")]
    Duplicate { what: String, entry: GraphEntry },
    /// A weight or gain that is not a positive finite number.
    #[error("{what} must be a positive finite number (got {value})")]
    BadWeight {
        what: String,
        value: f64,
        entry: GraphEntry,
    },
    /// The weights into a node and its pin gain sum beyond what f64 holds: `d_i + b_i`, a
    /// diagonal entry of `L + B`, is infinite.
    #[error("the weights into node {node} and its pin gain sum beyond what a f64 holds (d_i + b_i is infinite): give weights of a sane scale")]
    Overflow { node: u32 },
    /// Assumption 3.1 fails.
    #[error("no spanning tree rooted at the leader: node(s) {unreachable:?} receive no path from the leader (pin one of them or add edges towards them)")]
    NoSpanningTree { unreachable: Vec<u32> },
    /// No followers at all.
    #[error("the graph has no followers")]
    Empty,
    /// More followers than [`MAX_NODES`].
    #[error("the graph has {n} followers; at most {MAX_NODES} are supported (a node's distance from the leader travels in one byte)")]
    TooMany { n: usize },
    /// `L + B` is singular in floating point although a spanning tree exists.
    #[error("L+B is numerically singular (some weights or pin gains are too small or too large against the others): Lemma 3.1's q = (L+B)^-1 1 is not a positive finite vector")]
    Singular,
}

/// Which entry of a graph's description an error is about, by its place in the lists
/// given to [`Digraph::new`]: so that a scenario error names `graph.edges[12]`, and its
/// line, rather than the whole graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GraphEntry {
    /// `edges[k]`.
    Edge(usize),
    /// `pins[k]`.
    Pin(usize),
}

impl GraphEntry {
    /// The entry's path inside the graph's table: `edges[k]` or `pins[k]`.
    pub fn field(&self) -> String {
        match self {
            GraphEntry::Edge(k) => format!("edges[{k}]"),
            GraphEntry::Pin(k) => format!("pins[{k}]"),
        }
    }
}

impl GraphError {
    /// The entry of the description the error is about, when it is about one.
    pub fn entry(&self) -> Option<GraphEntry> {
        match self {
            GraphError::UnknownNode { entry, .. }
            | GraphError::SelfLoop { entry, .. }
            | GraphError::Duplicate { entry, .. }
            | GraphError::BadWeight { entry, .. } => Some(*entry),
            _ => None,
        }
    }
}

/// Graph Lyapunov quantities of Lemma 3.1.
#[derive(Clone, Debug)]
pub struct GraphLyapunov {
    /// `q = (L+B)^-1 1`.
    pub q: DVector<f64>,
    /// `p_i = 1 / q_i`, the diagonal of `P`.
    pub p: DVector<f64>,
    /// `Q = P(L+B) + (L+B)^T P`.
    pub q_matrix: DMatrix<f64>,
    /// Smallest eigenvalue of `Q` (> 0 under Assumption 3.1).
    pub q_min_eigenvalue: f64,
}

/// A validated communication digraph with N followers and a leader.
#[derive(Clone, Debug)]
pub struct Digraph {
    n: usize,
    /// `adjacency[(i-1, j-1)] = a_ij`.
    adjacency: DMatrix<f64>,
    /// `pins[i-1] = b_i`.
    pins: DVector<f64>,
    /// In-neighbours of each follower, `(j, a_ij)`, ascending j.
    in_neighbours: Vec<Vec<(u32, f64)>>,
}

impl Digraph {
    /// Builds and validates a digraph of `n` followers. Does not check Assumption 3.1:
    /// call [`Digraph::check_spanning_tree`] (the scenario loader does).
    pub fn new(n: usize, edges: &[Edge], pins: &[Pin]) -> Result<Self, GraphError> {
        if n == 0 {
            return Err(GraphError::Empty);
        }
        if n > MAX_NODES {
            return Err(GraphError::TooMany { n });
        }
        let check_node = |what: String, node: u32, entry| {
            if node == 0 || node as usize > n {
                Err(GraphError::UnknownNode {
                    what,
                    node,
                    n,
                    entry,
                })
            } else {
                Ok(())
            }
        };
        let check_weight = |what: String, value: f64, entry| {
            if value > 0.0 && value.is_finite() {
                Ok(())
            } else {
                Err(GraphError::BadWeight { what, value, entry })
            }
        };
        let mut adjacency = DMatrix::zeros(n, n);
        for (k, e) in edges.iter().enumerate() {
            let entry = GraphEntry::Edge(k);
            let what = format!("edge {} -> {}", e.from, e.to);
            check_node(what.clone(), e.from, entry)?;
            check_node(what.clone(), e.to, entry)?;
            if e.from == e.to {
                return Err(GraphError::SelfLoop {
                    node: e.from,
                    entry,
                });
            }
            check_weight(format!("weight of {what}"), e.weight, entry)?;
            let cell = &mut adjacency[(e.to as usize - 1, e.from as usize - 1)];
            if *cell != 0.0 {
                return Err(GraphError::Duplicate { what, entry });
            }
            *cell = e.weight;
        }
        let mut b = DVector::zeros(n);
        for (k, p) in pins.iter().enumerate() {
            let entry = GraphEntry::Pin(k);
            let what = format!("pin of node {}", p.node);
            check_node(what.clone(), p.node, entry)?;
            check_weight(format!("gain of {what}"), p.gain, entry)?;
            if b[p.node as usize - 1] != 0.0 {
                return Err(GraphError::Duplicate { what, entry });
            }
            b[p.node as usize - 1] = p.gain;
        }
        for i in 0..n {
            if !(adjacency.row(i).sum() + b[i]).is_finite() {
                return Err(GraphError::Overflow { node: i as u32 + 1 });
            }
        }
        let in_neighbours = (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&j| adjacency[(i, j)] > 0.0)
                    .map(|j| (j as u32 + 1, adjacency[(i, j)]))
                    .collect()
            })
            .collect();
        Ok(Digraph {
            n,
            adjacency,
            pins: b,
            in_neighbours,
        })
    }

    /// Number of followers N.
    pub fn n(&self) -> usize {
        self.n
    }

    /// `a_ij`: weight with which follower `i` receives follower `j` (0 if no edge).
    pub fn weight(&self, i: u32, j: u32) -> f64 {
        self.adjacency[(i as usize - 1, j as usize - 1)]
    }

    /// `b_i`: pinning gain of follower `i` (0 if the leader does not send to it).
    pub fn pin(&self, i: u32) -> f64 {
        self.pins[i as usize - 1]
    }

    /// In-neighbours `N_i` of follower `i` with their weights, ascending node id.
    pub fn in_neighbours(&self, i: u32) -> &[(u32, f64)] {
        &self.in_neighbours[i as usize - 1]
    }

    /// In-degree `d_i = sum_j a_ij`.
    pub fn in_degree(&self, i: u32) -> f64 {
        self.in_neighbours(i).iter().map(|(_, a)| a).sum()
    }

    /// Every directed edge `j -> i` as `(j, i, a_ij)`, leader pins as `(0, i, b_i)`.
    pub fn links(&self) -> Vec<(u32, u32, f64)> {
        let mut out = Vec::new();
        for i in 1..=self.n as u32 {
            if self.pin(i) > 0.0 {
                out.push((0, i, self.pin(i)));
            }
            out.extend(self.in_neighbours(i).iter().map(|&(j, a)| (j, i, a)));
        }
        out
    }

    /// Laplacian `L = D - A`.
    pub fn laplacian(&self) -> DMatrix<f64> {
        let mut l = -self.adjacency.clone();
        for i in 0..self.n {
            l[(i, i)] = self.in_degree(i as u32 + 1);
        }
        l
    }

    /// `L + B`, nonsingular under Assumption 3.1.
    pub fn l_plus_b(&self) -> DMatrix<f64> {
        self.laplacian() + DMatrix::from_diagonal(&self.pins)
    }

    /// Per follower (index i - 1), the length of its shortest directed path from the
    /// leader, in links (1 for a pinned follower); `None` where there is none.
    pub fn leader_hops(&self) -> Vec<Option<u32>> {
        let mut hops = vec![None; self.n];
        let mut queue: std::collections::VecDeque<usize> =
            (0..self.n).filter(|&i| self.pins[i] > 0.0).collect();
        for &i in &queue {
            hops[i] = Some(1);
        }
        // Breadth first, so each follower is first reached along a shortest path.
        while let Some(j) = queue.pop_front() {
            let next = hops[j].map(|h| h + 1);
            for (i, h) in hops.iter_mut().enumerate() {
                if h.is_none() && self.adjacency[(i, j)] > 0.0 {
                    *h = next;
                    queue.push_back(i);
                }
            }
        }
        hops
    }

    /// Assumption 3.1/5.1: every follower is reachable from the leader along directed
    /// edges. The error names the followers that are not.
    pub fn check_spanning_tree(&self) -> Result<(), GraphError> {
        let unreachable: Vec<u32> = (1..=self.n as u32)
            .zip(self.leader_hops())
            .filter(|(_, h)| h.is_none())
            .map(|(i, _)| i)
            .collect();
        if unreachable.is_empty() {
            Ok(())
        } else {
            Err(GraphError::NoSpanningTree { unreachable })
        }
    }

    /// Eigenvalues of `L + B` (complex for a directed graph), in no particular order.
    pub fn l_plus_b_eigenvalues(&self) -> Vec<nalgebra::Complex<f64>> {
        self.l_plus_b()
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect()
    }

    /// Delay margin, s, of pinned single-integrator consensus with the same delay on the
    /// neighbours' and the own state, `x' = -(L+B)(x(t - tau) - x_0)` (THEORY.md 6):
    /// stable iff `tau < tau* = min over eigenvalues mu of L+B of (pi/2 - |arg mu|) / |mu|`
    /// (undirected graphs: `pi / (2 lambda_max)`, Olfati-Saber & Murray 2004). Infinite
    /// for an empty spectrum, which a validated graph never has.
    pub fn delay_margin(&self) -> f64 {
        self.l_plus_b_eigenvalues()
            .iter()
            .map(|mu| (std::f64::consts::FRAC_PI_2 - mu.arg().abs()) / mu.norm())
            .fold(f64::INFINITY, f64::min)
    }

    /// Lemma 3.1's `q = (L+B)^-1 1` alone (one LU solve, what a follower's start needs);
    /// an error without a spanning tree, or when `L + B` is singular in floating point
    /// (`q` not positive and finite).
    pub fn lyapunov_q(&self) -> Result<DVector<f64>, GraphError> {
        self.check_spanning_tree()?;
        self.l_plus_b()
            .lu()
            .solve(&DVector::from_element(self.n, 1.0))
            .filter(|q| q.iter().all(|qi| qi.is_finite() && *qi > 0.0))
            .ok_or(GraphError::Singular)
    }

    /// Lemma 3.1: `q = (L+B)^-1 1`, `p_i = 1/q_i`, `Q = P(L+B) + (L+B)^T P`.
    pub fn lyapunov(&self) -> Result<GraphLyapunov, GraphError> {
        let q = self.lyapunov_q()?;
        let lb = self.l_plus_b();
        let p = q.map(|qi| 1.0 / qi);
        let pm = DMatrix::from_diagonal(&p);
        let q_matrix = &pm * &lb + lb.transpose() * &pm;
        let q_min_eigenvalue = q_matrix.clone().symmetric_eigenvalues().min();
        Ok(GraphLyapunov {
            q,
            p,
            q_matrix,
            q_min_eigenvalue,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(from: u32, to: u32) -> Edge {
        Edge {
            from,
            to,
            weight: 1.0,
        }
    }
    fn pin(node: u32) -> Pin {
        Pin { node, gain: 1.0 }
    }

    /// THEORY.md's default digraph: 3->1, 1->2, 2->3, 2->4, 3->5, 4->5, leader pins 1 and 4.
    fn default_graph() -> Digraph {
        Digraph::new(
            5,
            &[e(3, 1), e(1, 2), e(2, 3), e(2, 4), e(3, 5), e(4, 5)],
            &[pin(1), pin(4)],
        )
        .unwrap()
    }

    #[test]
    fn l_plus_b_of_the_default_graph() {
        let g = default_graph();
        #[rustfmt::skip]
        let expected = DMatrix::from_row_slice(5, 5, &[
             2.0,  0.0, -1.0,  0.0,  0.0,
            -1.0,  1.0,  0.0,  0.0,  0.0,
             0.0, -1.0,  1.0,  0.0,  0.0,
             0.0, -1.0,  0.0,  2.0,  0.0,
             0.0,  0.0, -1.0, -1.0,  2.0,
        ]);
        assert_eq!(g.l_plus_b(), expected);
        assert_eq!(g.in_degree(5), 2.0);
        assert_eq!(g.in_neighbours(5), &[(3, 1.0), (4, 1.0)]);
    }

    #[test]
    fn leader_hops_are_shortest_paths_from_the_pins() {
        // Pins 1 and 4; 1 -> 2 -> 3 -> 1, 2 -> 4, 3 -> 5, 4 -> 5: 5 is two links from the
        // leader through 4, not four through 3.
        assert_eq!(
            default_graph().leader_hops(),
            vec![Some(1), Some(2), Some(3), Some(1), Some(2)]
        );
        let g = Digraph::new(3, &[e(1, 2)], &[pin(1)]).unwrap();
        assert_eq!(
            g.leader_hops(),
            vec![Some(1), Some(2), None],
            "3 is unreachable"
        );
    }

    #[test]
    fn delay_margin_of_an_undirected_path_is_pi_over_twice_lambda_max() {
        // 1 <-> 2, leader pins 1: L+B = [[2, -1], [-1, 1]], lambda_max = (3 + sqrt 5) / 2.
        let g = Digraph::new(2, &[e(1, 2), e(2, 1)], &[pin(1)]).unwrap();
        let lambda_max = (3.0 + 5f64.sqrt()) / 2.0;
        let want = std::f64::consts::PI / (2.0 * lambda_max);
        assert!(
            (g.delay_margin() - want).abs() < 1e-12,
            "{}",
            g.delay_margin()
        );
        // The default digraph has a complex pair from the 1 -> 2 -> 3 -> 1 cycle.
        let d = default_graph();
        assert!(d.l_plus_b_eigenvalues().iter().any(|mu| mu.im.abs() > 0.1));
        assert!(d.delay_margin() > 0.0 && d.delay_margin() < std::f64::consts::FRAC_PI_2);
    }

    #[test]
    fn lyapunov_vector_has_known_values() {
        // (L+B) q = 1 by hand: q1 = q2 - 1 = q3 - 2, 2 q1 - q3 = 1 -> q1 = 3, q2 = 4, q3 = 5,
        // q4 = (1 + q2)/2 = 2.5, q5 = (1 + q3 + q4)/2 = 4.25.
        let lyap = default_graph().lyapunov().unwrap();
        let expected_q = [3.0, 4.0, 5.0, 2.5, 4.25];
        for (got, want) in lyap.q.iter().zip(expected_q) {
            assert!((got - want).abs() < 1e-12, "q = {}", lyap.q);
        }
        for (pi, qi) in lyap.p.iter().zip(lyap.q.iter()) {
            assert!((pi * qi - 1.0).abs() < 1e-12);
        }
        assert!(lyap.q_min_eigenvalue > 0.0, "Q must be positive definite");
        assert!((lyap.q_matrix.clone() - lyap.q_matrix.transpose()).norm() < 1e-12);
    }

    #[test]
    fn undirected_path_has_positive_q() {
        let g = Digraph::new(3, &[e(1, 2), e(2, 1), e(2, 3), e(3, 2)], &[pin(1)]).unwrap();
        let l = g.lyapunov().unwrap();
        assert!(l.q_min_eigenvalue > 0.0);
    }

    #[test]
    fn missing_spanning_tree_names_the_nodes() {
        // Node 3 and 4 only talk to each other; nobody pins them.
        let g = Digraph::new(4, &[e(1, 2), e(3, 4), e(4, 3)], &[pin(1)]).unwrap();
        let err = g.check_spanning_tree().unwrap_err();
        assert_eq!(
            err,
            GraphError::NoSpanningTree {
                unreachable: vec![3, 4]
            }
        );
        assert!(err.to_string().contains("[3, 4]"));
        assert!(g.lyapunov().is_err());
    }

    /// A spanning tree whose `L + B` rounds to singular (a pin gain 1e-20 against weights
    /// of 1 on a 2-cycle: `d_1 + b_1 = 1` in floating point) is an error, not a panic; so
    /// is a graph too large for the hop count.
    #[test]
    fn a_numerically_singular_or_oversized_graph_is_refused() {
        let g = Digraph::new(
            2,
            &[e(1, 2), e(2, 1)],
            &[Pin {
                node: 1,
                gain: 1e-20,
            }],
        )
        .unwrap();
        assert!(g.check_spanning_tree().is_ok());
        assert_eq!(g.lyapunov_q().unwrap_err(), GraphError::Singular);
        assert!(g.lyapunov().is_err());
        assert_eq!(
            Digraph::new(MAX_NODES + 1, &[], &[pin(1)]).unwrap_err(),
            GraphError::TooMany { n: MAX_NODES + 1 }
        );
        let chain: Vec<Edge> = (1..MAX_NODES as u32).map(|i| e(i, i + 1)).collect();
        let g = Digraph::new(MAX_NODES, &chain, &[pin(1)]).unwrap();
        assert!(g.lyapunov_q().is_ok());
    }

    #[test]
    fn bad_descriptions_are_refused() {
        assert!(matches!(
            Digraph::new(2, &[e(1, 3)], &[pin(1)]),
            Err(GraphError::UnknownNode { node: 3, .. })
        ));
        assert!(matches!(
            Digraph::new(2, &[e(1, 1)], &[pin(1)]),
            Err(GraphError::SelfLoop {
                node: 1,
                entry: GraphEntry::Edge(0)
            })
        ));
        let nan = Edge {
            from: 1,
            to: 2,
            weight: f64::NAN,
        };
        assert!(matches!(
            Digraph::new(2, &[nan], &[pin(1)]),
            Err(GraphError::BadWeight { .. })
        ));
        let huge = Edge {
            weight: 1e308,
            ..e(1, 3)
        };
        assert_eq!(
            Digraph::new(3, &[huge, Edge { from: 2, ..huge }], &[pin(1), pin(2)]).unwrap_err(),
            GraphError::Overflow { node: 3 }
        );
        let twice = Digraph::new(2, &[e(1, 2), e(1, 2)], &[pin(1)]).unwrap_err();
        assert!(matches!(twice, GraphError::Duplicate { .. }));
        assert_eq!(twice.entry(), Some(GraphEntry::Edge(1)));
        let pin_of_3 = Digraph::new(2, &[e(1, 2)], &[pin(1), pin(3)]).unwrap_err();
        assert_eq!(pin_of_3.entry().map(|e| e.field()), Some("pins[1]".into()));
    }
}
