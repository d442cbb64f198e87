"""The suite's compile time: what made the same loop compile twice.

(1) Two processes that need the same new kernel signature at once compile it once: the second
waits for the first's lock and loads its machine code (``lbkan_fmu.jit._one_compile``).
(2) A child started from another folder imports this tree, not an installed copy (``tests/conftest.py``):
numba caches a kernel under its file's path, so an installed copy's loops compiled again, cold.
(3) ``disturbance_params`` gives writable arrays whatever the input's shape: a read-only vector is
another numba type, and so another whole loop.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np

from plants.disturbance import disturbance_params

ROOT = Path(__file__).resolve().parents[1]

TOY = '''
import numpy as np
from lbkan_fmu.jit import kernel


@kernel
def toy(a):
    s = 0.0
    for i in range(a.shape[0]):
        s += np.sin(a[i]) * np.exp(-a[i])
    return s
'''

# A child that compiles toy (float64[:]) and logs each compile of it.  The first child (HOLD set)
# writes HOLD once inside the compile (under the lock) and stays there until the second has written
# ARRIVED, just before its own call, and 2 s more: without the lock, the second compiles meanwhile.
CHILD = '''
import json, os, sys, time
sys.path.insert(0, sys.argv[1])
from numba.core import event

log, hold, arrived = sys.argv[2], os.environ.get("HOLD"), sys.argv[3]


class Listener(event.Listener):
    def on_start(self, e):
        name = getattr(getattr(e.data.get("dispatcher"), "py_func", None), "__name__", "")
        if name == "toy":
            with open(log, "a") as fh:
                fh.write(json.dumps({"pid": os.getpid()}) + "\\n")
            if hold:
                open(hold, "w").close()
                deadline = time.monotonic() + 200
                while not os.path.exists(arrived) and time.monotonic() < deadline:
                    time.sleep(0.05)
                time.sleep(2.0)

    def on_end(self, e):
        pass


event.register("numba:compile", Listener())
import numpy as np
import toymod
if not hold:
    open(arrived, "w").close()
print(toymod.toy(np.linspace(0.0, 1.0, 5)))
'''


def test_a_second_process_waits_for_the_compile_and_loads_it(tmp_path):
    (tmp_path / "toymod.py").write_text(TOY)
    (tmp_path / "child.py").write_text(CHILD)
    log, hold = tmp_path / "compiles.jsonl", tmp_path / "inside"
    env = {**os.environ, "LBKAN_FMU_CACHE_DIR": str(tmp_path / "cache")}
    cmd = [sys.executable, str(tmp_path / "child.py"), str(tmp_path), str(log), str(tmp_path / "arrived")]
    first = subprocess.Popen(cmd, env={**env, "HOLD": str(hold)}, stdout=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not hold.exists():            # the first child is inside the compile, holding the lock
            assert first.poll() is None and time.monotonic() < deadline, "the first child never compiled"
            time.sleep(0.05)
        second = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    finally:
        out, _ = first.communicate(timeout=240)
    assert first.returncode == 0 and second.returncode == 0, second.stderr
    assert out == second.stdout
    compiles = [json.loads(line)["pid"] for line in log.read_text().splitlines()]
    assert compiles == [first.pid]          # the second loaded the first's code: no compile of its own


def test_a_child_started_elsewhere_imports_this_tree(tmp_path):
    res = subprocess.run([sys.executable, "-c", "import cosim, lbkan_fmu; print(cosim.__file__, lbkan_fmu.__file__)"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert res.returncode == 0, res.stderr
    for path in res.stdout.split():
        assert Path(path).resolve().is_relative_to(ROOT), (path, ROOT)


def test_disturbance_vectors_are_writable_and_one_numba_type():
    scalar = disturbance_params("sinusoid", 4, level=0.5, amp=0.1, freq=0.5, phase=0.0, std=0.0)
    vector = disturbance_params("sinusoid", 4, level=[0.5, 0.4, 0.3, 0.2], amp=np.full(4, 0.1),
                                freq=np.full(4, 0.5), phase=np.zeros(4), std=np.zeros(4))
    for dp in (scalar, vector):
        for a in (dp.level, dp.amp, dp.freq, dp.phase, dp.std):
            assert a.flags.writeable and a.flags.c_contiguous and a.dtype == np.float64 and a.shape == (4,)
    assert numba.typeof(scalar) == numba.typeof(vector)
    given = np.full(4, 0.1)
    assert not np.shares_memory(disturbance_params("sinusoid", 4, amp=given).amp, given)
