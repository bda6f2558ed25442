"""The compiled backend: :class:`KernelChain`, a :class:`~haptic_pin.kinematics.ClosedChain` whose
loop closure, state maps and dynamics run in C++ (``haptic_pin._kernel``, Pinocchio's C++ API).

Structure as MuJoCo's ``rollout``: the Python methods here check nothing the public API has not
checked already (the :class:`~haptic_pin.mechanism.Mechanism` methods validate shapes and
finiteness), allocate the output arrays (C-contiguous float64) and make one compiled call that
fills them. The compiled code checks array sizes only (so that it cannot crash) and reports a loop
that cannot close with a status code; this module raises it as the same
:class:`~haptic_pin.exceptions.LoopClosureError` (reason, residual, iterations) as the Python
backend. A C++ exception never reaches the user as a bare ``RuntimeError``.

The kernel builds its own Pinocchio model from the URDF text (or, for a tree that is not the
URDF's, e.g. with joints replaced, joint by joint and frame by frame from the Python model), with
the inertias, armature and gravity copied from the Python ``pinocchio.Model``
(:meth:`KernelChain.sync`): the two models are
the same as long as the Python one is not edited in place afterwards (``Mechanism.clone`` and
``Mechanism.with_mass_scale`` re-sync; after editing ``mech.model`` by hand call
``mech.sync_backend()``).

Threads: a KernelChain holds its own Pinocchio data and warm start, which every call updates; the
GIL is held during each compiled call, so concurrent calls do not crash, but their results then
depend on the interleaving of the warm starts. Do not share one between threads: give each
thread its own :meth:`~haptic_pin.mechanism.Mechanism.clone`.
"""

from __future__ import annotations

import numpy as np
import pinocchio  # noqa: F401  (loads the Pinocchio libraries the kernel links, when not beside it)

from .exceptions import AssemblyModeError, LoopClosureError, ModelError
from .kernel_types import IMPORT_ERROR as _IMPORT_ERROR
from .kernel_types import compiled as _kernel
from .kinematics import ChainState, ChainStates, ClosedChain, JointState

__all__ = ["KernelChain", "available"]

_EMPTY = np.empty(0)


def available() -> bool:
    """True when the compiled kernel was built and imports."""
    return _kernel is not None


class KernelChain(ClosedChain):
    """:class:`ClosedChain` with the closure, :meth:`state`, :meth:`states`, :meth:`joint_state`
    and the dynamics in C++. Same arguments as :class:`ClosedChain`, plus:

    Args:
        urdf_xml: the URDF text of the tree that ``model`` was parsed from; None: ``model`` is
            not a URDF's parse (joints replaced), the kernel builds it from its joints and frames.

    The residual, J_c and the inverse kinematics' Newton stay in Python (they are not on a
    per-tick path). Not to be shared between threads (see the module docstring).

    Raises:
        ModelError: the compiled kernel is not available, or rejects the model.
    """

    backend = "kernel"

    def __init__(
        self,
        model,
        loops,
        independent_joints,
        tool_frame,
        passive_seed=None,
        tolerance=1e-14,
        max_iterations=30,
        urdf_xml: str | None = "",
        *,
        task=None,
    ):
        if _kernel is None:
            raise ModelError(
                f"the compiled kernel haptic_pin._kernel is not available ({_IMPORT_ERROR}): "
                "reinstall haptic-pin with a C++ compiler, or use backend='python'"
            )
        super().__init__(model, loops, independent_joints, tool_frame, passive_seed, tolerance, max_iterations,
                         task=task)
        self._urdf_xml = urdf_xml
        self._kernel = None
        self.sync()

    # ------------------------------------------------------------------ the compiled object
    def sync(self) -> None:
        """(Re)build the compiled chain from the URDF text and the Python model's current
        inertias, armature and gravity, keeping the warm start and the assembly mode."""
        model = self.model
        inertias = np.array(
            [
                np.concatenate(([model.inertias[i].mass], model.inertias[i].lever, model.inertias[i].inertia.ravel()))
                for i in range(1, model.njoints)
            ]
        ).reshape(model.njoints - 1, 13)
        loops = []
        for loop in self.loops:  # kind 0: a point loop, 1: a frame loop, 2: a hinge loop
            joint1, placement1, joint2, placement2 = loop.sides
            loops.append(
                (
                    {3: 0, 6: 1, 5: 2}[loop.size],
                    int(joint1),
                    np.ascontiguousarray(placement1.homogeneous),
                    int(joint2),
                    np.ascontiguousarray(placement2.homogeneous),
                    np.ascontiguousarray(getattr(loop, "basis", np.eye(3)), dtype=np.float64),
                )
            )
        joints, frames = ([], []) if self._urdf_xml else _model_tables(model)
        warm = None if self._kernel is None else self._kernel.get_warm()
        try:
            kernel = _kernel.Chain(
                self._urdf_xml or "",
                joints,
                frames,
                np.ascontiguousarray(model.gravity.vector, dtype=np.float64),
                np.ascontiguousarray(model.armature, dtype=np.float64),
                np.ascontiguousarray(inertias),
                loops,
                np.ascontiguousarray(self.rows, dtype=np.float64).reshape(self.n_rows, self.n_constraints),
                [int(i) for i in self.idx_ind],
                int(self.tool_frame),
                np.ascontiguousarray(self.task.selection, dtype=np.float64),
                np.ascontiguousarray(self._q_warm, dtype=np.float64),
                float(self.tolerance),
                int(self.max_iterations),
            )
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"the compiled kernel rejects the model: {exc}") from None
        if kernel.nv != model.nv or kernel.njoints != model.njoints or kernel.n_constraints != self.n_constraints:
            raise ModelError("the compiled kernel parsed a different model from the URDF text")
        self._kernel = kernel
        if warm is not None:
            self._set_warm(warm)
        elif self._q_home is not None:
            kernel.set_home(np.ascontiguousarray(self._q_home))

    def _set_warm(self, warm) -> None:
        q, s_pas, neg_inv, mode, has_home, home = warm
        self._kernel.set_warm(
            np.asarray(q, dtype=np.float64),
            np.asarray(s_pas, dtype=np.float64),
            np.asarray(neg_inv, dtype=np.float64),
            float(mode),
            bool(has_home),
            np.asarray(home, dtype=np.float64),
        )

    def warm_state(self) -> tuple:
        q, s_pas, neg_inv, mode, has_home, home = self._kernel.get_warm()
        n_pas = self._n_pas
        return (
            np.array(q),
            np.array(s_pas).reshape(n_pas, self.n_ind),
            np.array(neg_inv).reshape(n_pas, n_pas),
            float(mode),
            np.array(home) if has_home else None,
        )

    def set_warm_state(self, warm: tuple) -> None:
        q, s_pas, neg_inv, mode, home = warm
        self._q_home = None if home is None else np.array(home, dtype=np.float64)
        self._set_warm(
            (
                q,
                np.ravel(s_pas),
                np.ravel(neg_inv),
                mode,
                home is not None,
                np.zeros(self.model.nq) if home is None else home,
            )
        )

    def __getstate__(self):
        raise TypeError("a KernelChain is pickled with its Mechanism (Mechanism.__reduce__)")

    @property
    def compiled(self):
        """The compiled chain of the moment (``haptic_pin._kernel.Chain``; the compiled loop
        holds it: :meth:`~haptic_pin.mechanism.Mechanism.sync_backend` makes a new one)."""
        return self._kernel

    def failure(self) -> LoopClosureError:
        """The exception of the compiled chain's last failed closure."""
        return self._failure()

    def _failure(self) -> LoopClosureError:
        reason, residual, iterations, kind = self._kernel.failure()
        return (AssemblyModeError if kind == 1 else LoopClosureError)(reason, residual, iterations)

    # ------------------------------------------------------------------ warm start
    def independent_coordinates(self, q: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        if reference is None and not self.is_vector_space:
            reference = np.array(self._kernel.warm_ind())  # (the compiled closure keeps the last q_ind)
        return super().independent_coordinates(q, reference)

    def warm_start(self) -> tuple[np.ndarray, np.ndarray]:
        q, s_pas = np.empty(self.model.nq), np.empty((self._n_pas, self.n_ind))
        self._kernel.warm_start(q, s_pas)
        return q, s_pas

    def set_home(self, q: np.ndarray) -> None:
        self._q_home = np.array(q, dtype=np.float64)
        self._kernel.set_home(self._q_home)

    @property
    def mode_sign(self) -> float:
        return float(self._kernel.get_warm()[3])

    # ------------------------------------------------------------------ closure and states
    def close(self, q_ind: np.ndarray, q_guess: np.ndarray | None = None) -> np.ndarray:
        q = np.empty(self.model.nq)
        if q_guess is None:
            status = self._kernel.close(q_ind, q)
        else:
            status = self._kernel.close_guess(q_ind, np.ascontiguousarray(q_guess, dtype=np.float64), q)
        if status:
            raise self._failure()
        return q

    def adopt(self, q: np.ndarray) -> None:
        if self._kernel.adopt(np.ascontiguousarray(q, dtype=np.float64)):
            raise self._failure()

    def solve_pose(self, x_task, target_rotation, q_start, tolerance, max_iterations) -> np.ndarray:
        """``Mechanism._solve_pose`` in C++: Newton on [loop residual; the task rows of
        [p - p_target; log3(R_target^T R)]] over the whole q from q_start; the result wrapped (a new array).

        Raises:
            LoopClosureError: no convergence ("pose ... is out of reach").
        """
        q = np.empty(self.model.nq)
        status = self._kernel.solve_pose(
            np.ascontiguousarray(self.task.pose_targets(x_task), dtype=np.float64),
            np.ascontiguousarray(target_rotation, dtype=np.float64),
            np.ascontiguousarray(q_start, dtype=np.float64),
            float(tolerance),
            int(max_iterations),
            q,
        )
        if status:
            _, residual, iterations, _ = self._kernel.failure()
            raise LoopClosureError(f"pose {np.round(x_task, 4).tolist()} is out of reach", residual, iterations)
        return self.wrap(q)

    def ik_along(self, poses, lower, upper, tolerance, max_iterations) -> tuple[np.ndarray, np.ndarray, int]:
        """The inverse kinematics along a session in C++ (see
        ``Mechanism.closed_inverse_kinematics_along``): (q_ind (N, n_ind), q (N, nq), samples done)."""
        task = self.task
        poses = np.ascontiguousarray(poses, dtype=np.float64)
        n = len(poses)
        targets = poses.copy()
        targets[:, task.rotation] = 0.0
        angles = np.zeros((n, 3))
        angles[:, task.rotation_axes] = poses[:, task.rotation]
        q_ind, q = np.empty((n, self.n_ind)), np.empty((n, self.model.nq))
        done = self._kernel.ik_along(
            targets,
            angles,
            np.ascontiguousarray(lower, dtype=np.float64),
            np.ascontiguousarray(upper, dtype=np.float64),
            np.ascontiguousarray(self._lower, dtype=np.float64),
            np.ascontiguousarray(self._revolute, dtype=bool),
            float(tolerance),
            int(max_iterations),
            q_ind,
            q,
        )
        return q_ind, q, int(done)

    def joint_state(self, q_ind: np.ndarray, v_ind: np.ndarray) -> JointState:
        nv = self.model.nv
        q, v, S, drift = np.empty(self.model.nq), np.empty(nv), np.empty((nv, self.n_ind)), np.empty(nv)
        e = _EMPTY
        if self._kernel.state(q_ind, v_ind, q, v, S, drift, e, e, e, e, False, False):
            raise self._failure()
        return JointState(q, v, S, drift)

    def state(self, q_ind: np.ndarray, v_ind: np.ndarray, jacobian_dot_v: bool = True) -> ChainState:
        nv, n = self.model.nv, self.n_ind
        q, v, S, drift = np.empty(self.model.nq), np.empty(nv), np.empty((nv, n)), np.empty(nv)
        n_task = self.task.n
        jac, pos, rot = np.empty((n_task, n)), np.empty(3), np.empty((3, 3))
        jdv = np.empty(n_task) if jacobian_dot_v else _EMPTY
        if self._kernel.state(q_ind, v_ind, q, v, S, drift, jac, jdv, pos, rot, True, jacobian_dot_v):
            raise self._failure()
        return ChainState(q, v, S, drift, jac, jdv if jacobian_dot_v else None, pos, rot)

    def states(self, q_ind, v_ind, q_guess=None, progress=None) -> ChainStates:
        q_ind = np.ascontiguousarray(q_ind, dtype=np.float64)
        v_ind = np.ascontiguousarray(v_ind, dtype=np.float64)
        n, nv, n_ind = len(q_ind), self.model.nv, self.n_ind
        if q_ind.shape != (n, n_ind) or v_ind.shape != (n, n_ind):
            raise ValueError(f"q_ind and v_ind must have shape (N, {n_ind})")
        out = (
            np.empty((n, self.model.nq)),
            np.empty((n, nv)),
            np.empty((n, nv, n_ind)),
            np.empty((n, nv)),
            np.empty((n, self.task.n, n_ind)),
            np.empty((n, 3)),
            np.empty((n, 3, 3)),
        )
        guess = _EMPTY if q_guess is None else np.ascontiguousarray(q_guess, dtype=np.float64)
        if self._kernel.states(q_ind, v_ind, guess, q_guess is not None, *out):
            raise self._failure()
        if progress is not None:
            progress(n // 2)
            progress(n - n // 2)
        return ChainStates(*out)

    # ------------------------------------------------------------------ dynamics at a state
    def mass_and_bias(self, state) -> tuple[np.ndarray, np.ndarray]:
        """M_ind (n_ind, n_ind) and h_ind (n_ind,) at a state of this chain (see
        :func:`haptic_pin.dynamics.mass_and_bias`)."""
        M_ind, h_ind = np.empty((self.n_ind, self.n_ind)), np.empty(self.n_ind)
        self._kernel.mass_and_bias(state.q, state.v, state.S, state.drift, M_ind, h_ind)
        return M_ind, h_ind

    def gravity_terms(self, state) -> np.ndarray:
        """g_ind = S^T g(q) [N m], shape (n_ind,)."""
        g = np.empty(self.n_ind)
        self._kernel.gravity(state.q, state.S, g)
        return g

    def inverse_dynamics(self, state, a_ind: np.ndarray) -> np.ndarray:
        """S^T rnea(q, v, S a_ind + drift) at one state [N m], shape (n_ind,)."""
        tau = np.empty(self.n_ind)
        self._kernel.inverse_dynamics(
            state.q, state.v, state.S, state.drift, np.ascontiguousarray(a_ind, dtype=np.float64), tau, 1
        )
        return tau

    def inverse_dynamics_along(self, states, a_ind: np.ndarray) -> np.ndarray:
        """:meth:`inverse_dynamics` along N states [N m], shape (N, n_ind)."""
        a_ind = np.ascontiguousarray(a_ind, dtype=np.float64)
        n = len(states.q)
        if a_ind.shape != (n, self.n_ind):
            raise ValueError(f"a_ind must have shape ({n}, {self.n_ind}), got {a_ind.shape}")
        tau = np.empty((n, self.n_ind))
        self._kernel.inverse_dynamics(states.q, states.v, states.S, states.drift, a_ind, tau, n)
        return tau

    def task_space_terms(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M_m, V_m, G_m at a state with Jdot v (see :func:`haptic_pin.dynamics.task_space_terms`)."""
        m = self.task.n
        M_m, V_m, G_m = np.empty((m, m)), np.empty(m), np.empty(m)
        status = self._kernel.task_terms(
            state.q, state.v, state.S, state.drift, state.jacobian, state.jacobian_dot_v, M_m, V_m, G_m
        )
        if status:
            raise np.linalg.LinAlgError("the task Jacobian is singular: the tool cannot move in every task direction")
        return M_m, V_m, G_m

    # ------------------------------------------------------------------ one call from the independent state
    # These take the user's arrays unchecked: the kernel reads them in place when they are finite,
    # aligned, C-contiguous, native-byte-order float64 vectors of n_ind, and otherwise (a wrong
    # size, a NaN, a list, None, a strided or unaligned view, ...) they return None, after which
    # the caller runs the full checks (which raise the InputError), makes the arrays such vectors
    # and calls again.
    # The results are new arrays made by the kernel (the caller owns them).
    def inverse_dynamics_ind(self, q_ind, v_ind, a_ind) -> np.ndarray | None:
        """Closure, S, drift and S^T rnea in one call (``Mechanism.inverse_dynamics``): tau_ind
        [N m], shape (n_ind,)."""
        out = self._kernel.inverse_dynamics_ind(q_ind, v_ind, a_ind)
        return self._status(out) if out.__class__ is int else out

    def forward_dynamics_ind(self, q_ind, v_ind, tau_ind) -> np.ndarray | None:
        """Reduced forward dynamics M_ind^-1 (tau_ind - h_ind) in one call: a_ind [rad/s^2],
        shape (n_ind,)."""
        out = self._kernel.forward_dynamics_ind(q_ind, v_ind, tau_ind)
        return self._status(out) if out.__class__ is int else out

    def task_dynamics_ind(self, q_ind, v_ind):
        """(M_m, V_m, G_m, J) in one call (``Mechanism.task_dynamics``), or None: bad input (see
        above) or a mechanism whose n_ind is not its number of task rows (the caller raises)."""
        out = self._kernel.task_dynamics_ind(q_ind, v_ind)
        return self._status(out) if out.__class__ is int else out

    def _status(self, status: int) -> None:
        """Raise for a kernel status (1 closure, 2 singular J, 3 singular M_ind); None for 4 (bad
        input) and 5 (task terms without as many joints as task rows)."""
        if status == 1:
            raise self._failure()
        if status == 2:
            raise np.linalg.LinAlgError("the task Jacobian is singular: the tool cannot move in every task direction")
        if status == 3:
            raise np.linalg.LinAlgError("Singular matrix")
        return None


def _model_tables(model) -> tuple[list, list]:
    """The tree joint by joint (Pinocchio short name, parent, placement 4x4, name, axis) and frame by
    frame (name, parent joint, parent frame, placement 4x4, FrameType), for the kernel's builder."""
    joints = []
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        axis = np.asarray(getattr(joint.extract(), "axis", np.zeros(3)), dtype=np.float64).reshape(3)
        joints.append(
            (
                joint.shortname(),
                int(model.parents[jid]),
                np.ascontiguousarray(model.jointPlacements[jid].homogeneous),
                model.names[jid],
                np.ascontiguousarray(axis),
            )
        )
    frames = [
        (f.name, int(f.parentJoint), int(f.parentFrame), np.ascontiguousarray(f.placement.homogeneous), int(f.type))
        for f in list(model.frames)[1:]
    ]
    return joints, frames
