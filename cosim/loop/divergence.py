"""The compiled loops' one divergence test: a state component that is not finite or beyond ``state_limit``.

The generic loop (:func:`cosim.loop.master.simulate`) tests the same bound
in Python as one product per step (``‖y‖² ≤ limit²``) and names the
component with :func:`cosim.loop.master.bad_value`, as the compiled loops do
after this test has stopped them.  The search blocks test their lanes by a
sum instead (:mod:`cosim.loop.search_lanes`): one test per lane, no limit.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.jit import inline_kernel


@inline_kernel
def state_diverged(x, limit):
    """Whether a component of ``x`` (shape (n,)) is NaN, infinite or beyond ``limit`` in magnitude.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The state after a step.
    limit : float
        ``[run] state_limit`` (``inf``: only non-finite values count).

    Returns
    -------
    bool
    """
    for i in range(x.shape[0]):
        a = abs(x[i])
        if not (a <= limit and a < np.inf):     # NaN fails both
            return True
    return False
