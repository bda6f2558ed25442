"""Design checks of a five-dof device over its declared workspace (reach, conditioning, force).

The workspace is the sidecar's ``workspace_centre`` +- ``workspace_size`` / 2 in world x-y, with
the orientation half-ranges ``orientation_range`` about X', Y', Z'. The checks run on a grid that
includes the corners of every range.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .exceptions import HapticError, ModelError
from .mechanism import N_TASK, Mechanism
from .taskspace import FULL_SCALE

__all__ = ["PEAK_WRENCH", "PlanarMap", "WorkspaceReport", "planar_map", "singularity_map", "workspace_report"]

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
    """Largest condition number of the 5x5 task Jacobian J over the reachable poses."""
    cond_planar_max: float
    """Largest condition number of J's 2x2 translational block (the planar linkage) [-]."""
    torque_use_max: np.ndarray
    """Per independent joint, max over poses of (|g_ind| + |J^T| |F_peak|) / peak torque, shape (5,)."""
    loop_residual_home: float
    """Loop-closure residual at home [m]."""

    @property
    def force_capable(self) -> bool:
        """True when every joint meets the peak wrench (plus gravity) everywhere."""
        return bool(np.all(self.torque_use_max <= 1.0))


def _declared_workspace(mech: Mechanism):
    """((centre x, y), (size x, y)) [m] of the sidecar's workspace, for a five-dof mechanism."""
    spec = mech.spec
    if mech.n_ind != N_TASK or spec.workspace_centre is None or spec.workspace_size is None:
        raise ModelError("workspace checks need a five-dof mechanism with a declared workspace", spec.path)
    return spec.workspace_centre, spec.workspace_size


def _torque_use(mech: Mechanism, q_ind, J, peak_wrench, peak) -> np.ndarray:
    """Share of each joint's peak torque taken by gravity plus the worst-signed peak wrench."""
    return (np.abs(mech.gravity(q_ind)) + np.abs(J.T) @ peak_wrench) / peak


def workspace_report(mech: Mechanism, points: int = 5, peak_wrench=PEAK_WRENCH) -> WorkspaceReport:
    """Check reach, conditioning and force capability on a grid of the declared workspace.

    Args:
        mech: a five-dof mechanism whose sidecar declares the workspace.
        points: grid points per translational axis (orientations: -max, 0, +max).
        peak_wrench: loads to be met [N, N m], shape (5,).

    Raises:
        ModelError: the mechanism has no five-dof task space or declares no workspace.
    """
    (cx, cy), (sx, sy) = _declared_workspace(mech)
    ranges = mech.spec.orientation_range or (0.0, 0.0, 0.0)
    grid = itertools.product(
        np.linspace(cx - sx / 2, cx + sx / 2, points),
        np.linspace(cy - sy / 2, cy + sy / 2, points),
        *[(-r, 0.0, r) if r > 0 else (0.0,) for r in ranges],
    )
    peak = np.array([a.peak_joint_torque for a in mech.actuators])
    n, unreachable, cond, cond_planar = 0, 0, 0.0, 0.0
    use = np.zeros(N_TASK)
    for pose in grid:
        n += 1
        try:
            q_ind = mech.inverse_kinematics(pose)
            _, _, _, J = mech.task_dynamics(q_ind, np.zeros(N_TASK))
        except HapticError:  # out of reach, outside the limits, or singular (SingularityError)
            unreachable += 1
            continue
        cond = max(cond, float(np.linalg.cond(J)))
        cond_planar = max(cond_planar, float(np.linalg.cond(J[:2, :2])))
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
    (cx, cy), (sx, sy) = _declared_workspace(mech)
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
            J = mech.state(q_ind, np.zeros(N_TASK)).jacobian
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
