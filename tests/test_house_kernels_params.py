"""Issue 30: no function with more than 12 parameters but numba-compiled kernels, each listed.

The list is the table of ``docs/design/loops.md`` ("Kernels with more than 12
parameters"), each row a kernel with its parameter count, the measured cost
of passing a record instead (``benchmarks/bench_records.py``) and the
decision; this test reads every function of the four packages (AST) and
holds the code and the table to each other.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("lbkan_fmu", "plants", "fmus", "cosim")
LIMIT = 12
DOC = ROOT / "docs" / "design" / "loops.md"
SECTION = "## Kernels with more than 12 parameters"

#: The project's numba decorators (lbkan_fmu.jit and the loops' own), and numba's.
NUMBA = {"kernel", "inline_kernel", "step_kernel", "disjoint_step_kernel", "vector_kernel", "loop_kernel", "njit",
         "jit", "numba.njit", "numba.jit"}

#: Functions over the limit that are not kernels: none (FMUPlant and the Recorder take records now).
NOT_YET: dict = {}


def _count(node: ast.FunctionDef) -> int:
    a = node.args
    return len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)


def _decorators(node: ast.FunctionDef) -> set[str]:
    names = set()
    for d in node.decorator_list:
        d = d.func if isinstance(d, ast.Call) else d
        names.add(ast.unparse(d))
    return names


def _functions():
    """``(path, qualified name, parameter count, decorator names)`` of every function of the packages."""
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            tree = ast.parse(path.read_text(encoding="utf-8"))

            def walk(node, prefix):
                for child in ast.iter_child_nodes(node):
                    if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        yield rel, prefix + child.name, _count(child), _decorators(child)
                        yield from walk(child, prefix + child.name + ".")
                    elif isinstance(child, ast.ClassDef):
                        yield from walk(child, prefix + child.name + ".")

            yield from walk(tree, "")


def _documented() -> dict[str, int]:
    """``{module.function: parameters}`` of the table in the design page."""
    text = DOC.read_text(encoding="utf-8")
    assert SECTION in text, f"{DOC}: no section {SECTION!r}"
    body = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `([\w.]+)` \| (\d+) \|", body, flags=re.M)
    assert rows, f"{DOC}: the section {SECTION!r} has no table rows"
    return {name: int(n) for name, n in rows}


def _dotted(rel: str, name: str) -> str:
    return rel[:-3].replace("/", ".").removesuffix(".__init__") + "." + name


def test_every_function_over_12_parameters_is_a_listed_numba_kernel():
    listed = _documented()
    over = [(rel, name, n, decos) for rel, name, n, decos in _functions() if n > LIMIT]
    not_kernels = {f"{rel}:{name}": n for rel, name, n, decos in over if not decos & NUMBA}
    assert not_kernels == NOT_YET, "functions with more than 12 parameters that are not numba kernels " \
                                   "(take a record)"
    unlisted = {_dotted(rel, name): n for rel, name, n, decos in over
                if decos & NUMBA and listed.get(_dotted(rel, name)) != n}
    assert unlisted == {}, f"kernels over 12 parameters missing from {DOC.name} or with another count there"


def test_the_list_names_only_kernels_over_12_parameters():
    found = {_dotted(rel, name): n for rel, name, n, decos in _functions() if decos & NUMBA}
    stale = {name: n for name, n in _documented().items() if found.get(name) != n}
    assert stale == {}, f"rows of {DOC.name} that are not a numba kernel with that many parameters (now: " \
                        f"{ {name: found.get(name) for name in stale} })"


def test_a_non_kernel_over_the_limit_is_found(tmp_path):
    # The reader the rule rests on: a plain function of 13 parameters counts, a decorated one is a kernel.
    tree = ast.parse("@step_kernel\ndef k(" + ", ".join(f"a{i}" for i in range(13)) + "): pass\n"
                     "def f(a, b, *c, d=1, e=2, f=3, g=4, h=5, i=6, j=7, k=8, l=9, **m): pass\n")
    k, f = tree.body
    assert (_count(k), _decorators(k) & NUMBA) == (13, {"step_kernel"})
    assert (_count(f), _decorators(f) & NUMBA) == (13, set())
