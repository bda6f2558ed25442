"""Design the interface, not only the law: which device change lets a law render a stiffness.

:func:`haptic_pin.tuning.tune` searches the law for a device as configured. When no law renders
the target — stable with margin with the hand and with the handle released (with ``robust``: over
the published hand set and the device's tolerances), and without perceptible buzz in the coupled
runs (the buzz on the hand at most ``buzz_limit`` x the published force-detection threshold,
:mod:`haptic_pin.simulation.rendering`) — :func:`design` tunes again on the device changed one
way at a time (:func:`device_options`, cheapest first: the F/T sensor's bandwidth, finer encoders,
a faster control rate, a physical damper at the joints), then two at a time, and returns the first
that renders it with the law found for it, beside why each of the others did not.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .exceptions import ConfigError
from .mechanism import Mechanism
from .stability.predictive import operating_point
from .tuning import TuningError, tune

__all__ = ["DesignOutcome", "DesignResult", "DeviceOption", "design", "device_options", "joint_damper"]


@dataclass(frozen=True)
class DeviceOption:
    """One device change: ``name`` (what to build), ``overrides`` (config overrides that make it)."""

    name: str
    overrides: dict


@dataclass(frozen=True)
class DesignOutcome:
    """A tune on one device: ``option`` (None: the device as configured), ``result`` (the
    :class:`~haptic_pin.tuning.TuneResult`, or None) and ``error`` (why no law renders it, or None)."""

    option: DeviceOption | None
    result: object = None
    error: str | None = None

    @property
    def renders(self) -> bool:
        return self.result is not None

    @property
    def name(self) -> str:
        return "the device as configured" if self.option is None else self.option.name


@dataclass(frozen=True)
class DesignResult:
    """:func:`design`'s answer: ``baseline`` (the device as configured), ``outcomes`` (each
    device change tried, in order) and ``found`` (the first that renders the target, or None)."""

    target: float
    baseline: DesignOutcome
    outcomes: list = field(default_factory=list)

    @property
    def found(self) -> DesignOutcome | None:
        if self.baseline.renders:
            return self.baseline
        return next((o for o in self.outcomes if o.renders), None)


def joint_damper(config, mech, pose, damping: float) -> list[float]:
    """The viscous friction at each motor shaft [N m s/rad] (``device.viscous_friction``) that
    adds a physical damper of ``damping`` [N s/m] along the translation rows at the tool (and
    ``damping`` r^2 about the rotation rows, r = 5 cm) at a pose: the diagonal of J^T B J (joint
    side), divided by the drive ratio squared, on top of the configured friction."""
    point = operating_point(config, mech, pose)
    jac = mech.state(point.q_ind, np.zeros(mech.n_ind)).jacobian
    b = np.full(mech.task.n, damping * 0.05**2)
    b[mech.task.translation] = damping
    joint = np.einsum("ij,i,ij->j", jac, b, jac)
    ratio = np.array([a.ratio for a in mech.actuators])
    base = np.asarray(config.for_joints(mech.independent_joints).device.viscous_friction, dtype=float)
    return (base + joint / ratio**2).tolist()


def device_options(config, mech, pose=None) -> list[DeviceOption]:
    """The single device changes :func:`design` tries, cheapest first: the F/T sensor's bandwidth
    up to 0.45 x the control rate, encoders with 4 times the counts, the control rate x2, encoders
    with 16 times the counts, the rate x4, and a physical joint damper of 2 and 5 N s/m at the tool
    (:func:`joint_damper`)."""
    config = config.for_joints(mech.independent_joints)
    counts = np.asarray(config.encoder.counts_per_rev, dtype=float)
    out = []
    nyquist = 0.45 * config.rate  # (a sensor filter above the rate's Nyquist frequency aliases its noise)
    if np.isfinite(config.sensor.bandwidth) and config.sensor.bandwidth < nyquist:
        out.append(DeviceOption(f"F/T sensor bandwidth {nyquist:g} Hz (from {config.sensor.bandwidth:g})",
                                {"sensor": {"bandwidth": nyquist}}))
    if np.any(counts > 0):
        out.append(DeviceOption("encoders with 4 x the counts", {"encoder": {"counts_per_rev": (4 * counts).tolist()}}))
    out.append(DeviceOption(f"control rate {2 * config.rate / 1e3:g} kHz", {"rate": 2 * config.rate}))
    if np.any(counts > 0):
        out.append(DeviceOption("encoders with 16 x the counts",
                                {"encoder": {"counts_per_rev": (16 * counts).tolist()}}))
    out.append(DeviceOption(f"control rate {4 * config.rate / 1e3:g} kHz", {"rate": 4 * config.rate}))
    for b in (2.0, 5.0):
        out.append(DeviceOption(f"a physical damper of {b:g} N s/m at the tool (joint viscous damping)",
                                {"device": {"viscous_friction": joint_damper(config, mech, pose, b)}}))
    return out


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for key, value in b.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def design(config, target: float, mech=None, pose=None, margin: float = 1.25, robust: bool = True,
           allow_damping: bool = True, duration: float = 3.0, progress=None, buzz_limit: float = 1.0, options=None,
           pairs: bool = True) -> DesignResult:
    """The device change (and its law) that renders ``target`` [N/m]: a :func:`~haptic_pin.tuning.tune`
    on the device as configured, then — if no law renders it — on each of ``options`` (default
    :func:`device_options`) in turn, then (``pairs``) on two of them at a time (the finer encoders
    and faster rate, with each other and with the damper), stopping at the first that renders it.

    Args:
        config, target, mech, pose, margin, robust, allow_damping, duration, buzz_limit: as
            :func:`~haptic_pin.tuning.tune` (``robust`` and ``allow_damping`` on by default here, and
            the buzz a condition: at most the detection threshold, 1).
        progress: callable(message: str).
        options: the :class:`DeviceOption` list to try.

    Returns:
        :class:`DesignResult` (its ``found`` None: no change tried renders it).
    """
    mech = mech or Mechanism.from_config(config)
    say = progress or (lambda message: None)

    def outcome_name(option):
        return "the device as configured" if option is None else option.name

    def attempt(option):
        cfg = config if option is None else config.replace(option.overrides)
        say(f"tuning on {'the device as configured' if option is None else option.name}")
        try:
            result = tune(cfg, target, margin, robust, allow_damping, mech, pose, duration=duration,
                          progress=lambda m: say("  " + m), buzz_limit=buzz_limit)
            say(f"{outcome_name(option)}: renders it")
            return DesignOutcome(option, result)
        except (TuningError, ConfigError) as exc:
            say(f"{outcome_name(option)}: no ({exc})")  # (as it goes: a run stopped early still tells)
            return DesignOutcome(option, None, str(exc))

    baseline = attempt(None)
    out = DesignResult(float(target), baseline)
    if baseline.renders:
        return out
    options = device_options(config, mech, pose) if options is None else list(options)
    for option in options:
        outcome = attempt(option)
        out.outcomes.append(outcome)
        if outcome.renders:
            return out
    if pairs:
        kinds = ("encoders with 16", "control rate", "a physical damper of 5")
        strong = [o for o in options if o.name.startswith(kinds)]
        for i, a in enumerate(strong):
            for b in strong[i + 1 :]:
                if a.name.startswith("control rate") and b.name.startswith("control rate"):
                    continue
                option = DeviceOption(f"{a.name} and {b.name}", _merge(a.overrides, b.overrides))
                outcome = attempt(option)
                out.outcomes.append(outcome)
                if outcome.renders:
                    return out
    return out
