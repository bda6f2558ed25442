"""The loop that runs, analysed as ``haptic stability --config`` reports it: the prediction at the
operating pose, the 1-dof reduction beside it, and the analyses asked for (what limits k_max, the
integrator's convergence, the Coulomb friction, the Z-width and its buzz, the hand set, the
workspace), gathered in one :class:`RunningLoopReport` (the paper's 1-dof readings: :mod:`.analysis`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SimulationConfig
from ..taskspace import TaskSpace
from .analysis import READINGS
from .buzz import BuzzMap, buzz_map
from .describing import predict_with_coulomb
from .handset import HandSetStability, hand_set_stability
from .maps import StiffnessMap, stiffness_map
from .prediction import StabilityPrediction, limiting_factors, predict, substep_convergence
from .reduced import ReducedLoop, reduced_loop
from .rootlocus import RootLocus, grid_root_locus
from .routh import RouthResult, routh
from .zwidth import ZWidth, zwidth

__all__ = ["RunningLoopReport", "analyse_running_loop"]


@dataclass(frozen=True)
class RunningLoopReport:
    """The loop that runs at a pose (:func:`analyse_running_loop`); an analysis not asked for is None."""

    prediction: StabilityPrediction
    reduced: ReducedLoop
    """The 1-dof reduction along the environment's normal at the operating pose."""
    k_max_reduced: float | None
    """The reduction's sampled k_max [N/m] at the configured damping (None: stable to k_range[1])."""
    damping: float
    """The configured translational damping b [N s/m]."""
    k_range: tuple
    config: SimulationConfig
    """The config analysed (its joints and task the device's)."""
    task: TaskSpace
    mechanism: str | None
    """The device's URDF."""
    reduced_polynomial: np.ndarray | None = None
    """The reduction's continuous characteristic polynomial at the configured k, highest power first."""
    reduced_routh: RouthResult | None = None
    reduced_locus: RootLocus | None = None
    """The reduction's continuous closed-loop poles over k (300 k geometric from 1 N/m to k_range[1])."""
    why: list | None = None
    convergence: list | None = None
    coulomb: dict | None = None
    zwidth: ZWidth | None = None
    buzz: BuzzMap | None = None
    hand_set: HandSetStability | None = None
    workspace: StiffnessMap | None = None

    @property
    def law(self) -> str:
        """The law in words, with its gains."""
        g = self.config.controller
        return "open-loop law (Eq. 9)" if self.config.control == "open" else (
            f"PI(D) law (Eq. 12: K_p = {g.kp:g}, K_i = {g.ki:g} 1/s, K_d = {g.kd:g} s)")

    def to_dict(self) -> dict:
        """The report as ``haptic stability --config --json`` prints it (arrays as arrays)."""
        red = self.reduced
        reduced = {"assumes": READINGS["reduced"], "axis": list(red.axis), "mass": red.M_a, "model_mass": red.M_hat,
                   "k_max_sampled": self.k_max_reduced}
        if self.reduced_routh is not None:
            r = self.reduced_routh
            reduced.update(characteristic_polynomial=self.reduced_polynomial, routh_array=r.array,
                           sign_changes=r.sign_changes, continuous_stable=r.stable)
        out = {"loop_that_runs": self.prediction.to_dict(), "mechanism": self.mechanism, "task": list(self.task.axes),
               "environment": self.config.environment.type, "law": self.law, "rate": self.config.rate,
               "delay": self.config.device.delay, "reduced": reduced}
        optional = {"why": self.why, "convergence": self.convergence, "coulomb": self.coulomb}
        out.update({name: value for name, value in optional.items() if value is not None})
        if self.zwidth is not None:
            out["zwidth"] = self.zwidth.to_dict() | ({} if self.buzz is None else {"buzz": self.buzz.to_dict()})
        if self.hand_set is not None:
            out["hand_set"] = self.hand_set.to_dict()
        if (m := self.workspace) is not None:
            out["workspace"] = {"x": m.xs, "y": m.ys, "coordinates": list(m.coordinates), "k_max": m.k_max,
                                "minimum": m.minimum}
        return out


def analyse_running_loop(config, mech, pose=None, k_range=(0.0, 20000.0), reduced_details: bool = False,
                         why: bool = False, convergence: bool = False, amplitude: float | None = None,
                         b_max: float | None = None, buzz_points: int = 0, hand_set: bool = False,
                         workspace_grid: int | None = None, progress=None) -> RunningLoopReport:
    """The loop that runs at a pose: :func:`~.prediction.predict` over ``k_range`` [N/m] and the
    1-dof reduction there (:func:`~.reduced.reduced_loop`), and what is asked for.

    Args:
        config: the :class:`~haptic_pin.simulation.SimulationConfig` in coupled mode. mech: the device.
        pose: task pose (n_task,) or None (:func:`~.operating.operating_point`).
        reduced_details: the reduction's continuous-time Routh array at the configured k, its root locus over k.
        why, convergence: :func:`~.prediction.limiting_factors`, :func:`~.prediction.substep_convergence`.
        amplitude: :func:`~.describing.predict_with_coulomb` for a swing of this many metres at the tool.
        b_max: the Z-width over virtual damping 0..b_max [N s/m] (:func:`~.zwidth.zwidth`, 20 x 20
            points), and the buzz at ``buzz_points`` x ``buzz_points`` of its stable points
            (:func:`~.buzz.buzz_map`; 0: none; ``progress``: callable(message) per run).
        hand_set: :func:`~.handset.hand_set_stability`. workspace_grid: :func:`~.maps.stiffness_map`
            on this many points per axis.

    Raises:
        LinearisationError, ConfigError: as the analyses.
    """
    config = config.for_joints(mech.independent_joints, mech.actuators).for_task(mech.task)
    prediction = predict(config, mech, pose, k_range)
    pose = prediction.operating_point.pose
    reduced = reduced_loop(config, mech, pose)
    b = config.environment.translational_gains()[1]
    k_red = reduced.k_max_sampled(b=b, k_hi=k_range[1])
    out = {}  # (in this order: the analyses share the caller's mechanism)
    if reduced_details:
        p0, p1 = reduced.characteristic_polynomial(b)
        polynomial = p0 + prediction.k_configured * p1
        out.update(reduced_polynomial=polynomial, reduced_routh=routh(polynomial),
                   reduced_locus=grid_root_locus(p0, p1, np.geomspace(1.0, k_range[1], 300)))
    if why:
        out["why"] = limiting_factors(config, mech, pose, k_range)
    if convergence:
        out["convergence"] = substep_convergence(config, mech, pose, k_range)
    if amplitude is not None:
        out["coulomb"] = predict_with_coulomb(config, amplitude, mech, pose, k_range)
    if b_max is not None:
        out["zwidth"] = zwidth(config, mech, pose, (0.0, b_max), k_range, points=20)
        if buzz_points:
            out["buzz"] = buzz_map(config, out["zwidth"], mech, buzz_points, buzz_points, progress=progress)
    if hand_set:
        out["hand_set"] = hand_set_stability(config, mech, pose, k_range)
    if workspace_grid is not None:
        out["workspace"] = stiffness_map(config, mech, workspace_grid, workspace_grid, k_range=k_range)
    return RunningLoopReport(prediction, reduced, k_red, b, tuple(k_range), config, mech.task, mech.urdf_path, **out)
