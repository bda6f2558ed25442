"""Stability of the loop that runs: the sampled closed-loop map of the simulated coupled system.

``haptic simulate --mode coupled`` iterates one control period of a loop whose states are all
explicit (:class:`haptic_pin.simulation.coupled.CoupledLoop`): the five-dof device (q, v and the
last physics step's a), the encoders' filters, the force sensor's filter, the law's integral,
with the hand (mass-spring-damper) holding the tool and the virtual environment rendered. This
module linearises *that map* about an equilibrium, x[k+1] = A x[k], by central finite
differences of one period of the simulator's own step (same law, same drives, same substep
integrator), and reads stability off the spectral radius of A; the eigenvector of the largest
eigenvalue says which axis oscillates and at what frequency.

Small-signal model (what the linearisation keeps and drops, each stated in the result):

* encoders: filters kept, quantisation dropped (a dither, not a dynamic);
* Coulomb friction: dropped by default. The simulator's tanh friction has a slope c/v_s near
  zero speed (v_s = 1 mrad/s) that would damp only oscillations below ~1 mrad/s at the joints;
  for any larger one a Coulomb force acts as a relay whose describing-function damping
  4c/(pi A w) vanishes as the amplitude grows, so the boundary of growth from a large enough
  perturbation is that of the viscous part. (The simulated device with its Coulomb friction is
  stable somewhat beyond this k_max for small perturbations: the prediction is a lower bound.)
* sensor noise dropped (bias kept: it moves the equilibrium only); drives unsaturated (the
  equilibrium torque is checked against the current limit).

The environment's stiffness and damping enter the map affinely about a fixed equilibrium
(F_des = -K_r x_e - B_r v is linear in them and reaches the torque through linear operations),
so A(k, b) = A_0 + k A_k + b A_b from three linearisations; k_max and the Z-width are then
eigenvalue sweeps of that affine family, and k_max is refined with the equilibrium re-solved at
the stiffness found (the equilibrium moves with k by the sag of the unmodelled weight, < 1 mm).

``exact_zoh=True`` replaces the substep integrator by the exact zero-order-hold discretisation
of the linearised continuous plant (a second derivation of the same map, used to show that the
result does not depend on the integrator).

Cost (a sweep runs thousands of these): the map's Jacobian is taken by central differences at
the equilibrium, but the equilibrium's Newton iterations run on a cheaper chord (one-sided, the
plant by its exact ZOH, Broyden-updated: the chord sets the speed, not the answer), the plant is
one-sided along the held torque (affine in it to ~1e-11), the environment's k and b terms are
differentiated only along the states that reach the law's estimate (the others are exactly
zero), and the k grid is scanned at every 4th point, then Brent. ``fast=False`` runs the former
numerics (full Jacobian Newton, every column, the whole grid, bisection), which the tests
compare with: k_max to 1e-5 relative (measured: ~1e-6, the rounding of the differences).
"""

from __future__ import annotations

import dataclasses
import functools
import threading
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from ..environment import FULL_SCALE
from ..exceptions import ConfigError, HapticError, LoopClosureError, WorkspaceError
from ..identification._threads import single_blas_thread
from ..simulation.loop import build_loop, small_signal_config

__all__ = [
    "LinearisedLoop",
    "OperatingPoint",
    "StabilityPrediction",
    "config_stability",
    "describe_mode",
    "k_max_config",
    "linearise",
    "operating_point",
    "predict",
    "pressing_session",
    "still_session",
    "limiting_factors",
    "substep_convergence",
            "stiffness_map",
    "StiffnessMap",
    "LinearisationError",
    "released_drift",
    "released_handle",
    "released_response",
    "perturbed_response",
    "rest_pose",
    "stability_warning",
    "coulomb_equivalent_damping",
    "predict_with_coulomb",
    "mode_response",
]

AXES = ("fx", "fy", "tx", "ty", "tz")


class LinearisationError(HapticError, ValueError):
    """The configured loop cannot be linearised at the operating pose (no equilibrium, a
    singular pose, a pose outside the workspace, saturated drives). ``pose`` is the pose."""

    def __init__(self, message: str, pose=None):
        super().__init__(message)
        self.pose = None if pose is None else tuple(float(x) for x in pose)


@dataclass(frozen=True)
class OperatingPoint:
    """Where the loop is linearised: the hand holds still at ``pose`` and the tool rests near it.

    pose: [x, y, theta_x', theta_y', theta_z'] ([m], [rad]), shape (5,). q_ind: the device's
    joint angles there [rad], shape (n_ind,). source: how the pose was chosen.
    """

    pose: np.ndarray
    q_ind: np.ndarray
    source: str


@dataclass(frozen=True)
class LinearisedLoop:
    """The sampled closed-loop map about an equilibrium, affine in the environment's
    translational stiffness k and damping b (the same on x and y): A(k, b) = A0 + k Ak + b Ab.

    Arrays: A0, Ak, Ab shape (n, n); x_eq the equilibrium state (n,), laid out as ``layout``
    ({name: size}); k0, b0 the stiffness [N/m] and damping [N s/m] at which x_eq was found.
    """

    A0: np.ndarray
    Ak: np.ndarray
    Ab: np.ndarray
    x_eq: np.ndarray
    layout: dict
    k0: float
    b0: float
    period: float
    assumptions: tuple
    axes: tuple = AXES
    """The wrench axes of the sensor reading (the task's)."""
    full_scale: np.ndarray = dataclasses.field(default_factory=lambda: FULL_SCALE)
    """Their full scales [N, N m]."""
    neutral: int = 0
    """How many eigenvalues of every A(k, b) are 1 to rounding (:func:`_neutral_count`): a family
    of equilibria (a released handle left anywhere along a direction nothing holds) or a state its
    gain leaves constant. They neither grow nor decay and are left out of the spectral radius and
    the modes: at each (k, b) the ``neutral`` eigenvalues nearest 1, when within
    ``_NEUTRAL_TOLERANCE`` of it."""

    def matrix(self, k: float, b: float | None = None) -> np.ndarray:
        """A(k, b), shape (n, n)."""
        b = self.b0 if b is None else b
        return self.A0 + (k - self.k0) * self.Ak + (b - self.b0) * self.Ab

    def _kept(self, w: np.ndarray) -> np.ndarray:
        """A mask over eigenvalues w (..., n): all but the ``neutral`` nearest 1 (when near it)."""
        keep = np.ones(w.shape, dtype=bool)
        if self.neutral:
            gap = np.abs(w - 1.0)
            order = np.argsort(gap, axis=-1)[..., : self.neutral]
            near = np.take_along_axis(gap, order, axis=-1) <= _NEUTRAL_TOLERANCE
            np.put_along_axis(keep, order, ~near, axis=-1)
        return keep

    def radius(self, ks, bs=None) -> np.ndarray:
        """Spectral radius of A(k, b) for arrays of k (and b), shape like ``ks`` (the neutral
        eigenvalues left out)."""
        ks = np.asarray(ks, dtype=float)
        bs = np.full_like(ks, self.b0) if bs is None else np.broadcast_to(np.asarray(bs, dtype=float), ks.shape)
        stack = (
            self.A0[None]
            + (ks.ravel() - self.k0)[:, None, None] * self.Ak[None]
            + (bs.ravel() - self.b0)[:, None, None] * self.Ab[None]
        )
        w = np.linalg.eigvals(stack)
        return np.where(self._kept(w), np.abs(w), 0.0).max(axis=1).reshape(ks.shape)

    def eigenmode(self, k: float, b: float | None = None) -> tuple[complex, np.ndarray]:
        """The least stable eigenvalue z of A(k, b) (the neutral ones left out) and its
        eigenvector (n,)."""
        w, vec = np.linalg.eig(self.matrix(k, b))
        i = int(np.argmax(np.where(self._kept(w), np.abs(w), -1.0)))
        return w[i], vec[:, i]

    def mode(self, k: float, b: float | None = None) -> dict:
        """The least stable mode at (k, b): |z|, frequency [Hz], and the force axis it moves
        most (the sensor reading's share of each axis' full scale)."""
        z, v = self.eigenmode(k, b)
        start = _offset(self.layout, "reading")
        reading = np.abs(v[start : start + len(self.axes)]) / self.full_scale
        return {
            "abs_z": float(abs(z)),
            "frequency": float(abs(np.angle(z)) / (2.0 * np.pi * self.period)),
            "axis": self.axes[int(np.argmax(reading))] if np.any(reading > 0) else None,
        }


@dataclass(frozen=True)
class StabilityPrediction:
    """What :func:`predict` says of a configuration at an operating point."""

    k_configured: float
    """Translational stiffness of the config [N/m]."""
    stable: bool
    """At the configured stiffness."""
    spectral_radius: float
    """Of A at the configured stiffness."""
    k_max_sampled: float | None
    """Largest translational stiffness [N/m] below which the loop is stable (None: stable to
    the top of the range; 0.0: unstable at the bottom of it)."""
    unstable_mode: dict | None
    """{"abs_z", "frequency" [Hz], "axis"} just above k_max (None when k_max is None)."""
    k_range: tuple
    operating_point: OperatingPoint
    linearised: LinearisedLoop

    def to_dict(self) -> dict:
        return {
            "k_configured": self.k_configured,
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "k_max_sampled": self.k_max_sampled,
            "unstable_mode": self.unstable_mode,
            "k_range": list(self.k_range),
            "pose": self.operating_point.pose.tolist(),
            "pose_source": self.operating_point.source,
            "assumptions": list(self.linearised.assumptions),
        }


def _offset(layout: dict, name: str) -> int:
    """Index of the first entry of ``name`` in a state vector laid out as ``layout``."""
    start = 0
    for key, size in layout.items():
        if key == name:
            return start
        start += size
    raise KeyError(name)


# ---------------------------------------------------------------------------- building the loop
_SESSION_POSES: dict = {}  # generated sessions' analysis poses, by what generates them (a memo)


def _session_pose(config, task) -> tuple[np.ndarray, str]:
    """The session's analysis pose (see :func:`operating_point`) and where it comes from. A
    generated session depends on its parameters alone, so its pose is remembered (a sweep's
    points that differ in the device or the law share it: ~5 ms a point)."""
    from ..simulation.sessions import make_session

    generated = config.session.file is None
    key = (config.duration, config.rate, config.seed, repr(config.session), repr(config.environment), repr(task))
    if generated and key in _SESSION_POSES:
        pose, source = _SESSION_POSES[key]
        return pose.copy(), source
    session = make_session(config, task)
    k = config.environment.for_task(task).analysis_index(session)
    if k is None:
        where = "10 mm into the path" if config.environment.type == "urethra" else "1 mm into the environment"
        raise LinearisationError(f"the session never goes {where}: give a pose")
    out = (np.array(session.pose[k], dtype=float), f"session sample at t = {session.time[k]:.3f} s")
    if generated:
        if len(_SESSION_POSES) >= 64:
            _SESSION_POSES.pop(next(iter(_SESSION_POSES)))
        _SESSION_POSES[key] = out
    return out[0].copy(), out[1]


def operating_point(config, mech, pose=None) -> OperatingPoint:
    """The pose to analyse: ``pose`` if given, else the session's first sample at least 10 mm
    along the path from its entry A (the tool inside the tissue, on a straight part of the
    path, where the tissue's stiffness acts along the path's normal).

    Raises:
        LinearisationError: a pose of the wrong size, not finite, or outside the workspace.
    """
    source = "given"
    if pose is None:
        pose, source = _session_pose(config, mech.task)
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (mech.task.n,) or not np.all(np.isfinite(pose)):
        if mech.task.is_paper:
            raise LinearisationError(f"a pose is five finite numbers x, y [m], rx, ry, rz [rad]; got {pose.tolist()}")
        raise LinearisationError(
            f"a pose is {mech.task.n} finite task coordinates ({', '.join(mech.task.axes)}); got {pose.tolist()}")
    try:
        q_ind = mech.inverse_kinematics(pose)
    except (LoopClosureError, WorkspaceError) as exc:
        raise LinearisationError(f"pose {np.round(pose, 4).tolist()} is outside the workspace: {exc}", pose) from None
    return OperatingPoint(pose, q_ind, source)


def _period(loop, x: np.ndarray, reference) -> np.ndarray:
    """One period of the simulator's loop from state x: the next state."""
    loop.set_state_vector(x)
    loop.step(reference)
    return loop.state_vector()


def _steps(loop, x: np.ndarray) -> np.ndarray:
    """Central-difference steps per state: angles 1e-6 rad, velocities 1e-5 rad/s,
    accelerations 1e-3 rad/s^2, forces 1e-6 N (relative above 1)."""
    h = np.empty_like(x)
    i = 0
    scale = {"q": 1e-6, "v": 1e-5, "a": 1e-3, "estimator_q": 1e-6, "estimator_v": 1e-5, "estimator_a": 1e-3}
    for name, size in loop.state_layout().items():
        h[i : i + size] = scale.get(name, 1e-6)
        i += size
    return h * np.maximum(1.0, np.abs(x))


_TAU_STEP = 1e-6  # [N m]


def _tick_jacobian(loop, x: np.ndarray, central: bool = True, columns=None, base=None) -> tuple[np.ndarray, np.ndarray]:
    """Linearised tick about x: d tau / d x (n_ind, n) and d x_after / d x (n, n), where x_after
    is the state after the tick (encoder filters and the law's memory updated). ``central``
    False: one-sided differences (half the ticks, error O(h) instead of O(h^2): for Newton's
    chord only, see :func:`_chord_jacobian`). ``columns``: differentiate along these state
    indices only, the other columns copied from ``base`` = (T, C)."""
    n_x, h = len(x), _steps(loop, x)
    if columns is None:
        T, C, columns = np.empty((loop.n, n_x)), np.empty((n_x, n_x)), range(n_x)
    else:
        T, C = base[0].copy(), base[1].copy()
    if not central:
        loop.set_state_vector(x)
        low = (loop.tick(), loop.state_vector())
    for i in columns:
        out = []
        for sign in (1.0, -1.0) if central else (1.0,):
            xx = x.copy()
            xx[i] += sign * h[i]
            loop.set_state_vector(xx)
            out.append((loop.tick(), loop.state_vector()))
        if central:
            low = out[1]
        width = 2.0 * h[i] if central else h[i]
        T[:, i] = (out[0][0] - low[0]) / width
        C[:, i] = (out[0][1] - low[1]) / width
    return T, C


def _environment_columns(loop, C: np.ndarray):
    """The state indices along which the law's virtual environment can change the tick's
    Jacobian, or None (all): the environment is read only as F_des at the estimated (q, v)
    (:meth:`~haptic_pin.control.OpenLoopController.desired_wrench`), so only the states that
    reach the estimate matter; they are read off the tick's Jacobian C (the estimator's rows
    after the tick hold the estimate; a column that does not reach it is exactly zero there).
    None for a law of another class (it may read its environment elsewhere) or with a passivity
    layer."""
    from ..control import ClosedLoopController, OpenLoopController

    law = loop.controller
    if type(law) not in (OpenLoopController, ClosedLoopController) or law.passivity is not None:
        return None
    layout = loop.state_layout()
    if loop.estimator.exact:  # the estimate is the true (q, v)
        return np.arange(_offset(layout, "v") + loop.n)
    rows = np.r_[_offset(layout, "estimator_q") : _offset(layout, "estimator_v") + loop.n]
    return np.nonzero(np.any(C[rows] != 0.0, axis=0))[0]


def _plant_jacobian(loop, x: np.ndarray, tau: np.ndarray, reference, central: bool = True,
                    torque_one_sided: bool = False) -> np.ndarray:
    """The physics of one period by the simulator's substeps, linearised: d [q+, v+, a+, F_T]
    / d [q, v, tau], shape (3 n_ind + 5, 3 n_ind) (F_T: the wrench the sensor reads).
    ``central`` False: one-sided differences (for Newton's chord only). ``torque_one_sided``:
    one-sided along the held torque only, where the period is affine up to the mass matrix's
    change over the period's O(T^2) motion (one-sided and central columns agree to ~1e-11
    relative, the rounding of either)."""
    n = loop.n
    z0 = np.concatenate((x[:n], x[n : 2 * n], tau))
    h = np.concatenate((_steps(loop, x)[: 2 * n], np.full(n, _TAU_STEP)))
    m = loop.true_mech.task.n  # (the wrench on the hand: one entry per task row)
    P = np.empty((3 * n + m, 3 * n))

    def outputs(z):
        loop.set_state_vector(np.concatenate((z[: 2 * n], x[2 * n :])))
        loop.physics(z[2 * n :], reference)
        return np.concatenate((loop.q, loop.v, loop.a, loop.last_wrench))

    base = None if central and not torque_one_sided else outputs(z0)
    for i in range(3 * n):
        both = central and not (torque_one_sided and i >= 2 * n)
        out = []
        for sign in (1.0, -1.0) if both else (1.0,):
            z = z0.copy()
            z[i] += sign * h[i]
            out.append(outputs(z))
        P[:, i] = (out[0] - out[1]) / (2.0 * h[i]) if both else (out[0] - base) / h[i]
    return P


def _plant_jacobian_exact(loop, x: np.ndarray, tau: np.ndarray, reference) -> np.ndarray:
    """As :func:`_plant_jacobian` with the linearised continuous plant discretised exactly:
    d[q, v]/dt = [v, a(q, v, tau)] with tau held, exp([[F, G], [0, 0]] T); a and F_T at the
    end of the period follow from the continuous outputs there."""
    n = loop.n
    z0 = np.concatenate((x[:n], x[n : 2 * n], tau))
    h = np.concatenate((_steps(loop, x)[: 2 * n], np.full(n, _TAU_STEP)))
    m = loop.true_mech.task.n
    out = np.empty((n + m, 3 * n))  # [a; F_T] against [q, v, tau], continuous time
    for i in range(3 * n):
        res = []
        for sign in (1.0, -1.0):
            z = z0.copy()
            z[i] += sign * h[i]
            a, wrench, _, _ = loop.acceleration(z[:n], z[n : 2 * n], z[2 * n :], reference, 0.0)
            res.append(np.concatenate((a, wrench)))
        out[:, i] = (res[0] - res[1]) / (2.0 * h[i])
    F = np.zeros((3 * n, 3 * n))
    F[np.arange(n), n + np.arange(n)] = 1.0  # dq/dt = v
    F[n : 2 * n] = out[:n]
    e = expm(F * loop.period)  # [[Phi, Gamma], [0, I]]
    qv = e[: 2 * n]
    P = np.empty((3 * n + m, 3 * n))
    P[: 2 * n] = qv
    P[2 * n :] = out @ np.vstack((qv, np.hstack((np.zeros((n, 2 * n)), np.eye(n)))))
    return P


def _compose(loop, T: np.ndarray, C: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The period map's Jacobian from the tick's (T, C) and the plant's P."""
    n = loop.n
    A = C.copy()
    # the plant sees (q, v) after the tick (unchanged by it) and the tick's torque
    inputs = np.vstack((C[: 2 * n], T))  # d [q, v, tau] / d x
    device = P @ inputs  # d [q+, v+, a+, F_T] / d x
    A[: 3 * n] = device[: 3 * n]
    i = _offset(loop.state_layout(), "reading")
    alpha = loop.sensor.alpha  # reading+ = alpha reading + (1 - alpha) (F_T + bias)
    m = loop.true_mech.task.n
    A[i : i + m] = alpha * C[i : i + m] + (1.0 - alpha) * device[3 * n :]
    return A


def _jacobian(loop, x: np.ndarray, reference, exact_zoh: bool = False) -> np.ndarray:
    """d x[k+1] / d x[k] of one period about x, shape (n, n)."""
    loop.set_state_vector(x)
    tau = loop.tick()
    T, C = _tick_jacobian(loop, x)
    plant = _plant_jacobian_exact if exact_zoh else _plant_jacobian
    return _compose(loop, T, C, plant(loop, x, tau, reference))


def _chord_jacobian(loop, x: np.ndarray, reference, exact_zoh: bool = False) -> np.ndarray:
    """An approximation of :func:`_jacobian` for the equilibrium's Newton iterations only
    (:func:`_equilibrium`): one-sided differences (half the cost), and with ``exact_zoh`` the
    plant by the exact zero-order hold of its linearisation (no substep integration per column:
    a fifth of the cost, but not the simulator's map where a stiff viscous friction meets its
    implicit friction step). The equilibrium is where the residual step(x) - x vanishes, which
    this Jacobian does not enter; it only sets how fast the iterations get there."""
    loop.set_state_vector(x)
    tau = loop.tick()
    T, C = _tick_jacobian(loop, x, central=False)
    plant = _plant_jacobian_exact(loop, x, tau, reference) if exact_zoh else _plant_jacobian(
        loop, x, tau, reference, central=False)
    return _compose(loop, T, C, plant)


def _initial_state(loop, point: OperatingPoint) -> np.ndarray:
    """A first guess of the equilibrium: at rest at the pose, the estimator there, the sensor
    reading F_des + bias, the law's memory zero (computed on the Python loop: it reads the law's
    own memory)."""
    loop = getattr(loop, "twin", loop)
    zero = np.zeros(loop.n)
    loop.start(point.q_ind, zero, zero)
    st = loop.controller.mech.chain.state(point.q_ind, zero, False)
    parts = {name: np.zeros(size) for name, size in loop.state_layout().items()}
    parts["q"] = point.q_ind.copy()
    if "estimator_q" in parts:
        parts["estimator_q"] = point.q_ind.copy()
    f_des = loop.controller.desired_wrench(st, zero)
    parts["reading"] = f_des + np.asarray(loop.sensor.bias)
    if "law_integral" in parts:
        parts["law_integral"] = _static_integral(loop, parts, f_des)
    if loop.delay:  # the commands in the delay line: the one the tick computes there
        loop.set_state_vector(np.concatenate(list(parts.values())))
        tau = loop.tick()
        for i in range(loop.delay):
            parts[f"pending_{i}"] = tau.copy()
    return np.concatenate(list(parts.values()))


def _static_integral(loop, parts: dict, wrench: np.ndarray) -> np.ndarray:
    """The law's integral that holds the device still at the guess's pose while it applies
    ``wrench`` [N, N m] (n_task,) to the hand: the torque the drives must apply there (the true
    device's gravity plus J^T wrench) against what the tick commands with the integral at zero,
    made up by the integral through the drives' true gain (least squares). The loop's own
    imbalance at rest -- the unmodelled weight, the sensor's bias -- is then not left for the
    Newton iterations to find along the loop's slowest modes (a released handle's integral holds
    all of it, and its slow modes make (A - I) nearly singular)."""
    loop.set_state_vector(np.concatenate(list(parts.values())))
    tau = loop.drives._demand_gain * loop.controller.command(
        loop.controller.mech.chain.state(loop.q, loop.v, False), loop.v, loop.a, loop.reading, False, loop.period)[0]
    true = loop.true_mech
    jac = true.state(loop.q, np.zeros(loop.n)).jacobian
    needed = true.gravity(loop.q) + jac.T @ wrench
    gain = loop.drives._demand_gain[:, None] * jac.T  # d tau_applied / d integral
    change = np.linalg.lstsq(gain, needed - tau, rcond=None)[0]
    limit = loop.controller.limit
    return np.clip(parts["law_integral"] + change, -limit, limit)


def _equilibrium(loop, point: OperatingPoint, reference, iterations: int = 60, fast: bool = True):
    """The equilibrium x = step(x) by chord-Newton iterations (a step halved while it leaves the
    workspace) to a residual of 1e-12 relative or, when rounding stops it above that, the floor
    it reaches below 1e-9; and whether it was found (False: a loop that runs away from every
    start, returned at rest at the pose). The chord is refreshed whenever an iteration does not
    halve the residual, else given Broyden's rank-one update along the step taken; it is
    :func:`_chord_jacobian` with the exact-ZOH plant, then (once a fresh one fails to halve the
    residual) with the simulator's plant; ``fast`` False: :func:`_jacobian`, no update."""
    chords = [functools.partial(_chord_jacobian, exact_zoh=True), _chord_jacobian] if fast else [_jacobian]
    level, fresh = 0, True
    x = _initial_state(loop, point)
    A = chords[0](loop, x, reference)
    eye = np.eye(len(x))
    r = _period(loop, x, reference) - x
    refreshes = 0
    for _ in range(iterations):
        if np.all(np.abs(r) <= 1e-12 * np.maximum(1.0, np.abs(x))):
            break
        dx, *_ = np.linalg.lstsq(A - eye, -r, rcond=None)
        scale, norm = 1.0, np.abs(r).max()
        for _ in range(12):
            try:
                trial = x + scale * dx
                r_trial = _period(loop, trial, reference) - trial
            except (LoopClosureError, np.linalg.LinAlgError):
                r_trial = None
            if r_trial is not None and np.all(np.isfinite(r_trial)) and np.abs(r_trial).max() < 10.0 * norm:
                break
            scale *= 0.5
        if r_trial is None:
            break  # every step leaves the workspace
        if np.abs(r_trial).max() >= 0.5 * norm and np.all(np.abs(r) <= 1e-9 * np.maximum(1.0, np.abs(x))):
            break  # the rounding floor: no further progress (the better of the two kept)
        step, change = trial - x, r_trial - r
        x, r = trial, r_trial
        if np.abs(r).max() > 0.5 * norm and refreshes < 8:  # slow or growing: a fresh Jacobian
            level = min(level + fresh, len(chords) - 1)  # (a fresh one that failed: the closer one)
            A, refreshes, fresh = chords[level](loop, x, reference), refreshes + 1, True
        else:
            fresh = False
            if fast:  # Broyden's update: the chord made exact along the step just taken
                A += np.outer(change - (A - eye) @ step, step) / (step @ step)
    if not np.all(np.abs(r) <= 1e-9 * np.maximum(1.0, np.abs(x))):
        # a loop so unstable that no equilibrium is found: linearised at rest at the pose, the
        # verdict is certain only when |z| is far above 1
        start = _initial_state(loop, point)
        if np.abs(np.linalg.eigvals(_jacobian(loop, start, reference))).max() > 1.05:
            return start, False
        raise LinearisationError(
            f"no equilibrium of the loop near pose {np.round(point.pose, 4).tolist()} "
            f"(residual {np.abs(r).max():.3g} after {iterations} iterations): the loop drifts or diverges",
            point.pose,
        )
    return x, True


def _check_drives(loop, x, point) -> None:
    loop.set_state_vector(x)
    tau = loop.tick()
    peak = loop.drives._peak_demand * loop.drives._demand_gain
    if np.any(np.abs(tau) > peak):
        raise LinearisationError(
            f"the drives saturate at the equilibrium of pose {np.round(point.pose, 4).tolist()}: no small-signal model",
            point.pose,
        )


# ---------------------------------------------------------------------------- the analysis
def linearise(config, mech=None, pose=None, substeps: int | None = None,
              exact_zoh: bool = False, fast: bool = True,
              backend: str = "auto") -> tuple[LinearisedLoop, OperatingPoint]:
    """Linearise the simulated coupled loop about its equilibrium at an operating pose.

    Args:
        config: :class:`~haptic_pin.simulation.SimulationConfig` (its environment's x stiffness
            and damping are k0, b0; control "both" analyses the closed loop).
        mech: the controller's model (default: the paper's device).
        pose: task pose (5,) or None (see :func:`operating_point`).
        substeps: physics steps per period (default: the config's).
        exact_zoh: discretise the linearised plant exactly instead of the substep integrator.
        backend: the loop linearised (:func:`~haptic_pin.simulation.loop.build_loop`): "auto"
            the compiled loop the simulator runs where the kernel covers the law (else the
            Python reference), "python", "compiled".
        fast: False finds the equilibrium by Newton on the full Jacobian (:func:`_jacobian`)
            instead of its cheaper approximation (:func:`_chord_jacobian`): the former, slower
            path that the tests compare the default with.

    Raises:
        LinearisationError: no equilibrium, a pose outside the workspace, saturated drives.
    """
    from ..mechanism import Mechanism

    # a fresh copy of the caller's mechanism: its closure solves warm-start from their last
    # solution, and the caller's stays as it was (so the result does not depend on its history)
    mech = Mechanism.from_config(config) if mech is None else _fresh_copy(mech)
    with single_blas_thread():  # small matrices: OpenBLAS's threads only spin (expm: 0.02 -> 16 ms loaded)
        return _linearise(config, mech, pose, substeps, exact_zoh, fast, backend)


_COPIES: dict = {}
"""Per process: {(thread, id of a caller's mechanism, its model parameters): (that mechanism,
its copy, the copy's warm state as built)} (see :func:`_fresh_copy`)."""


def _fresh_copy(mech, mass_scale: float | None = None):
    """What ``mech.clone()`` returns (the same model parameters, the closure's warm state as
    built), or ``mech.with_mass_scale(mass_scale)`` (the true device), without rebuilding the
    model from its files each call (~2-9 ms): a copy kept per thread (a Dask worker may run
    several), caller mechanism, model parameters and scale, its warm state reset to the built one
    on each call (the state a Mechanism pickles: all a result depends on)."""
    model = mech.model
    params = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)]
                            + [model.armature, model.gravity.vector])
    key = (threading.get_ident(), id(mech), params.tobytes(), mass_scale)
    entry = _COPIES.get(key)
    if entry is None:
        if len(_COPIES) >= 16:
            _COPIES.clear()
        copy = mech.clone() if mass_scale is None else mech.with_mass_scale(mass_scale)
        entry = _COPIES[key] = (mech, copy, copy.chain.warm_state())  # (mech held: its id stays its own)
    entry[1].chain.set_warm_state(entry[2])
    return entry[1]


def _linearise(config, mech, pose, substeps, exact_zoh, fast, backend):
    config = config.for_joints(mech.independent_joints).for_task(mech.task)  # (a named grip as its numbers)
    released = released_handle(config, mech.task)
    if released:
        config, pose = _released_operating_config(config, mech, pose)
    small = small_signal_config(config)
    point = operating_point(small, mech, pose)
    if released:
        point = dataclasses.replace(point, source=point.source + ", relaxed to where the environment pushes nothing "
                                    "(the handle released rests there)")
    k0, b0 = config.environment.translational_gains()
    loop = build_loop(small, mech, small_signal=True, gains=(k0, b0), substeps=substeps, own_model=True,
                      backend=backend, true_mech=_fresh_copy(mech, small.device.mass_scale))
    position, rotation = mech.tool_pose(point.q_ind)
    reference = _still_reference(mech, position, rotation)
    try:
        x_eq, at_equilibrium = _equilibrium(loop, point, reference, fast=fast)
        if at_equilibrium:
            _check_drives(loop, x_eq, point)
        loop.set_state_vector(x_eq)
        tau = loop.tick()
        if exact_zoh:
            P = _plant_jacobian_exact(loop, x_eq, tau, reference)  # the plant does not see k or b
        else:
            P = _plant_jacobian(loop, x_eq, tau, reference, torque_one_sided=fast)
        dk, db = max(1.0, 0.05 * k0), max(0.1, 0.05 * b0)
        tick0 = _tick_jacobian(loop, x_eq)
        A0 = _compose(loop, *tick0, P)
        # k and b reach the map only through the law's environment: the same loop with it swapped
        # (differentiated along the states that can see it only, unless ``fast`` is False)
        columns = _environment_columns(loop, tick0[1]) if fast else None
        env0 = loop.controller.environment
        tick_at = {}
        for name, (k, b) in {"k": (k0 + dk, b0), "b": (k0, b0 + db)}.items():
            loop.set_environment(env0.with_gains(k, b))
            tick_at[name] = _tick_jacobian(loop, x_eq, columns=columns, base=tick0)
        loop.set_environment(env0)
        Ak = (_compose(loop, *tick_at["k"], P) - A0) / dk
        Ab = (_compose(loop, *tick_at["b"], P) - A0) / db
    except (LoopClosureError, np.linalg.LinAlgError) as exc:
        raise LinearisationError(
            f"the loop cannot be linearised at pose {np.round(point.pose, 4).tolist()}: {exc}", point.pose
        ) from None
    except LinearisationError as exc:
        if released:
            raise LinearisationError(f"the handle released: {exc} (nothing holds the handle along a direction the "
                                     "environment leaves free)", point.pose) from None
        raise
    neutral = _neutral_count(A0, Ak, Ab, k0, b0)
    holding = "hand holding still at the pose" if not released else (
        "the handle released (no hand: the sensor reads the handle's inertia; its bias left out, see released_drift)"
        + (", the contact held both ways (bilateral) where it rests"
           if hasattr(config.environment, "bilateral") else ""))
    assumptions = (
        "encoder quantisation dropped (filters kept)",
        "Coulomb friction dropped (viscous kept): a lower bound of the device with it",
        "sensor noise dropped, drives unsaturated, no passivity layer (nonlinear; the simulation shows it)",
        "exact ZOH of the linearised plant" if exact_zoh else f"the simulator's integrator ({loop.substeps} RK4/T)",
        holding if at_equilibrium else
        "no equilibrium (the loop runs away): linearised at rest at the pose, |z| far above 1",
    )
    if neutral:
        assumptions += (f"{neutral} neutral eigenvalue(s) at 1 whatever k left out (a family of equilibria, or a "
                        "state its gain leaves constant: they neither grow nor decay)",)
    lin = LinearisedLoop(A0, Ak, Ab, x_eq, loop.state_layout(), k0, b0, loop.period, assumptions,
                         mech.task.wrench_axes, mech.task.full_scale, neutral)
    return lin, point


# ---------------------------------------------------------------------------- released handle, neutral modes
def released_handle(config, task) -> bool:
    """Whether the config's hand is the released one: no hand mass, stiffness or damping on any
    row (``hand.grip = "released"``); the sensor then reads the device's handle only."""
    from ..hands import resolved_hand

    return not any(np.any(a != 0.0) for a in resolved_hand(config.hand, task))


def _released_operating_config(config, mech, pose):
    """The analysis of a released handle: (config, pose). Nothing holds the tool but the
    environment, so it rests where that pushes nothing: the pose moved there
    (:func:`rest_pose`); a contact environment (wall, sphere) is held both ways there
    (``bilateral``: the one-sided wall's kink would otherwise sit at the equilibrium).

    Raises:
        LinearisationError: no handle either (``device.handle_mass`` zero): the sensor reads
            nothing, the force loop is open.
    """
    from ..hands import handle_mass

    if not np.any(handle_mass(config.device, mech.task) > 0.0):
        raise LinearisationError(
            "the handle released with nothing beyond the F/T sensor (device.handle_mass is zero): the sensor reads "
            "nothing, the force loop is open; give the mass of the device's handle beyond its sensor")
    if hasattr(config.environment, "bilateral"):
        env = dataclasses.replace(config.environment, bilateral=True)
        object.__setattr__(env, "task", config.environment.task)
        config = dataclasses.replace(config, environment=env)
    # the sensor's bias: with the handle released nothing can balance it along a direction the
    # environment leaves free, so an integral winds up on it (released_drift) and the loop has no
    # rest; its small-signal stability is that of the loop without it
    config = config.replace({"sensor": {"bias": [0.0] * config.axes}})
    if pose is None:
        pose = _session_pose(small_signal_config(config), mech.task)[0]
    return config, rest_pose(config, mech.task, pose)


def released_drift(config, mech=None) -> dict:
    """How fast a released handle's law winds up on its sensor's bias: along a task row the
    environment does not hold (where F_des cannot answer the bias), the integral grows by
    K_i x bias per second until its clamp (``integral_limit`` x full scale), pushing the handle
    with it. Returns {"rows": the rows nothing holds, "rate" [N/s or N m/s] (n_task,) (0 on the
    others), "time_to_clamp" [s] (n_task,) (inf where it does not grow)}. The rows nothing holds:
    the urethra's along-path translation (the paper's x, y both see part of it: both listed);
    a wall's or sphere's tangential rows; none for a law without an integral."""
    from ..mechanism import Mechanism

    mech = mech or Mechanism.default()
    task = mech.task
    config = config.for_joints(mech.independent_joints).for_task(task)
    gains = config.controller
    kp, ki, kd = gains.axis_gains(task)
    bias = np.abs(np.asarray(config.sensor.bias, dtype=float))
    free = np.zeros(task.n, dtype=bool)
    if config.control != "open" and gains.ki:
        if config.environment.type == "urethra":
            free[:2] = True  # (along the path: the x, y rows share it)
        else:
            normal = config.environment.for_task(task).contact_normal(config.environment._home_point())
            along = np.abs(task.translation_axes @ normal)
            free[task.translation[along < 1.0 - 1e-9]] = True
    rate = np.where(free, ki * bias, 0.0)
    limit = gains.integral_limit * task.full_scale
    with np.errstate(divide="ignore"):
        time = np.where(rate > 0, limit / np.where(rate > 0, rate, 1.0), np.inf)
    return {"rows": [task.axes[i] for i in np.nonzero(free)[0]], "rate": rate, "time_to_clamp": time}


def rest_pose(config, task, pose) -> np.ndarray:
    """The pose nearest ``pose`` (n_task,) where the environment pushes nothing: for the urethra,
    the closest path point with the path's desired orientation; for a wall or sphere, the pose
    moved along the normal to the surface (depth 0)."""
    pose = np.array(pose, dtype=float)
    env = config.environment.for_task(task)
    if config.environment.type == "urethra":
        nearest, s = env.path.closest(pose[:2])
        return np.array([nearest[0], nearest[1], 0.0, 0.0, float(env.path.tangent_angle(s))])
    point = _pose_point(task, pose)
    depth = float(env.depth(point[None])[0])
    pose[task.translation] += depth * (task.translation_axes @ env.contact_normal(point))
    return pose


_NEUTRAL_TOLERANCE = 1e-8
"""|z - 1| below which an eigenvalue counts as 1 (:func:`_neutral_count`): the finite
differences' rounding puts a neutral one within ~1e-10 of it; the slowest real modes of the loops
analysed (an integral of K_i T ~ 1e-4 per sample, a handle's slow drift) lie orders further."""


def _neutral_count(A0, Ak, Ab, k0: float, b0: float) -> int:
    """How many eigenvalues of A(k, b) stay at 1 (within ``_NEUTRAL_TOLERANCE``) over the
    environment's range of k and b: those of A0, of A at half and twice k0 (+1e3 N/m) and at
    twice b0 (+1 N s/m), the fewest of the four."""
    b = max(2.0 * b0, b0 + 1.0)
    mats = (A0, A0 + (-0.5 * k0 + 1.0) * Ak, A0 + (k0 + 1e3) * Ak, A0 + (b - b0) * Ab)
    return int(min(np.count_nonzero(np.abs(np.linalg.eigvals(m) - 1.0) <= _NEUTRAL_TOLERANCE) for m in mats))


def _still_reference(mech, position, rotation):
    """The hand holding still at a tool pose (its translation coordinates and orientation)."""
    from ..simulation.coupled import HandReference

    task = mech.task
    if task.is_paper:
        return HandReference.still(position[:2].copy(), rotation.copy())
    return HandReference.still(task.translation_coordinates(position).copy(), rotation.copy(), task.n)


def _with_stiffness(config, k: float):
    """The config with the environment's translational stiffness k [N/m]."""
    return dataclasses.replace(config, environment=config.environment.with_gains(k))


def _first_unstable(lin: LinearisedLoop, k_lo: float, k_hi: float, b=None, points: int = 120,
                    fast: bool = True) -> float | None:
    """The lowest k in [k_lo, k_hi] with spectral radius >= 1: the first unstable k of a grid
    (k_lo and ``points`` k geometric from 1 N/m to k_hi), then the root of radius = 1 in the
    grid interval below it (Brent's method, 1e-10 relative).

    The grid is scanned from below at every ``_STRIDE``-th k, a chunk at a time (no k above the
    first unstable one is evaluated), then at the k between the last stable and the first
    unstable of those: the grid interval of the full scan unless a whole unstable window lies
    between two scanned k (a ratio k_hi^(_STRIDE / points), 1.39 for the defaults).
    ``fast`` False: the full scan then bisection to 1e-8 relative (the former algorithm, which
    the tests compare this one with)."""
    ks = np.concatenate(([k_lo], np.geomspace(max(k_lo, 1.0), k_hi, points))) if k_hi > 1 else np.linspace(
        k_lo, k_hi, points)

    def radius(k):
        return lin.radius(k, None if b is None else np.full_like(k, b))

    if not fast:
        return _first_unstable_reference(radius, ks)
    scanned = np.unique(np.append(np.arange(0, len(ks), _STRIDE), len(ks) - 1))
    first = None
    for start in range(0, len(scanned), _CHUNK):
        chunk = scanned[start : start + _CHUNK]
        bad = np.nonzero(radius(ks[chunk]) >= 1.0)[0]
        if len(bad):
            j = start + int(bad[0])
            first, below = int(scanned[j]), int(scanned[j - 1]) if j else -1
            break
    if first is None:
        return None
    between = np.arange(below + 1, first)
    if len(between):
        bad = np.nonzero(radius(ks[between]) >= 1.0)[0]
        first = int(between[bad[0]]) if len(bad) else first
    if first == 0:
        return float(ks[0])
    lo, hi = float(ks[first - 1]), float(ks[first])
    return float(brentq(lambda k: radius(np.array([k]))[0] - 1.0, lo, hi, xtol=1e-12 * hi, rtol=1e-10))


_STRIDE = 4  # every 4th grid k scanned first (see _first_unstable)
_CHUNK = 8  # scanned k per eigenvalue batch


def _first_unstable_reference(radius, ks) -> float | None:
    """:func:`_first_unstable` by the full scan of ``ks`` and bisection to 1e-8 relative."""
    r = radius(ks)
    bad = np.nonzero(r >= 1.0)[0]
    if len(bad) == 0:
        return None
    i = int(bad[0])
    if i == 0:
        return float(ks[0])
    lo, hi = ks[i - 1], ks[i]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if radius(np.array([mid]))[0] >= 1.0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-8 * hi:
            break
    return float(0.5 * (lo + hi))


def predict(config, mech=None, pose=None, k_range=(0.0, 20000.0), substeps: int | None = None,
            exact_zoh: bool = False, refine: bool = True, fast: bool = True,
            backend: str = "auto") -> StabilityPrediction:
    """k_max [N/m] of the simulated coupled loop over a factor on its translational stiffness.

    The environment's x and y stiffness are set to one k swept over ``k_range`` (the rotational
    stiffness and all damping as configured); k_max is the first k at which the spectral radius
    reaches 1. With ``refine`` the equilibrium is re-solved at the k_max found and the search
    repeated there (the equilibrium moves with k). ``fast`` False: the former, slower numerics
    (see :func:`linearise`, :func:`_first_unstable`), to compare with. ``backend``: the loop
    linearised (:func:`~haptic_pin.simulation.loop.build_loop`: by default the compiled loop the
    simulator runs where the kernel covers the law, else the Python reference).

    Raises:
        LinearisationError, ConfigError.
    """
    k_lo, k_hi = (float(k_range[0]), float(k_range[1]))
    if not (np.isfinite(k_lo) and np.isfinite(k_hi) and 0 <= k_lo < k_hi):
        raise ConfigError(f"the stiffness range must be finite with 0 <= k_min < k_max, got {k_range}", "k_range")
    lin, point = linearise(config, mech, pose, substeps, exact_zoh, fast, backend)
    k_search = k_lo
    if k_lo == 0.0 and lin.assumptions[4].startswith("the handle released"):
        k_search = min(1.0, k_hi)  # released, k = 0 holds the tool nowhere: a direction free at k = 0 only
    k_max = _first_unstable(lin, k_search, k_hi, fast=fast)
    at_k_max = lin  # the linearisation k_max was found on (its mode just above k_max is unstable)
    if refine and k_max is not None and k_max > k_search:
        lin_at = linearise(_with_stiffness(config, k_max), mech, point.pose, substeps, exact_zoh, fast, backend)[0]
        k_ref = _first_unstable(lin_at, max(k_search, 0.8 * k_max), min(k_hi, 1.25 * k_max), fast=fast)
        if k_ref is not None:
            k_max, at_k_max = k_ref, lin_at
    k_conf = lin.k0
    radius = float(lin.radius(np.array([k_conf]))[0])
    mode = None
    if k_max is not None:
        mode = at_k_max.mode(max(k_max * (1 + 1e-3), k_max + 1e-6, k_search))
        if k_max <= k_search:
            k_max = k_lo  # unstable at the bottom of the range
    return StabilityPrediction(k_conf, radius < 1.0, radius, k_max, mode, (k_lo, k_hi), point, lin)


def still_session(config, pose, offset: float = 0.001, duration: float = 2.0, task=None):
    """A session in which the hand holds still at ``pose`` moved ``offset`` [m] along the
    environment's normal there (:meth:`contact_normal`: the path's normal for the urethra, the
    outward normal of a wall or sphere, so a negative offset presses into those): the nonlinear
    check of a prediction (the tool starts there, the environment pushes it back, and the
    transient shows whether the loop decays or grows).

    Args:
        pose: task pose, shape (n_task,). task: the device's task (default: the paper's).

    Returns:
        :class:`~haptic_pin.session.Session` at the config's rate.
    """
    from ..session import Session
    from ..taskspace import PAPER_TASK

    task = task or PAPER_TASK
    pose = np.array(pose, dtype=float)
    env = config.environment.for_task(task)
    pose[task.translation] += offset * (task.translation_axes @ env.contact_normal(_pose_point(task, pose)))
    time = np.arange(int(round(duration * config.rate)) + 1) / config.rate
    return Session(time, np.tile(pose, (len(time), 1)), f"still hand {offset * 1e3:g} mm off the path")


def pressing_session(config, pose, depth: float, duration: float = 2.0, ramp: float = 0.5, task=None):
    """A session in which the hand presses slowly into a contact environment (a wall, a sphere)
    and holds: from the surface above ``pose`` (its translation moved along the normal to depth 0)
    to ``depth`` [m] inside (> 0: in) along a minimum-jerk ramp over ``ramp`` [s], then still. The
    nonlinear check of a prediction against a one-sided environment: a hand put in the wall at
    once makes the tool bounce off (and a one-sided wall's bounce hides the growth that a linear
    analysis in contact predicts); pressed slowly, the tool stays in contact and its oscillation
    grows above k_max and decays below it.

    Args:
        pose: task pose, shape (n_task,). task: the device's task (default: the paper's).

    Returns:
        :class:`~haptic_pin.session.Session` at the config's rate.

    Raises:
        ConfigError: an environment that is not a contact one (the urethra: use :func:`still_session`).
    """
    from ..session import Session, min_jerk
    from ..taskspace import PAPER_TASK

    task = task or PAPER_TASK
    if not hasattr(config.environment, "bilateral"):
        raise ConfigError("a pressing session needs a contact environment (a wall or a sphere); "
                          "for the urethra path use still_session", "environment.type")
    if not (np.isfinite(ramp) and 0.0 < ramp < duration):
        raise ConfigError(f"the ramp must be a finite time > 0 s and below the duration, got {ramp}", "ramp")
    surface = rest_pose(config, task, pose)
    env = config.environment.for_task(task)
    normal = task.translation_axes @ env.contact_normal(_pose_point(task, surface))
    time = np.arange(int(round(duration * config.rate)) + 1) / config.rate
    poses = np.tile(surface, (len(time), 1))
    poses[:, task.translation] -= depth * min_jerk(time, 0.0, ramp)[:, None] * normal[None, :]
    return Session(time, poses, f"hand pressing {depth * 1e3:g} mm into the {config.environment.type} over {ramp:g} s")


def _pose_point(task, pose) -> np.ndarray:
    """The tool point in world [m] (3,) of a task pose (n_task,) from its translation rows (least
    squares when they do not span world; the paper's x, y give [x, y, 0])."""
    axes = task.translation_axes
    coordinates = np.asarray(pose, dtype=float)[task.translation]
    if np.array_equal(axes @ axes.T, np.eye(len(axes))):  # orthonormal rows: the projection
        return axes.T @ coordinates
    return np.linalg.lstsq(axes, coordinates, rcond=None)[0]


def _swing_row(config, mech, point) -> np.ndarray:
    """The tool's swing along the environment's normal at the operating point per joint motion,
    e . (J dq) [m per rad], shape (n_ind,): e the normal (world) on the task's translation rows
    (the path's normal in x, y for the paper's device; a wall's or sphere's normal)."""
    task = mech.task
    normal = config.environment.for_task(task).contact_normal(_pose_point(task, point.pose))
    e = np.zeros(task.n)
    e[task.translation] = task.translation_axes @ normal
    return e @ mech.state(point.q_ind, np.zeros(mech.n_ind)).jacobian


def k_max_config(config, **kwargs) -> float | None:
    """:func:`predict`'s k_max_sampled [N/m] (None: stable to the top of the range)."""
    return predict(config, **kwargs).k_max_sampled


def config_stability(config, mech=None, pose=None, fast: bool = True) -> dict:
    """The stability metrics of a configuration for sweeps: {"k_max_sampled": float | None,
    "stable": bool, "spectral_radius": float} (see :func:`predict`; k_max without the
    equilibrium's refinement at k_max, which moves it by < 0.1 % and doubles the cost)."""
    p = predict(config, mech, pose, refine=False, fast=fast)
    return {"k_max_sampled": p.k_max_sampled, "stable": p.stable, "spectral_radius": p.spectral_radius}


# ---------------------------------------------------------------------------- what limits it
_INF = float("inf")


def limiting_factors(config, mech=None, pose=None, k_range=(0.0, 20000.0)) -> list[dict]:
    """k_max [N/m] with each element of the loop made ideal in turn (those that are not already):
    [{"element": str, "k_max_sampled": float | None}], the configured loop first. Each line is
    one :func:`predict` (without refinement), about 0.3 s."""
    from ..mechanism import Mechanism

    mech = mech or Mechanism.default()
    config = config.for_joints(mech.independent_joints).for_task(mech.task)  # (a named grip as its numbers)
    d, e, sensor, hand = config.device, config.encoder, config.sensor, config.hand
    candidates = [
        ("as configured", {}, True),
        ("no acceleration filter (raw difference)", {"encoder": {"acceleration_cutoff": _INF}},
         np.isfinite(e.acceleration_cutoff) and any(e.counts_per_rev)),
        ("no velocity filter (raw difference)", {"encoder": {"velocity_cutoff": _INF}},
         np.isfinite(e.velocity_cutoff) and any(e.counts_per_rev)),
        ("exact encoders (true q, v, a)", {"encoder": {"counts_per_rev": [0.0] * 5}}, any(e.counts_per_rev)),
        ("no sensor filter", {"sensor": {"bandwidth": _INF}}, np.isfinite(sensor.bandwidth)),
        ("links' masses as modelled", {"device": {"mass_scale": 1.0}}, d.mass_scale != 1.0),
        ("drive gains as modelled", {"device": {"torque_constant_scale": 1.0, "amplifier_gain_scale": 1.0}},
         d.torque_constant_scale != 1.0 or d.amplifier_gain_scale != 1.0),
        ("no command delay", {"device": {"delay": 0}}, d.delay != 0),
        ("hand's damping doubled (a firmer grip)", {"hand": {"damping": [2.0 * x for x in hand.damping]}}, True),
    ]
    out = []
    for name, change, applies in candidates:
        if applies:
            try:
                k = predict(config.replace(change), mech, pose, k_range, refine=False).k_max_sampled
            except LinearisationError:
                k = 0.0  # no equilibrium: the loop drifts or diverges
            out.append({"element": name, "k_max_sampled": k})
    return out


def substep_convergence(config, mech=None, pose=None, k_range=(0.0, 20000.0)) -> list[dict]:
    """k_max [N/m] with 1, 2 and 4 integrator steps per period and with the exact zero-order
    hold of the linearised plant: [{"integrator": str, "k_max_sampled": float | None}]."""
    out = []
    for steps in (1, 2, 4):
        k = predict(config, mech, pose, k_range, substeps=steps, refine=False).k_max_sampled
        out.append({"integrator": f"{steps} RK4 step(s) per period", "k_max_sampled": k})
    k = predict(config, mech, pose, k_range, exact_zoh=True, refine=False).k_max_sampled
    out.append({"integrator": "exact ZOH of the linearised plant", "k_max_sampled": k})
    return out


# ---------------------------------------------------------------------------- workspace map
@dataclass(frozen=True)
class StiffnessMap:
    """k_max [N/m] over a plane of the workspace, shape (ny, nx) (NaN where the pose cannot be
    analysed; k_range[1] where stable to the top), the unstable mode's frequency [Hz] and axis
    index (into ``wrench_axes``; -1 when none) there; ``xs``, ``ys`` [m] the grid's coordinates,
    named ``coordinates`` (the task rows: x, y for the paper's plane, the two rows along a wall)."""

    xs: np.ndarray
    ys: np.ndarray
    k_max: np.ndarray
    frequency: np.ndarray
    axis: np.ndarray
    k_range: tuple
    coordinates: tuple = ("x", "y")
    wrench_axes: tuple = AXES

    @property
    def minimum(self) -> float:
        """The stiffest wall renderable everywhere on the grid [N/m]."""
        return float(np.nanmin(self.k_max))


def stiffness_map(config, mech=None, nx: int = 10, ny: int = 10, margin: float = 0.0,
                  k_range=(0.0, 20000.0), progress=None) -> StiffnessMap:
    """k_max over a plane of the workspace grid of ``haptic model`` (the declared workspace,
    ``margin`` [m] wider).

    The paper's urethra path: over the five-bar plane, at each point the tool's X' along the
    path's direction there, and the tissue's wall through the point (the path moved so that its
    closest point is the point: the same normal, no static force). A wall whose normal is one of
    the task's three translation rows (the delta's floor): over the other two rows, the tool
    1 mm into the wall at each point (the wall as configured).

    Args:
        progress: optional callable(1) after each pose.

    Raises:
        ConfigError: another environment (a sphere, a wall across the task's rows), or the
            urethra path on another task than the paper's.
    """
    from ..mechanism import Mechanism

    mech = mech or Mechanism.from_config(config)
    if config.environment.type == "wall":
        return _wall_map(config, mech, nx, ny, margin, k_range, progress)
    if config.environment.type != "urethra" or not mech.task.is_paper:
        raise ConfigError(
            f"the stiffness map covers the paper's urethra path on its five task rows or a wall along a task row; "
            f"not a {config.environment.type} on the task {', '.join(mech.task.axes)} (use zwidth or predict at "
            "given poses)", "workspace")
    return _path_map(config, mech, nx, ny, margin, k_range, progress)


def _map_point(config, mech, pose, k_range, k_max, freq, axis, i, j) -> None:
    """One grid point of a :class:`StiffnessMap` (left NaN when the pose cannot be analysed)."""
    try:
        p = predict(config, mech, pose, k_range, refine=False)
    except (LinearisationError, LoopClosureError, WorkspaceError):
        return
    k_max[i, j] = k_range[1] if p.k_max_sampled is None else p.k_max_sampled
    if p.unstable_mode is not None:
        freq[i, j] = p.unstable_mode["frequency"]
        names = mech.task.wrench_axes
        axis[i, j] = names.index(p.unstable_mode["axis"]) if p.unstable_mode["axis"] else -1


def _wall_map(config, mech, nx, ny, margin, k_range, progress) -> StiffnessMap:
    from ..design import _declared_workspace

    task = mech.task
    env = config.environment.for_task(task)
    normal = np.asarray(env.normal, dtype=float) / np.linalg.norm(env.normal)
    axes = task.translation_axes
    along = np.abs(axes @ normal)
    if len(axes) != 3 or not np.isclose(along.max(), 1.0, atol=1e-12):
        raise ConfigError(
            f"the stiffness map of a wall needs three translation rows, one along the wall's normal; the task "
            f"{', '.join(task.axes)} with normal {np.round(normal, 4).tolist()} has not", "workspace")
    k_n = int(np.argmax(along))
    a, b = (k for k in range(3) if k != k_n)
    centre, size = _declared_workspace(mech)
    xs = np.linspace(centre[a] - size[a] / 2 - margin, centre[a] + size[a] / 2 + margin, nx)
    ys = np.linspace(centre[b] - size[b] / 2 - margin, centre[b] + size[b] / 2 + margin, ny)
    k_max, freq, axis = np.full((ny, nx), np.nan), np.full((ny, nx), np.nan), np.full((ny, nx), -1)
    inside = axes[k_n] @ (np.asarray(env.point, dtype=float) - 1e-3 * normal)  # the row's coordinate 1 mm in
    rows = task.translation
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            pose = np.zeros(task.n)
            pose[rows[a]], pose[rows[b]], pose[rows[k_n]] = x, y, inside
            _map_point(config, mech, pose, k_range, k_max, freq, axis, i, j)
            if progress is not None:
                progress(1)
    return StiffnessMap(xs, ys, k_max, freq, axis, tuple(k_range), (task.axes[rows[a]], task.axes[rows[b]]),
                        task.wrench_axes)


def _path_map(config, mech, nx, ny, margin, k_range, progress) -> StiffnessMap:
    from ..design import _declared_workspace

    (cx, cy), (sx, sy) = _declared_workspace(mech)
    xs = np.linspace(cx - sx / 2 - margin, cx + sx / 2 + margin, nx)
    ys = np.linspace(cy - sy / 2 - margin, cy + sy / 2 + margin, ny)
    k_max, freq, axis = np.full((ny, nx), np.nan), np.full((ny, nx), np.nan), np.full((ny, nx), -1)
    path = config.environment.path
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            nearest, s = path.closest(np.array([x, y]))
            shift = np.array([x, y]) - nearest
            moved = dataclasses.replace(
                path, a=tuple(np.add(path.a, shift)), b=tuple(np.add(path.b, shift)), c=tuple(np.add(path.c, shift))
            )
            env = dataclasses.replace(config.environment, path=moved)
            local = dataclasses.replace(config, environment=env)
            pose = [x, y, 0.0, 0.0, float(path.tangent_angle(s))]
            _map_point(local, mech, pose, k_range, k_max, freq, axis, i, j)
            if progress is not None:
                progress(1)
    return StiffnessMap(xs, ys, k_max, freq, axis, tuple(k_range))


# ---------------------------------------------------------------------------- before a run
def stability_warning(config, mech=None) -> str | None:
    """A one-line warning when the configured loop is unstable by its own analysis, else None:
    replay, the imposed-motion force loop's sampled poles (:func:`haptic_pin.control.force_loop_poles`,
    Jury: K_p < 1 without filters); coupled, the loop that runs (:func:`predict`). Instability
    is a valid thing to simulate: the caller warns and runs."""
    from ..config import laws_of
    from ..simulation.checks import replay_force_loop_radius

    if config.mode == "replay":
        if "closed" not in laws_of(config):
            return None
        worst = replay_force_loop_radius(config)
        if worst >= 1.0:
            return (f"the replay force loop is unstable with these gains (sampled pole |z| = {worst:.4g} >= 1; "
                    "with the hand imposing the motion K_p must stay below 1)")
        return None
    try:
        p = predict(config, mech, refine=False)
    except (LinearisationError, ConfigError) as exc:
        return f"the loop that runs could not be analysed: {exc}"
    if p.stable:
        return None
    here = describe_mode(p.linearised.mode(p.k_configured), config.rate)  # the mode that grows at this k
    if p.k_max_sampled is None:  # the configured k lies above the analysed range, stable throughout
        where = f"stable to {p.k_range[1]:g} N/m, the top of the analysed range"
    elif not p.k_max_sampled:  # already unstable at the range's bottom: say what that mode is
        where = f"unstable for every k from {p.k_range[0]:g} N/m, there {describe_mode(p.unstable_mode, config.rate)}"
    else:
        where = f"unstable for k above {p.k_max_sampled:.5g} N/m"
    return f"the loop that runs is unstable at k = {p.k_configured:g} N/m ({where}); at this k: {here}"


MARGINAL = 5e-4
"""A mode with | |z| - 1 | below this (per sample) is called marginal: |z| rounds to 1.000."""


def describe_mode(mode: dict, rate: float) -> str:
    """A sampled mode as a user reads it: its frequency, |z| per sample to the digits that tell it
    from 1, and for a growing mode how long its amplitude takes to double, ln 2 / (rate ln |z|)
    [s] (the mode alone, linear: it holds while the loop stays near its operating point).

    Args:
        mode: {"frequency": Hz, "abs_z": |z| per sample} (:attr:`StabilityPrediction.unstable_mode`).
        rate: the control rate [Hz] (one sample per period).
    """
    z, frequency = float(mode["abs_z"]), float(mode["frequency"])
    growth = z - 1.0
    doubling = np.log(2.0) / (rate * np.log(z)) if z > 1.0 else None
    if abs(growth) < MARGINAL:
        size = f"1 {'+' if growth >= 0 else '-'} {abs(growth):.3g}" if growth else "1 exactly"
        fate = f"its amplitude doubles in {doubling:.3g} s" if doubling else "it neither grows nor decays"
        return f"a {frequency:.3g} Hz mode, |z| = {size} per sample (marginal: {fate})"
    fate = f"; its amplitude doubles in {doubling:.3g} s" if doubling else ""
    return f"a {frequency:.3g} Hz mode, |z| = {z:.4f} per sample{fate}"


# ---------------------------------------------------------------------------- Coulomb friction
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
    from ..mechanism import Mechanism
    from ..simulation.device import Drives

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
    swing = abs(_swing_row(config, mech, point) @ v[:n])
    return v[n : 2 * n] / max(swing, 1e-300)


def _simulated_loop(cfg, mech, k: float, point, seed: int, quantise: bool = True):
    """The coupled loop as simulated (quantised encoders, the sensor with its noise, the drives with
    their Coulomb friction and current limit) at translational stiffness k, and the still hand's
    reference at the operating point (``quantise`` False: the encoders' filters on exact angles)."""
    from ..simulation.device import Drives, ForceSensor, JointEstimator

    loop = build_loop(cfg.replace({"sensor": {}}), mech, small_signal=True,
                      gains=(k, cfg.environment.translational_gains()[1]), backend="python")
    loop.estimator = JointEstimator(cfg.encoder, loop.drives.ratio, loop.period, quantise)  # as simulated
    loop.sensor = ForceSensor(cfg.sensor, loop.period, np.random.default_rng(seed))  # with its noise
    loop.drives = Drives(mech.actuators, cfg.device)  # Coulomb friction and the current limit
    position, rotation = mech.tool_pose(point.q_ind)
    return loop, _still_reference(mech, position, rotation)


def mode_response(config, k: float, amplitude: float, duration: float = 2.0, mech=None, pose=None, seed: int = 0):
    """The nonlinear check of :func:`predict_with_coulomb`: the simulated coupled loop with every
    imperfection of ``config`` (Coulomb friction, quantised encoders, sensor noise, current limit)
    at the translational stiffness ``k`` [N/m], started at the equilibrium plus the least stable
    mode of the small-signal loop scaled to a tool swing of ``amplitude`` [m] along the
    environment's normal (the path's, a wall's), the hand holding still.

    Returns:
        (time [s] shape (N,), the tool's swing along the normal from the equilibrium [m] shape (N,)),
        NaN after the run left the workspace.
    """
    from ..mechanism import Mechanism

    mech = mech or Mechanism.from_config(config)
    cfg = _with_stiffness(config, k)
    lin, point = linearise(cfg, mech, pose)
    _, v = lin.eigenmode(lin.k0)
    n = mech.n_ind
    row = _swing_row(cfg, mech, point)
    v = v * (amplitude / abs(row @ v[:n]))  # a swing of ``amplitude`` at the tool
    v = v * np.exp(-1j * np.angle(row @ v[:n]))  # starting at its extreme: a real displacement
    loop, reference = _simulated_loop(cfg, mech, k, point, seed)
    loop.set_state_vector(lin.x_eq + v.real)
    steps = int(round(duration / loop.period))
    swing = np.full(steps, np.nan)
    q_eq = lin.x_eq[:n]
    for i in range(steps):
        swing[i] = row @ (loop.q - q_eq)
        try:
            loop.step(reference)
        except (LoopClosureError, np.linalg.LinAlgError):
            break
    return np.arange(steps) * loop.period, swing


def released_response(config, k: float, amplitude: float, duration: float = 2.0, mech=None, pose=None,
                      seed: int = 0, quantise: bool = True, frequency: float | None = None):
    """:func:`perturbed_response` with the handle released (``hand.grip = "released"``)."""
    return perturbed_response(config.replace({"hand": {"grip": "released"}}), k, amplitude, duration, mech, pose,
                              seed, quantise, frequency)


def perturbed_response(config, k: float, amplitude: float, duration: float = 2.0, mech=None, pose=None,
                       seed: int = 0, quantise: bool = True, frequency: float | None = None):
    """The nonlinear check of a prediction from its own equilibrium: the simulated coupled loop with
    every imperfection of ``config`` (quantised encoders, sensor noise, Coulomb friction, current
    limit; with the handle released: but the sensor's bias, which the analysis leaves out,
    :func:`released_drift`, the contact held both ways as analysed) at the translational
    stiffness ``k`` [N/m], started at the small-signal loop's equilibrium plus its least stable
    mode scaled to ``amplitude`` [rad] on the joint that mode moves most, the hand holding still.
    (A start from rest makes a transient that can reach the law's integral clamp, which caps a
    growing mode as a limit cycle; from the equilibrium a growing mode shows its growth.)
    ``frequency`` [Hz]: perturb instead the mode of A(k) nearest that frequency among those with
    |z| within 1 % of the largest (the mode that crosses |z| = 1 at k_max, where below it another
    one is the least stable).
    ``quantise`` False: the encoders' filters on exact angles (with the sensor's noise off too,
    the small-signal loop's own domain: near k_max its lightly damped mode is otherwise driven by
    that noise into a sustained random swing).

    Returns:
        (time [s] shape (N,), the mode's amplitude [rad] shape (N,): the joint angles' deviation
        from the equilibrium projected on the plane of the mode's joint shape (its real and
        imaginary parts), which leaves out most of what the other modes and the instruments' noise
        do), NaN after the run left the workspace.
    """
    from ..mechanism import Mechanism
    from ..simulation.kernel_loop import compiled_loop

    mech = mech or Mechanism.default()
    cfg = _with_stiffness(config, k).for_joints(mech.independent_joints).for_task(mech.task)
    if released_handle(cfg, mech.task):
        cfg, pose = _released_operating_config(cfg, mech, pose)
    lin, point = linearise(cfg, mech, pose)
    _, v = lin.eigenmode(lin.k0)
    if frequency is not None:
        w, vectors = np.linalg.eig(lin.matrix(lin.k0))
        near = np.nonzero(lin._kept(w) & (np.abs(w) >= 0.99 * np.abs(w[lin._kept(w)]).max()))[0]
        hz = np.abs(np.angle(w[near])) / (2.0 * np.pi * lin.period)
        v = vectors[:, near[int(np.argmin(np.abs(hz - frequency)))]]
    n = mech.n_ind
    j = int(np.argmax(np.abs(v[:n])))
    v = v * (amplitude / abs(v[j])) * np.exp(-1j * np.angle(v[j]))  # a real start at the mode's extreme
    loop, reference = _simulated_loop(cfg, mech, k, point, seed, quantise)
    loop.set_state_vector(lin.x_eq + v.real)
    steps = int(round(duration / loop.period))
    q = np.full((steps, n), np.nan)
    compiled = compiled_loop(loop, loop.controller.environment)
    if compiled is not None:
        tile = lambda a: np.tile(a, (steps,) + (1,) * a.ndim)  # noqa: E731
        out = compiled.run(tile(reference.position), tile(reference.rotation), tile(reference.velocity))
        q[:] = out["q"]
    else:
        for i in range(steps):
            q[i] = loop.q
            try:
                loop.step(reference)
            except (LoopClosureError, np.linalg.LinAlgError):
                break
    basis, r = np.linalg.qr(np.column_stack((v[:n].real, v[:n].imag)))
    basis = basis[:, np.abs(np.diag(r)) > 1e-6 * np.abs(r).max()]  # (a real mode: one column)
    return np.arange(steps) * loop.period, np.linalg.norm(basis.T @ (q - lin.x_eq[:n]).T, axis=0)
