"""The virtual environment of Eq. 8: the urethra path A -> B -> C and its tissue wrench.

Task coordinates and wrenches follow :data:`haptic_pin.mechanism.TASK_AXES`: [x, y] of the tool
point in WORLD [m] (the five-bar plane, gravity along -y), orientation of the tool frame; a
wrench is [f_x, f_y] [N] in world and [tau_x', tau_y', tau_z'] [N m] in the tool frame.

The path (Fig. 1 of the paper) is a polyline in the x-y plane: insertion point A, intermediate
point B (where the endoscope turns without translating), bladder C. The desired endoscope axis
X' is the path tangent; roll about X' and tilt about Y' (out of the plane) are desired zero.

Eq. 8 is F_r = K_r x_e + B_r v, written in the paper without a sign convention. Here F_r is the
wrench the tissue applies to the tool, so it resists the error and the motion::

    F_r = -K_r x_e - B_r v,
    x_e = [p - p_c;  log3(R_d^T R)]   (position in world, rotation vector in the tool frame)

with p the tool point, p_c its closest point on the path (the orthogonal projection on the
nearer segment, or the vertex), R_d the desired orientation at p_c, R the tool orientation, and
v = [xdot, ydot, omega_x', omega_y', omega_z']. The spring acts across the path only (along it
the tissue is free but for the damping): the insertion is resisted by friction, as in the
urethra. The corner at B is rounded by a small arc (see :class:`UrethraPath`) so that the
closest point, R_d and F_r are continuous.

The haptic device is transparent when the wrench it applies to the user's hand, F_T, equals F_r.

Other environments (:data:`ENVIRONMENTS`, chosen in a config by ``[environment] type = ...``):
:class:`VirtualWall`, a plane the tool point cannot enter, and :class:`VirtualSphere`, a stiff ball
it cannot enter; they render a force on the task's translation rows (any task whose translations
span their normal, e.g. the delta's x, y, z). Each environment offers ``wrench``/``wrenches``,
``for_task`` (the check that it renders on a device's task rows), ``translational_gains`` and
``with_gains`` (the stiffness k and damping b that stability sweeps vary), ``contact_normal`` and
``analysis_index`` (where the analysis linearises) and ``generate_session``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from functools import cached_property
from typing import Literal

import numpy as np
import pinocchio as pin

from .exceptions import ConfigError, SessionError
from .kernel_types import compiled, kernel_struct
from .path import UrethraPath
from .schema import Boolean, NonNegative, number, record, vector
from .session import Session, generate_session, min_jerk, smooth_noise
from .taskspace import FULL_SCALE, PAPER_TASK

Point3 = vector(3)
"""An (x, y, z) point or direction (world)."""
Length = number(ge=0, le=10.0)
"""A length [m], 0 to 10 m."""
Stiffness = number(ge=0, le=1e9)
"""A contact stiffness [N/m], 0 to 1e9."""
Damping = number(ge=0, le=1e6)
"""A contact damping [N s/m], 0 to 1e6."""

__all__ = ["ENVIRONMENTS", "FULL_SCALE", "UrethraPath", "VirtualEnvironment", "VirtualSphere", "VirtualWall"]


@record
class VirtualEnvironment:
    """Eq. 8: tissue stiffness and damping along the five task axes, and the path.

    Defaults: 331 N/m and 0.4 N s/m in x and y (the paper's soft-tissue values, Table 1);
    rotational values chosen so that the session's typical deviations (+-30 deg roll, a few
    degrees of tilt) give torques of the order of the full scale: 0.2 N m/rad about X' (roll),
    1.2 N m/rad about Y', 0.05 N m/rad about Z'; rotational damping ~1 % of the stiffness in s.
    """

    stiffness: vector(5, NonNegative) = (331.0, 331.0, 0.2, 1.2, 0.05)
    """Diagonal of K_r: [N/m, N/m, N m/rad, N m/rad, N m/rad] (five values >= 0)."""
    damping: vector(5, NonNegative) = (0.4, 0.4, 2e-3, 1.2e-2, 5e-4)
    """Diagonal of B_r: [N s/m, N s/m, N m s/rad x 3] (five values >= 0)."""
    path: UrethraPath = field(default_factory=UrethraPath)
    type: Literal["urethra"] = "urethra"
    """The ``[environment] type`` that chooses this environment."""

    @cached_property
    def _gains(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.stiffness, dtype=float), np.asarray(self.damping, dtype=float)

    def for_task(self, task) -> VirtualEnvironment:
        """This environment, checked to render on ``task`` (the paper's five rows only).

        Raises:
            ConfigError: another task space.
        """
        if not task.is_paper:
            raise ConfigError(
                f"the urethra environment renders on the paper's five task rows (x, y, rx, ry, rz), not on "
                f"{', '.join(task.axes)}: choose [environment] type = \"wall\" or \"sphere\"",
                "environment.type",
            )
        return self

    def kernel_params(self):
        """Eq. 8 for the compiled loop (``haptic_pin._kernel.EnvironmentParams``): the tissue
        gains per row and the path's geometry (:meth:`UrethraPath.kernel_params`)."""
        stiffness, damping = self._gains
        return kernel_struct("EnvironmentParams", kind=compiled.EnvironmentKind.urethra, stiffness=stiffness,
                             damping=damping, path=self.path.kernel_params())

    def translational_gains(self) -> tuple[float, float]:
        """(k [N/m], b [N s/m]) of the tissue across the path (the x, y stiffness and damping)."""
        return float(self.stiffness[0]), float(self.damping[0])

    def with_gains(self, k: float, b: float | None = None) -> VirtualEnvironment:
        """A copy with the x, y stiffness k [N/m] (and damping b [N s/m]), the rotations as they are."""
        b = self.damping[0] if b is None else b
        return dataclasses.replace(
            self, stiffness=(k, k) + tuple(self.stiffness[2:]), damping=(b, b) + tuple(self.damping[2:])
        )

    def contact_normal(self, position) -> np.ndarray:
        """The world direction in which the stiffness acts at a tool point [m] (3,): the path's
        normal at the closest point, shape (3,)."""
        _, s = self.path.closest(np.asarray(position)[:2])
        return np.append(self.path.normal_at(s), 0.0)

    def analysis_index(self, session) -> int | None:
        """The first session sample at least 10 mm along the path from its entry A (None: none)."""
        _, s = self.path.closest_along(session.pose[:, :2])
        inside = np.nonzero(s >= 0.01)[0]
        return int(inside[0]) if len(inside) else None

    def generate_session(self, duration, rate, seed, session_config, task):
        """The seeded insertion along the path (:func:`haptic_pin.session.generate_session`)."""
        sc = session_config
        return generate_session(duration, rate, seed, self.path, wander=sc.wander, roll=sc.roll, tilt=sc.tilt)

    def desired_rotation(self, s: float) -> np.ndarray:
        """R_d at arc length s: X' along the path tangent, zero roll and out-of-plane tilt."""
        phi = self.path.tangent_angle(float(s))
        c, n = math.cos(phi), math.sin(phi)
        return np.array([[c, -n, 0.0], [n, c, 0.0], [0.0, 0.0, 1.0]])

    def pose_error(self, position, rotation) -> np.ndarray:
        """x_e = [p - p_c (world, [m]); log3(R_d^T R) (tool frame, [rad])], shape (5,).

        Args:
            position: tool point in world [m], shape (2,) or (3,).
            rotation: tool orientation, tool -> world, shape (3, 3).
        """
        x, y = position[:2].tolist()
        px, py, s = self.path._closest_xy(x, y)
        r0, r1, r2 = pin.log3(self.desired_rotation(s).T @ rotation).tolist()
        return np.array([x - px, y - py, r0, r1, r2])

    def wrench(self, position, rotation, velocity) -> np.ndarray:
        """F_r = -K_r x_e - B_r v: the tissue's wrench on the tool, shape (5,) [N, N m].

        Args:
            position: tool point in world [m], shape (2,) or (3,).
            rotation: tool orientation, shape (3, 3).
            velocity: [xdot, ydot] [m/s] in world and angular velocity [rad/s] in the tool
                frame, shape (5,).
        """
        stiffness, damping = self._gains
        return -(stiffness * self.pose_error(position, rotation) + damping * velocity)

    def wrenches(self, positions: np.ndarray, rotations: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """:meth:`wrench` along N poses, shape (N, 5) [N, N m].

        Args:
            positions: tool points in world [m], shape (N, 2) or (N, 3).
            rotations: tool orientations, shape (N, 3, 3).
            velocities: task velocities as in :meth:`wrench`, shape (N, 5).
        """
        nearest, s = self.path.closest_along(positions)
        phi = self.path.tangent_angle(s)
        c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
        # R_d^T R with R_d the rotation by phi about world z: its rows are rotated, the third kept
        relative = np.stack(
            (c * rotations[:, 0] + s * rotations[:, 1], c * rotations[:, 1] - s * rotations[:, 0], rotations[:, 2]),
            axis=1,
        )
        rotation_error = np.array([pin.log3(r) for r in relative]).reshape(-1, 3)
        pose_error = np.column_stack((positions[:, :2] - nearest, rotation_error))
        stiffness, damping = self._gains
        return -(stiffness * pose_error + damping * velocities)


class _ContactEnvironment:
    """What :class:`VirtualWall` and :class:`VirtualSphere` share: a penetration depth d >= 0 along a
    unit normal n (world) and the force F = (k d - b n.v) n on the tool point while d > 0 (zero
    outside), put on the task's translation rows (a spring-damper wall, unilateral in position; the
    damping is the wall's, as a haptic renderer's). Velocities come from the task's translation rows
    (least squares onto world), so the task's translations must span the normal."""

    stiffness: float
    damping: float
    bilateral: bool

    task = None  # the TaskSpace it renders on (set by for_task; not a parameter)

    def _depth_normal(self, position: np.ndarray) -> tuple[float, np.ndarray]:  # pragma: no cover - abstract
        raise NotImplementedError

    def for_task(self, task):
        """A copy bound to ``task`` (its translation rows carry the force).

        Raises:
            ConfigError: the task's translations do not span the environment's normals.
        """
        axes = task.translation_axes
        if len(axes) == 0 or np.linalg.matrix_rank(axes) < 3:
            normal = self.contact_normal(self._home_point())
            if len(axes) == 0 or np.linalg.norm(normal - np.linalg.pinv(axes) @ (axes @ normal)) > 1e-9:
                raise ConfigError(
                    f"a {self.type} renders a force on translation rows spanning its normal; the task rows "
                    f"{', '.join(task.axes)} do not", "environment.type")
        bound = dataclasses.replace(self)
        object.__setattr__(bound, "task", task)
        return bound

    @cached_property
    def _maps(self):
        task = self.task or PAPER_TASK
        axes = task.translation_axes
        to_world = np.zeros((3, task.n))
        to_world[:, task.translation] = np.linalg.pinv(axes)  # world point velocity from the task rows
        to_task = np.zeros((task.n, 3))
        to_task[task.translation] = axes  # a world force on the task rows
        return to_world, to_task

    def kernel_params(self):
        """The environment for the compiled loop (``haptic_pin._kernel.EnvironmentParams``,
        src/loop_params.hpp): k, b, bilateral, the task-row maps and the wall's point and unit
        normal (as :meth:`_depth_normal` computes it) or the sphere's centre and radius."""
        to_world, to_task = self._maps
        fields = dict(contact_stiffness=float(self.stiffness), contact_damping=float(self.damping),
                      bilateral=bool(self.bilateral), to_world=to_world, to_task=to_task)
        if isinstance(self, VirtualWall):
            normal = np.asarray(self.normal, dtype=float)
            fields.update(kind=compiled.EnvironmentKind.wall, point=np.asarray(self.point, dtype=float),
                          normal=normal / np.linalg.norm(normal))
        else:
            fields.update(kind=compiled.EnvironmentKind.sphere, centre=np.asarray(self.centre, dtype=float),
                          sphere_radius=float(self.radius))
        return kernel_struct("EnvironmentParams", **fields)

    def translational_gains(self) -> tuple[float, float]:
        """(k [N/m], b [N s/m])."""
        return float(self.stiffness), float(self.damping)

    def with_gains(self, k: float, b: float | None = None):
        """A copy with stiffness k [N/m] (and damping b [N s/m])."""
        out = dataclasses.replace(self, stiffness=float(k), damping=float(self.damping if b is None else b))
        object.__setattr__(out, "task", self.task)
        return out

    def contact_normal(self, position) -> np.ndarray:
        """The unit normal [world] (3,) at a tool point."""
        return self._depth_normal(np.asarray(position, dtype=float))[1]

    def wrench(self, position, rotation, velocity) -> np.ndarray:
        """F = (k d - b n.v) n on the translation rows while the tool is in (d > 0), else 0 [N]
        (``bilateral``: for any d), shape (n_task,).

        Args:
            position: tool point in world [m], shape (3,). rotation: unused.
            velocity: task velocity, shape (n_task,).
        """
        to_world, to_task = self._maps
        depth, normal = self._depth_normal(np.asarray(position, dtype=float))
        if depth <= 0.0 and not self.bilateral:
            return np.zeros(to_task.shape[0])
        speed = float(normal @ (to_world @ velocity))
        return to_task @ ((self.stiffness * depth - self.damping * speed) * normal)

    def wrenches(self, positions, rotations, velocities) -> np.ndarray:
        """:meth:`wrench` along N samples, shape (N, n_task)."""
        return np.array([self.wrench(p, None, v) for p, v in zip(positions, velocities)]).reshape(
            len(positions), self._maps[1].shape[0])

    def depth(self, positions) -> np.ndarray:
        """Penetration depth [m] of N tool points (N, 3) (negative outside), shape (N,)."""
        return np.array([self._depth_normal(np.asarray(p, dtype=float))[0] for p in positions])

    def analysis_index(self, session) -> int | None:
        """The first session sample at least 1 mm into the environment (None: none)."""
        positions = self._positions(session.pose)
        inside = np.nonzero(self.depth(positions) >= 1e-3)[0]
        return int(inside[0]) if len(inside) else None

    def _positions(self, poses) -> np.ndarray:
        """Tool points in world (N, 3) of task poses (N, n_task) (least squares on the translation rows)."""
        to_world, _ = self._maps
        return np.asarray(poses) @ to_world.T

    def generate_session(self, duration, rate, seed, session_config, task):
        """A seeded probing motion: the hand starts ``approach`` [m] outside along the normal at the
        contact point, pushes to ``probe_depth`` [m] inside (minimum jerk, 30 % of the time), slides
        across the surface with a smooth wander of peak ``session.wander`` [m] while pressing, and
        leaves over the last 20 %; rotation rows stay 0."""
        if not duration > 0 or not rate > 0:
            raise SessionError(f"a generated session needs duration > 0 s and rate > 0 Hz, got {duration}, {rate}")
        rng = np.random.default_rng(seed)
        n = int(np.floor(duration * rate + 1e-9)) + 1
        t = np.arange(n) / rate
        contact = self._home_point()
        normal = self.contact_normal(contact)
        tangent = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
        tangent /= np.linalg.norm(tangent)
        other = np.cross(normal, tangent)
        press = min_jerk(t, 0.0, 0.3 * duration) - min_jerk(t, 0.8 * duration, duration)
        offset = self.approach - (self.approach + self.probe_depth) * press  # along the normal
        slide = press[:, None] * np.column_stack((smooth_noise(rng, t, session_config.wander),
                                                   smooth_noise(rng, t, session_config.wander)))
        points = contact + offset[:, None] * normal + slide[:, :1] * tangent + slide[:, 1:] * other
        pose = np.zeros((n, task.n))
        pose[:, task.translation] = points @ task.translation_axes.T
        return Session(t, pose, f"generated probe of a {self.type} (seed={seed})")


@record
class VirtualWall(_ContactEnvironment):
    """A plane through ``point`` [m] with outward unit ``normal`` (world): the tool point is in at
    depth d = (point - p) . n > 0 and feels F = (k d - b n.v) n. Defaults: the CHAI3D preset of the
    Falcon class, 3000 N/m, no virtual damping; the plane 20 mm below the delta example's home
    (0, 0, 0.14) m, normal up."""

    stiffness: Stiffness = 3000.0
    """k [N/m] (0 to 1e9)."""
    damping: Damping = 0.0
    """b [N s/m] (0 to 1e6)."""
    point: Point3 = (0.0, 0.0, 0.12)
    """A point of the plane [m] (world); also where the generated probe touches."""
    normal: Point3 = (0.0, 0.0, 1.0)
    """Outward normal (normalised) [world]; not all zero."""
    probe_depth: Length = 0.002
    """How far the generated session presses in [m]."""
    approach: Length = 0.02
    """Where the generated session starts, outside along the normal [m]."""
    bilateral: Boolean = False
    """Hold the tool both ways (a fixture: the spring acts for d < 0 too); false: a wall the tool
    can leave. The analysis of a released handle, which rests where d = 0, linearises the contact
    this way (:mod:`haptic_pin.stability.predictive`)."""
    type: Literal["wall"] = "wall"
    """The ``[environment] type`` that chooses this environment."""

    def __post_init__(self):
        if np.linalg.norm(np.asarray(self.normal, dtype=float)) < 1e-12:
            raise ConfigError("must not be all zero", "normal")

    def _home_point(self) -> np.ndarray:
        return np.asarray(self.point, dtype=float)

    def _depth_normal(self, position):
        n = np.asarray(self.normal, dtype=float)
        n = n / np.linalg.norm(n)
        return float((np.asarray(self.point) - position) @ n), n


@record
class VirtualSphere(_ContactEnvironment):
    """A stiff ball of ``radius`` [m] about ``centre`` [m] (world): the tool point is in at depth
    d = radius - |p - c| > 0 and feels F = (k d - b n.v) n, n = (p - c)/|p - c|. The generated
    probe touches its top (the point radius above the centre along +z)."""

    stiffness: Stiffness = 3000.0
    """k [N/m] (0 to 1e9)."""
    damping: Damping = 0.0
    """b [N s/m] (0 to 1e6)."""
    centre: Point3 = (0.0, 0.0, 0.08)
    """[m] world."""
    radius: number(gt=0, le=10.0) = 0.04
    """[m] (> 0, at most 10 m)."""
    probe_depth: Length = 0.002
    """How far the generated session presses in [m]."""
    approach: Length = 0.02
    """Where the generated session starts, outside along the normal [m]."""
    bilateral: Boolean = False
    """Hold the tool both ways (a fixture: the spring acts outside the ball too, d < 0); false: a
    ball the tool can leave. The analysis of a released handle, which rests where d = 0,
    linearises the contact this way (:mod:`haptic_pin.stability.predictive`)."""
    type: Literal["sphere"] = "sphere"
    """The ``[environment] type`` that chooses this environment."""

    def _home_point(self) -> np.ndarray:
        return np.asarray(self.centre, dtype=float) + np.array([0.0, 0.0, self.radius])

    def _depth_normal(self, position):
        r = position - np.asarray(self.centre, dtype=float)
        distance = float(np.linalg.norm(r))
        n = r / distance if distance > 1e-12 else np.array([0.0, 0.0, 1.0])
        return self.radius - distance, n


ENVIRONMENTS = {"urethra": VirtualEnvironment, "wall": VirtualWall, "sphere": VirtualSphere}
"""The environments by ``[environment] type``: "urethra" (the paper's, the default), "wall", "sphere"."""
