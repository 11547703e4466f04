//! Conformance suite for [`Planner`]: a route is a walk along edges from start to goal whose cost is
//! the sum of its edge costs and equals petgraph's Dijkstra distance under the planner's edge cost;
//! `None` exactly when the goal is unreachable; start = goal gives a one-node route of cost 0; the
//! cost-to-go field equals the Dijkstra distances, is 0 at the goal, infinite exactly where
//! unreachable, and satisfies `D_i ≤ c_ij + D_j` on every edge. The
//! [`planner_conformance!`](crate::planner_conformance) macro turns them into tests.

use std::panic::{AssertUnwindSafe, catch_unwind};

use petgraph::graph::NodeIndex;
use petgraph::visit::EdgeRef;
use proptest::test_runner::TestCaseError;
use topomap_traits::Planner;

use crate::graphs::{TestGraph, components, geometric, small_graph};

fn fail<T>(msg: String) -> Result<T, TestCaseError> {
    Err(TestCaseError::fail(msg))
}

fn guard<T>(name: &str, f: impl FnOnce() -> topomap_traits::Result<T>) -> Result<T, TestCaseError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => fail(format!("{name}: failed on valid input: {e}")),
        Err(_) => fail(format!("{name}: panicked")),
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0) || (a.is_infinite() && b.is_infinite())
}

/// Checks every property on graph `g` with goal and start drawn from `seed`; `cost` maps an edge's
/// similarity to the planner's edge cost (e.g. `1/S` for Dijkstra, `1` for BFS).
pub fn check_graph(
    p: &dyn for<'a> Planner<&'a TestGraph>,
    g: &TestGraph,
    cost: fn(f64) -> f64,
    seed: u64,
) -> Result<(), TestCaseError> {
    let n = g.node_count();
    if n == 0 {
        return Ok(());
    }
    let goal = NodeIndex::new((seed % n as u64) as usize);
    let start = NodeIndex::new(((seed / 7) % n as u64) as usize);
    let truth = petgraph::algo::dijkstra(g, goal, None, |e| cost(*e.weight()));
    let comp = components(g);
    // The field.
    let field = guard(p.name(), || p.cost_to_go(g, goal))?;
    if field.len() != n {
        return fail(format!(
            "{}: field of {} entries for {n} nodes",
            p.name(),
            field.len()
        ));
    }
    for (i, &d) in field.iter().enumerate() {
        let t = truth
            .get(&NodeIndex::new(i))
            .copied()
            .unwrap_or(f64::INFINITY);
        if !close(d, t) {
            return fail(format!(
                "{}: D[{i}] = {d}, Dijkstra {t} (goal {})",
                p.name(),
                goal.index()
            ));
        }
        if d.is_infinite() != (comp[i] != comp[goal.index()]) {
            return fail(format!(
                "{}: D[{i}] = {d} but reachability differs",
                p.name()
            ));
        }
    }
    for e in g.edge_references() {
        let (a, b, c) = (e.source().index(), e.target().index(), cost(*e.weight()));
        if field[a] > c + field[b] + 1e-9 * field[a].abs().max(1.0)
            || field[b] > c + field[a] + 1e-9 * field[b].abs().max(1.0)
        {
            return fail(format!(
                "{}: field violates D_i ≤ c_ij + D_j on edge {a}–{b}",
                p.name()
            ));
        }
    }
    // The route.
    let route = guard(p.name(), || p.plan(g, start, goal))?;
    let reachable = comp[start.index()] == comp[goal.index()];
    match route {
        None if reachable => {
            return fail(format!(
                "{}: no route {} → {} in one component",
                p.name(),
                start.index(),
                goal.index()
            ));
        }
        Some(_) if !reachable => return fail(format!("{}: a route between components", p.name())),
        None => {}
        Some(r) => {
            if r.nodes.first() != Some(&start) || r.nodes.last() != Some(&goal) {
                return fail(format!(
                    "{}: route {:?} does not run {} → {}",
                    p.name(),
                    r.nodes,
                    start.index(),
                    goal.index()
                ));
            }
            let mut sum = 0.0;
            for w in r.nodes.windows(2) {
                let Some(c) = g
                    .edges_connecting(w[0], w[1])
                    .map(|e| cost(*e.weight()))
                    .reduce(f64::min)
                else {
                    return fail(format!(
                        "{}: route steps {}→{} without an edge",
                        p.name(),
                        w[0].index(),
                        w[1].index()
                    ));
                };
                sum += c;
            }
            if !close(sum, r.cost) {
                return fail(format!(
                    "{}: route cost {} but its edges sum to {sum}",
                    p.name(),
                    r.cost
                ));
            }
            let best = truth.get(&start).copied().unwrap_or(f64::INFINITY);
            if !close(r.cost, best) {
                return fail(format!(
                    "{}: route cost {} > Dijkstra {best}",
                    p.name(),
                    r.cost
                ));
            }
            if start == goal && (r.nodes.len() != 1 || r.cost != 0.0) {
                return fail(format!("{}: start = goal gave {:?}", p.name(), r));
            }
        }
    }
    Ok(())
}

/// [`check_graph`] on the small graph of `seed` and on a 300-node geometric graph.
pub fn routes_and_fields(
    p: &dyn for<'a> Planner<&'a TestGraph>,
    cost: fn(f64) -> f64,
    seed: u64,
) -> Result<(), TestCaseError> {
    check_graph(p, &small_graph(seed, 14), cost, seed)?;
    check_graph(p, &small_graph(seed, 14), cost, seed.wrapping_mul(31))?; // other start / goal
    check_graph(p, &geometric(300, 0.09, seed), cost, seed)
}

/// Turns the planner properties into tests: `planner_conformance!(name, expr, cost)` with
/// `expr: impl for<'a> Planner<&'a TestGraph>` and `cost: fn(f64) -> f64` the edge cost of a
/// similarity.
#[macro_export]
macro_rules! planner_conformance {
    ($name:ident, $planner:expr, $cost:expr $(,)?) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            $crate::proptest::proptest! {
                #![proptest_config($crate::config_with_default_cases(64))]

                #[test]
                fn routes_and_fields(seed in 0u64..1_000_000) {
                    $crate::planner::routes_and_fields(&$planner, $cost, seed)?;
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use topomap_traits::{Result, Route};

    use super::*;

    /// Dijkstra by petgraph, route by walking the field downhill: honest.
    struct Honest {
        /// Returns a route one edge longer than needed when possible (a broken variant).
        detour: bool,
    }
    impl<'a> Planner<&'a TestGraph> for Honest {
        fn name(&self) -> &str {
            "honest"
        }
        fn plan(
            &self,
            g: &'a TestGraph,
            start: NodeIndex,
            goal: NodeIndex,
        ) -> Result<Option<Route<NodeIndex>>> {
            let d = self.cost_to_go(g, goal)?;
            if d[start.index()].is_infinite() {
                return Ok(None);
            }
            let mut nodes = vec![start];
            let mut cost = 0.0;
            let mut u = start;
            while u != goal {
                let (v, c) = g
                    .edges(u)
                    .map(|e| {
                        (
                            if e.source() == u {
                                e.target()
                            } else {
                                e.source()
                            },
                            1.0 / *e.weight(),
                        )
                    })
                    .min_by(|x, y| {
                        (x.1 + d[x.0.index()])
                            .total_cmp(&(y.1 + d[y.0.index()]))
                            .then(x.0.cmp(&y.0))
                    })
                    .ok_or_else(|| topomap_traits::Error::invalid("stuck"))?;
                if self.detour && nodes.len() == 1 && v != goal {
                    // Go there and back first.
                    nodes.extend([v, u]);
                    cost += 2.0 * c;
                }
                nodes.push(v);
                cost += c;
                u = v;
            }
            Ok(Some(Route { nodes, cost }))
        }
        fn cost_to_go(&self, g: &'a TestGraph, goal: NodeIndex) -> Result<Vec<f64>> {
            let m = petgraph::algo::dijkstra(g, goal, None, |e| 1.0 / *e.weight());
            Ok((0..g.node_count())
                .map(|i| m.get(&NodeIndex::new(i)).copied().unwrap_or(f64::INFINITY))
                .collect())
        }
    }

    fn inverse(s: f64) -> f64 {
        1.0 / s
    }

    crate::planner_conformance!(honest, Honest { detour: false }, super::inverse);

    #[test]
    fn suite_rejects_a_detour() {
        let broken = Honest { detour: true };
        assert!((0..100u64).any(|s| routes_and_fields(&broken, inverse, s).is_err()));
    }
}
