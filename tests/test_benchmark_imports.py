"""Every name a benchmark script imports from the project exists in this tree.

The benchmarks are not run by the suite (they print timings), so a name moved between modules
breaks them silently until someone measures (``bench_fmu_loop.py`` imported ``sinusoid_into``
from its old module for a sitting). This reads each script's module-level
``from <project package> import name`` statements and resolves them, without running the script.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = {"cosim", "lbkan_fmu", "plants", "fmus", "tests"}
SCRIPTS = sorted((ROOT / "benchmarks").glob("*.py"))


def _project(node) -> list[tuple[str, str]]:
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
            and node.module.split(".")[0] in PROJECT:
        return [(node.module, alias.name) for alias in node.names]
    return []


def _catches_import_error(handler: ast.ExceptHandler) -> bool:
    names = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
    return any(isinstance(n, ast.Name) and n.id in ("ImportError", "ModuleNotFoundError") for n in names)


def project_imports(path: Path) -> list[list[list[tuple[str, str]]]]:
    """The script's ``from <project module> import name`` statements, any depth, as groups.

    Each group is a list of alternatives, each a list of ``(module, name)``; the group holds when
    one alternative resolves entirely. A plain import is a group of one; a ``try`` whose handler
    catches ``ImportError`` (a fallback for an older tree, which ``bench_trees.py --other`` runs
    the scripts against) is one group: its body and each such handler.
    """
    tree = ast.parse(path.read_text(), str(path))
    groups, seen = [], set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(_catches_import_error(h) for h in node.handlers):
            branches = [node.body] + [h.body for h in node.handlers if _catches_import_error(h)]
            alternatives = []
            for body in branches:
                subs = [sub for stmt in body for sub in ast.walk(stmt)]
                seen |= {id(sub) for sub in subs}
                alternatives.append([pair for sub in subs for pair in _project(sub)])
            if any(alternatives):
                groups.append(alternatives)
    groups += [[_project(node)] for node in ast.walk(tree) if id(node) not in seen and _project(node)]
    return groups


def resolves(module: str, name: str) -> bool:
    """Whether ``from module import name`` succeeds: an attribute, or a submodule of a package."""
    mod = importlib.import_module(module)
    if hasattr(mod, name):
        return True
    try:
        importlib.import_module(f"{module}.{name}")
    except ModuleNotFoundError:
        return False
    return True


def test_the_scan_finds_the_imports():
    groups = project_imports(ROOT / "benchmarks" / "bench_fmu_loop.py")
    assert [[("cosim.loop.signals", "sinusoid_into")]] in groups
    fallback = [g for g in project_imports(ROOT / "benchmarks" / "bench_kernels.py") if len(g) == 2]
    assert fallback == [[[("lbkan_fmu.networks.kan_backprop", "kan_backward_add")],
                         [("lbkan_fmu.networks.kan_kernels", "kan_backward_add")]]]
    assert not resolves("cosim.loop.signals", "sinusoid_at")          # not there (reference has it): the check can fail


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_every_project_import_resolves(script):
    missing = [" or ".join(",".join(f"{m}.{n}" for m, n in alt) for alt in group)
               for group in project_imports(script)
               if not any(all(resolves(m, n) for m, n in alt) for alt in group)]
    assert not missing, f"{script.name} imports names this tree does not have: {missing}"
