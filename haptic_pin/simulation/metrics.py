"""Force-error metrics per task axis (the numbers behind Figs. 8 and 10).

The error is e = F_T - F_des: the wrench the device applies to the user's hand minus the one the
virtual environment asks for, per axis ``fx, fy`` [N] and ``tx, ty, tz`` [N m].

- ``rms``, ``max_abs``: over the whole run.
- ``steady_mean``: mean of e over the steady-state window, t >= ``steady_start`` to the end
  (default 1 s: past the closed loop's transient and the velocity filters' start-up).
- ``*_percent_fs``: the same in % of the axis' full scale (:data:`haptic_pin.environment.FULL_SCALE`).
- ``settling_time``: the first time after which the 50 ms moving average of |e| stays below
  2 % of full scale (null if it never does).
- ``noise_rms``: RMS of e minus its 50 ms moving average, in the steady window (what the
  paper's plots show as noise).
"""

from __future__ import annotations

import numpy as np

from ..environment import FULL_SCALE

__all__ = ["AXES", "force_error_metrics"]

AXES = ("fx", "fy", "tx", "ty", "tz")
"""Names of the five wrench axes, the order of every wrench array."""


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over n samples (shorter at the ends), along axis 0."""
    if n <= 1:
        return x.copy()
    kernel = np.ones(n)
    out = np.empty_like(x)
    counts = np.convolve(np.ones(len(x)), kernel, mode="same")
    for j in range(x.shape[1]):
        out[:, j] = np.convolve(x[:, j], kernel, mode="same") / counts
    return out


def force_error_metrics(time: np.ndarray, error: np.ndarray, steady_start: float = 1.0, window: float = 0.05) -> dict:
    """Metrics of a force-error history (definitions in the module docstring).

    Args:
        time: [s], shape (N,).
        error: F_T - F_des [N, N m], shape (N, 5).
        steady_start: start of the steady-state window [s].
        window: moving-average length for settling and noise [s].

    Returns:
        {axis: {"rms", "max_abs", "steady_mean", "rms_percent_fs", "max_abs_percent_fs",
        "steady_mean_percent_fs", "settling_time", "noise_rms"}} for each of :data:`AXES`; NaN
        samples (a diverged coupled run) make every entry of that axis NaN.
    """
    time = np.asarray(time, dtype=float)
    error = np.asarray(error, dtype=float)
    steady = time >= steady_start
    if not np.any(steady):
        steady = np.ones_like(time, dtype=bool)
    n = max(1, int(round(window / (time[1] - time[0]))))
    smooth = _moving_average(np.nan_to_num(error), n)
    result = {}
    for j, axis in enumerate(AXES):
        e, fs = error[:, j], float(FULL_SCALE[j])
        if not np.all(np.isfinite(e)):
            result[axis] = dict.fromkeys(
                ("rms", "max_abs", "steady_mean", "rms_percent_fs", "max_abs_percent_fs", "steady_mean_percent_fs"),
                float("nan"),
            ) | {"settling_time": None, "noise_rms": float("nan")}
            continue
        rms = float(np.sqrt(np.mean(e**2)))
        max_abs = float(np.max(np.abs(e)))
        steady_mean = float(np.mean(e[steady]))
        outside = np.abs(smooth[:, j]) >= 0.02 * fs
        if not np.any(outside):
            settling = 0.0
        elif outside[-1]:
            settling = None
        else:
            settling = float(time[np.nonzero(outside)[0][-1] + 1] - time[0])
        noise = e[steady] - smooth[steady, j]
        result[axis] = {
            "rms": rms,
            "max_abs": max_abs,
            "steady_mean": steady_mean,
            "rms_percent_fs": 100.0 * rms / fs,
            "max_abs_percent_fs": 100.0 * max_abs / fs,
            "steady_mean_percent_fs": 100.0 * steady_mean / fs,
            "settling_time": settling,
            "noise_rms": float(np.sqrt(np.mean(noise**2))),
        }
    return result
