"""Identification of a closed-chain device's dynamics from its own motion.

regressor (tau = W theta on the closed chain) -> base parameters (QR with pivoting) -> excitation
(optimised Fourier series) -> experiment (the simulated device, a fixture push, or a CSV log) ->
estimation (filtering, its hyper-parameters chosen on estimation data, WLS, physical consistency,
drive gains) -> model (export and reuse).
"""

from .base import BaseParameters, base_parameters, random_states
from .estimation import FitResult, ProcessedData, consistency_violations, drive_gains, fit, predict_torques, preprocess
from .excitation import ExcitationDesign, FourierTrajectory, design_excitation, excitation_cond, random_excitation
from .experiment import (
    ExperimentData,
    FixtureData,
    read_fixture_csv,
    read_log_csv,
    run_excitation,
    run_fixture_push,
    write_fixture_csv,
    write_log_csv,
)
from .regressor import INERTIAL_NAMES, ClosedChainRegressor
from .selection import CrossValidation, blocked_folds, select_preprocessing

__all__ = [
    "INERTIAL_NAMES",
    "BaseParameters",
    "ClosedChainRegressor",
    "CrossValidation",
    "ExcitationDesign",
    "ExperimentData",
    "FitResult",
    "FixtureData",
    "FourierTrajectory",
    "ProcessedData",
    "base_parameters",
    "blocked_folds",
    "consistency_violations",
    "design_excitation",
    "drive_gains",
    "excitation_cond",
    "fit",
    "predict_torques",
    "preprocess",
    "random_excitation",
    "random_states",
    "read_fixture_csv",
    "read_log_csv",
    "run_excitation",
    "run_fixture_push",
    "select_preprocessing",
    "write_fixture_csv",
    "write_log_csv",
]
