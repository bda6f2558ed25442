"""The 1-dof reduction (haptic_pin.stability.reduced): continuous against sampled time, Routh
against roots, and the sampled map against its own step."""

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.simulation import SimulationConfig
from haptic_pin.stability import routh
from haptic_pin.stability.reduced import reduced_loop
from haptic_pin.stability.routh import hurwitz_stable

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


def test_the_batched_hurwitz_test_is_the_roots_verdict(loop):
    """hurwitz_stable against the roots: random real polynomials of degree 1 to 7 (half of them
    Hurwitz by construction), and the continuous loop's polynomial over a stiffness grid against
    the eigenvalues of its state matrix (continuous_stable's former derivation)."""
    rng = np.random.default_rng(3)
    for degree in range(1, 8):
        roots = rng.normal(size=(400, degree)) + 1j * rng.normal(size=(400, degree))
        roots.real[:200] = -np.abs(roots.real[:200]) - 0.05  # (the first half: all in the left half-plane)
        roots.imag[:, degree // 2 * 2 :] = 0.0  # (conjugate pairs, then real roots)
        roots[:, 1 : degree // 2 * 2 : 2] = np.conj(roots[:, 0 : degree // 2 * 2 : 2])
        coeffs = np.array([np.poly(r).real for r in roots]) * rng.choice([-1.0, 1.0], size=(400, 1))
        expected = np.array([np.all(np.roots(c).real < 0) for c in coeffs])
        assert expected[:200].all() and not expected[200:].all()
        np.testing.assert_array_equal(hurwitz_stable(coeffs), expected)
    ks = np.linspace(0.0, 20000.0, 801)
    for b in (0.0, 0.4, 5.0, 20.0):
        a0, a1 = loop.continuous_matrices(b)
        eig = np.linalg.eigvals(a0[None] + ks[:, None, None] * a1[None]).real.max(axis=1) < 0
        assert eig.any() and not eig.all()
        np.testing.assert_array_equal(loop.continuous_stable(ks, b), eig)
