//! The digraph of the links live at one instant (THEORY.md 5: intermittent links, link
//! timeouts): which followers still have a live path from the leader, and the graph
//! Lyapunov weights `p_i` of Lemma 3.1 formed over the live links only.
//!
//! Node 0 is the leader; a link `0 -> i` is the pin of follower i. All storage is
//! allocated in [`LiveGraph::new`]; updating never allocates, so the simulator can call it
//! on the per-step path whenever the set of live links changes.

/// The live links of a digraph of `n` followers and what follows from them.
#[derive(Clone, Debug)]
pub struct LiveGraph {
    n: usize,
    /// `a[(i-1) * n + (j-1)]` = `a_ij` while the link `j -> i` is live, else 0.
    a: Vec<f64>,
    /// `b[i-1]` = `b_i` while the pin of i is live, else 0.
    b: Vec<f64>,
    /// Followers with a live path from the leader.
    reached: Vec<bool>,
    /// `p_i` (Lemma 3.1 on the live links) of reached followers; NaN for the others.
    p: Vec<f64>,
    /// Workspace: DFS stack, reached indices, the `r x r` system and its right side.
    stack: Vec<usize>,
    index: Vec<usize>,
    m: Vec<f64>,
    rhs: Vec<f64>,
}

impl LiveGraph {
    /// `n` followers and no live link yet.
    pub fn new(n: usize) -> Self {
        LiveGraph {
            n,
            a: vec![0.0; n * n],
            b: vec![0.0; n],
            reached: vec![false; n],
            p: vec![f64::NAN; n],
            stack: Vec::with_capacity(n),
            index: Vec::with_capacity(n),
            m: vec![0.0; n * n],
            rhs: vec![0.0; n],
        }
    }

    /// Sets the weight of the link `from -> to` (`from = 0`: the pin of `to`) as it is now:
    /// `a_ij` or `b_i` while live, 0 while absent. Returns whether it changed; call
    /// [`LiveGraph::update`] after a change. Links outside the graph are ignored.
    pub fn set_link(&mut self, from: u32, to: u32, weight: f64) -> bool {
        let (n, i) = (self.n, to as usize);
        if i == 0 || i > n || from as usize > n {
            return false;
        }
        let cell = if from == 0 {
            &mut self.b[i - 1]
        } else {
            &mut self.a[(i - 1) * n + from as usize - 1]
        };
        let changed = *cell != weight;
        *cell = weight;
        changed
    }

    /// Recomputes which followers have a live path from the leader and, for those, `p_i`:
    /// `q_R = (L+B)_RR^-1 1` over the set R of reached followers (nonsingular: every node
    /// of R is reached from the leader inside R), `p_i = 1/q_i`. With every link live this
    /// is Lemma 3.1 on the whole graph.
    pub fn update(&mut self) {
        let n = self.n;
        self.reached.fill(false);
        self.stack.clear();
        for i in 0..n {
            if self.b[i] > 0.0 {
                self.reached[i] = true;
                self.stack.push(i);
            }
        }
        while let Some(j) = self.stack.pop() {
            for i in 0..n {
                if !self.reached[i] && self.a[i * n + j] > 0.0 {
                    self.reached[i] = true;
                    self.stack.push(i);
                }
            }
        }
        self.index.clear();
        self.index.extend((0..n).filter(|&i| self.reached[i]));
        let r = self.index.len();
        for (row, &i) in self.index.iter().enumerate() {
            let d: f64 = self.a[i * n..(i + 1) * n].iter().sum();
            for (col, &j) in self.index.iter().enumerate() {
                self.m[row * r + col] = if i == j {
                    d + self.b[i]
                } else {
                    -self.a[i * n + j]
                };
            }
            self.rhs[row] = 1.0;
        }
        solve_in_place(&mut self.m[..r * r], &mut self.rhs[..r]);
        self.p.fill(f64::NAN);
        for (row, &i) in self.index.iter().enumerate() {
            self.p[i] = 1.0 / self.rhs[row];
        }
    }

    /// Whether follower `i` has a live path from the leader (as of the last update).
    pub fn reaches(&self, i: u32) -> bool {
        self.reached.get(i as usize - 1).copied().unwrap_or(false)
    }

    /// `p_i` over the live links (as of the last update); `None` for a follower without a
    /// live path from the leader, where Lemma 3.1 does not apply.
    pub fn p(&self, i: u32) -> Option<f64> {
        self.p
            .get(i as usize - 1)
            .copied()
            .filter(|p| p.is_finite())
    }
}

/// Solves `m x = rhs` (`m` row-major `r x r`) by Gaussian elimination with partial
/// pivoting, leaving `x` in `rhs`. `m` is a nonsingular M-matrix here, so no pivot is 0.
fn solve_in_place(m: &mut [f64], rhs: &mut [f64]) {
    let r = rhs.len();
    for k in 0..r {
        let pivot = (k..r)
            .max_by(|&x, &y| m[x * r + k].abs().total_cmp(&m[y * r + k].abs()))
            .unwrap_or(k);
        if pivot != k {
            for c in 0..r {
                m.swap(k * r + c, pivot * r + c);
            }
            rhs.swap(k, pivot);
        }
        let d = m[k * r + k];
        for row in k + 1..r {
            let f = m[row * r + k] / d;
            if f != 0.0 {
                for c in k..r {
                    m[row * r + c] -= f * m[k * r + c];
                }
                rhs[row] -= f * rhs[k];
            }
        }
    }
    for k in (0..r).rev() {
        let tail: f64 = (k + 1..r).map(|c| m[k * r + c] * rhs[c]).sum();
        rhs[k] = (rhs[k] - tail) / m[k * r + k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{Digraph, Edge, Pin};

    #[test]
    fn all_live_is_lemma_3_1_and_a_cut_isolates_the_downstream_nodes() {
        let edges = [(3, 1), (1, 2), (2, 3), (2, 4), (3, 5), (4, 5)];
        let g = Digraph::new(
            5,
            &edges.map(|(from, to)| Edge {
                from,
                to,
                weight: 1.0,
            }),
            &[Pin { node: 1, gain: 1.0 }, Pin { node: 4, gain: 1.0 }],
        )
        .unwrap();
        let lemma = g.lyapunov().unwrap();
        let mut live = LiveGraph::new(5);
        for (from, to, w) in g.links() {
            assert!(live.set_link(from, to, w));
        }
        live.update();
        for i in 1..=5 {
            assert!(live.reaches(i));
            let p = live.p(i).unwrap();
            assert!((p - lemma.p[i as usize - 1]).abs() < 1e-12, "p_{i} = {p}");
        }
        // Cut the pin of node 1 and the edge 2 -> 4: only node 4 and node 5 stay reached.
        live.set_link(0, 1, 0.0);
        live.set_link(2, 4, 0.0);
        live.update();
        let reached: Vec<bool> = (1..=5).map(|i| live.reaches(i)).collect();
        assert_eq!(reached, [false, false, false, true, true]);
        assert_eq!(live.p(1), None);
        // Node 4 alone with b_4 = 1: q_4 = 1; node 5 has d_5 = 2: q_5 = (1 + q_4) / 2 = 1.
        assert!((live.p(4).unwrap() - 1.0).abs() < 1e-12);
        assert!((live.p(5).unwrap() - 1.0).abs() < 1e-12);
    }
}
