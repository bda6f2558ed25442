"""The first unstable stiffness of a sampled loop: the lowest k of a grid at which the spectral
radius of the loop's map reaches 1, then the root of radius(k) = 1 in the grid interval below it
(Brent's method, :func:`scipy.optimize.brentq`, or bisection). One search for the loop that runs
(:class:`.linearised.LinearisedLoop`), its 1-dof reduction (:class:`.reduced.ReducedLoop`) and the
sampled 1-dof loop of the paper (:func:`.sampled.k_margin_sampled`); the first two are an affine
family in the virtual environment's stiffness and damping (:class:`AffineFamily`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .margins import bisect_boundary

__all__ = ["AffineFamily", "first_unstable", "live_states"]


@dataclass(frozen=True)
class AffineFamily:
    """A(k, b) = A0 + (k - k0) Ak + (b - b0) Ab: a sampled loop's map, affine in the virtual
    environment's stiffness k [N/m] and damping b [N s/m]; A0, Ak, Ab shape (n, n) (Ab None: no
    b term)."""

    A0: np.ndarray
    Ak: np.ndarray
    Ab: np.ndarray | None = None
    k0: float = 0.0
    b0: float = 0.0

    def stack(self, ks, bs=None) -> np.ndarray:
        """A(k, b) for arrays of k (and b, default b0), shape (ks.size, n, n)."""
        ks = np.asarray(ks, dtype=float)
        stack = self.A0[None] + (ks.ravel() - self.k0)[:, None, None] * self.Ak[None]
        if self.Ab is None:
            return stack
        bs = np.full_like(ks, self.b0) if bs is None else np.broadcast_to(np.asarray(bs, dtype=float), ks.shape)
        return stack + (bs.ravel() - self.b0)[:, None, None] * self.Ab[None]

    def radius(self, ks, bs=None) -> np.ndarray:
        """Spectral radius of A(k, b) for arrays of k (and b), shape like ``ks``."""
        return np.abs(np.linalg.eigvals(self.stack(ks, bs))).max(axis=1).reshape(np.shape(ks))

    def deflated(self) -> AffineFamily:
        """The same family on its :func:`live_states` only: every A(k, b) has the eigenvalues of
        the deflated one and as many zeros as states dropped (the eigenvalue work falls as the
        cube of the size: the device's acceleration, which no state of the loop reads, drops 5
        of the paper's 40 states and a third of the cost)."""
        live = live_states(*(m for m in (self.A0, self.Ak, self.Ab) if m is not None))
        if len(live) == len(self.A0):
            return self
        cut = np.ix_(live, live)
        return AffineFamily(self.A0[cut], self.Ak[cut], None if self.Ab is None else self.Ab[cut], self.k0, self.b0)


def live_states(*matrices: np.ndarray) -> np.ndarray:
    """The states (indices into (n,)) left once those that no state reads (a zero column in every
    matrix) or that no state writes (a zero row) are dropped, repeatedly. Each dropped state is
    an exact eigenvalue 0 of every combination of the matrices (the matrix is block triangular
    with a 1 x 1 zero block there), the others are the eigenvalues of the rest."""
    used = np.any([m != 0.0 for m in matrices], axis=0)
    live = np.arange(len(used))
    while len(live):
        block = used[np.ix_(live, live)]
        keep = block.any(axis=0) & block.any(axis=1)
        if keep.all():
            break
        live = live[keep]
    return live


def first_unstable(radius, ks: np.ndarray, stride: int = 1, chunk: int | None = None, xtol: float = 1e-10,
                   rtol: float = 4 * np.finfo(float).eps, bisect: bool = False, start=None) -> float | None:
    """The lowest k [N/m] at which the spectral radius reaches 1 over the increasing grid ``ks``
    (N,): None when below 1 on the whole grid, ``start`` when not below 1 at ks[0] (default ks[0]),
    else the root of radius = 1 between the grid's last stable and first unstable k (Brent's
    method to ``xtol`` times the interval's top plus ``rtol`` relative; a radius that is not
    finite counts as 2). ``bisect``: bisection instead, to ``xtol`` relative, its stable end
    returned (:func:`.margins.bisect_boundary`; for the paper's 1-dof readings, whose command
    scipy.optimize's import would slow down by ~1.2 s, measured on the loaded 2-core machine).

    Args:
        radius: vectorised, k (M,) -> the spectral radius at each k (M,).
        stride, chunk: the grid is scanned from below at every ``stride``-th k, ``chunk`` of them
            per call of ``radius`` (None: all at once; no k above the first unstable one is
            evaluated), then at the k between the last stable and the first unstable of those:
            the grid interval of the full scan unless a whole unstable window lies between two
            scanned k.
    """
    scanned = np.unique(np.append(np.arange(0, len(ks), stride), len(ks) - 1))
    chunk = len(scanned) if chunk is None else chunk
    first = None
    for start in range(0, len(scanned), chunk):
        bad = np.nonzero(radius(ks[scanned[start : start + chunk]]) >= 1.0)[0]
        if len(bad):
            j = start + int(bad[0])
            first, below = int(scanned[j]), int(scanned[j - 1]) if j else -1
            break
    if first is None:
        return None
    between = np.arange(below + 1, first)
    if len(between):
        bad = np.nonzero(radius(ks[between]) >= 1.0)[0]
        first = int(between[bad[0]]) if len(bad) else first
    if first == 0:
        return float(ks[0]) if start is None else start

    lo, hi = float(ks[first - 1]), float(ks[first])
    if bisect:
        return float(bisect_boundary(lambda k: radius(np.array([k]))[0] < 1.0, lo, hi, rel=xtol)[0])
    from scipy.optimize import brentq  # (here: see ``bisect``; the loop that runs has imported it already)

    def excess(k):
        r = radius(np.array([k]))[0]
        return r - 1.0 if np.isfinite(r) else 1.0

    return float(brentq(excess, lo, hi, xtol=xtol * hi, rtol=rtol))
