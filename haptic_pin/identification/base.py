"""Base parameters: the combinations of the dynamic parameters that the torques determine.

Many of the 10 nb + 3 n_ind parameters of :class:`ClosedChainRegressor` never affect the
independent-joint torques (a body's parameters about a fixed axis, the loop's passive links
lumped with their neighbours). The identifiable combinations come from a QR decomposition with
column pivoting of the regressor stacked at random states, W P = Q R (Gautier 1990):
the numerical rank r is the number of |R_ii| > ``tolerance`` |R_00| (default 1e-9; the gap
on the paper's device is 6e-2 to 4e-15); the first r pivoted columns are the base columns, and
the others are combinations of them, W_2 = W_1 beta with beta = R_11^-1 R_12. Then

    W theta = W_1 theta_b,   theta_b = theta_1 + beta theta_2 = K theta,

with theta_1, theta_2 the parameters of the base and dependent columns and K, shape (r, n),
the map from the standard parameters to the base ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._threads import single_blas_thread
from ..exceptions import LoopClosureError, ModelError
from .regressor import ClosedChainRegressor

__all__ = ["BaseParameters", "base_parameters", "random_states"]


@dataclass(frozen=True)
class BaseParameters:
    """The base parameters of a regressor (see the module docstring)."""

    regressor: ClosedChainRegressor
    columns: np.ndarray
    """Indices of the base columns into the standard parameters, shape (r,)."""
    dependent: np.ndarray
    """Indices of the other columns, shape (n - r,)."""
    beta: np.ndarray
    """W[:, dependent] = W[:, columns] beta, shape (r, n - r)."""
    tolerance: float
    """Rank tolerance relative to |R_00| [-]."""
    diagonal: np.ndarray
    """|R_ii| / |R_00| of the pivoted QR, shape (n,) (the rank gap)."""

    @property
    def rank(self) -> int:
        return len(self.columns)

    @property
    def K(self) -> np.ndarray:
        """theta_b = K theta, shape (r, n)."""
        k = np.zeros((self.rank, self.regressor.n_params))
        k[np.arange(self.rank), self.columns] = 1.0
        k[:, self.dependent] = self.beta
        return k

    @property
    def names(self) -> tuple[str, ...]:
        """Each base parameter as its combination, e.g. ``"motor_left.Izz + 1*motor_left.armature"``."""
        names = self.regressor.names
        out = []
        for i, col in enumerate(self.columns):
            terms = [names[col]]
            for j, dep in enumerate(self.dependent):
                c = self.beta[i, j]
                if abs(c) > 1e-12:
                    terms.append(f"{c:+.6g}*{names[dep]}")
            out.append(" ".join(terms))
        return tuple(out)

    @property
    def unidentifiable(self) -> tuple[str, ...]:
        """Standard parameters that enter no base parameter (no effect on any torque)."""
        used = np.any(self.K != 0.0, axis=0)
        return tuple(n for n, u in zip(self.regressor.names, used) if not u)

    def from_standard(self, theta: np.ndarray) -> np.ndarray:
        """theta_b = K theta, shape (r,) (or (..., r) for (..., n))."""
        theta = np.asarray(theta, dtype=float)
        return theta[..., self.columns] + theta[..., self.dependent] @ self.beta.T

    def reduce(self, W: np.ndarray) -> np.ndarray:
        """The base regressor W_1 = W[..., columns], shape (..., r)."""
        return W[..., self.columns]


def random_states(mech, n: int, seed: int = 0, velocity: float = 1.0, acceleration: float = 5.0):
    """n random states of the closed chain: q_ind uniform in the joint limits (where the loops
    close in the assembly mode; others drawn again), v_ind ~ N(0, velocity) [rad/s], a_ind ~
    N(0, acceleration) [rad/s^2]. Returns (q_ind, v_ind, a_ind), shapes (n, n_ind).

    Raises:
        ModelError: fewer than half the draws close (limits too wide for the loops).
    """
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(mech.lower_limits), mech.lower_limits, -np.pi)
    hi = np.where(np.isfinite(mech.upper_limits), mech.upper_limits, np.pi)
    q = []
    tries = 0
    while len(q) < n:
        tries += 1
        if tries > 2 * n + 20:
            raise ModelError("random joint angles within the limits rarely close the loops")
        q_ind = rng.uniform(lo, hi)
        try:
            mech.chain.close(q_ind)
        except LoopClosureError:
            continue
        q.append(q_ind)
    q = np.array(q)
    return q, rng.normal(0.0, velocity, q.shape), rng.normal(0.0, acceleration, q.shape)


def base_parameters(regressor: ClosedChainRegressor, n_states: int = 200, seed: int = 0, tolerance: float = 1e-9):
    """The base parameters of ``regressor`` from its stack at ``n_states`` random states.

    Args:
        tolerance: numerical rank threshold on |R_ii| / |R_00| [-].

    Returns:
        :class:`BaseParameters`.
    """
    q, v, a = random_states(regressor.mech, n_states, seed)
    W = regressor.along(q, v, a).reshape(-1, regressor.n_params)
    with single_blas_thread():
        _, R, perm = scipy.linalg.qr(W, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    diag = np.concatenate((diag, np.zeros(regressor.n_params - len(diag)))) / diag[0]
    r = int(np.sum(diag > tolerance))
    beta = scipy.linalg.solve_triangular(R[:r, :r], R[:r, r:])
    beta[np.abs(beta) < 1e-10 * max(1.0, np.abs(beta).max(initial=0.0))] = 0.0
    # sorted base columns (standard order) read better; permute beta's rows with them
    order = np.argsort(perm[:r])
    return BaseParameters(regressor, perm[:r][order], perm[r:], beta[order], tolerance, diag)
