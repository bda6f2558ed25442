"""The 1-dof reduction (haptic_pin.stability.reduced): continuous against sampled time, Routh
against roots, and the sampled map against its own step."""

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.simulation import SimulationConfig
from haptic_pin.stability import routh
from haptic_pin.stability.reduced import reduced_loop

DEFAULT = SimulationConfig().replace({"mode": "coupled", "control": "closed"})


@pytest.fixture(scope="module")
def loop():
    return reduced_loop(DEFAULT, Mechanism.default(), [0.0, 0.16, 0.0, 0.0, 0.0])


def test_routh_counts_the_right_half_plane_roots(loop):
    p0, p1 = loop.characteristic_polynomial(b=0.4)
    for k in (0.0, 300.0, 3000.0, 30000.0):
        roots = np.roots(p0 + k * p1)
        assert routh(p0 + k * p1).sign_changes == int(np.sum(roots.real > 0))
        a0, a1 = loop.continuous_matrices(b=0.4)
        assert np.allclose(np.sort_complex(roots), np.sort_complex(np.linalg.eigvals(a0 + k * a1)), rtol=1e-6)


def test_sampled_tends_to_continuous_as_the_period_shrinks():
    """At 1 MHz with the same filter cut-offs the sampled boundary is the continuous one."""
    config = DEFAULT.replace({"rate": 1e6})
    fast = reduced_loop(config, Mechanism.default(), [0.0, 0.16, 0.0, 0.0, 0.0])
    ks = np.geomspace(10.0, 1e5, 400)
    cont = fast.continuous_stable(ks, b=0.4)
    k_cont = ks[np.argmin(cont)] if not cont.all() else None
    assert k_cont is not None
    assert fast.k_max_sampled(b=0.4) == pytest.approx(k_cont, rel=0.03)  # the grid's spacing


def test_the_map_is_linear(loop):
    rng = np.random.default_rng(0)
    A = loop.sampled_matrix(500.0, 0.4)
    x, y = rng.normal(size=len(A)), rng.normal(size=len(A))
    assert np.allclose(loop.step(2.0 * x - y, 500.0, 0.4), A @ (2.0 * x - y), rtol=1e-12, atol=1e-12)
