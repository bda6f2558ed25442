"""The closed chain's joint-torque regressor: torques linear in the dynamic parameters.

For the tree, Pinocchio's ``computeJointTorqueRegressor`` gives Y(q, v, a), shape (nv, 10 nb),
with rnea(q, v, a) = Y pi + armature * a, pi the 10 inertial parameters of each body in
Pinocchio's order ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (first moment
and inertia about the body's joint frame origin, in that frame [kg, kg m, kg m^2]). Pinocchio has
nothing for closed chains; with v = S v_ind and a = S a_ind + Sdot v_ind (see
:mod:`haptic_pin.dynamics`) the independent-joint torques are

    tau_ind = S^T Y(q, S v_ind, S a_ind + Sdot v_ind) pi + diag(a_ind) I_a
              + diag(tanh(v_ind / v_s)) c + diag(v_ind) b,

with I_a the armature (reflected rotor inertia) of each independent joint [kg m^2], c its Coulomb
friction [N m] and b its viscous friction [N m s/rad], both at the joint (the friction model of
:meth:`haptic_pin.simulation.device.Drives.friction`: c = N c_motor, b = N^2 b_motor). The full
parameter vector is ``[pi (10 nb), I_a (n_ind), c (n_ind), b (n_ind)]``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..exceptions import ModelError

__all__ = ["INERTIAL_NAMES", "ClosedChainRegressor"]

INERTIAL_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
"""Pinocchio's order of a body's 10 inertial parameters (``Inertia.toDynamicParameters``)."""


class ClosedChainRegressor:
    """tau_ind = W(q_ind, v_ind, a_ind) theta for a :class:`~haptic_pin.mechanism.Mechanism`.

    Args:
        mech: the mechanism (its tree, loops and independent joints; its inertias are not used).
        friction_velocity: v_s of the Coulomb model tanh(v / v_s) [rad/s]
            (``DeviceConfig.friction_velocity``).

    Attributes:
        names: parameter names, ``"<joint>.<param>"`` for each body (named after the joint that
            moves it), ``"<joint>.armature"``, ``".coulomb"``, ``".viscous"`` for each
            independent joint; shape (n_params,).
        n_inertial: 10 x number of bodies.
    """

    def __init__(self, mech, friction_velocity: float = 1e-3):
        if not np.isfinite(friction_velocity) or friction_velocity <= 0:
            raise ModelError(f"friction velocity must be > 0 rad/s, got {friction_velocity}")
        self.mech = mech
        self.model = mech.model
        self.data = self.model.createData()
        self.friction_velocity = float(friction_velocity)
        self.n_ind = mech.n_ind
        passive_armature = self.model.armature[mech.chain.idx_pas]
        if np.any(passive_armature != 0.0):
            raise ModelError("the regressor models armature on the independent joints only; a passive joint has some")
        bodies = list(self.model.names)[1:]
        self.bodies = tuple(bodies)
        self.n_inertial = 10 * len(bodies)
        self.names = tuple(f"{b}.{p}" for b in bodies for p in INERTIAL_NAMES) + tuple(
            f"{j}.{kind}" for kind in ("armature", "coulomb", "viscous") for j in mech.independent_joints
        )
        self.n_params = len(self.names)

    # ------------------------------------------------------------------ parameters
    def inertial_parameters(self, mech=None) -> np.ndarray:
        """The 10 nb inertial parameters of ``mech``'s model (default: this one's), shape (10 nb,)."""
        model = (mech or self.mech).model
        return np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)])

    def parameters(self, mech=None, coulomb=None, viscous=None) -> np.ndarray:
        """The full parameter vector of a mechanism (inertias, armature of its model) and the
        joint-side friction coefficients given (default 0), shape (n_params,).

        Args:
            coulomb: c per independent joint at the joint [N m], shape (n_ind,).
            viscous: b per independent joint at the joint [N m s/rad], shape (n_ind,).
        """
        mech = mech or self.mech
        zeros = np.zeros(self.n_ind)
        armature = mech.model.armature[mech.chain.idx_ind]
        return np.concatenate(
            (
                self.inertial_parameters(mech),
                armature,
                zeros if coulomb is None else np.asarray(coulomb, dtype=float),
                zeros if viscous is None else np.asarray(viscous, dtype=float),
            )
        )

    # ------------------------------------------------------------------ regressor
    def _extra_columns(self, v_ind: np.ndarray, a_ind: np.ndarray) -> np.ndarray:
        """Armature, Coulomb and viscous columns, shape (..., n_ind, 3 n_ind): diagonal blocks."""
        n = self.n_ind
        out = np.zeros(v_ind.shape[:-1] + (n, 3 * n))
        diag = np.arange(n)
        out[..., diag, diag] = a_ind
        out[..., diag, n + diag] = np.tanh(v_ind / self.friction_velocity)
        out[..., diag, 2 * n + diag] = v_ind
        return out

    def at_state(self, state, a_ind: np.ndarray) -> np.ndarray:
        """W at a state of the chain (a :class:`~haptic_pin.kinematics.JointState` or
        ``ChainState`` at v_ind), for independent accelerations a_ind [rad/s^2], shape (n_ind,).

        Returns:
            W, shape (n_ind, n_params) [N m per parameter unit].
        """
        a_ind = np.asarray(a_ind, dtype=float)
        v_ind = state.v[self.mech.chain.idx_ind]
        a = state.S @ a_ind + state.drift
        tree = pin.computeJointTorqueRegressor(self.model, self.data, state.q, state.v, a)
        return np.concatenate((state.S.T @ tree, self._extra_columns(v_ind, a_ind)), axis=1)

    def at(self, q_ind, v_ind, a_ind) -> np.ndarray:
        """W at (q_ind [rad], v_ind [rad/s], a_ind [rad/s^2]), shapes (n_ind,): shape (n_ind, n_params).

        Raises:
            LoopClosureError: the loops cannot close at q_ind.
        """
        mech = self.mech
        state = mech.chain.joint_state(mech._q_ind(q_ind), mech._v_ind(v_ind))
        return self.at_state(state, mech._v_ind(a_ind, "a_ind"))

    def along(self, q_ind, v_ind, a_ind, q_guess=None) -> np.ndarray:
        """W along N samples (shapes (N, n_ind)): one Pinocchio regressor per sample, the closure
        and the projections batched (:meth:`ClosedChain.states`).

        Args:
            q_guess: closed configurations near the samples, shape (N, nq) (optional).

        Returns:
            W, shape (N, n_ind, n_params).
        """
        q_ind, v_ind, a_ind = (np.asarray(x, dtype=float) for x in (q_ind, v_ind, a_ind))
        states = self.mech.chain.states(q_ind, v_ind, q_guess)
        return self.along_states(states, v_ind, a_ind)

    def along_states(self, states, v_ind: np.ndarray, a_ind: np.ndarray) -> np.ndarray:
        """:meth:`along` from the chain's states already computed, shape (N, n_ind, n_params)."""
        S = states.S
        a = np.einsum("kij,kj->ki", S, a_ind) + states.drift
        model, data, regressor = self.model, self.data, pin.computeJointTorqueRegressor
        tree = np.array([regressor(model, data, q, v, ak) for q, v, ak in zip(states.q, states.v, a)])
        tree = tree.reshape(len(a), model.nv, self.n_inertial)
        return np.concatenate((np.einsum("kji,kjp->kip", S, tree), self._extra_columns(v_ind, a_ind)), axis=2)
