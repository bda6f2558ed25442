"""A :class:`haptic_pin.mechanism.Mechanism`'s inverse kinematics: the independent coordinates
(or the whole closed configuration) that put the tool at a task pose inside the joint limits,
one pose or along a motion, by the backend's Newton iterations on [loop residual; tool pose
error]. Task poses in [m] and [rad] as :meth:`Mechanism.task_coordinates` gives them; q_ind [rad]
shape (n_ind,), q [rad] shape (nq,).
"""

from __future__ import annotations

import numpy as np

from ._validation import as_vector
from .exceptions import WorkspaceError
from .rotations import rotation_zyx

__all__ = ["MechanismInverseKinematics"]


class MechanismInverseKinematics:
    """The inverse-kinematics methods of :class:`~haptic_pin.mechanism.Mechanism` (a mixin: it
    reads the mechanism's ``chain``, ``task``, joint limits and input checks)."""

    def inverse_kinematics(
        self, x_task, q_ind_guess=None, tolerance: float = 1e-12, max_iterations: int = 50
    ) -> np.ndarray:
        """Independent coordinates that put the tool at a task pose, inside the joint limits.

        Newton's method on the full tree, solving the loop closure and the tool pose together,
        from ``q_ind_guess`` (default: the last closed configuration); when that converges to a
        branch outside the joint limits (e.g. the wrist's flipped solution), again from home.

        Args:
            x_task: task pose ([m], [rad]), shape (n_task,) (see :meth:`task_coordinates`;
                the paper's [x, y, theta_x', theta_y', theta_z']).
            q_ind_guess: start, shape (n_ind,).
            tolerance: accepted pose and loop residual [m, rad].

        Returns:
            q_ind [rad], shape (n_ind,).

        Raises:
            LoopClosureError: the pose is out of reach or singular.
            WorkspaceError: the pose is reached only outside the joint limits.
        """
        q = self.closed_inverse_kinematics(x_task, q_ind_guess, tolerance, max_iterations)
        return self.chain.independent_coordinates(q)

    def closed_inverse_kinematics(
        self, x_task, q_ind_guess=None, tolerance: float = 1e-12, max_iterations: int = 50
    ) -> np.ndarray:
        """:meth:`inverse_kinematics`, returning the whole closed configuration q [rad], shape (nq,)."""
        self._require_task()
        x_task = as_vector(x_task, self.task.n, "x_task")
        chain = self.chain
        start, s_pas = chain.warm_start()
        reference = chain.independent_coordinates(start)
        if q_ind_guess is not None:
            guess = self._q_ind(q_ind_guess)
            start = chain.move_passive(start, s_pas @ (guess - reference))  # first order along the loop
            chain._set_independent(start, guess)
            reference = guess
        starts = [start]
        if chain.home_configuration is not None:
            starts.append(chain.home_configuration)
        for q_start in starts:
            q = self._solve_pose(x_task, q_start, tolerance, max_iterations)
            q_ind = chain.independent_coordinates(q, reference)
            if (q_ind >= self.lower_limits).all() and (q_ind <= self.upper_limits).all():  # within_limits
                chain.adopt(q)  # checks the assembly mode, stores the warm start
                return q
        outside = tuple(
            name
            for name, value, lo, hi in zip(self.independent_joints, q_ind, self.lower_limits, self.upper_limits)
            if not lo <= value <= hi
        )
        raise WorkspaceError(
            f"pose {np.round(x_task, 4).tolist()} is reachable only outside the limits of {', '.join(outside)}",
            outside,
        )

    def closed_inverse_kinematics_along(self, poses, tolerance: float = 1e-12, max_iterations: int = 50):
        """:meth:`closed_inverse_kinematics` along a motion, each sample started from the last
        three solutions extrapolated (as ``Session.joint_trajectory`` does), for as many samples
        as succeed: on the kernel backend the whole loop is compiled.

        Args:
            poses: task poses, shape (N, n_task) (see :meth:`task_coordinates`).

        Returns:
            (q_ind (N, n_ind), q (N, nq), done): rows [:done] are solved; done < N when sample
            ``done`` needs :meth:`closed_inverse_kinematics` (which then raises its error), and
            always 0 on the Python backend.
        """
        self._require_task()
        poses = np.asarray(poses, dtype=np.float64)
        n = len(poses)
        if poses.shape != (n, self.task.n) or not np.isfinite(poses).all():
            return np.empty((n, self.n_ind)), np.empty((n, self.model.nq)), 0
        return self.chain.ik_along(poses, self.lower_limits, self.upper_limits, tolerance, max_iterations)

    def _solve_pose(self, x_task, q, tolerance, max_iterations) -> np.ndarray:
        """Newton iterations on [loop residual; tool pose error] over the full q (a new array), by
        the backend (:meth:`~haptic_pin.kinematics.ClosedChain.solve_pose`)."""
        task = self.task
        target_rotation = rotation_zyx(x_task[2:]) if task.is_paper else task.target_rotation(x_task)
        return self.chain.solve_pose(x_task, target_rotation, q, tolerance, max_iterations)

    def within_limits(self, q_ind) -> bool:
        """True when q_ind is inside the URDF joint limits of the independent joints."""
        q_ind = self._q_ind(q_ind)
        return bool((q_ind >= self.lower_limits).all() and (q_ind <= self.upper_limits).all())
