"""A :class:`haptic_pin.mechanism.Mechanism`'s dynamics at its independent coordinates, through
its backend: M_ind, h_ind, g_ind, inverse and forward dynamics with the passive joints free, the
task-space terms M_m, V_m, G_m of Eq. 3-5, and the kinetic and potential energy. q_ind [rad],
v_ind [rad/s], a_ind [rad/s^2], tau_ind [N m], shapes (n_ind,).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["MechanismDynamics"]


class MechanismDynamics:
    """The dynamics methods of :class:`~haptic_pin.mechanism.Mechanism` (a mixin: it reads the
    mechanism's ``chain``, ``model``, ``data`` and input checks)."""

    def mass_matrix(self, q_ind) -> np.ndarray:
        """Joint-space mass matrix M_ind = S^T M S [kg m^2], shape (n_ind, n_ind)."""
        return self.chain.mass_and_bias(self.chain.joint_state(self._q_ind(q_ind), np.zeros(self.n_ind)))[0]

    def bias(self, q_ind, v_ind) -> np.ndarray:
        """Velocity and gravity terms h_ind = S^T rnea(q, v, Sdot v_ind) [N m], shape (n_ind,)."""
        return self.chain.mass_and_bias(self.chain.joint_state(self._q_ind(q_ind), self._v_ind(v_ind)))[1]

    def gravity(self, q_ind) -> np.ndarray:
        """Gravity terms g_ind = S^T g(q) [N m], shape (n_ind,)."""
        return self.chain.gravity_terms(self.chain.joint_state(self._q_ind(q_ind), np.zeros(self.n_ind)))

    def inverse_dynamics(self, q_ind, v_ind, a_ind) -> np.ndarray:
        """Torques of the independent joints for a motion, passive joints free [N m], shape (n_ind,).

        Args:
            q_ind [rad], v_ind [rad/s], a_ind [rad/s^2]: shapes (n_ind,).
        """
        tau = self.chain.inverse_dynamics_ind(q_ind, v_ind, a_ind)  # (None: the arrays need checking)
        if tau is not None:
            return tau
        q_ind, v_ind, a_ind = self._q_ind(q_ind), self._v_ind(v_ind), self._v_ind(a_ind, "a_ind")
        return self.chain.inverse_dynamics_ind(*_contiguous(q_ind, v_ind, a_ind))

    def forward_dynamics(self, q_ind, v_ind, tau_ind) -> np.ndarray:
        """Independent accelerations under torques tau_ind [N m], passive joints free [rad/s^2], shape (n_ind,)."""
        a_ind = self.chain.forward_dynamics_ind(q_ind, v_ind, tau_ind)  # (None: the arrays need checking)
        if a_ind is not None:
            return a_ind
        q_ind, v_ind, tau_ind = self._q_ind(q_ind), self._v_ind(v_ind), self._v_ind(tau_ind, "tau_ind")
        return self.chain.forward_dynamics_ind(*_contiguous(q_ind, v_ind, tau_ind))

    def task_dynamics(self, q_ind, v_ind):
        """Task-space dynamics of Eq. 3-5: tau_ind = J^T (M_m vdot + V_m + G_m + F).

        Args:
            q_ind [rad], v_ind [rad/s]: shapes (n_ind,) (n_ind = n_task).

        Returns:
            (M_m (n_task, n_task), V_m (n_task,), G_m (n_task,), J (n_task, n_ind)); task
            directions as in :attr:`task` (the paper's: [xdot, ydot] in world, angular velocity in
            the tool frame).
        """
        terms = self.chain.task_dynamics_ind(q_ind, v_ind)  # (None: the arrays need checking)
        if terms is not None:
            return terms
        self._require_task()
        return self.chain.task_dynamics_ind(*_contiguous(self._q_ind(q_ind), self._v_ind(v_ind)))

    # ------------------------------------------------------------------ energy
    def kinetic_energy(self, q_ind, v_ind) -> float:
        """Kinetic energy of the whole mechanism, armature included [J]: v_ind^T M_ind v_ind / 2
        (= v^T M v / 2 with v = S v_ind), through the backend."""
        v_ind = self._v_ind(v_ind)
        M_ind = self.chain.mass_and_bias(self.chain.joint_state(self._q_ind(q_ind), v_ind))[0]
        return 0.5 * float(v_ind @ M_ind @ v_ind)

    def potential_energy(self, q_ind) -> float:
        """Gravitational potential energy [J] (zero at the world origin)."""
        q = self.full_configuration(q_ind)
        return float(pin.computePotentialEnergy(self.model, self.data, q))


def _contiguous(*vectors: np.ndarray) -> tuple[np.ndarray, ...]:
    """The checked vectors as aligned C-contiguous float64 arrays, as the kernel's one-call
    entries read them in place (``as_vector`` passes a strided, broadcast or unaligned float64
    view through as it is)."""
    return tuple(np.require(x, np.float64, "CA") for x in vectors)
