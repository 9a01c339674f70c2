//! The communication graph: weighted undirected edges between agents plus the leader's pinning
//! gains, the Laplacian L, K = L + P_G, its spectrum, and Property 1 (K > 0) with reachability.
//!
//! Agents are 0-based here; scenario files and messages number them from 1 (agent k = sysid k).

use nalgebra::{DMatrix, SymmetricEigen};
use std::fmt;

/// Why a graph is not usable by the formation controller.
#[derive(Debug, Clone, PartialEq)]
pub enum GraphError {
    /// An edge names an agent index `>= n` (0-based).
    AgentOutOfRange {
        /// Index of the offending edge.
        edge: usize,
        /// The agent named.
        agent: usize,
        /// Agents in the graph.
        agents: usize,
    },
    /// An edge from an agent to itself (a Laplacian ignores it, so it is surely a typo).
    SelfLoop {
        /// Index of the edge.
        edge: usize,
        /// The agent.
        agent: usize,
    },
    /// A weight that is not finite and > 0.
    BadWeight {
        /// Index of the edge.
        edge: usize,
        /// The weight.
        weight: f64,
    },
    /// The same unordered pair given twice.
    DuplicateEdge {
        /// Index of the repeated edge.
        edge: usize,
        /// Index of its first occurrence.
        first: usize,
    },
    /// `pinning` does not have one entry per agent.
    PinningLength {
        /// Number of agents.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// A pinning gain that is not finite and >= 0.
    BadPinning {
        /// The agent.
        agent: usize,
        /// Its pinning gain.
        weight: f64,
    },
    /// Property 1 fails: these agents (0-based) have no path to any pinned agent, so
    /// L + P_G is singular and they never learn the reference.
    Unreachable {
        /// The agents that never learn the reference.
        agents: Vec<usize>,
    },
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GraphError::AgentOutOfRange { edge, agent, agents } => write!(
                f,
                "edge {edge} names agent {} but there are only {agents} agents (numbered 1..={agents})",
                agent + 1
            ),
            GraphError::SelfLoop { edge, agent } => {
                write!(f, "edge {edge} connects agent {} to itself", agent + 1)
            }
            GraphError::BadWeight { edge, weight } => {
                write!(f, "edge {edge} has weight {weight}; weights must be finite and > 0")
            }
            GraphError::DuplicateEdge { edge, first } => {
                write!(f, "edge {edge} repeats edge {first} (edges are undirected)")
            }
            GraphError::PinningLength { expected, got } => write!(
                f,
                "pinning has {got} entries; expected one per agent ({expected})"
            ),
            GraphError::BadPinning { agent, weight } => write!(
                f,
                "pinning gain of agent {} is {weight}; pinning gains must be finite and >= 0",
                agent + 1
            ),
            GraphError::Unreachable { agents } => {
                let names: Vec<String> = agents.iter().map(|a| (a + 1).to_string()).collect();
                write!(
                    f,
                    "Property 1 fails (L + P_G is not positive definite): agent(s) {} are not \
                     connected to any pinned agent, so they never see the reference",
                    names.join(", ")
                )
            }
        }
    }
}

impl std::error::Error for GraphError {}

/// One undirected weighted edge (0-based agents).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// One end.
    pub i: usize,
    /// The other end.
    pub j: usize,
    /// Weight a_ij > 0.
    pub w: f64,
}

/// Named topologies with unit weights (the `kind` shorthand of scenario files).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topology {
    /// 1-2-3-...-N.
    Path,
    /// 1-2-...-N-1.
    Ring,
    /// Agent 1 is the hub.
    Star,
    /// Every pair.
    Complete,
}

impl Topology {
    /// The edges of this topology on `n` agents, all with weight `w`.
    pub fn edges(self, n: usize, w: f64) -> Vec<Edge> {
        let mut e = Vec::new();
        match self {
            Topology::Path => (1..n).for_each(|k| e.push(Edge { i: k - 1, j: k, w })),
            Topology::Ring => {
                (1..n).for_each(|k| e.push(Edge { i: k - 1, j: k, w }));
                if n > 2 {
                    e.push(Edge { i: n - 1, j: 0, w });
                }
            }
            Topology::Star => (1..n).for_each(|k| e.push(Edge { i: 0, j: k, w })),
            Topology::Complete => {
                for i in 0..n {
                    for j in i + 1..n {
                        e.push(Edge { i, j, w });
                    }
                }
            }
        }
        e
    }
}

/// A validated graph: undirected weighted edges, pinning gains w_0i, Property 1 holds.
#[derive(Debug, Clone)]
pub struct Graph {
    n: usize,
    edges: Vec<Edge>,
    pinning: Vec<f64>,
    /// Per agent: (neighbour, w_ij), both directions of every edge.
    neighbours: Vec<Vec<(usize, f64)>>,
}

impl Graph {
    /// Build and check a graph on `n` agents.
    ///
    /// # Errors
    /// Any [`GraphError`]: a bad edge or weight, a pinning list of the wrong length, or agents
    /// unreachable from every pinned agent (Property 1).
    pub fn new(n: usize, edges: Vec<Edge>, pinning: Vec<f64>) -> Result<Graph, GraphError> {
        if pinning.len() != n {
            return Err(GraphError::PinningLength {
                expected: n,
                got: pinning.len(),
            });
        }
        for (agent, &weight) in pinning.iter().enumerate() {
            if !(weight.is_finite() && weight >= 0.0) {
                return Err(GraphError::BadPinning { agent, weight });
            }
        }
        let mut neighbours = vec![Vec::new(); n];
        // First edge index of each unordered pair: duplicate detection in O(E) instead of
        // scanning all earlier edges (quadratic: 157 ms at 12,500 edges).
        let mut seen: std::collections::HashMap<(usize, usize), usize> =
            std::collections::HashMap::with_capacity(edges.len());
        for (k, e) in edges.iter().enumerate() {
            for agent in [e.i, e.j] {
                if agent >= n {
                    return Err(GraphError::AgentOutOfRange {
                        edge: k,
                        agent,
                        agents: n,
                    });
                }
            }
            if e.i == e.j {
                return Err(GraphError::SelfLoop {
                    edge: k,
                    agent: e.i,
                });
            }
            if !(e.w.is_finite() && e.w > 0.0) {
                return Err(GraphError::BadWeight {
                    edge: k,
                    weight: e.w,
                });
            }
            if let Some(&first) = seen.get(&(e.i.min(e.j), e.i.max(e.j))) {
                return Err(GraphError::DuplicateEdge { edge: k, first });
            }
            seen.insert((e.i.min(e.j), e.i.max(e.j)), k);
            neighbours[e.i].push((e.j, e.w));
            neighbours[e.j].push((e.i, e.w));
        }
        let g = Graph {
            n,
            edges,
            pinning,
            neighbours,
        };
        let unreachable = g.unreachable();
        if !unreachable.is_empty() {
            return Err(GraphError::Unreachable {
                agents: unreachable,
            });
        }
        Ok(g)
    }

    /// Number of agents.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True for a graph without agents.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The edges, as given.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Pinning gains w_0i (the leader's link to agent i).
    pub fn pinning(&self) -> &[f64] {
        &self.pinning
    }

    /// Neighbours of agent `i` with their weights w_ij.
    pub fn neighbours(&self, i: usize) -> &[(usize, f64)] {
        &self.neighbours[i]
    }

    /// Agents (0-based, ascending) with no path to any agent of positive pinning gain. For an
    /// undirected graph, K = L + P_G > 0 exactly when this is empty: each connected component
    /// contributes a zero eigenvalue (its indicator vector) unless it holds a pinned agent.
    pub fn unreachable(&self) -> Vec<usize> {
        let mut seen = vec![false; self.n];
        let mut stack: Vec<usize> = (0..self.n).filter(|&i| self.pinning[i] > 0.0).collect();
        for &i in &stack {
            seen[i] = true;
        }
        while let Some(i) = stack.pop() {
            for &(j, _) in &self.neighbours[i] {
                if !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        (0..self.n).filter(|&i| !seen[i]).collect()
    }

    /// Property 1 on the graph induced by the agents with `alive[i]` (what is left after some
    /// vehicles were lost): the alive agents (0-based, ascending) with no path through alive
    /// agents to an alive agent of positive pinning gain. Empty means K restricted to the alive
    /// agents is still > 0, by the same component argument as [`Graph::unreachable`].
    /// Agents beyond `alive.len()` count as lost.
    pub fn unreachable_among(&self, alive: &[bool]) -> Vec<usize> {
        let is_alive = |i: usize| alive.get(i).copied().unwrap_or(false);
        let mut seen = vec![false; self.n];
        let mut stack: Vec<usize> = (0..self.n)
            .filter(|&i| is_alive(i) && self.pinning[i] > 0.0)
            .collect();
        for &i in &stack {
            seen[i] = true;
        }
        while let Some(i) = stack.pop() {
            for &(j, _) in &self.neighbours[i] {
                if is_alive(j) && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        (0..self.n).filter(|&i| is_alive(i) && !seen[i]).collect()
    }

    /// Eigenvalues (ascending) of K = L + P_G of the graph induced by the alive agents.
    pub fn k_eigenvalues_among(&self, alive: &[bool]) -> Vec<f64> {
        let idx: Vec<usize> = (0..self.n)
            .filter(|&i| alive.get(i).copied().unwrap_or(false))
            .collect();
        if idx.is_empty() {
            return Vec::new();
        }
        let mut k = DMatrix::<f64>::zeros(idx.len(), idx.len());
        for (a, &i) in idx.iter().enumerate() {
            k[(a, a)] += self.pinning[i];
            for &(j, w) in &self.neighbours[i] {
                if let Some(b) = idx.iter().position(|&x| x == j) {
                    k[(a, a)] += w;
                    k[(a, b)] -= w;
                }
            }
        }
        let mut ev: Vec<f64> = SymmetricEigen::new(k).eigenvalues.iter().copied().collect();
        ev.sort_by(f64::total_cmp);
        ev
    }

    /// The weighted Laplacian L (degree minus adjacency).
    pub fn laplacian(&self) -> DMatrix<f64> {
        let mut l = DMatrix::zeros(self.n, self.n);
        for e in &self.edges {
            l[(e.i, e.j)] -= e.w;
            l[(e.j, e.i)] -= e.w;
            l[(e.i, e.i)] += e.w;
            l[(e.j, e.j)] += e.w;
        }
        l
    }

    /// The pinning matrix P_G = diag(w_01, ..., w_0N).
    pub fn pinning_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&self.pinning))
    }

    /// K = L + P_G, the matrix of Property 1 and of the loop (L + P_G) (x) Sigma_c Sigma.
    pub fn k_matrix(&self) -> DMatrix<f64> {
        self.laplacian() + self.pinning_matrix()
    }

    /// Eigenvalues of K, ascending (K is symmetric, so they are real).
    pub fn k_eigenvalues(&self) -> Vec<f64> {
        let mut ev: Vec<f64> = SymmetricEigen::new(self.k_matrix())
            .eigenvalues
            .iter()
            .copied()
            .collect();
        ev.sort_by(f64::total_cmp);
        ev
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leader_on_first(n: usize) -> Vec<f64> {
        let mut p = vec![0.0; n];
        p[0] = 1.0;
        p
    }

    #[test]
    fn path_eigenvalues_match_ni_theory() {
        // NI_THEORY §3.3: path 1-2-3-4-5-6, leader -> agent 1.
        let g = Graph::new(6, Topology::Path.edges(6, 1.0), leader_on_first(6)).unwrap();
        let ev = g.k_eigenvalues();
        let want = [0.058, 0.503, 1.291, 2.241, 3.136, 3.771];
        for (a, b) in ev.iter().zip(want) {
            assert!((a - b).abs() < 1e-3, "{ev:?}");
        }
    }

    #[test]
    fn duplicate_edges_name_both_indices_in_either_orientation() {
        let e = |i, j| Edge { i, j, w: 1.0 };
        let err = Graph::new(3, vec![e(0, 1), e(1, 2), e(2, 1)], leader_on_first(3)).unwrap_err();
        assert_eq!(err, GraphError::DuplicateEdge { edge: 2, first: 1 });
        let err = Graph::new(3, vec![e(1, 0), e(1, 2), e(0, 1)], leader_on_first(3)).unwrap_err();
        assert_eq!(err, GraphError::DuplicateEdge { edge: 2, first: 0 });
        // Same endpoints, different pairs: fine.
        assert!(Graph::new(3, vec![e(0, 1), e(0, 2), e(1, 2)], leader_on_first(3)).is_ok());
    }

    #[test]
    fn ring_and_star_lambda_max() {
        let r = Graph::new(6, Topology::Ring.edges(6, 1.0), leader_on_first(6)).unwrap();
        assert!((r.k_eigenvalues()[5] - 4.278).abs() < 1e-3);
        let s = Graph::new(6, Topology::Star.edges(6, 1.0), leader_on_first(6)).unwrap();
        assert!((s.k_eigenvalues()[5] - 6.854).abs() < 1e-3);
    }

    #[test]
    fn unreachable_agents_are_named() {
        // 1-2-3 pinned at 1, 4-5 isolated pair, 6 alone.
        let edges = vec![
            Edge { i: 0, j: 1, w: 1.0 },
            Edge { i: 1, j: 2, w: 1.0 },
            Edge { i: 3, j: 4, w: 1.0 },
        ];
        let err = Graph::new(6, edges, leader_on_first(6)).unwrap_err();
        assert_eq!(
            err,
            GraphError::Unreachable {
                agents: vec![3, 4, 5]
            }
        );
        assert!(err.to_string().contains("agent(s) 4, 5, 6"));
    }

    #[test]
    fn losing_agents_rechecks_property1_on_the_rest() {
        // Path 1-2-3-4, leader -> 1. Losing 4 keeps 1-2-3 connected to the leader; losing 2
        // cuts 3 and 4 off; losing 1 (the only pinned agent) cuts everyone off.
        let g = Graph::new(4, Topology::Path.edges(4, 1.0), leader_on_first(4)).unwrap();
        assert!(g.unreachable_among(&[true, true, true, false]).is_empty());
        assert_eq!(g.unreachable_among(&[true, false, true, true]), vec![2, 3]);
        assert_eq!(
            g.unreachable_among(&[false, true, true, true]),
            vec![1, 2, 3]
        );
        assert_eq!(g.unreachable_among(&[true; 4]), g.unreachable());
        // K of path 1-2-3 pinned at 1: the closed form 2 - 2 cos((2k - 1) pi / 7), k = 1..3.
        let ev = g.k_eigenvalues_among(&[true, true, true, false]);
        for (k, e) in ev.iter().enumerate() {
            let want =
                2.0 - 2.0 * ((2.0 * (k as f64 + 1.0) - 1.0) * std::f64::consts::PI / 7.0).cos();
            assert!((e - want).abs() < 1e-12, "{ev:?}");
        }
        // Broken graph: a zero eigenvalue (the cut-off component 3-4 has no pinning).
        assert!(g.k_eigenvalues_among(&[true, false, true, true])[0].abs() < 1e-12);
    }

    #[test]
    fn property1_boundary_smallest_eigenvalue_positive() {
        // A tiny pinning gain still makes K > 0; zero makes it singular (and is rejected).
        let mut p = vec![0.0; 3];
        p[2] = 1e-9;
        let g = Graph::new(3, Topology::Path.edges(3, 1.0), p).unwrap();
        assert!(g.k_eigenvalues()[0] > 0.0);
        assert!(Graph::new(3, Topology::Path.edges(3, 1.0), vec![0.0; 3]).is_err());
    }
}
