"""Where the loop that runs is analysed: the operating point (a task pose and the device's joint
angles there), the session's analysis pose, the released handle's rest, and what the analyses
share at a pose (the tool point, the swing along the environment's normal, the hand holding still,
the config at a stiffness).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..exceptions import HapticError, LoopClosureError, WorkspaceError
from ..hands import handle_mass, resolved_hand
from ..mechanism import Mechanism
from ..simulation.coupled import HandReference
from ..simulation.loop import small_signal_config
from ..simulation.sessions import make_session

__all__ = [
    "LinearisationError", "operating_point", "OperatingPoint", "released_drift", "released_handle",
    "released_operating_config", "rest_pose", "still_reference", "swing_row", "tool_point", "with_stiffness",
]


class LinearisationError(HapticError, ValueError):
    """The configured loop cannot be linearised at the operating pose (no equilibrium, a
    singular pose, a pose outside the workspace, saturated drives). ``pose`` is the pose."""

    def __init__(self, message: str, pose=None):
        super().__init__(message)
        self.pose = None if pose is None else tuple(float(x) for x in pose)


@dataclass(frozen=True)
class OperatingPoint:
    """Where the loop is linearised: the hand holds still at ``pose`` and the tool rests near it.

    pose: [x, y, theta_x', theta_y', theta_z'] ([m], [rad]), shape (5,). q_ind: the device's
    joint angles there [rad], shape (n_ind,). source: how the pose was chosen.
    """

    pose: np.ndarray
    q_ind: np.ndarray
    source: str


_SESSION_POSES: dict = {}  # generated sessions' analysis poses, by what generates them (a memo)


def _session_pose(config, task) -> tuple[np.ndarray, str]:
    """The session's analysis pose (see :func:`operating_point`) and where it comes from. A
    generated session depends on its parameters alone, so its pose is remembered (a sweep's
    points that differ in the device or the law share it: ~5 ms a point)."""
    generated = config.session.file is None
    key = (config.duration, config.rate, config.seed, repr(config.session), repr(config.environment), repr(task))
    if generated and key in _SESSION_POSES:
        pose, source = _SESSION_POSES[key]
        return pose.copy(), source
    session = make_session(config, task)
    k = config.environment.for_task(task).analysis_index(session)
    if k is None:
        where = "10 mm into the path" if config.environment.type == "urethra" else "1 mm into the environment"
        raise LinearisationError(f"the session never goes {where}: give a pose")
    out = (np.array(session.pose[k], dtype=float), f"session sample at t = {session.time[k]:.3f} s")
    if generated:
        if len(_SESSION_POSES) >= 64:
            _SESSION_POSES.pop(next(iter(_SESSION_POSES)))
        _SESSION_POSES[key] = out
    return out[0].copy(), out[1]


def operating_point(config, mech, pose=None) -> OperatingPoint:
    """The pose to analyse: ``pose`` if given, else the session's first sample at least 10 mm
    along the path from its entry A (the tool inside the tissue, on a straight part of the
    path, where the tissue's stiffness acts along the path's normal).

    Raises:
        LinearisationError: a pose of the wrong size, not finite, or outside the workspace.
    """
    source = "given"
    if pose is None:
        pose, source = _session_pose(config, mech.task)
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (mech.task.n,) or not np.all(np.isfinite(pose)):
        if mech.task.is_paper:
            raise LinearisationError(f"a pose is five finite numbers x, y [m], rx, ry, rz [rad]; got {pose.tolist()}")
        raise LinearisationError(
            f"a pose is {mech.task.n} finite task coordinates ({', '.join(mech.task.axes)}); got {pose.tolist()}")
    try:
        q_ind = mech.inverse_kinematics(pose)
    except (LoopClosureError, WorkspaceError) as exc:
        raise LinearisationError(f"pose {np.round(pose, 4).tolist()} is outside the workspace: {exc}", pose) from None
    return OperatingPoint(pose, q_ind, source)


def released_handle(config, task) -> bool:
    """Whether the config's hand is the released one: no hand mass, stiffness or damping on any
    row (``hand.grip = "released"``); the sensor then reads the device's handle only."""
    return not any(np.any(a != 0.0) for a in resolved_hand(config.hand, task))


def released_operating_config(config, mech, pose):
    """The analysis of a released handle: (config, pose). Nothing holds the tool but the
    environment, so it rests where that pushes nothing: the pose moved there
    (:func:`rest_pose`); a contact environment (wall, sphere) is held both ways there
    (``bilateral``: the one-sided wall's kink would otherwise sit at the equilibrium).

    Raises:
        LinearisationError: no handle either (``device.handle_mass`` zero): the sensor reads
            nothing, the force loop is open.
    """
    if not np.any(handle_mass(config.device, mech.task) > 0.0):
        raise LinearisationError(
            "the handle released with nothing beyond the F/T sensor (device.handle_mass is zero): the sensor reads "
            "nothing, the force loop is open; give the mass of the device's handle beyond its sensor")
    if hasattr(config.environment, "bilateral"):
        env = dataclasses.replace(config.environment, bilateral=True)
        object.__setattr__(env, "task", config.environment.task)
        config = dataclasses.replace(config, environment=env)
    # the sensor's bias: with the handle released nothing can balance it along a direction the
    # environment leaves free, so an integral winds up on it (released_drift) and the loop has no
    # rest; its small-signal stability is that of the loop without it
    config = config.replace({"sensor": {"bias": [0.0] * config.axes}})
    if pose is None:
        pose = _session_pose(small_signal_config(config), mech.task)[0]
    return config, rest_pose(config, mech.task, pose)


def released_drift(config, mech=None) -> dict:
    """How fast a released handle's law winds up on its sensor's bias: along a task row the
    environment does not hold (where F_des cannot answer the bias), the integral grows by
    K_i x bias per second until its clamp (``integral_limit`` x full scale), pushing the handle
    with it. Returns {"rows": the rows nothing holds, "rate" [N/s or N m/s] (n_task,) (0 on the
    others), "time_to_clamp" [s] (n_task,) (inf where it does not grow)}. The rows nothing holds:
    the urethra's along-path translation (the paper's x, y both see part of it: both listed);
    a wall's or sphere's tangential rows; none for a law without an integral."""
    mech = mech or Mechanism.default()
    task = mech.task
    config = config.for_joints(mech.independent_joints).for_task(task)
    gains = config.controller
    kp, ki, kd = gains.axis_gains(task)
    bias = np.abs(np.asarray(config.sensor.bias, dtype=float))
    free = np.zeros(task.n, dtype=bool)
    if config.control != "open" and gains.ki:
        if config.environment.type == "urethra":
            free[:2] = True  # (along the path: the x, y rows share it)
        else:
            normal = config.environment.for_task(task).contact_normal(config.environment._home_point())
            along = np.abs(task.translation_axes @ normal)
            free[task.translation[along < 1.0 - 1e-9]] = True
    rate = np.where(free, ki * bias, 0.0)
    limit = gains.integral_limit * task.full_scale
    with np.errstate(divide="ignore"):
        time = np.where(rate > 0, limit / np.where(rate > 0, rate, 1.0), np.inf)
    return {"rows": [task.axes[i] for i in np.nonzero(free)[0]], "rate": rate, "time_to_clamp": time}


def rest_pose(config, task, pose) -> np.ndarray:
    """The pose nearest ``pose`` (n_task,) where the environment pushes nothing: for the urethra,
    the closest path point with the path's desired orientation; for a wall or sphere, the pose
    moved along the normal to the surface (depth 0)."""
    pose = np.array(pose, dtype=float)
    env = config.environment.for_task(task)
    if config.environment.type == "urethra":
        nearest, s = env.path.closest(pose[:2])
        return np.array([nearest[0], nearest[1], 0.0, 0.0, float(env.path.tangent_angle(s))])
    point = tool_point(task, pose)
    depth = float(env.depth(point[None])[0])
    pose[task.translation] += depth * (task.translation_axes @ env.contact_normal(point))
    return pose


def tool_point(task, pose) -> np.ndarray:
    """The tool point in world [m] (3,) of a task pose (n_task,) from its translation rows (least
    squares when they do not span world; the paper's x, y give [x, y, 0])."""
    axes = task.translation_axes
    coordinates = np.asarray(pose, dtype=float)[task.translation]
    if np.array_equal(axes @ axes.T, np.eye(len(axes))):  # orthonormal rows: the projection
        return axes.T @ coordinates
    return np.linalg.lstsq(axes, coordinates, rcond=None)[0]


def swing_row(config, mech, point) -> np.ndarray:
    """The tool's swing along the environment's normal at the operating point per joint motion,
    e . (J dq) [m per rad], shape (n_ind,): e the normal (world) on the task's translation rows
    (the path's normal in x, y for the paper's device; a wall's or sphere's normal)."""
    task = mech.task
    normal = config.environment.for_task(task).contact_normal(tool_point(task, point.pose))
    e = np.zeros(task.n)
    e[task.translation] = task.translation_axes @ normal
    return e @ mech.state(point.q_ind, np.zeros(mech.n_ind)).jacobian


def still_reference(mech, position, rotation):
    """The hand holding still at a tool pose (its translation coordinates and orientation)."""
    task = mech.task
    if task.is_paper:
        return HandReference.still(position[:2].copy(), rotation.copy())
    return HandReference.still(task.translation_coordinates(position).copy(), rotation.copy(), task.n)


def with_stiffness(config, k: float):
    """The config with the environment's translational stiffness k [N/m]."""
    return dataclasses.replace(config, environment=config.environment.with_gains(k))
