"""The reference backend's inverse kinematics of a task pose: Newton iterations on
[loop residual; tool pose error] over the full configuration (:meth:`PoseSolver.solve_pose`);
:class:`haptic_pin._kernel_chain.KernelChain` runs the same compiled, and also along a sequence of
poses (``ik_along``), which the reference leaves to the caller, pose by pose.

Frames: the tool's position in WORLD [m] and its rotation against the target in the tool frame
(LOCAL) [rad], the task's rows of them (:class:`haptic_pin.taskspace.TaskSpace`).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv as _dgesv

from .exceptions import LoopClosureError

__all__ = ["PoseSolver"]


class PoseSolver:
    """A mixin of :class:`haptic_pin.kinematics.ClosedChain`: it reads the chain's constraint
    residual and Jacobian at q (``_update_constraints``) and its tool frame."""

    def ik_along(self, poses, lower, upper, tolerance, max_iterations):
        """The kernel's batch inverse kinematics; the reference has none: (empty, empty, 0 solved),
        and the caller solves pose by pose."""
        n = len(poses)
        return np.empty((n, self.n_ind)), np.empty((n, self.model.nq)), 0

    def solve_pose(self, x_task, target_rotation, q, tolerance, max_iterations) -> np.ndarray:
        """Newton iterations on [loop residual; tool pose error] over the full q, from ``q``: the
        closed configuration (a new array) that puts the tool at the task pose ``x_task``.

        Raises:
            LoopClosureError: the pose is out of reach (no convergence in ``max_iterations``).
        """
        model, data, task = self.model, self.data, self.task
        targets = task.pose_targets(x_task)
        n_c = self.n_constraints
        residual = np.empty(n_c + task.n)
        jacobian = np.empty((n_c + task.n, model.nv))
        norm = math.inf
        for iteration in range(max_iterations + 1):
            self._update_constraints(q)
            placement = pin.updateFramePlacement(model, data, self.tool_frame)
            rot_rel = target_rotation.T @ placement.rotation
            residual[:n_c] = self._residual
            residual[n_c:] = task.rows_of(np.concatenate((placement.translation, pin.log3(rot_rel)))) - targets
            norm = math.sqrt(residual @ residual)
            if norm < tolerance:
                return self.wrap(q)
            if iteration == max_iterations or not math.isfinite(norm):
                break
            jac_local = pin.getFrameJacobian(model, data, self.tool_frame, pin.ReferenceFrame.LOCAL)
            jacobian[:n_c] = self._jacobian_c
            jacobian[n_c:] = task.rows_of(
                np.concatenate((placement.rotation @ jac_local[:3], pin.Jlog3(rot_rel) @ jac_local[3:]))
            )
            info = 1
            if jacobian.shape[0] == jacobian.shape[1]:  # the usual case: as many equations as joints
                _, _, step, info = _dgesv(jacobian, residual)
            if info != 0:
                step, *_ = np.linalg.lstsq(jacobian, residual, rcond=None)
            q = pin.integrate(model, q, -step)
        raise LoopClosureError(f"pose {np.round(x_task, 4).tolist()} is out of reach", norm, iteration)
