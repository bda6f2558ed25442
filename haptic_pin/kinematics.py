"""Closed-chain kinematics: loop closure, constraint Jacobians, the velocity map S, task Jacobian.

Notation (all arrays float64):
    q, v, a     configuration, velocity, acceleration of the whole URDF tree, Pinocchio order,
                shape (nv,) (one-dof joints only, so nq == nv).
    q_ind ...   the independent coordinates, in the sidecar's order, shape (n_ind,).
    J_c         constraint Jacobian of the loops' independent rows, shape (n_c, nv): J_c v = 0.
    S           velocity map, v = S v_ind, shape (nv, n_ind), with J_c S = 0.
    drift       Sdot v_ind, shape (nv,): the accelerations a = S a_ind + Sdot v_ind satisfy
                J_c a + Jdot_c v = 0.
    J           task Jacobian, shape (5, n_ind) for the paper's device: v_task = J v_ind with
                v_task = [xdot, ydot] of the tool point in WORLD [m/s] and the angular velocity
                [omega_x', omega_y', omega_z'] of the tool in the tool frame (LOCAL) [rad/s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .exceptions import LoopClosureError, ModelError
from .model import PointLoop

__all__ = ["ChainState", "ClosedChain", "euler_zyx", "rotation_zyx"]

LOCAL = pin.ReferenceFrame.LOCAL


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for shape (3,) vectors (np.cross costs ~10 us of generic axis handling)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _det(a: np.ndarray) -> float:
    """Determinant, closed form for 1x1 and 2x2 (the usual planar loop), LAPACK otherwise."""
    if a.shape == (2, 2):
        return float(a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0])
    if a.shape == (1, 1):
        return float(a[0, 0])
    return float(np.linalg.det(a))


def _inv(a: np.ndarray) -> np.ndarray:
    """Inverse, closed form for 1x1 and 2x2, LAPACK otherwise (callers check singularity)."""
    if a.shape == (2, 2):
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        return np.array([[a[1, 1], -a[0, 1]], [-a[1, 0], a[0, 0]]]) / det
    if a.shape == (1, 1):
        return 1.0 / a
    return np.linalg.inv(a)


def rotation_zyx(angles) -> np.ndarray:
    """Rotation matrix Rz(theta_z) Ry(theta_y) Rx(theta_x), shape (3, 3).

    Args:
        angles: [theta_x, theta_y, theta_z] [rad], shape (3,) — roll about X', then the tilts
            about Y' and Z' (the order of the paper's task directions).
    """
    rx, ry, rz = angles
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    return np.array(
        [
            [cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
            [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
            [-sy, cy * sx, cy * cx],
        ]
    )


def euler_zyx(rotation: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotation_zyx`: [theta_x, theta_y, theta_z] [rad], shape (3,).

    theta_x and theta_z in (-pi, pi], theta_y in [-pi/2, pi/2].
    """
    r = rotation
    return np.array(
        [
            np.arctan2(r[2, 1], r[2, 2]),
            np.arctan2(-r[2, 0], np.hypot(r[2, 1], r[2, 2])),
            np.arctan2(r[1, 0], r[0, 0]),
        ]
    )


@dataclass(frozen=True)
class ChainState:
    """Kinematics of one state of the closed chain, computed once (arrays are read-only)."""

    q: np.ndarray
    """Joint positions of the whole tree [rad or m], shape (nv,)."""
    v: np.ndarray
    """Joint velocities of the whole tree, v = S v_ind [rad/s or m/s], shape (nv,)."""
    S: np.ndarray
    """Velocity map, shape (nv, n_ind)."""
    drift: np.ndarray
    """Sdot v_ind, shape (nv,) [rad/s^2 or m/s^2]."""
    jacobian: np.ndarray
    """Task Jacobian J, shape (n_task, n_ind)."""
    jacobian_dot_v: np.ndarray
    """Jdot v_ind, shape (n_task,): task acceleration when a_ind = 0."""
    position_tool_in_world: np.ndarray
    """Tool point in world [m], shape (3,)."""
    rotation_tool_to_world: np.ndarray
    """Tool orientation, shape (3, 3)."""


class ClosedChain:
    """Loop closure and velocity/acceleration maps of a tree with point-constraint loops.

    The passive coordinates are solved by Newton's method on the loops' residual, warm-started
    from the last solution. The assembly mode is fixed at construction by ``passive_seed`` (the
    sign of det of the passive constraint Jacobian) and kept: a solution in the other mode is
    rejected.

    Args:
        model: the Pinocchio model of the tree.
        loops: the point loops (from :func:`haptic_pin.model.build_loops`).
        independent_joints: names of the independent joints.
        tool_frame: frame id of the task frame.
        passive_seed: initial values of passive joints {name: value}, choosing the assembly mode.
        tolerance: loop residual accepted [m].
        max_iterations: Newton iterations before giving up.
    """

    def __init__(
        self,
        model: pin.Model,
        loops: list[PointLoop],
        independent_joints: tuple[str, ...],
        tool_frame: int,
        passive_seed: dict[str, float] | None = None,
        tolerance: float = 1e-13,
        max_iterations: int = 30,
    ):
        self.model = model
        self.data = model.createData()
        self.loops = loops
        self.tool_frame = tool_frame
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.idx_ind = np.array([model.joints[model.getJointId(n)].idx_v for n in independent_joints])
        if len(set(self.idx_ind)) != len(self.idx_ind):
            raise ModelError("independent joints are listed twice")
        self.idx_pas = np.array([i for i in range(model.nv) if i not in set(self.idx_ind)], dtype=int)
        self.n_constraints = sum(loop.rows.shape[1] for loop in loops)
        if self.n_constraints != len(self.idx_pas):
            raise ModelError(
                f"the loops give {self.n_constraints} independent constraints but there are "
                f"{len(self.idx_pas)} passive joints: choose the independent joints so that "
                "nv = n_independent + n_constraints"
            )
        self.n_ind = len(self.idx_ind)
        self._q_warm = pin.neutral(model)
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        has_limits = np.isfinite(lower) & np.isfinite(upper) & (upper > lower)
        self._q_warm[has_limits] = 0.5 * (lower + upper)[has_limits]
        self._revolute = np.array(
            [model.joints[i].shortname().startswith("JointModelR") for i in range(1, model.njoints)]
        )
        self._lower = np.where(has_limits, lower, -np.pi)
        for name, value in (passive_seed or {}).items():
            self._q_warm[model.joints[model.getJointId(name)].idx_q] = value
        self._residual = np.zeros(self.n_constraints)
        self._jacobian_c = np.zeros((self.n_constraints, model.nv))
        self._mode_sign = 0.0  # fixed by the first successful closure
        self._q_seed = self._q_warm.copy()
        self._q_home = None  # set by the owner once the home pose is known

    # ------------------------------------------------------------------ loop closure
    def _update_constraints(self, q: np.ndarray) -> None:
        """Fill the residual (n_c,) [m] and J_c (n_c, nv) at q (also leaves oMi in self.data)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        row = 0
        for loop in self.loops:
            loop.constraint.calc(model, data, loop.data)
            r = loop.rows.shape[1]
            self._residual[row : row + r] = loop.rows.T @ loop.data.constraint_position_error
            self._jacobian_c[row : row + r] = loop.rows.T @ loop.constraint.jacobian(model, data, loop.data)
            row += r

    def residual(self, q: np.ndarray) -> np.ndarray:
        """Loop-closure residual at the full configuration q [m], shape (n_c,)."""
        self._update_constraints(np.asarray(q, dtype=np.float64))
        return self._residual.copy()

    def constraint_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_c at the full configuration q, shape (n_c, nv)."""
        self._update_constraints(np.asarray(q, dtype=np.float64))
        return self._jacobian_c.copy()

    def close(self, q_ind: np.ndarray, q_guess: np.ndarray | None = None) -> np.ndarray:
        """Solve the passive coordinates for the independent ones.

        Newton's method from ``q_guess`` (default: the last solution, a warm start); if that
        fails to converge (a far jump), once more from the home configuration and from the seed.

        Args:
            q_ind: independent coordinates, shape (n_ind,) (validated by the caller).
            q_guess: full configuration to start from, shape (nq,).

        Returns:
            q: full configuration, shape (nq,), with the loops closed to ``tolerance``. Leaves
            the joint placements and J_c of q in the internal caches.

        Raises:
            LoopClosureError: no convergence (out of reach, singular), or the other assembly mode.
        """
        first = self._q_warm if q_guess is None else q_guess
        error = None
        for start in (first, self._q_home, self._q_seed):
            if start is None:
                continue
            try:
                q = self._newton(q_ind, start)
                break
            except LoopClosureError as exc:
                error = error or exc
                if "assembly mode" in str(exc) and start is first and q_guess is not None:
                    raise
        else:
            raise error
        self._q_warm = q.copy()
        return q

    def _newton(self, q_ind: np.ndarray, start: np.ndarray) -> np.ndarray:
        """Newton iterations on the passive coordinates from ``start`` (steps clipped to 0.5)."""
        q = start.copy()
        q[self.idx_ind] = q_ind
        if self.n_constraints == 0:
            self._update_constraints(q)
            return q
        norm = np.inf
        for iteration in range(self.max_iterations + 1):
            self._update_constraints(q)
            norm = float(np.linalg.norm(self._residual))
            if norm < self.tolerance:
                break
            if iteration == self.max_iterations or not np.isfinite(norm):
                raise LoopClosureError("the loop cannot close: out of reach or singular", norm, iteration)
            jp = self._jacobian_c[:, self.idx_pas]
            if abs(_det(jp)) < 1e-300:
                raise LoopClosureError("singular loop-closure Jacobian", norm, iteration)
            step = _inv(jp) @ self._residual
            largest = np.abs(step).max()
            q[self.idx_pas] -= step if largest < 0.5 else step * (0.5 / largest)
        det = _det(self._jacobian_c[:, self.idx_pas])
        if abs(det) < 1e-12:
            raise LoopClosureError("the loop closes at a singular configuration", norm, iteration)
        if self._mode_sign == 0.0:
            self._mode_sign = np.sign(det)
        elif np.sign(det) != self._mode_sign:
            raise LoopClosureError("the loop closed in the other assembly mode", norm, iteration)
        return q

    def wrap(self, q: np.ndarray) -> np.ndarray:
        """Shift revolute coordinates by multiples of 2 pi into [lower, lower + 2 pi) (a copy).

        Newton steps on a full turn's worth of angle can leave a revolute joint a few turns away
        from its range; the pose is the same, the numbers are not.
        """
        q = q.copy()
        rev = self._revolute
        q[rev] = self._lower[rev] + np.mod(q[rev] - self._lower[rev], 2.0 * np.pi)
        return q

    # ------------------------------------------------------------------ velocity and task maps
    def state(self, q_ind: np.ndarray, v_ind: np.ndarray) -> ChainState:
        """Close the loops and compute S, Sdot v_ind, the tool pose, J and Jdot v_ind.

        Args:
            q_ind: independent coordinates, shape (n_ind,).
            v_ind: independent velocities, shape (n_ind,).
        """
        model, data = self.model, self.data
        q = self.close(q_ind)
        nv, pas, ind = model.nv, self.idx_pas, self.idx_ind
        S = np.zeros((nv, self.n_ind))
        S[ind, np.arange(self.n_ind)] = 1.0
        if len(pas):
            jp_inv = _inv(self._jacobian_c[:, pas])
            S[pas] = -jp_inv @ self._jacobian_c[:, ind]
        # tool Jacobian at q (joint Jacobians already computed by close())
        jac_local = pin.getFrameJacobian(model, data, self.tool_frame, LOCAL)
        rotation = data.oMf[self.tool_frame].rotation.copy()
        position = data.oMf[self.tool_frame].translation.copy()
        jac_task = np.vstack(((rotation @ jac_local[:3])[:2], jac_local[3:])) @ S
        # drift: a = S a_ind + drift with J_c a + Jdot_c v = 0
        v = S @ v_ind
        pin.forwardKinematics(model, data, q, v, np.zeros(nv))
        drift = np.zeros(nv)
        if len(pas):
            jdot_v = np.empty(self.n_constraints)
            row = 0
            for loop in self.loops:
                loop.constraint.calc(model, data, loop.data)
                r = loop.rows.shape[1]
                jdot_v[row : row + r] = loop.rows.T @ loop.data.constraint_acceleration_error
                row += r
            drift[pas] = -jp_inv @ jdot_v
        pin.forwardKinematics(model, data, q, v, drift)
        acc_local = pin.getFrameAcceleration(model, data, self.tool_frame, LOCAL)
        vel_local = pin.getFrameVelocity(model, data, self.tool_frame, LOCAL)
        # classical acceleration of the tool point, in world: R (a_lin + w x v_lin)
        acc_point_world = rotation @ (acc_local.linear + _cross(vel_local.angular, vel_local.linear))
        jac_dot_v = np.concatenate((acc_point_world[:2], acc_local.angular))
        arrays = [q, v, S, drift, jac_task, jac_dot_v, position, rotation]
        for array in arrays:
            array.setflags(write=False)
        return ChainState(*arrays)
