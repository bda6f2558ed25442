"""The parametric bootstrap of a simulated identification: its bias and its spread, from
re-running the whole experiment on the identified model.

Why: the least-squares covariance, even the sandwich of correlated residuals
(:func:`~haptic_pin.identification.estimation.hac_covariance`), sees only what varies within
one record. The errors of the identified base parameters are mostly *systematic* for a given
device and trajectory -- the zero-phase filter and the Savitzky-Golay derivatives act on a
regressor nonlinear in (q, v, a), the Coulomb step is placed by a smoothed velocity at each
reversal, the drive gains come from a fixture push with a noisy sensor -- and no residual shows
a bias. (Over 3 hidden truths the HAC sigma covered 47-60 % of the true base parameters in 2 sigma
with the torques aligned to their hold, its errors a median 1.1-3 x the spread of repeated
experiments; benchmarks/bench_identification_coverage.py.)

What: the experiment is repeated ``replicates`` times on a simulated device whose dynamics ARE
the identified model (its consistent standard parameters, friction and drive gains; the
config's instruments: encoders, sensor, rate, current limits, command delay; none of the effects
the model does not have), each replicate with what a repetition draws anew -- the F/T sensor's
noise in the fixture push (so the drive gains) and the encoders' count grid against the joint
angle (so the quantisation pattern) -- with the same trajectory, tracking law (its friction
feed-forward), pre-processing and fit. With the replicates' estimates theta*_b and the model's
own base parameters theta_m,

    bias = mean(theta*) - theta_m,          theta_bc = theta_hat - bias,
    C = cov(theta*) (1 + 1 / B),            sigma_i = t_(B-1, 0.975) / 1.96 sqrt(C_ii),

the bias-corrected estimate (Efron & Tibshirani 1993, An Introduction to the Bootstrap, ch. 10:
the bootstrap estimate of bias, subtracted where it is large against the standard error, as
here) and its covariance: the replicates' spread, plus the bias estimate's own variance (1/B
of it), the sigma widened by Student's t quantile over the normal one so that 2 sigma is a 95 %
interval with B - 1 degrees of freedom in the spread. (MacKinnon 2002, "Bootstrap inference in
econometrics", Canadian J. Economics 35(4), 615-645, for the parametric bootstrap of a
simulated data-generating process; the same idea as the instruments of IDIM-IV, Janot,
Vandanjon & Gautier 2014, Control Eng. Practice 25: the identified model simulated in closed loop
with the same reference and controller -- here to measure the estimator, not to replace it.)

Assumptions: the model's class holds (the bootstrap sees no effect it does not simulate: the
out-of-class errors of docs/guide/identification.md are beyond it); the bias changes little
between the identified model and the truth (true when it is a small fraction of the parameter,
the case for the parameters the data determine); the nuisances drawn are the experiment's
randomness. Costs one simulated experiment per replicate (~5 s of CPU for 15 s at 1 kHz).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import t as student_t

from ..config import SimulationConfig
from .base import BaseParameters
from .estimation import drive_gains, fit, preprocess
from .experiment import run_excitation, run_fixture_push
from .model import IdentifiedModel

__all__ = ["BootstrapResult", "Experiment", "bootstrap", "model_device"]


@dataclass(frozen=True)
class Experiment:
    """A simulated identification experiment, as :func:`bootstrap` repeats it."""

    config: SimulationConfig
    """The run's configuration: its instruments (encoders, sensor, rate, substeps, current
    limits, command delay) are the repetitions'; its device is replaced by the model's."""
    mech: object
    """The controller's nominal model (:class:`~haptic_pin.mechanism.Mechanism`)."""
    base: BaseParameters
    """The base parameters fitted (of a regressor of ``mech``)."""
    trajectory: object
    """The excitation (:class:`~haptic_pin.identification.excitation.FourierTrajectory`)."""
    duration: float
    """[s]."""
    friction: object = None
    """The tracking law's friction feed-forward (a
    :class:`~haptic_pin.identification.model.DriveCompensation`; None: none)."""
    preprocessing: dict = field(default_factory=dict)
    """Keywords of :func:`~haptic_pin.identification.estimation.preprocess` (cutoff,
    sign_velocity, stiction_speed, ...)."""

    def run(self, true_mech, config: SimulationConfig, seed: int, encoder_phase=0.0, drive_gain=None,
            consistent: bool = False, covariance: str = "hac"):
        """One experiment on a device: the fixture push (the drive gains), the excitation, the
        pre-processing and the weighted least squares (``consistent``: and the physically
        consistent standard parameters; ``covariance`` as :func:`fit`'s).

        Returns:
            (the :class:`~haptic_pin.identification.estimation.FitResult`, the drive gains [-]).
        """
        mech = self.mech
        config = config.for_joints(mech.independent_joints)
        fixture = run_fixture_push(config, mech, seed=seed, true_mech=true_mech, drive_gain=drive_gain)
        gain, _ = drive_gains(fixture, mech)
        data = run_excitation(config, mech, self.trajectory, self.duration, friction=self.friction,
                              true_mech=true_mech, seed=seed, encoder_phase=encoder_phase, drive_gain=drive_gain)
        processed = preprocess(data, mech, config.device.friction_velocity, **self.preprocessing)
        theta_nominal = self.base.regressor.parameters(mech)
        return fit(self.base, processed, theta_nominal, gain, consistent=consistent, covariance=covariance), gain


@dataclass(frozen=True)
class BootstrapResult:
    """What :func:`bootstrap` measured (module docstring); arrays over the r base parameters."""

    theta_base: np.ndarray
    """The bias-corrected estimate theta_hat - bias, shape (r,)."""
    bias: np.ndarray
    """mean(theta*) - theta_m, shape (r,)."""
    covariance: np.ndarray
    """cov(theta*) (1 + 1/B), shape (r, r)."""
    sigma_percent: np.ndarray
    """100 t_(B-1, 0.975) / 1.96 sqrt(C_ii) / |theta_bc_i| [%], shape (r,): 2 sigma is the 95 %
    interval."""
    replicates: np.ndarray
    """theta*_b, shape (B, r)."""
    model_base: np.ndarray
    """theta_m: the base parameters of the device the replicates ran on, shape (r,)."""
    gains: np.ndarray
    """The replicates' drive gains from their fixture pushes [-], shape (B, n_ind)."""

    @property
    def sigma(self) -> np.ndarray:
        """The standard deviations in the parameters' units (the t-widened ones), shape (r,)."""
        return self.sigma_percent / 100.0 * np.abs(self.theta_base)


def model_device(config: SimulationConfig, mech, theta: np.ndarray, gain: np.ndarray, reg):
    """The simulated device whose dynamics are identified standard parameters ``theta`` (shape
    (n_params,), consistent) with drive gains ``gain`` [-] (shape (n_ind,)): (its mechanism, its
    config: the friction of ``theta`` at the motor shafts, masses unscaled, none of Stribeck,
    cogging, compliance, sensor delay; the instruments of ``config``)."""
    joints = tuple(mech.independent_joints)
    model = IdentifiedModel(reg.names, np.asarray(theta, dtype=float), joints, np.asarray(gain, dtype=float),
                            np.zeros(len(joints)), reg.friction_velocity)
    ratio = np.array([a.ratio for a in mech.actuators])
    zeros = [0.0] * len(joints)
    device = {
        "mass_scale": 1.0,
        "coulomb_friction": (model.coulomb / ratio).tolist(),
        "viscous_friction": (model.viscous / ratio**2).tolist(),
        "friction_velocity": reg.friction_velocity,
        "stribeck_friction": zeros, "cogging_torque": zeros, "joint_stiffness": zeros, "joint_damping": zeros,
    }
    return model.mechanism(mech), config.replace({"device": device, "sensor": {"delay": 0}})


def bootstrap(experiment: Experiment, theta_hat: np.ndarray, theta: np.ndarray, gain: np.ndarray,
              replicates: int = 10, seed: int = 0, progress=None) -> BootstrapResult:
    """The parametric bootstrap of ``experiment`` (module docstring).

    Args:
        experiment: what was run (:class:`Experiment`).
        theta_hat: the estimate to correct (the weighted least squares'), shape (r,).
        theta: the physically consistent standard parameters of the same fit (the device the
            replicates run on), shape (n_params,).
        gain: the drive gains of the fit [-], shape (n_ind,) (the replicates' true gains).
        replicates: B >= 2 repetitions.
        seed: of the nuisances drawn (sensor noise, count grids).
        progress: optional callable(message) after each replicate.

    Raises:
        ValueError: fewer than 2 replicates.
    """
    if replicates < 2:
        raise ValueError(f"the bootstrap needs at least 2 replicates, got {replicates}")
    base = experiment.base
    reg = base.regressor
    true_mech, config = model_device(experiment.config, experiment.mech, theta, gain, reg)
    model_base = base.from_standard(np.asarray(theta, dtype=float))
    rng = np.random.default_rng([int(seed), 20_21])
    n = experiment.mech.n_ind
    stars, gains = [], []
    for b in range(int(replicates)):
        sensor_seed = int(rng.integers(2**31))
        result, g = experiment.run(true_mech, config, sensor_seed, rng.uniform(0.0, 1.0, n), np.asarray(gain, float))
        stars.append(result.theta_base)
        gains.append(g)
        if progress is not None:
            progress(f"bootstrap replicate {b + 1} of {replicates}")
    stars = np.array(stars)
    bias = stars.mean(axis=0) - model_base
    corrected = np.asarray(theta_hat, dtype=float) - bias
    B = len(stars)
    cov = np.cov(stars, rowvar=False, ddof=1) * (1.0 + 1.0 / B)
    widen = float(student_t.ppf(0.975, B - 1) / student_t.ppf(0.975, np.inf))
    sigma_pct = 100.0 * widen * np.sqrt(np.diag(cov)) / np.maximum(np.abs(corrected), 1e-300)
    return BootstrapResult(corrected, bias, cov, sigma_pct, stars, model_base, np.array(gains))
