"""What a simulation returns: :class:`LoopResult` (one law's time series, metrics and records)
and :class:`SimulationResult` (the run: its config, session, trajectory and every law's result).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import SimulationConfig
from ..session import JointTrajectory, Session
from ..taskspace import PAPER_TASK
from ..view import loop_view
from .metrics import AXES, MetricsTable

__all__ = ["LoopResult", "SimulationResult"]


@dataclass(frozen=True)
class LoopResult:
    """Time series and metrics of one control law. Wrenches: shape (N, 5) [N, N m]."""

    name: str
    """"open_loop" or "closed_loop"."""
    f_des: np.ndarray
    """F_des = F_r at the true tool state: what the user should feel."""
    f_user: np.ndarray
    """F_T: what the device applies to the user's hand."""
    f_sensor: np.ndarray
    """The F/T sensor's reading."""
    tau: np.ndarray
    """Joint torques the drives apply [N m], shape (N, n_ind)."""
    q: np.ndarray
    """Device joint angles [rad], shape (N, n_ind) (the recorded ones in replay)."""
    saturated: np.ndarray
    """Whether any drive saturated, shape (N,)."""
    metrics: dict = field(default_factory=dict)
    diverged_at: float | None = None
    """Time [s] at which a coupled run left the workspace or blew up (then NaN after)."""
    joints: tuple[str, ...] = ()
    """Names of the independent joints: the columns of :attr:`q` and :attr:`tau`."""
    rendering: dict = field(default_factory=dict)
    """What the hand feels besides the RMS error (:func:`.rendering.rendering_metrics`): the force
    error above 30 and 100 Hz, the buzz on the hand and its ratio to the detection threshold, the
    steady window's fraction at the current limit."""
    passivity: dict | None = None
    """The passivity layer's record when it ran (:mod:`haptic_pin.passivity`), per sample:
    ``energy`` [J] (N, m) what the observer reads, m = 5 per axis or 1 for the port;
    ``expected`` [J] (N, m) the energy the controller expects once its damping is measured;
    ``bound`` [J] (N,) the observer's drift bound; ``shortfall`` [J] (N,) the deficit its damping
    could not remove (> 0: a sample not passive); ``margin`` [J] (N,) the deficit the controller
    allowed (``energy_margin`` plus the bias term); ``added`` [N, N m] (N, n_task) the damping
    wrench it added to the reference (its transparency cost); in coupled mode ``true_energy``
    [J] (N, m), the energy the hand really put in (the simulator's wrench on the hand times the
    tool's true velocity, integrated with the physics); and ``axes`` (the wrench axes of
    ``added``). None without the layer."""

    def passivity_metrics(self) -> dict | None:
        """The layer's summary (NaN samples left out): the observed energy's final and lowest
        value [J] and the samples it spent below the margin (``below_margin_fraction``: the
        controller's damping is then in flight or at its limit), the fraction of samples it
        damped, the RMS of its added wrench per axis [N, N m]; the samples **not passive** (its
        damping at the limit or the port still: ``not_passive_samples``, ``not_passive_fraction``)
        and the largest deficit left there (``max_shortfall`` [J]); the drift bound's largest
        value (``drift_bound`` [J]); in coupled mode the true port energy's lowest and final
        values, the observer's largest drift from it (``drift`` [J]) and whether the drift stayed
        within the bound at every sample (``drift_within_bound``)."""
        if self.passivity is None:
            return None
        record = self.passivity
        energy, added = record["energy"].sum(axis=1), record["added"]
        ok = np.isfinite(energy) & np.all(np.isfinite(added), axis=1)
        if not ok.any():
            return {"final_energy": float("nan"), "min_energy": float("nan"), "active_fraction": float("nan"),
                    "added_rms": None}
        energy, added, bound, shortfall = energy[ok], added[ok], record["bound"][ok], record["shortfall"][ok]
        margin = record["margin"][ok]
        out = {
            "final_energy": float(energy[-1]),
            "min_energy": float(energy.min()),
            "below_margin_fraction": float(np.mean(energy < -margin)),
            "active_fraction": float(np.mean(np.any(added != 0.0, axis=1))),
            "added_rms": dict(zip(record.get("axes", AXES), np.sqrt(np.mean(added**2, axis=0)).tolist())),
            "not_passive_samples": int(np.count_nonzero(shortfall > 0)),
            "not_passive_fraction": float(np.mean(shortfall > 0)),
            "max_shortfall": float(shortfall.max()),
            "drift_bound": float(bound.max()),
        }
        if "true_energy" in record:
            true = record["true_energy"].sum(axis=1)[ok]
            drift = np.abs(energy - true)
            out.update(true_min_energy=float(true.min()), true_final_energy=float(true[-1]),
                       drift=float(drift.max()), drift_within_bound=bool(np.all(drift <= bound)))
        return out

    def joint(self, name: str) -> dict:
        """One joint's histories by its name: ``{"q": [rad] (N,), "tau": [N m] (N,)}``.

        Raises:
            KeyError: no independent joint of that name (the message lists them).
        """
        if name not in self.joints:
            raise KeyError(f"no independent joint {name!r} (joints: {', '.join(self.joints)})")
        i = self.joints.index(name)
        return {"q": self.q[:, i], "tau": self.tau[:, i]}

    def joint_metrics(self) -> dict:
        """Per joint, by name: peak and RMS torque [N m] (NaN samples of a diverged run left out)."""
        out = {}
        for i, name in enumerate(self.joints):
            tau = self.tau[:, i][np.isfinite(self.tau[:, i])]
            out[name] = {"peak_torque": float(np.abs(tau).max()) if tau.size else float("nan"),
                         "rms_torque": float(np.sqrt(np.mean(tau**2))) if tau.size else float("nan")}
        return out

    @property
    def error(self) -> np.ndarray:
        """F_T - F_des, shape (N, 5)."""
        return self.f_user - self.f_des

    @property
    def table(self) -> MetricsTable:
        """:attr:`metrics` as a table: one :class:`~.metrics.AxisMetrics` row per axis."""
        return MetricsTable.from_dict(self.metrics)

    def view(self, mech=None, time=None, environment=None, **options):
        """This law's run animated in 3-D (inline in Jupyter; see :func:`haptic_pin.view.loop_view`:
        ``mech`` default the paper's device, ``time`` [s] (N,) default 1 kHz)."""
        return loop_view(self, mech, time, environment, **options)

    def __repr__(self) -> str:
        diverged = "" if self.diverged_at is None else f", diverged at {self.diverged_at:g} s"
        return f"LoopResult({self.name!r}, {len(self.f_user)} samples{diverged})"


@dataclass(frozen=True)
class SimulationResult:
    """What :func:`simulate` returns."""

    config: SimulationConfig
    session: Session
    trajectory: JointTrajectory
    loops: dict
    """{"open_loop": LoopResult, "closed_loop": LoopResult} (those that were run)."""
    wall_time: dict
    """Seconds spent: {"prepare": ..., "open_loop": ..., "closed_loop": ...}."""
    task: object = PAPER_TASK
    """The device's :class:`~haptic_pin.taskspace.TaskSpace` (the wrench axes of every array)."""
    joints: tuple[str, ...] = ()
    """Names of the independent joints (the columns of every per-joint array)."""

    @property
    def time(self) -> np.ndarray:
        return self.trajectory.time

    def __repr__(self) -> str:
        c = self.config
        return (
            f"SimulationResult({c.mode}, {self.session.duration:g} s at {c.rate:g} Hz, "
            f"loops={list(self.loops)}, session={self.session.source!r})"
        )

    def view(self, law: str | None = None, mech=None, **options):
        """One law's run animated in 3-D (:meth:`LoopResult.view` with this run's time and
        environment; ``law`` default the closed loop when it ran; ``mech``: the mechanism it ran
        on, default the paper's device)."""
        law = law or ("closed_loop" if "closed_loop" in self.loops else next(iter(self.loops)))
        return self.loops[law].view(mech, self.time, self.config.environment, **options)

    def summary(self) -> dict:
        """Metrics per loop, the parameters (enough to repeat the run) and run facts."""
        out = {}
        for name, loop in self.loops.items():
            out[name] = dict(loop.metrics)
            out[name]["saturated_fraction"] = float(np.mean(loop.saturated))
            out[name]["diverged_at"] = loop.diverged_at
            out[name]["joints"] = loop.joint_metrics()
            out[name]["rendering"] = loop.rendering
            if loop.passivity is not None:
                out[name]["passivity"] = loop.passivity_metrics()
        out["parameters"] = self.config.to_dict()
        out["session"] = {
            "source": self.session.source,
            "duration": self.session.duration,
            "samples": len(self.session.time),
            "desired_peak": dict(
                zip(self.task.wrench_axes, np.abs(next(iter(self.loops.values())).f_des).max(axis=0).tolist())
            ),
        }
        out["joints"] = list(self.joints)
        out["full_scale"] = dict(zip(self.task.wrench_axes, self.task.full_scale.tolist()))
        out["wall_time"] = self.wall_time
        return out
