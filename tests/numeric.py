"""Independent numerical references shared by the network tests."""

from __future__ import annotations

import numpy as np


def central_fd(f, theta, eps=1e-6):
    """Jacobian of ``f`` at ``theta`` by central differences, one column per entry of θ.

    Parameters
    ----------
    f : callable
        ``f(theta) -> (m,)``.
    theta : (p,) ndarray

    Returns
    -------
    (m, p) ndarray
    """
    cols = []
    for k in range(theta.size):
        d = np.zeros_like(theta)
        d[k] = eps
        cols.append((f(theta + d) - f(theta - d)) / (2 * eps))
    return np.array(cols).T
