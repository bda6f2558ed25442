"""The 1-dof loop in sampled time: a zero-order hold on the device, a discrete controller and
virtual environment, an n-sample delay — and its stiffness margin k_max(T, delay).

At sample n (period T) the controller reads the device position X[n] (encoder) and the force
sensor F_sen[n], and computes

    F_des[n] = k X[n] + b (X[n] - X[n-1]) / T + m (X[n] - 2 X[n-1] + X[n-2]) / T^2   (backward differences)
    e[n]     = F_des[n] - F_sen[n]
    I[n]     = I[n-1] + T e[n]                                                       (backward Euler)
    u[n]     = F_des[n] + K_p e[n] + K_i I[n] + K_d (e[n] - e[n-1]) / T              (Eq. 10)

and the actuator force F_in[n T + t] = u[n - delay], held over the period (ZOH). The device
between samples is the continuous model of :mod:`.loop` (``physical``: device of Eq. 13 plus the
hand; ``paper``: the plant 1/P of Eq. 16, with F_sen = -E X computed from the samples and no
F_des term, the hand motion x_h being the input). The closed loop is a linear map
xi[n+1] = A_cl(k) xi[n] on the state xi = [X, Xdot, X[n-1], X[n-2], I, e[n-1], u[n-1] ...
u[n-delay]]; it is stable when the spectral radius of A_cl is below one. Eigenvalues are computed
for many k at once (batched numpy), so a sweep of 10^4 values costs a few tens of ms.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ..exceptions import ConfigError
from .ksearch import first_unstable
from .loop import TABLE_1, LoopParameters

__all__ = [
    "closed_loop_matrices",
    "k_margin_sampled",
    "spectral_radius",
    "step_response_sampled",
    "virtual_wall_k_max",
]


def _plant(p: LoopParameters, model: str, ks: np.ndarray):
    """Continuous plant (A (N,2,2), B (N,2)) from F_in, and the force-output row (2,) (physical)."""
    n = len(ks)
    A = np.zeros((n, 2, 2))
    Bu = np.zeros((n, 2))
    A[:, 0, 1] = 1.0
    if model == "physical":
        A[:, 1, 0] = -p.k_hand / p.M
        A[:, 1, 1] = -(p.B + p.b_hand) / p.M
        Bu[:, 1] = -1.0 / p.M  # the actuator force opposes the motion (Eq. 13)
        force_row = np.array([-p.k_hand, -p.b_hand])  # F_ext = Z_h (0 - X), hand at rest
    elif model == "paper":
        mass = p.m - p.M
        if mass == 0:
            raise ConfigError("the paper's plant 1/P needs m != M (else P is first order)", key="m")
        A[:, 1, 0] = -ks / mass
        A[:, 1, 1] = -(p.b - p.B) / mass
        Bu[:, 1] = 1.0 / mass  # X / F_in = 1 / P (Eq. 16)
        force_row = np.zeros(2)
    else:
        raise ConfigError(f"model must be 'paper' or 'physical', got {model!r}", key="model")
    return A, Bu, force_row


def _zoh(A: np.ndarray, Bu: np.ndarray, T: float):
    """Zero-order-hold discretisation, batched: Phi (N,2,2), Gamma (N,2)."""
    n = len(A)
    aug = np.zeros((n, 3, 3))
    aug[:, :2, :2] = A * T
    aug[:, :2, 2] = Bu * T
    if np.allclose(aug, aug[:1]):  # the plant does not depend on k: one exponential
        e = np.broadcast_to(expm(aug[0]), aug.shape)
    else:
        e = expm(aug)
    return e[:, :2, :2], e[:, :2, 2]


def closed_loop_matrices(p: LoopParameters, model: str, ks, sample_time: float, delay: int = 0, with_io: bool = False):
    """A_cl(k) of the sampled loop for every k [N/m], shape (N, n, n) (see the module docstring).

    Args:
        p: loop parameters (p.k ignored).
        model: 'physical' or 'paper'.
        ks: stiffness values [N/m], shape (N,).
        sample_time: T [s] > 0.
        delay: whole samples of delay between computing u and applying it, >= 0.
        with_io: also return the input column (a desired-force reference F_ref added to F_des),
            shape (N, n), and the output row F_sen, shape (N, n).
    """
    if not sample_time > 0:
        raise ConfigError(f"sample time must be positive, got {sample_time}", key="sample_time")
    if delay < 0 or int(delay) != delay:
        raise ConfigError(f"delay must be a whole number of samples >= 0, got {delay}", key="delay")
    T, d = float(sample_time), int(delay)
    ks = np.atleast_1d(np.asarray(ks, dtype=float))
    N = len(ks)
    A, Bu, force_row = _plant(p, model, ks)
    Phi, Gamma = _zoh(A, Bu, T)
    use_integral = p.Ki > 0  # a disconnected integrator would be a spurious pole at z = 1
    # state layout
    ix, iv, i1, i2 = 0, 1, 2, 3
    ii = 4 if use_integral else None
    ie = 5 if use_integral else 4
    iu = ie + 1
    n = iu + d
    # signals at sample n as rows over the state, shape (N, n)
    X = np.zeros((N, n))
    X[:, ix] = 1.0
    env = np.zeros((N, n))  # E_d X
    env[:, ix] = ks + p.b / T + p.m / T**2
    env[:, i1] = -p.b / T - 2.0 * p.m / T**2
    env[:, i2] = p.m / T**2
    if model == "physical":
        f_des = env
        f_sen = np.zeros((N, n))
        f_sen[:, ix], f_sen[:, iv] = force_row
    else:
        f_des = np.zeros((N, n))
        f_sen = -env
    e = f_des - f_sen
    e_prev = np.zeros((N, n))
    e_prev[:, ie] = 1.0
    integral_new = np.zeros((N, n))
    if use_integral:
        integral_new[:, ii] = 1.0
        integral_new += T * e
    u = f_des + p.Kp * e + p.Ki * integral_new + p.Kd * (e - e_prev) / T
    if d == 0:
        f_in = u
    else:
        f_in = np.zeros((N, n))
        f_in[:, iu + d - 1] = 1.0
    A_cl = np.zeros((N, n, n))
    A_cl[:, :2, :2] = Phi
    A_cl[:, :2, :] += Gamma[:, :, None] * f_in[:, None, :]
    A_cl[:, i1, :] = X
    A_cl[:, i2, i1] = 1.0
    if use_integral:
        A_cl[:, ii, :] = integral_new
    A_cl[:, ie, :] = e
    if d > 0:
        A_cl[:, iu, :] = u
        for j in range(1, d):
            A_cl[:, iu + j, iu + j - 1] = 1.0
    if not with_io:
        return A_cl
    # F_ref enters F_des and e with unit weight, I[n] with T, u with 1 + K_p + K_i T + K_d / T
    u_in = 1.0 + p.Kp + p.Ki * T + p.Kd / T
    b_in = np.zeros((N, n))
    if d == 0:
        b_in[:, :2] = Gamma * u_in
    else:
        b_in[:, iu] = u_in
    if use_integral:
        b_in[:, ii] = T
    b_in[:, ie] = 1.0
    return A_cl, b_in, f_sen


def spectral_radius(p: LoopParameters, model: str, ks, sample_time: float, delay: int = 0) -> np.ndarray:
    """max |eigenvalue| of A_cl(k) for every k, shape (N,); the loop is stable where < 1. Where
    the plant's zero-order hold overflows (k so stiff that e^(A T) is not representable) the
    radius is inf: unstable.

    Raises:
        ConfigError: the sampled loop cannot be evaluated (its zero-order hold overflows: plant
            time constants far below the sample time, or non-finite parameters).
    """
    with np.errstate(all="ignore"):
        A = closed_loop_matrices(p, model, ks, sample_time, delay)
    finite = np.isfinite(A).all(axis=(1, 2))
    if not finite.any():
        raise ConfigError(
            f"the sampled loop cannot be evaluated at T = {sample_time:g} s: the plant's zero-order hold "
            "overflows (its time constants are far below T)",
            key="sample_time",
        )
    radius = np.full(len(A), np.inf)  # a hold that overflows (a wall far too stiff for T): unstable
    radius[finite] = np.abs(np.linalg.eigvals(A[finite])).max(axis=-1)
    return radius


def k_margin_sampled(
    p: LoopParameters = TABLE_1,
    model: str = "physical",
    sample_time: float = 1e-3,
    delay: int = 0,
    k_min: float = 0.0,
    k_search_max: float = 1e8,
    points: int = 600,
) -> float | None:
    """Stiffness margin of the sampled loop [N/m]: stable for k in (k_min, k_max).

    A log-spaced sweep finds the first unstable k; bisection on the spectral radius then fixes
    k_max to 1e-10 relative (:func:`.ksearch.first_unstable`). Returns 0.0 when unstable already
    just above k_min and None when stable over the whole search range (up to ``k_search_max``).
    """
    start = max(k_min, 1e-6)
    ks = np.concatenate(([start * (1 + 1e-9)], np.geomspace(max(start, 1e-3), k_search_max, points)))
    ks = np.unique(ks[ks > k_min])
    return first_unstable(lambda k: spectral_radius(p, model, k, sample_time, delay), ks, bisect=True, start=0.0)


def step_response_sampled(
    p: LoopParameters = TABLE_1,
    model: str = "physical",
    sample_time: float = 1e-3,
    delay: int = 0,
    duration: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Sensed force after a unit step of the desired-force reference at t = 0, sampled.

    Returns:
        (sample times [s], F_sen [-] per newton of step), shapes (n,).
    """
    A_cl, b_in, c_out = closed_loop_matrices(p, model, [p.k], sample_time, delay, with_io=True)
    A, b, c = A_cl[0], b_in[0], c_out[0]
    steps = int(round(duration / sample_time)) + 1
    xi = np.zeros(len(b))
    out = np.empty(steps)
    for i in range(steps):
        out[i] = c @ xi
        xi = A @ xi + b
    return np.arange(steps) * sample_time, out


def virtual_wall_k_max(M: float, B: float, b: float, sample_time: float) -> float:
    """Exact stiffness limit of the sampled virtual wall (no force loop, no delay), closed form.

    Device 1/(M s^2 + B s) under a ZOH; virtual wall F = K X[n] + b (X[n] - X[n-1]) / T. With
    a = exp(-B T / M) the ZOH plant is (n1 z + n0) / ((z - 1)(z - a)),
    n1 = (T - tau (1 - a)) / B, n0 = (tau (1 - a) - a T) / B, tau = M / B, and the characteristic
    polynomial z^3 + c2 z^2 + c1 z + c0 has c2 = (K + beta) n1 - (1 + a),
    c1 = a + (K + beta) n0 - beta n1, c0 = -beta n0, beta = b / T. Of Jury's conditions,
    p(1) = K (n1 + n0) > 0 always holds; the loop loses stability where
    1 - c0^2 = c1 - c0 c2 (a complex pair leaves the unit circle) or p(-1) = 0 (a real root
    leaves at z = -1), both linear in K: K_max is the smaller root.

    Args:
        M: device mass [kg] > 0; B: device damping [N s/m] > 0; b: virtual damping [N s/m] >= 0;
        sample_time: T [s] > 0.

    Returns:
        K_max [N/m].
    """
    T = sample_time
    a = np.exp(-B * T / M)
    tau = M / B
    n1 = (T - tau * (1 - a)) / B
    n0 = (tau * (1 - a) - a * T) / B
    beta = b / T
    c0 = -beta * n0
    # complex pair on the unit circle: a - beta n1 + c0 (1 + a) + (K + beta)(n0 - c0 n1) = 1 - c0^2
    k_complex = (1 - c0**2 - a + beta * n1 - c0 * (1 + a)) / (n0 - c0 * n1) - beta
    # real root at z = -1: p(-1) = -1 + c2 - c1 + c0 = 0
    #   = -1 - (1 + a) - a + beta n1 + c0 + (K + beta)(n1 - n0)
    k_flip = (2 + 2 * a - beta * n1 - c0) / (n1 - n0) - beta
    candidates = [k for k in (k_complex, k_flip) if k > 0]
    return float(min(candidates)) if candidates else 0.0
