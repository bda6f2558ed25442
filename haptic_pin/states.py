"""The closed chain's kinematic states: what the loop-closure solver computes once per state and
the dynamics read (:mod:`haptic_pin.kinematics` fills them, :mod:`haptic_pin.dynamics` and the
compiled kernel take them). Plain records, below both.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["ChainState", "ChainStates", "JointState"]


class JointState(NamedTuple):
    """Joint-space kinematics of one state of the closed chain (fresh arrays, owned by the caller)."""

    q: np.ndarray
    """Joint positions of the whole tree [rad or m], shape (nq,)."""
    v: np.ndarray
    """Joint velocities of the whole tree, v = S v_ind [rad/s or m/s], shape (nv,)."""
    S: np.ndarray
    """Velocity map, shape (nv, n_ind)."""
    drift: np.ndarray
    """Sdot v_ind, shape (nv,) [rad/s^2 or m/s^2]."""


class ChainState(NamedTuple):
    """Kinematics of one state of the closed chain, computed once (fresh arrays, owned by the caller)."""

    q: np.ndarray
    """Joint positions of the whole tree [rad or m], shape (nq,)."""
    v: np.ndarray
    """Joint velocities of the whole tree, v = S v_ind [rad/s or m/s], shape (nv,)."""
    S: np.ndarray
    """Velocity map, shape (nv, n_ind)."""
    drift: np.ndarray
    """Sdot v_ind, shape (nv,) [rad/s^2 or m/s^2]."""
    jacobian: np.ndarray
    """Task Jacobian J, shape (n_task, n_ind)."""
    jacobian_dot_v: np.ndarray | None
    """Jdot v_ind, shape (n_task,): task acceleration when a_ind = 0 (None when not asked for)."""
    position_tool_in_world: np.ndarray
    """Tool point in world [m], shape (3,)."""
    rotation_tool_to_world: np.ndarray
    """Tool orientation, shape (3, 3)."""


class ChainStates(NamedTuple):
    """:class:`ChainState` along a sequence of N states, stacked on a leading axis (fresh
    arrays; no Jdot v_ind)."""

    q: np.ndarray
    """Joint positions of the whole tree, shape (N, nq)."""
    v: np.ndarray
    """Joint velocities of the whole tree, shape (N, nv)."""
    S: np.ndarray
    """Velocity maps, shape (N, nv, n_ind)."""
    drift: np.ndarray
    """Sdot v_ind, shape (N, nv)."""
    jacobian: np.ndarray
    """Task Jacobians J, shape (N, n_task, n_ind)."""
    position_tool_in_world: np.ndarray
    """Tool point in world [m], shape (N, 3)."""
    rotation_tool_to_world: np.ndarray
    """Tool orientations, shape (N, 3, 3)."""
