"""The whole identification in one call: :func:`identify`.

Simulated device: design an excitation (:func:`design_excitation`), run it on the true device
(:func:`run_excitation`), push against a fixture for the drive gains (:func:`run_fixture_push`),
fit (:func:`fit`), then run a second, different trajectory (:func:`random_excitation` with
another seed) and compare the torques the model predicts with those commanded. A real device's
log (``data``): the first ``fit_fraction`` of it is fitted and the rest validates; without
fixture data the drive gains are taken as 1 (then the identified parameters are the true ones
divided by the gains, which the open-loop law's torque demand absorbs, but not its J^T F term).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np

from ..simulation.config import SimulationConfig
from .base import BaseParameters, base_parameters
from .estimation import FitResult, ProcessedData, drive_gains, fit, predict_torques, preprocess
from .excitation import ExcitationDesign, design_excitation, random_excitation
from .experiment import ExperimentData, FixtureData, run_excitation, run_fixture_push
from .model import IdentifiedModel
from .regressor import ClosedChainRegressor

__all__ = ["IdentificationResult", "identify", "relative_rms"]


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
            "base_parameters": [
                {"name": n, "value": float(v), "sigma_percent": float(s), "consistent_value": float(c)}
                for n, v, s, c in zip(f.base.names, f.theta_base, f.sigma_percent, f.theta_base_consistent)
            ],
            "wall_time": self.wall_time,
        }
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
) -> IdentificationResult:
    """Identify the device (module docstring).

    Args:
        config: the simulated device (default :class:`SimulationConfig`); with ``data``, its
            ``device.friction_velocity`` is the v_s of the friction model.
        mech: the nominal model (default: the paper's device).
        data: a real device's log (:func:`read_log_csv`); None simulates.
        fixture: fixture pushes of that device (for the drive gains); None with ``data``: gains 1.
        duration, validation_duration: [s] of the simulated runs.
        harmonics, f0 [Hz], seed, max_evaluations: of the excitation design.
        progress: optional callable(message) called at each stage.

    Raises:
        IdentificationError: the data leave parameters unidentified. WorkspaceError: a run left
        the limits. ConfigError: no feasible excitation.
    """
    from ..mechanism import Mechanism

    config = config or SimulationConfig()
    mech = mech or Mechanism.default()
    say = progress or (lambda message: None)
    wall = {}
    t0 = _time.perf_counter()
    v_s = config.device.friction_velocity
    reg = ClosedChainRegressor(mech, v_s)
    base = base or base_parameters(reg)
    design = None
    if data is None:
        say(f"designing the excitation ({harmonics} harmonics, {1.0 / f0:g} s period)")
        design = design_excitation(base, f0, harmonics, seed, max_evaluations=max_evaluations)
        wall["design"] = _time.perf_counter() - t0
        say(
            f"running it on the simulated device for {duration:g} s (cond {design.cond_before:.4g} -> "
            f"{design.cond_after:.4g})"
        )
        t1 = _time.perf_counter()
        data = run_excitation(config, mech, design.trajectory, duration)
        fixture = run_fixture_push(config, mech, seed=seed)
        say(f"validation run of {validation_duration:g} s")
        validation_traj = random_excitation(base, f0, harmonics, seed + 1)
        validation_raw = run_excitation(config, mech, validation_traj, validation_duration)
        fit_raw = data
        wall["experiments"] = _time.perf_counter() - t1
    else:
        cut = int(round(fit_fraction * len(data.time)))
        fit_raw, validation_raw = _slice(data, slice(0, cut)), _slice(data, slice(cut, None))
    if fixture is not None:
        gain, gain_sigma = drive_gains(fixture, mech)
    else:
        gain, gain_sigma = np.ones(mech.n_ind), np.zeros(mech.n_ind)
    say("fitting")
    t2 = _time.perf_counter()
    # the filter's cut-off: 5 x the highest harmonic of the excitation (4 Hz for a log)
    cutoff = 5.0 * harmonics * f0 if design is not None else 4.0
    processed = preprocess(fit_raw, mech, v_s, cutoff=cutoff)
    result = fit(base, processed, reg.parameters(mech), gain)
    validation = preprocess(validation_raw, mech, v_s, cutoff=cutoff)
    predicted = predict_torques(base, result.theta_base_consistent, validation, gain)
    error = relative_rms(predicted, validation.tau)
    wall["fit"] = _time.perf_counter() - t2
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
        theta_base=result.theta_base,
        sigma_percent=result.sigma_percent,
        urdf=str(mech.urdf_path),
        loops=None if spec_path is None else str(spec_path),
        info={"source": data.source, "validation_relative_rms": error.tolist(), "cond_data": result.cond},
    )
    return IdentificationResult(model, result, design, data, validation, predicted, error, wall, fixture)
