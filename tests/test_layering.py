"""Imports run one way, and no module reaches into another's private parts.

The ``ast`` imports of every module (lazy ones inside functions too) form no cycle
and follow the layering of the README's Design section.

- ``lbkan_fmu`` (the controllers and their maths) imports none of ``plants``, ``cosim``, ``fmus``;
- ``plants`` imports from ``lbkan_fmu`` only ``errors`` and ``jit``, and never ``cosim``;
- ``fmus`` never imports ``cosim`` or ``plants``;
- inside ``cosim`` a module imports its own sub-package or lower ones only, in the order
  errors < config < loop < storage < run < studies < analysis < cli;
- no module uses another module's private (``_name``) attributes or imports its private names
  (:func:`test_no_reach_into_private_parts`; the rule and its listed exceptions are beside it).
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
    ("fmus.export.package_fmu", "lbkan_fmu.controller", True),
    ("fmus.build_fmus", "plants.fmu.plant", False),
    ("cosim.run.runner", "cosim.storage.init_files", True),
    ("cosim.run.runner", "cosim.studies.init_search", False),
    ("cosim.analysis.plots", "cosim.analysis.figures", True),
    ("cosim.cli", "cosim.analysis.plots", True),
    ("cosim.errors", "cosim.config.scenario", False),
])
def test_the_rules_themselves(src, dst, ok):
    assert (violation(src, dst) is None) is ok


# ---------------------------------------------------------------- no reach into another module's private parts
#
# A leading underscore says "this module's business".  The rule, on the ``ast`` of every module:
#
# - ``x._y`` (an attribute read, call or assignment; also ``getattr``/``setattr``/``hasattr`` with a literal
#   ``"_y"``) is allowed when ``x`` is ``self`` or ``cls``, or when ``_y`` is a private name that a class
#   *of the same module* defines (a method, a class attribute or a ``self._y = ...`` in one of its methods):
#   the module then reaches into its own objects (a helper function handing one of its classes around).
#   It cannot tell types, so a name that two modules both define is judged by the name: kept simple on
#   purpose, it catches every reach across modules whose name the reaching module does not define itself.
# - ``from m import _y`` is never allowed (the module would become another's private user).
# - Dunder names (``__init__``, ``__class__`` ...) are not private.
#
# Documented underscore APIs, allowed everywhere, each with why:
DOCUMENTED_UNDERSCORE = {
    "_replace": "namedtuple's documented method (a copy with fields replaced)",
    "_fields": "namedtuple's documented attribute (the field names)",
    "_asdict": "namedtuple's documented method",
    "_make": "namedtuple's documented class method",
    "_exit": "os._exit, documented: leave without the interpreter's shutdown (cosim.cli, after flushing)",
}
# Third-party internals that must be used, by (module, name), each with why:
THIRD_PARTY_INTERNALS = {
    ("lbkan_fmu.jit", "_HAVE_YAML"): "numba.core.config: numba imports yaml only to read .numba_config.yaml; "
                                     "the lazy stand-in must be flagged present, and numba has no public switch",
    ("lbkan_fmu.jit", "_do_install"): "numba.core.externals.c_math_functions: the hook where numba binds the C "
                                      "math functions; wrapped to rebind exp & co. to glibc's current versions",
    ("lbkan_fmu.jit", "_installed"): "the same numba installer's flag: whether those bindings are already made",
    ("lbkan_fmu.numba_load", "_library_class"): "numba.core.codegen.JITCPUCodegen: the class numba makes its JIT "
                                                  "libraries of; set to one that parses the linking IR of a cache "
                                                  "load only when a compile links it (35 ms of a run's start)",
    ("lbkan_fmu.numba_load", "_engine"): "numba's JIT engine of a codegen, whose list of defined symbols a load fills",
    ("lbkan_fmu.numba_load", "_defined_symbols"): "that list: filled from the names saved beside the entry, "
                                                    "what numba takes from the parsed IR",
    ("lbkan_fmu.numba_load", "_load_overload"): "numba.core.caching.Cache: the load itself, which the project's "
                                                "load_overload calls without numba's compiler set-up before it",
    ("lbkan_fmu.numba_load", "_guard_against_spurious_io_errors"): "the same Cache's guard around a load, kept",
    ("cosim.cli.process", "_run_exitfuncs"): "atexit's runner: the CLI leaves by os._exit (no interpreter shutdown, "
                                     "which can hang on Dask threads), so it runs the exit functions itself first",
}


def _own_private_names(tree: ast.Module) -> set[str]:
    """The private names the module's classes define: methods, class attributes, ``self._x = ...``."""
    names = set()
    for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
        for stmt in cls.body:
            targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target] if isinstance(
                stmt, ast.AnnAssign) else []
            names.update(t.id for t in targets if isinstance(t, ast.Name))
        for node in ast.walk(cls):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                names.add(node.name)
            elif (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
                  and isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                names.add(node.attr)
    return {n for n in names if _private(n)}


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_reaches(name: str, path: Path) -> list[str]:
    """``"line: what"`` for every reach of the module into another module's private names."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    own = _own_private_names(tree)

    def allowed(attr: str) -> bool:
        return attr in own or attr in DOCUMENTED_UNDERSCORE or (name, attr) in THIRD_PARTY_INTERNALS

    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")) and not allowed(node.attr):
                out.append(f"{node.lineno}: {ast.unparse(node.value)}.{node.attr}")
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in ("getattr", "setattr", "hasattr") and len(node.args) >= 2
              and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str)
              and _private(node.args[1].value)):
            obj, attr = node.args[0], node.args[1].value
            if not (isinstance(obj, ast.Name) and obj.id in ("self", "cls")) and not allowed(attr):
                out.append(f"{node.lineno}: {node.func.id}({ast.unparse(obj)}, {attr!r})")
        elif isinstance(node, ast.ImportFrom):
            for alias in node.names:
                if _private(alias.name) and (name, alias.name) not in THIRD_PARTY_INTERNALS:
                    out.append(f"{node.lineno}: from {'.' * node.level}{node.module or ''} import {alias.name}")
    return out


def test_no_reach_into_private_parts(graph):
    known, _ = graph
    bad = [f"{known[m].relative_to(ROOT)}:{where}" for m in sorted(known) for where in private_reaches(m, known[m])]
    assert not bad, "private names of another module used (give it a public seam):\n" + "\n".join(bad)


@pytest.mark.parametrize("source, n_bad", [
    ("def f(plant):\n    return plant._spec\n", 1),                          # another module's object
    ("class A:\n    def __init__(self):\n        self._x = 1\n\ndef f(a):\n    return a._x\n", 0),   # its own
    ("class A:\n    _k = 1\n\ndef f(a):\n    return a._k + a._j\n", 1),       # its own class attribute only
    ("def f(p):\n    return getattr(p, '_last', None)\n", 1),
    ("from plants.fmu.description import _serialize\n", 1),
    ("def f():\n    from .search_lanes import _loop_kernel, block_result\n", 1),   # lazy and relative too
    ("import os\nos._exit(0)\n", 0),                                        # a documented underscore API
    ("class A:\n    def f(self, other):\n        return self._y, cls._z, other.__class__, other._replace(a=1)\n", 0),
])
def test_the_private_rule_itself(tmp_path, source, n_bad):
    path = tmp_path / "m.py"
    path.write_text(source, encoding="utf-8")
    assert len(private_reaches("m", path)) == n_bad
