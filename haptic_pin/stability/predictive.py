"""Stability of the loop that runs (the predictive analysis): its public names, from
:mod:`.operating`, :mod:`.linearisation` (:mod:`.linearised` its result), :mod:`.prediction`,
:mod:`.maps`, :mod:`.describing` and :mod:`.nonlinear`.
"""

from __future__ import annotations

from .describing import coulomb_equivalent_damping, predict_with_coulomb
from .linearisation import linearise
from .linearised import LinearisedLoop
from .maps import StiffnessMap, stiffness_map
from .nonlinear import mode_response, perturbed_response, pressing_session, released_response, still_session
from .operating import LinearisationError, OperatingPoint, operating_point, released_drift, released_handle, rest_pose
from .prediction import (
    StabilityPrediction,
    config_stability,
    describe_mode,
    k_max_config,
    limiting_factors,
    predict,
    stability_warning,
    substep_convergence,
)

__all__ = [
    "LinearisedLoop", "OperatingPoint", "StabilityPrediction", "config_stability", "describe_mode", "k_max_config",
    "linearise", "operating_point", "predict", "pressing_session", "still_session", "limiting_factors",
    "substep_convergence", "stiffness_map", "StiffnessMap", "LinearisationError", "released_drift", "released_handle",
    "released_response", "perturbed_response", "rest_pose", "stability_warning", "coulomb_equivalent_damping",
    "predict_with_coulomb", "mode_response",
]
