"""Estimation: from recorded motion and torques to the base parameters, their uncertainty, a
physically consistent set of standard parameters, and the drive gains.

Pre-processing (:func:`preprocess`): the encoder angles and the commanded torques through the
same zero-phase Butterworth low-pass (``scipy.signal.filtfilt``: "parallel filtering", so that
both sides of tau = W theta see the same filter), velocities and accelerations from the filtered
angles by Savitzky-Golay differentiation (``savgol_filter``), the filters' edges trimmed, samples
near a current-limit hit dropped, then decimation (the signal is already low-passed, so taking
every k-th sample does not alias). Ideal-sensor data (exact v, a recorded) skip the filters.

Least squares (:func:`fit`): y = W_b theta_b with y = gain x tau_cmd stacked over samples and
joints. Ordinary LS first; then weighted LS (Gautier & Poignet 2001), each joint's rows divided
by the standard deviation of its OLS residual, sigma_j. Each base parameter's relative standard
deviation is 100 sqrt(C_ii) / |theta_i| [%], C the covariance of the estimate:

- ``covariance="hac"`` (the default): the sandwich C = (X^T X)^-1 S (X^T X)^-1 of the weighted
  rows X with S the Newey-West (1987) long-run covariance of the scores summed over the joints at
  each sample, g_t = sum_j x_tj e_tj (Driscoll & Kraay 1998: joints correlated with each other at
  one instant and over time), Bartlett weights up to ``hac_lags`` samples
  (``statsmodels.stats.sandwich_covariance.S_hac_simple``). The textbook sigma^2 (X^T X)^-1
  (Gautier & Khalil 1990; Swevers et al. 1997) assumes independent residuals; here they are not:
  the torques and angles are low-passed (the zero-phase filter's impulse response spans ~1/f_c)
  and decimated less than the filter's reach, and what the model misses (the encoders'
  quantisation differentiated twice, the sign's width at a reversal, the tracking law's response)
  recurs over a fraction of the excitation's period. Pintelon & Schoukens (2012, System
  Identification: A Frequency Domain Approach, ch. 2 and 17) make the same point for a
  periodic excitation: the noise covariance must be estimated with the data's correlation, not
  assumed white. The default lag is Andrews' (1991, Econometrica 59, 817-858, Eq. 6.4) plug-in for
  the Bartlett kernel from AR(1) fits of the scores, bounded below by the filter's reach
  (rate / (cut-off x decimation) samples) and above by a tenth of the record.
- ``covariance="iid"``: sigma^2 (X^T X)^-1 (independent residuals; 3-5 x too small here).

Physical consistency: a set of standard parameters is consistent when each body's mass is
positive and its 4x4 pseudo-inertia [[Sigma, h], [h^T, m]] (Sigma = tr(I)/2 1 - I, I at the body
frame origin, h = m c) is positive definite (Wensing, Kim & Slotine 2017), and the armature and
friction coefficients are >= 0. The base parameters fix only K theta; the plain fit is completed
to standard parameters by the smallest change of the nominal (CAD) ones, relative to their scale,
that matches it, and that completion is checked. When it fails (or always, on request) the
consistent fit solves the same weighted least squares over standard parameters built from a
log-Cholesky factor of each body's pseudo-inertia, J = U U^T with U upper triangular of positive
(exponentiated) diagonal (Rucker & Wensing 2022), the others exponentials (> 0), plus a weak prior
on those coordinates pulling the unidentifiable directions to the nominal (CAD) bodies
(``scipy.optimize.least_squares``, Levenberg-Marquardt).

Drive gains (:func:`drive_gains`): motion alone cannot separate a gain error from the inertial
parameters — tau_true = G tau_cmd = W theta is solved as well by theta / G — so the gains come
from the F/T sensor: at a clamped pose, for pushes p against the fixture,
J^T (F_p - F_0) = G (tau_cmd,p - tau_cmd,0), in which gravity, the sensor's bias and the nominal
model cancel; per joint a one-parameter least squares.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from ..exceptions import IdentificationError
from ._threads import single_blas_thread
from .base import BaseParameters
from .experiment import ExperimentData, FixtureData

__all__ = [
    "FitResult",
    "ProcessedData",
    "andrews_lags",
    "consistency_violations",
    "drive_gains",
    "fit",
    "hac_covariance",
    "predict_torques",
    "preprocess",
]


@dataclass(frozen=True)
class ProcessedData:
    """Filtered, differentiated, decimated samples, M of them."""

    time: np.ndarray
    """[s], shape (M,)."""
    q: np.ndarray
    """[rad], shape (M, n_ind)."""
    v: np.ndarray
    """[rad/s], shape (M, n_ind)."""
    a: np.ndarray
    """[rad/s^2], shape (M, n_ind)."""
    tau: np.ndarray
    """Commanded torques, filtered like q [N m], shape (M, n_ind)."""
    coulomb: np.ndarray | None = None
    """The Coulomb columns tanh(v / v_s) passed through the same zero-phase filter as the torques,
    shape (M, n_ind) (None: computed from v). The friction torque steps at each reversal; the
    filtered torque holds the filtered step, not the step of the filtered velocity."""
    rows: np.ndarray | None = None
    """Which (sample, joint) rows the fit uses, shape (M, n_ind) bool (None: all): see
    ``stiction_speed`` of :func:`preprocess`. Predictions and errors are of every row."""
    reach: float = 0.0
    """The low-pass filter's reach in processed samples, rate / (cut-off x decimation) (0: not
    filtered): how far apart two samples still share filtered noise."""


def preprocess(
    data: ExperimentData,
    mech,
    friction_velocity: float = 1e-3,
    sign_velocity: float = 0.003,
    cutoff: float = 4.0,
    decimate: int = 10,
    window: float = 0.025,
    trim: float = 0.5,
    saturation_fraction: float = 0.95,
    stiction_speed: float = 0.0,
    hold: bool = True,
) -> ProcessedData:
    """Filter, differentiate and decimate a recording (module docstring).

    Args:
        friction_velocity: v_s of the Coulomb model [rad/s].
        sign_velocity: for filtered data, the Coulomb columns use tanh(v / max(v_s, this))
            [rad/s]: a sign sharper than the filtered velocity's uncertainty flickers where the
            joint dwells at rest (where the friction torque is whatever stiction holds, not +-c);
            a wider one misses the step at a clean reversal.
        cutoff: Butterworth (4th order, zero phase) cut-off [Hz]; a few times the excitation's
            highest harmonic (0.8 Hz by default) keeps the motion and drops the quantisation
            noise. Choose both on estimation data
            (:func:`~haptic_pin.identification.selection.select_preprocessing`): on a joint whose
            torque is mostly friction they move the error a lot.
        decimate: keep every ``decimate``-th sample.
        window: Savitzky-Golay window [s] (polynomial order 4).
        trim: seconds dropped at both ends (filter edges).
        saturation_fraction: samples with |tau_cmd| above this fraction of a drive's peak joint
            torque (or flagged saturated), and 20 ms around them, are dropped.
        stiction_speed: [rad/s]; a joint's rows within the filter's reach, 1/cutoff [s], of a
            sample where its estimated |v| is below this are left out of the fit
            (:attr:`ProcessedData.rows`): where a joint may stick, its friction is whatever holds
            it, not +-c, and the zero-phase filter spreads that over its neighbours. 0: every row.
        hold: each command was held over the period after its sample (the zero-order hold of a
            sampled law's drives: the simulated device's and a real one's): the torques are
            aligned to the sample times as (tau_(k-1) + tau_k) / 2 before filtering, the half
            period a hold delays them by (unaligned, a 1 kHz record's torques lead the motion
            they cause by 0.5 ms: over 3 hidden truths the rms error / sigma fell from 6.1 to
            2.3 with the alignment). False: each torque acts at its sample. (Ideal-sensor data,
            whose acceleration is the one under the sample's torque, are never shifted.)

    Raises:
        IdentificationError: too few samples remain.
    """
    rate = data.rate
    dt = 1.0 / rate
    q, tau = np.asarray(data.q, float), np.asarray(data.tau, float)
    if data.v is not None and data.a is not None:
        v, a = np.asarray(data.v, float), np.asarray(data.a, float)
        coulomb = None
        keep = np.ones(len(q), dtype=bool)
        reach = 0  # (nothing filtered)
    else:
        nyquist = 0.5 * rate
        if cutoff >= nyquist:
            raise IdentificationError(f"the filter cut-off {cutoff} Hz is above the data's Nyquist frequency")
        b, a_coef = scipy.signal.butter(4, cutoff / nyquist)
        if len(q) <= 3 * max(len(b), len(a_coef)) + 10:
            raise IdentificationError(f"only {len(q)} samples: too short to filter")
        if hold:
            tau = np.concatenate((tau[:1], 0.5 * (tau[1:] + tau[:-1])))
        q = scipy.signal.filtfilt(b, a_coef, q, axis=0)
        tau = scipy.signal.filtfilt(b, a_coef, tau, axis=0)
        n_win = max(7, int(round(window * rate)) | 1)
        v = scipy.signal.savgol_filter(q, n_win, 4, deriv=1, delta=dt, axis=0)
        a = scipy.signal.savgol_filter(q, n_win, 4, deriv=2, delta=dt, axis=0)
        coulomb = scipy.signal.filtfilt(b, a_coef, np.tanh(v / max(friction_velocity, sign_velocity)), axis=0)
        n_trim = int(round(trim * rate))
        reach = int(round(rate / cutoff))
        keep = np.zeros(len(q), dtype=bool)
        keep[n_trim : len(q) - n_trim] = True
    peak = np.array([act.peak_joint_torque for act in mech.actuators])
    hit = np.any(np.abs(data.tau) >= saturation_fraction * peak, axis=1)
    if data.saturated is not None:
        hit |= data.saturated
    if hit.any():
        spread = int(round(0.02 * rate))
        hit = np.convolve(hit.astype(float), np.ones(2 * spread + 1), mode="same") > 0
        keep &= ~hit
    index = np.flatnonzero(keep)[:: max(1, int(decimate))]
    if len(index) < 20:
        raise IdentificationError(f"only {len(index)} usable samples remain after filtering and trimming")
    rows = None
    if stiction_speed > 0:
        slow = (np.abs(v) < stiction_speed).astype(float)
        rows = scipy.signal.oaconvolve(slow, np.ones((2 * reach + 1, 1)), mode="same", axes=0)[index] < 0.5
    return ProcessedData(
        data.time[index],
        q[index],
        v[index],
        a[index],
        tau[index],
        None if coulomb is None else coulomb[index],
        rows,
        reach / max(1, int(decimate)),
    )


@dataclass(frozen=True)
class FitResult:
    """An identified model: base parameters with uncertainty, consistent standard parameters."""

    base: BaseParameters
    theta_base: np.ndarray
    """Base parameters (WLS), shape (r,)."""
    sigma_percent: np.ndarray
    """Relative standard deviation of each base parameter [%], shape (r,)."""
    theta_base_ols: np.ndarray
    """The OLS estimate, shape (r,)."""
    theta: np.ndarray
    """Consistent standard parameters, shape (n_params,) (those the model is rebuilt from)."""
    consistent_plain: bool
    """Whether the plain (WLS) fit's completion was physically consistent."""
    violations_plain: tuple[str, ...]
    """What was wrong with it (empty if consistent)."""
    gain: np.ndarray
    """Drive gains used (true torque / commanded), shape (n_ind,)."""
    cond: float
    """cond of the column-scaled base regressor of the data [-]."""
    joint_sigma: np.ndarray
    """OLS residual std per joint [N m], shape (n_ind,)."""
    samples: int
    covariance: np.ndarray | None = None
    """The covariance of ``theta_base`` used for ``sigma_percent``, shape (r, r)."""
    sigma_percent_iid: np.ndarray | None = None
    """The relative standard deviations independent residuals would give [%], shape (r,)."""
    hac_lags: int = 0
    """The Newey-West lags of the covariance [samples] (0: independent residuals)."""

    @property
    def theta_base_consistent(self) -> np.ndarray:
        """K theta of the consistent standard parameters, shape (r,)."""
        return self.base.from_standard(self.theta)


def _stack(base: BaseParameters, d: ProcessedData, W: np.ndarray | None = None):
    """The base regressor along processed data, shape (M, n_ind, r); ``W`` the full regressor
    along the same (q, v, a) if already computed (its Coulomb columns are overwritten)."""
    reg = base.regressor
    W = reg.along(d.q, d.v, d.a) if W is None else W
    if d.coulomb is not None:
        n = reg.n_ind
        diag = np.arange(n)
        W[:, diag, reg.n_inertial + n + diag] = d.coulomb
    return base.reduce(W)  # (M, n_ind, r)


def predict_torques(base: BaseParameters, theta_base: np.ndarray, d: ProcessedData, gain=None) -> np.ndarray:
    """Commanded torques predicted by a model, W_b theta_b / gain [N m], shape (M, n_ind)."""
    tau = _stack(base, d) @ theta_base
    return tau if gain is None else tau / np.asarray(gain)


IDENTIFIABLE = 1e-4
"""A base parameter is taken as determined by the data when its pivot in the QR decomposition of
the data's base regressor (columns scaled to unit norm) is at least this fraction of the first,
|R_ii| >= 1e-4 |R_00|; below, the data leave it to the noise (cond of the scaled regressor above
~1e4; the designed excitations give ~1e2)."""


def _identifiability(base: BaseParameters, Wb: np.ndarray, tolerance: float = IDENTIFIABLE):
    """Raise IdentificationError naming the base parameters the stacked rows leave undetermined
    (see :data:`IDENTIFIABLE`); returns cond of the scaled regressor."""
    norms = np.linalg.norm(Wb, axis=0)
    names = base.names
    dead = np.flatnonzero(norms <= 1e-12 * norms.max())
    live = np.flatnonzero(norms > 1e-12 * norms.max())
    _, R, perm = scipy.linalg.qr(Wb[:, live] / norms[live], mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    weak = live[perm[np.flatnonzero(diag < tolerance * diag[0])]] if len(diag) else live
    bad = sorted(set(dead.tolist()) | set(np.atleast_1d(weak).tolist()))
    if bad:
        shown = [names[i].split(" ")[0] for i in bad]
        raise IdentificationError(
            f"the data cannot identify {len(bad)} base parameter(s): {', '.join(shown[:8])}"
            f"{' ...' if len(shown) > 8 else ''} (motion too short, too few harmonics, or a joint that does not move)",
            tuple(names[i] for i in bad),
        )
    s = np.linalg.svd(Wb / norms, compute_uv=False)
    return float(s[0] / s[-1])


# ---------------------------------------------------------------------- consistency
def _pseudo_inertia(p: np.ndarray) -> np.ndarray:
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
        J = _pseudo_inertia(p)
        eig = np.linalg.eigvalsh(J)
        if p[0] <= 0:
            out.append(f"{body}: mass {p[0]:.3g} kg <= 0")
        elif eig[0] <= relative * max(eig[-1], 1e-300):
            out.append(f"{body}: pseudo-inertia not positive definite (smallest eigenvalue {eig[0]:.3g})")
    for name, value in zip(reg.names[reg.n_inertial :], theta[reg.n_inertial :]):
        if value < 0:
            out.append(f"{name} = {value:.3g} < 0")
    return tuple(out)


def _scales(reg, theta0: np.ndarray) -> np.ndarray:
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


def _complete(base: BaseParameters, theta_b: np.ndarray, theta0: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The standard parameters closest to theta0 (relative to ``scale``) with K theta = theta_b."""
    K = base.K
    D2 = scale**2
    lhs = (K * D2) @ K.T
    return theta0 + D2 * (K.T @ np.linalg.solve(lhs, theta_b - K @ theta0))


def _log_cholesky(J: np.ndarray) -> np.ndarray:
    """10 log-Cholesky parameters of a positive-definite pseudo-inertia J = U U^T, U upper."""
    P = np.eye(4)[::-1]
    U = P @ np.linalg.cholesky(P @ J @ P) @ P
    alpha = np.log(U[3, 3])
    Un = U / U[3, 3]
    return np.array([alpha, *np.log(np.diag(Un)[:3]), Un[0, 1], Un[1, 2], Un[0, 2], Un[0, 3], Un[1, 3], Un[2, 3]])


def _from_log_cholesky(x: np.ndarray) -> np.ndarray:
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = x
    U = np.exp(alpha) * np.array(
        [[np.exp(d1), s12, s13, t1], [0.0, np.exp(d2), s23, t2], [0.0, 0.0, np.exp(d3), t3], [0.0, 0.0, 0.0, 1.0]]
    )
    return _dynamic_from_pseudo(U @ U.T)


def _consistent_fit(base, R, z, theta_start, theta0, scale, prior_weight):
    """Weighted LS over log-Cholesky bodies, the armature and friction as exponentials (> 0), by
    Levenberg-Marquardt from the plain fit's completion made positive definite (module
    docstring); returns standard parameters."""
    reg = base.regressor
    nb, n_lc = len(reg.bodies), reg.n_inertial
    x_bodies = []
    for b in range(nb):
        w, V = np.linalg.eigh(_pseudo_inertia(theta_start[10 * b : 10 * b + 10]))
        J = (V * np.maximum(w, 1e-6 * max(w[-1], 1e-12))) @ V.T  # nearest positive definite
        x_bodies.append(_log_cholesky(J))
    rest = theta_start[n_lc:]
    floor = 1e-6 * scale[n_lc:]
    x0 = np.concatenate((np.concatenate(x_bodies), np.log(np.maximum(rest, floor))))
    # the prior, in these coordinates: the nominal bodies' log-Cholesky factors (interior points:
    # a prior on theta would pull the unidentified directions onto the cone's boundary, where
    # the logarithms run off to -inf and the iteration stalls)
    x_prior = np.concatenate(
        [_log_cholesky(_pseudo_inertia(theta0[10 * b : 10 * b + 10])) for b in range(nb)]
        + [np.log(np.maximum(theta0[n_lc:], scale[n_lc:]))]
    )
    A = R @ base.K  # the data residual is A theta(x) - z

    def theta_of(x):
        return np.concatenate([_from_log_cholesky(x[10 * b : 10 * b + 10]) for b in range(nb)] + [np.exp(x[n_lc:])])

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
                block = _from_log_cholesky(xb + e) - _from_log_cholesky(xb - e)
                dtheta[10 * b : 10 * b + 10, 10 * b + j] = block / (2 * h)
        with np.errstate(over="ignore", invalid="ignore"):
            out = np.vstack((A @ dtheta, prior_weight * np.eye(len(x))))
        return np.where(np.isfinite(out), out, 0.0)

    sol = scipy.optimize.least_squares(
        residual, x0, jac=jacobian, method="lm", ftol=1e-14, xtol=1e-14, gtol=1e-14, max_nfev=400
    )
    return theta_of(sol.x)


def andrews_lags(scores: np.ndarray) -> float:
    """Andrews' (1991, Eq. 6.4) plug-in bandwidth of the Bartlett kernel from AR(1) fits of each
    column of ``scores`` (shape (T, k), time along axis 0, equally weighted):
    1.1447 (alpha T)^(1/3), alpha = sum 4 rho^2 s^4 / ((1 - rho)^6 (1 + rho)^2) /
    sum s^4 / (1 - rho)^4, rho and s^2 each column's AR(1) coefficient and innovation variance
    [samples]."""
    x = scores - scores.mean(axis=0)
    lead, lag = x[1:], x[:-1]
    rho = np.clip(np.sum(lead * lag, axis=0) / np.maximum(np.sum(lag * lag, axis=0), 1e-300), -0.97, 0.97)
    s2 = np.mean((lead - rho * lag) ** 2, axis=0)
    num = np.sum(4.0 * rho**2 * s2**2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2))
    den = np.sum(s2**2 / (1.0 - rho) ** 4)
    alpha = num / max(den, 1e-300)
    return float(1.1447 * (alpha * len(x)) ** (1.0 / 3.0))


def hac_covariance(X: np.ndarray, e: np.ndarray, sample: np.ndarray, lags: int) -> np.ndarray:
    """The Driscoll-Kraay / Newey-West sandwich covariance of least squares (module docstring).

    Args:
        X: the rows, shape (R, r). e: their residuals, shape (R,).
        sample: each row's sample index (non-decreasing integers, equally spaced in time), shape (R,).
        lags: Bartlett lags [samples].

    Returns:
        C, shape (r, r) (with the degrees-of-freedom factor R / (R - r)).
    """
    from statsmodels.stats.sandwich_covariance import S_hac_simple, weights_bartlett

    R, r = X.shape
    labels, index = np.unique(sample, return_inverse=True)
    scores = np.zeros((len(labels), r))
    np.add.at(scores, index, X * e[:, None])
    S = S_hac_simple(scores, nlags=int(lags), weights_func=weights_bartlett)
    _, Rq = np.linalg.qr(X)
    Ri = scipy.linalg.solve_triangular(Rq, np.eye(r))
    bread = Ri @ Ri.T
    return bread @ S @ bread * (R / max(1, R - r))


def _least_squares(Wb: np.ndarray, y: np.ndarray, weighted: bool = True, rows: np.ndarray | None = None):
    """OLS, then (``weighted``) WLS with each joint's rows divided by its OLS residual's std
    (module docstring), of y = Wb theta, Wb shape (M, n_ind, r), y (M, n_ind) [N m], on the
    rows ``rows`` (shape (M, n_ind) bool; None: all).

    Returns:
        (theta_b, theta_ols, joint_sigma [N m] shape (n_ind,), the weighted rows used (R, r)
        and their right-hand side (R,)).
    """
    M, n, r = Wb.shape
    used = np.ones(M * n, dtype=bool) if rows is None else np.asarray(rows, dtype=bool).reshape(-1)
    joint = np.tile(np.arange(n), M)[used]
    W, y_flat = Wb.reshape(-1, r)[used], y.reshape(-1)[used]
    theta_ols, *_ = np.linalg.lstsq(W, y_flat, rcond=None)
    res = y_flat - W @ theta_ols
    count = np.bincount(joint, minlength=n)
    dof = np.maximum(1, count - int(np.ceil(r / n)))
    joint_sigma = np.sqrt(np.bincount(joint, res**2, minlength=n) / dof)
    if weighted:  # (sigma floored at 1e-9 of each joint's rms torque: noise-free data stay well scaled)
        rms = np.sqrt(np.bincount(joint, y_flat**2, minlength=n) / np.maximum(count, 1))
        weights = 1.0 / np.maximum(joint_sigma, 1e-9 * rms + 1e-300)[joint]
    else:
        weights = np.ones(len(y_flat))
    Ww, yw = W * weights[:, None], y_flat * weights
    theta_b = np.linalg.lstsq(Ww, yw, rcond=None)[0] if weighted else theta_ols
    return theta_b, theta_ols, joint_sigma, Ww, yw


def fit(
    base: BaseParameters,
    data: ProcessedData,
    theta_nominal: np.ndarray,
    gain=None,
    weighted: bool = True,
    force_consistent: bool = False,
    prior_weight: float = 0.1,
    consistent: bool = True,
    covariance: str = "hac",
    hac_lags: int | None = None,
    min_lags: float = 0.0,
) -> FitResult:
    """Identify the base parameters from processed data (module docstring).

    Args:
        base: the base parameters of the mechanism's regressor.
        data: from :func:`preprocess`.
        theta_nominal: the nominal (CAD) standard parameters, shape (n_params,): the completion's
            and the prior's reference for what the data cannot see.
        gain: drive gains (true torque / commanded), shape (n_ind,); None: 1 (then the
            parameters come out divided by the gain).
        weighted: WLS after OLS.
        force_consistent: run the consistent fit even when the plain one is consistent.
        consistent: False skips the consistent fit (``theta`` is then the plain fit's completion,
            consistent or not: a first look, e.g. for a friction estimate).
        prior_weight: weight of the prior on the log-Cholesky coordinates (order 1 each), per
            standard deviation of the weighted residual.
        covariance: "hac" (correlated residuals) or "iid" (module docstring).
        hac_lags: the Bartlett lags [samples]; None: Andrews' plug-in, at least ``min_lags``
            (:func:`preprocess` data: the filter's reach, ``data.reach``) and at most a tenth of
            the samples.

    Raises:
        IdentificationError: the data leave base parameters undetermined (names them).
    """
    if covariance not in ("hac", "iid"):
        raise IdentificationError(f"covariance must be 'hac' or 'iid', got {covariance!r}")
    with single_blas_thread():
        return _fit(base, data, theta_nominal, gain, weighted, force_consistent, prior_weight, consistent,
                    covariance, hac_lags)


def _fit(base, data, theta_nominal, gain, weighted, force_consistent, prior_weight, consistent, covariance,
         hac_lags) -> FitResult:
    reg = base.regressor
    n = reg.n_ind
    gain = np.ones(n) if gain is None else np.asarray(gain, dtype=float)
    Wb = _stack(base, data)  # (M, n, r)
    M = Wb.shape[0]
    rows = np.ones(Wb.shape[:2], dtype=bool) if data.rows is None else data.rows
    cond = _identifiability(base, Wb[rows])
    theta_b, theta_ols, joint_sigma, Ww, yw = _least_squares(Wb, data.tau * gain, weighted, rows)
    rw = yw - Ww @ theta_b
    s2 = float(rw @ rw) / max(1, len(yw) - base.rank)
    Q, R = np.linalg.qr(Ww)
    R_inv = scipy.linalg.solve_triangular(R, np.eye(base.rank))
    cov_iid = s2 * R_inv @ R_inv.T
    scale_b = np.maximum(np.abs(theta_b), 1e-300)
    sigma_iid = 100.0 * np.sqrt(np.diag(cov_iid)) / scale_b
    cov, lags = cov_iid, 0
    if covariance == "hac":
        sample = np.repeat(np.arange(M), n)[rows.reshape(-1)]
        if hac_lags is None:
            labels, index = np.unique(sample, return_inverse=True)
            scores = np.zeros((len(labels), base.rank))
            np.add.at(scores, index, Ww * rw[:, None])
            reach = float(getattr(data, "reach", 0.0) or 0.0)
            lags = int(np.ceil(min(max(andrews_lags(scores), reach), 0.1 * len(labels))))
        else:
            lags = int(hac_lags)
        cov = hac_covariance(Ww, rw, sample, lags)
    sigma_pct = 100.0 * np.sqrt(np.diag(cov)) / scale_b
    scale = _scales(reg, theta_nominal)
    completed = _complete(base, theta_b, theta_nominal, scale)
    violations = consistency_violations(reg, completed)
    theta = completed
    if (violations and consistent) or force_consistent:
        theta = _consistent_fit(base, R, Q.T @ yw, completed, theta_nominal, scale, prior_weight * np.sqrt(s2))
    return FitResult(base, theta_b, sigma_pct, theta_ols, theta, not violations, violations, gain, cond, joint_sigma, M,
                     cov, sigma_iid, lags)


def drive_gains(fixture: FixtureData, mech) -> tuple[np.ndarray, np.ndarray]:
    """Drive gains from fixture pushes (module docstring): per joint
    G_i = sum_p d_i,p s_i,p / sum_p s_i,p^2 with s = tau_cmd,p - tau_cmd,0 and d = J^T (F_p - F_0).

    Returns:
        (gain [-], its standard deviation [-]), shapes (n_ind,).

    Raises:
        IdentificationError: a joint was not pushed.
    """
    jac = mech.state(fixture.q_ind, np.zeros(mech.n_ind), False).jacobian
    s = fixture.tau[1:] - fixture.tau[0]
    d = (fixture.wrench[1:] - fixture.wrench[0]) @ jac
    ss = np.sum(s**2, axis=0)
    if np.any(ss == 0):
        raise IdentificationError("a joint was not pushed against the fixture: its drive gain is unknown")
    gain = np.sum(d * s, axis=0) / ss
    resid = d - s * gain
    dof = max(1, len(s) - 1)
    sigma = np.sqrt(np.sum(resid**2, axis=0) / dof / ss)
    return gain, sigma
