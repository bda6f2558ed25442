"""The replay's compiled loops: :func:`replay_force_loop` runs :class:`~.replay.ReplayLoop`'s
force loop (the sensor, F_in, the drives, the delay line, with or without the hold, the passivity
layer and its record) on the terms precomputed along the motion, for the laws
:mod:`.kernel_coverage` covers (any inertia option and torque compensation: those are in the
precomputed terms); :func:`estimates_along` is the encoders' filters along a motion
(``JointEstimator.along`` without importing scipy.signal). Both in C++ (src/loop.cpp ``replay``,
``estimate_along``), their parameters the elements' own ``kernel_params()``.
"""

from __future__ import annotations

import numpy as np

from ..kernel_types import available, compiled
from .device import Drives, ForceSensor, JointEstimator
from .kernel_coverage import unsupported_law

__all__ = ["estimates_along", "passivity_record", "replay_force_loop"]


def passivity_record(rows, layer, n: int, truth: bool) -> dict:
    """The layer's record as ``runner._PassivityRecord.arrays`` gives it, from the kernel's rows
    (src/law_elements.hpp ``Passivity::record``, then the true port energy with ``truth``), N = n
    periods, NaN on the rows not done."""
    m, n_task = len(layer.energy), len(layer.added)
    sizes = [m, m, 1, 1, 1, n_task] + ([m] if truth else [])
    full = np.full((n, sum(sizes)), np.nan)
    rows = np.asarray(rows, dtype=float).reshape(-1, sum(sizes))
    full[: len(rows)] = rows
    parts = [np.ascontiguousarray(x) for x in np.split(full, np.cumsum(sizes)[:-1], axis=1)]
    out = dict(zip(("energy", "expected", "bound", "shortfall", "margin", "added", "true_energy"), parts))
    for key in ("bound", "shortfall", "margin"):
        out[key] = out[key][:, 0].copy()
    return {**out, "axes": tuple(layer.task.wrench_axes)}


def replay_force_loop(controller, drives: Drives, sensor: ForceSensor, period: float, hold: bool, plant, estimates,
                      out: dict | None = None):
    """:class:`~.replay.ReplayLoop` along a whole motion in one compiled call, on the terms precomputed along
    the motion (``plant``: J^-T, the torque the device takes, F_des; ``estimates``: the law's
    model torque, J^T, F_des, and for a passivity layer its Jacobian and angles): (F_T (N, n_task),
    the readings (N, n_task), the applied torque (N, n_ind), saturated (N,)), or None when the law
    is not covered (a law of another class, the Python backend: the Python loop runs). With a
    passivity layer, ``out`` (a dict) receives its record as :attr:`LoopResult.passivity
    <haptic_pin.simulation.runner.LoopResult.passivity>`. The sensor's noise is drawn from
    ``sensor`` beforehand (the stream the Python loop reads)."""
    if unsupported_law(controller) is not None or type(drives) is not Drives or type(sensor) is not ForceSensor:
        return None
    if getattr(sensor, "delay", 0):  # (friction and cogging are in the precomputed terms; the delay is not)
        return None
    c = np.ascontiguousarray
    tau_model, f_des = c(estimates.tau_model, dtype=np.float64), c(estimates.f_des, dtype=np.float64)
    n, m = tau_model.shape[0], f_des.shape[1]
    draws = n + (not hold)
    noise = np.zeros((n + 1, m))
    if sensor.noisy:
        noise[:draws] = sensor.white(draws)
    layer = controller.passivity
    f_user, f_sensor = np.empty((n, m)), np.empty((n, m))
    tau, saturated = np.empty_like(tau_model), np.zeros(n, dtype=bool)
    empty = np.zeros(0)
    if layer is None:
        jacobian = angles = rows = empty
    else:
        jacobian, angles = c(estimates.jacobian, dtype=np.float64), c(estimates.q_ind, dtype=np.float64)
        rows = np.empty((n, 2 * len(layer.energy) + 3 + m))
    controller.reset()
    compiled.replay(
        c(plant.jac_inv_t, dtype=np.float64), c(plant.tau_taken, dtype=np.float64), tau_model,
        c(estimates.jac_t, dtype=np.float64), f_des, noise, sensor.noisy, controller.kernel_params(period),
        None if layer is None else layer.kernel_params(tau_model.shape[1]), drives.kernel_params(),
        sensor.kernel_params(m), int(drives.delay), float(period), bool(hold), f_user, f_sensor, tau, saturated,
        jacobian, angles, rows,
    )
    if layer is not None and out is not None:
        out.update(passivity_record(rows, layer, n, False))
    return f_user, f_sensor, tau, saturated


def estimates_along(estimator: JointEstimator, q: np.ndarray, v: np.ndarray, a: np.ndarray):
    """:meth:`JointEstimator.along <haptic_pin.simulation.device.JointEstimator.along>` compiled
    (the same recursion as its ``update``, without importing scipy.signal): the estimates (q, v,
    a) along the motion (shapes (N, n_ind)), the estimator left as after the last sample; None
    without the compiled kernel."""
    if not available() or type(estimator) is not JointEstimator or estimator.phase.any():
        return None
    if estimator.exact:
        return q, v, a
    q = np.ascontiguousarray(q, dtype=np.float64)
    out = tuple(np.empty_like(q) for _ in range(3))
    compiled.estimate_along(q, estimator.kernel_params(), *out)
    if len(q):
        estimator.q, estimator.v, estimator.a = (x[-1].copy() for x in out)
    return out
