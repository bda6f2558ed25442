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
    t: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One classic fourth-order Runge-Kutta step of qdot = v, vdot = acceleration(q, v).

    Args:
        acceleration: a(q, v) -> vdot, arrays of shape (n,).
        q: positions, shape (n,).
        v: velocities, shape (n,).
        dt: step [s].
        t: time at the step's start [s]; given, ``acceleration`` is called as a(q, v, t)
            (a non-autonomous system, e.g. a moving reference).

    Returns:
        (q, v) after dt, new arrays.
    """
    if t is None:
        def f(q_, v_, _s):
            return acceleration(q_, v_)
    else:  # non-autonomous: a(q, v, t) at the stage's time
        def f(q_, v_, s_):
            return acceleration(q_, v_, t + s_)
    a1 = f(q, v, 0.0)
    q2, v2 = q + 0.5 * dt * v, v + 0.5 * dt * a1
    a2 = f(q2, v2, 0.5 * dt)
    q3, v3 = q + 0.5 * dt * v2, v + 0.5 * dt * a2
    a3 = f(q3, v3, 0.5 * dt)
    q4, v4 = q + dt * v3, v + dt * a3
    a4 = f(q4, v4, dt)
    q_next = q + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
    v_next = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q_next, v_next
