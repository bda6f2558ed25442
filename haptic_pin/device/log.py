"""The log device: a recorded ``haptic run`` replayed period by period.

Sample k of the replay is the sample the recorded device reported at period k (its angles,
velocities and accelerations where it measured them, its F/T reading, its flags), available from
its instant t_k on, as a device's would be; the commands the loop writes move nothing (they are
kept: :meth:`LogDevice.commands`). Replaying a run through the same law repeats its commands;
a recording edited by hand (a NaN, a jump) tests what the loop does with such a sample.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from .._kernel_chain import _kernel
from ..exceptions import DataError, DeviceError
from ..reader import load_tree, read_bytes
from ..schema import Name, Positive, RealOrInf, number, record, validate
from .base import MEASURES, Device, DeviceInfo

__all__ = ["LogDevice"]

_SAMPLES = ("q", "v", "a", "wrench", "flags")


@record
class _Recorded:
    """A recorded device's declaration as a run's summary.json writes it (``device``)."""

    name: Name
    mechanism: Name
    joints: tuple[Name, ...]
    task_axes: tuple[Name, ...]
    max_rate: Positive
    command_window: number(gt=0, le=1.0)
    torque_limit: tuple[RealOrInf | None, ...]
    measures: tuple[Name, ...] = ()


@record
class _RecordedRun:
    """What the log device reads of a run's summary.json (the rest is not its concern)."""

    rate: Positive
    device: _Recorded


class LogDevice(Device):
    """A recording replayed at the rate it was recorded at.

    Args:
        samples: {"q", "v", "a": (N, n_ind) [rad, rad/s, rad/s^2], "wrench": (N, n_task) [N, N m],
            "flags": (N,) the samples' flags (haptic_device.h)}.
        info: the recorded device's declaration (its mechanism, joints, task rows, torque limits).
        rate: the rate it was recorded at [Hz] (the only one it replays at).
    """

    def __init__(self, samples: dict, info: DeviceInfo, rate: float):
        c = np.ascontiguousarray
        self._q, self._v, self._a, self._wrench = (c(samples[k], dtype=np.float64) for k in ("q", "v", "a", "wrench"))
        self._flags = c(samples["flags"], dtype=np.uint32)
        n, m = len(info.joints), len(info.task_axes)
        self.periods = len(self._q)
        shapes = (self._q.shape, self._v.shape, self._a.shape, self._wrench.shape, self._flags.shape)
        if self.periods == 0 or shapes != ((self.periods, n),) * 3 + ((self.periods, m), (self.periods,)):
            raise DataError(f"a log of (N, {n}) angles, velocities and accelerations, (N, {m}) wrenches and (N,) "
                            f"flags, got {', '.join(map(str, shapes))}")
        recorded = 0
        for bit in self._flags.tolist():
            recorded |= bit
        measures = frozenset(name for name, bit in MEASURES.items() if recorded & bit)
        self.info = replace(info, name="log", max_rate=float(rate), command_window=1.0, measures=measures)
        self.rate = float(rate)
        self._device = None

    @classmethod
    def from_folder(cls, folder) -> LogDevice:
        """The samples of a ``haptic run`` result folder (its ``timeseries.npz`` and
        ``summary.json``), up to the last period it ran.

        Raises:
            DataError: the folder holds no run's samples.
        """
        folder = Path(folder)
        summary = load_tree(folder / "summary.json", "a run's summary", fmt="json", error=DataError)
        if not isinstance(summary, dict) or "device" not in summary or "rate" not in summary:
            raise DataError(f"{folder} is not a result folder of haptic run (its summary.json names no device)")
        recorded = validate(_RecordedRun, {"rate": summary["rate"], "device": summary["device"]},
                            str(folder / "summary.json"), error=lambda message, key: DataError(message))
        raw = read_bytes(folder / "timeseries.npz", "a run's time series", kind="data", error=DataError)
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
                data = {k: npz[k] for k in ("status", *(f"sample_{k}" for k in _SAMPLES)) if k in npz.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError):
            raise DataError(f"{folder}/timeseries.npz is not the time series haptic run writes") from None
        if len(data) != 1 + len(_SAMPLES):
            raise DataError(f"{folder} is not a result folder of haptic run (no recorded samples)")
        status = data["status"]
        if status.ndim != 1 or not np.issubdtype(status.dtype, np.integer):
            raise DataError(f"{folder}/timeseries.npz: its status is not one integer per period")
        run = np.flatnonzero(status > 0)
        if len(run) == 0:
            raise DataError(f"{folder}: the recorded run has no period")
        last = int(run[-1]) + 1
        d = recorded.device
        if len(d.torque_limit) != len(d.joints):
            raise DataError(f"{folder}/summary.json: device.torque_limit has {len(d.torque_limit)} values for "
                            f"{len(d.joints)} joints")
        info = DeviceInfo(d.name, d.mechanism, d.joints, d.task_axes, d.max_rate, d.command_window,
                          tuple(float("inf") if x is None else float(x) for x in d.torque_limit), frozenset())
        samples = {k: data[f"sample_{k}"][:last] for k in _SAMPLES}
        if not all(np.issubdtype(x.dtype, np.number) for x in samples.values()):
            raise DataError(f"{folder}/timeseries.npz: its samples are not numbers")
        return cls(samples, info, recorded.rate)

    def check(self, mech, rate: float, needs: set[str]) -> None:
        super().check(mech, rate, needs)
        if abs(rate - self.rate) > 1e-9 * self.rate:
            raise DeviceError(f"a log replays at the rate it was recorded at ({self.rate:g} Hz), not {rate:g} Hz",
                              "log")

    def open(self, rate: float, periods: int) -> None:
        info = self.info
        self._device = _kernel.LogDevice(self._q, self._v, self._a, self._wrench, self._flags, info.mechanism,
                                         ",".join(info.joints), ",".join(info.task_axes), self.rate,
                                         list(info.torque_limit))

    def compiled(self):
        if self._device is None:
            raise DeviceError("open the log device first", "log")
        return self._device

    def commands(self) -> np.ndarray:
        """The torque demands the loop wrote, per period [N m] (N, n_ind), NaN where none came."""
        if self._device is None:
            return np.full((self.periods, len(self.info.joints)), np.nan)
        return np.array(self._device.commands()).reshape(self.periods, len(self.info.joints))

    def facts(self) -> dict:
        if self._device is None:
            return {}
        enabled, disabled = self._device.enabled_at, self._device.disabled_at
        return {"periods": self.periods, "enabled_at_period": None if enabled < 0 else enabled,
                "disabled_at_period": None if disabled < 0 else disabled}
