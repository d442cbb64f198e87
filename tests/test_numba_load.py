"""A kernel loaded from the cache sets up only numba's runtime and parses no LLVM IR until a compile links it
(lbkan_fmu.numba_load).

Each case runs in a fresh process with a cache folder of its own, since what is tested is a load
from the disk cache, which a process that compiled the kernel itself never does.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

KERNELS = '''
from lbkan_fmu.jit import kernel


@kernel
def affine(x):
    return 2.0 * x + 1.0


@kernel
def twice(x):
    return affine(affine(x))
'''

# Counts the IR parses (llvmlite's parse_bitcode, which numba's own load calls every time) and
# looks for lowering modules numba's compiler set-up imports (CPUContext.load_additional_registries).
PROBE = '''
import json, sys
COMPILER_MODULES = ("numba.typed.typeddict", "numba.np.npdatetime", "numba.np.random.generator_methods")
import llvmlite.binding as ll
import lbkan_fmu.jit  # noqa: F401  (installs the lazy libraries)
from numba import njit
from numba.core import codegen
parses = []
original = ll.parse_bitcode
ll.parse_bitcode = lambda data: parses.append(len(data)) or original(data)
sys.path.insert(0, sys.argv[1])
import kernels_under_test as k
out = {"library": codegen.JITCPUCodegen._library_class.__name__}
out["twice"] = k.twice(3.0)
out["hits"] = sum(k.twice.stats.cache_hits.values())
out["parses_after_load"] = len(parses)
out["compiler_after_load"] = [m for m in COMPILER_MODULES if m in sys.modules]
linked = njit(lambda x: k.twice(x) - 1.0)    # a new compile that links the loaded kernel in
out["linked"] = linked(3.0)
out["parses_after_link"] = len(parses)
out["compiler_after_link"] = [m for m in COMPILER_MODULES if m in sys.modules]
print(json.dumps(out))
'''


def _probe(folder: Path, cache: Path) -> dict:
    env = dict(os.environ, LBKAN_FMU_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", PROBE, str(folder)], env=env, capture_output=True, text=True,
                          timeout=300, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_load_parses_nothing_and_a_link_parses_once(tmp_path):
    (tmp_path / "kernels_under_test.py").write_text(textwrap.dedent(KERNELS))
    cache = tmp_path / "cache"
    first = _probe(tmp_path, cache)          # compiles and saves
    assert first["library"] == "LazyLinkLibrary"
    assert first["hits"] == 0 and first["twice"] == 15.0
    second = _probe(tmp_path, cache)         # loads what the first saved
    assert second["hits"] == 1, "the kernel was not loaded from the cache"
    assert second["twice"] == 15.0
    assert second["parses_after_load"] == 0, "a load parsed the linking IR"
    assert second["compiler_after_load"] == [], "a load set numba's compiler up"
    assert len(second["compiler_after_link"]) == 3, "the compile after a load did not set the compiler up"
    assert second["linked"] == 14.0
    assert second["parses_after_link"] == 1, "linking the loaded kernel did not parse its IR once"


def test_an_entry_in_numbas_own_form_still_loads():
    """An entry of two items (numba's class wrote it) is loaded numba's way, the IR parsed at once."""
    import lbkan_fmu.jit  # noqa: F401
    from numba import njit
    from numba.core import codegen

    fn = njit(lambda x: 3.0 * x)
    assert fn(2.0) == 6.0
    library = next(iter(fn.overloads.values())).library
    state = codegen.JITCodeLibrary.serialize_using_object_code(library)
    assert len(state[2]) == 2
    loaded = library.codegen.unserialize_library(state)
    assert loaded._shared_module is not None and loaded._bitcode is None
    lazy = library.codegen.unserialize_library(library.serialize_using_object_code())
    assert lazy._bitcode is not None and lazy._shared_module is None
    name = next(iter(fn.overloads.values())).fndesc.llvm_func_name
    assert lazy.get_pointer_to_function(name) != 0
