"""Every parameter of a run, as one declared tree: :class:`SimulationConfig`.

The tree is what ``haptic simulate``, ``stability``, ``tune``, ``identify``, ``sweep`` and
:func:`haptic_pin.simulate` take. It is built from defaults, from a mapping (a TOML/JSON file:
one table per section, keys as the field names below) and from overrides;
:meth:`SimulationConfig.to_dict` gives it back in the same form, so ``summary.json``'s
``parameters`` repeat a run exactly -- on any device: the ``[mechanism]`` section names its URDF
and loop file. Every section is a :func:`~haptic_pin.schema.record` (pydantic v2): unknown keys,
values of the wrong type, non-finite numbers and values out of their stated range are
:class:`~haptic_pin.exceptions.ConfigError` s naming the dotted key (``controller.kp``), whether
the config comes from a file or is built in Python.

The sections that carry behaviour live with it and are declared the same way:
``[controller]`` (:class:`ControllerConfig`, here), ``[environment]`` (the environments of
:mod:`haptic_pin.environment`, chosen by ``type``), ``[passivity]``
(:class:`~haptic_pin.passivity.PassivityConfig`).

The device's sections, ``[device]``, ``[encoder]`` and ``[sensor]`` (the imperfect device the
open-loop law falls short on, each imperfection with its default, its source and its neutral
value), are declared in :mod:`haptic_pin.config_device` and re-exported here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from .config_device import (
    DRIVE_CLASSES,
    PER_JOINT_DEVICE,
    DeviceConfig,
    EncoderConfig,
    PerRow,
    SensorConfig,
    by_joint,
    default_by_drive,
)
from .environment import VirtualEnvironment, VirtualSphere, VirtualWall
from .exceptions import ConfigError
from .hands import GRASPS, GRIPS, handle_mass, resolved_hand
from .passivity import PassivityConfig
from .reader import load_tree
from .schema import (
    Boolean,
    Name,
    NonNegative,
    Positive,
    PositiveOrInf,
    as_plain,
    integer,
    number,
    record,
    register_tags,
    validate,
)
from .taskspace import PAPER_TASK

__all__ = [
    "ControllerConfig",
    "DeviceConfig",
    "EncoderConfig",
    "EnvironmentConfig",
    "HandConfig",
    "INERTIA",
    "MechanismConfig",
    "RealtimeConfig",
    "SensorConfig",
    "SessionConfig",
    "SimulationConfig",
    "load_config",
    "laws_of",
]

INERTIA = ("full", "none", "observer")
"""The inertia-compensation choices of :class:`ControllerConfig`."""


@record
class SessionConfig:
    """The user motion: generated (seeded) or read from ``file`` (CSV, see haptic_pin.session)."""

    duration: number(gt=0) | None = None
    """[s] of the session (at most a day): None runs a file whole and generates 10 s; a file
    longer than a given duration is cut to it (with a
    :class:`~haptic_pin.exceptions.HapticWarning`)."""
    file: Name | None = None
    """CSV session file; None generates one."""
    wander: number(ge=0, le=1.0) = 0.008
    """Peak lateral wander of the generated motion off the path [m] (at most 1 m)."""
    roll: number(ge=0, le=10.0) = 0.5
    """Peak roll about X' of the generated motion [rad]."""
    tilt: number(ge=0, le=10.0) = 0.05
    """Peak tilt about Y' and Z' of the generated motion [rad]."""


@record
class HandConfig:
    """The user's hand in coupled mode: a mass-spring-damper per task row pulling the tool along
    the recorded motion (the intended motion), its mass moving with the grip (beyond the F/T
    sensor, with the device's handle: ``device.handle_mass``). Either a named ``grip`` of a
    ``grasp`` from the published data in ``haptic_pin/data/hands.toml`` (:mod:`haptic_pin.hands`,
    every number with its source), or its own numbers. The default numbers are the former model's
    (inside the published stylus spread) with the device's grip taken out of its mass: 0.2 kg
    beyond the sensor was the whole of it, now the grip's 0.02 kg (``device.handle_mass``) and the
    hand's 0.18 kg, so that every former result holds; 300 N/m, 4 N s/m; tilts about Y' and Z': the
    same hand gripping the endoscope r = 5 cm from the wrist centre (m r^2, k r^2, b r^2); roll about
    X': the fingers rolling the endoscope (the grip's 1e-6 kg m^2 of the former 1e-5 taken out)."""

    grip: Literal[(*GRIPS, "released")] | None = None
    """A named grip of ``grasp`` ("light", "nominal", "firm"), or "released" (no hand: only the
    device's handle beyond the sensor); none: the numbers below. A grip and numbers together are
    an error (giving one in an override clears the other)."""
    grasp: Literal[GRASPS] = "stylus"
    """Which published data the grips (and the robust hand set) come from: "stylus" (pen-hold
    grasp: a stylus, the paper's endoscope) or "handle" (power grasp of a handle or ball grip)."""
    mass: PerRow | None = (0.18, 0.18, 9e-6, 4.5e-4, 4.5e-4)
    """[kg, kg, kg m^2 x 3] (>= 0); none with a grip."""
    stiffness: PerRow | None = (300.0, 300.0, 0.1, 0.75, 0.75)
    """[N/m, N/m, N m/rad x 3] (>= 0); none with a grip."""
    damping: PerRow | None = (4.0, 4.0, 1e-3, 1e-2, 1e-2)
    """[N s/m, N s/m, N m s/rad x 3] (>= 0); none with a grip."""

    def __post_init__(self):
        numbers = [name for name in _HAND_NUMBERS if getattr(self, name) is not None]
        if self.grip is not None and numbers:
            raise ConfigError(f"is {self.grip!r} and {', '.join(numbers)} given too: give a grip or its mass, "
                              "stiffness and damping, not both", "grip")
        if self.grip is None:
            for name in _HAND_NUMBERS:
                if getattr(self, name) is None:
                    raise ConfigError("is needed (or a hand.grip)", name)


_HAND_NUMBERS = ("mass", "stiffness", "damping")


def _hand_overrides(current: dict, overrides: dict) -> dict:
    """The current ``[hand]`` table ready for ``overrides``' one: a grip given clears the current
    numbers, numbers given clear the current grip (both given: :class:`HandConfig` refuses them)."""
    if not isinstance(overrides, dict):
        return current
    out = dict(current)
    numbers = [name for name in _HAND_NUMBERS if overrides.get(name) is not None]
    if overrides.get("grip") is not None and not numbers:
        out.update(dict.fromkeys(_HAND_NUMBERS))
    if numbers and "grip" not in overrides:
        out["grip"] = None
    return out


@record
class ControllerConfig:
    """The force law's parameters: the closed-loop gains of Eq. 10-12, the same on every task
    axis (dimensionless K_p), and the law's compensations."""

    kp: number(ge=-1e9, le=1e9) = 0.5
    """Proportional gain [-] (|K_p| <= 1e9: beyond, the law's arithmetic loses its meaning)."""
    ki: number(ge=-1e12, le=1e12) = 200.0
    """Integral gain [1/s] (|K_i| <= 1e12)."""
    kd: number(ge=-1e9, le=1e9) = 0.0
    """Derivative gain [s] (|K_d| <= 1e9 s)."""
    integral_limit: PositiveOrInf = 1.0
    """Clamp of K_i * integral(F_err), as a fraction of each axis' full scale [-] (inf: none)."""
    anti_windup: Boolean = True
    """Freeze the integral while any drive saturates."""
    rotation_scale: number(ge=0, le=1e6) = 1.0
    """K_p, K_i, K_d about the three rotation axes X', Y', Z' are these gains times this [-] (1: one
    gain on every axis, as the paper)."""
    inertia: Literal["full", "none", "observer"] = "full"
    """Inertia compensation, the M_m vdot of Eq. 5 (both laws): "full" (on the encoders'
    filtered acceleration, the paper), "none" (gravity and Coriolis only: the user feels the
    device's inertia, the force loop fights it), "observer" (on a Kalman filter's acceleration
    estimate from the encoder angles, :mod:`haptic_pin.observer`)."""
    observer_jerk: number(gt=0, le=1e12) = 1e3
    """Inertia "observer": the filter's jerk standard deviation [rad/s^3] (its bandwidth: ~20 Hz at
    the five-bar's resolution; higher: less lag, more quantisation noise)."""
    bias_cutoff: number(ge=0, le=1e6) = 0.0
    """[Hz] Closed loop: estimate the force sensor's bias against the law's own model and take it
    off the reading; 0: off. The estimate is the slow part (a first-order low-pass at this
    cut-off) of the reading minus the wrench the model says the device rendered (the last tick's
    F_in; not updated while a drive saturates). Below the cut-off the loop is then as accurate as
    the model -- use it with an identified model (``haptic simulate --model``): the integral can
    only drive the *reading* to F_des, and a reading's bias is an error no sensor-based law sees;
    above it the sensor rules as before."""

    def axis_gains(self, task=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K_p, K_i, K_d) per task row, shape (n_task,) each (``rotation_scale`` on the rotation
        rows; default task: the paper's five)."""
        task = task or PAPER_TASK
        scale = np.ones(task.n)
        scale[task.rotation] = self.rotation_scale
        return self.kp * scale, self.ki * scale, self.kd * scale


@record
class MechanismConfig:
    """The device a run is of: the built-in one (no ``urdf``, no ``loops``), or a URDF and its
    loop-closure file (TOML, or a Gepetto robot.yaml). Paths in a config file are relative to
    that file's folder; :func:`load_config` stores them resolved."""

    urdf: Name | None = None
    """URDF of the mechanism (None: the loop file's ``urdf``, or the built-in device)."""
    loops: Name | None = None
    """Its loop-closure file (None with no ``urdf``: the built-in device's)."""
    backend: Literal["kernel", "python"] = "kernel"
    """What computes kinematics and dynamics: the compiled kernel, or the Python reference."""

    @property
    def is_default(self) -> bool:
        """Whether this is the built-in device."""
        return self.urdf is None and self.loops is None


@record
class RealtimeConfig:
    """How ``haptic run`` runs the law in real time (:mod:`haptic_pin.realtime`) and when its
    watchdog stops it; the other commands do not read it."""

    device_timeout: number(gt=0, le=10.0) = 0.01
    """[s] after a period's instant t_k without the device's sample of period k: the device is not
    answering and the run stops (at most 10 s)."""
    max_misses: integer(ge=0, le=10**9) = 10
    """Deadlines missed in a row beyond which the run stops (0: the first miss stops it)."""
    max_saturated: number(ge=0, le=3600.0) = 0.25
    """[s] in a row of a command beyond the drives' torque limit beyond which the run stops."""
    cpu: integer(ge=0, le=4095) | None = None
    """The loop thread's CPU (None: the last one this process may run on; the simulated device's
    process takes the one before)."""
    priority: integer(ge=0, le=99) = 80
    """The loop thread's SCHED_FIFO priority (1 to 99; 0: the normal scheduler); the simulated
    device's process runs 10 below."""
    lock_memory: Boolean = True
    """Lock the process's memory (mlockall) while the loop runs: no page fault delays a period."""
    start_delay: number(ge=0, le=10.0) = 0.1
    """[s] from the start of the loop thread to period 0."""


register_tags("urethra", "wall", "sphere")
EnvironmentConfig = Annotated[VirtualEnvironment | VirtualWall | VirtualSphere, Field(discriminator="type")]
"""``[environment]``: the paper's tissue along the urethra path (``type = "urethra"``, the
default), a one-sided wall (``"wall"``) or a stiff sphere (``"sphere"``)."""


@record
class SimulationConfig:
    """A whole run: what to simulate, on which device, and how."""

    mode: Literal["replay", "coupled"] = "replay"
    """"replay": the hand imposes the recorded motion; "coupled": the hand is a mass-spring-damper."""
    control: Literal["open", "closed", "both"] = "both"
    """A law of :data:`haptic_pin.control.LAWS` ("open": Eq. 9, "closed": Eq. 12), or "both"."""
    rate: Positive = 1000.0
    """Control rate [Hz] (at most 1 MHz)."""
    substeps: integer(ge=1, le=1000) = 1
    """Physics steps (RK4, the friction implicit) per control period in coupled mode (1 to 1000):
    one is enough, the stability margin does not move with the step count (``haptic stability
    --config FILE --convergence`` reports it against the exact zero-order hold)."""
    seed: integer(ge=0, lt=2**63) = 0
    """Seeds the generated session and the sensor noise (an integer in [0, 2^63))."""
    axes: integer(ge=1, le=6) = 5
    """How many task rows the device has (5: the paper's; 3: the delta example's x, y, z): every
    per-row parameter (sensor noise and bias, the hand's mass, stiffness, damping) has this many
    values, and the device's task is checked against it (:meth:`for_task`)."""
    steady_start: NonNegative | None = None
    """Start of the steady-state window of the metrics [s] (the window runs to the end); None:
    1 s, or the whole run for a session shorter than that. A given value must lie inside the
    session."""
    mechanism: MechanismConfig = dataclasses.field(default_factory=MechanismConfig)
    session: SessionConfig = dataclasses.field(default_factory=SessionConfig)
    environment: EnvironmentConfig = dataclasses.field(default_factory=VirtualEnvironment)
    """The virtual environment (:data:`haptic_pin.environment.ENVIRONMENTS`, chosen by
    ``[environment] type``: "urethra", the default, "wall" or "sphere")."""
    device: DeviceConfig = dataclasses.field(default_factory=DeviceConfig)
    encoder: EncoderConfig = dataclasses.field(default_factory=EncoderConfig)
    sensor: SensorConfig = dataclasses.field(default_factory=SensorConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    passivity: PassivityConfig = dataclasses.field(default_factory=PassivityConfig)
    hand: HandConfig = dataclasses.field(default_factory=HandConfig)
    realtime: RealtimeConfig = dataclasses.field(default_factory=RealtimeConfig)
    """``haptic run``'s loop and watchdog (left out of :meth:`to_dict` at its defaults)."""

    def __post_init__(self):
        if self.steady_start is not None and self.duration is not None and self.steady_start > self.duration:
            raise ConfigError(f"({self.steady_start:g} s) is after the session's end ({self.duration:g} s)",
                              "steady_start")
        count = "five" if self.axes == 5 else str(self.axes)
        for key, values, nonnegative in (
            ("sensor.noise", self.sensor.noise, True),
            ("sensor.bias", self.sensor.bias, False),
            ("hand.mass", self.hand.mass, True),
            ("hand.stiffness", self.hand.stiffness, True),
            ("hand.damping", self.hand.damping, True),
            ("device.handle_mass", self.device.handle_mass, True),
        ):
            if values is None:  # (a hand given by its grip; the device's default handle)
                continue
            array = np.asarray(values, dtype=float)
            if array.shape != (self.axes,) or not np.all(np.isfinite(array)) or (nonnegative and np.any(array < 0)):
                bound = " >= 0" if nonnegative else ""
                raise ConfigError(f"must be {count} finite values{bound} (one per task row)", key)

    # ------------------------------------------------------------------ the device's rows and joints
    def for_task(self, task) -> SimulationConfig:
        """This config checked against a device's task rows: the per-axis parameters (sensor
        noise and bias, the hand's mass, stiffness and damping) have one value per row (all zeros
        stand for zeros on every row), the environment renders on them, and the passivity layer's
        rows and damping limits are the task's.

        Raises:
            ConfigError: naming the parameter, its length and the task's rows.
        """
        self.environment.for_task(task)  # (raises for an environment that cannot render on these rows)
        self.passivity.for_task(task)  # (the port's rows and damping limits)
        if self.axes != task.n:
            raise ConfigError(
                f"axes = {self.axes}, but the device has {task.n} task rows ({', '.join(task.axes)}): a config for it "
                f"sets axes = {task.n} and gives every per-row parameter (sensor, hand) {task.n} values",
                "axes",
            )
        return self._with_hand_resolved(task)

    def _with_hand_resolved(self, task) -> SimulationConfig:
        """This config with a named grip replaced by its numbers on the task's rows and the
        device's default handle by its value (:mod:`haptic_pin.hands`): what runs, and what a
        result's ``parameters`` repeat exactly."""
        hand, device = self.hand, self.device
        if hand.grip is not None:
            mass, stiffness, damping = (tuple(float(x) for x in a) for a in resolved_hand(hand, task))
            hand = dataclasses.replace(hand, grip=None, mass=mass, stiffness=stiffness, damping=damping)
        if device.handle_mass is None:
            device = dataclasses.replace(device, handle_mass=tuple(float(x) for x in handle_mass(device, task)))
        if hand is self.hand and device is self.device:
            return self
        return dataclasses.replace(self, hand=hand, device=device)

    @property
    def duration(self) -> float | None:
        """The session length [s] this config asks for: ``session.duration``, 10 s for a
        generated session, None for a whole file (known once it is read)."""
        if self.session.duration is not None:
            return float(self.session.duration)
        return None if self.session.file is not None else 10.0

    def for_joints(self, joints, actuators=None) -> SimulationConfig:
        """This config with the per-joint parameters (friction, encoder counts) as tuples in the
        order of ``joints`` (the mechanism's independent joints).

        A parameter left at its default (the built-in device's five values) on a mechanism with
        another number of independent joints is sized from that mechanism: each joint gets the
        value of the built-in drive class nearest its own (``actuators``, one
        :class:`~haptic_pin.sidecar.Actuator` per joint in the same order, by rotor inertia;
        without them, the 25 mm five-bar motor's). Five values written out equal to the defaults
        read the same way.

        Raises:
            ConfigError: a table by joint name that misses a joint or names another, or a list
                whose length is not the number of joints.
        """
        joints = tuple(joints)
        dev, enc = self.device, self.encoder
        def resolved(section, field, key):
            value = getattr(section, field)
            default = {f.name: f.default for f in dataclasses.fields(section)}[field]
            if len(joints) != len(default) and value == default:
                if field not in DRIVE_CLASSES[0][1]:  # (an effect off by default: off on every joint)
                    return tuple(0.0 for _ in joints)
                return default_by_drive(field, joints, actuators)
            return by_joint(value, joints, key)

        values = {name: resolved(dev, name, f"device.{name}") for name in PER_JOINT_DEVICE}
        counts = resolved(enc, "counts_per_rev", "encoder.counts_per_rev")
        return dataclasses.replace(
            self,
            device=dataclasses.replace(dev, **values),
            encoder=dataclasses.replace(enc, counts_per_rev=counts),
        )

    # ------------------------------------------------------------------ building and writing
    @classmethod
    def ideal(cls, **overrides) -> SimulationConfig:
        """Every imperfection switched off: the device is the controller's model, exactly (in
        coupled mode the drives still hold each command for a period: a sampled law has no
        other way to drive a dynamic plant)."""
        base = cls(
            device=DeviceConfig(
                mass_scale=1.0,
                coulomb_friction=(0.0,) * 5,
                viscous_friction=(0.0,) * 5,
                torque_constant_scale=1.0,
                amplifier_gain_scale=1.0,
                saturation=False,
                zero_order_hold=overrides.get("mode") == "coupled",
            ),
            encoder=EncoderConfig(counts_per_rev=(0.0,) * 5),
            sensor=SensorConfig(noise=(0.0,) * 5, bias=(0.0,) * 5, bandwidth=float("inf")),
        )
        return base.replace(overrides) if overrides else base

    def to_dict(self) -> dict:
        """Nested plain dict (tuples as lists), the form :meth:`from_mapping` reads; the
        environment's ``type`` first in its table, the built-in device's empty ``[mechanism]``
        left out (so configs of the built-in device read as before), and so is ``[realtime]`` at
        its defaults."""
        out = as_plain(self)
        environment = out["environment"]
        out["environment"] = {"type": environment.pop("type"), **environment}
        mechanism = out.pop("mechanism")
        if not self.mechanism.is_default or self.mechanism.backend != MechanismConfig.backend:
            out = {"mechanism": {k: v for k, v in mechanism.items() if v is not None}, **out}
        realtime = out.pop("realtime")
        if self.realtime != RealtimeConfig():
            out["realtime"] = {k: v for k, v in realtime.items() if v is not None}
        return out

    @classmethod
    def from_mapping(cls, mapping: dict, source: str | None = None) -> SimulationConfig:
        """From nested tables as in a config file; missing keys keep their defaults.

        Raises:
            ConfigError: an unknown key or a value of the wrong kind (``source``, the file, named).
        """
        return cls().replace(mapping, source)

    def replace(self, overrides: dict, source: str | None = None) -> SimulationConfig:
        """A copy with nested ``overrides`` applied ({"sensor": {"noise": [...]}, "rate": 500}).
        An ``[environment]`` table whose ``type`` is another environment's starts from that
        environment's defaults."""
        if not isinstance(overrides, dict):
            raise ConfigError(f"{source + ': ' if source else ''}config must be a table of parameters", None)
        current = self.to_dict()
        current["mechanism"] = as_plain(self.mechanism)
        current["realtime"] = as_plain(self.realtime)
        environment = overrides.get("environment")
        if isinstance(environment, dict) and environment.get("type", current["environment"]["type"]) != \
                current["environment"]["type"]:
            current["environment"] = {}
        if "hand" in overrides:
            current["hand"] = _hand_overrides(current["hand"], overrides["hand"])
        return validate(SimulationConfig, _merged(current, overrides), source)


def _merged(base: dict, overrides: dict) -> dict:
    """``base`` with ``overrides`` applied: tables merge key by key, any other value replaces."""
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def load_config(path: str | Path) -> SimulationConfig:
    """A :class:`SimulationConfig` from a TOML or JSON file (a ``summary.json`` works too: its
    ``parameters`` are used). The ``[mechanism]`` paths are resolved against the file's folder.

    Raises:
        ConfigError: the file cannot be read or parsed, or holds unknown keys or bad values
            (the file and the dotted key named).
    """
    path = Path(path)
    data = load_tree(path, "config", fmt="json" if path.suffix.lower() == ".json" else "toml", error=ConfigError)
    if isinstance(data, dict) and "parameters" in data:
        data = data["parameters"]
    if isinstance(data, dict) and isinstance(data.get("mechanism"), dict):
        data = dict(data, mechanism=_resolved(data["mechanism"], path.parent, path))
    return SimulationConfig.from_mapping(data, str(path))


def _resolved(mechanism: dict, folder: Path, source: Path | None = None) -> dict:
    """The ``[mechanism]`` table with its paths made absolute against ``folder``.

    Raises:
        ConfigError: a relative path names no file there (the config moved without its device:
            the key, the value as written and the folder it was taken against named).
    """
    out = dict(mechanism)
    for key in ("urdf", "loops"):
        value = out.get(key)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            out[key] = str((folder / value).resolve())
            if not Path(out[key]).is_file():
                raise ConfigError(f"{source or folder}: mechanism.{key} = {value!r} is relative to the config's folder "
                                  f"{folder.resolve()}, where it names no file ({out[key]})", f"mechanism.{key}")
    return out


def laws_of(config: SimulationConfig) -> list[str]:
    """The law names a config runs: "both" is open and closed loop."""
    return ["open", "closed"] if config.control == "both" else [config.control]
