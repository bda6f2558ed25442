"""Closed-chain kinematics: loop closure, constraint Jacobians, the velocity map S, task Jacobian.

Notation (all arrays float64):
    q, v, a     configuration, velocity, acceleration of the whole URDF tree, Pinocchio order:
                q shape (nq,), v and a shape (nv,). On a configuration space that is not a
                vector (nq != nv: continuous joints' (cos, sin), spherical joints' quaternions),
                q moves by ``pinocchio.integrate`` (Newton steps, predictors) and every map
                below acts on the tangent space (v); with nq == nv, q + dq as before.
    q_ind ...   the independent coordinates, in the sidecar's order, shape (n_ind,): one per
                one-dof joint, a continuous joint's angle unwrapped (not its (cos, sin)).
    r, J        all rows of all loops: residual (n_rows,) and its Jacobian (n_rows, nv), loop after
                loop (3 rows [m] per point loop; 6 [m; rad] per frame loop: log6 of the relative
                placement, see haptic_pin.model.FrameLoop).
    J_c         constraint Jacobian of the loops' independent rows, rows^T J, shape (n_c, nv):
                J_c v = 0 (rows from haptic_pin.model.constraint_rows; mobility nv - n_c).
    S           velocity map, v = S v_ind, shape (nv, n_ind), with J_c S = 0.
    drift       Sdot v_ind, shape (nv,): the accelerations a = S a_ind + Sdot v_ind satisfy
                J_c a + Jdot_c v = 0.
    J           task Jacobian, shape (n_task, n_ind): v_task = J v_ind with v_task the rows of
                the task (:class:`haptic_pin.taskspace.TaskSpace`), P [pdot; omega]: the tool
                point's velocity in WORLD [m/s] along the translation rows and the tool's angular
                velocity in the tool frame (LOCAL) [rad/s] about the rotation rows. For the
                paper's device, [xdot, ydot, omega_x', omega_y', omega_z'], shape (5, n_ind).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .assembly import check_independent, neg_inv_det
from .chain_along import StatesAlong
from .chain_dynamics import ReferenceDynamics
from .chain_pose import PoseSolver
from .exceptions import AssemblyModeError, LoopClosureError, ModelError
from .loop_constraints import FrameLoop, PointLoop, constraint_rows
from .model import joint_kinds
from .rotations import euler_zyx, rotation_zyx
from .states import ChainState, ChainStates, JointState
from .taskspace import PAPER_TASK, TaskSpace

__all__ = ["ChainState", "ChainStates", "ClosedChain", "JointState", "euler_zyx", "rotation_zyx"]

LOCAL = pin.ReferenceFrame.LOCAL
LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class ClosedChain(StatesAlong, PoseSolver, ReferenceDynamics):
    """Loop closure and velocity/acceleration maps of a tree with point and frame loops.

    The passive coordinates are solved by Newton's method on the loops' residual, warm-started
    from the last solution. The assembly mode is fixed at construction by ``passive_seed`` (the
    sign of det of the passive constraint Jacobian) and kept: a solution in the other mode is
    rejected.

    Args:
        model: the Pinocchio model of the tree.
        loops: the point and frame loops (from :func:`haptic_pin.model.build_loops`).
        independent_joints: names of the independent joints.
        tool_frame: frame id of the task frame.
        passive_seed: initial values of passive joints {name: value}, choosing the assembly mode.
        tolerance: loop residual accepted [m, rad].
        max_iterations: Newton iterations before giving up.
        task: the task rows of J (default: the paper's five, :data:`~haptic_pin.taskspace.PAPER_TASK`).

    Raises:
        MobilityError: the independent joints are not as many as the mobility (nv minus the
            independent constraint rows), or the loops cannot solve the other joints from them.
    """

    def __init__(
        self,
        model: pin.Model,
        loops: list[PointLoop | FrameLoop],
        independent_joints: tuple[str, ...],
        tool_frame: int,
        passive_seed: dict[str, float] | None = None,
        tolerance: float = 1e-14,
        max_iterations: int = 30,
        *,
        task: TaskSpace | None = None,
    ):
        self.task = task or PAPER_TASK
        self.model = model
        self.data = model.createData()
        self.loops = loops
        self.tool_frame = tool_frame
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.idx_ind = np.array([model.joints[model.getJointId(n)].idx_v for n in independent_joints], dtype=int)
        """Velocity indices of the independent joints, shape (n_ind,) (their q indices too when nq == nv)."""
        if len(set(self.idx_ind)) != len(self.idx_ind):
            raise ModelError("independent joints are listed twice")
        self.is_vector_space = model.nq == model.nv
        """True when every joint's configuration is a vector (q + dq; no continuous, spherical,
        free-flyer or planar joint): the reference's per-tick paths are then those of one-dof trees."""
        kinds = joint_kinds(model)
        for name in independent_joints:
            kind, nq, nv = kinds[model.getJointId(name) - 1][1:]
            if nv != 1:
                raise ModelError(f"independent joint '{name}' is a {kind} joint (nv {nv}): one degree of freedom only")
        self.idx_ind_q = np.array([model.joints[model.getJointId(n)].idx_q for n in independent_joints], dtype=int)
        """Configuration index of each independent joint's coordinate (of its cos for a continuous
        joint), shape (n_ind,)."""
        self._ind_circle = np.array([model.joints[model.getJointId(n)].nq == 2 for n in independent_joints], dtype=bool)
        self.joint_of_dof = tuple(
            name for jid, (name, _, _, nv) in enumerate(kinds, start=1) for _ in range(nv)
        )
        """The joint name of each velocity coordinate, shape (nv,)."""
        self.idx_pas = np.array([i for i in range(model.nv) if i not in set(self.idx_ind)], dtype=int)
        self.rows, samples = constraint_rows(model, loops)
        self.n_rows, self.n_constraints = self.rows.shape
        self.mobility = model.nv - self.n_constraints
        """Degrees of freedom of the closed mechanism: nv minus the independent constraint rows."""
        check_independent(self, independent_joints, samples)
        self.n_ind = len(self.idx_ind)
        self._q_warm = pin.neutral(model)
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        has_limits = np.isfinite(lower) & np.isfinite(upper) & (upper > lower)
        # (the coordinates of joints whose configuration is not a vector keep the neutral: the
        # "limits" of a quaternion or of (cos, sin) are not a range)
        vector_joint = np.zeros(model.nq, dtype=bool)
        self._revolute = np.zeros(model.nq, dtype=bool)  # q entries wrapped by wrap(): bounded revolute joints
        for jid, (_, kind, nq, nv) in enumerate(kinds, start=1):
            iq = model.joints[jid].idx_q
            vector_joint[iq : iq + nq] = nq == nv
            self._revolute[iq] = kind == "revolute"
        has_limits &= vector_joint
        self._q_warm[has_limits] = 0.5 * (lower[has_limits] + upper[has_limits])
        self._lower = np.where(has_limits, lower, -np.pi)
        for name, value in (passive_seed or {}).items():
            joint = model.joints[model.getJointId(name)]
            if joint.nq == 2 and joint.nv == 1:  # a continuous joint: its angle as (cos, sin)
                self._q_warm[joint.idx_q : joint.idx_q + 2] = math.cos(value), math.sin(value)
            else:
                self._q_warm[joint.idx_q] = value
        self._residual = np.zeros(self.n_constraints)
        self._jacobian_c = np.zeros((self.n_constraints, model.nv))
        self._rows_t = np.ascontiguousarray(self.rows.T)
        # the rows kept as indices of the stacked rows when they are coordinate rows (else None)
        selection = np.flatnonzero(self.rows.any(axis=1))
        is_selection = np.array_equal(self.rows, np.eye(self.n_rows)[:, selection])
        self._selection = selection if is_selection else None
        self._full_residual = np.zeros(self.n_rows)
        self._full_jacobian = np.zeros((self.n_rows, model.nv))
        self._full_drift = np.zeros(self.n_rows)
        self._spans = []  # (loop, slice of the stacked rows)
        row = 0
        for loop in loops:
            self._spans.append((loop, slice(row, row + loop.size)))
            row += loop.size
        self._S_template = np.zeros((model.nv, self.n_ind))
        self._S_template[self.idx_ind, np.arange(self.n_ind)] = 1.0
        self._zeros_nv = np.zeros(model.nv)
        self._n_pas = len(self.idx_pas)
        # the passive coordinates' configuration indices when every passive joint is a vector
        # joint (else None: passive steps by pin.integrate)
        passive = [model.joints[jid] for jid in range(1, model.njoints)]
        passive = [(j.idx_q + (i - j.idx_v), j.nq == j.nv) for i in self.idx_pas for j in passive
                   if j.idx_v <= i < j.idx_v + j.nv]
        self._idx_pas_q = np.array([p[0] for p in passive], dtype=int) if all(p[1] for p in passive) else None
        self._q_warm_ind = self.independent_coordinates(self._q_warm, np.zeros(self.n_ind))
        self._s_pas = np.zeros((self._n_pas, self.n_ind))  # dq_pas/dq_ind at the last closure
        self._neg_jp_inv = np.zeros((self._n_pas,) * 2)  # -(dC/dq_pas)^-1 at the last closure
        self._mode_sign = 0.0  # fixed by the first successful closure
        self._q_seed = self._q_warm.copy()
        self._q_home = None  # set by the owner once the home pose is known

    backend = "python"
    """Which implementation computes the closure and the states ("python": this module)."""

    # ------------------------------------------------------------------ independent coordinates
    def independent_coordinates(self, q: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """q_ind of a full configuration q (nq,), shape (n_ind,) (a new array): each independent
        joint's coordinate, a continuous joint's angle atan2(sin, cos) unwrapped to the turn
        nearest ``reference`` (n_ind,) (default: the last closure's q_ind)."""
        q_ind = q[self.idx_ind_q]  # (a copy: fancy indexing)
        if self.is_vector_space or not self._ind_circle.any():
            return q_ind
        reference = self._q_warm_ind if reference is None else reference
        for i in np.flatnonzero(self._ind_circle):
            iq = self.idx_ind_q[i]
            angle = math.atan2(q[iq + 1], q[iq])
            q_ind[i] = angle + 2.0 * math.pi * round((reference[i] - angle) / (2.0 * math.pi))
        return q_ind

    def _set_independent(self, q: np.ndarray, q_ind: np.ndarray) -> None:
        """Write q_ind into q (in place): a continuous joint's angle as (cos, sin)."""
        if self.is_vector_space:
            q[self.idx_ind] = q_ind
            return
        q[self.idx_ind_q] = q_ind
        for i in np.flatnonzero(self._ind_circle):
            iq = self.idx_ind_q[i]
            q[iq], q[iq + 1] = math.cos(q_ind[i]), math.sin(q_ind[i])

    def move_passive(self, q: np.ndarray, dq_pas: np.ndarray) -> np.ndarray:
        """q moved by dq_pas (n_pas,) along the passive coordinates: q[pas] += dq_pas in place on
        a vector space, else ``integrate(q, dv)`` with dv zero on the independent coordinates (a
        new array). Returns q."""
        if self.is_vector_space:
            q[self.idx_pas] += dq_pas
            return q
        if self._idx_pas_q is not None:  # every passive joint a vector joint: integrate is this addition
            q[self._idx_pas_q] += dq_pas
            return q
        dv = np.zeros(self.model.nv)
        dv[self.idx_pas] = dq_pas
        return pin.integrate(self.model, q, dv)

    # ------------------------------------------------------------------ warm start
    def warm_start(self) -> tuple[np.ndarray, np.ndarray]:
        """The last closed configuration q, shape (nq,), and dq_pas/dq_ind there, shape
        (n_pas, n_ind): the start of the next closure, moved to first order along the loop."""
        return self._q_warm.copy(), self._s_pas.copy()

    def set_home(self, q: np.ndarray) -> None:
        """The closed home configuration q, shape (nq,): the second start of a closure that fails."""
        self._q_home = np.array(q, dtype=np.float64)

    def warm_state(self) -> tuple:
        """Everything a closure starts from (warm start, its S_pas and -(J_c,pas)^-1, the assembly
        mode, home), for :meth:`set_warm_state` (pickling)."""
        home = None if self._q_home is None else self._q_home.copy()
        return self._q_warm.copy(), self._s_pas.copy(), self._neg_jp_inv.copy(), float(self._mode_sign), home

    def set_warm_state(self, warm: tuple) -> None:
        """Restore what :meth:`warm_state` returned."""
        q, s_pas, neg_inv, mode, home = warm
        self._q_warm = np.array(q, dtype=np.float64)
        self._q_warm_ind = self.independent_coordinates(self._q_warm)
        self._s_pas = np.array(s_pas, dtype=np.float64).reshape(self._n_pas, self.n_ind)
        self._neg_jp_inv = np.array(neg_inv, dtype=np.float64).reshape(self._n_pas, self._n_pas)
        self._mode_sign = float(mode)
        self._q_home = None if home is None else np.array(home, dtype=np.float64)

    @property
    def home_configuration(self) -> np.ndarray | None:
        """The closed home configuration, shape (nq,) (None until the owner sets it)."""
        return self._q_home

    # ------------------------------------------------------------------ loop closure
    def _update_constraints(self, q: np.ndarray) -> None:
        """Fill the residual (n_c,) [m, rad] and J_c (n_c, nv) at q, the rows kept of the stacked
        r and J (also left in ``_full_residual``, ``_full_jacobian``), and leave oMi and the joint
        Jacobians of q in self.data."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        full_r, full_j = self._full_residual, self._full_jacobian
        for loop, span in self._spans:
            loop.residual_jacobian(model, data, full_r[span], full_j[span])
        # fresh arrays: callers may keep them
        if self._selection is not None:
            self._residual, self._jacobian_c = full_r[self._selection], full_j[self._selection]
        else:
            self._residual, self._jacobian_c = self._rows_t @ full_r, self._rows_t @ full_j

    def dropped_residual(self, q: np.ndarray) -> float:
        """Norm of the part of the stacked residual r at q along the rows dropped as constant
        [m, rad]: zero when the loops' frames can coincide at all (e.g. a planar loop's two
        points in one plane)."""
        self._update_constraints(np.asarray(q, dtype=np.float64))
        full = self._full_residual
        return float(np.linalg.norm(full - self.rows @ (self._rows_t @ full)))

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

        Newton's method from ``q_guess``, by default from the last solution moved to first order
        along the loop, q_pas += S_pas (q_ind - q_ind_last) (a warm start with a predictor step:
        for the moves of a 1 kHz control tick one Newton step then reaches the tolerance); if
        that fails to converge (a far jump), once more from the home configuration and from the
        seed.

        Args:
            q_ind: independent coordinates, shape (n_ind,) (validated by the caller).
            q_guess: full configuration to start from, shape (nq,).

        Returns:
            q: full configuration, shape (nq,), with the loops closed to ``tolerance`` (a new
            array). Leaves the joint placements, joint Jacobians and J_c of q in the caches.

        Raises:
            LoopClosureError: no convergence (out of reach, singular); AssemblyModeError (a
                LoopClosureError): the loop closed in the other assembly mode.
        """
        if q_guess is None:
            first = self._q_warm.copy()
            if self._n_pas:
                first = self.move_passive(first, self._s_pas @ (q_ind - self._q_warm_ind))
        else:
            first = q_guess
        error = None
        for start in (first, self._q_home, self._q_seed):
            if start is None:
                continue
            try:
                q = self._newton(q_ind, start)
                break
            except LoopClosureError as exc:
                error = error or exc
                if isinstance(exc, AssemblyModeError) and start is first and q_guess is not None:
                    raise
        else:
            raise error
        return self._accept_warm(q, q_ind)

    def adopt(self, q: np.ndarray) -> None:
        """Take q, at which the constraints were just evaluated and close, as the last closure:
        check its assembly mode and keep it as the warm start (used by inverse kinematics).

        Raises:
            LoopClosureError: q is singular or in the other assembly mode.
        """
        if self.n_constraints:
            residual = self._residual
            neg_inv, det = neg_inv_det(self._jacobian_c, self.idx_pas)
            self._accept(neg_inv, det, math.sqrt(residual @ residual), 0)
        self._accept_warm(q.copy())

    def _accept_warm(self, q: np.ndarray, q_ind: np.ndarray | None = None) -> np.ndarray:
        """Keep q as the next warm start, with dq_pas/dq_ind there for the predictor (q_ind: the
        independent coordinates q was closed at, for the unwrapped angles of continuous joints)."""
        self._q_warm = q.copy()
        if self.is_vector_space or q_ind is None:
            self._q_warm_ind = self.independent_coordinates(q)
        else:
            self._q_warm_ind = np.array(q_ind, dtype=np.float64)
        if self._n_pas:
            self._s_pas = self._neg_jp_inv @ self._jacobian_c.take(self.idx_ind, axis=1)
        return q

    def _newton(self, q_ind: np.ndarray, start: np.ndarray, check: bool = True) -> np.ndarray:
        """Newton iterations on the passive coordinates from ``start`` (steps clipped to 0.5 rad):
        the one loop-closure solver of :meth:`close` and :meth:`states`. With ``check`` False the
        converged closure is not checked for singularity and assembly mode (the caller does it)."""
        q = start.copy()
        self._set_independent(q, q_ind)
        if self.n_constraints == 0:
            self._update_constraints(q)
            return q
        pas = self.idx_pas
        norm, neg_inv, det = math.inf, None, 0.0
        for iteration in range(self.max_iterations + 1):
            self._update_constraints(q)
            residual = self._residual
            norm = math.sqrt(residual @ residual)
            neg_inv, det = neg_inv_det(self._jacobian_c, pas)
            if norm < self.tolerance:
                break
            if iteration == self.max_iterations or not math.isfinite(norm):
                raise LoopClosureError("the loop cannot close: out of reach or singular", norm, iteration)
            if neg_inv is None:
                raise LoopClosureError("singular loop-closure Jacobian", norm, iteration)
            step = neg_inv @ residual
            largest = math.sqrt(step @ step)
            q = self.move_passive(q, step if largest < 0.5 else step * (0.5 / largest))
        if check:
            self._accept(neg_inv, det, norm, iteration)
        return q

    def _accept(self, neg_inv: np.ndarray | None, det: float, norm: float, iteration: int) -> None:
        """Check a converged closure for singularity and assembly mode; keep -(dC/dq_pas)^-1."""
        if neg_inv is None or abs(det) < 1e-12:
            raise LoopClosureError("the loop closes at a singular configuration", norm, iteration)
        if self._mode_sign == 0.0:
            self._mode_sign = math.copysign(1.0, det)
        elif math.copysign(1.0, det) != self._mode_sign:
            raise AssemblyModeError("the loop closed in the other assembly mode", norm, iteration)
        self._neg_jp_inv = neg_inv

    def wrap(self, q: np.ndarray) -> np.ndarray:
        """Shift bounded revolute coordinates by multiples of 2 pi into [lower, lower + 2 pi) (a
        copy; q (nq,); continuous joints' (cos, sin) need none).

        Newton steps on a full turn's worth of angle can leave a revolute joint a few turns away
        from its range; the pose is the same, the numbers are not.
        """
        q = q.copy()
        rev = self._revolute
        offset = q[rev] - self._lower[rev]
        if offset.min() < 0.0 or offset.max() >= 2.0 * np.pi:  # (usually nothing to do)
            q[rev] = self._lower[rev] + np.mod(offset, 2.0 * np.pi)
        return q

    # ------------------------------------------------------------------ velocity and task maps
    def _velocity_pass(self, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """Jdot_c v (n_c,) at a closed configuration q and a velocity v = S v_ind (both (nv,)),
        from one ``forwardKinematics`` with zero acceleration, which it leaves in ``self.data``
        (None without loops)."""
        model, data = self.model, self.data
        # accelerations with a = 0: then J_c a + Jdot_c v = Jdot_c v, which the drift cancels
        pin.forwardKinematics(model, data, q, v, self._zeros_nv)
        if not self._n_pas:
            return None
        full = self._full_drift
        for loop, span in self._spans:
            loop.drift(model, data, full[span])
        return full[self._selection] if self._selection is not None else self._rows_t @ full

    def _tool_jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame's Jacobians over the tree at the configuration just closed, in
        LOCAL_WORLD_ALIGNED and in LOCAL, shape (6, nv) each (linear rows first)."""
        model, data, frame = self.model, self.data, self.tool_frame
        return pin.getFrameJacobian(model, data, frame, LOCAL_WORLD_ALIGNED), pin.getFrameJacobian(
            model, data, frame, LOCAL
        )

    def joint_state(self, q_ind: np.ndarray, v_ind: np.ndarray) -> JointState:
        """Close the loops and compute S and Sdot v_ind: what joint-space dynamics needs.

        Leaves ``self.data`` with the kinematics of (q, v, a = 0) (see :meth:`state`).

        Args:
            q_ind: independent coordinates, shape (n_ind,).
            v_ind: independent velocities, shape (n_ind,).
        """
        q = self.close(q_ind)
        S = self._S_template.copy()
        if self._n_pas:
            S[self.idx_pas] = self._s_pas
        v = S @ v_ind
        jdot_v = self._velocity_pass(q, v)
        drift = np.zeros(self.model.nv)
        if self._n_pas:
            drift[self.idx_pas] = self._neg_jp_inv @ jdot_v
        return JointState(q, v, S, drift)

    def state(self, q_ind: np.ndarray, v_ind: np.ndarray, jacobian_dot_v: bool = True) -> ChainState:
        """Close the loops and compute S, Sdot v_ind, the tool pose, J and Jdot v_ind.

        One loop closure, one ``forwardKinematics`` (velocities, zero acceleration) and the
        frame quantities read from it; the terms linear in the acceleration are added as
        Jacobian products instead of a second kinematics pass.

        Args:
            q_ind: independent coordinates, shape (n_ind,).
            v_ind: independent velocities, shape (n_ind,).
            jacobian_dot_v: False leaves ``jacobian_dot_v`` None (a computed-torque law written
                with RNEA does not need it).
        """
        model, data, frame = self.model, self.data, self.tool_frame
        q, v, S, drift = self.joint_state(q_ind, v_ind)
        # the tool's task Jacobian over the tree: [xdot, ydot] in world, angular velocity in
        # LOCAL (the joint Jacobians were computed at q by close())
        jac_world, jac_local = self._tool_jacobians()
        task = self.task
        jac_tree = task.rows_of(np.concatenate((jac_world[:3], jac_local[3:])))
        # tool acceleration at a = drift: classical point acceleration in world (it carries the
        # w x v term), angular acceleration in LOCAL; both affine in a, slope jac_tree
        jac_dot_v = None
        if jacobian_dot_v:
            acc_point = pin.getFrameClassicalAcceleration(model, data, frame, LOCAL_WORLD_ALIGNED).linear
            acc_angular = pin.getFrameAcceleration(model, data, frame, LOCAL).angular
            jac_dot_v = task.rows_of(np.concatenate((acc_point, acc_angular))) + jac_tree @ drift
        placement = data.oMf[frame]
        return ChainState(
            q, v, S, drift, jac_tree @ S, jac_dot_v, placement.translation.copy(), placement.rotation.copy()
        )


