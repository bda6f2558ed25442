"""The first-order low-pass filter sampled at period T, y[k] = a y[k-1] + (1 - a) u[k]: its pole
a = exp(-2 pi f_c T), the sampled image of the continuous pole at -2 pi f_c [rad/s] (one place
for it: the law, the passivity layer and the 1-dof reduction use it; no filter at f_c = inf).
"""

from __future__ import annotations

import numpy as np

__all__ = ["low_pass_pole"]


def low_pass_pole(cutoff: float, period: float) -> float:
    """The pole a [-] of a first-order low-pass at cut-off ``cutoff`` f_c [Hz] sampled every
    ``period`` T [s]: exp(-2 pi f_c T); 0 (no filter) when f_c is not finite."""
    return 0.0 if not np.isfinite(cutoff) else float(np.exp(-2.0 * np.pi * cutoff * period))
