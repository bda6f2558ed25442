"""Hidden truths: random simulated devices to check what identification claims against.

A hidden truth (:func:`hidden_truth`) is a device that differs from the nominal (CAD) model by
random, per-body amounts the estimator is not told: each body's mass times U(1 - s, 1 + 2 s), its
centre of mass moved by N(0, s x 1 cm) per axis, its rotational inertia about the centre of mass
times U(1 - s, 1 + 2 s) (positive definite whatever the draw), each independent joint's armature
times U(1 - s / 2, 1 + s / 2), each drive's Coulomb and viscous friction times U(1 / 2, 2), and the
drives' torque constants and amplifier gains times U(1 - s / 4, 1 + s / 8) and U(1 - s / 8,
1 + s / 4). With ``spread`` s = 0.2 the heavier-links default (masses x 1.1) lies inside the range.

:func:`coverage` is the fraction of base parameters whose true value lies within ``k`` standard
deviations of their estimate, the check that a reported %sigma is calibrated (about 95 % at k = 2
for Gaussian errors).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..config import SimulationConfig
from ..simulation.device import Drives
from .base import BaseParameters
from .bootstrap import Experiment, bootstrap
from .model import DriveCompensation

__all__ = ["HiddenTruth", "coverage", "hidden_truth"]


@dataclass(frozen=True)
class HiddenTruth:
    """A random simulated device (module docstring)."""

    mech: object
    """The true mechanism (inertias and armature drawn), a :class:`~haptic_pin.mechanism.Mechanism`."""
    config: SimulationConfig
    """The run's configuration with the true drives (friction, gains); ``device.mass_scale`` 1
    (the masses are in ``mech``)."""
    seed: int

    def base_parameters(self, base: BaseParameters) -> np.ndarray:
        """K theta_true of ``base``: the true base parameters (friction at the joint), shape (r,)."""
        drives = Drives(self.mech.actuators, self.config.for_joints(self.mech.independent_joints).device)
        return base.from_standard(base.regressor.parameters(self.mech, drives.coulomb, drives.viscous))

    @property
    def drive_gain(self) -> np.ndarray:
        """True joint torque per commanded torque of each drive [-], shape (n_ind,)."""
        return Drives(self.mech.actuators, self.config.device)._demand_gain.copy()


def hidden_truth(mech, config: SimulationConfig | None = None, seed: int = 0, spread: float = 0.2) -> HiddenTruth:
    """A random device around the nominal ``mech`` (module docstring), drawn from ``seed``.

    Args:
        config: the run's configuration whose device is redrawn (default :class:`SimulationConfig`);
            its encoders, sensor, rate and any out-of-class effect are kept.
        spread: s [-], 0 < s < 1.
    """
    config = (config or SimulationConfig()).for_joints(mech.independent_joints)
    rng = np.random.default_rng(seed)
    true = mech.clone()
    model = true.model
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        mass = inertia.mass * rng.uniform(1.0 - spread, 1.0 + 2.0 * spread)
        lever = inertia.lever + rng.normal(0.0, 0.01 * spread, 3)
        rotational = inertia.inertia * rng.uniform(1.0 - spread, 1.0 + 2.0 * spread)
        model.inertias[i] = pin.Inertia(mass, lever, rotational)
    idx = true.chain.idx_ind
    model.armature[idx] = model.armature[idx] * rng.uniform(1.0 - 0.5 * spread, 1.0 + 0.5 * spread, len(idx))
    true.sync_backend()
    dev = config.device
    n = mech.n_ind
    device = dataclasses.replace(
        dev,
        mass_scale=1.0,
        coulomb_friction=tuple(float(x) for x in np.asarray(dev.coulomb_friction) * rng.uniform(0.5, 2.0, n)),
        viscous_friction=tuple(float(x) for x in np.asarray(dev.viscous_friction) * rng.uniform(0.5, 2.0, n)),
        torque_constant_scale=float(rng.uniform(1.0 - 0.25 * spread, 1.0 + 0.125 * spread)),
        amplifier_gain_scale=float(rng.uniform(1.0 - 0.125 * spread, 1.0 + 0.25 * spread)),
    )
    return HiddenTruth(true, dataclasses.replace(config, device=device), int(seed))


def coverage(estimate: np.ndarray, sigma: np.ndarray, true: np.ndarray, k: float = 2.0) -> float:
    """The fraction of parameters with |estimate - true| <= k sigma [-] (arrays of one shape)."""
    estimate, sigma, true = (np.asarray(x, dtype=float) for x in (estimate, sigma, true))
    return float(np.mean(np.abs(estimate - true) <= k * sigma))


def fit_hidden_truth(mech, base: BaseParameters, truth: HiddenTruth, trajectory, duration: float,
                     covariance: str = "hac", replicates: int = 0, progress=None, **preprocess_options):
    """One short identification of a hidden truth, for coverage checks: the drive gains from the
    fixture pushes, one run of ``trajectory`` for ``duration`` [s] with the truth's friction fed
    forward (what :func:`~haptic_pin.identification.pipeline.identify`'s second run does with its
    first fit's), :func:`preprocess` (``preprocess_options``), the weighted least squares; with
    ``replicates`` > 0, the parametric bootstrap of that experiment
    (:func:`~haptic_pin.identification.bootstrap.bootstrap`, seeded by the truth).

    Returns:
        (the :class:`~haptic_pin.identification.estimation.FitResult`, the true base parameters,
        the :class:`~haptic_pin.identification.bootstrap.BootstrapResult` or None).
    """
    config = truth.config.for_joints(mech.independent_joints)
    drives = Drives(mech.actuators, config.device)
    law = DriveCompensation(truth.drive_gain, drives.coulomb, drives.viscous, drives.friction_velocity)
    experiment = Experiment(config, mech, base, trajectory, duration, law, dict(preprocess_options))
    result, gain = experiment.run(truth.mech, config, truth.seed, consistent=replicates > 0, covariance=covariance)
    boot = None
    if replicates > 0:
        boot = bootstrap(experiment, result.theta_base, result.theta, gain, replicates, truth.seed, progress)
    return result, truth.base_parameters(base), boot
