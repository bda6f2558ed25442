"""Stability margins over the virtual stiffness k, in continuous time.

The characteristic polynomial of both loops is affine in k: p(s; k) = p0(s) + k p1(s). Its
Hurwitz conditions — every coefficient positive and the Hurwitz determinants Delta_2 ..
Delta_{n-1} positive — are then polynomials in k, built here exactly (Laplace expansion of the
Hurwitz minors with polynomial-in-k entries). The margin k_max is the first positive root of a
condition at which stability is lost, found from the roots and polished by bisection on the Routh
test; when no condition ever turns negative, k_max is unbounded and the report names the
conditions that keep it so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

from ..exceptions import ConfigError
from .loop import TABLE_1, LoopParameters, highest_first, polynomial_det, raw_characteristic
from .routh import routh

__all__ = [
    "KMargin",
    "affine_in_k",
    "affine_polynomials",
    "bisect_boundary",
    "hurwitz_conditions",
    "k_margin",
    "stable_over_k",
]


def affine_polynomials(at) -> tuple[np.ndarray, np.ndarray]:
    """(p0, p1), highest power first, padded to one length, with at(x) = p0 + x p1.

    ``at(x)`` returns a characteristic polynomial (highest power first) that is affine in x; the
    affinity is checked at x = 2 and the sign fixed once so that the leading coefficient is
    positive.

    Raises:
        ConfigError: ``at`` is not affine in x.
    """
    c0, c1, c2 = at(0.0), at(1.0), at(2.0)
    n = max(len(c0), len(c1), len(c2))
    c0, c1, c2 = (np.pad(c, (n - len(c), 0)) for c in (c0, c1, c2))
    p1 = c1 - c0
    if not np.allclose(c2, c0 + 2 * p1, rtol=1e-9, atol=1e-9 * np.abs(c2).max()):
        raise ConfigError("the characteristic polynomial is not affine in the parameter", key="parameter")
    if c1[0] < 0:
        c0, p1 = -c0, -p1
    return c0, p1


def affine_in_k(p: LoopParameters, model: str) -> tuple[np.ndarray, np.ndarray]:
    """(p0, p1), highest power first, with p(s; k) = p0 + k p1 (leading coefficient positive)."""
    return affine_polynomials(lambda k: highest_first(raw_characteristic(p.with_(k=k), model)))


def bisect_boundary(stable, lo: float, hi: float, rel: float = 1e-15, max_steps: int = 200) -> tuple[float, float]:
    """Narrow [lo, hi] around the value where ``stable(x)`` changes, keeping stable(lo) as it is.

    Returns:
        (lo, hi) with hi - lo <= rel * |hi| (or after max_steps halvings).
    """
    side = stable(lo)
    for _ in range(max_steps):
        if hi - lo <= rel * abs(hi):
            break
        mid = 0.5 * (lo + hi)
        if stable(mid) == side:
            lo = mid
        else:
            hi = mid
    return lo, hi


def hurwitz_conditions(p0: np.ndarray, p1: np.ndarray) -> list[tuple[str, Polynomial]]:
    """The Hurwitz conditions of p0 + k p1 as polynomials in k (each must be > 0 for stability).

    Returns:
        [(name, polynomial in k)]: 'a_i' for each coefficient of s^i, 'Delta_j' for the Hurwitz
        determinants j = 2 .. n - 1 (leading coefficient a_n assumed positive).
    """
    coeffs = [np.array([c0, c1]) for c0, c1 in zip(p0, p1)]  # a_n .. a_0 in k, lowest power first
    n = len(coeffs) - 1
    conditions = [(f"a_{n - i}", Polynomial(c)) for i, c in enumerate(coeffs)]

    def a(i):  # coefficient of s^(n - i), zero outside the range
        return coeffs[i] if 0 <= i <= n else np.zeros(1)

    for j in range(2, n):
        # Hurwitz matrix H[r][c] = a_{2c - r + 1} in the a_n-first indexing
        minor = [[a(2 * col - row + 1) for col in range(j)] for row in range(j)]
        conditions.append((f"Delta_{j}", Polynomial(polynomial_det(minor))))
    return conditions


@dataclass(frozen=True)
class KMargin:
    """Result of :func:`k_margin`."""

    k_max: float | None
    """Largest k [N/m] such that the loop is stable on (k_min, k_max); None when unbounded,
    0.0 when unstable already at k_min."""
    binding: str
    """The Hurwitz condition that is lost at k_max, or (unbounded) why it never is."""
    conditions: list[tuple[str, list[float]]]
    """Each Hurwitz condition as polynomial coefficients in k, lowest power first."""


def _stable(p0, p1, k) -> bool:
    return routh(p0 + k * p1).stable


def k_margin(p: LoopParameters = TABLE_1, model: str = "paper", k_min: float = 0.0) -> KMargin:
    """The stiffness margin k_max of the continuous-time loop (all other parameters fixed).

    Args:
        p: loop parameters (p.k is ignored).
        model: 'paper' or 'physical' (see :mod:`haptic_pin.stability.loop`).
        k_min: lower end of the stiffness range [N/m]; stability is required from just above it.
    """
    p0, p1 = affine_in_k(p, model)
    conditions = hurwitz_conditions(p0, p1)
    as_lists = [(name, poly.coef.tolist()) for name, poly in conditions]
    k_start = max(k_min, 0.0)
    probe = k_start + max(1e-9, 1e-9 * k_start)
    if not _stable(p0, p1, probe):
        return KMargin(0.0, "unstable already at k_min", as_lists)
    candidates = []
    for name, poly in conditions:
        roots = poly.roots() if poly.degree() > 0 else np.array([])
        for r in roots:
            if abs(r.imag) <= 1e-9 * max(1.0, abs(r.real)) and r.real > probe:
                candidates.append((r.real, name))
    for k_root, name in sorted(candidates):
        lo, hi = 0.999999 * k_root, 1.000001 * k_root
        if _stable(p0, p1, lo) and not _stable(p0, p1, hi):
            lo, _ = bisect_boundary(lambda k: _stable(p0, p1, k), lo, hi)  # on the Routh test
            return KMargin(lo, name, as_lists)
    # no condition changes sign for k > k_min: name the leading terms that keep them positive
    terms = []
    for name, poly in conditions:
        coef = np.trim_zeros(poly.coef, "b")
        degree = len(coef) - 1
        lead = coef[-1] if len(coef) else 0.0
        terms.append(f"{name} ~ {lead:+.4g}" + (f" k^{degree}" if degree > 1 else " k" if degree == 1 else ""))
    reason = "stable for every k > k_min: no Hurwitz condition has a root beyond it; leading terms " + "; ".join(terms)
    return KMargin(None, reason, as_lists)


def stable_over_k(p: LoopParameters, model: str, ks: np.ndarray) -> np.ndarray:
    """Vectorised stability at many k [N/m], shape (N,) -> bool (N,): all Hurwitz conditions > 0."""
    p0, p1 = affine_in_k(p, model)
    ks = np.asarray(ks, dtype=float)
    ok = np.ones(ks.shape, dtype=bool)
    for _, poly in hurwitz_conditions(p0, p1):
        ok &= poly(ks) > 0
    return ok
