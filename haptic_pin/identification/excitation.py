"""Excitation trajectories: finite Fourier series in the independent joints (Swevers et al. 1997),
optimised for the condition number of the base regressor.

Each independent joint follows

    q_i(t) = q0_i + sum_{l=1..L} [a_il / (w l)] sin(w l t) - [b_il / (w l)] cos(w l t),   w = 2 pi f0,

periodic with period 1/f0, so that the data can be averaged over periods and differentiated
exactly. The first harmonic's coefficients are fixed by the others so that the motion starts at
rest, v(0) = a(0) = 0 (sum_l a_il = 0, sum_l l b_il = 0): the device can start it from standstill.

Constraints, at ``n_check`` instants per period: every tree joint (independent and passive) within
its URDF limits less ``margin``; the loops closing in the assembly mode, away from the singularity
(|det| of the passive constraint Jacobian above ``det_fraction`` of its value at home);
|v_i| <= ``max_velocity``; the controller's model torques within ``torque_fraction`` of each
drive's peak torque. The objective is cond(W_b) of the base regressor stacked along the period,
its columns scaled to unit norm (a diagonal scaling of the parameters, so that the number measures
the motion and not the parameters' units).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.optimize

from .._threads import single_blas_thread
from ..exceptions import ConfigError, LoopClosureError
from .base import BaseParameters

__all__ = ["ExcitationDesign", "FourierTrajectory", "design_excitation", "excitation_cond", "random_excitation"]


@dataclass(frozen=True)
class FourierTrajectory:
    """A finite-Fourier-series joint trajectory (module docstring)."""

    f0: float
    """Base frequency [Hz] (period 1/f0)."""
    q0: np.ndarray
    """Offsets [rad], shape (n_ind,)."""
    a: np.ndarray
    """Sine coefficients [rad/s], shape (n_ind, L)."""
    b: np.ndarray
    """Cosine coefficients [rad/s], shape (n_ind, L)."""

    @property
    def period(self) -> float:
        return 1.0 / self.f0

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    @classmethod
    def from_free(cls, f0: float, q0, a_free, b_free) -> FourierTrajectory:
        """From the coefficients of harmonics 2..L (shapes (n_ind, L-1)); the first harmonic is
        set so that the motion starts at rest."""
        a_free, b_free = np.atleast_2d(a_free), np.atleast_2d(b_free)
        l = np.arange(2, a_free.shape[1] + 2)
        a1 = -a_free.sum(axis=1, keepdims=True)
        b1 = -(b_free * l).sum(axis=1, keepdims=True)
        return cls(float(f0), np.asarray(q0, dtype=float), np.hstack((a1, a_free)), np.hstack((b1, b_free)))

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q [rad], v [rad/s], a [rad/s^2] at times t [s], each shape (N, n_ind)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = 2.0 * np.pi * self.f0
        wl = w * np.arange(1, self.harmonics + 1)  # (L,)
        s, c = np.sin(np.outer(t, wl)), np.cos(np.outer(t, wl))  # (N, L)
        q = self.q0 + s @ (self.a / wl).T - c @ (self.b / wl).T
        v = c @ self.a.T + s @ self.b.T
        acc = -s @ (self.a * wl).T + c @ (self.b * wl).T
        return q, v, acc

    def to_dict(self) -> dict:
        return {"f0": self.f0, "q0": self.q0.tolist(), "a": self.a.tolist(), "b": self.b.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> FourierTrajectory:
        return cls(float(d["f0"]), np.asarray(d["q0"], float), np.asarray(d["a"], float), np.asarray(d["b"], float))


@dataclass(frozen=True)
class ExcitationDesign:
    """An optimised excitation and what the optimisation did."""

    trajectory: FourierTrajectory
    cond_before: float
    """cond of the column-scaled base regressor of the starting trajectory [-]."""
    cond_after: float
    """The same of the optimised trajectory [-]."""
    evaluations: int
    """Trajectory evaluations spent (every one checks the constraints; the best feasible is kept)."""


class _Checker:
    """Constraint violations and cond of a trajectory for one mechanism (shared warm starts)."""

    def __init__(self, base: BaseParameters, n_check, margin, max_velocity, torque_fraction, det_fraction):
        self.base, self.reg = base, base.regressor
        mech = self.mech = self.reg.mech
        self.n_check = n_check
        model = mech.model
        lo, hi = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
        limited = hi > lo
        self.lo, self.hi = np.where(limited, lo + margin, -np.inf), np.where(limited, hi - margin, np.inf)
        self.max_velocity = np.minimum(max_velocity, model.velocityLimit[mech.chain.idx_ind])
        self.max_torque = torque_fraction * np.array([a.peak_joint_torque for a in mech.actuators])
        chain = mech.chain
        q_home = chain.close(mech.home)
        # (the loop Jacobian at home from its own call: the compiled closure leaves the chain's
        # cached one unset, which made this 0 and the singularity constraint inactive)
        jac_home = chain.constraint_jacobian(q_home)[:, chain.idx_pas]
        self.det_min = det_fraction * abs(np.linalg.det(jac_home)) if chain._n_pas else 0.0

    def evaluate(self, traj: FourierTrajectory):
        """(violation >= 0 [-], cond); violation 0 means feasible; cond inf when the loops fail."""
        mech, chain = self.mech, self.mech.chain
        t = np.arange(self.n_check) / (self.n_check * traj.f0)
        q, v, a = traj.evaluate(t)
        viol = np.sum(np.maximum(0.0, np.abs(v) / self.max_velocity - 1.0) ** 2)
        try:
            chain.close(mech.home, chain._q_home)  # a failed far jump must not leave a bad warm start
            states = chain.states(q, v)
        except LoopClosureError:
            return viol + 1e3, np.inf
        qt = states.q
        span = np.where(np.isfinite(self.hi - self.lo), self.hi - self.lo, 1.0)
        viol += np.sum(np.maximum(0.0, (qt - self.hi) / span) ** 2 + np.maximum(0.0, (self.lo - qt) / span) ** 2)
        if chain._n_pas:
            # the closure held the loop's Jacobians per sample; re-evaluate their determinants
            dets = np.array([abs(np.linalg.det(chain.constraint_jacobian(qk)[:, chain.idx_pas])) for qk in qt])
            viol += np.sum(np.maximum(0.0, 1.0 - dets / self.det_min) ** 2)
        tau = mech.chain.inverse_dynamics_along(states, a)
        viol += np.sum(np.maximum(0.0, np.abs(tau) / self.max_torque - 1.0) ** 2)
        W = self.base.reduce(self.reg.along_states(states, v, a)).reshape(-1, self.base.rank)
        return float(viol), excitation_cond(W)


def excitation_cond(W_base: np.ndarray) -> float:
    """cond of a stacked base regressor (shape (rows, r)) with unit-norm columns [-]."""
    norms = np.linalg.norm(W_base, axis=0)
    if np.any(norms == 0.0):
        return np.inf
    s = np.linalg.svd(W_base / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else np.inf


def random_excitation(
    base: BaseParameters,
    f0: float = 0.2,
    harmonics: int = 4,
    seed: int = 0,
    n_check: int = 100,
    margin: float = 0.1,
    max_velocity: float = 3.0,
    torque_fraction: float = 0.5,
    det_fraction: float = 0.3,
    q0=None,
) -> FourierTrajectory:
    """A random feasible Fourier trajectory around home (or ``q0``): random coefficients, scaled
    down by bisection to the largest amplitude that meets the constraints (module docstring).

    Raises:
        ConfigError: no feasible amplitude found (limits too tight).
    """
    if harmonics < 2:
        raise ConfigError("an excitation needs at least 2 harmonics (the first one is fixed by the start at rest)")
    checker = _Checker(base, n_check, margin, max_velocity, torque_fraction, det_fraction)
    rng = np.random.default_rng(seed)
    mech = base.regressor.mech
    n = mech.n_ind
    centre = mech.home if q0 is None else np.asarray(q0, dtype=float)
    # coefficients in proportion to each joint's range, so that a long-range joint (the roll)
    # moves in proportion: the common scale is then set by the tightest constraint
    span = np.where(
        np.isfinite(mech.upper_limits - mech.lower_limits), mech.upper_limits - mech.lower_limits, 2 * np.pi
    )
    a_free, b_free = rng.normal(0.0, 1.0, (2, n, harmonics - 1)) * (0.5 * span)[:, None]

    def make(scale):
        return FourierTrajectory.from_free(f0, centre, scale * a_free, scale * b_free)

    lo, hi = 0.0, 4.0
    if checker.evaluate(make(hi))[0] == 0.0:
        return make(hi)
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        if checker.evaluate(make(mid))[0] == 0.0:
            lo = mid
        else:
            hi = mid
    if lo == 0.0:
        raise ConfigError("no feasible excitation amplitude around the start pose (limits too tight)")
    return make(0.97 * lo)


def design_excitation(
    base: BaseParameters,
    f0: float = 0.2,
    harmonics: int = 4,
    seed: int = 0,
    n_check: int = 100,
    margin: float = 0.1,
    max_velocity: float = 3.0,
    torque_fraction: float = 0.5,
    det_fraction: float = 0.3,
    max_evaluations: int = 1500,
    progress=None,
) -> ExcitationDesign:
    """A Fourier excitation optimised for cond(W_b) (module docstring).

    From :func:`random_excitation`, minimises log cond + 1e3 x the squared constraint violations
    over the offsets and the coefficients of harmonics 2..L with scipy's L-BFGS-B (finite
    differences), stopping after ``max_evaluations`` trajectory evaluations; returns the best
    feasible trajectory seen.

    Args:
        f0: base frequency [Hz]; harmonics: L. margin: to every joint limit [rad].
        max_velocity: [rad/s]. torque_fraction: of each drive's peak joint torque [-].
        progress: optional callable(n_evaluations) called now and then.
    """
    with single_blas_thread():
        return _design(
            base,
            f0,
            harmonics,
            seed,
            n_check,
            margin,
            max_velocity,
            torque_fraction,
            det_fraction,
            max_evaluations,
            progress,
        )


def _design(
    base, f0, harmonics, seed, n_check, margin, max_velocity, torque_fraction, det_fraction, max_evaluations, progress
) -> ExcitationDesign:
    start = random_excitation(base, f0, harmonics, seed, n_check, margin, max_velocity, torque_fraction, det_fraction)
    checker = _Checker(base, n_check, margin, max_velocity, torque_fraction, det_fraction)
    n, L = start.a.shape
    _, cond0 = checker.evaluate(start)
    x0 = np.concatenate((start.q0, start.a[:, 1:].ravel(), start.b[:, 1:].ravel()))
    best = {"x": x0, "cond": cond0, "n": 0}

    def unpack(x):
        return FourierTrajectory.from_free(
            f0, x[:n], x[n : n + n * (L - 1)].reshape(n, L - 1), x[n + n * (L - 1) :].reshape(n, L - 1)
        )

    class _Done(Exception):
        pass

    def objective(x):
        if best["n"] >= max_evaluations:
            raise _Done
        best["n"] += 1
        viol, cond = checker.evaluate(unpack(x))
        if progress is not None and best["n"] % 50 == 0:
            progress(best["n"])
        if viol == 0.0 and cond < best["cond"]:
            best["x"], best["cond"] = x.copy(), cond
        return (np.log(cond) if np.isfinite(cond) else 50.0) + 1e3 * viol

    try:
        scipy.optimize.minimize(objective, x0, method="L-BFGS-B", options={"maxfun": max_evaluations, "eps": 1e-4})
    except _Done:
        pass
    result = unpack(best["x"])
    return ExcitationDesign(replace(result), float(cond0), float(best["cond"]), best["n"])
