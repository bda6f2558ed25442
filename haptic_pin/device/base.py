"""The device interface in Python: what a device declares (:class:`DeviceInfo`) and what
``haptic run`` needs of an adapter (:class:`Device`).

The loop itself calls the adapter's compiled table (``haptic_pin/include/haptic_device.h``) from
its real-time thread; this class is the Python side of an adapter: it declares the device, opens
it for a run (a process, a port, a file), hands the loop the compiled table, and afterwards
reports what the device itself recorded.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np

from ..exceptions import DeviceError

__all__ = ["MEASURES", "Device", "DeviceInfo", "DeviceTruth", "measures_of"]

MEASURES = {"velocity": 1, "acceleration": 2, "wrench": 4}
"""The measurements a device may report (bits of a sample's flags, haptic_device.h)."""
SATURATED, FAULT = 8, 16


def measures_of(flags: int) -> frozenset[str]:
    """The measurement names of a flags word."""
    return frozenset(name for name, bit in MEASURES.items() if int(flags) & bit)


@dataclass(frozen=True)
class DeviceInfo:
    """What a device declares (``haptic_device_info``).

    Attributes:
        name: the adapter ("simulated", "log", a plugin's device name).
        mechanism: the mechanism it is (the URDF's robot name, ``Mechanism.model.name``).
        joints: its independent joints, in the order of every q and tau it exchanges.
        task_axes: the rows of its F/T reading (``TaskSpace.axes``: "x", "y", "rx", ...).
        max_rate: the highest control rate it follows [Hz].
        command_window: the fraction of a period, from its start, within which the command must
            be written (later: the device holds the last command; the loop counts a missed
            deadline).
        torque_limit: per joint, the largest torque demand its drives follow [N m] (inf: none).
        measures: what its samples carry besides the angles: "velocity", "acceleration", "wrench".
    """

    name: str
    mechanism: str
    joints: tuple[str, ...]
    task_axes: tuple[str, ...]
    max_rate: float
    command_window: float
    torque_limit: tuple[float, ...]
    measures: frozenset[str]

    @classmethod
    def from_kernel(cls, d: dict) -> DeviceInfo:
        """From a compiled device's ``info()``."""
        return cls(d["name"], d["mechanism"], tuple(x for x in d["joints"].split(",") if x),
                   tuple(x for x in d["task_axes"].split(",") if x), float(d["max_rate"]),
                   float(d["command_window"]), tuple(float(x) for x in d["torque_limit"]),
                   measures_of(d["measures"]))

    def kernel_fields(self) -> tuple:
        """The arguments of ``ShmPort.set_info`` (the compiled info's fields)."""
        flags = sum(MEASURES[m] for m in self.measures)
        return (self.name, self.mechanism, ",".join(self.joints), ",".join(self.task_axes), len(self.joints),
                len(self.task_axes), self.max_rate, self.command_window, list(self.torque_limit), flags)

    def to_dict(self) -> dict:
        return {"name": self.name, "mechanism": self.mechanism, "joints": list(self.joints),
                "task_axes": list(self.task_axes), "max_rate": self.max_rate, "command_window": self.command_window,
                "torque_limit": list(self.torque_limit), "measures": sorted(self.measures)}

    def check(self, mech, rate: float, needs: set[str]) -> None:
        """That this device can serve the law of ``mech`` at ``rate`` [Hz], which reads ``needs``
        (a subset of :data:`MEASURES`' names).

        Raises:
            DeviceError: another mechanism (name, joints or task rows), a rate above
                :attr:`max_rate`, a measurement the law needs and the device does not report.
        """
        name = mech.model.name
        if self.mechanism != name or self.joints != tuple(mech.independent_joints) or \
                self.task_axes != tuple(mech.task.axes):
            raise DeviceError(
                f"the device is the {self.mechanism!r} (joints {', '.join(self.joints)}; task "
                f"{', '.join(self.task_axes)}) "
                f"and the config's law is for the {name!r} (joints {', '.join(mech.independent_joints)}; task "
                f"{', '.join(mech.task.axes)})", self.name)
        if not (math.isfinite(rate) and rate <= self.max_rate * (1 + 1e-12)):
            raise DeviceError(f"the rate {rate:g} Hz is above what the {self.name} device declares "
                              f"({self.max_rate:g} Hz)", self.name)
        missing = sorted(set(needs) - self.measures)
        if missing:
            raise DeviceError(f"the law reads the {' and '.join(missing)} of the device, which the {self.name} device "
                              "does not report", self.name)


@dataclass(frozen=True)
class DeviceTruth:
    """What a simulated device knows of each period that a real one does not tell: the time
    series of ``haptic simulate`` (its conventions: row k is period k), for the periods it ran.

    Arrays: ``q`` the true angles at t_k [rad] (N, n_ind), ``tau`` the torque the drives applied
    over the period [N m] (N, n_ind), ``f_user`` the wrench on the hand at t_k and ``f_des`` the
    environment's at the true state there, ``f_sensor`` the reading at the period's end [N, N m]
    (N, n_task), ``saturated`` (N,) bool.
    """

    q: np.ndarray
    tau: np.ndarray
    f_user: np.ndarray
    f_des: np.ndarray
    f_sensor: np.ndarray
    saturated: np.ndarray

    @classmethod
    def from_rows(cls, rows: np.ndarray, n: int, m: int) -> DeviceTruth:
        """From the device step's record rows (N, 2n + 3m + 1): q, tau, f_user, f_des, f_sensor,
        saturated (src/loop.cpp DeviceStep)."""
        q, tau, f_user, f_des, f_sensor, saturated = np.split(rows, np.cumsum([n, n, m, m, m]), axis=1)
        return cls(q, tau, f_user, f_des, f_sensor, saturated[:, 0] > 0.5)


class Device(abc.ABC):
    """A device adapter for ``haptic run``: :attr:`info` is known before anything starts (for
    the checks); :meth:`open` makes it ready for a run, :meth:`compiled` is the table the loop
    calls, :meth:`close` releases it. Use as a context manager around :meth:`open`.
    """

    info: DeviceInfo
    periods: int | None = None
    """How many periods the device can serve (a log's length, a simulated session's), or None."""

    def check(self, mech, rate: float, needs: set[str]) -> None:
        """That the device can serve this law (:meth:`DeviceInfo.check`), before anything starts."""
        self.info.check(mech, rate, needs)

    def open(self, rate: float, periods: int) -> None:  # noqa: B027 (a device with nothing to open)
        """Ready the device for ``periods`` periods at ``rate`` [Hz]."""

    @abc.abstractmethod
    def compiled(self):
        """The compiled device (``haptic_pin._kernel.Device``) the loop calls."""

    def truth(self) -> DeviceTruth | None:
        """The device's own record of the periods it ran (a simulated device), else None."""
        return None

    def facts(self) -> dict:
        """What the device saw of the run (late commands, when it was enabled and disabled, ...)."""
        return {}

    def close(self) -> None:  # noqa: B027
        """Release the device (stop its process, close its port)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
