"""Force-error metrics per task axis (the numbers behind Figs. 8 and 10).

The error is e = F_T - F_des: the wrench the device applies to the user's hand minus the one the
virtual environment asks for, per axis ``fx, fy`` [N] and ``tx, ty, tz`` [N m].

- ``rms``, ``max_abs``: over the whole run.
- ``steady_mean``: mean of e over the steady-state window, t >= ``steady_start`` to the end
  (default 1 s: past the closed loop's transient and the velocity filters' start-up; the whole
  run when it is shorter than that).
- ``*_percent_fs``: the same in % of the axis' full scale (:data:`haptic_pin.environment.FULL_SCALE`).
- ``settling_time``: the first time after which the 50 ms moving average of |e| stays below
  2 % of full scale (null if it never does).
- ``noise_rms``: RMS of e minus its 50 ms moving average, in the steady window (what the
  paper's plots show as noise).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..exceptions import ConfigError
from ..taskspace import FULL_SCALE, WRENCH_AXES

__all__ = ["AXES", "AxisMetrics", "MetricsTable", "force_error_metrics", "steady_window_start"]

AXES = WRENCH_AXES
"""Names of the five wrench axes, the order of every wrench array (:data:`haptic_pin.taskspace.WRENCH_AXES`)."""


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


def steady_window_start(time: np.ndarray, steady_start: float | None = None) -> float:
    """Start [s] of the steady-state window the metrics use: ``steady_start``, or for None 1 s
    (0, the whole run, when the run ends before 1 s).

    Raises:
        ConfigError: a given ``steady_start`` after the end of the run.
    """
    end = float(time[-1])
    if steady_start is None:
        return 1.0 if end >= 1.0 else 0.0
    if steady_start > end:
        raise ConfigError(f"steady_start ({steady_start:g} s) is after the session's end ({end:g} s)", "steady_start")
    return float(steady_start)


def force_error_metrics(
    time: np.ndarray, error: np.ndarray, steady_start: float | None = None, window: float = 0.05, task=None
) -> dict:
    """Metrics of a force-error history (definitions in the module docstring).

    Args:
        time: [s], shape (N,).
        error: F_T - F_des [N, N m], shape (N, 5).
        steady_start: start of the steady-state window [s] (None: see :func:`steady_window_start`).
        window: moving-average length for settling and noise [s].
        task: the device's :class:`~haptic_pin.taskspace.TaskSpace` (its wrench names and full
            scales; default: the paper's, :data:`AXES` and ``FULL_SCALE``).

    Returns:
        {axis: {"rms", "max_abs", "steady_mean", "rms_percent_fs", "max_abs_percent_fs",
        "steady_mean_percent_fs", "settling_time", "noise_rms"}} for each of :data:`AXES`; NaN
        samples (a diverged coupled run) make every entry of that axis NaN.
    """
    time = np.asarray(time, dtype=float)
    error = np.asarray(error, dtype=float)
    steady = time >= steady_window_start(time, steady_start)
    n = min(len(time), max(1, int(round(window / (time[1] - time[0])))))
    smooth = _moving_average(np.nan_to_num(error), n)
    result = {}
    names, scales = (AXES, FULL_SCALE) if task is None else (task.wrench_axes, task.full_scale)
    for j, axis in enumerate(names):
        e, fs = error[:, j], float(scales[j])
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


@dataclass(frozen=True)
class AxisMetrics:
    """The metrics of one wrench axis (definitions in the module docstring); N or N m, s, %."""

    axis: str
    rms: float
    max_abs: float
    steady_mean: float
    rms_percent_fs: float
    max_abs_percent_fs: float
    steady_mean_percent_fs: float
    settling_time: float | None
    noise_rms: float

    def to_dict(self) -> dict:
        """The entry of :func:`force_error_metrics`' dict (without ``axis``)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "axis"}


@dataclass(frozen=True)
class MetricsTable:
    """:func:`force_error_metrics` as a table: one :class:`AxisMetrics` row per axis of
    :data:`AXES`. ``table["fx"].rms``, ``table.column("rms")`` (shape (5,)); :meth:`to_dict`
    gives back the dict, so the JSON is the same."""

    rows: tuple[AxisMetrics, ...]

    @classmethod
    def from_dict(cls, metrics: dict) -> MetricsTable:
        return cls(tuple(AxisMetrics(axis, **metrics[axis]) for axis in AXES if axis in metrics))

    def __getitem__(self, axis: str) -> AxisMetrics:
        for row in self.rows:
            if row.axis == axis:
                return row
        raise KeyError(axis)

    def __iter__(self):
        return iter(self.rows)

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> np.ndarray:
        """One metric over the axes, shape (len(rows),) (None as NaN)."""
        return np.array([np.nan if getattr(r, name) is None else getattr(r, name) for r in self.rows], dtype=float)

    def to_dict(self) -> dict:
        return {row.axis: row.to_dict() for row in self.rows}

    def __repr__(self) -> str:
        lines = [f"{'axis':>5}{'rms':>11}{'max |e|':>11}{'steady mean':>13}{'% FS':>8}{'noise':>10}"]
        for r in self.rows:
            lines.append(
                f"{r.axis:>5}{r.rms:>11.4g}{r.max_abs:>11.4g}{r.steady_mean:>13.4g}"
                f"{r.steady_mean_percent_fs:>8.2f}{r.noise_rms:>10.3g}"
            )
        return "\n".join(lines)
