"""The coupling order of an SSP system, from each component's direct feed-through.

Each FMU's ``ModelStructure`` says which inputs every output depends on (an
output without ``dependencies`` depends on every input, as FMI says;
``no_feedthrough`` names outputs declared free of them instead).  Two graphs:

* the variable graph — a connection ``A.o -> B.i`` and, inside a component,
  ``i -> o`` for each direct feed-through; a cycle in it is an algebraic loop,
  refused at load with the cycle named (:func:`algebraic_loop`);
* the component graph — ``A -> B`` for a connection ``A.o -> B.i``, *hard*
  when ``A.o`` feeds through from an input of ``A`` (its value at ``t`` is not
  known before ``A`` has its inputs), *soft* when ``A.o`` depends on the state
  only.  The Gauss–Seidel order (:func:`gauss_seidel_order`) is a topological
  order of the hard edges, a component whose every predecessor is placed
  going first, then the SSD's order.
"""

from __future__ import annotations

from lbkan_fmu.errors import ConfigError

Var = tuple[str, str]


def feedthrough(md, inputs: set[str], blocked: set[str]) -> dict[str, set[str]]:
    """``{output name: the inputs it depends on directly}`` of one model description.

    ``inputs``: the component's input names; ``blocked``: outputs declared
    without feed-through (``no_feedthrough``).
    """
    out = {}
    listed = {u.variable.name: u for u in md.outputs}
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        if v.name in blocked:
            out[v.name] = set()
            continue
        u = listed.get(v.name)
        deps = None if u is None else u.dependencies
        out[v.name] = set(inputs) if deps is None else {d.name for d in deps if d.name in inputs}
    return out


def algebraic_loop(edges: dict[Var, set[Var]]) -> list[Var] | None:
    """A cycle of the variable graph ``edges`` (node -> successors), or None."""
    state: dict[Var, int] = {}      # 1 on the path, 2 done
    path: list[Var] = []

    def visit(node) -> list[Var] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def check_loops(file, connections, through: dict[str, dict[str, set[str]]]) -> None:
    """Refuse an algebraic loop: ``connections`` of (source, target) variables, ``through[c][o]`` inputs of o."""
    edges: dict[Var, set[Var]] = {}
    for src, dst in connections:
        edges.setdefault(src, set()).add(dst)
    for comp, outs in through.items():
        for o, ins in outs.items():
            for i in ins:
                edges.setdefault((comp, i), set()).add((comp, o))
    cycle = algebraic_loop(edges)
    if cycle:
        names = " -> ".join(f"{c}.{v}" for c, v in cycle)
        raise ConfigError(f"SSP {file}: algebraic loop (a cycle of direct feed-through): {names}; break it, or "
                          "name an output free of feed-through in [plant] no_feedthrough")


def gauss_seidel_order(names: list[str], connections, through) -> list[str]:
    """The components in Gauss–Seidel order (see the module docstring); ``names`` in SSD order."""
    hard: dict[str, set[str]] = {n: set() for n in names}
    soft: dict[str, set[str]] = {n: set() for n in names}
    for (a, o), (b, _) in connections:
        if a == b or a not in hard or b not in hard:
            continue
        (hard if through.get(a, {}).get(o) else soft)[b].add(a)
    placed: list[str] = []
    left = list(names)
    while left:
        ready = [n for n in left if hard[n] <= set(placed)]
        if not ready:       # a cycle of components without a variable-level loop: fewest unplaced first
            ready = sorted(left, key=lambda n: len(hard[n] - set(placed)))[:1]
        best = next((n for n in ready if (hard[n] | soft[n]) <= set(placed)), ready[0])
        placed.append(best)
        left.remove(best)
    return placed
