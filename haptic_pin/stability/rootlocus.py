"""Root loci of the 1-dof loop: over a gain g scaling the controller (K_p, K_i, K_d -> g K_p, ...),
or over the virtual stiffness k. Computed apart from plotting (see :mod:`.plots`).

Both characteristic polynomials are affine in the parameter, p(s) = p0(s) + g p1(s), so the locus
is the roots of p0 + g p1: batched companion-matrix eigenvalues, branches matched by continuity.
For a proper open loop p1/p0 the same loci come from python-control's ``root_locus_map`` (the
tests check that).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import ConfigError
from .loop import TABLE_1, LoopParameters, highest_first, raw_characteristic
from .margins import affine_in_k, affine_polynomials, bisect_boundary
from .routh import routh

__all__ = ["RootLocus", "batched_roots", "grid_root_locus", "root_locus"]


def batched_roots(p0: np.ndarray, p1: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Roots of p0 + g p1 for every g, shape (N, n) complex; p0, p1 highest power first."""
    gains = np.asarray(gains, dtype=float)
    coeffs = p0[None, :] + gains[:, None] * p1[None, :]
    lead = coeffs[:, 0]
    if np.any(lead == 0):
        raise ConfigError("the leading coefficient vanishes for some gains; the degree drops", key="gains")
    n = coeffs.shape[1] - 1
    companion = np.zeros((len(gains), n, n))
    companion[:, 0, :] = -coeffs[:, 1:] / lead[:, None]
    companion[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.linalg.eigvals(companion)


def _match_branches(loci: np.ndarray) -> np.ndarray:
    """Reorder each row's roots to continue the previous row's branches (greedy nearest)."""
    out = loci.copy()
    for i in range(1, len(out)):
        prev, row = out[i - 1], list(out[i])
        ordered = []
        for r in prev:
            j = int(np.argmin([abs(r - c) for c in row]))
            ordered.append(row.pop(j))
        out[i] = ordered
    return out


@dataclass(frozen=True)
class RootLocus:
    """Closed-loop poles over a parameter."""

    parameter: str
    """'gain' (a scaling of the controller gains) or 'k' (virtual stiffness [N/m])."""
    values: np.ndarray
    """Parameter values, shape (N,)."""
    loci: np.ndarray
    """Closed-loop poles, shape (N, n) complex [rad/s]; column j is branch j."""
    crossing: float | None
    """Parameter value at which a branch first enters the right half-plane, or None."""
    crossing_poles: np.ndarray | None
    """Poles at the crossing (a pair on the imaginary axis at the crossing frequency)."""
    crossings: list[tuple[float, str]]
    """Every change of stability along ``values``: (value, 'enters' or 'leaves' the right
    half-plane) — a branch enters when stability is lost, leaves when it is gained."""


def _polys(p: LoopParameters, model: str, parameter: str):
    if parameter == "k":
        return affine_in_k(p, model)
    if parameter == "gain":  # p(g) = det with the gains scaled by g: affine in g
        return affine_polynomials(
            lambda g: highest_first(
                raw_characteristic(p.with_(Kp=g * p.Kp, Ki=g * p.Ki, Kd=g * p.Kd), model, integral=bool(p.Ki))
            )
        )
    raise ConfigError(f"parameter must be 'gain' or 'k', got {parameter!r}", key="parameter")


def root_locus(
    p: LoopParameters = TABLE_1, model: str = "paper", parameter: str = "gain", values: np.ndarray | None = None
) -> RootLocus:
    """Root locus of the loop over ``parameter``; the first right-half-plane crossing, if any.

    Args:
        p: loop parameters at gain 1 (the gains scaled by the 'gain' parameter).
        model: 'paper' or 'physical'.
        parameter: 'gain' or 'k'.
        values: parameter values, shape (N,); default: 400 log-spaced values over 1e-3..1e3
            (gain) or 1..1e6 N/m (k).
    """
    if values is None:
        values = np.logspace(-3, 3, 400) if parameter == "gain" else np.logspace(0, 6, 400)
    values = np.asarray(values, dtype=float)
    p0, p1 = _polys(p, model, parameter)
    loci = _match_branches(batched_roots(p0, p1, values))
    unstable = np.array([not routh(p0 + g * p1).stable for g in values])
    crossings = []
    for i in np.flatnonzero(unstable[1:] != unstable[:-1]):
        stable_lo = not unstable[i]
        _, hi = bisect_boundary(lambda g: routh(p0 + g * p1).stable, values[i], values[i + 1])
        crossings.append((float(hi), "enters" if stable_lo else "leaves"))
    crossing = next((value for value, way in crossings if way == "enters"), None)
    poles = np.roots(p0 + crossing * p1) if crossing is not None else None
    return RootLocus(parameter, values, loci, crossing, poles, crossings)


def grid_root_locus(p0: np.ndarray, p1: np.ndarray, values: np.ndarray, parameter: str = "k") -> RootLocus:
    """Root locus of p0 + g p1 (highest power first) over ``values`` (N,), its stability read off
    the roots on the grid itself (no refinement): each crossing at the first value past a change."""
    loci = _match_branches(batched_roots(p0, p1, values))
    stable = np.all(loci.real < 0, axis=1)
    crossings = [(float(values[i]), "enters" if not stable[i] else "leaves")
                 for i in np.nonzero(np.diff(stable.astype(int)))[0] + 1]
    first = int(np.argmin(stable))
    crossing = None if stable.all() else float(values[first])
    return RootLocus(parameter, values, loci, crossing, None if crossing is None else loci[first], crossings)
