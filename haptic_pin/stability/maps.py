"""k_max of the loop that runs over a plane of the workspace (:func:`stiffness_map`): the paper's
urethra path over the five-bar plane, or a wall along one of the task's translation rows.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..design import declared_workspace
from ..exceptions import ConfigError, LoopClosureError, WorkspaceError
from ..mechanism import Mechanism
from ..taskspace import WRENCH_AXES
from .operating import LinearisationError
from .prediction import predict

__all__ = ["stiffness_map", "StiffnessMap"]


@dataclass(frozen=True)
class StiffnessMap:
    """k_max [N/m] over a plane of the workspace, shape (ny, nx) (NaN where the pose cannot be
    analysed; k_range[1] where stable to the top), the unstable mode's frequency [Hz] and axis
    index (into ``wrench_axes``; -1 when none) there; ``xs``, ``ys`` [m] the grid's coordinates,
    named ``coordinates`` (the task rows: x, y for the paper's plane, the two rows along a wall)."""

    xs: np.ndarray
    ys: np.ndarray
    k_max: np.ndarray
    frequency: np.ndarray
    axis: np.ndarray
    k_range: tuple
    coordinates: tuple = ("x", "y")
    wrench_axes: tuple = WRENCH_AXES

    @property
    def minimum(self) -> float:
        """The stiffest wall renderable everywhere on the grid [N/m]."""
        return float(np.nanmin(self.k_max))


def stiffness_map(config, mech=None, nx: int = 10, ny: int = 10, margin: float = 0.0,
                  k_range=(0.0, 20000.0), progress=None) -> StiffnessMap:
    """k_max over a plane of the workspace grid of ``haptic model`` (the declared workspace,
    ``margin`` [m] wider).

    The paper's urethra path: over the five-bar plane, at each point the tool's X' along the
    path's direction there, and the tissue's wall through the point (the path moved so that its
    closest point is the point: the same normal, no static force). A wall whose normal is one of
    the task's three translation rows (the delta's floor): over the other two rows, the tool
    1 mm into the wall at each point (the wall as configured).

    Args:
        progress: optional callable(1) after each pose.

    Raises:
        ConfigError: another environment (a sphere, a wall across the task's rows), or the
            urethra path on another task than the paper's.
    """
    mech = mech or Mechanism.from_config(config)
    if config.environment.type == "wall":
        return _wall_map(config, mech, nx, ny, margin, k_range, progress)
    if config.environment.type != "urethra" or not mech.task.is_paper:
        raise ConfigError(
            f"the stiffness map covers the paper's urethra path on its five task rows or a wall along a task row; "
            f"not a {config.environment.type} on the task {', '.join(mech.task.axes)} (use zwidth or predict at "
            "given poses)", "workspace")
    return _path_map(config, mech, nx, ny, margin, k_range, progress)


def _map_point(config, mech, pose, k_range, k_max, freq, axis, i, j) -> None:
    """One grid point of a :class:`StiffnessMap` (left NaN when the pose cannot be analysed)."""
    try:
        p = predict(config, mech, pose, k_range, refine=False)
    except (LinearisationError, LoopClosureError, WorkspaceError):
        return
    k_max[i, j] = k_range[1] if p.k_max_sampled is None else p.k_max_sampled
    if p.unstable_mode is not None:
        freq[i, j] = p.unstable_mode["frequency"]
        names = mech.task.wrench_axes
        axis[i, j] = names.index(p.unstable_mode["axis"]) if p.unstable_mode["axis"] else -1


def _wall_map(config, mech, nx, ny, margin, k_range, progress) -> StiffnessMap:
    task = mech.task
    env = config.environment.for_task(task)
    normal = np.asarray(env.normal, dtype=float) / np.linalg.norm(env.normal)
    axes = task.translation_axes
    along = np.abs(axes @ normal)
    if len(axes) != 3 or not np.isclose(along.max(), 1.0, atol=1e-12):
        raise ConfigError(
            f"the stiffness map of a wall needs three translation rows, one along the wall's normal; the task "
            f"{', '.join(task.axes)} with normal {np.round(normal, 4).tolist()} has not", "workspace")
    k_n = int(np.argmax(along))
    a, b = (k for k in range(3) if k != k_n)
    centre, size = declared_workspace(mech)
    xs = np.linspace(centre[a] - size[a] / 2 - margin, centre[a] + size[a] / 2 + margin, nx)
    ys = np.linspace(centre[b] - size[b] / 2 - margin, centre[b] + size[b] / 2 + margin, ny)
    k_max, freq, axis = np.full((ny, nx), np.nan), np.full((ny, nx), np.nan), np.full((ny, nx), -1)
    inside = axes[k_n] @ (np.asarray(env.point, dtype=float) - 1e-3 * normal)  # the row's coordinate 1 mm in
    rows = task.translation
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            pose = np.zeros(task.n)
            pose[rows[a]], pose[rows[b]], pose[rows[k_n]] = x, y, inside
            _map_point(config, mech, pose, k_range, k_max, freq, axis, i, j)
            if progress is not None:
                progress(1)
    return StiffnessMap(xs, ys, k_max, freq, axis, tuple(k_range), (task.axes[rows[a]], task.axes[rows[b]]),
                        task.wrench_axes)


def _path_map(config, mech, nx, ny, margin, k_range, progress) -> StiffnessMap:
    (cx, cy), (sx, sy) = declared_workspace(mech)
    xs = np.linspace(cx - sx / 2 - margin, cx + sx / 2 + margin, nx)
    ys = np.linspace(cy - sy / 2 - margin, cy + sy / 2 + margin, ny)
    k_max, freq, axis = np.full((ny, nx), np.nan), np.full((ny, nx), np.nan), np.full((ny, nx), -1)
    path = config.environment.path
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            nearest, s = path.closest(np.array([x, y]))
            shift = np.array([x, y]) - nearest
            moved = dataclasses.replace(
                path, a=tuple(np.add(path.a, shift)), b=tuple(np.add(path.b, shift)), c=tuple(np.add(path.c, shift))
            )
            env = dataclasses.replace(config.environment, path=moved)
            local = dataclasses.replace(config, environment=env)
            pose = [x, y, 0.0, 0.0, float(path.tangent_angle(s))]
            _map_point(local, mech, pose, k_range, k_max, freq, axis, i, j)
            if progress is not None:
                progress(1)
    return StiffnessMap(xs, ys, k_max, freq, axis, tuple(k_range))
