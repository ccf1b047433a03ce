"""Dependency order of the components and algebraic-loop detection.

Variable graph: an edge from each connected output to the input it feeds,
and inside each component from an input to every output that depends on it
directly (the FMU's declared ModelStructure/Outputs dependencies).  A cycle
in this graph is an algebraic loop.  The component order for Gauss-Seidel
is a topological order of the components in which A precedes B whenever an
output of A that feeds through from A's inputs is connected to B.
"""
def find_cycle(edges):
    """A cycle [n0, n1, ..., n0] in the directed graph {node: [successors]}, or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour = {n: WHITE for n in edges}
    for targets in list(edges.values()):
        for t in targets:
            colour.setdefault(t, WHITE)
    stack_path = []

    def visit(root):
        # iterative DFS keeping the current path for reporting
        stack = [(root, iter(edges.get(root, ())))]
        colour[root] = GREY
        stack_path.append(root)
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                colour[node] = BLACK
                stack.pop()
                stack_path.pop()
                continue
            if colour[nxt] == GREY:
                i = stack_path.index(nxt)
                return stack_path[i:] + [nxt]
            if colour[nxt] == WHITE:
                colour[nxt] = GREY
                stack_path.append(nxt)
                stack.append((nxt, iter(edges.get(nxt, ()))))
        return None

    for n in list(colour):
        if colour[n] == WHITE:
            cycle = visit(n)
            if cycle:
                return cycle
    return None


def variable_graph(links, feedthrough):
    """links: iterable of (src_comp, src_var, dst_comp, dst_var); feedthrough: {comp: {out: inputs}}.
    Nodes are (component, variable) pairs (names may contain '.')."""
    edges = {}
    for sc, sv, dc, dv in links:
        edges.setdefault((sc, sv), []).append((dc, dv))
    for comp, outs in feedthrough.items():
        for out, ins in outs.items():
            for i in ins:
                edges.setdefault((comp, i), []).append((comp, out))
    return edges


def cycle_text(cycle):
    """'a.x -> b.u -> ...' for a cycle of (component, variable) nodes."""
    return " -> ".join(f"{c}.{v}" for c, v in cycle)


def break_undeclared_loops(links, feedthrough, declared):
    """Delay links until no cycle runs through an output whose dependencies the FMU did not
    declare (FMI 2.0 reads no declaration as "depends on every input").

    links: [(src_comp, src_var, dst_comp, dst_var)]; declared: {comp: {output: bool}}.
    Returns (indices of the links to delay by one step, a remaining cycle or None): in each
    cycle, the link into the input of its first undeclared dependency edge is delayed; a
    cycle made only of declared feedthrough is a true algebraic loop and is returned.
    """
    active = dict(enumerate(links))
    delayed = []
    while True:
        cycle = find_cycle(variable_graph(active.values(), feedthrough))
        if cycle is None:
            return delayed, None
        pick = None
        for (ca, va), (cb, vb) in zip(cycle, cycle[1:]):
            if ca == cb and not declared.get(ca, {}).get(vb, True):     # inside one FMU
                pick = next(i for i, l in active.items() if (l[2], l[3]) == (ca, va))
                break
        if pick is None:
            return delayed, cycle
        delayed.append(pick)
        del active[pick]


def component_order(components, links, feedthrough):
    """(order, cyclic): components in Gauss-Seidel order; cyclic=True if the component graph
    has a cycle that the variable graph does not (then one sweep is not enough)."""
    succ = {c: set() for c in components}
    for sc, sv, dc, dv in links:
        if feedthrough.get(sc, {}).get(sv) and sc != dc:
            succ[sc].add(dc)
    indeg = {c: 0 for c in components}
    for c in components:
        for d in succ[c]:
            indeg[d] += 1
    order, ready = [], [c for c in components if indeg[c] == 0]
    remaining = list(components)
    while remaining:
        if not ready:       # a component-level cycle: break it at the first remaining component
            ready = [remaining[0]]
            indeg[remaining[0]] = 0
        ready.sort(key=components.index)     # keep the SSD order where the graph allows
        c = ready.pop(0)
        if c not in remaining:
            continue
        remaining.remove(c)
        order.append(c)
        for d in sorted(succ[c], key=components.index):
            indeg[d] -= 1
            if indeg[d] == 0 and d in remaining:
                ready.append(d)
    cyclic = find_cycle({c: list(s) for c, s in succ.items()}) is not None
    return order, cyclic
