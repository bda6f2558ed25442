"""The Z-width of the loop that runs: the stable region of the virtual environment's stiffness k
and damping b at a pose (Colgate & Brown 1994), from one linearisation of the loop
(:mod:`.predictive`) and, beside it, the 1-dof reduction's continuous-time boundary
(:mod:`.reduced`) and Colgate & Schenkel's passivity bound. Above both, so neither imports the
other for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import ConfigError
from .linearisation import linearise
from .reduced import reduced_loop

__all__ = ["ZWidth", "zwidth"]


@dataclass(frozen=True)
class ZWidth:
    """The stable region of the virtual environment's (k, b) at a pose (Colgate & Brown 1994).

    Arrays over the virtual damping ``b`` [N s/m], shape (nb,): ``k_max_sampled`` (the loop that
    runs: first unstable k [N/m], NaN when stable to ``k_range[1]``, 0 when unstable at k_range[0]),
    ``k_max_continuous`` (the 1-dof reduction in continuous time, same conventions) and
    ``k_max_passive`` = 2 (B_a - |b|) / T (Colgate & Schenkel's passivity bound b_device > kT/2 +
    |b|, B_a the device's viscous damping along the axis; negative: no passive k). ``radius``:
    spectral radius on the grid ``ks`` x ``b``, shape (nk, nb).
    """

    b: np.ndarray
    ks: np.ndarray
    radius: np.ndarray
    k_max_sampled: np.ndarray
    k_max_continuous: np.ndarray
    k_max_passive: np.ndarray
    device_damping: float
    period: float
    pose: np.ndarray

    def to_dict(self) -> dict:
        clean = lambda a: [None if not np.isfinite(x) else float(x) for x in a]  # noqa: E731
        return {
            "b": self.b.tolist(),
            "k_max_sampled": clean(self.k_max_sampled),
            "k_max_continuous": clean(self.k_max_continuous),
            "k_max_passive": self.k_max_passive.tolist(),
            "device_damping": self.device_damping,
            "sample_time": self.period,
            "pose": self.pose.tolist(),
        }


def zwidth(config, mech=None, pose=None, b_range=(0.0, 20.0), k_range=(0.0, 20000.0), points: int = 20) -> ZWidth:
    """:class:`ZWidth` on ``points`` x ``points`` (b, k) values; one linearisation (A is affine
    in k and b), then eigenvalues.

    Raises:
        LinearisationError, ConfigError.
    """
    b_lo, b_hi = (float(x) for x in b_range)
    k_lo, k_hi = (float(x) for x in k_range)
    if not (np.isfinite([b_lo, b_hi, k_lo, k_hi]).all() and 0 <= b_lo < b_hi and 0 <= k_lo < k_hi):
        raise ConfigError("Z-width ranges must be finite with 0 <= low < high", "zwidth")
    lin, point = linearise(config, mech, pose)
    bs = np.linspace(b_lo, b_hi, points)
    ks = np.linspace(k_lo, k_hi, points)
    kk, bb = np.meshgrid(ks, bs, indexing="ij")
    radius = lin.radius(kk, bb)
    k_samp = np.array([_nan_none(lin.first_unstable(k_lo, k_hi, b=b)) for b in bs])
    reduced = reduced_loop(config, mech, point.pose)
    fine = np.linspace(k_lo, k_hi, 2001)
    k_cont = []
    for b in bs:
        ok = reduced.continuous_stable(fine, b)
        k_cont.append(np.nan if ok.all() else float(fine[int(np.argmin(ok))]))
    passive = 2.0 * (reduced.B_a - np.abs(bs)) / lin.period
    return ZWidth(bs, ks, radius, k_samp, np.array(k_cont), passive, reduced.B_a, lin.period, point.pose)


def _nan_none(x):
    return np.nan if x is None else x
