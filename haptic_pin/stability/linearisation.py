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
zero), and the k grid is scanned at every 4th point (:meth:`.linearised.LinearisedLoop.first_unstable`).
``fast=False`` runs the former numerics (full Jacobian Newton, every column, the whole grid), which
the tests compare with: k_max to 1e-5 relative (measured: ~1e-6, the rounding of the differences).
"""

from __future__ import annotations

import dataclasses
import functools
import threading

import numpy as np
from scipy.linalg import expm, lstsq

from .._threads import single_blas_thread
from ..control import ClosedLoopController, OpenLoopController
from ..exceptions import ConfigError, LoopClosureError
from ..mechanism import Mechanism
from ..simulation.loop import build_loop, small_signal_config
from .linearised import LinearisedLoop, layout_offset, neutral_count
from .operating import (
    LinearisationError,
    OperatingPoint,
    operating_point,
    released_handle,
    released_operating_config,
    still_reference,
)

__all__ = ["linearise"]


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
    law = loop.controller
    if type(law) not in (OpenLoopController, ClosedLoopController) or law.passivity is not None:
        return None
    layout = loop.state_layout()
    if loop.estimator.exact:  # the estimate is the true (q, v)
        return np.arange(layout_offset(layout, "v") + loop.n)
    rows = np.r_[layout_offset(layout, "estimator_q") : layout_offset(layout, "estimator_v") + loop.n]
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
    i = layout_offset(loop.state_layout(), "reading")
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


def _compiled(loop) -> bool:
    """Whether ``loop`` is the compiled twin of a Python loop (its period costs ~0.1 ms against
    the Python loop's ~0.7 ms: it sets which chord is the cheaper, see :func:`_equilibrium`)."""
    return getattr(loop, "twin", None) is not None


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


def _equilibrium(loop, point: OperatingPoint, reference, iterations: int = 60, fast: bool = True, near=None):
    """The equilibrium x = step(x) by chord-Newton iterations (a step halved while it leaves the
    workspace) to a residual of 1e-12 relative or, when rounding stops it above that, the floor
    it reaches below 1e-9; and whether it was found (False: a loop that runs away from every
    start, returned at rest at the pose). The chord is refreshed whenever an iteration does not
    halve the residual, else given Broyden's rank-one update along the step taken; it is
    :func:`_chord_jacobian` with the exact-ZOH plant (on the Python loop, whose continuous
    dynamics cost less than its substeps), then (once a fresh one fails to halve the residual,
    and from the start on the compiled loop, whose substeps cost less) with the simulator's
    plant; ``fast`` False: :func:`_jacobian`, no update. ``near``: (x, A) of the same loop at
    nearby gains (the equilibrium and the map of a linearisation there) start the iterations
    instead of :func:`_initial_state` and a first chord (only the speed changes: the residual
    they converge on is this loop's)."""
    chords = [functools.partial(_chord_jacobian, exact_zoh=True), _chord_jacobian] if fast else [_jacobian]
    level, fresh = (1 if fast and _compiled(loop) else 0), True
    if near is not None and fast:
        x, A = near[0].copy(), near[1].copy()
    else:
        x = _initial_state(loop, point)
        A = chords[level](loop, x, reference)
    eye = np.eye(len(x))
    r = _period(loop, x, reference) - x
    refreshes = 0
    for _ in range(iterations):
        if np.all(np.abs(r) <= 1e-12 * np.maximum(1.0, np.abs(x))):
            break
        # (complete orthogonal factorisation, gelsy: the minimum-norm step as the SVD's, a third of its cost)
        dx = lstsq(A - eye, -r, lapack_driver="gelsy", check_finite=False)[0] if fast else np.linalg.lstsq(
            A - eye, -r, rcond=None)[0]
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


def linearise(config, mech=None, pose=None, substeps: int | None = None,
              exact_zoh: bool = False, fast: bool = True,
              backend: str = "auto", near: LinearisedLoop | None = None) -> tuple[LinearisedLoop, OperatingPoint]:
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
        near: a linearisation of the same loop at the same pose and other gains (e.g. the
            stiffness moved to k_max): its equilibrium and its map there start the equilibrium's
            iterations (fewer periods, no first chord; the equilibrium is this config's).

    Raises:
        LinearisationError: no equilibrium, a pose outside the workspace, saturated drives.
    """
    # a fresh copy of the caller's mechanism: its closure solves warm-start from their last
    # solution, and the caller's stays as it was (so the result does not depend on its history)
    mech = Mechanism.from_config(config) if mech is None else _fresh_copy(mech)
    with single_blas_thread():  # small matrices: OpenBLAS's threads only spin (expm: 0.02 -> 16 ms loaded)
        return _linearise(config, mech, pose, substeps, exact_zoh, fast, backend, near)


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


def _rigid_drives(config) -> None:
    """Raise a ConfigError naming ``device.joint_stiffness`` when a drive is compliant: the
    analysis linearises the rigid device's (q, v) (run the compliant one with ``haptic simulate``
    in coupled mode)."""
    stiffness = config.device.joint_stiffness
    if any(stiffness.values() if isinstance(stiffness, dict) else stiffness):
        raise ConfigError("the stability analysis models rigid drives: device.joint_stiffness must be 0 (run the "
                          "compliant device with haptic simulate in coupled mode)", "device.joint_stiffness")


def _linearise(config, mech, pose, substeps, exact_zoh, fast, backend, near):
    config = config.for_joints(mech.independent_joints).for_task(mech.task)  # (a named grip as its numbers)
    _rigid_drives(config)
    released = released_handle(config, mech.task)
    if released:
        config, pose = released_operating_config(config, mech, pose)
    small = small_signal_config(config)
    point = operating_point(small, mech, pose)
    if released:
        point = dataclasses.replace(point, source=point.source + ", relaxed to where the environment pushes nothing "
                                    "(the handle released rests there)")
    k0, b0 = config.environment.translational_gains()
    loop = build_loop(small, mech, small_signal=True, gains=(k0, b0), substeps=substeps, own_model=True,
                      backend=backend, true_mech=_fresh_copy(mech, small.device.mass_scale))
    position, rotation = mech.tool_pose(point.q_ind)
    reference = still_reference(mech, position, rotation)
    try:
        start = None
        if near is not None and near.layout == loop.state_layout() and "no equilibrium" not in near.assumptions[4]:
            start = (near.x_eq, near.matrix(k0, b0))
        x_eq, at_equilibrium = _equilibrium(loop, point, reference, fast=fast, near=start)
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
    neutral = neutral_count(A0, Ak, Ab, k0, b0)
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
