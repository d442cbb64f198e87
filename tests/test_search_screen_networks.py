"""The networks' batched kernels over vectorised math, for the search's screening loop (issue 31).

The screening records (:func:`cosim.loop.search_lanes.screen_block_arrays`) step each network
with the instance of its batched kernels over :mod:`lbkan_fmu.screen_math` (SiLU's ``exp``, the
Lb-DNN's ``tanh``, the Lb-LSTM's sigmoid and ``tanh``): the same source as the exact kernels,
another elementary function.  Here: one step of each is within a few ulp of the exact step's
(the functions' bounds through a forward pass), the screening forward passes call no C-library
``exp`` or ``tanh`` while the exact ones do (``tests/test_search_screen.py`` holds the whole
screening loop within δ and the winners).
"""

import re

import numpy as np
import pytest
from numba import njit

from cosim.config import scenario as sc
from cosim.loop.signals import sinusoid_into
from cosim.loop.search_lanes import BLOCK_ARRAYS, SCREEN_RECORDS, screen_block_arrays
from cosim.studies.init_search import draw_candidates, search_problem
from lbkan_fmu import screen_math as sm
from lbkan_fmu.networks import dnn_batch, kan_batch, lstm_batch
from lbkan_fmu.networks.base import KIND_DNN, KIND_KAN, KIND_LSTM
from lbkan_fmu.networks.kan_batch_norm import kan_batch_norm_sync

SCEN = sc.Scenario()
SEED = 1_000_000
C = 24

#: kind, the exact and the screening lb_step, whether it takes the recurrent state.
STEPS = {"lbkan": (kan_batch.kan_batch_lb_step, kan_batch.kan_batch_lb_step_screen, False),
         "lbdnn": (dnn_batch.dnn_batch_lb_step, dnn_batch.dnn_batch_lb_step_screen, False),
         "lblstm": (lstm_batch.lstm_batch_lb_step, lstm_batch.lstm_batch_lb_step_screen, True)}


def one_step(kind, screen):
    """``(u, phi, thT)`` after one batched step of the first ``C`` candidates from a spread of states."""
    loop = search_problem(SCEN, kind, 1.0, SEED)
    thT = np.ascontiguousarray(draw_candidates(SCEN, kind, C, SEED).T)
    nb = screen_block_arrays(loop.kind, loop.ip, C) if screen else BLOCK_ARRAYS[loop.kind](loop.ip, C)
    rng = np.random.default_rng(7)
    x = np.ascontiguousarray(rng.uniform(-2.0, 2.0, (loop.x0.shape[0], C)))
    xd, xd_dot = np.empty(loop.x0.shape[0]), np.empty(loop.x0.shape[0])
    sinusoid_into(0.3, loop.ref, xd, xd_dot)
    e, u, phi = (np.empty_like(x) for _ in range(3))
    kan_batch_norm_sync(thT, nb.vec)
    exact_step, screen_step, recurrent = STEPS[kind]
    step = screen_step if screen else exact_step
    state = np.ascontiguousarray(rng.uniform(-0.5, 0.5, (loop.state_size, C)))
    if kind == "lbkan":
        step(x, xd, xd_dot, thT, loop.ip, loop.fp, loop.gains, loop.h, nb, e, u, phi)
    elif recurrent:
        step(x, xd, xd_dot, thT, state, loop.ip, loop.gains, loop.h, nb, e, u, phi)
    else:
        step(x, xd, xd_dot, thT, loop.ip, loop.gains, loop.h, nb, e, u, phi)
    return u, phi, thT


@pytest.mark.parametrize("kind", sorted(STEPS))
def test_one_screening_step_is_within_a_few_ulp_of_the_exact_step(kind):
    u, phi, thT = one_step(kind, screen=False)
    us, phis, thTs = one_step(kind, screen=True)
    scale = np.abs(phi).max()
    assert np.abs(phis - phi).max() <= 1e-13 * scale          # 4-ulp functions through one forward pass
    assert np.abs(us - u).max() <= 1e-13 * np.abs(u).max()
    assert np.abs(thTs - thT).max() <= 1e-13 * np.abs(thT).max()


def _calls(dispatcher, caller) -> set[str]:
    """The C-library elementary functions (of exp, tanh) the LLVM IR of ``dispatcher``'s source calls,
    compiled afresh for its first signature (numba does not show the IR of code loaded from its cache).

    ``caller`` (the batched step that calls ``dispatcher``) was called from Python; when numba loaded
    it from its cache, ``dispatcher`` was never typed in this process and has no signature yet:
    typing a fresh copy of the caller asks ``dispatcher`` for its types (it loads or compiles them).
    """
    if not dispatcher.signatures:
        njit(error_model="numpy")(caller.py_func).compile(caller.signatures[0])
    sig = dispatcher.signatures[0]
    fresh = njit(error_model="numpy")(dispatcher.py_func)
    fresh.compile(sig)
    ir = fresh.inspect_llvm(sig)
    return set(re.findall(r"call [^\n]*@(?:llvm\.)?(exp|tanh)(?:\.f64)?\(", ir))


@pytest.mark.parametrize("kind, exact, screen, functions", [
    ("lbkan", kan_batch.kan_batch_forward, kan_batch.kan_batch_forward_screen, {"exp"}),
    ("lbdnn", dnn_batch.dnn_batch_forward, dnn_batch.dnn_batch_forward_screen, {"tanh"}),
    ("lblstm", lstm_batch.lstm_batch_forward, lstm_batch.lstm_batch_forward_screen, {"exp", "tanh"})])
def test_the_screening_forward_passes_call_no_c_library_exp_or_tanh(kind, exact, screen, functions):
    one_step(kind, screen=False)                # compiled (or loaded) for the block's types
    one_step(kind, screen=True)
    exact_step, screen_step, _ = STEPS[kind]
    assert _calls(exact, exact_step) == functions
    assert _calls(screen, screen_step) == set()


def test_each_kind_has_a_screening_record_of_its_block_arrays():
    for kind, record in SCREEN_RECORDS.items():
        assert kind in (KIND_KAN, KIND_DNN, KIND_LSTM)
        ip = search_problem(SCEN, {KIND_KAN: "lbkan", KIND_DNN: "lbdnn", KIND_LSTM: "lblstm"}[kind], 1.0, SEED).ip
        nb, plain = screen_block_arrays(kind, ip, 8), BLOCK_ARRAYS[kind](ip, 8)
        assert type(nb) is record and isinstance(nb, type(plain)) and nb._fields == plain._fields
        assert all(a.shape == b.shape and a.dtype == b.dtype for a, b in zip(nb, plain))



@njit(error_model="numpy")
def _sigmoids(z, out):
    for i in range(z.shape[0]):
        out[i] = sm.sigmoid(z[i])


def test_the_screening_sigmoid_is_within_4_ulp_of_the_c_librarys():
    # The LSTM's gates: lstm_kernels.sigmoid's 1 / (1 + e^{-z}) with screen_math.exp (2 ulp) in it;
    # the sum and the quotient round on either side: 4 ulp (screen_math.sigmoid's docstring).
    rng = np.random.default_rng(5)
    z = np.concatenate([np.linspace(-40.0, 40.0, 400_001), rng.uniform(-708.0, 708.0, 100_000),
                        np.array([0.0, -0.0, 1e-300, -1e-300, 708.0, -708.0])])
    got = np.empty_like(z)
    _sigmoids(z, got)
    ref = 1.0 / (1.0 + np.exp(-z))
    err = np.abs(got - ref) / np.spacing(np.abs(ref))
    assert err.max() <= 4.0, (z[np.argmax(err)], err.max())
