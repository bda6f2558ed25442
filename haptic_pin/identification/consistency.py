"""Physical consistency of standard parameters (Wensing, Kim & Slotine 2017): a set is consistent
when each body's mass is positive and its 4x4 pseudo-inertia [[Sigma, h], [h^T, m]]
(Sigma = tr(I)/2 1 - I, I at the body frame origin, h = m c) is positive definite, and the
armature and friction coefficients are >= 0. The base parameters fix only K theta: the plain fit
is completed to standard parameters by the smallest change of the nominal (CAD) ones, relative to
their scale, that matches it (:func:`complete`); the consistent fit (:func:`consistent_fit`) solves
the weighted least squares over standard parameters built from a log-Cholesky factor of each
body's pseudo-inertia, J = U U^T with U upper triangular of positive (exponentiated) diagonal
(Rucker & Wensing 2022), the others exponentials (> 0), plus a weak prior on those coordinates
pulling the unidentifiable directions to the nominal bodies (``scipy.optimize.least_squares``,
Levenberg-Marquardt). Used by :func:`haptic_pin.identification.estimation.fit`.

Dynamic parameters of a body: 10 in Pinocchio's order (m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz).
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

from .base import BaseParameters

__all__ = ["complete", "consistency_violations", "consistent_fit", "from_log_cholesky", "log_cholesky",
           "parameter_scales", "pseudo_inertia"]


def pseudo_inertia(p: np.ndarray) -> np.ndarray:
    """4x4 pseudo-inertia of 10 dynamic parameters (Pinocchio's order)."""
    m, h = p[0], p[1:4]
    inertia = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    sigma = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    out = np.empty((4, 4))
    out[:3, :3], out[:3, 3], out[3, :3], out[3, 3] = sigma, h, h, m
    return out


def _dynamic_from_pseudo(J: np.ndarray) -> np.ndarray:
    sigma, h, m = J[:3, :3], J[:3, 3], J[3, 3]
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array([m, *h, inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2], inertia[1, 2], inertia[2, 2]])


def consistency_violations(reg, theta: np.ndarray, relative: float = 1e-9) -> tuple[str, ...]:
    """What makes a standard parameter vector physically inconsistent (module docstring):
    names of bodies with a non-positive mass or a pseudo-inertia not positive definite, and
    negative armature or friction coefficients. Empty when consistent."""
    out = []
    for b, body in enumerate(reg.bodies):
        p = theta[10 * b : 10 * b + 10]
        J = pseudo_inertia(p)
        eig = np.linalg.eigvalsh(J)
        if p[0] <= 0:
            out.append(f"{body}: mass {p[0]:.3g} kg <= 0")
        elif eig[0] <= relative * max(eig[-1], 1e-300):
            out.append(f"{body}: pseudo-inertia not positive definite (smallest eigenvalue {eig[0]:.3g})")
    for name, value in zip(reg.names[reg.n_inertial :], theta[reg.n_inertial :]):
        if value < 0:
            out.append(f"{name} = {value:.3g} < 0")
    return tuple(out)


def parameter_scales(reg, theta0: np.ndarray) -> np.ndarray:
    """A magnitude per standard parameter (for the completion and the prior)."""
    floor = {"m": 1e-2, "mc": 1e-3}
    out = np.empty(reg.n_params)
    for i, name in enumerate(reg.names):
        kind = name.split(".")[-1]
        if i < reg.n_inertial:
            f = floor["m"] if kind == "m" else floor["mc"] if kind.startswith("mc") else 1e-5
        else:
            f = {"armature": 1e-5, "coulomb": 1e-3, "viscous": 1e-5}[kind]
        out[i] = max(abs(theta0[i]), f)
    return out


def complete(base: BaseParameters, theta_b: np.ndarray, theta0: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The standard parameters closest to theta0 (relative to ``scale``) with K theta = theta_b."""
    K = base.K
    D2 = scale**2
    lhs = (K * D2) @ K.T
    return theta0 + D2 * (K.T @ np.linalg.solve(lhs, theta_b - K @ theta0))


def log_cholesky(J: np.ndarray) -> np.ndarray:
    """10 log-Cholesky parameters of a positive-definite pseudo-inertia J = U U^T, U upper."""
    P = np.eye(4)[::-1]
    U = P @ np.linalg.cholesky(P @ J @ P) @ P
    alpha = np.log(U[3, 3])
    Un = U / U[3, 3]
    return np.array([alpha, *np.log(np.diag(Un)[:3]), Un[0, 1], Un[1, 2], Un[0, 2], Un[0, 3], Un[1, 3], Un[2, 3]])


def from_log_cholesky(x: np.ndarray) -> np.ndarray:
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = x
    U = np.exp(alpha) * np.array(
        [[np.exp(d1), s12, s13, t1], [0.0, np.exp(d2), s23, t2], [0.0, 0.0, np.exp(d3), t3], [0.0, 0.0, 0.0, 1.0]]
    )
    return _dynamic_from_pseudo(U @ U.T)


def consistent_fit(base, R, z, theta_start, theta0, scale, prior_weight):
    """Weighted LS over log-Cholesky bodies, the armature and friction as exponentials (> 0), by
    Levenberg-Marquardt from the plain fit's completion made positive definite (module
    docstring); returns standard parameters."""
    reg = base.regressor
    nb, n_lc = len(reg.bodies), reg.n_inertial
    x_bodies = []
    for b in range(nb):
        w, V = np.linalg.eigh(pseudo_inertia(theta_start[10 * b : 10 * b + 10]))
        J = (V * np.maximum(w, 1e-6 * max(w[-1], 1e-12))) @ V.T  # nearest positive definite
        x_bodies.append(log_cholesky(J))
    rest = theta_start[n_lc:]
    floor = 1e-6 * scale[n_lc:]
    x0 = np.concatenate((np.concatenate(x_bodies), np.log(np.maximum(rest, floor))))
    # the prior, in these coordinates: the nominal bodies' log-Cholesky factors (interior points:
    # a prior on theta would pull the unidentified directions onto the cone's boundary, where
    # the logarithms run off to -inf and the iteration stalls)
    x_prior = np.concatenate(
        [log_cholesky(pseudo_inertia(theta0[10 * b : 10 * b + 10])) for b in range(nb)]
        + [np.log(np.maximum(theta0[n_lc:], scale[n_lc:]))]
    )
    A = R @ base.K  # the data residual is A theta(x) - z

    def theta_of(x):
        return np.concatenate([from_log_cholesky(x[10 * b : 10 * b + 10]) for b in range(nb)] + [np.exp(x[n_lc:])])

    def residual(x):
        with np.errstate(over="ignore", invalid="ignore"):
            r = np.concatenate((A @ theta_of(x) - z, prior_weight * (x - x_prior)))
        return np.where(np.isfinite(r), r, 1e300)

    def jacobian(x):  # d theta / dx: 10 x 10 blocks per body (central differences), exp for the rest
        dtheta = np.zeros((len(x), len(x)))
        dtheta[n_lc:, n_lc:] = np.diag(np.exp(x[n_lc:]))
        h = 1e-7
        for b in range(nb):
            xb = x[10 * b : 10 * b + 10]
            for j in range(10):
                e = np.zeros(10)
                e[j] = h
                block = from_log_cholesky(xb + e) - from_log_cholesky(xb - e)
                dtheta[10 * b : 10 * b + 10, 10 * b + j] = block / (2 * h)
        with np.errstate(over="ignore", invalid="ignore"):
            out = np.vstack((A @ dtheta, prior_weight * np.eye(len(x))))
        return np.where(np.isfinite(out), out, 0.0)

    sol = scipy.optimize.least_squares(
        residual, x0, jac=jacobian, method="lm", ftol=1e-14, xtol=1e-14, gtol=1e-14, max_nfev=400
    )
    return theta_of(sol.x)
