"""Compliant drives in coupled mode: the rotors of the joints whose drive has a compliance.

:class:`CompliantDrives` is the part of :class:`~haptic_pin.simulation.coupled.CoupledLoop` that
integrates the state with the compliant joints' rotors (``device.joint_stiffness`` /
``joint_damping`` above 0): each rotor (its armature) moves on its own, tied to its link by the
spring and damper; friction acts on the rotor and the encoder reads it. The compiled loop, replay
and the stability analysis refuse a compliant drive by its field.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgesv

from ..exceptions import ConfigError, LoopClosureError
from ..integrators import rk4_step
from .hand import HandReference

__all__ = ["CompliantDrives"]


class CompliantDrives:
    """The compliant drives' dynamics and physics step, for :class:`~.coupled.CoupledLoop` (a
    mixin: it reads the loop's state, instruments and friction step)."""

    def rotor_dynamics(self, x: np.ndarray, w: np.ndarray, tau_applied, reference: HandReference, t: float,
                       friction: bool = True):
        """The dynamics with compliant drives, x = [q; theta_m], w = [v; omega_m] (shapes
        (n_ind + n_c,); theta_m, omega_m the compliant joints' rotors, joint side):

            (M_ind - J_m + J^T M_h J) a = tau_R - h_ind + J^T (F_s - M_h Jdot v - g_h) + tau_s,
            J_m omega_m' = tau_C - tau_s - tau_f(omega_m) - tau_cog(theta_m),
            tau_s = k (theta_m - q_C) + d (omega_m - v_C),

        J_m the rotors' inertias taken off the link's diagonal, tau_R the drive torque (less
        friction and cogging) of the rigid joints, tau_s acting on the compliant ones.

        Returns:
            ([a; omega_m'] shape (n_ind + n_c,), F_T (n_task,), the chain state, the block
            diagonal mass [[M_ind - J_m + J^T M_h J, 0], [0, J_m]]).
        """
        n, c, drives, hand = self.n, self.compliant, self.drives, self.hand
        q, v = x[:n], w[:n]
        st, mass, h_ind = self._terms(q, v)
        jac, jdv, f_spring, gyro = self._hand_pull(st, v, reference, t)
        spring = drives.stiffness[c] * (x[n:] - q[c]) + drives.damping[c] * (w[n:] - v[c])
        drive = np.array(tau_applied, dtype=float)
        if drives.has_cogging or friction:  # on each joint's rigid link or its rotor
            at = np.concatenate((q, x[n:]))[self._friction_index]
            speed = np.concatenate((v, w[n:]))[self._friction_index]
            if drives.has_cogging:
                drive = drive - drives.cogging(at)
            if friction:
                drive = drive - drives.friction(speed)
        rhs = -h_ind + jac.T @ (f_spring - hand.mass * jdv - gyro)
        rigid = np.ones(n, dtype=bool)
        rigid[c] = False
        rhs[rigid] += drive[rigid]
        rhs[c] += spring
        lhs = mass + (jac.T * hand.mass) @ jac
        lhs[c, c] -= self.rotor_inertia
        _, _, a, info = dgesv(lhs, rhs)
        if info:
            raise np.linalg.LinAlgError("singular mass matrix")
        motor = (drive[c] - spring) / self.rotor_inertia
        wrench = hand.mass * (jac @ a + jdv) + gyro - f_spring
        full = np.zeros((n + len(c), n + len(c)))
        full[:n, :n] = lhs
        full[n + np.arange(len(c)), n + np.arange(len(c))] = self.rotor_inertia
        return np.concatenate((a, motor)), wrench, st, full

    def _compliant_physics(self, tau_applied: np.ndarray, reference: HandReference, environment=None):
        """:meth:`physics` of the state with the rotors (:meth:`rotor_dynamics`): the same RK4 +
        backward-Euler split, the friction acting on each rigid link or compliant rotor (the true
        port work, :attr:`measure_port_work`, is not integrated here: refused)."""
        if self.measure_port_work:
            raise ConfigError("device.joint_stiffness: the true port work (the passivity layer's check) is not "
                              "integrated with compliant drives; make them rigid (0)", "device.joint_stiffness")
        n, dt, drives = self.n, self.dt, self.drives
        x, w = np.concatenate((self.q, self.motor_q)), np.concatenate((self.v, self.motor_v))
        _, f_user, st, _ = self.rotor_dynamics(x, w, tau_applied, reference, 0.0)
        f_des = None
        if environment is not None:
            f_des = environment.wrench(st.position_tool_in_world, st.rotation_tool_to_world, st.jacobian @ self.v)

        def smooth(x_, w_, t_):
            return self.rotor_dynamics(x_, w_, tau_applied, reference, t_, friction=False)[0]

        for j in range(self.substeps):
            x, w = rk4_step(smooth, x, w, dt, j * dt)
            if drives.has_friction:
                mass = self.rotor_dynamics(x, w, tau_applied, reference, (j + 1) * dt, friction=False)[3]
                dw = self.friction_step(mass, w, dt, self._friction_index)
                x, w = x + (self.friction_position_share * dt) * dw, w + dw  # (as physics)
        if not np.all(np.isfinite(x)) or not np.all(np.isfinite(w)) or not self.true_mech.within_limits(x[:n]):
            raise LoopClosureError("the device left its joint limits", float("nan"), 0)
        acc, wrench, _, _ = self.rotor_dynamics(x, w, tau_applied, reference, self.period)
        self.q, self.v, self.a = x[:n], w[:n], acc[:n]
        self.motor_q, self.motor_v, self.motor_a = x[n:], w[n:], acc[n:]
        self.last_wrench = wrench
        self.reading = self.sensor.read(wrench)
        return f_user, f_des
