"""A Kalman filter on the encoder angles for the inertia feed-forward's acceleration.

The paper's law feeds M_m vdot with the acceleration of twice-differentiated, first-order-filtered
encoder counts; the filters' lag makes the feed-forward inject negative damping (notebooks 03 and
04). The alternative here is the steady-state Kalman filter of each joint's angle as a triple
integrator driven by white jerk,

    x = [q, v, a],  x[k+1] = F x[k] + G j[k],  F = [[1, T, T^2/2], [0, 1, T], [0, 0, 1]],
    G = [T^3/6, T^2/2, T],  j ~ N(0, sigma_j^2),  measured q_meas = q + n,  n ~ U(+-res/2),

(var(n) = res^2 / 12, the quantisation of an encoder of resolution ``res``), with the gain from
the discrete algebraic Riccati equation (scipy.linalg.solve_discrete_are): the least-variance
linear estimate of v and a for that motion model. ``sigma_j`` sets its bandwidth (1e3 rad/s^3:
~20 Hz at the five-bar's 2.4e-4 rad resolution; 1e4: ~40 Hz). It reads the encoders only (the
commanded torque is not an input: in replay the motion is the hand's, not the torque's).
Less lag than the cascaded filters widens the loop's margin; the price is the quantisation noise
it passes to the feed-forward (notebook 04 compares the choices on k_max, replay error and free
space).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from .encoder import joint_counts, joint_resolution
from .kernel_types import kernel_struct

__all__ = ["KalmanAcceleration", "law_observer"]


class KalmanAcceleration:
    """Per-joint steady-state Kalman filter of [q, v, a] from quantised angles (module docstring).

    Args:
        resolution: joint angle per encoder count [rad], shape (n,) (0: an exact encoder, given a
            tiny variance).
        period: sampling period T [s].
        jerk: the motion model's jerk standard deviation sigma_j [rad/s^3].
    """

    def __init__(self, resolution: np.ndarray, period: float, jerk: float = 1e3):
        resolution = np.asarray(resolution, dtype=float)
        self.period = period
        T = period
        F = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
        G = np.array([[T**3 / 6.0], [0.5 * T * T], [T]])
        H = np.array([[1.0, 0.0, 0.0]])
        gains = []
        for res in resolution:
            r = np.array([[max(res, 1e-9) ** 2 / 12.0]])
            P = solve_discrete_are(F.T, H.T, (G @ G.T) * jerk**2, r)
            gains.append((P @ H.T / (H @ P @ H.T + r)).ravel())
        self.F = F
        self.gain = np.array(gains)
        """Kalman gain per joint, shape (n, 3)."""
        self.x = None

    def reset(self) -> None:
        self.x = None

    def update(self, q_meas: np.ndarray) -> np.ndarray:
        """One sample: the encoders' angles [rad] (n,) in, the acceleration estimate [rad/s^2] (n,) out."""
        if self.x is None:  # start at rest at the first reading
            self.x = np.column_stack((q_meas, np.zeros_like(q_meas), np.zeros_like(q_meas)))
            return self.x[:, 2].copy()
        predicted = self.x @ self.F.T
        self.x = predicted + self.gain * (q_meas - predicted[:, 0])[:, None]
        return self.x[:, 2].copy()

    def along(self, q_meas: np.ndarray) -> np.ndarray:
        """:meth:`update` over a whole motion from a fresh start, shape (N, n) like ``q_meas``."""
        self.reset()
        return np.array([self.update(q) for q in q_meas])

    def memory(self) -> np.ndarray:
        """The filter's state [q, v, a] per joint, flattened, shape (3 n,) (zeros before the first sample)."""
        return np.zeros(3 * len(self.gain)) if self.x is None else self.x.ravel().copy()

    def set_memory(self, x: np.ndarray) -> None:
        self.x = np.asarray(x, dtype=float).reshape(-1, 3).copy()

    def kernel_params(self):
        """The filter for the compiled loop (``haptic_pin._kernel.ObserverParams``, src/law_elements.hpp)."""
        return kernel_struct("ObserverParams", F=self.F, gain=self.gain)

    def kernel_state(self):
        """Its state for the compiled loop (``haptic_pin._kernel.ObserverState``: zeros, not
        started, before the first sample)."""
        x = self.x
        return kernel_struct("ObserverState", started=x is not None,
                             x=np.zeros((len(self.gain), 3)) if x is None else x)

    def set_kernel_state(self, state) -> None:
        """Take the compiled loop's :meth:`kernel_state`."""
        self.x = np.array(state.x).reshape(len(self.gain), 3) if state.started else None

    @classmethod
    def from_config(cls, config, mech) -> KalmanAcceleration:
        """The filter for a simulation config's encoders (resolution of each joint) and rate."""
        ratio = np.array([a.ratio for a in mech.actuators])
        resolution = joint_resolution(joint_counts(config.encoder.counts_per_rev, ratio))
        return cls(resolution, 1.0 / config.rate, config.controller.observer_jerk)


def law_observer(config, mech):
    """The law's acceleration observer when its inertia compensation asks for one
    (``controller.inertia = "observer"``: :meth:`KalmanAcceleration.from_config`), else None."""
    if config.controller.inertia != "observer":
        return None
    return KalmanAcceleration.from_config(config, mech)
