"""A prediction against the nonlinear simulation it predicts: does the loop decay below k_max and
grow above it, at the rate the linearisation says?

:func:`boundary_check` runs the coupled loop at ``factor`` x k_max and returns the measured ratio
of its least stable mode's amplitude, late over early, beside the linear prediction of that ratio
(|z| over the same samples). Two ways to run it:

* from the analysed equilibrium plus the mode (:func:`~.predictive.perturbed_response`; the
  released handle included), the mode's amplitude measured on its joint shape — the way for modes
  a start from rest would push to the law's integral clamp, which caps a growing mode;
* ``pressing`` [m]: the hand pressing that deep into a one-sided contact environment along a slow
  ramp and holding (:func:`~.predictive.pressing_session`, through :func:`haptic_pin.simulation.simulate`),
  the swing of the force on the hand along the normal measured — a hand put into a wall at once
  makes the tool bounce off, and the bounce hides the growth.

The run is made long enough for the prediction to change the amplitude by a factor 2.
"""

from __future__ import annotations

import numpy as np

from ..simulation import simulate
from .nonlinear import perturbed_response, pressing_session
from .operating import rest_pose

__all__ = ["boundary_check", "agrees"]

_WINDOW = 250  # [samples] the early and the late window


def _mode_z(prediction, k: float, frequency: float | None) -> float:
    """|z| at k of the least stable mode, or of the mode nearest ``frequency`` [Hz] among those
    within 1 % of it."""
    lin = prediction.linearised
    if frequency is None:
        return float(lin.radius([k])[0])
    w = np.linalg.eigvals(lin.matrix(k))
    w = w[lin._kept(w)]
    w = w[np.abs(w) >= 0.99 * np.abs(w).max()]
    return float(np.abs(w[np.argmin(np.abs(np.abs(np.angle(w)) / (2.0 * np.pi * lin.period) - frequency))]))


def boundary_check(config, prediction, factor: float, mech, pressing: float | None = None, quantise: bool = True,
                   follow_boundary_mode: bool = False, cap: float = 12.0) -> tuple[float, float]:
    """(measured, predicted) late-over-early amplitude ratio at ``factor`` x k_max.

    Args:
        config: the configuration predicted (its imperfections are simulated; with ``pressing`` the
            session is the pressing hand's).
        prediction: its :class:`~.predictive.StabilityPrediction` (k_max inside the range).
        factor: of k_max, e.g. 0.9 and 1.1.
        mech: the mechanism.
        pressing: [m] press the hand this deep into the (one-sided) environment instead of starting
            from the equilibrium.
        quantise: False: the encoders' filters on exact angles (from the equilibrium only).
        follow_boundary_mode: follow the mode that crosses |z| = 1 at k_max (its frequency) rather
            than the least stable at this k (from the equilibrium only).
        cap: the longest run [s].
    """
    k = factor * prediction.k_max_sampled
    frequency = prediction.unstable_mode["frequency"] if follow_boundary_mode else None
    z = _mode_z(prediction, k, frequency)
    rate = 1.0 / prediction.linearised.period
    samples = int(np.clip(np.log(2.0) / abs(np.log(z)) + 2 * _WINDOW, 2 * rate, cap * rate))
    if pressing is None:
        _, amplitude = perturbed_response(config, k, 1e-5, samples / rate, mech, prediction.operating_point.pose,
                                          quantise=quantise, frequency=frequency)
        early, late = np.nanmax(amplitude[:_WINDOW]), np.nanmax(amplitude[-_WINDOW:])
        return float(late / early), float(z ** (len(amplitude) - _WINDOW))
    ramp = 0.5
    settle = int(round((ramp + 0.5) * rate))  # (the ramp, then half a second)
    duration = (samples + settle) / rate
    cfg = config.replace({"environment": {"stiffness": k}, "session": {"duration": duration}})
    surface = rest_pose(cfg, mech.task, prediction.operating_point.pose)
    normal = np.zeros(mech.task.n)
    normal[mech.task.translation] = mech.task.translation_axes @ cfg.environment.for_task(mech.task).contact_normal(
        surface[mech.task.translation] @ mech.task.translation_axes)
    session = pressing_session(cfg, surface, pressing, duration, ramp, task=mech.task)
    loop = simulate(cfg, mech, session).loops["closed_loop"]
    if loop.diverged_at is not None:
        return float("inf"), float(z ** samples)
    force = loop.f_user @ normal
    force = force - np.median(force[-_WINDOW:])
    early = np.abs(force[settle : settle + _WINDOW]).max()
    return float(np.abs(force[-_WINDOW:]).max() / early), float(z ** (len(force) - settle - _WINDOW))


def agrees(measured: float, predicted: float, within: float = 1.5) -> bool:
    """The measured ratio on the predicted side of 1, its log within a factor ``within`` of the
    predicted one's."""
    if not np.isfinite(measured):
        return predicted > 1.0
    lm, lp = np.log(measured), np.log(predicted)
    return bool((lm > 0) == (lp > 0) and abs(lp) / within < abs(lm) < within * abs(lp))
