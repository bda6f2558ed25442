"""The nonlinear checks of a prediction: sessions in which the hand holds still near a pose or
presses slowly into a contact environment, and the simulated coupled loop with every imperfection
started at the analysed equilibrium plus its least stable mode (:func:`mode_response`,
:func:`perturbed_response`).
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ConfigError, LoopClosureError
from ..mechanism import Mechanism
from ..session import Session, min_jerk
from ..simulation.device import Drives, ForceSensor, JointEstimator
from ..simulation.kernel_loop import compiled_loop
from ..simulation.loop import build_loop
from ..taskspace import PAPER_TASK
from .linearisation import linearise
from .operating import (
    released_handle,
    released_operating_config,
    rest_pose,
    still_reference,
    swing_row,
    tool_point,
    with_stiffness,
)

__all__ = ["mode_response", "perturbed_response", "pressing_session", "released_response", "still_session"]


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
    task = task or PAPER_TASK
    pose = np.array(pose, dtype=float)
    env = config.environment.for_task(task)
    pose[task.translation] += offset * (task.translation_axes @ env.contact_normal(tool_point(task, pose)))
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
    task = task or PAPER_TASK
    if not hasattr(config.environment, "bilateral"):
        raise ConfigError("a pressing session needs a contact environment (a wall or a sphere); "
                          "for the urethra path use still_session", "environment.type")
    if not (np.isfinite(ramp) and 0.0 < ramp < duration):
        raise ConfigError(f"the ramp must be a finite time > 0 s and below the duration, got {ramp}", "ramp")
    surface = rest_pose(config, task, pose)
    env = config.environment.for_task(task)
    normal = task.translation_axes @ env.contact_normal(tool_point(task, surface))
    time = np.arange(int(round(duration * config.rate)) + 1) / config.rate
    poses = np.tile(surface, (len(time), 1))
    poses[:, task.translation] -= depth * min_jerk(time, 0.0, ramp)[:, None] * normal[None, :]
    return Session(time, poses, f"hand pressing {depth * 1e3:g} mm into the {config.environment.type} over {ramp:g} s")


def _simulated_loop(cfg, mech, k: float, point, seed: int, quantise: bool = True):
    """The coupled loop as simulated (quantised encoders, the sensor with its noise, the drives with
    their Coulomb friction and current limit) at translational stiffness k, and the still hand's
    reference at the operating point (``quantise`` False: the encoders' filters on exact angles)."""
    loop = build_loop(cfg.replace({"sensor": {}}), mech, small_signal=True,
                      gains=(k, cfg.environment.translational_gains()[1]), backend="python")
    loop.estimator = JointEstimator(cfg.encoder, loop.drives.ratio, loop.period, quantise)  # as simulated
    loop.sensor = ForceSensor(cfg.sensor, loop.period, np.random.default_rng(seed))  # with its noise
    loop.drives = Drives(mech.actuators, cfg.device)  # Coulomb friction and the current limit
    position, rotation = mech.tool_pose(point.q_ind)
    return loop, still_reference(mech, position, rotation)


def _stepped(loop, reference, steps: int) -> np.ndarray:
    """The joint angles [rad] (steps, n_ind) of the Python loop at each period from its state, NaN
    after it left the workspace."""
    q = np.full((steps, loop.n), np.nan)
    for i in range(steps):
        q[i] = loop.q
        try:
            loop.step(reference)
        except (LoopClosureError, np.linalg.LinAlgError):
            break
    return q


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
    mech = mech or Mechanism.from_config(config)
    cfg = with_stiffness(config, k)
    lin, point = linearise(cfg, mech, pose)
    _, v = lin.eigenmode(lin.k0)
    n = mech.n_ind
    row = swing_row(cfg, mech, point)
    v = v * (amplitude / abs(row @ v[:n]))  # a swing of ``amplitude`` at the tool
    v = v * np.exp(-1j * np.angle(row @ v[:n]))  # starting at its extreme: a real displacement
    loop, reference = _simulated_loop(cfg, mech, k, point, seed)
    loop.set_state_vector(lin.x_eq + v.real)
    steps = int(round(duration / loop.period))
    q_eq = lin.x_eq[:n]
    return np.arange(steps) * loop.period, np.array([row @ (q - q_eq) for q in _stepped(loop, reference, steps)])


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
    mech = mech or Mechanism.default()
    cfg = with_stiffness(config, k).for_joints(mech.independent_joints).for_task(mech.task)
    if released_handle(cfg, mech.task):
        cfg, pose = released_operating_config(cfg, mech, pose)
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
    compiled = compiled_loop(loop, loop.controller.environment)
    if compiled is not None:
        tile = lambda a: np.tile(a, (steps,) + (1,) * a.ndim)  # noqa: E731
        q = np.asarray(compiled.run(tile(reference.position), tile(reference.rotation), tile(reference.velocity))["q"],
                       dtype=float)
    else:
        q = _stepped(loop, reference, steps)
    basis, r = np.linalg.qr(np.column_stack((v[:n].real, v[:n].imag)))
    basis = basis[:, np.abs(np.diag(r)) > 1e-6 * np.abs(r).max()]  # (a real mode: one column)
    return np.arange(steps) * loop.period, np.linalg.norm(basis.T @ (q - lin.x_eq[:n]).T, axis=0)
