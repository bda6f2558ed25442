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

__all__ = ["PEAK_WRENCH", "WorkspaceReport", "workspace_report"]

PEAK_WRENCH = np.array([4.5, 4.5, 0.150, 0.150, 0.010])
"""The paper's measured peak loads (Sec. 2): [f_x, f_y] [N], [tau_x', tau_y', tau_z'] [N m]."""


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


def workspace_report(mech: Mechanism, points: int = 5, peak_wrench=PEAK_WRENCH) -> WorkspaceReport:
    """Check reach, conditioning and force capability on a grid of the declared workspace.

    Args:
        mech: a five-dof mechanism whose sidecar declares the workspace.
        points: grid points per translational axis (orientations: -max, 0, +max).
        peak_wrench: loads to be met [N, N m], shape (5,).

    Raises:
        ModelError: the mechanism has no five-dof task space or declares no workspace.
    """
    spec = mech.spec
    if mech.n_ind != N_TASK or spec.workspace_centre is None or spec.workspace_size is None:
        raise ModelError("workspace checks need a five-dof mechanism with a declared workspace", spec.path)
    (cx, cy), (sx, sy) = spec.workspace_centre, spec.workspace_size
    ranges = spec.orientation_range or (0.0, 0.0, 0.0)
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
        except HapticError:
            unreachable += 1
            continue
        _, _, _, J = mech.task_dynamics(q_ind, np.zeros(N_TASK))
        cond = max(cond, float(np.linalg.cond(J)))
        cond_planar = max(cond_planar, float(np.linalg.cond(J[:2, :2])))
        use = np.maximum(use, (np.abs(mech.gravity(q_ind)) + np.abs(J.T) @ peak_wrench) / peak)
    residual = float(np.linalg.norm(mech.chain.residual(mech.full_configuration(mech.home))))
    return WorkspaceReport(n, unreachable, cond, cond_planar, use, residual)
