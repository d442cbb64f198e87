"""The console script's start with the cyclic collector paused (:func:`cosim.cli.process.collector_paused`)."""

from __future__ import annotations

import gc
import subprocess
import sys

from cosim.cli import main
from cosim.cli.process import collector_paused


def test_the_collector_is_off_inside_and_as_before_after_with_the_imports_frozen():
    assert gc.isenabled()
    before = gc.get_freeze_count()
    try:
        with collector_paused():
            assert not gc.isenabled()
            made = [[] for _ in range(1000)]         # tracked objects alive at the end: frozen
        assert gc.isenabled() and gc.get_freeze_count() >= before + len(made)
        gc.disable()
        with collector_paused():
            pass
        assert not gc.isenabled()                    # a caller's choice kept
    finally:
        gc.enable()
        gc.unfreeze()


def test_an_in_process_run_leaves_nothing_frozen(tmp_path):
    assert gc.get_freeze_count() == 0
    assert main(["run", "--duration", "0.05", "--out", str(tmp_path / "r")]) == 0
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_the_console_script_run_collects_at_most_a_few_times_while_it_imports(tmp_path):
    # The child counts the collector's passes from the console script's start (``cosim.cli``
    # imported: its own imports are few, and compiling their bytecode in a fresh clone varies) until
    # the run's modules are imported (the runner's first function called): with the collector
    # paused, 6-7 here (with or without a bytecode cache), where Python's defaults run some 160.
    probe = (
        "import gc, sys\n"
        "n = [0]\n"
        "gc.callbacks.append(lambda phase, info: n.__setitem__(0, n[0] + (phase == 'start')))\n"
        "import cosim.cli\n"
        "n[0] = 0\n"
        "def seen(*a, **k):\n"
        "    print('collections', n[0], file=sys.stderr); raise SystemExit(0)\n"
        "import builtins\n"
        "real = builtins.__import__\n"
        "def imp(name, *a, **k):\n"
        "    m = real(name, *a, **k)\n"
        "    if name == 'cosim.run.runner' and not getattr(m, '_probe', False):\n"
        "        m._probe = True; m.run_folder = seen\n"
        "    return m\n"
        "builtins.__import__ = imp\n"
        f"sys.argv = ['lbkan-fmu', 'run', '--duration', '0.05', '--out', {str(tmp_path / 'r')!r}]\n"
        "cosim.cli.main()\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    counts = [int(line.split()[1]) for line in out.stderr.splitlines() if line.startswith("collections")]
    assert counts and counts[0] <= 20, out.stderr[-2000:]
