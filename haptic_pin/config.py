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

The defaults are the imperfect device the open-loop law falls short on (Sec. 3 of the paper).
The wrist encoders and the acceleration filter matter most for the torque axes: the measured
acceleration feeds M_m vdot, and about Z' (full scale 10 mN m) the quantisation noise of a
coarser (1024-count) wrist encoder or a 20 Hz filter dominates the closed-loop error.
Every imperfection can be switched off on its own (neutral value in brackets):

=========================  ==========================================================  ==========
parameter                  default and where it comes from                             off
=========================  ==========================================================  ==========
device.mass_scale          1.10: real links 10 % heavier than the CAD model (screws,    1.0
                           cables, bearings); masses and rotational inertias scaled
device.coulomb_friction    motor shaft: 1.5 mN m (five-bar: brushed 25 mm motor's       0
                           no-load torque ~0.6 mN m plus capstan cable bending), 0.1 mN m
                           (wrist: 10 mm motor); seen at the joint times the ratio
device.viscous_friction    motor shaft: 2e-6 / 2e-7 N m s/rad (bearing and brush drag)  0
device.torque_constant_    0.95: K_T 5 % below the datasheet (warm windings; the        1.0
 scale                     datasheet tolerance is +-8 %)
device.amplifier_gain_     1.02: current-loop gain error of the amplifier               1.0
 scale
device.saturation          true: amplifier current limit (peak current of each drive)  false
device.zero_order_hold     true: commands held for one control period (replay; coupled  false
                           mode always holds, false is refused there)
device.delay               0 periods of command delay (computation, bus)                0
device.stribeck_friction   0: static friction above Coulomb (f_s - c) at the motor       0
                           shaft, decaying over device.stribeck_velocity (10 mrad/s)
device.cogging_torque      0: cogging amplitude at the motor shaft, device.cogging_      0
                           periods (14) per motor revolution
device.joint_stiffness     0: a drive's stiffness between motor and joint (rigid),       0
                           with device.joint_damping in parallel (coupled mode)
device.handle_mass         the paper device's grip beyond its F/T sensor, 0.02 kg      (none)
                           (:data:`haptic_pin.hands.PAPER_HANDLE`): the sensor reads
                           its inertia, with the hand's
encoder.counts_per_rev     2000 (500-line quadrature) five-bar, 4096 (1024-line) wrist,  0 (exact)
                           per motor revolution; the joint sees counts x ratio
encoder.velocity_cutoff    50 Hz first-order filter on the backward difference          (exact v, a
encoder.acceleration_      10 Hz first-order filter on the difference of the velocity    when counts
 cutoff                    estimate                                                       are 0)
sensor.noise               white noise, std 0.4 % of full scale per axis (Nano17-class  0
                           F/T sensor with cable noise): 0.018 N, 0.6 / 0.6 / 0.04 mN m
sensor.bias                0.2 % of full scale per axis, left after taring              0
sensor.bandwidth           300 Hz first-order (sensor and anti-alias filter)            inf
sensor.delay               0 periods of reading delay (sensor sampling, bus)            0
=========================  ==========================================================  ==========
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BeforeValidator, Field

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
from .taskspace import FULL_SCALE, PAPER_TASK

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

_FS = tuple(float(x) for x in FULL_SCALE)
INERTIA = ("full", "none", "observer")
"""The inertia-compensation choices of :class:`ControllerConfig`."""


def _per_joint(value):
    """A per-joint parameter as written: a list (one value per independent joint, in their order)
    or a table {joint name: value}; finite values >= 0 (refused otherwise, with its reason)."""
    if isinstance(value, dict):
        if not value:
            raise ValueError("must map joint names to finite values >= 0")
        out = {}
        for name, x in value.items():
            if not _number(x) or not np.isfinite(x) or x < 0:
                raise ValueError(f"must map joint names to finite values >= 0 ({name} = {x!r})")
            out[str(name)] = float(x)
        return out
    if isinstance(value, (list, tuple)) and value and all(_number(x) for x in value):
        if not all(np.isfinite(x) and x >= 0 for x in value):
            raise ValueError("must be finite values >= 0, one per independent joint")
        if len(value) > 64:
            raise ValueError(f"has {len(value)} values; a mechanism has at most 64 independent joints")
        return tuple(float(x) for x in value)
    raise ValueError("must be a list of numbers (one per independent joint) or a table {joint name = number}")


def _per_row(value):
    """A per-task-row parameter: a non-empty list of numbers (checked against the task's rows by
    :meth:`SimulationConfig.for_task`)."""
    if not isinstance(value, (list, tuple)) or not value or not all(_number(x) for x in value):
        raise ValueError("must be a list of numbers, one per task row")
    if len(value) > 6:
        raise ValueError(f"has {len(value)} values; a task has at most 6 rows")
    return tuple(float(x) for x in value)


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# The built-in device's drive classes (urdf/fivebar_haptic.toml): rotor inertia [kg m^2] and the
# per-joint defaults of a drive of that class -- Coulomb [N m] and viscous [N m s/rad] friction at
# the motor shaft, encoder counts per motor revolution (see the module table for their sources).
_DRIVE_CLASSES = (
    (1.03e-6, {"coulomb_friction": 1.5e-3, "viscous_friction": 2e-6, "counts_per_rev": 2000.0}),  # 25 mm motor
    (8.6e-8, {"coulomb_friction": 1e-4, "viscous_friction": 2e-7, "counts_per_rev": 4096.0}),  # 10 mm motor
)


def _default_by_drive(field: str, joints: tuple[str, ...], actuators) -> tuple[float, ...]:
    """The default of a per-joint ``field`` sized from a mechanism: each independent joint gets the
    value of the built-in device's drive class nearest its own drive (by rotor inertia, on a log
    scale); without ``actuators`` (or a drive without a rotor inertia), the 25 mm motor's."""
    values = []
    for i in range(len(joints)):
        inertia = getattr(actuators[i], "rotor_inertia", None) if actuators is not None else None
        if inertia is None or not inertia > 0:
            values.append(_DRIVE_CLASSES[0][1][field])
            continue
        _, chosen = min(_DRIVE_CLASSES, key=lambda c: abs(np.log(inertia / c[0])))
        values.append(chosen[field])
    return tuple(float(v) for v in values)


PerJoint = Annotated[tuple[float, ...] | dict[str, float], BeforeValidator(_per_joint)]
"""One value per independent joint: a list in their order, or a table by joint name."""
PerRow = Annotated[tuple[float, ...], BeforeValidator(_per_row)]
"""One value per task row (as many as ``axes``)."""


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
class DeviceConfig:
    """How the simulated device differs from the controller's model (see the module table)."""

    mass_scale: number(gt=0, le=100.0) = 1.10
    """Real masses and rotational inertias over the model's [-] (0 < scale <= 100)."""
    coulomb_friction: PerJoint = (1.5e-3, 1.5e-3, 1e-4, 1e-4, 1e-4)
    """Coulomb friction at each motor shaft [N m] (joint side: times the ratio), one value per
    independent joint in their order, or a table keyed by joint name ({motor_left = 1.5e-3, ...},
    checked against the mechanism's joints)."""
    viscous_friction: PerJoint = (2e-6, 2e-6, 2e-7, 2e-7, 2e-7)
    """Viscous friction at each motor shaft [N m s/rad] (joint side: times ratio^2); a list or a
    table by joint name, as ``coulomb_friction``."""
    friction_velocity: number(gt=0, le=1e3) = 1e-3
    """Joint speed over which Coulomb friction reaches 76 % (tanh smoothing) [rad/s]."""
    torque_constant_scale: number(gt=0, le=100.0) = 0.95
    """Real K_T over the datasheet's [-]."""
    amplifier_gain_scale: number(gt=0, le=100.0) = 1.02
    """Real amplifier gain over the nominal [-]."""
    saturation: Boolean = True
    """The amplifiers' current limit (each drive's peak current)."""
    zero_order_hold: Boolean = True
    """Commands held for one control period (replay; coupled mode always holds)."""
    delay: integer(ge=0, le=100) = 0
    """Command delay [control periods, 0 to 100]: the drives apply the torque computed ``delay``
    ticks before (computation and bus latency); 0 for none."""
    # Effects the identified model does not have (each off by default; the compiled loop refuses
    # a config that sets one by its field name, and the Python loop runs it)
    stribeck_friction: PerJoint = (0.0, 0.0, 0.0, 0.0, 0.0)
    """Static friction in excess of the Coulomb level at each motor shaft, f_s - c [N m] (joint
    side: times the ratio); a list or a table by joint name, as ``coulomb_friction``. The friction
    becomes (c + (f_s - c) exp(-(v / v_st)^2)) tanh(v / v_s) + b v (Stribeck 1902; the
    exponential form of Armstrong-Helouvry, Dupont & Canudas de Wit 1994, Automatica 30,
    Eq. 2): f_s just above v_s, falling to c beyond v_st. 0: none. Where the friction falls
    with speed, its slope reaches N s sqrt(2/e) / v_st; the coupled loop's implicit friction step
    follows it when each joint's inertia over the physics step, J / dt, exceeds that (raise
    ``substeps`` otherwise: the paper's roll with s = 5e-5 N m, v_st = 20 mrad/s needs 10)."""
    stribeck_velocity: number(gt=0, le=1e3) = 0.01
    """v_st: the joint speed over which the excess static friction decays [rad/s] (> v_s)."""
    cogging_torque: PerJoint = (0.0, 0.0, 0.0, 0.0, 0.0)
    """Amplitude of each motor's cogging torque at its shaft [N m] (joint side: times the ratio):
    tau_cog = N A sin(p N q) at the joint, p periods per motor revolution (the detent torque of
    an iron-core motor: its magnets against the armature's slots). 0: none."""
    cogging_periods: integer(ge=1, le=10000) = 14
    """p: cogging periods per motor revolution (1 to 10000; the least common multiple of slots
    and poles, e.g. 7 slots and 2 poles: 14)."""
    joint_stiffness: PerJoint = (0.0, 0.0, 0.0, 0.0, 0.0)
    """Stiffness of each drive between its motor and its joint [N m/rad, joint side] (a capstan's
    cable, a belt, a gearbox's flexspline); a list or a table by joint name, as
    ``coulomb_friction``. A joint with k > 0 has its rotor (the joint's armature, J_m = N^2
    J_rotor) move on its own, tied to the link by tau_s = k (theta_m - q) + d (omega_m - v); the
    drive's torque, friction and cogging act on the rotor, and the encoder (on the motor) reads
    theta_m. A rotor and a link of inertia J_l alone ring at sqrt(k (1 / J_m + 1 / J_l)). 0:
    rigid (none). Coupled mode only (replay imposes the link's motion); the compiled loop and
    the stability analysis refuse it."""
    joint_damping: PerJoint = (0.0, 0.0, 0.0, 0.0, 0.0)
    """d: damping in parallel with ``joint_stiffness`` [N m s/rad, joint side] (the cable's or
    the gearbox's material damping; 0: none). Only where the joint's stiffness is > 0."""
    handle_mass: PerRow | None = None
    """The device's own mass beyond its F/T sensor per task row [kg on translations, kg m^2 on
    rotations] (>= 0): the grip and the sensor's tool-side flange, whose inertia the sensor reads
    with the hand's (:mod:`haptic_pin.hands`). None: the paper device's
    :data:`~haptic_pin.hands.PAPER_HANDLE` (0.02 kg) on the paper's task, none on another (give
    it: with the handle released the sensor then sees nothing, and the force loop is open)."""


@record
class EncoderConfig:
    """Joint measurement: quantised angles and filtered-difference velocity/acceleration."""

    counts_per_rev: PerJoint = (2000.0, 2000.0, 4096.0, 4096.0, 4096.0)
    """Counts per motor revolution; 0 gives the controller the exact q, v, a. A list in the
    order of the independent joints or a table keyed by joint name."""
    velocity_cutoff: PositiveOrInf = 50.0
    """[Hz] (inf: the raw backward difference)."""
    acceleration_cutoff: PositiveOrInf = 10.0
    """[Hz] (inf: the raw difference)."""


@record
class SensorConfig:
    """The six-axis force/torque sensor at the tool, reduced to the task rows."""

    noise: PerRow = tuple(0.004 * x for x in _FS)
    """White-noise standard deviation per axis [N, N m] (>= 0)."""
    bias: PerRow = tuple(0.002 * x for x in _FS)
    """Constant offset per axis [N, N m]."""
    bandwidth: PositiveOrInf = 300.0
    """First-order cut-off [Hz]; inf for none."""
    delay: integer(ge=0, le=100) = 0
    """Reading delay [control periods, 0 to 100]: the controller gets the filtered reading of
    ``delay`` periods before (the sensor's own sampling and bus transfer, e.g. an F/T sensor read
    over EtherCAT one cycle late); the first reading until then. 0: none (an effect the identified
    model does not have: the compiled loop refuses it)."""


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
                if field not in _DRIVE_CLASSES[0][1]:  # (an effect off by default: off on every joint)
                    return tuple(0.0 for _ in joints)
                return _default_by_drive(field, joints, actuators)
            return _by_joint(value, joints, key)

        values = {name: resolved(dev, name, f"device.{name}") for name in _PER_JOINT_DEVICE}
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


_PER_JOINT_DEVICE = ("coulomb_friction", "viscous_friction", "stribeck_friction", "cogging_torque", "joint_stiffness",
                     "joint_damping")
"""The per-joint fields of :class:`DeviceConfig` (ordered by :meth:`SimulationConfig.for_joints`)."""


def _by_joint(value, joints: tuple[str, ...], key: str) -> tuple[float, ...]:
    """Per-joint values in the order of ``joints`` (see :meth:`SimulationConfig.for_joints`)."""
    if isinstance(value, dict):
        unknown = sorted(set(value) - set(joints))
        missing = [j for j in joints if j not in value]
        if unknown or missing:
            problem = f"names {unknown}, not independent joints" if unknown else f"misses joints {missing}"
            raise ConfigError(f"{key} {problem} (the mechanism's: {', '.join(joints)})", key)
        return tuple(float(value[j]) for j in joints)
    if len(value) != len(joints) and not any(value):  # zeros: none on every joint
        return (0.0,) * len(joints)
    if len(value) != len(joints):
        raise ConfigError(
            f"{key} has {len(value)} values for {len(joints)} independent joints ({', '.join(joints)}); "
            "give one per joint, or a table by joint name",
            key,
        )
    return tuple(float(v) for v in value)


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
        data = dict(data, mechanism=_resolved(data["mechanism"], path.parent))
    return SimulationConfig.from_mapping(data, str(path))


def _resolved(mechanism: dict, folder: Path) -> dict:
    """The ``[mechanism]`` table with its paths made absolute against ``folder``."""
    out = dict(mechanism)
    for key in ("urdf", "loops"):
        value = out.get(key)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            out[key] = str((folder / value).resolve())
    return out


def laws_of(config: SimulationConfig) -> list[str]:
    """The law names a config runs: "both" is open and closed loop."""
    return ["open", "closed"] if config.control == "both" else [config.control]
