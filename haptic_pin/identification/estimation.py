"""Estimation: from recorded motion and torques to the base parameters, their uncertainty, a
physically consistent set of standard parameters, and the drive gains.

Pre-processing: :func:`haptic_pin.identification.preprocess.preprocess` (re-exported here).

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

Physical consistency (each body's pseudo-inertia positive definite; armature and friction
>= 0; Wensing, Kim & Slotine 2017): the plain fit is completed to standard parameters by the
smallest change of the nominal (CAD) ones that matches it, and that completion is checked; when it
fails (or always, on request) the consistent fit over log-Cholesky coordinates runs
(:mod:`haptic_pin.identification.consistency`).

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

from .._threads import single_blas_thread
from ..exceptions import IdentificationError
from .base import BaseParameters
from .consistency import complete, consistency_violations, consistent_fit, parameter_scales
from .experiment import FixtureData
from .preprocess import ProcessedData, preprocess

__all__ = [
    "FitResult",
    "ProcessedData",
    "andrews_lags",
    "check_identifiability",
    "consistency_violations",
    "drive_gains",
    "fit",
    "hac_covariance",
    "predict_torques",
    "preprocess",
    "stacked_base_regressor",
    "weighted_least_squares",
]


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


def stacked_base_regressor(base: BaseParameters, d: ProcessedData, W: np.ndarray | None = None):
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
    tau = stacked_base_regressor(base, d) @ theta_base
    return tau if gain is None else tau / np.asarray(gain)


IDENTIFIABLE = 1e-4
"""A base parameter is taken as determined by the data when its pivot in the QR decomposition of
the data's base regressor (columns scaled to unit norm) is at least this fraction of the first,
|R_ii| >= 1e-4 |R_00|; below, the data leave it to the noise (cond of the scaled regressor above
~1e4; the designed excitations give ~1e2)."""


def check_identifiability(base: BaseParameters, Wb: np.ndarray, tolerance: float = IDENTIFIABLE):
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


def weighted_least_squares(Wb: np.ndarray, y: np.ndarray, weighted: bool = True, rows: np.ndarray | None = None):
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
    Wb = stacked_base_regressor(base, data)  # (M, n, r)
    M = Wb.shape[0]
    rows = np.ones(Wb.shape[:2], dtype=bool) if data.rows is None else data.rows
    cond = check_identifiability(base, Wb[rows])
    theta_b, theta_ols, joint_sigma, Ww, yw = weighted_least_squares(Wb, data.tau * gain, weighted, rows)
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
    scale = parameter_scales(reg, theta_nominal)
    completed = complete(base, theta_b, theta_nominal, scale)
    violations = consistency_violations(reg, completed)
    theta = completed
    if (violations and consistent) or force_consistent:
        theta = consistent_fit(base, R, Q.T @ yw, completed, theta_nominal, scale, prior_weight * np.sqrt(s2))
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
