"""The excitation's joint-space tracking law: computed torque plus PD on the controller's model.

    tau_cmd = M_nom(q_e) (a_d + K_p (q_d - q_e) + K_d (v_d - v_e)) + h_nom(q_e, v_e) + f_ff(v_d) / G
            = S^T rnea_nom(q_e, v_e, S a_cmd + Sdot v_e) + f_ff(v_d) / G,

with (q_e, v_e) the encoders' estimates, (q_d, v_d, a_d) the desired trajectory at the tick's
time, K_p = w^2, K_d = 2 w (critically damped at w = 2 pi ``bandwidth``), no hand on the tool,
and optionally a friction feed-forward of the desired velocity, f_ff(v_d) / G =
(c tanh(v_d / v_s) + b v_d) / G (a model of the drives, e.g. a first fit's,
:class:`~haptic_pin.identification.model.DriveCompensation`). Without it the law is
friction-blind, and a joint whose torque is mostly friction sticks at each reversal until the PD
error has grown to the Coulomb level (see :mod:`haptic_pin.identification.pipeline`).

:class:`JointTrackingLaw` offers the calls of a force law (:class:`~haptic_pin.control.ForceLaw`:
``command``, ``reset``, ``memory``, ...), so that the coupled loop
(:class:`~haptic_pin.simulation.coupled.CoupledLoop`: the true device's drives, encoders, F/T
sensor and physics) runs it tick by tick as it runs a force law.
"""

from __future__ import annotations

import math

import numpy as np

from .. import dynamics

__all__ = ["JointTrackingLaw"]


class JointTrackingLaw:
    """Computed torque + PD tracking of a joint trajectory (module docstring), one tick per sample.

    Args:
        mech: the controller's model (its own copy: the law closes its loops).
        trajectory: the desired motion (``evaluate(t) -> (q, v, a)``, each shape (N, n_ind)),
            e.g. a :class:`~haptic_pin.identification.excitation.FourierTrajectory`.
        time: the ticks' times [s], shape (N,); tick k tracks the trajectory at ``time[k]``
            (past the last, the last sample is held).
        bandwidth: of the PD loop [Hz].
        friction: the friction feed-forward (``.friction(v_d)`` [N m], ``.gain`` [-]); None: none.
    """

    closed = False
    passivity = None
    torque_compensation = None
    observer = None
    environment = None

    def __init__(self, mech, trajectory, time: np.ndarray, bandwidth: float = 15.0, friction=None):
        self.mech = mech
        self.q_d, self.v_d, self.a_d = trajectory.evaluate(np.asarray(time, dtype=float))
        """Desired joint angles [rad], velocities [rad/s], accelerations [rad/s^2], shapes (N, n_ind)."""
        self.feedforward = (
            np.zeros_like(self.v_d) if friction is None else friction.friction(self.v_d) / friction.gain
        )
        """The friction feed-forward per tick [N m], shape (N, n_ind)."""
        w = 2.0 * math.pi * bandwidth
        self.kp, self.kd = w * w, 2.0 * w
        self._idx_ind = mech.chain.idx_ind
        self.reset()

    def reset(self) -> None:
        """Back to the first tick."""
        self.tick_index = 0
        self.last_command = None
        """The last command tau_cmd [N m], shape (n_ind,) (what a device logs; None before a tick)."""
        self.last_angles = None
        """The encoders' joint angles q_e the last command saw [rad], shape (n_ind,)."""

    def memory(self) -> dict:
        """{"tick": the next tick's index, shape (1,)}: the law follows the clock."""
        return {"tick": np.array([float(self.tick_index)])}

    def set_memory(self, memory: dict) -> None:
        self.tick_index = int(memory["tick"][0])

    def desired_wrench(self, state, v_ind: np.ndarray) -> np.ndarray:
        """No wrench is rendered: zeros, shape (n_task,)."""
        return np.zeros(self.mech.task.n)

    def command(self, state, v_ind, a_ind, f_sensor, saturated: bool, period: float, f_des_of_reading=None):
        """The tracking torque of this tick (module docstring) at the encoders' state ``state``
        (``mech.chain.state`` of (q_e, v_e)) and v_e = ``v_ind`` [rad/s]; the acceleration
        estimate, the sensor reading and the saturation flag are not used.

        Returns:
            (tau_cmd [N m] shape (n_ind,), zeros (n_task,)).
        """
        k = min(self.tick_index, len(self.q_d) - 1)
        q_e = state.q[self._idx_ind]
        a_cmd = self.a_d[k] + self.kp * (self.q_d[k] - q_e) + self.kd * (self.v_d[k] - v_ind)
        mech = self.mech
        tau = dynamics.inverse_dynamics(mech.model, mech.data, state, a_cmd) + self.feedforward[k]
        self.last_command, self.last_angles = tau, q_e
        self.tick_index += 1
        return tau, np.zeros(mech.task.n)
