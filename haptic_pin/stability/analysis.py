"""One call for the whole 1-dof analysis that ``haptic stability`` prints (plain data)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .loop import TABLE_1, LoopParameters, characteristic_polynomial, closed_loop
from .margins import k_margin, stable_over_k
from .routh import routh
from .sampled import k_margin_sampled, spectral_radius

__all__ = ["PAPER_STIFFNESSES", "READINGS", "StabilityReport", "analyse", "stability_map"]

PAPER_STIFFNESSES = (331.0, 2483.0)
"""The paper's claims: stable at soft tissue (331 N/m) and bone-like (2483 N/m) stiffness."""
READINGS = {
    "paper": "the paper's reading of Fig. 12 (gives Eq. 18): the plant 1/P, no acceleration feed-forward, "
    "no filters, no hand",
    "physical": "Eq. 13's device held by a massless hand (spring-damper), ideal sensor; no feed-forward, no filters",
    "reduced": "the simulated law along the path's normal: task inertia, hand mass-spring-damper, the law's "
    "feed-forward with its filter, sensor filter, PI(D), hold, delay (1 dof of the loop that runs)",
}
"""What each 1-dof reading assumes (``reduced``: :mod:`.reduced`, the loop that runs along one axis)."""


@dataclass(frozen=True)
class StabilityReport:
    """Everything the analysis finds at one parameter set (see :func:`analyse`)."""

    parameters: dict
    model: str
    sample_time: float
    delay: int
    numerator: np.ndarray
    """Closed-loop numerator at p.k, highest power of s first."""
    denominator: np.ndarray
    characteristic_polynomial: np.ndarray
    routh_array: np.ndarray
    sign_changes: int
    stable: bool
    """Continuous-time loop stable at p.k."""
    k_max_continuous: float | None
    """None: unbounded (see ``k_max_continuous_reason``)."""
    k_max_continuous_reason: str
    k_max_sampled: float | None
    """None: stable over the whole search range (1e8 N/m)."""
    claims: dict
    """{k: {'continuous': bool, 'sampled': bool}} at the paper's two stiffnesses."""
    k_values: np.ndarray
    """The sweep [N/m], shape (points,)."""
    stable_continuous_sweep: np.ndarray
    """bool, shape (points,)."""
    spectral_radius_sweep: np.ndarray
    """Sampled loop's spectral radius over the sweep, shape (points,)."""
    interval_continuous: tuple | None = None
    """(k_low, k_high) [N/m]: the stable range of k around p.k in continuous time (k_high None:
    unbounded; None: unstable at p.k)."""
    interval_sampled: tuple | None = None
    """The same for the sampled loop (searched over 1e-3 .. 1e8 N/m)."""

    def to_dict(self) -> dict:
        """The report as ``haptic stability --json`` prints it (arrays as arrays)."""
        return {
            "model": self.model, "assumes": READINGS[self.model], "numerator": self.numerator,
            "denominator": self.denominator, "characteristic_polynomial": self.characteristic_polynomial,
            "routh_array": self.routh_array, "sign_changes": self.sign_changes, "stable": self.stable,
            "k_max_continuous": self.k_max_continuous, "k_max_continuous_reason": self.k_max_continuous_reason,
            "k_max_sampled": self.k_max_sampled, "stable_range_continuous": self.interval_continuous,
            "stable_range_sampled": self.interval_sampled, "sample_time": self.sample_time, "delay": self.delay,
            "paper_claims": {f"{k:g}": v for k, v in self.claims.items()}, "parameters": self.parameters,
        }


def _interval(stable, k: float, lo: float = 1e-3, hi: float = 1e8, points: int = 800):
    """The range of k around ``k`` where ``stable(ks)`` (vectorised) holds, refined by bisection."""
    if not stable(np.array([k]))[0]:
        return None
    ks = np.unique(np.concatenate((np.geomspace(lo, hi, points), [k])))
    ok = stable(ks)
    i = int(np.searchsorted(ks, k))
    j = i
    while j > 0 and ok[j - 1]:
        j -= 1
    m = i
    while m < len(ks) - 1 and ok[m + 1]:
        m += 1

    def refine(a, b):  # a stable, b unstable
        for _ in range(80):
            mid = 0.5 * (a + b)
            a, b = (mid, b) if stable(np.array([mid]))[0] else (a, mid)
        return float(a)

    low = 0.0 if j == 0 else refine(ks[j], ks[j - 1])
    high = None if m == len(ks) - 1 else refine(ks[m], ks[m + 1])
    return low, high


def analyse(
    p: LoopParameters = TABLE_1,
    model: str = "paper",
    sample_time: float = 1e-3,
    delay: int = 0,
    k_range: tuple[float, float] = (1.0, 1e4),
    points: int = 400,
    log: bool = True,
) -> StabilityReport:
    """Continuous and sampled stability of the loop at p and over a range of k."""
    num, den = closed_loop(p, model)
    char = characteristic_polynomial(p, model)
    r = routh(char)
    margin = k_margin(p, model, k_min=0.0)
    k_sampled = k_margin_sampled(p, model, sample_time, delay)
    ks = np.geomspace(*k_range, points) if log else np.linspace(*k_range, points)
    claims = {}
    for k in PAPER_STIFFNESSES:
        claims[k] = {
            "continuous": bool(stable_over_k(p, model, [k])[0]),
            "sampled": bool(spectral_radius(p, model, [k], sample_time, delay)[0] < 1.0),
        }
    return StabilityReport(
        parameters=p.as_dict(),
        model=model,
        sample_time=sample_time,
        delay=delay,
        numerator=num,
        denominator=den,
        characteristic_polynomial=char,
        routh_array=r.array,
        sign_changes=r.sign_changes,
        stable=r.stable,
        k_max_continuous=margin.k_max,
        k_max_continuous_reason=margin.binding,
        k_max_sampled=k_sampled,
        claims=claims,
        k_values=ks,
        stable_continuous_sweep=stable_over_k(p, model, ks),
        spectral_radius_sweep=spectral_radius(p, model, ks, sample_time, delay),
        interval_continuous=_interval(lambda k: stable_over_k(p, model, k), p.k),
        interval_sampled=_interval(lambda k: spectral_radius(p, model, k, sample_time, delay) < 1.0, p.k),
    )


def stability_map(
    p: LoopParameters,
    model: str,
    ks: np.ndarray,
    name: str,
    values: np.ndarray,
    sample_time: float | None = None,
    delay: int = 0,
) -> np.ndarray:
    """Stable region over k and a second parameter (e.g. 'Kp' or 'M').

    Returns:
        bool array, shape (len(values), len(ks)): continuous time when ``sample_time`` is None,
        else the sampled loop.
    """
    grid = np.zeros((len(values), len(ks)), dtype=bool)
    for i, value in enumerate(values):
        q = p.with_(**{name: float(value)})
        if sample_time is None:
            grid[i] = stable_over_k(q, model, ks)
        else:
            grid[i] = spectral_radius(q, model, ks, sample_time, delay) < 1.0
    return grid
