"""Start-up of the command line: what ``run`` and ``--help`` import, the machine code ``run`` loads, the exit.

Each check runs in a fresh interpreter (``python -c``), since the test
process itself has imported everything.  The speed is shown by
``benchmarks/bench_startup.py``; these tests only check what is imported
and loaded.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

#: Imported only by the commands that use them: never by a run of the built-in plant or by ``--help``.
HEAVY = ("matplotlib", "control", "fmpy", "scipy", "dask", "distributed", "tqdm", "rich", "pandas", "pyarrow")

#: ``python -c WRAPPER argv...``: main(argv) in a fresh interpreter, then (on stderr, one JSON line) the
#: top-level packages imported, our modules imported, and the project's kernels holding machine code.
WRAPPER = r"""
import gc, json, sys
from cosim.cli import main
code = main(sys.argv[1:])
kernels = []
if "numba" in sys.modules:
    from numba.core.dispatcher import Dispatcher
    kernels = sorted(o.py_func.__qualname__ for o in gc.get_objects()
                     if isinstance(o, Dispatcher) and o.overloads
                     and o.py_func.__module__.split(".")[0] in ("cosim", "lbkan_fmu", "plants"))
print(json.dumps({"code": code, "packages": sorted({m.split(".")[0] for m in sys.modules}),
                  "modules": sorted(m for m in sys.modules if m.startswith(("cosim", "lbkan_fmu", "plants"))),
                  "kernels": kernels}), file=sys.stderr)
"""


def fresh(*argv) -> dict:
    proc = subprocess.run([sys.executable, "-c", WRAPPER, *map(str, argv)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stderr.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def run_imports(tmp_path_factory):
    """A short ``run`` of the paper scenario in a fresh process, after one that warms the JIT cache."""
    tmp = tmp_path_factory.mktemp("startup")
    fresh("run", "--duration", "0.05", "--out", tmp / "warm")
    return fresh("run", "--duration", "0.05", "--out", tmp / "run")


def test_run_of_the_built_in_plant_imports_no_heavy_package(run_imports):
    assert run_imports["code"] == 0
    assert not set(HEAVY) & set(run_imports["packages"]), set(HEAVY) & set(run_imports["packages"])
    # Nor the parts of the tool it does not use: the search (its compiled loops), the child-process runs,
    # the figures, the FMU plant.
    for module in ("cosim.studies.init_search", "cosim.loop.search_lanes", "cosim.run.isolate", "cosim.analysis",
                   "plants.fmu", "cosim.run.controller_fmu"):
        assert not any(m == module or m.startswith(module + ".") for m in run_imports["modules"]), module
    assert "multiprocessing" not in run_imports["packages"]


def test_run_loads_the_machine_code_of_its_loop_only(run_imports):
    # The set-up helpers (sizes, layouts, scratch arrays) run interpreted (lbkan_fmu.jit.interpreted);
    # the loop's callees are linked into its own machine code.
    assert run_imports["kernels"] == ["fused_loop"]


def test_a_paper_run_after_an_arm_run_imports_neither_the_arm_nor_the_linear_plant(tmp_path):
    # numba's index of a kernel lists every signature compiled for it, and a load unpickles them all,
    # importing the modules their records come from: the mechanical plants have a loop of their own.
    from pathlib import Path

    arm = Path(__file__).resolve().parents[1] / "scenarios" / "arm.toml"
    fresh("run", arm, "--duration", "0.05", "--out", tmp_path / "arm-warm")        # (a cold cache compiles)
    assert fresh("run", arm, "--duration", "0.05", "--out", tmp_path / "arm")["kernels"] == ["fused_loop_mechanical"]
    fresh("run", "--duration", "0.05", "--out", tmp_path / "warm")
    paper = fresh("run", "--duration", "0.05", "--out", tmp_path / "paper")
    assert paper["kernels"] == ["fused_loop"]
    assert not {"plants.arm", "plants.arm_model", "plants.linear"} & set(paper["modules"])


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["compare", "--help"], ["sweep", "--help"],
                                  ["init-search", "--help"], ["plot", "--help"]])
def test_help_imports_neither_numpy_nor_numba_nor_any_heavy_package(argv):
    proc = subprocess.run([sys.executable, "-c", "import sys; from cosim.cli import main\n"
                           "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
                           "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})), file=sys.stderr)",
                           *argv], capture_output=True, text=True)
    assert proc.returncode == 0 and "usage:" in proc.stdout, proc.stderr
    packages = set(proc.stderr.split())
    assert not packages & {"numpy", "numba", "llvmlite", *HEAVY}, packages & {"numpy", "numba", *HEAVY}


def test_console_script_exits_with_its_code_and_all_its_output(tmp_path):
    # The console script ends its process without the interpreter's teardown (cosim.cli.process.exit_now):
    # the printed lines, the files and the exit codes are those of an ordinary exit.
    ok = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--duration", "0.05", "--out", tmp_path / "r"],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.splitlines()[-1] == f"  results   {tmp_path / 'r'}/"
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["steps"] == 50
    assert np.load(tmp_path / "r" / "timeseries.npz")["x"].shape == (5, 4)
    bad = subprocess.run([sys.executable, "-m", "cosim.cli", "run", tmp_path / "missing.toml"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.strip().endswith("missing.toml: scenario file not found")
    # atexit handlers still run (a library user's, say), and see the output already written.
    code = ("import atexit, sys; atexit.register(lambda: print('atexit ran', file=sys.stderr)); "
            "from cosim.cli import main; sys.argv[1:] = ['run', sys.argv[1]]; main()")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "missing.toml")], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and proc.stderr.splitlines()[-1] == "atexit ran"


def test_numba_set_up_without_scipy_still_knows_blas_is_there():
    # lbkan_fmu.jit answers numba.np.arraymath's BLAS probe without importing scipy; numba's own check
    # is back in place for any later use of BLAS.
    code = ("import sys; import lbkan_fmu.jit; from numba.core.registry import cpu_target; "
            "cpu_target.target_context.refresh(); "
            "from numba.np import arraymath, linalg; "
            "print(arraymath._HAVE_BLAS, linalg.ensure_blas.__module__, 'scipy' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["True", "numba.np.linalg", "False"]


def test_interpreted_helpers_give_what_the_compiled_ones_give():
    from cosim.config.scenario import Scenario
    from cosim.run.build import build_network
    from lbkan_fmu.jit import interpreted
    from lbkan_fmu.lyapunov import arena_size, arena_views
    from lbkan_fmu.networks.dnn_kernels import dnn_work_size
    from lbkan_fmu.networks.kan_kernels import kan_work_size
    from lbkan_fmu.networks.lstm_kernels import lstm_work_size
    from plants.four_state import scratch

    for fn, kind in ((kan_work_size, "lbkan"), (dnn_work_size, "lbdnn"), (lstm_work_size, "lblstm")):
        net = build_network(Scenario(), kind)[0]
        ip = net.packed()[0]
        assert interpreted(fn)(ip) == fn(ip) and net.work().shape == (fn(ip),)
    assert interpreted(arena_size)(576, 93) == arena_size(576, 93)
    arena = np.arange(float(arena_size(10, 7)))
    for a, b in zip(interpreted(arena_views)(arena, 10), arena_views(arena, 10)):
        assert np.shares_memory(a, arena) and np.array_equal(a, b)
    for a, b in zip(interpreted(scratch)(3), scratch(3)):
        assert a.shape == b.shape and a.dtype == b.dtype and not a.any()
    assert interpreted(len) is len          # not a kernel: itself
