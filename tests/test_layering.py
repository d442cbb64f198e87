"""Imports run one way: the ``ast`` imports of every module (lazy ones inside functions too) form no cycle
and follow the layering of the README's Design section.

- ``lbkan_fmu`` (the controllers and their maths) imports none of ``plants``, ``cosim``, ``fmus``;
- ``plants`` imports from ``lbkan_fmu`` only ``errors`` and ``jit``, and never ``cosim``;
- ``fmus`` never imports ``cosim`` or ``plants``;
- inside ``cosim`` a module imports its own sub-package or lower ones only, in the order
  errors < config < loop < storage < run < studies < analysis < cli.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lbkan_fmu", "plants", "fmus", "cosim")
COSIM_ORDER = ("errors", "config", "loop", "storage", "run", "studies", "analysis", "cli")
PLANTS_MAY_USE = ("lbkan_fmu.errors", "lbkan_fmu.jit")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    """Every Python module of the four packages, by dotted name (build outputs and C sources have none)."""
    found = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if "__pycache__" not in path.parts:
                found[module_name(path)] = path
    return found


def imports(name: str, path: Path, known) -> list[tuple[str, int]]:
    """``(imported module, line)`` for every import in the module, at any depth, of a known module.

    Relative imports are resolved against the module's package; ``from pkg import x`` names the
    module ``pkg.x`` when that is a module, else ``pkg``.
    """
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for target in targets:
            # ``import a.b.c`` of a module we do not list (a name inside it): its nearest listed parent
            while target and target not in known and "." in target:
                target = target.rpartition(".")[0]
            if target in known and target != name:
                out.append((target, node.lineno))
    return out


@pytest.fixture(scope="module")
def graph():
    known = modules()
    return known, {name: imports(name, path, known) for name, path in known.items()}


def top(name: str) -> str:
    return name.split(".")[0]


def cosim_layer(name: str) -> int | None:
    """Position of a cosim module's sub-package in :data:`COSIM_ORDER` (``cosim`` itself: the bottom)."""
    parts = name.split(".")
    if parts[0] != "cosim":
        return None
    if len(parts) == 1:
        return 0
    if parts[1] == "__main__":
        return len(COSIM_ORDER) - 1
    return COSIM_ORDER.index(parts[1]) if parts[1] in COSIM_ORDER else None


def violation(src: str, dst: str) -> str | None:
    """Why the import ``src -> dst`` goes against the layering, or None."""
    s, d = top(src), top(dst)
    if s == "lbkan_fmu" and d in ("plants", "cosim", "fmus"):
        return f"lbkan_fmu imports no {d}"
    if s == "plants":
        if d == "cosim":
            return "plants never imports cosim"
        if d == "lbkan_fmu" and not any(dst == ok or dst.startswith(ok + ".") for ok in PLANTS_MAY_USE):
            return f"plants imports from lbkan_fmu only {' and '.join(PLANTS_MAY_USE)}"
    if s == "fmus" and d in ("cosim", "plants"):
        return f"fmus never imports {d}"
    if s == d == "cosim":
        ls, ld = cosim_layer(src), cosim_layer(dst)
        if ls is None or ld is None:
            return f"every cosim module is in one of {', '.join(COSIM_ORDER)}"
        if ld > ls:
            return f"cosim.{COSIM_ORDER[ls]} may not import the higher cosim.{COSIM_ORDER[ld]}"
    return None


def test_every_package_is_seen(graph):
    known, edges = graph
    assert {top(m) for m in known} == set(PACKAGES)
    # the walk finds lazy imports inside functions: the CLI imports its subcommands' modules lazily
    assert any(d.startswith("cosim.studies") for d, _ in edges["cosim.cli"])


def test_imports_follow_the_layering(graph):
    known, edges = graph
    bad = [f"{known[s].relative_to(ROOT)}:{line}: {s} -> {d} ({why})"
           for s, out in edges.items() for d, line in out if (why := violation(s, d))]
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_no_import_cycle(graph):
    known, edges = graph
    succ = {s: sorted({d for d, _ in out}) for s, out in edges.items()}
    line = {(s, d): n for s, out in edges.items() for d, n in reversed(out)}
    state, stack, cycles = {}, [], []

    def visit(m):                                   # depth-first search; a back edge closes a cycle
        state[m] = "open"
        stack.append(m)
        for d in succ[m]:
            if state.get(d) == "open":
                cyc = stack[stack.index(d):] + [d]
                cycles.append(" -> ".join(f"{a} ({known[a].relative_to(ROOT)}:{line[a, b]})"
                                          for a, b in zip(cyc, cyc[1:])) + f" -> {d}")
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = "done"

    for m in sorted(succ):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("src, dst, ok", [
    ("lbkan_fmu.linear.design", "plants.four_state", False),
    ("plants.fmu.plant", "lbkan_fmu.errors", True),
    ("plants.four_state", "lbkan_fmu.jit", True),
    ("plants.four_state", "lbkan_fmu.controller", False),
    ("fmus.export.build", "lbkan_fmu.controller", True),
    ("fmus.build", "plants.fmu.plant", False),
    ("cosim.run.runner", "cosim.storage.init_files", True),
    ("cosim.run.runner", "cosim.studies.init_search", False),
    ("cosim.analysis.plots", "cosim.analysis.figures", True),
    ("cosim.cli", "cosim.analysis.plots", True),
    ("cosim.errors", "cosim.config.scenario", False),
])
def test_the_rules_themselves(src, dst, ok):
    assert (violation(src, dst) is None) is ok
