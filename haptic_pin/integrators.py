"""Fixed-step integrators for the mechanism's state (q_ind, v_ind).

scipy's ``solve_ivp`` adapts its step, which a sampled-data simulation (a physics step locked to
the 1 kHz control tick) cannot use; these are the classic fixed-step schemes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["rk4_step"]


def rk4_step(
    acceleration: Callable[[np.ndarray, np.ndarray], np.ndarray],
    q: np.ndarray,
    v: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One classic fourth-order Runge-Kutta step of qdot = v, vdot = acceleration(q, v).

    Args:
        acceleration: a(q, v) -> vdot, arrays of shape (n,).
        q: positions, shape (n,).
        v: velocities, shape (n,).
        dt: step [s].

    Returns:
        (q, v) after dt, new arrays.
    """
    a1 = acceleration(q, v)
    q2, v2 = q + 0.5 * dt * v, v + 0.5 * dt * a1
    a2 = acceleration(q2, v2)
    q3, v3 = q + 0.5 * dt * v2, v + 0.5 * dt * a2
    a3 = acceleration(q3, v3)
    q4, v4 = q + dt * v3, v + dt * a3
    a4 = acceleration(q4, v4)
    q_next = q + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
    v_next = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q_next, v_next
