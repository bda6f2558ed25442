"""Dynamics of the closed chain from Pinocchio's CRBA and RNEA, in joint and task space.

With v = S v_ind and a = S a_ind + Sdot v_ind (see :mod:`haptic_pin.kinematics`), the loop
constraint forces J_c^T lambda do no work along S (J_c S = 0), so projecting the tree's equations
of motion M a + h = tau + J_c^T lambda onto S gives the reduced, independent-coordinate dynamics

    M_ind a_ind + h_ind = tau_ind,  M_ind = S^T M S,  h_ind = S^T rnea(q, v, Sdot v_ind),

where tau_ind are the torques of the independent joints (passive joints carry none). In the
task space of the paper (Eq. 3-5), with v_task = J v_ind and vdot_task = J a_ind + Jdot v_ind,

    tau_ind = J^T (M_m vdot_task + V_m + G_m + F),
    M_m = J^-T M_ind J^-1,  V_m = J^-T (c_ind - M_ind J^-1 Jdot v_ind),  G_m = J^-T g_ind,

with c_ind = h_ind - g_ind the velocity terms and F the wrench that the tool applies to the
environment [N, N m] ([f_x, f_y] in world, [tau_x', tau_y', tau_z'] in the tool frame).

These functions are the *reference*: Pinocchio's RNEA and CRBA through its Python bindings, on
a state of the chain. A mechanism's dynamics go through its backend, the chain object
(``mech.chain.mass_and_bias(state)``, ...): :class:`~haptic_pin.kinematics.ClosedChain` calls
these, :class:`~haptic_pin._kernel_chain.KernelChain` the compiled kernel (tested equal).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv

from .exceptions import SingularityError
from .states import ChainState, ChainStates, JointState

__all__ = [
    "gravity_terms",
    "inverse_dynamics",
    "inverse_dynamics_along",
    "joint_space_terms",
    "mass_and_bias",
    "task_space_terms",
]


def mass_and_bias(model: pin.Model, data: pin.Data, state: JointState | ChainState):
    """Reduced mass matrix and bias of the independent coordinates (what forward dynamics needs).

    Returns:
        M_ind: S^T M S [kg m^2 ...], shape (n_ind, n_ind), symmetric positive definite.
        h_ind: S^T rnea(q, v, Sdot v_ind): velocity and gravity terms [N m], shape (n_ind,).
    """
    S = state.S
    M_ind = S.T @ pin.crba(model, data, state.q) @ S
    h_ind = S.T @ pin.rnea(model, data, state.q, state.v, state.drift)
    return M_ind, h_ind


def joint_space_terms(model: pin.Model, data: pin.Data, state: JointState | ChainState):
    """:func:`mass_and_bias` and the gravity terms g_ind = S^T g(q) [N m], shape (n_ind,)."""
    M_ind, h_ind = mass_and_bias(model, data, state)
    return M_ind, h_ind, gravity_terms(model, data, state)


def gravity_terms(model: pin.Model, data: pin.Data, state: JointState | ChainState) -> np.ndarray:
    """g_ind = S^T g(q) [N m], shape (n_ind,)."""
    return state.S.T @ pin.computeGeneralizedGravity(model, data, state.q)


def inverse_dynamics(model: pin.Model, data: pin.Data, state: JointState | ChainState, a_ind: np.ndarray) -> np.ndarray:
    """Independent-joint torques tau_ind = S^T rnea(q, S v_ind, S a_ind + Sdot v_ind) [N m], shape (n_ind,)."""
    a = state.S @ a_ind + state.drift
    return state.S.T @ pin.rnea(model, data, state.q, state.v, a)


def inverse_dynamics_along(model: pin.Model, data: pin.Data, states: ChainStates, a_ind: np.ndarray) -> np.ndarray:
    """:func:`inverse_dynamics` along N states: one RNEA per sample, the projections done for
    all at once [N m], shape (N, n_ind).

    Args:
        states: from :meth:`~haptic_pin.kinematics.ClosedChain.states`.
        a_ind: independent accelerations [rad/s^2], shape (N, n_ind).
    """
    S = states.S
    a = np.einsum("kij,kj->ki", S, a_ind) + states.drift
    rnea = pin.rnea
    tau = np.array([rnea(model, data, q, v, ak) for q, v, ak in zip(states.q, states.v, a)]).reshape(a.shape)
    return np.einsum("kji,kj->ki", S, tau)


_EYE = {}


def task_space_terms(model: pin.Model, data: pin.Data, state: ChainState):
    """Task-space M_m, V_m, G_m of Eq. 3-5 at a state (see the module docstring).

    Computed through Y = J^-T S^T (task wrench per tree torque, shape (n_task, nv)), which folds
    the reduction to independent coordinates and the map to task space into one product:
    M_m = Y M Y^T, G_m = Y g, V_m = Y h - G_m - M_m Jdot v.

    Raises:
        SingularityError: J is singular there (a serial singularity); carries q and the tool point.

    Returns:
        M_m: shape (n_task, n_task) [kg, kg m, kg m^2 blocks].
        V_m: shape (n_task,) [N, N m].
        G_m: shape (n_task,) [N, N m].
    """
    n = state.jacobian.shape[0]
    eye = _EYE.get(n)
    if eye is None:
        eye = _EYE[n] = np.eye(n)
    # J^-T from LAPACK directly (~1 us; numpy.linalg ~4 us)
    _, _, jac_inv_t, info = dgesv(state.jacobian.T, eye)
    if info != 0:
        position = np.asarray(state.position_tool_in_world, dtype=float).copy()
        raise SingularityError(
            f"the task Jacobian is singular at q = {np.round(state.q, 4).tolist()} (tool at "
            f"{np.round(position, 4).tolist()} m): the tool cannot move in every task direction",
            q=np.array(state.q, dtype=float),
            position=position,
        )
    y = jac_inv_t @ state.S.T
    M_m = y @ pin.crba(model, data, state.q) @ y.T
    G_m = y @ pin.computeGeneralizedGravity(model, data, state.q)
    V_m = y @ pin.rnea(model, data, state.q, state.v, state.drift) - G_m - M_m @ state.jacobian_dot_v
    return M_m, V_m, G_m
