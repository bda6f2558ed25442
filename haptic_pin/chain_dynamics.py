"""The reference backend's dynamics: what a chain offers the mechanism beyond its kinematics
(M_ind, h_ind, g_ind, inverse and forward dynamics at the independent coordinates, the task-space
terms M_m, V_m, G_m), computed by Pinocchio's RNEA and CRBA through its Python bindings
(:mod:`haptic_pin.dynamics`). :class:`haptic_pin.kinematics.ClosedChain` takes these methods;
:class:`haptic_pin._kernel_chain.KernelChain` runs the same calls compiled.

Units: torques [N m] (forces [N] on prismatic joints), accelerations [rad/s^2]; shapes (n_ind,)
per state, (N, n_ind) along N states.
"""

from __future__ import annotations

import numpy as np

from . import dynamics

__all__ = ["ReferenceDynamics"]


class ReferenceDynamics:
    """The dynamics calls of a chain on its own ``model``, ``data``, ``n_ind``, ``task``, and its
    ``joint_state`` and ``state`` (a mixin of :class:`haptic_pin.kinematics.ClosedChain`)."""

    def sync(self) -> None:
        """Take the model's current inertias, armature and gravity (the reference reads the model
        itself: nothing to do)."""

    def mass_and_bias(self, state) -> tuple[np.ndarray, np.ndarray]:
        """M_ind (n_ind, n_ind) [kg m^2 ...] and h_ind (n_ind,) [N m] at a state of this chain
        (:func:`haptic_pin.dynamics.mass_and_bias`)."""
        return dynamics.mass_and_bias(self.model, self.data, state)

    def gravity_terms(self, state) -> np.ndarray:
        """g_ind = S^T g(q) [N m], shape (n_ind,)."""
        return dynamics.gravity_terms(self.model, self.data, state)

    def inverse_dynamics(self, state, a_ind: np.ndarray) -> np.ndarray:
        """S^T rnea(q, v, S a_ind + drift) at one state [N m], shape (n_ind,)."""
        return dynamics.inverse_dynamics(self.model, self.data, state, a_ind)

    def inverse_dynamics_along(self, states, a_ind: np.ndarray) -> np.ndarray:
        """:meth:`inverse_dynamics` along N states [N m], shape (N, n_ind)."""
        return dynamics.inverse_dynamics_along(self.model, self.data, states, a_ind)

    def task_space_terms(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M_m, V_m, G_m at a state with Jdot v (:func:`haptic_pin.dynamics.task_space_terms`)."""
        return dynamics.task_space_terms(self.model, self.data, state)

    # One call from the independent state (what Mechanism.inverse_dynamics and the like make):
    # each takes the caller's arrays as given and returns None unless they are finite, aligned,
    # C-contiguous float64 vectors of n_ind (then the caller checks them -- which raises the
    # InputError -- converts them and calls again), exactly as the kernel's entries do.
    def inverse_dynamics_ind(self, q_ind, v_ind, a_ind) -> np.ndarray | None:
        """Closure, S, drift and S^T rnea: tau_ind [N m], shape (n_ind,) (None: unchecked input)."""
        if not _plain(self.n_ind, q_ind, v_ind, a_ind):
            return None
        return self.inverse_dynamics(self.joint_state(q_ind, v_ind), a_ind)

    def forward_dynamics_ind(self, q_ind, v_ind, tau_ind) -> np.ndarray | None:
        """M_ind^-1 (tau_ind - h_ind): a_ind [rad/s^2], shape (n_ind,) (None: unchecked input)."""
        if not _plain(self.n_ind, q_ind, v_ind, tau_ind):
            return None
        M_ind, h_ind = self.mass_and_bias(self.joint_state(q_ind, v_ind))
        return np.linalg.solve(M_ind, tau_ind - h_ind)

    def task_dynamics_ind(self, q_ind, v_ind):
        """(M_m, V_m, G_m, J) (None: unchecked input, or fewer independent joints than task rows,
        which the caller refuses)."""
        if self.n_ind != self.task.n or not _plain(self.n_ind, q_ind, v_ind):
            return None
        st = self.state(q_ind, v_ind)
        return (*self.task_space_terms(st), st.jacobian)



def _plain(n: int, *vectors) -> bool:
    """Whether every argument is a finite, aligned, C-contiguous float64 vector of n entries (what
    the one-call entries take as given)."""
    for x in vectors:
        if (type(x) is not np.ndarray or x.dtype != np.float64 or x.shape != (n,) or not x.flags.c_contiguous
                or not x.flags.aligned or not np.isfinite(x).all()):
            return False
    return True
