"""k_max of the loop that runs (:func:`predict`): the first translational stiffness at which the
linearised loop's spectral radius reaches 1 and the mode that grows there; the metrics a sweep
keeps, what limits k_max (each element made ideal in turn, the integrator), and the warning
before a run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import laws_of
from ..exceptions import ConfigError
from ..mechanism import Mechanism
from ..simulation.checks import replay_force_loop_radius
from .linearisation import linearise
from .linearised import LinearisedLoop
from .operating import LinearisationError, OperatingPoint, with_stiffness

__all__ = [
    "config_stability", "describe_mode", "k_max_config", "limiting_factors", "MARGINAL", "predict",
    "stability_warning", "StabilityPrediction", "substep_convergence",
]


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


def predict(config, mech=None, pose=None, k_range=(0.0, 20000.0), substeps: int | None = None,
            exact_zoh: bool = False, refine: bool = True, fast: bool = True,
            backend: str = "auto") -> StabilityPrediction:
    """k_max [N/m] of the simulated coupled loop over a factor on its translational stiffness.

    The environment's x and y stiffness are set to one k swept over ``k_range`` (the rotational
    stiffness and all damping as configured); k_max is the first k at which the spectral radius
    reaches 1. With ``refine`` the equilibrium is re-solved at the k_max found and the search
    repeated there (the equilibrium moves with k). ``fast`` False: the former, slower numerics
    (see :func:`linearise`, :meth:`LinearisedLoop.first_unstable`), to compare with. ``backend``: the loop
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
    k_max = lin.first_unstable(k_search, k_hi, fast=fast)
    at_k_max = lin  # the linearisation k_max was found on (its mode just above k_max is unstable)
    if refine and k_max is not None and k_max > k_search:
        lin_at = linearise(with_stiffness(config, k_max), mech, point.pose, substeps, exact_zoh, fast, backend,
                           near=lin)[0]
        k_ref = lin_at.first_unstable(max(k_search, 0.8 * k_max), min(k_hi, 1.25 * k_max), fast=fast)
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


def k_max_config(config, **kwargs) -> float | None:
    """:func:`predict`'s k_max_sampled [N/m] (None: stable to the top of the range)."""
    return predict(config, **kwargs).k_max_sampled


def config_stability(config, mech=None, pose=None, fast: bool = True) -> dict:
    """The stability metrics of a configuration for sweeps: {"k_max_sampled": float | None,
    "stable": bool, "spectral_radius": float} (see :func:`predict`; k_max without the
    equilibrium's refinement at k_max, which moves it by < 0.1 % and doubles the cost)."""
    p = predict(config, mech, pose, refine=False, fast=fast)
    return {"k_max_sampled": p.k_max_sampled, "stable": p.stable, "spectral_radius": p.spectral_radius}


_INF = float("inf")


def limiting_factors(config, mech=None, pose=None, k_range=(0.0, 20000.0)) -> list[dict]:
    """k_max [N/m] with each element of the loop made ideal in turn (those that are not already):
    [{"element": str, "k_max_sampled": float | None}], the configured loop first. Each line is
    one :func:`predict` (without refinement), about 0.3 s."""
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


def stability_warning(config, mech=None) -> str | None:
    """A one-line warning when the configured loop is unstable by its own analysis, else None:
    replay, the imposed-motion force loop's sampled poles (:func:`haptic_pin.control.force_loop_poles`,
    Jury: K_p < 1 without filters); coupled, the loop that runs (:func:`predict`). Instability
    is a valid thing to simulate: the caller warns and runs."""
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
