"""The whole identification in one call: :func:`identify`.

Simulated device: design an excitation (:func:`design_excitation`), push against a fixture for
the drive gains (:func:`run_fixture_push`), then two runs of the excitation on the true device
(:func:`run_excitation`):

1. with the friction-blind tracking law: a joint whose torque is mostly friction (the wrist
   roll) sticks at each reversal while the desired motion goes on, until the PD error has grown
   to the Coulomb level (notebook 06 measures it). While it sticks, the friction torque is
   whatever the law commands, set by a velocity below v_s (far below what the encoders resolve),
   so no model of the measured motion predicts it. This run's fit, of the rows away from
   where a joint may stick (:data:`FIRST_PASS_STICTION`), gives a first friction estimate;
2. with that estimate as the tracking law's friction feed-forward, c tanh(v_d / v_s) + b v_d of
   the desired velocity: the joints reverse when the desired motion does, through |v| < v_s in
   a fraction of a millisecond, and the record is one in which the friction model holds sample
   by sample, except where the desired motion itself stops (v_d = a_d = 0 at each period
   boundary: the excitation starts at rest). The final model is fitted on this run alone.

The final fit's pre-processing (the filter cut-off, the Coulomb sign width, whether rows near a
slow joint are left out) is chosen on
estimation data alone (:func:`select_preprocessing`): each candidate's fit of the estimation run
predicts a held-out estimation run, another trajectory (:func:`random_excitation` of ``seed`` +
:data:`HELD_OUT_SEED`) under the same law, recorded for this choice only (the first pass's, whose
only use is the feed-forward, by blocked k-fold cross-validation of its own record). Only then is
a third trajectory (``seed`` + 1) run under the same law, the validation run, and the torques the
model predicts compared with those commanded: nothing of it enters a choice.

A real device's log (``data``): the pre-processing is chosen by blocked k-fold cross-validation
of its first ``fit_fraction``, which is fitted, and the rest validates; without fixture data the
drive gains are taken as 1 (then the identified parameters are the true ones divided by the
gains, which the open-loop law's torque demand absorbs, but not its J^T F term). A log's
tracking law is the user's: record it with friction feed-forward (the identified model's
:meth:`IdentifiedModel.compensation` of a first pass) for the same effect.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np

from ..config import SimulationConfig
from ..exceptions import IdentificationError
from ..mechanism import Mechanism
from .base import BaseParameters, base_parameters
from .bootstrap import BootstrapResult, Experiment
from .bootstrap import bootstrap as run_bootstrap
from .estimation import FitResult, ProcessedData, drive_gains, fit, predict_torques, preprocess
from .excitation import ExcitationDesign, design_excitation, random_excitation
from .experiment import ExperimentData, FixtureData, run_excitation, run_fixture_push
from .model import DriveCompensation, IdentifiedModel
from .regressor import ClosedChainRegressor
from .selection import STICTION_SPEEDS, CrossValidation, select_preprocessing

__all__ = ["HELD_OUT_SEED", "IdentificationResult", "identify", "relative_rms"]

FIRST_PASS_STICTION = 1e-2
"""``stiction_speed`` [rad/s] of the friction-blind run's fit: 10 v_s of the default device. Its
joints stick at the reversals, where the friction is anything between -c and c; fitted there
too, the Coulomb levels come out off by a few percent, and a feed-forward short of the friction
leaves the joint to stick-slip after each reversal."""

HELD_OUT_SEED = 1000
"""The held-out estimation run's trajectory is :func:`random_excitation` of ``seed`` + this
(the validation run's is ``seed`` + 1): a different trajectory, used for the pre-processing's
choice only."""


def relative_rms(predicted: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """rms(predicted - measured) / rms(measured) per column [-], shape (n,)."""
    return np.sqrt(np.mean((predicted - measured) ** 2, axis=0)) / np.sqrt(np.mean(measured**2, axis=0))


@dataclass(frozen=True)
class IdentificationResult:
    """What :func:`identify` returns."""

    model: IdentifiedModel
    fit: FitResult
    design: ExcitationDesign | None
    data: ExperimentData
    """The excitation's (or the log's) raw record."""
    validation: ProcessedData
    predicted: np.ndarray
    """Commanded torques the model predicts along the validation data [N m], shape (M, n_ind)."""
    validation_error: np.ndarray
    """Relative RMS torque error per joint on the validation data [-], shape (n_ind,)."""
    wall_time: dict
    fixture: FixtureData | None = None
    """The fixture pushes the drive gains came from (None: gains taken as 1)."""
    selection: CrossValidation | None = None
    """How the final fit's pre-processing was chosen (None: given)."""
    preprocessing: dict | None = None
    """The pre-processing of the final fit and the validation: keywords ``cutoff`` [Hz],
    ``sign_velocity`` [rad/s], ``stiction_speed`` [rad/s] of :func:`preprocess`."""
    tracking_friction: DriveCompensation | None = None
    """The friction feed-forward of the tracking law in the final and validation runs (the first
    run's fit; None: friction-blind law or a log)."""
    bootstrap: BootstrapResult | None = None
    """The parametric bootstrap of the estimation experiment (None: not asked for); the model's
    base parameters and %sigma are then its bias-corrected ones."""

    @property
    def cutoff(self) -> float:
        """The filter cut-off used [Hz]."""
        return self.preprocessing["cutoff"]

    @property
    def sign_velocity(self) -> float:
        """The Coulomb columns' sign width used [rad/s]."""
        return self.preprocessing["sign_velocity"]

    @property
    def stiction_speed(self) -> float:
        """Rows near a joint slower than this were left out of the fit [rad/s] (0: none)."""
        return self.preprocessing["stiction_speed"]

    def summary(self) -> dict:
        f, m = self.fit, self.model
        out = {
            "source": self.data.source,
            "samples": {"recorded": len(self.data.time), "fitted": f.samples, "validation": len(self.validation.time)},
            "rank": f.base.rank,
            "rank_tolerance": f.base.tolerance,
            "cond_data": f.cond,
            "consistent_plain_fit": f.consistent_plain,
            "plain_fit_violations": list(f.violations_plain),
            "drive_gain": dict(zip(m.joints, m.gain.tolist())),
            "drive_gain_sigma": dict(zip(m.joints, m.gain_sigma.tolist())),
            "validation_relative_rms": dict(zip(m.joints, self.validation_error.tolist())),
            "preprocessing": (
                self.selection.to_dict(m.joints)
                if self.selection is not None
                else {
                    "method": "given",
                    "cutoff_hz": self.cutoff,
                    "sign_velocity": self.sign_velocity,
                    "stiction_speed": self.stiction_speed,
                }
            ),
            "sigma": m.info.get("sigma", "least squares, HAC") if m.info else "least squares, HAC",
            "base_parameters": [
                {"name": n, "value": float(v), "sigma_percent": float(s), "consistent_value": float(c)}
                for n, v, s, c in zip(f.base.names, m.theta_base, m.sigma_percent, f.theta_base_consistent)
            ],
            "wall_time": self.wall_time,
        }
        if self.tracking_friction is not None:
            tf = self.tracking_friction
            out["tracking_law_friction_feedforward"] = {
                "coulomb": dict(zip(m.joints, tf.coulomb.tolist())),
                "viscous": dict(zip(m.joints, tf.viscous.tolist())),
                "velocity": tf.velocity,
            }
        if self.bootstrap is not None:
            b = self.bootstrap
            out["bootstrap"] = {"replicates": len(b.replicates), "least_squares_value": f.theta_base.tolist(),
                                "bias": b.bias.tolist()}
        if self.design is not None:
            out["excitation"] = {
                "cond_before": self.design.cond_before,
                "cond_after": self.design.cond_after,
                "evaluations": self.design.evaluations,
                "trajectory": self.design.trajectory.to_dict(),
            }
        return out


def _slice(data: ExperimentData, index) -> ExperimentData:
    pick = lambda x: None if x is None else x[index]  # noqa: E731
    return ExperimentData(
        data.time[index], data.q[index], data.tau[index], pick(data.v), pick(data.a), pick(data.saturated), data.source
    )


def identify(
    config: SimulationConfig | None = None,
    mech=None,
    data: ExperimentData | None = None,
    fixture: FixtureData | None = None,
    duration: float = 15.0,
    validation_duration: float = 10.0,
    harmonics: int = 4,
    f0: float = 0.2,
    seed: int = 0,
    max_evaluations: int = 600,
    fit_fraction: float = 0.7,
    base: BaseParameters | None = None,
    progress=None,
    cutoff: float | None = None,
    sign_velocity: float | None = None,
    stiction_speed: float | None = None,
    feedforward: bool = True,
    folds: int = 5,
    true_mech=None,
    bootstrap: int = 0,
) -> IdentificationResult:
    """Identify the device (module docstring).

    Args:
        config: the simulated device (default :class:`SimulationConfig`); with ``data``, its
            ``device.friction_velocity`` is the v_s of the friction model.
        mech: the nominal model (default: the paper's device).
        data: a real device's log (:func:`read_log_csv`); None simulates.
        fixture: fixture pushes of that device (for the drive gains); None with ``data``: gains 1.
        duration, validation_duration: [s] of the simulated runs (each excitation run lasts
            ``duration``).
        harmonics, f0 [Hz], seed, max_evaluations: of the excitation design.
        progress: optional callable(message) called at each stage.
        cutoff [Hz], sign_velocity [rad/s], stiction_speed [rad/s]: of :func:`preprocess`; all
            None: chosen on the estimation data (module docstring; :func:`select_preprocessing`,
            ``folds`` blocks where k-fold); any given: used as they are (the others their
            defaults, 4 Hz, 3 mrad/s, 0), and no held-out run is made.
        true_mech: the simulated device (default ``mech.with_mass_scale(config.device.mass_scale)``;
            a hidden truth of other inertias: :func:`~haptic_pin.identification.truth.hidden_truth`).
        feedforward: the simulated device's second run with the first fit's friction as the
            tracking law's feed-forward (module docstring); False: one friction-blind run.
        bootstrap: B > 0 repeats the simulated estimation experiment B times on the identified
            model (:func:`~haptic_pin.identification.bootstrap.bootstrap`, its pre-processing
            held): the model's base parameters are then the bias-corrected ones and their
            %sigma the bootstrap's (2 sigma: a 95 % interval); 0: the least squares' sandwich
            sigma (blind to the estimator's bias). Simulated devices only.

    Raises:
        IdentificationError: the data leave parameters unidentified. WorkspaceError: a run left
        the limits. ConfigError: no feasible excitation.
    """
    config = config or SimulationConfig()
    if bootstrap and data is not None:
        raise IdentificationError("the bootstrap repeats the simulated experiment; a log's trajectory and tracking "
                                  "law are not known to it (bootstrap = 0 with data)")
    mech = mech or Mechanism.from_config(config)
    say = progress or (lambda message: None)
    wall = {"design": 0.0, "experiments": 0.0, "fit": 0.0}
    t0 = _time.perf_counter()
    v_s = config.device.friction_velocity
    reg = ClosedChainRegressor(mech, v_s)
    base = base or base_parameters(reg)
    theta_nominal = reg.parameters(mech)
    given = not (cutoff is None and sign_velocity is None and stiction_speed is None)
    fixed = {
        "cutoff": 4.0 if cutoff is None else float(cutoff),
        "sign_velocity": 3e-3 if sign_velocity is None else float(sign_velocity),
        "stiction_speed": 0.0 if stiction_speed is None else float(stiction_speed),
    }

    def fit_record(record, gain, label, held_out=None, consistent=True, stiction_speeds=STICTION_SPEEDS):
        """Pre-processing chosen on ``record`` (and the held-out estimation run), then the fit:
        (FitResult, selection, options)."""
        t = _time.perf_counter()
        selection = None
        options = dict(fixed)
        if not given and record.v is None:  # (exact v, a skip the filters: nothing to choose)
            how = "a held-out estimation run" if held_out is not None else f"{folds}-fold cross-validation"
            say(f"choosing the pre-processing of the {label} by {how}")
            selection = select_preprocessing(
                base, record, mech, gain, v_s, held_out, stiction_speeds=stiction_speeds, folds=folds
            )
            options = dict(selection.options)
        say(
            f"fitting the {label} (cut-off {options['cutoff']:g} Hz, sign width {options['sign_velocity']:g} rad/s, "
            f"rows near |v| < {options['stiction_speed']:g} rad/s left out)"
        )
        result = fit(base, preprocess(record, mech, v_s, **options), theta_nominal, gain, consistent=consistent)
        wall["fit"] += _time.perf_counter() - t
        return result, selection, options

    design = law = boot = None
    if data is None:
        say(f"designing the excitation ({harmonics} harmonics, {1.0 / f0:g} s period)")
        design = design_excitation(base, f0, harmonics, seed, max_evaluations=max_evaluations)
        wall["design"] = _time.perf_counter() - t0
        say(
            f"running it on the simulated device for {duration:g} s (cond {design.cond_before:.4g} -> "
            f"{design.cond_after:.4g})"
        )
        t1 = _time.perf_counter()
        fixture = run_fixture_push(config, mech, seed=seed, true_mech=true_mech)
        gain, gain_sigma = drive_gains(fixture, mech)
        fit_raw = run_excitation(config, mech, design.trajectory, duration, true_mech=true_mech)
        wall["experiments"] += _time.perf_counter() - t1
        if feedforward:
            # its friction only, from the rows where no joint may stick (there, friction is not +-c)
            first, _, _ = fit_record(
                fit_raw, gain, "friction-blind run", consistent=False, stiction_speeds=(FIRST_PASS_STICTION,)
            )
            law = _friction_law(reg, first.theta, gain, v_s)
            say(f"running it again for {duration:g} s with that friction as the tracking law's feed-forward")
            t1 = _time.perf_counter()
            fit_raw = run_excitation(config, mech, design.trajectory, duration, friction=law, true_mech=true_mech)
            wall["experiments"] += _time.perf_counter() - t1
        held_out = None
        if not given and fit_raw.v is None:
            say(f"held-out estimation run of {validation_duration:g} s (for the pre-processing's choice)")
            t1 = _time.perf_counter()
            held_out_traj = random_excitation(base, f0, harmonics, seed + HELD_OUT_SEED)
            held_out = run_excitation(config, mech, held_out_traj, validation_duration, friction=law,
                                      true_mech=true_mech)
            wall["experiments"] += _time.perf_counter() - t1
        result, selection, options = fit_record(fit_raw, gain, "estimation run", held_out)
        if bootstrap:
            say(f"bootstrap: the estimation experiment {bootstrap} times on the identified model")
            t1 = _time.perf_counter()
            experiment = Experiment(config, mech, base, design.trajectory, duration, law, options)
            boot = run_bootstrap(experiment, result.theta_base, result.theta, gain, bootstrap, seed, say)
            wall["bootstrap"] = _time.perf_counter() - t1
        # the validation run: after every choice, never an input to one
        say(f"validation run of {validation_duration:g} s")
        t1 = _time.perf_counter()
        validation_traj = random_excitation(base, f0, harmonics, seed + 1)
        validation_raw = run_excitation(config, mech, validation_traj, validation_duration, friction=law,
                                        true_mech=true_mech)
        wall["experiments"] += _time.perf_counter() - t1
    else:
        cut = int(round(fit_fraction * len(data.time)))
        fit_raw, validation_raw = _slice(data, slice(0, cut)), _slice(data, slice(cut, None))
        if fixture is not None:
            gain, gain_sigma = drive_gains(fixture, mech)
        else:
            gain, gain_sigma = np.ones(mech.n_ind), np.zeros(mech.n_ind)
        result, selection, options = fit_record(fit_raw, gain, f"first {100 * fit_fraction:g} % of the log")
    t2 = _time.perf_counter()
    validation = preprocess(validation_raw, mech, v_s, **options)
    predicted = predict_torques(base, result.theta_base_consistent, validation, gain)
    error = relative_rms(predicted, validation.tau)
    wall["fit"] += _time.perf_counter() - t2
    wall["total"] = _time.perf_counter() - t0
    spec_path = mech.spec.path
    model = IdentifiedModel(
        names=reg.names,
        theta=result.theta,
        joints=tuple(mech.independent_joints),
        gain=gain,
        gain_sigma=gain_sigma,
        friction_velocity=v_s,
        base_names=base.names,
        theta_base=result.theta_base if boot is None else boot.theta_base,
        sigma_percent=result.sigma_percent if boot is None else boot.sigma_percent,
        urdf=str(mech.urdf_path),
        loops=None if spec_path is None else str(spec_path),
        info={
            "source": fit_raw.source,
            "validation_relative_rms": error.tolist(),
            "cond_data": result.cond,
            "preprocessing": options,
            "sigma": "least squares, HAC" if boot is None else f"parametric bootstrap, {bootstrap} replicates",
        },
    )
    return IdentificationResult(
        model,
        result,
        design,
        fit_raw if data is None else data,
        validation,
        predicted,
        error,
        wall,
        fixture,
        selection,
        options,
        law,
        boot,
    )


def _friction_law(reg: ClosedChainRegressor, theta: np.ndarray, gain: np.ndarray, v_s: float) -> DriveCompensation:
    """The friction of standard parameters ``theta`` as a tracking law's feed-forward (>= 0)."""
    n0, n = reg.n_inertial, reg.n_ind
    coulomb = np.maximum(theta[n0 + n : n0 + 2 * n], 0.0)
    viscous = np.maximum(theta[n0 + 2 * n : n0 + 3 * n], 0.0)
    return DriveCompensation(np.asarray(gain, dtype=float).copy(), coulomb, viscous, v_s)
