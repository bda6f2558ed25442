"""The device interface of the real-time loop (``haptic run``): what a haptic device offers a
controller each period, and the adapters that can be tested here.

Each period k (its instant t_k = t0 + k T on the monotonic clock) the loop reads the device's
sample of t_k and writes one command:

- sample: the independent joints' angles q [rad] (joint side, in the order of
  :attr:`DeviceInfo.joints`; as the encoders read them, quantised to their counts), where the
  device measures them their velocities v [rad/s] and accelerations a [rad/s^2], the F/T reading
  on the task rows of :attr:`DeviceInfo.task_axes` [N along world axes, N m about the tool frame's
  axes], its timestamp [ns, CLOCK_MONOTONIC] and flags (a drive saturated, a fault);
- command: the joint torque demand tau [N m] per independent joint, the drives turning it into a
  current with their nominal constants (an SDK taking currents: the adapter divides by N K_T);
- enable / disable: the drives apply torque only in between. Every stop writes zero torque first,
  then disables.

A device declares (:class:`DeviceInfo`) its mechanism, joints and task rows (checked against the
config's), its highest rate, the command window (a command written later than this fraction of
the period misses it), its drives' torque limits and what it measures. The interface itself is a
C table (``haptic_pin/include/haptic_device.h``) the loop calls from its real-time thread; an
adapter of a vendor SDK is a small shared library implementing it (:class:`PluginDevice`;
docs/guide/realtime.md writes one).

Adapters: :class:`SimulatedDevice` (coupled mode's device, hand and environment in a process of
their own, over shared memory), :class:`LogDevice` (a recorded run replayed), :class:`PluginDevice`.
"""

from __future__ import annotations

from ..exceptions import DeviceError
from .base import MEASURES, Device, DeviceInfo, DeviceTruth
from .log import LogDevice
from .plugin import PluginDevice, include_dir
from .simulated import COMMAND_WINDOW, SIMULATED_MAX_RATE, SimulatedDevice

__all__ = [
    "COMMAND_WINDOW",
    "MEASURES",
    "SIMULATED_MAX_RATE",
    "Device",
    "DeviceInfo",
    "DeviceTruth",
    "LogDevice",
    "PluginDevice",
    "SimulatedDevice",
    "include_dir",
    "open_device",
]


def open_device(spec: str, config, mech, law: str, cpu: int | None = None, priority: int = 70) -> Device:
    """The device of a ``--device`` value: "sim" (:class:`SimulatedDevice` of ``config``),
    "log:FOLDER" (:class:`LogDevice` of a ``haptic run`` result folder), "plugin:PATH[:ARGS]"
    (:class:`PluginDevice`). Nothing is started yet.

    Raises:
        DeviceError: an unknown kind of device, or one that cannot be opened.
    """
    kind, _, rest = spec.partition(":")
    if kind == "sim" and not rest:
        return SimulatedDevice(config, mech, law, cpu=cpu, priority=priority)
    if kind == "log" and rest:
        return LogDevice.from_folder(rest)
    if kind == "plugin" and rest:
        path, _, args = rest.partition(":")
        return PluginDevice(path, args)
    raise DeviceError(f"unknown device {spec!r}: sim, log:FOLDER or plugin:PATH[:ARGS]")
