"""The loop that runs, linearised: the sampled closed-loop map about an equilibrium, affine in the
virtual environment's translational stiffness k and damping b, A(k, b) = A0 + k Ak + b Ab
(:class:`LinearisedLoop`), its spectral radius, least stable mode and first unstable k (by
:mod:`.ksearch`), with the neutral eigenvalues left out of them.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from ..taskspace import FULL_SCALE, WRENCH_AXES
from .ksearch import AffineFamily, first_unstable

__all__ = ["layout_offset", "LinearisedLoop", "neutral_count"]

_STRIDE = 4  # every 4th grid k scanned first (see LinearisedLoop.first_unstable)
_CHUNK = 8  # scanned k per eigenvalue batch
_NEUTRAL_TOLERANCE = 1e-8
"""|z - 1| below which an eigenvalue counts as 1 (:func:`neutral_count`): the finite
differences' rounding puts a neutral one within ~1e-10 of it; the slowest real modes of the loops
analysed (an integral of K_i T ~ 1e-4 per sample, a handle's slow drift) lie orders further."""


@dataclass(frozen=True)
class LinearisedLoop:
    """The sampled closed-loop map about an equilibrium, affine in the environment's
    translational stiffness k and damping b (the same on x and y): A(k, b) = A0 + k Ak + b Ab.

    Arrays: A0, Ak, Ab shape (n, n); x_eq the equilibrium state (n,), laid out as ``layout``
    ({name: size}); k0, b0 the stiffness [N/m] and damping [N s/m] at which x_eq was found.
    """

    A0: np.ndarray
    Ak: np.ndarray
    Ab: np.ndarray
    x_eq: np.ndarray
    layout: dict
    k0: float
    b0: float
    period: float
    assumptions: tuple
    axes: tuple = WRENCH_AXES
    """The wrench axes of the sensor reading (the task's)."""
    full_scale: np.ndarray = dataclasses.field(default_factory=lambda: FULL_SCALE)
    """Their full scales [N, N m]."""
    neutral: int = 0
    """How many eigenvalues of every A(k, b) are 1 to rounding (:func:`neutral_count`): a family
    of equilibria (a released handle left anywhere along a direction nothing holds) or a state its
    gain leaves constant. They neither grow nor decay and are left out of the spectral radius and
    the modes: at each (k, b) the ``neutral`` eigenvalues nearest 1, when within
    ``_NEUTRAL_TOLERANCE`` of it."""

    @functools.cached_property
    def _family(self) -> AffineFamily:
        """A(k, b) on the states that reach the eigenvalues other than 0 (:meth:`AffineFamily.deflated`)."""
        return AffineFamily(self.A0, self.Ak, self.Ab, self.k0, self.b0).deflated()

    def matrix(self, k: float, b: float | None = None) -> np.ndarray:
        """A(k, b), shape (n, n)."""
        b = self.b0 if b is None else b
        return self.A0 + (k - self.k0) * self.Ak + (b - self.b0) * self.Ab

    def _kept(self, w: np.ndarray) -> np.ndarray:
        """A mask over eigenvalues w (..., n): all but the ``neutral`` nearest 1 (when near it)."""
        keep = np.ones(w.shape, dtype=bool)
        if self.neutral:
            gap = np.abs(w - 1.0)
            order = np.argsort(gap, axis=-1)[..., : self.neutral]
            near = np.take_along_axis(gap, order, axis=-1) <= _NEUTRAL_TOLERANCE
            np.put_along_axis(keep, order, ~near, axis=-1)
        return keep

    def radius(self, ks, bs=None) -> np.ndarray:
        """Spectral radius of A(k, b) for arrays of k (and b), shape like ``ks`` (the neutral
        eigenvalues left out)."""
        w = np.linalg.eigvals(self._family.stack(ks, bs))
        return np.where(self._kept(w), np.abs(w), 0.0).max(axis=1).reshape(np.shape(ks))

    def first_unstable(self, k_lo: float, k_hi: float, b=None, points: int = 120, fast: bool = True) -> float | None:
        """The lowest k [N/m] in [k_lo, k_hi] with spectral radius >= 1 at damping b [N s/m]
        (default b0) (:func:`.ksearch.first_unstable`): over k_lo and ``points`` k geometric from
        1 N/m to k_hi, scanned at every ``_STRIDE``-th k, ``_CHUNK`` at a time, then Brent's root
        (1e-10 relative). ``fast`` False: the full scan, the root to 1e-8 relative (the former
        scan, which the tests compare this one with)."""
        ks = np.concatenate(([k_lo], np.geomspace(max(k_lo, 1.0), k_hi, points))) if k_hi > 1 else np.linspace(
            k_lo, k_hi, points)

        def radius(k):
            return self.radius(k, None if b is None else np.full_like(k, b))

        if not fast:
            return first_unstable(radius, ks, xtol=1e-8)
        return first_unstable(radius, ks, _STRIDE, _CHUNK, xtol=1e-12, rtol=1e-10)

    def eigenmode(self, k: float, b: float | None = None) -> tuple[complex, np.ndarray]:
        """The least stable eigenvalue z of A(k, b) (the neutral ones left out) and its
        eigenvector (n,)."""
        w, vec = np.linalg.eig(self.matrix(k, b))
        i = int(np.argmax(np.where(self._kept(w), np.abs(w), -1.0)))
        return w[i], vec[:, i]

    def mode(self, k: float, b: float | None = None) -> dict:
        """The least stable mode at (k, b): |z|, frequency [Hz], and the force axis it moves
        most (the sensor reading's share of each axis' full scale)."""
        z, v = self.eigenmode(k, b)
        start = layout_offset(self.layout, "reading")
        reading = np.abs(v[start : start + len(self.axes)]) / self.full_scale
        return {
            "abs_z": float(abs(z)),
            "frequency": float(abs(np.angle(z)) / (2.0 * np.pi * self.period)),
            "axis": self.axes[int(np.argmax(reading))] if np.any(reading > 0) else None,
        }


def layout_offset(layout: dict, name: str) -> int:
    """Index of the first entry of ``name`` in a state vector laid out as ``layout``."""
    start = 0
    for key, size in layout.items():
        if key == name:
            return start
        start += size
    raise KeyError(name)


def neutral_count(A0, Ak, Ab, k0: float, b0: float) -> int:
    """How many eigenvalues of A(k, b) stay at 1 (within ``_NEUTRAL_TOLERANCE``) over the
    environment's range of k and b: those of A0, of A at half and twice k0 (+1e3 N/m) and at
    twice b0 (+1 N s/m), the fewest of the four."""
    b = max(2.0 * b0, b0 + 1.0)
    family = AffineFamily(A0, Ak, Ab, k0, b0).deflated()  # (the states dropped: eigenvalues 0, not 1)
    ks = np.array([k0, 0.5 * k0 + 1.0, 2.0 * k0 + 1e3, k0])
    w = np.linalg.eigvals(family.stack(ks, np.array([b0, b0, b0, b])))
    return int(np.count_nonzero(np.abs(w - 1.0) <= _NEUTRAL_TOLERANCE, axis=1).min())
