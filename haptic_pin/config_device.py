"""The device's sections of the configuration: ``[device]`` (:class:`DeviceConfig`: drives,
friction, amplifier, delays), ``[encoder]`` (:class:`EncoderConfig`) and ``[sensor]``
(:class:`SensorConfig`: the F/T sensor), with the per-joint and per-task-row value types they use.
Part of the one tree :class:`haptic_pin.config.SimulationConfig` (which re-exports them).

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

from typing import Annotated

import numpy as np
from pydantic import BeforeValidator

from .exceptions import ConfigError
from .schema import Boolean, PositiveOrInf, integer, number, record
from .taskspace import FULL_SCALE

__all__ = [
    "DRIVE_CLASSES",
    "PER_JOINT_DEVICE",
    "DeviceConfig",
    "EncoderConfig",
    "PerJoint",
    "PerRow",
    "SensorConfig",
    "by_joint",
    "default_by_drive",
]


_FS = tuple(float(x) for x in FULL_SCALE)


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
DRIVE_CLASSES = (
    (1.03e-6, {"coulomb_friction": 1.5e-3, "viscous_friction": 2e-6, "counts_per_rev": 2000.0}),  # 25 mm motor
    (8.6e-8, {"coulomb_friction": 1e-4, "viscous_friction": 2e-7, "counts_per_rev": 4096.0}),  # 10 mm motor
)


def default_by_drive(field: str, joints: tuple[str, ...], actuators) -> tuple[float, ...]:
    """The default of a per-joint ``field`` sized from a mechanism: each independent joint gets the
    value of the built-in device's drive class nearest its own drive (by rotor inertia, on a log
    scale); without ``actuators`` (or a drive without a rotor inertia), the 25 mm motor's."""
    values = []
    for i in range(len(joints)):
        inertia = getattr(actuators[i], "rotor_inertia", None) if actuators is not None else None
        if inertia is None or not inertia > 0:
            values.append(DRIVE_CLASSES[0][1][field])
            continue
        _, chosen = min(DRIVE_CLASSES, key=lambda c: abs(np.log(inertia / c[0])))
        values.append(chosen[field])
    return tuple(float(v) for v in values)


PerJoint = Annotated[tuple[float, ...] | dict[str, float], BeforeValidator(_per_joint)]
"""One value per independent joint: a list in their order, or a table by joint name."""


PerRow = Annotated[tuple[float, ...], BeforeValidator(_per_row)]
"""One value per task row (as many as ``axes``)."""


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


PER_JOINT_DEVICE = ("coulomb_friction", "viscous_friction", "stribeck_friction", "cogging_torque", "joint_stiffness",
                     "joint_damping")
"""The per-joint fields of :class:`DeviceConfig` (ordered by :meth:`SimulationConfig.for_joints`)."""


def by_joint(value, joints: tuple[str, ...], key: str) -> tuple[float, ...]:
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
