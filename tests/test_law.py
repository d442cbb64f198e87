"""The projection operator and the projected Euler update."""

import numpy as np
from hypothesis import given, settings, strategies as st

from cosim.config import scenario as sc
from cosim.run.runner import execute
from lbkan_fmu import project
from lbkan_fmu.law import projected_euler_update

vectors = st.integers(0, 2**31 - 1).map(lambda s: np.random.default_rng(s))


@settings(max_examples=100, deadline=None)
@given(vectors, st.floats(0.1, 10))
def test_projection_removes_only_the_outward_component(rng, theta_bar):
    theta = rng.normal(size=20)
    theta *= theta_bar / np.linalg.norm(theta) * rng.uniform(0.5, 1.5)
    tau = rng.normal(size=20)
    p = project(theta, tau, theta_bar)
    inside = np.linalg.norm(theta) < theta_bar
    if inside or theta @ tau <= 0:
        assert np.array_equal(p, tau)
    else:
        assert abs(theta @ p) < 1e-12 * np.linalg.norm(theta) * np.linalg.norm(tau)
        assert np.allclose(p + theta * (theta @ tau) / (theta @ theta), tau)


@settings(max_examples=100, deadline=None)
@given(vectors, st.floats(1e-4, 1e-1), st.floats(0.1, 50))
def test_compiled_update_is_euler_of_project_then_rescale(rng, h, gamma):
    theta_bar = 1.0
    theta = rng.normal(size=30)
    theta *= rng.uniform(0.8, 1.0) / np.linalg.norm(theta)
    g = rng.normal(size=30) * 10
    expected = theta + h * project(theta, gamma * g, theta_bar)
    expected *= min(1.0, theta_bar / np.linalg.norm(expected))
    got = theta.copy()
    norm = projected_euler_update(got, g, gamma, h, theta_bar)
    assert np.allclose(got, expected, rtol=1e-12, atol=1e-14)
    assert np.isclose(norm, np.linalg.norm(got), rtol=1e-12)
    assert np.linalg.norm(got) <= theta_bar * (1 + 1e-15)


def test_bound_holds_at_every_sample_of_a_whole_run():
    """A small ball (θ̄ = 0.8) so that the projection is active for most of the run."""
    scen = sc.Scenario().replace(run__duration=20.0, run__record_every=1, controller__theta_bar=0.8)
    for fast in (True, False):
        summary, rec, outcome, _ = execute(scen.replace(run__duration=20.0 if fast else 3.0), 1, fast=fast)
        norms = rec.arrays()["theta_norm"]
        assert outcome.status == "truncated"
        assert norms.size == outcome.steps
        assert norms.max() <= 0.8 * (1 + 1e-15)
        assert summary["theta_norm_max"] <= 0.8 * (1 + 1e-15)
        assert np.mean(norms > 0.8 * (1 - 1e-9)) > 0.5        # the bound was really active
