"""The :class:`Mechanism`: a closed-chain haptic device, from its URDF and loop-closure file.

It ties the pipeline together: model (URDF + sidecar -> Pinocchio model, point constraints) ->
kinematics (loop closure, S, task Jacobian) -> dynamics (M_m, V_m, G_m). All arrays are float64;
``*_ind`` arrays follow :attr:`Mechanism.independent_joints`.

Example:
    >>> from haptic_pin import Mechanism
    >>> mech = Mechanism.default()
    >>> mech.independent_joints
    ('motor_left', 'motor_right', 'wrist_yaw', 'wrist_pitch', 'wrist_roll')
    >>> M_m, V_m, G_m, J = mech.task_dynamics(mech.home, [0.0] * 5)
    >>> M_m.shape
    (5, 5)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from ._kernel_chain import KernelChain
from ._validation import as_vector
from .exceptions import LoopClosureError, LoopError, ModelError
from .kinematics import ChainState, ClosedChain
from .loop_constraints import body_frame_id, build_loops
from .mechanism_dynamics import MechanismDynamics
from .mechanism_ik import MechanismInverseKinematics
from .model import build_model, joint_kinds
from .robot_data import example_robot_urdf
from .rotations import euler_zyx
from .sidecar import Actuator, MechanismSpec, default_spec_path, load_spec
from .taskspace import N_TASK, PAPER_TASK, TASK_AXES, TaskSpace
from .urdf_reader import parse_urdf, read_urdf

__all__ = ["BACKENDS", "Mechanism", "N_TASK", "TASK_AXES"]

BACKENDS = ("kernel", "python")
"""What computes the closure, the states and the dynamics: "kernel", the compiled
``haptic_pin._kernel`` (the default), or "python", the numpy/Pinocchio-bindings reference."""


class Mechanism(MechanismInverseKinematics, MechanismDynamics):
    """A haptic mechanism: a Pinocchio tree plus loop closures, with its kinematics and dynamics.

    Build it with :meth:`default` (the paper's five-dof device) or :meth:`from_urdf`.

    Attributes:
        urdf_path: the URDF file used.
        spec: the sidecar declarations (:class:`haptic_pin.sidecar.MechanismSpec`).
        model: the ``pinocchio.Model`` of the URDF tree (gravity and armature applied).
        loop_links: [(side_a, side_b), ...], one pair of link (or frame) names per loop.
        loop_kinds: ["point", "frame" or "hinge", ...], one per loop.
        joint_kinds: [(name, kind, nq, nv), ...] of every joint of the tree
            (:func:`haptic_pin.model.joint_kinds`: "revolute", "continuous", "spherical", ...).
        mobility: degrees of freedom of the closed mechanism, nv minus the loops' independent
            constraint rows (the rows that constrain nothing are dropped, see
            :func:`haptic_pin.model.constraint_rows`); equal to the number of independent joints.
        independent_joints: names of the independent joints; the order of every *_ind array.
        passive_joints: names of the other joints, solved by loop closure (a multi-dof joint once).
        actuators: one :class:`Actuator` per independent joint (unit drive if not declared).
        tool_frame: name of the task frame.
        task: the task space (:class:`~haptic_pin.taskspace.TaskSpace`): the rows of every task
            vector, their names and full scales (the sidecar's ``[task]``; the paper's five
            directions when it declares none).
        home: q_ind of the home pose [rad]: the workspace centre with the tool axes along the world
            axes, or (no five-dof workspace declared) the middle of the joint ranges.
        backend: "kernel" (compiled) or "python" (see :data:`BACKENDS`); every state and
            dynamics call, and :func:`haptic_pin.dynamics` functions given this mechanism's
            states, use it.

    A Mechanism pickles (its file paths, model parameters and warm start travel; the
    unpickled copy gives identical results). It holds mutable Pinocchio data and warm starts:
    do not share one between threads, give each its own :meth:`clone`.
    """

    def __init__(self, urdf_path: str | Path, spec: MechanismSpec, backend: str = "kernel"):
        if backend not in BACKENDS:
            raise ModelError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self.backend = backend
        self.urdf_path = str(urdf_path)
        self.spec = spec
        self._assemble(build_model(self.urdf_path, spec), None)

    def _assemble(self, model, home, built=None) -> None:
        """The chain, its backend and every derived table on ``model`` (parsed and checked from
        the files, or a copy of an assembled mechanism's); ``home`` and ``built`` (its closure's
        warm state as built) None find the home pose."""
        spec, backend = self.spec, self.backend
        self.model = model
        self.data = self.model.createData()
        self.task: TaskSpace = spec.task or PAPER_TASK
        self.loop_links = [(loop.link_a, loop.link_b) for loop in spec.loops]
        self.loop_kinds = [loop.kind for loop in spec.loops]
        self.independent_joints = tuple(spec.independent_joints)
        tool = spec.tool_frame or self._last_link()
        self.tool_frame = tool
        self._tool_id = body_frame_id(self.model, tool, spec.path)
        self._tip_id = body_frame_id(self.model, spec.tip_frame, spec.path) if spec.tip_frame else self._tool_id
        chain_args = (
            self.model,
            build_loops(self.model, spec),
            self.independent_joints,
            self._tool_id,
            spec.passive_seed,
        )
        self.joint_kinds = joint_kinds(self.model)
        if backend == "kernel":
            # (a tree with joint replacements is not the URDF's: the kernel builds it from the model)
            urdf_xml = None if spec.joint_replacements else read_urdf(self.urdf_path)
            self.chain = KernelChain(*chain_args, urdf_xml=urdf_xml, task=self.task)
        else:
            self.chain = ClosedChain(*chain_args, task=self.task)
        dof_joint = self.chain.joint_of_dof
        self.passive_joints = tuple(dict.fromkeys(dof_joint[i] for i in self.chain.idx_pas))
        self.actuators = tuple(spec.actuators.get(name, Actuator()) for name in self.independent_joints)
        self.n_ind = len(self.independent_joints)
        lower = self.model.lowerPositionLimit[self.chain.idx_ind_q]
        upper = self.model.upperPositionLimit[self.chain.idx_ind_q]
        unset = (lower >= upper) | self.chain._ind_circle  # (a continuous joint: no limits)
        self.lower_limits = np.where(unset, -np.inf, lower)
        """Lower limits of q_ind [rad or m], shape (n_ind,) (-inf where the URDF sets none)."""
        self.upper_limits = np.where(unset, np.inf, upper)
        """Upper limits of q_ind, shape (n_ind,)."""
        self.mobility = self.chain.mobility
        if built is None:  # (parsed from the files: the home pose found, the closure there)
            self.home = self._find_home()
            self.chain.set_home(self.chain.close(self.home))
            built = self.chain.warm_state()
        else:  # (a copy: the source's home and its closure's state as built, to the last bit)
            self.home = np.array(home, dtype=float)
            self.chain.set_warm_state(built)
        self._built_warm = built
        offset = self.chain.dropped_residual(self.chain.home_configuration) if self.chain.n_rows else 0.0
        if offset > 1e-9:
            raise LoopError(
                f"the loops close only in the directions the mechanism moves: their frames stay {offset:.3g} (m, rad) "
                "apart along the rows dropped as constant (e.g. a planar loop's points in two parallel planes): "
                "check the loops' links or frames",
                spec.path,
            )
        self._check_task_rank()

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls, backend: str = "kernel") -> Mechanism:
        """The paper's five-dof device: five-bar linkage plus spherical wrist (``urdf/``).

        Args:
            backend: "kernel" or "python" (see :data:`BACKENDS`).
        """
        return cls.from_urdf(None, loops=default_spec_path(), backend=backend)

    @classmethod
    def from_config(cls, config) -> Mechanism:
        """The mechanism a configuration's ``[mechanism]`` section names
        (:class:`~haptic_pin.config.MechanismConfig`, or a whole
        :class:`~haptic_pin.config.SimulationConfig`): the built-in device when it names no
        file, else its URDF and loop-closure file, on its backend.

        Raises:
            ModelError: a file is missing or malformed, or names do not match the URDF.
        """
        section = getattr(config, "mechanism", config)
        if section.is_default:
            return cls.default(backend=section.backend)
        return cls.from_urdf(section.urdf, loops=section.loops, backend=section.backend)

    @classmethod
    def from_example_robot_data(
        cls, name: str, loops: str | Path | MechanismSpec | None = None, backend: str = "kernel"
    ) -> Mechanism:
        """Load one of example-robot-data's robots by name (``"double_pendulum"``; see
        :func:`haptic_pin.robot_data.example_robot_urdf`), a plain tree unless ``loops`` is given.

        Raises:
            ModelError: no such robot (the closest names listed), or a file is unusable.
        """
        return cls.from_urdf(example_robot_urdf(name), loops=loops, backend=backend)

    @classmethod
    def from_urdf(
        cls, urdf_path: str | Path | None, loops: str | Path | MechanismSpec | None = None, backend: str = "kernel"
    ) -> Mechanism:
        """Load a mechanism from a URDF and its loop-closure file.

        Args:
            urdf_path: the URDF; None takes the ``urdf`` entry of the loop-closure file
                (relative to that file).
            loops: the loop-closure sidecar (a TOML path, or a Gepetto ``robot.yaml``, see
                :func:`haptic_pin.sidecar.load_gepetto_yaml`) or a :class:`MechanismSpec`; None for
                a plain tree, whose joints are then all independent.
            backend: "kernel" (compiled, the default) or "python" (the reference).

        Raises:
            ModelError: a file is missing or malformed, or names do not match the URDF.
        """
        if loops is None:
            if urdf_path is None:
                raise ModelError("give a URDF or a loop-closure file")
            spec = MechanismSpec(independent_joints=tuple(_joint_names(urdf_path)))
        elif isinstance(loops, MechanismSpec):
            spec = loops
        else:
            spec = load_spec(loops)
        if urdf_path is None:
            if spec.urdf is None:
                raise ModelError("the loop-closure file names no 'urdf' and none was given", spec.path)
            base = Path(spec.path).parent if spec.path else Path.cwd()
            urdf_path = base / spec.urdf
        return cls(urdf_path, spec, backend)

    def clone(self, backend: str | None = None) -> Mechanism:
        """An independent copy: the same model (inertias, armature, gravity as they are now, not as
        in the files) with its own Pinocchio data and warm starts.

        Args:
            backend: the copy's backend (default: this one's).
        """
        return self._copy(self.model.copy(), backend or self.backend)

    def _copy(self, model, backend: str) -> Mechanism:
        """A mechanism of these files on ``model`` (a copy of this one's, perhaps edited): the
        files were parsed and checked when this one was built, so the copy starts from the model
        and this one's home pose, not from the files."""
        other = object.__new__(Mechanism)
        other.backend, other.urdf_path, other.spec = backend, self.urdf_path, self.spec
        other._assemble(model, self.home, self._built_warm)
        return other

    def sync_backend(self) -> None:
        """Copy the model's inertias, armature and gravity into the compiled kernel (needed only
        after editing ``self.model`` in place; :meth:`clone` and :meth:`with_mass_scale` do it)."""
        self.chain.sync()

    def __reduce__(self):
        """Pickle as the files and parameters that rebuild this mechanism, and its warm start."""
        model = self.model
        inertias = [
            (float(model.inertias[i].mass), model.inertias[i].lever.copy(), model.inertias[i].inertia.copy())
            for i in range(1, model.njoints)
        ]
        params = (inertias, model.armature.copy(), model.gravity.vector.copy())
        return _rebuild, (self.urdf_path, self.spec, self.backend, params, self.chain.warm_state())

    def with_mass_scale(self, scale: float) -> Mechanism:
        """A copy whose link masses and rotational inertias are multiplied by ``scale`` (the
        centres of mass and the motors' reflected inertias unchanged): the real device when this
        one is the controller's model of it.
        """
        if not np.isfinite(scale) or scale <= 0:
            raise ModelError(f"mass scale must be > 0, got {scale}")
        model = self.model.copy()
        for i in range(1, model.njoints):
            inertia = model.inertias[i]
            model.inertias[i] = pin.Inertia(scale * inertia.mass, inertia.lever, scale * inertia.inertia)
        return self._copy(model, self.backend)

    def _last_link(self) -> str:
        bodies = [f for f in self.model.frames if f.type == pin.FrameType.BODY]
        return bodies[-1].name

    def _find_home(self) -> np.ndarray:
        """IK of the workspace centre with the tool axes along the world axes; else the seed."""
        if self.spec.workspace_centre is None or self.n_ind != self.task.n:
            # the middle of the independent joints' ranges (0 where the URDF sets no limits)
            limited = np.isfinite(self.lower_limits) & np.isfinite(self.upper_limits)
            middle = np.zeros(self.n_ind)
            middle[limited] = 0.5 * (self.lower_limits[limited] + self.upper_limits[limited])
            q = self.chain.close(middle)
            return self.chain.independent_coordinates(q, middle)
        pose = np.zeros(self.task.n)
        pose[self.task.translation] = self.spec.workspace_centre
        return self.inverse_kinematics(pose)

    def _check_task_rank(self, samples: int = 8, seed: int = 0) -> None:
        """Raise when a task row is one the mechanism cannot move along: the task Jacobian
        rank-deficient at home and at ``samples`` random poses about it (within the joint limits,
        0.3 rad around home). The warm start is left as it was.

        Raises:
            ModelError: naming the row (the largest component of the left null vector).
        """
        if self.n_ind != self.task.n:
            return
        rng = np.random.default_rng(seed)
        warm = self.chain.warm_state()
        worst = None
        try:
            for k in range(samples + 1):
                q_ind = self.home if k == 0 else self.home + rng.uniform(-0.3, 0.3, self.n_ind)
                q_ind = np.clip(q_ind, self.lower_limits, self.upper_limits)
                try:
                    jac = self.chain.state(q_ind, np.zeros(self.n_ind), False).jacobian
                except LoopClosureError:
                    continue
                u, sing, _ = np.linalg.svd(jac)
                if sing[-1] > 1e-9 * max(sing[0], 1e-300):
                    return  # full rank here
                worst = u[:, -1]
        finally:
            self.chain.set_warm_state(warm)
        if worst is None:
            return  # (no pose to check: the closure reports its own errors)
        row = self.task.axes[int(np.argmax(np.abs(worst)))]
        raise ModelError(
            f"the mechanism cannot move along task row {row!r}: the task Jacobian is singular at every pose "
            f"sampled (declare task rows the tool can move along)",
            self.spec.path,
        )

    # ------------------------------------------------------------------ input checks
    def _q_ind(self, q_ind) -> np.ndarray:
        return as_vector(q_ind, self.n_ind, "q_ind")

    def _v_ind(self, v_ind, name: str = "v_ind") -> np.ndarray:
        return as_vector(v_ind, self.n_ind, name)

    def _require_task(self) -> None:
        if self.n_ind != self.task.n:
            names = "x, y, X', Y', Z'" if self.task.is_paper else ", ".join(self.task.axes)
            raise ModelError(
                f"task-space quantities need {self.task.n} independent joints ({names}); "
                f"this mechanism has {self.n_ind}"
            )

    # ------------------------------------------------------------------ kinematics
    def full_configuration(self, q_ind) -> np.ndarray:
        """All URDF joint positions, Pinocchio order, with the loops closed [rad], shape (nq,).

        Args:
            q_ind: independent coordinates [rad], shape (n_ind,).

        Raises:
            LoopClosureError: the loops cannot close there.
        """
        return self.chain.close(self._q_ind(q_ind)).copy()

    def state(self, q_ind, v_ind, jacobian_dot_v: bool = True) -> ChainState:
        """Kinematics of one state (q_ind [rad], v_ind [rad/s], shapes (n_ind,)), computed once
        (``jacobian_dot_v=False`` skips Jdot v_ind). Its arrays are read-only (a cache to read:
        copy one to change it)."""
        state = self.chain.state(self._q_ind(q_ind), self._v_ind(v_ind), jacobian_dot_v)
        for array in state:
            if array is not None:
                array.setflags(write=False)
        return state

    def __repr__(self) -> str:
        return (
            f"Mechanism({Path(self.urdf_path).name!r}, {self.n_ind} independent joints "
            f"{list(self.independent_joints)}, {len(self.loop_links)} loop(s), tool frame {self.tool_frame!r})"
        )

    def tool_pose(self, q_ind) -> tuple[np.ndarray, np.ndarray]:
        """Tool point in world [m], shape (3,), and rotation tool -> world, shape (3, 3)."""
        self._place(q_ind)
        placement = pin.updateFramePlacement(self.model, self.chain.data, self._tool_id)
        return placement.translation.copy(), placement.rotation.copy()

    def tip_position(self, q_ind) -> np.ndarray:
        """Tool-tip frame origin in world [m], shape (3,)."""
        self._place(q_ind)
        return pin.updateFramePlacement(self.model, self.chain.data, self._tip_id).translation.copy()

    def joint_positions_in_world(self, q_ind) -> np.ndarray:
        """Origins of every joint in world [m], shape (njoints - 1, 3), Pinocchio order (for drawing)."""
        self._place(q_ind)
        return np.array([self.chain.data.oMi[i].translation for i in range(1, self.model.njoints)])

    def _place(self, q_ind) -> None:
        """Close the loops at q_ind and leave the joint placements in ``self.chain.data``."""
        q = self.chain.close(self._q_ind(q_ind))
        pin.forwardKinematics(self.model, self.chain.data, q)  # (the compiled closure keeps its own data)

    def task_coordinates(self, q_ind) -> np.ndarray:
        """Task pose ([m], [rad]), shape (n_task,): :meth:`TaskSpace.coordinates
        <haptic_pin.taskspace.TaskSpace.coordinates>` of the tool pose. For the paper's device
        [x, y, theta_x', theta_y', theta_z'], shape (5,).

        x, y: tool point in world. The angles are ZYX Euler angles of the tool orientation in world,
        R = Rz(theta_z') Ry(theta_y') Rx(theta_x'), so that near the home orientation they are the
        rotations about X', Y', Z'.
        """
        self._require_task()
        position, rotation = self.tool_pose(q_ind)
        if self.task.is_paper:
            return np.concatenate((position[:2], euler_zyx(rotation)))
        return self.task.coordinates(position, rotation)


def _rebuild(urdf_path, spec, backend, params, warm) -> Mechanism:
    """Unpickle a :class:`Mechanism` (see ``Mechanism.__reduce__``)."""
    mech = Mechanism(urdf_path, spec, backend)
    inertias, armature, gravity = params
    for i, (mass, lever, inertia) in enumerate(inertias, start=1):
        mech.model.inertias[i] = pin.Inertia(mass, lever, inertia)
    mech.model.armature = armature
    mech.model.gravity = pin.Motion(gravity)
    mech.sync_backend()
    mech.chain.set_warm_state(warm)
    return mech


def _joint_names(urdf_path) -> list[str]:
    return list(parse_urdf(urdf_path).names[1:])
