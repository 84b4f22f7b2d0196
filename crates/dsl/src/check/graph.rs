//! The dependency graph of a stakeholder's definitions: cycles (reported with their path),
//! and the order in which lets and timers are evaluated.

use super::*;

impl Checker<'_, '_, '_> {
    pub(super) fn report_cycles(
        &mut self,
        defs: &[&ParamAst<'_>],
        adj: &[Vec<usize>],
        cyclic: &[usize],
    ) {
        if cyclic.is_empty() {
            return;
        }
        let in_set: Vec<bool> = {
            let mut v = vec![false; adj.len()];
            for &c in cyclic {
                v[c] = true;
            }
            v
        };
        for comp in strongly_connected(adj, &in_set) {
            let self_loop = comp.len() == 1 && adj[comp[0]].contains(&comp[0]);
            if comp.len() < 2 && !self_loop {
                continue;
            }
            // Report at the member written first.
            let Some(&start) = comp.iter().min_by_key(|&&n| defs[n].name.span.start) else {
                continue;
            };
            let name = &defs[start].name;
            if self_loop {
                self.sink
                    .error(
                        "E0205",
                        name.span,
                        format!("`{}` is defined in terms of itself", name.name),
                    )
                    .label("refers to itself")
                    .hint(
                        "a definition cannot read its own value; for a quantity that builds up \
                         over time use a `timer`",
                    );
                continue;
            }
            let path = cycle_path(adj, &comp, start);
            let mut names: Vec<&str> = path.iter().map(|&n| defs[n].name.name.as_str()).collect();
            if names.len() > 8 {
                let last = names[names.len() - 1];
                names.truncate(6);
                names.push("…");
                names.push(last);
            }
            self.sink
                .error(
                    "E0205",
                    name.span,
                    format!(
                        "`{}` is defined in terms of itself (a cycle of {} definitions)",
                        name.name,
                        comp.len()
                    ),
                )
                .label(format!("cycle: {}", names.join(" → ")))
                .hint("break the cycle: one of these must be computed without the others");
        }
    }

    // ---- expressions --------------------------------------------------------------------
}

/// Every name an expression mentions (not function names or named-argument labels).
pub(super) fn collect_names(e: &ast::Expr, out: &mut Vec<String>) {
    match &e.kind {
        ExprKind::Number { .. } | ExprKind::Bool(_) => {}
        ExprKind::Name(n) => out.push(n.clone()),
        ExprKind::Call { args, .. } => {
            for a in args {
                collect_names(&a.value, out);
            }
        }
        ExprKind::Neg { operand, .. } | ExprKind::Not { operand, .. } => {
            collect_names(operand, out)
        }
        ExprKind::Paren(inner) => collect_names(inner, out),
        ExprKind::Arith { first, rest } => {
            collect_names(first, out);
            for (_, _, x) in rest {
                collect_names(x, out);
            }
        }
        ExprKind::Compare { lhs, rhs, .. } => {
            collect_names(lhs, out);
            collect_names(rhs, out);
        }
        ExprKind::Logic { operands, .. } => {
            for o in operands {
                collect_names(o, out);
            }
        }
        ExprKind::If {
            cond,
            then,
            otherwise,
        } => {
            collect_names(cond, out);
            collect_names(then, out);
            collect_names(otherwise, out);
        }
    }
}

/// Kahn's algorithm, lowest index first among the ready nodes (deterministic). `adj[n]` lists
/// what `n` depends on. Returns the order and the nodes left over (on or behind a cycle).
pub(super) fn topo_order(adj: &[Vec<usize>]) -> (Vec<usize>, Vec<usize>) {
    let n = adj.len();
    let mut pending: Vec<usize> = adj.iter().map(Vec::len).collect();
    let mut dependents: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (node, deps) in adj.iter().enumerate() {
        for &d in deps {
            dependents[d].push(node);
        }
    }
    let mut ready: BTreeSet<usize> = (0..n).filter(|&i| pending[i] == 0).collect();
    let mut order = Vec::with_capacity(n);
    while let Some(node) = ready.pop_first() {
        order.push(node);
        for &m in &dependents[node] {
            pending[m] -= 1;
            if pending[m] == 0 {
                ready.insert(m);
            }
        }
    }
    let left = (0..n).filter(|&i| pending[i] > 0).collect();
    (order, left)
}

/// Tarjan's strongly connected components over the nodes in `in_set`, iteratively (a chain
/// of thousands of definitions must not exhaust the stack).
pub(super) fn strongly_connected(adj: &[Vec<usize>], in_set: &[bool]) -> Vec<Vec<usize>> {
    let n = adj.len();
    let mut index = vec![usize::MAX; n];
    let mut low = vec![0; n];
    let mut on_stack = vec![false; n];
    let mut stack = Vec::new();
    let mut out = Vec::new();
    let mut next = 0;
    for root in 0..n {
        if !in_set[root] || index[root] != usize::MAX {
            continue;
        }
        // (node, position in its adjacency list)
        let mut work = vec![(root, 0usize)];
        index[root] = next;
        low[root] = next;
        next += 1;
        stack.push(root);
        on_stack[root] = true;
        while let Some(&mut (v, ref mut pos)) = work.last_mut() {
            if *pos < adj[v].len() {
                let w = adj[v][*pos];
                *pos += 1;
                if !in_set[w] {
                    continue;
                }
                if index[w] == usize::MAX {
                    index[w] = next;
                    low[w] = next;
                    next += 1;
                    stack.push(w);
                    on_stack[w] = true;
                    work.push((w, 0));
                } else if on_stack[w] {
                    low[v] = low[v].min(index[w]);
                }
            } else {
                work.pop();
                if let Some(&(parent, _)) = work.last() {
                    low[parent] = low[parent].min(low[v]);
                }
                if low[v] == index[v] {
                    let mut comp = Vec::new();
                    while let Some(w) = stack.pop() {
                        on_stack[w] = false;
                        comp.push(w);
                        if w == v {
                            break;
                        }
                    }
                    comp.sort_unstable();
                    out.push(comp);
                }
            }
        }
    }
    out.sort();
    out
}

/// A shortest cycle through `start` inside one component: start → ... → start.
pub(super) fn cycle_path(adj: &[Vec<usize>], comp: &[usize], start: usize) -> Vec<usize> {
    let in_comp = |x: usize| comp.binary_search(&x).is_ok();
    let mut parent: HashMap<usize, usize> = HashMap::new();
    let mut queue = VecDeque::from([start]);
    while let Some(v) = queue.pop_front() {
        for &w in &adj[v] {
            if !in_comp(w) {
                continue;
            }
            if w == start {
                // Walk the BFS parents back from v to start, then turn it around.
                let mut path = Vec::new();
                let mut cur = v;
                while cur != start {
                    path.push(cur);
                    cur = parent.get(&cur).copied().unwrap_or(start);
                }
                path.push(start);
                path.reverse();
                path.push(start);
                return path;
            }
            if let std::collections::hash_map::Entry::Vacant(e) = parent.entry(w) {
                e.insert(v);
                queue.push_back(w);
            }
        }
    }
    vec![start, start]
}

/// Lets and timers in an order where each comes after what it reads. Lets are already
/// acyclic and timer conditions read no timers, so this always succeeds.
pub(super) fn eval_order(lets: &[IrLet], accs: &[IrAcc]) -> Vec<Node> {
    let nl = lets.len();
    let mut adj: Vec<Vec<usize>> = Vec::with_capacity(nl + accs.len());
    let deps_of = |e: &TExpr| {
        let mut d = Vec::new();
        e.visit_syms(&mut |s| match s {
            Sym::Let(i) => d.push(i),
            Sym::Acc(j) => d.push(nl + j),
            _ => {}
        });
        d.sort_unstable();
        d.dedup();
        d
    };
    for l in lets {
        adj.push(deps_of(&l.expr));
    }
    for a in accs {
        adj.push(deps_of(&a.cond));
    }
    let (order, _) = topo_order(&adj);
    order
        .into_iter()
        .map(|n| {
            if n < nl {
                Node::Let(n)
            } else {
                Node::Acc(n - nl)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topo_and_cycles() {
        // 0 <- 1 <- 2, and 3 <-> 4, 5 depends on 4.
        let adj = vec![vec![], vec![0], vec![1], vec![4], vec![3], vec![4]];
        let (order, left) = topo_order(&adj);
        assert_eq!(order, vec![0, 1, 2]);
        assert_eq!(left, vec![3, 4, 5]);
        let mut in_set = vec![false; 6];
        for l in left {
            in_set[l] = true;
        }
        let comps = strongly_connected(&adj, &in_set);
        assert!(comps.contains(&vec![3, 4]));
        assert!(comps.contains(&vec![5]));
        assert_eq!(cycle_path(&adj, &[3, 4], 3), vec![3, 4, 3]);
    }

    #[test]
    fn long_cycle_path_in_order() {
        // 0 -> 1 -> 2 -> 0 (each depends on the next).
        let adj = vec![vec![1], vec![2], vec![0]];
        assert_eq!(cycle_path(&adj, &[0, 1, 2], 0), vec![0, 1, 2, 0]);
    }

    #[test]
    fn deep_chain_does_not_overflow() {
        let n = 200_000;
        let mut adj: Vec<Vec<usize>> = (0..n).map(|i| vec![(i + 1) % n]).collect();
        adj[n - 1] = vec![0];
        let in_set = vec![true; n];
        let comps = strongly_connected(&adj, &in_set);
        assert_eq!(comps.len(), 1);
        assert_eq!(comps[0].len(), n);
    }
}
