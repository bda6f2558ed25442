"""Data for identification: the simulated device moved by its own motors, a static push against
a fixture read by the F/T sensor, and a real device's log read from CSV.

Excitation run (:func:`run_excitation`): the TRUE device (``mech.with_mass_scale``, or a given
``true_mech``; the drives, friction, encoders and F/T sensor of the config) follows a joint
trajectory under :class:`~haptic_pin.identification.tracking.JointTrackingLaw` (computed torque
plus PD on the controller's nominal model, optionally a friction feed-forward), with no hand on
the tool. It runs on the coupled mode's plant, :class:`~haptic_pin.simulation.coupled.CoupledLoop`:
the law's tick (encoders in, torque out through the drives and their delay line), then the
physics with the torque held (RK4, the friction by backward Euler solved to convergence,
``config.substeps`` per period), compiled where the kernel covers the device
(:func:`~haptic_pin.simulation.kernel_loop.compiled_plant`), in Python otherwise. Recorded at the
control rate: the encoder angles the law saw and its commanded torques (what a real device logs),
and, for a run with ideal encoders (``counts_per_rev`` all 0), also the true v and the true
acceleration at the start of each period under the torque then applied (what exact sensors would
give).

Fixture push (:func:`run_fixture_push`): the tool clamped to a rigid fixture (v = 0) at one pose;
the controller commands a gravity-compensating torque plus a set of joint-torque steps, and the
F/T sensor reads the wrench on the fixture, F = J^-T (tau_drive - g_true(q)), averaged over the
hold. The drive gain follows from differences of pushes (see
:func:`haptic_pin.identification.estimation.drive_gains`).

CSV log (:func:`read_log_csv`): a header line naming the columns with their units in brackets,
``t [s]``, ``q.<joint> [rad]`` (or ``[deg]``) and ``tau.<joint> [N m]`` (or ``[mN m]``) for
every independent joint, then one row per control sample. Lines starting with ``#`` are comments.
Fixture pushes of a real device (:func:`read_fixture_csv`): one row per push, the clamped pose, the
commanded torques and the mean F/T reading.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import SimulationConfig
from ..exceptions import DataError, LoopClosureError, WorkspaceError
from ..reader import finite_numbers, read_csv_rows
from ..simulation.coupled import CoupledLoop, Hand, HandReference
from ..simulation.device import Drives, ForceSensor, instruments
from ..simulation.kernel_loop import compiled_plant
from .excitation import FourierTrajectory
from .tracking import JointTrackingLaw

__all__ = [
    "ExperimentData",
    "FixtureData",
    "read_fixture_csv",
    "read_log_csv",
    "run_excitation",
    "run_fixture_push",
    "write_fixture_csv",
    "write_log_csv",
]


@dataclass(frozen=True)
class ExperimentData:
    """A recorded motion of the device at the control rate, N samples."""

    time: np.ndarray
    """[s], shape (N,), increasing."""
    q: np.ndarray
    """Encoder joint angles q_ind [rad], shape (N, n_ind)."""
    tau: np.ndarray
    """Commanded joint torques [N m], shape (N, n_ind) (the drives' demand; true torque = gain x this)."""
    v: np.ndarray | None = None
    """Exact v_ind [rad/s] (ideal-sensor runs only), shape (N, n_ind)."""
    a: np.ndarray | None = None
    """Exact a_ind [rad/s^2] (ideal-sensor runs only), shape (N, n_ind)."""
    saturated: np.ndarray | None = None
    """Whether a drive hit its current limit, shape (N,) (None: not known)."""
    source: str = "simulated"

    @property
    def rate(self) -> float:
        """Mean sample rate [Hz]."""
        return (len(self.time) - 1) / float(self.time[-1] - self.time[0])


@dataclass(frozen=True)
class FixtureData:
    """Static pushes against a fixture at one pose."""

    q_ind: np.ndarray
    """The clamped pose [rad], shape (n_ind,)."""
    tau: np.ndarray
    """Commanded joint torques of each push [N m], shape (P, n_ind)."""
    wrench: np.ndarray
    """Mean F/T reading of each push, task coordinates [N, N m], shape (P, 5)."""


def run_excitation(
    config: SimulationConfig,
    mech,
    trajectory: FourierTrajectory,
    duration: float,
    bandwidth: float = 15.0,
    progress=None,
    friction=None,
    true_mech=None,
    seed: int = 0,
    encoder_phase=0.0,
    drive_gain=None,
) -> ExperimentData:
    """Run ``trajectory`` for ``duration`` [s] on the simulated true device (module docstring).

    Args:
        config: the device, encoders, sensor, rate and substeps (``config.device``, ``.encoder``,
            ``.sensor``, ``.rate``, ``.substeps``).
        mech: the controller's nominal model; the true device is ``true_mech``.
        bandwidth: of the PD tracking loop [Hz] (K_p = w^2, K_d = 2 w, critically damped).
        progress: optional callable(n_samples_done_since_last_call).
        friction: the tracking law's friction feed-forward (``.friction(v_d)`` [N m] of the
            desired velocities, divided by ``.gain``), added to the recorded command; None: none.
        true_mech: the simulated device (default ``mech.with_mass_scale(config.device.mass_scale)``;
            another mechanism of the same files is a hidden truth of other inertias).
        seed: of the F/T sensor's noise (read every period, used by nothing here).
        encoder_phase: where the encoders' count boundaries lie [counts], per joint or one for
            all, in [0, 1) (:class:`~haptic_pin.simulation.device.JointEstimator`).
        drive_gain: the true drives' joint torque per commanded torque [-], shape (n_ind,), in
            place of the config's scales (a parametric bootstrap's identified gains); None: the
            config's.

    Raises:
        WorkspaceError: the device left its joint limits or the loops failed to close.
    """
    config = config.for_joints(mech.independent_joints)
    period = 1.0 / config.rate
    true_mech = mech.with_mass_scale(config.device.mass_scale) if true_mech is None else true_mech
    n = int(math.floor(duration * config.rate + 1e-9)) + 1
    time = np.arange(n) * period
    law = JointTrackingLaw(mech.clone(), trajectory, time, bandwidth, friction)
    drives, estimator, sensor = instruments(mech.actuators, config, np.random.default_rng(seed), gain=drive_gain,
                                            phase=encoder_phase)
    task = mech.task
    no_hand = Hand(np.zeros(task.n), np.zeros(task.n), np.zeros(task.n), task)
    loop = CoupledLoop(law, true_mech, drives, estimator, sensor, no_hand, period, config.substeps)
    reference = HandReference.still(np.zeros(len(task.translation)), np.eye(3), task.n)
    exact = estimator.exact
    n_ind = mech.n_ind
    q_rec, tau_rec = np.empty((n, n_ind)), np.empty((n, n_ind))
    v_rec, a_rec = (np.empty((n, n_ind)), np.empty((n, n_ind))) if exact else (None, None)
    saturated = np.zeros(n, dtype=bool)
    loop.start(law.q_d[0], np.zeros(n_ind), np.zeros(n_ind))
    plant = compiled_plant(loop)  # the physics in C++ where it covers the device (None: in Python)
    if plant is not None:
        plant.pull()
    for k in range(n):
        try:
            tau_applied = loop.tick()
            q_rec[k] = law.last_angles
            if exact:  # the true acceleration at t_k under the torque now applied (a compliant joint's rotor's)
                v_rec[k], a_rec[k] = loop.exact_reading(tau_applied, reference)
            if plant is None:
                loop.physics(tau_applied, reference)
            else:
                plant.physics(tau_applied, reference)
                plant.push_plant()
        except (LoopClosureError, np.linalg.LinAlgError) as exc:
            raise WorkspaceError(f"the excitation run failed at t = {time[k]:.3f} s: {exc}") from None
        tau_rec[k], saturated[k] = law.last_command, loop.saturated
        if progress is not None and k % 500 == 499:
            progress(500)
    return ExperimentData(time, q_rec, tau_rec, v_rec, a_rec, saturated, "simulated")


def run_fixture_push(
    config: SimulationConfig, mech, q_ind=None, fraction: float = 0.3, hold: float = 0.5, seed: int = 0,
    true_mech=None, drive_gain=None,
) -> FixtureData:
    """Static pushes of the simulated true device against a fixture at ``q_ind`` (default home).

    The controller commands its model's gravity torque plus 0 and +-``fraction`` of each drive's
    peak joint torque on one joint at a time (2 n_ind + 1 pushes), each held ``hold`` [s]; the
    F/T sensor (noise, bias, filter of ``config.sensor``) is read at the control rate and averaged
    over the second half of each hold. The static balance at rest: J^T F = tau_drive - g - tau_cog
    (cogging acts at rest too; friction is taken as 0). ``true_mech``, ``drive_gain``: the
    simulated device and its drives, as :func:`run_excitation`'s.
    """
    config = config.for_joints(mech.independent_joints)
    period = 1.0 / config.rate
    q_ind = mech.home.copy() if q_ind is None else np.asarray(q_ind, dtype=float)
    true_mech = mech.with_mass_scale(config.device.mass_scale) if true_mech is None else true_mech
    drives = Drives(mech.actuators, config.device, drive_gain)
    sensor = ForceSensor(config.sensor, period, np.random.default_rng(seed))
    g_nom = mech.gravity(q_ind)
    g_true = true_mech.gravity(q_ind) + drives.cogging(q_ind)
    jac = true_mech.state(q_ind, np.zeros(mech.n_ind), False).jacobian
    peak = np.array([a.peak_joint_torque for a in mech.actuators])
    steps = [np.zeros(mech.n_ind)]
    for i in range(mech.n_ind):
        for sign in (1.0, -1.0):
            e = np.zeros(mech.n_ind)
            e[i] = sign * fraction * peak[i]
            steps.append(e)
    n_hold = max(2, int(round(hold * config.rate)))
    taus, wrenches = [], []
    for step in steps:
        tau_cmd = g_nom + step
        tau_drive, _ = drives.apply(tau_cmd)
        wrench = np.linalg.solve(jac.T, tau_drive - g_true)  # the static balance, friction 0 at rest
        readings = np.array([sensor.read(wrench).copy() for _ in range(n_hold)])
        taus.append(tau_cmd)
        wrenches.append(readings[n_hold // 2 :].mean(axis=0))
    return FixtureData(q_ind, np.array(taus), np.array(wrenches))


# ---------------------------------------------------------------------- CSV logs
_ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}
_TORQUE_UNITS = {"N m": 1.0, "Nm": 1.0, "mN m": 1e-3, "mNm": 1e-3}


def _split_header(name: str):
    name = name.strip()
    if "[" in name and name.endswith("]"):
        base, unit = name[:-1].split("[", 1)
        return base.strip(), unit.strip()
    return name, None


def write_log_csv(path: str | Path, data: ExperimentData, joints) -> None:
    """Write a log in the format :func:`read_log_csv` reads (angles [rad], torques [N m])."""
    header = ["t [s]"] + [f"q.{j} [rad]" for j in joints] + [f"tau.{j} [N m]" for j in joints]
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for t, q, tau in zip(data.time, data.q, data.tau):
            writer.writerow([repr(float(t))] + [repr(float(x)) for x in q] + [repr(float(x)) for x in tau])


def _read_table(path: str, wanted: list[str], units: dict[str, dict[str, float]], min_rows: int):
    """Columns ``wanted`` of a CSV file with units in brackets, in SI: (array (rows, len(wanted)),
    file line number of each row). ``units[name]`` maps the accepted units to SI factors."""
    lines = read_csv_rows(path, "the file", error=DataError)
    if not lines:
        raise DataError("no header line", path)
    header_line, header = lines[0]
    columns = {}
    for index, raw in enumerate(header):
        name, unit = _split_header(raw)
        columns[name] = (index, unit)
    missing = [c for c in wanted if c not in columns]
    if missing:
        raise DataError(
            f"missing columns {', '.join(missing)} (need {', '.join(wanted)}, units in [])", path, header_line
        )
    scales = []
    for name in wanted:
        unit, table = columns[name][1], units[name]
        if unit not in table:
            given = "none" if unit is None else repr(unit[:20])
            raise DataError(
                f"column {name!r} needs a unit in brackets, one of {', '.join(table)} (got {given})", path, header_line
            )
        scales.append(table[unit])
    idx = [columns[name][0] for name in wanted]
    rows, numbers = [], []
    for line_no, fields in lines[1:]:
        if len(fields) <= max(idx):
            raise DataError(f"expected {len(header)} columns, got {len(fields)}", path, line_no)
        values = finite_numbers([fields[i] for i in idx], wanted, path, line_no, DataError)
        rows.append(values)
        numbers.append(line_no)
    if len(rows) < min_rows:
        raise DataError(f"only {len(rows)} rows (need >= {min_rows})", path)
    return np.array(rows) * np.array(scales), numbers


def _check_limits(q: np.ndarray, mech, path: str, numbers) -> None:
    joints = mech.independent_joints
    outside = (q < mech.lower_limits) | (q > mech.upper_limits)
    if outside.any():
        k, i = np.argwhere(outside)[0]
        raise DataError(
            f"{joints[i]} = {q[k, i]:.4g} rad is outside its limits [{mech.lower_limits[i]:.4g}, "
            f"{mech.upper_limits[i]:.4g}]",
            path,
            numbers[k],
        )


def read_log_csv(path: str | Path, mech) -> ExperimentData:
    """A device log (module docstring) as :class:`ExperimentData` in SI units.

    Raises:
        DataError: the file cannot be read; a column is missing or has no or an unknown unit;
            a value is not a finite number; time does not increase; an angle is outside its
            joint's limits (each with the file and line).
    """
    path = str(path)
    joints = mech.independent_joints
    wanted = ["t"] + [f"q.{j}" for j in joints] + [f"tau.{j}" for j in joints]
    units = {"t": {"s": 1.0, "ms": 1e-3}}
    units.update({f"q.{j}": _ANGLE_UNITS for j in joints})
    units.update({f"tau.{j}": _TORQUE_UNITS for j in joints})
    table, numbers = _read_table(path, wanted, units, 10)
    t = table[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        raise DataError("time does not increase", path, numbers[bad[0] + 1])
    n = len(joints)
    q, tau = table[:, 1 : 1 + n], table[:, 1 + n :]
    _check_limits(q, mech, path, numbers)
    return ExperimentData(t - t[0], q, tau, source=path)


_WRENCH_COLUMNS = ("fx", "fy", "tx", "ty", "tz")
_FORCE_UNITS = {"N": 1.0, "mN": 1e-3}


def write_fixture_csv(path: str | Path, fixture: FixtureData, joints) -> None:
    """Write fixture pushes in the format :func:`read_fixture_csv` reads."""
    header = [f"q.{j} [rad]" for j in joints] + [f"tau.{j} [N m]" for j in joints]
    header += ["fx [N]", "fy [N]", "tx [N m]", "ty [N m]", "tz [N m]"]
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for tau, wrench in zip(fixture.tau, fixture.wrench):
            writer.writerow([repr(float(x)) for x in (*fixture.q_ind, *tau, *wrench)])


def read_fixture_csv(path: str | Path, mech) -> FixtureData:
    """Fixture pushes of a real device: one row per push, the clamped pose ``q.<joint>`` (the same
    on every row), the commanded torques ``tau.<joint>`` and the mean F/T reading in task
    coordinates ``fx, fy`` [N] (world) and ``tx, ty, tz`` [N m] (tool frame); the first row is
    the reference push (see :func:`haptic_pin.identification.estimation.drive_gains`).

    Raises:
        DataError: as :func:`read_log_csv`; or the pose differs between rows.
    """
    path = str(path)
    joints = mech.independent_joints
    wanted = [f"q.{j}" for j in joints] + [f"tau.{j}" for j in joints] + list(_WRENCH_COLUMNS)
    units = {f"q.{j}": _ANGLE_UNITS for j in joints}
    units.update({f"tau.{j}": _TORQUE_UNITS for j in joints})
    units.update({c: (_FORCE_UNITS if c.startswith("f") else _TORQUE_UNITS) for c in _WRENCH_COLUMNS})
    table, numbers = _read_table(path, wanted, units, 2)
    n = len(joints)
    q = table[:, :n]
    _check_limits(q, mech, path, numbers)
    moved = np.flatnonzero(np.any(np.abs(q - q[0]) > 1e-9, axis=1))
    if len(moved):
        raise DataError("the clamped pose differs from the first row's", path, numbers[moved[0]])
    return FixtureData(q[0].copy(), table[:, n : 2 * n], table[:, 2 * n :])
