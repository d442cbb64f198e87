"""The run owns the step ``h``; the objects that keep a copy of it are checked against it once.

A run's step is ``[run] step``.  The loops take it as their ``h`` argument
(:func:`cosim.loop.master.simulate`, :func:`cosim.loop.fused.try_fused`,
:func:`cosim.loop.fmu_fast.try_fmu_compiled`), but three objects hold their
own copy, made when they were built: a Lyapunov-based controller's ``dt``
(:class:`lbkan_fmu.controller.LyapunovController`, the step of its
adaptation law in the generic loop; the compiled loops pass theirs), an FMU
controller's ``dt`` (:class:`cosim.run.controller_fmu.FMUController`, its
``doStep`` size) and the recorder's ``h`` (:class:`cosim.loop.observers.Recorder`,
the cost integrals).  Were one of them another number the loops would
disagree with each other, the fused loop with the generic one, silently; so
the code that builds a run calls :func:`check_step` with every holder before
the run starts.
"""

from __future__ import annotations

from lbkan_fmu.errors import ConfigError


def step_copies(controller=None, recorder=None) -> list[tuple[str, float]]:
    """Every copy of the step the run's objects hold, as ``(holder, value)``.

    Parameters
    ----------
    controller : object, optional
        The run's controller; a wrapper's ``inner`` controller
        (:class:`lbkan_fmu.actuation_kernels.ActuatedController`) is looked at too.
        Controllers without a ``dt`` (LQR, a constant input) hold no copy.
    recorder : cosim.loop.observers.Recorder, optional

    Returns
    -------
    list of (str, float)
        ``("LyapunovController.dt", 0.01)`` and the like.
    """
    copies = []
    for obj in (controller, getattr(controller, "inner", None)):
        if obj is not None and hasattr(obj, "dt"):
            copies.append((f"{type(obj).__name__}.dt", obj.dt))
    if recorder is not None:
        copies.append((f"{type(recorder).__name__}.h", recorder.h))
    return copies


def check_step(h: float, controller=None, recorder=None) -> None:
    """Refuse a run whose controller or recorder holds another step than the run's ``h``.

    Parameters
    ----------
    h : float
        The run's step (``[run] step``), the ``h`` its loop is given.
    controller, recorder : object, optional
        As for :func:`step_copies`.

    Raises
    ------
    ConfigError
        Naming the first holder whose copy differs (compared exactly: every
        holder is built from the same float).
    """
    for holder, value in step_copies(controller, recorder):
        if value != h:
            raise ConfigError(f"the run's step h = {h!r} s but {holder} = {value!r} s: every holder of the step "
                              f"must be built from [run] step")
