"""The 1-dof force-control loop of the paper's Sec. 5 (Fig. 12), derived by polynomial algebra.

Signals are solved from the block diagram written as linear equations with polynomial
coefficients in s, ``A(s) w = b(s) u``, by Cramer's rule: the closed-loop transfer function to
signal i is det(A_i) / det(A), and det(A) is the characteristic polynomial. Nothing is typed in
from the paper: Eq. 18 is only used by the tests, to check the derivation.

Two readings of the diagram are offered:

``model="paper"`` — the reading under which the derivation reproduces Eq. 18 exactly. The plant is
Eq. 16, X/F_in = 1/P(s), P = (m - M) s^2 + (b - B) s + k, which already has the virtual
environment folded into it (Eq. 15); the force sensor outputs the environment's reaction on the
device, F_sen = -E(s) X with E = m s^2 + b s + k; the desired force is Eq. 17, F_des = E(s) x_h,
from the hand motion x_h (the input); the controller is F_in = F_des + C(s)(F_des - F_sen),
C = K_p + K_i/s + K_d s; and the output is the spring force k X. Then
Num/Den = -k E (K_d s^2 + (K_p + 1) s + K_i) / ((K_d s^2 + K_p s + K_i) E - s P), as printed.

``model="physical"`` — the device of Eq. 13, M xdd = F_ext - F_in - B xd, held by the operator's
hand, a spring-damper Z_h = b_h s + k_h pulling the handle toward the intended position x_h:
F_ext = Z_h (x_h - X). The sensor measures the force actually exchanged, F_sen = F_ext; the
virtual environment acts on the measured device motion, F_des = E(s) X; same controller. The
output is F_sen. Characteristic polynomial: s (M s^2 + B s) + (K_d s^2 + (K_p + 1) s + K_i)(E + Z_h).

How they differ: in the paper's reading the environment enters twice (in the plant P, through
Eq. 15, and in the sensor), the device mass and friction enter with negative sign (m - M, b - B),
and no one holds the handle; with M > m the plant 1/P has a right-half-plane pole. In the
physical loop every coefficient is positive for positive parameters.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.polynomial import polynomial as P

from ..exceptions import ConfigError

if TYPE_CHECKING:
    import control

__all__ = ["LoopParameters", "TABLE_1", "characteristic_polynomial", "closed_loop", "step_input_response"]

MODELS = ("paper", "physical")


@dataclass(frozen=True)
class LoopParameters:
    """Parameters of the 1-dof loop. Defaults: the paper's Table 1 and documented choices.

    The paper does not give M, B and m. M is the task-space mass of the five-dof device along x
    at its home pose (``Mechanism.default().task_dynamics`` gives 0.274 kg; rounded); B is the
    low viscous friction of a capstan-driven device; m = 0 since the tissue model of Eq. 8 has no
    mass. The hand (physical model only) is a relaxed grasp from the haptics literature
    (stiffness of order 10^2 N/m, damping of a few N s/m).
    """

    M: float = 0.27
    """Device mass [kg] (Eq. 13)."""
    B: float = 0.2
    """Device viscous friction [N s/m] (Eq. 13)."""
    m: float = 0.0
    """Virtual mass [kg] (Eq. 14)."""
    b: float = 0.4
    """Virtual damping [N s/m] (Table 1)."""
    k: float = 331.0
    """Virtual stiffness [N/m] (Table 1)."""
    Kp: float = 1000.0
    """Proportional force gain [-] (Table 1)."""
    Ki: float = 100.0
    """Integral force gain [1/s] (Table 1)."""
    Kd: float = 0.0
    """Derivative force gain [s] (Table 1)."""
    k_hand: float = 200.0
    """Hand stiffness [N/m] (physical model)."""
    b_hand: float = 2.0
    """Hand damping [N s/m] (physical model)."""

    def __post_init__(self):
        for name in ("M", "B", "m", "b", "k", "Kp", "Ki", "Kd", "k_hand", "b_hand"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ConfigError(f"{name} must be a finite number, got {value}", key=name)
            if value < 0:
                raise ConfigError(f"{name} must not be negative, got {value}", key=name)
        if self.M <= 0:
            raise ConfigError(f"device mass M must be positive, got {self.M}", key="M")

    def with_(self, **changes) -> LoopParameters:
        """A copy with some parameters changed."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


TABLE_1 = LoopParameters()
"""The paper's Table 1 case (k = 331 N/m, b = 0.4 N s/m, K_p = 1000, K_i = 100, K_d = 0)."""


# ---------------------------------------------------------------- polynomial linear algebra
# polynomials are numpy.polynomial coefficient arrays, LOWEST power first, inside this module.


def polynomial_det(matrix: list[list[np.ndarray]]) -> np.ndarray:
    """Determinant of a small square matrix of polynomials (Laplace expansion on the first row)."""
    n = len(matrix)
    if n == 1:
        return matrix[0][0]
    total = np.zeros(1)
    for j in range(n):
        if not np.any(matrix[0][j]):
            continue
        minor = [row[:j] + row[j + 1 :] for row in matrix[1:]]
        term = P.polymul(matrix[0][j], polynomial_det(minor))
        total = P.polyadd(total, term) if j % 2 == 0 else P.polysub(total, term)
    return total


def _solve(matrix, rhs, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Cramer's rule: signal ``index`` of A w = rhs as (numerator, denominator), lowest power first."""
    replaced = [row[:index] + [b] + row[index + 1 :] for row, b in zip(matrix, rhs)]
    return polynomial_det(replaced), polynomial_det(matrix)


def _equations(p: LoopParameters, model: str, source: str, integral: bool | None = None):
    """The block diagram as (A, rhs, output index): signals w = [X, F_in, F_sen].

    source: 'hand' (input x_h, the paper's Eq. 18 input) or 'force' (an extra desired-force
    reference F_ref added to F_des, for the step response of Fig. 14).
    integral: write the controller's row multiplied by s (it has an integral); default p.Ki != 0.
    """
    zero, one = np.zeros(1), np.ones(1)
    env = np.array([p.k, p.b, p.m])  # E(s) = m s^2 + b s + k
    if p.Ki if integral is None else integral:  # the controller's row times s: s F_in + s C F_sen = s (1 + C) F_des
        s = np.array([0.0, 1.0])
        n_c = np.array([p.Ki, p.Kp, p.Kd])  # s C(s)
    else:  # no integrator: the row as it is (multiplying by s would add a spurious root at 0)
        s = one
        n_c = np.array([p.Kp, p.Kd])  # C(s)
    s_plus_nc = P.polyadd(s, n_c)  # s (1 + C), or 1 + C
    if model == "paper":
        plant = np.array([p.k, p.b - p.B, p.m - p.M])  # P(s) of Eq. 16
        matrix = [
            [plant, -one, zero],  # P X - F_in = 0
            [zero, s, n_c],  # s F_in + sC F_sen = s(1 + C) F_des
            [env, zero, one],  # F_sen + E X = 0
        ]
        if source == "hand":  # F_des = E x_h
            rhs = [zero, P.polymul(s_plus_nc, env), zero]
            return matrix, rhs, 0  # output k X, scaled by the caller
        rhs = [zero, s_plus_nc, zero]
        return matrix, rhs, 2
    if model == "physical":
        hand = np.array([p.k_hand, p.b_hand])
        device = np.array([0.0, p.B, p.M])  # M s^2 + B s
        matrix = [
            [P.polyadd(device, hand), one, zero],  # (M s^2 + B s + Z_h) X + F_in = Z_h x_h
            [-P.polymul(s_plus_nc, env), s, n_c],  # s F_in - s(1 + C) E X + sC F_sen = s(1 + C) F_ref
            [hand, zero, one],  # F_sen + Z_h X = Z_h x_h
        ]
        if source == "hand":
            return matrix, [hand, zero, hand], 2
        return matrix, [zero, s_plus_nc, zero], 2
    raise ConfigError(f"model must be one of {MODELS}, got {model!r}", key="model")


def highest_first(coeffs: np.ndarray) -> np.ndarray:
    """Coefficients lowest power first -> highest first, leading zeros trimmed ([0.0] for zero)."""
    c = np.trim_zeros(np.asarray(coeffs, dtype=float)[::-1], "f")
    return c if len(c) else np.zeros(1)


def _normalised(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Highest power first, signs fixed so that the denominator's lowest nonzero term is positive."""
    num, den = highest_first(num), highest_first(den)
    lowest = den[np.flatnonzero(den)[-1]]
    if lowest < 0:
        num, den = -num, -den
    return num, den


def closed_loop(p: LoopParameters = TABLE_1, model: str = "paper") -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop transfer function from the hand motion x_h to the output, derived.

    paper: output k X (Eq. 18); physical: output F_sen [N/m of x_h].

    Returns:
        (numerator, denominator), coefficients highest power of s first.
    """
    matrix, rhs, index = _equations(p, model, "hand")
    num, den = _solve(matrix, rhs, index)
    if model == "paper":
        num = p.k * num
    return _normalised(num, den)


def characteristic_polynomial(p: LoopParameters = TABLE_1, model: str = "paper") -> np.ndarray:
    """det A(s) of the loop, highest power first, lowest nonzero coefficient positive."""
    return _normalised(np.ones(1), raw_characteristic(p, model))[1]


def raw_characteristic(p: LoopParameters, model: str, integral: bool | None = None) -> np.ndarray:
    """det A(s) as derived, LOWEST power first, no sign normalisation (``integral``: as
    :func:`_equations`; a family over a gain scale keeps one form)."""
    matrix, _, _ = _equations(p, model, "hand", integral)
    return polynomial_det(matrix)


def step_input_response(
    p: LoopParameters = TABLE_1, model: str = "paper", duration: float = 0.5, points: int = 2000
) -> tuple[np.ndarray, np.ndarray, control.TransferFunction]:
    """Response of the sensed force to a unit step of the desired force (Fig. 14).

    Returns:
        (time [s], F_sen per newton of step [-], the transfer function F_sen / F_ref).
    """
    import control  # (python-control and scipy.signal take ~0.6 s to import: only when used)

    matrix, rhs, index = _equations(p, model, "force")
    num, den = _normalised(*_solve(matrix, rhs, index))
    tf = control.tf(num, den)
    t = np.linspace(0.0, duration, points)
    response = control.step_response(tf, t)
    return response.time, np.asarray(response.outputs).ravel(), tf
