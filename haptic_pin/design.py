"""Design checks of a device over its declared workspace (reach, conditioning, force).

The workspace is the sidecar's ``workspace_centre`` +- ``workspace_size`` / 2 along the task's
translation rows (world x-y for the paper's device, x-y-z for the delta), with the orientation
half-ranges ``orientation_range`` about X', Y', Z' on its rotation rows. The checks run on a grid
that includes the corners of every range. The loads asked for are the task's full scale.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .exceptions import HapticError, ModelError
from .mechanism import Mechanism
from .taskspace import FULL_SCALE

__all__ = [
    "PEAK_WRENCH", "PlanarMap", "WorkspaceReport", "check_task", "planar_map", "singularity_map", "workspace_report",
]

PEAK_WRENCH = FULL_SCALE
"""The paper's measured peak loads (Sec. 2), the loads the checks ask for: the full scale
(:data:`haptic_pin.environment.FULL_SCALE`, the same array)."""


@dataclass(frozen=True)
class WorkspaceReport:
    """Result of :func:`workspace_report`."""

    n_poses: int
    """Grid poses checked."""
    n_unreachable: int
    """Poses out of reach, singular, or reachable only outside the joint limits."""
    cond_jacobian_max: float
    """Largest condition number of the square task Jacobian J over the reachable poses."""
    cond_planar_max: float
    """Largest condition number of J's translational block (rows: the translations, columns: as
    many first joints; the planar linkage's 2x2 for the paper's device) [-]."""
    torque_use_max: np.ndarray
    """Per independent joint, max over poses of (|g_ind| + |J^T| |F_peak|) / peak torque, shape (n_ind,)."""
    loop_residual_home: float
    """Loop-closure residual at home [m]."""

    @property
    def force_capable(self) -> bool:
        """True when every joint meets the peak wrench (plus gravity) everywhere."""
        return bool(np.all(self.torque_use_max <= 1.0))


def check_task(mech: Mechanism) -> None:
    """Check that the mechanism's task has one row per degree of freedom: the force law maps the
    task's wrench onto the independent joints through the square task Jacobian (n_task x n_ind),
    so simulation, stability and tuning need as many task rows as the mobility (and independent
    joints).

    Raises:
        ModelError: naming the rows, the mobility and what to declare (the loop-closure file).
    """
    task = mech.task
    if task.n == mech.mobility == mech.n_ind:
        return
    where = f"{mech.spec.path}'s" if mech.spec.path else "a loop-closure file's"
    source = "the paper's default" if task.is_paper else "declared"
    def rows(n):
        return f"{n} row{'s' if n != 1 else ''}"

    raise ModelError(
        f"the task has {rows(task.n)} ({', '.join(task.axes)}; {source}) but the mechanism has mobility "
        f"{mech.mobility} ({mech.n_ind} independent joint{'s' if mech.n_ind != 1 else ''}): declare "
        f"{rows(mech.mobility)} in {where} [task] (see docs/guide/own-mechanism.md)",
        mech.spec.path,
    )


def declared_workspace(mech: Mechanism):
    """(centre, size) [m] of the sidecar's workspace along the task's translation rows."""
    spec = mech.spec
    if mech.n_ind != mech.task.n or spec.workspace_centre is None or spec.workspace_size is None:
        raise ModelError(
            f"workspace checks need a mechanism with as many independent joints as task rows ({mech.task.n}) "
            "and a declared workspace",
            spec.path,
        )
    return spec.workspace_centre, spec.workspace_size


def _torque_use(mech: Mechanism, q_ind, J, peak_wrench, peak) -> np.ndarray:
    """Share of each joint's peak torque taken by gravity plus the worst-signed peak wrench."""
    return (np.abs(mech.gravity(q_ind)) + np.abs(J.T) @ peak_wrench) / peak


def workspace_report(mech: Mechanism, points: int = 5, peak_wrench=None) -> WorkspaceReport:
    """Check reach, conditioning and force capability on a grid of the declared workspace.

    Args:
        mech: a mechanism whose sidecar declares the workspace (n_ind = n_task).
        points: grid points per translational axis (orientations: -max, 0, +max).
        peak_wrench: loads to be met [N, N m], shape (n_task,) (default: the task's full scale;
            the paper's peak loads for the paper's device).

    Raises:
        ModelError: the mechanism's joints do not match its task rows, or it declares no workspace.
    """
    centre, size = declared_workspace(mech)
    task = mech.task
    peak_wrench = task.full_scale if peak_wrench is None else np.asarray(peak_wrench, dtype=float)
    ranges = mech.spec.orientation_range or (0.0, 0.0, 0.0)
    axes = [None] * task.n
    for i, c, w in zip(task.translation, centre, size):
        axes[i] = np.linspace(c - w / 2, c + w / 2, points)
    for i, k in zip(task.rotation, task.rotation_axes):
        axes[i] = (-ranges[k], 0.0, ranges[k]) if ranges[k] > 0 else (0.0,)
    grid = itertools.product(*axes)
    peak = np.array([a.peak_joint_torque for a in mech.actuators])
    n, unreachable, cond, cond_planar = 0, 0, 0.0, 0.0
    use = np.zeros(mech.n_ind)
    block = np.ix_(task.translation, np.arange(len(task.translation)))
    for pose in grid:
        n += 1
        try:
            q_ind = mech.inverse_kinematics(pose)
            _, _, _, J = mech.task_dynamics(q_ind, np.zeros(mech.n_ind))
        except HapticError:  # out of reach, outside the limits, or singular (SingularityError)
            unreachable += 1
            continue
        cond = max(cond, float(np.linalg.cond(J)))
        cond_planar = max(cond_planar, float(np.linalg.cond(J[block])))
        use = np.maximum(use, _torque_use(mech, q_ind, J, peak_wrench, peak))
    residual = float(np.linalg.norm(mech.chain.residual(mech.full_configuration(mech.home))))
    return WorkspaceReport(n, unreachable, cond, cond_planar, use, residual)


@dataclass(frozen=True)
class PlanarMap:
    """Conditioning and force capability over the x-y workspace at the home orientation."""

    x: np.ndarray
    """[m], shape (nx,)."""
    y: np.ndarray
    """[m], shape (ny,)."""
    cond: np.ndarray
    """cond(J) of the five task directions, shape (ny, nx) (NaN where unreachable)."""
    cond_planar: np.ndarray
    """cond of the five-bar block J[:2, :2], shape (ny, nx)."""
    torque_use: np.ndarray
    """Largest fraction of a motor's peak torque the peak loads (plus gravity) ask for, shape (ny, nx)."""


def planar_map(mech: Mechanism, nx: int = 21, ny: int = 21, margin: float = 0.02, peak_wrench=PEAK_WRENCH) -> PlanarMap:
    """cond(J) and force capability on a grid over the declared workspace, ``margin`` [m] wider
    on every side, tool axes along the world axes.

    Raises:
        ModelError: the mechanism has no five-dof task space or declares no workspace.
    """
    (cx, cy), (sx, sy) = declared_workspace(mech)
    xs = np.linspace(cx - sx / 2 - margin, cx + sx / 2 + margin, nx)
    ys = np.linspace(cy - sy / 2 - margin, cy + sy / 2 + margin, ny)
    peak = np.array([a.peak_joint_torque for a in mech.actuators])
    cond, cond_planar, use = (np.full((ny, nx), np.nan) for _ in range(3))
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            try:
                q_ind = mech.inverse_kinematics([x, y, 0.0, 0.0, 0.0])
            except HapticError:
                continue
            J = mech.state(q_ind, np.zeros(mech.n_ind)).jacobian
            cond[i, j] = np.linalg.cond(J)
            cond_planar[i, j] = np.linalg.cond(J[:2, :2])
            use[i, j] = np.max(_torque_use(mech, q_ind, J, peak_wrench, peak))
    return PlanarMap(xs, ys, cond, cond_planar, use)


def singularity_map(mech: Mechanism, n: int = 121, q1_range=None, q2_range=None):
    """Determinants over the two first independent joints (the others at home), over their
    joint limits or the given (low, high) ranges [rad].

    Returns:
        (q1 [rad] shape (n,), q2 [rad] shape (n,), det_passive shape (n, n), det_task shape (n, n)):
        det of the loop's passive block dC/dq_pas (zero: the loop locks or folds, a parallel
        singularity; its sign is the assembly mode) and of the task Jacobian J (zero: the tool
        loses a direction, a serial singularity); NaN where the loop cannot close.
    """
    lo, hi = mech.lower_limits[:2], mech.upper_limits[:2]
    q1 = np.linspace(*(q1_range or (lo[0], hi[0])), n)
    q2 = np.linspace(*(q2_range or (lo[1], hi[1])), n)
    det_passive, det_task = np.full((n, n), np.nan), np.full((n, n), np.nan)
    chain = mech.chain
    for i, b in enumerate(q2):
        for j, a in enumerate(q1):
            q_ind = mech.home.copy()
            q_ind[:2] = a, b
            try:
                q = mech.full_configuration(q_ind)
            except HapticError:
                continue
            jc = chain.constraint_jacobian(q)
            det_passive[i, j] = np.linalg.det(jc[:, chain.idx_pas]) if chain.n_constraints else 1.0
            det_task[i, j] = np.linalg.det(mech.state(q_ind, np.zeros(mech.n_ind)).jacobian)
    return q1, q2, det_passive, det_task
