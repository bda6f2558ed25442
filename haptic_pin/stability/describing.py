"""The loop that runs with its Coulomb friction, by a describing function: each joint's friction
c tanh(v / v_s) replaced by its equivalent viscous damping at the joint velocity amplitude of the
least stable mode for a given swing at the tool (:func:`predict_with_coulomb`).
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ConfigError
from ..mechanism import Mechanism
from ..simulation.device import Drives
from .linearised import LinearisedLoop
from .operating import OperatingPoint, swing_row
from .prediction import predict

__all__ = ["coulomb_equivalent_damping", "predict_with_coulomb"]


def coulomb_equivalent_damping(coulomb: np.ndarray, friction_velocity: float, velocity_amplitude: np.ndarray):
    """Describing function of the simulator's Coulomb friction c tanh(v / v_s) for a sinusoidal
    joint velocity of amplitude V: the equivalent viscous damping [N m s/rad], shape like V,

        N(V) = (1 / (pi V)) int_0^2pi c tanh(V sin(theta) / v_s) sin(theta) d(theta),

    c / v_s for V << v_s, 4 c / (pi V) for V >> v_s (64-point Gauss-Legendre on [0, pi])."""
    nodes, weights = np.polynomial.legendre.leggauss(64)
    theta = 0.5 * np.pi * (nodes + 1.0)
    c = np.asarray(coulomb, dtype=float)[..., None]
    V = np.maximum(np.asarray(velocity_amplitude, dtype=float), 1e-300)[..., None]
    integrand = c * np.tanh(V * np.sin(theta) / friction_velocity) * np.sin(theta)
    return (2.0 / (np.pi * V[..., 0])) * (0.5 * np.pi * integrand @ weights)


def predict_with_coulomb(config, amplitude: float, mech=None, pose=None, k_range=(0.0, 20000.0),
                         iterations: int = 10) -> dict:
    """k_max [N/m] of the loop that runs with its Coulomb friction, for an oscillation of
    ``amplitude`` [m] of the tool along the environment's normal (the path's, a wall's; a
    describing-function analysis).

    The small-signal loop has no Coulomb friction (:func:`predict`); here each joint's Coulomb
    friction is replaced by its describing function at the joint velocity amplitude that the
    least stable mode at k_max has when the tool swings by ``amplitude`` — an equivalent viscous
    damping, added to the device's — and k_max is found again, until it settles. An oscillation of
    that amplitude decays below this k_max and grows above it (and then grows on: larger
    amplitudes see less friction damping); smaller ones are damped more.

    Returns:
        {"k_max_sampled", "equivalent_damping" (per joint [N m s/rad], (n_ind,)), "amplitude",
        "iterations", "mode", "pose"}; k_max None: stable to the top of the range.
    """
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise ConfigError(f"the oscillation amplitude must be a finite number > 0 m, got {amplitude}", "amplitude")
    mech = mech or Mechanism.from_config(config)
    drives = Drives(mech.actuators, config.device)
    base_viscous = np.asarray(config.device.viscous_friction, dtype=float)
    b_eq = np.zeros(mech.n_ind)
    k_max, point, mode, done = None, None, None, 0
    for done in range(1, iterations + 1):
        viscous = base_viscous + b_eq / drives.ratio**2  # (the config's viscous friction is at the motor shaft)
        cfg = config.replace({"device": {"viscous_friction": viscous.tolist()}})
        p = predict(cfg, mech, pose if point is None else point.pose, k_range, refine=False)
        point = p.operating_point
        k_new = p.k_max_sampled
        if k_new is None or k_new <= k_range[0]:
            k_max, mode = k_new, p.unstable_mode
            break
        shape = _mode_shape(p.linearised, k_new * (1 + 1e-6), mech, point, config)
        velocity = amplitude * np.abs(shape)
        b_new = coulomb_equivalent_damping(drives.coulomb, drives.friction_velocity, velocity)
        converged = k_max is not None and abs(k_new - k_max) <= 1e-3 * k_max
        k_max, mode, b_eq = k_new, p.unstable_mode, 0.5 * (b_eq + b_new) if done > 1 else b_new
        if converged:
            break
    return {"k_max_sampled": k_max, "equivalent_damping": b_eq, "amplitude": amplitude, "iterations": done,
            "mode": mode, "pose": point.pose}


def _mode_shape(lin: LinearisedLoop, k: float, mech, point: OperatingPoint, config) -> np.ndarray:
    """The least stable mode's joint velocity amplitudes per metre of tool swing along the
    environment's normal [rad/s per m], shape (n_ind,)."""
    _, v = lin.eigenmode(k)
    n = mech.n_ind
    swing = abs(swing_row(config, mech, point) @ v[:n])
    return v[n : 2 * n] / max(swing, 1e-300)
