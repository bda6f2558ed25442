"""Routh-Hurwitz stability test for real polynomials.

Coefficients are given highest power first, as numpy's ``np.roots`` takes them:
``[a_n, a_{n-1}, ..., a_0]`` for a_n s^n + ... + a_0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import InputError

__all__ = ["RouthResult", "hurwitz_cubic", "hurwitz_quartic", "hurwitz_stable", "routh"]


@dataclass(frozen=True)
class RouthResult:
    """The Routh array of a polynomial and what it says."""

    array: np.ndarray
    """Routh array, shape (n + 1, ceil((n + 1) / 2)); row i belongs to s^(n - i)."""
    sign_changes: int
    """Sign changes in the first column = roots in the open right half-plane."""
    zero_row: bool
    """A row of zeros appeared (roots symmetric about the origin; replaced by the auxiliary
    polynomial's derivative)."""
    zero_pivot: bool
    """A zero appeared in the first column of a non-zero row (replaced by a small epsilon)."""
    stability: str
    """'stable' (all roots in the open left half-plane), 'marginal' (none on the right, some on
    the imaginary axis), or 'unstable'."""

    @property
    def stable(self) -> bool:
        return self.stability == "stable"


def _trim(coeffs) -> np.ndarray:
    c = np.atleast_1d(np.asarray(coeffs, dtype=float))
    if not np.all(np.isfinite(c)):
        raise InputError("polynomial coefficients must be finite", "coeffs")
    nonzero = np.flatnonzero(c)
    if len(nonzero) == 0:
        raise InputError("the zero polynomial has no Routh array", "coeffs")
    return c[nonzero[0] :]


def routh(coeffs, epsilon: float = 1e-9) -> RouthResult:
    """Routh array of a real polynomial, with the textbook special cases.

    * A zero in the first column of a row that is not all zero is replaced by
      ``epsilon * scale`` (scale: the largest magnitude in the array so far); the sign changes
      are those of the limit epsilon -> 0+.
    * A row of zeros is replaced by the coefficients of the derivative of the auxiliary
      polynomial formed from the row above; the polynomial then has roots symmetric about the
      origin, and those on the imaginary axis make it marginal.

    Args:
        coeffs: [a_n, ..., a_0], highest power first; leading zeros are dropped.
        epsilon: relative size of the replacement of a zero pivot.

    Returns:
        The array, the number of right-half-plane roots and the verdict.
    """
    c = _trim(coeffs)
    if c[0] < 0:
        c = -c
    n = len(c) - 1
    width = n // 2 + 1
    table = np.zeros((n + 1, width))
    table[0, : len(c[0::2])] = c[0::2]
    if n >= 1:
        table[1, : len(c[1::2])] = c[1::2]
    zero_row = zero_pivot = False
    # a root at the origin: the constant term vanishes; count it as marginal
    origin_root = c[-1] == 0.0
    scale = np.abs(c).max()
    for i in range(1, n + 1):
        tol = 1e-12 * scale
        if np.all(np.abs(table[i]) <= tol):
            zero_row = True
            order = n - i + 1  # the auxiliary polynomial belongs to row i - 1, of power s^order
            powers = order - 2 * np.arange(width)
            table[i] = np.where(powers > 0, table[i - 1] * powers, 0.0)
        if abs(table[i, 0]) <= tol:
            zero_pivot = True
            table[i, 0] = epsilon * scale
        if i == n:
            break
        for j in range(width - 1):
            table[i + 1, j] = (table[i, 0] * table[i - 1, j + 1] - table[i - 1, 0] * table[i, j + 1]) / table[i, 0]
        scale = max(scale, np.abs(table[i + 1]).max())
    first = table[:, 0]
    signs = np.sign(first)
    changes = int(np.sum(signs[1:] != signs[:-1]))
    if changes > 0:
        stability = "unstable"
    elif zero_row or origin_root:
        stability = "marginal"
    else:
        stability = "stable"
    return RouthResult(table, changes, zero_row, zero_pivot, stability)


def hurwitz_cubic(a3: float, a2: float, a1: float, a0: float) -> bool:
    """a3 s^3 + a2 s^2 + a1 s + a0 is Hurwitz iff all a_i > 0 and a2 a1 > a3 a0 (a3 > 0 assumed)."""
    return bool(min(a3, a2, a1, a0) > 0 and a2 * a1 > a3 * a0)


def hurwitz_quartic(a4: float, a3: float, a2: float, a1: float, a0: float) -> bool:
    """a4 s^4 + ... + a0 is Hurwitz iff all a_i > 0, a3 a2 > a4 a1 and a3 a2 a1 > a4 a1^2 + a3^2 a0."""
    return bool(min(a4, a3, a2, a1, a0) > 0 and a3 * a2 > a4 * a1 and a3 * a2 * a1 > a4 * a1**2 + a3**2 * a0)


def hurwitz_stable(coeffs) -> np.ndarray:
    """Whether each real polynomial of a batch has all its roots in the open left half-plane:
    every entry of its Routh array's first column of the sign of the leading coefficient (the
    leading principal minors of the Hurwitz matrix positive; a zero pivot is not stable, as
    :func:`routh` calls it marginal or unstable). Vectorised over the batch (a 1-dof loop's
    polynomial at 2001 stiffnesses: one numpy pass per row of the array instead of 2001
    eigenvalue problems).

    Args:
        coeffs: shape (..., n + 1), highest power first, the leading coefficient non-zero.

    Returns:
        bool, shape (...).
    """
    c = np.asarray(coeffs, dtype=float)
    c = c * np.sign(c[..., :1])
    n = c.shape[-1] - 1
    width = n // 2 + 1

    def padded(row):
        return np.concatenate((row, np.zeros(row.shape[:-1] + (width - row.shape[-1],))), axis=-1)

    above, row = padded(c[..., 0::2]), padded(c[..., 1::2])
    ok = above[..., 0] > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(n):
            ok &= row[..., 0] > 0
            pivot = np.where(ok[..., None], row[..., :1], 1.0)
            above, row = row, padded((pivot * above[..., 1:] - above[..., :1] * row[..., 1:]) / pivot)
    return ok
