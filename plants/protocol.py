"""The plant contract and its conformance checker.

A plant is a dynamical system the master advances over one communication
step at a time with the input held (zero-order hold).  The contract:

1. ``input_names`` and ``output_names`` are tuples of str fixed at
   construction; ``n_inputs == len(input_names)``; the outputs are the
   measured state ``x`` the controller sees (``n_outputs`` values).
2. ``reset(x0=None)`` puts the plant at its initial condition (``x0`` when
   given, shape ``(n_outputs,)``) and returns the initial outputs, a new
   array of shape ``(n_outputs,)``.  A plant may be reset any number of times.
3. ``step(t, h, u)`` advances from ``t`` to ``t + h`` with ``u`` (shape
   ``(n_inputs,)``) held and returns the outputs at ``t + h``.  The returned
   array may be a buffer the plant reuses at the next step: copy it to keep
   it.  Stepping before ``reset`` or after ``close`` raises ``RuntimeError``.
   A plant that ends the simulation itself raises
   :class:`lbkan_fmu.errors.PlantTerminated`; a failure raises
   :class:`lbkan_fmu.errors.RunError`.
4. ``drift(y)`` returns the true drift ``f(x)`` (shape ``(n_outputs,)``) for
   the metrics, or ``None`` when the plant cannot tell it.
5. ``close()`` frees every resource; it is idempotent.

Optional (a plant may offer them; callers test with ``hasattr``):

* ``observe_groups`` — a list of ``(dtype, labels)``, known at construction;
  ``observed(t)`` returns the further outputs at the current time (the
  sample at ``t``, before the plant advances), one array of that dtype and
  ``len(labels)`` values per group (reused: copy to keep).  For
  :class:`cosim.loop.outputs.OutputsObserver`.
* ``sent_inputs`` — ``None`` when the plant gets ``u`` as it is, else a
  function ``u -> what the plant gets`` (floats: an FMU's integer inputs
  rounded and saturated); the Recorder records that as ``u``.
* ``event_times`` — the state events located in the run (s), for the summary.
* ``x0_default`` — ``"fmu"`` when the plant keeps its own initial state
  unless told otherwise, else ``"draw"``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Plant(Protocol):
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def reset(self, x0: np.ndarray | None = None) -> np.ndarray: ...

    def step(self, t: float, h: float, u: np.ndarray) -> np.ndarray: ...

    def drift(self, y: np.ndarray) -> np.ndarray | None: ...

    def close(self) -> None: ...


def check_plant(plant: Plant, h: float = 1e-3, n_steps: int = 5) -> None:
    """Check that ``plant`` meets the contract above; raise ``AssertionError``.

    Exercises reset, stepping with a zero and a non-zero input, determinism
    after a second reset, the drift shape, and misuse after ``close``.  The
    plant is closed on return.
    """
    assert isinstance(plant, Plant), f"{type(plant).__name__} does not meet the Plant protocol"
    names_in, names_out = plant.input_names, plant.output_names
    assert isinstance(names_in, tuple) and all(isinstance(s, str) for s in names_in)
    assert isinstance(names_out, tuple) and all(isinstance(s, str) for s in names_out)
    n_in, n_out = len(names_in), len(names_out)
    assert n_in > 0 and n_out > 0

    def trajectory():
        y = np.array(plant.reset(), dtype=float, copy=True)
        assert y.shape == (n_out,), f"reset returned shape {y.shape}, expected {(n_out,)}"
        ys = [y]
        for k in range(n_steps):
            u = np.full(n_in, 0.1 * (k % 3))
            y = plant.step(0.0 + k * h, h, u)
            assert isinstance(y, np.ndarray) and y.shape == (n_out,), "step must return (n_outputs,)"
            assert np.all(np.isfinite(y)), "step returned non-finite outputs"
            ys.append(np.array(y, copy=True))
        return np.array(ys)

    first = trajectory()
    second = trajectory()
    assert np.array_equal(first, second), "two runs after reset differ: the plant is not deterministic"
    f = plant.drift(first[-1])
    assert f is None or np.shape(f) == (n_out,), "drift must return (n_outputs,) or None"
    plant.close()
    plant.close()  # idempotent
    try:
        plant.step(0.0, h, np.zeros(n_in))
    except RuntimeError:
        pass
    else:
        raise AssertionError("step after close must raise RuntimeError")
