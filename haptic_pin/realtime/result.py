"""What a real-time run returns (:class:`RealtimeResult`) and why it ended (:data:`STOPS`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..exceptions import ConfigError
from ..simulation.metrics import force_error_metrics
from ..simulation.runner import LoopResult, result_name
from .stats import NOT_RUN, TIMES, deadline_statistics

__all__ = ["EXIT_CODES", "STOPS", "RealtimeResult", "stop_of"]

STOPS = {
    0: "completed",
    1: "sigint",
    2: "sigterm",
    3: "device_timeout",
    4: "device_closed",
    5: "device_failed",
    6: "bad_reading",
    7: "bad_command",
    8: "saturated",
    9: "missed_deadlines",
    10: "law_failed",
    11: "requested",
    12: "start_failed",
}
"""The loop's stop codes (src/rt.cpp) by name."""

EXIT_CODES = {"completed": 0, "sigint": 130, "sigterm": 143}
"""``haptic run``'s exit code per stop (every other stop of the watchdog: 4)."""
WATCHDOG_EXIT = 4


def _reason(name: str, period: int, out: dict, options, rate: float, facts: dict) -> str | None:
    """The one-line reason of a stop ("stopped: ..."), None for a complete run."""
    when = f"at period {period} (t = {period / rate:.4f} s)"
    if name == "completed":
        return None
    if name == "sigint":
        return f"stopped: SIGINT (Ctrl-C) {when}"
    if name == "sigterm":
        return f"stopped: SIGTERM {when}"
    if name == "device_timeout":
        process = facts.get("process") or {}
        gone = process.get("exit_code") not in (None, 0)
        why = f" (its process died: exit code {process['exit_code']})" if gone else ""
        overruns, steps = facts.get("overruns") or 0, facts.get("steps") or 0
        if not gone and steps and overruns > 0.1 * steps:  # (a simulated device slower than the clock)
            why = (f" (the simulated device's step took {facts['step_us']['mean']:.0f} us on average, and "
                   f"{overruns} of its {steps} steps ended after their period: it cannot keep {rate:g} Hz here)")
        return (f"stopped: the device did not answer: no sample of period {period} within "
                f"{1e3 * options.device_timeout:g} ms of its instant{why}")
    if name == "device_closed":
        return f"stopped: the device ended {when} (its session or log is over)"
    if name == "device_failed":
        error = facts.get("error")
        return f"stopped: the device reports a fault {when}" + (f": {error}" if error else "")
    if name == "bad_reading":
        return f"stopped: a non-finite reading (NaN or inf) {when}"
    if name == "bad_command":
        return f"stopped: the law commanded a non-finite torque {when}"
    if name == "saturated":
        return (f"stopped: the command exceeded the drives' torque limit for more than {options.max_saturated:g} s "
                f"in a row {when}")
    if name == "missed_deadlines":
        return f"stopped: more than {options.max_misses} deadlines missed in a row {when}"
    if name == "law_failed":
        return f"stopped: the law failed {when}: the controller's model cannot close at the angles read"
    if name == "requested":
        return f"stopped: asked to stop {when}"
    return f"stopped: the device did not start (status {out.get('device_status')})"


def stop_of(out: dict, options, rate: float, facts: dict) -> dict:
    """Why and how the run ended, from the loop's result: {"name", "reason", "period", and the
    instants [s from t0] it was detected, zero torque was written and the device disabled,
    "zero_after_detection" [s]}."""
    name = STOPS[out["stop"]]
    seconds = {key: (out[f"{key}_ns"] * 1e-9 if out[f"{key}_ns"] >= 0 else None)
               for key in ("detected", "zero", "disabled")}
    stop = {"name": name, "reason": _reason(name, int(out["stop_period"]), out, options, rate, facts),
            "period": int(out["stop_period"]), "detected_at": seconds["detected"], "zero_torque_at": seconds["zero"],
            "disabled_at": seconds["disabled"]}
    stop["zero_after_detection"] = (None if seconds["detected"] is None or seconds["zero"] is None
                                    else seconds["zero"] - seconds["detected"])
    stop["exit_code"] = EXIT_CODES.get(name, WATCHDOG_EXIT)
    return stop


@dataclass(frozen=True)
class RealtimeResult:
    """A real-time run: the law's record of every period, the device's truth where it tells it,
    the deadline statistics and why the run ended.

    Per-period arrays have one row per period k (N in all; rows after a stop are not run):
    ``time`` = k T [s]; ``times`` {"release", "wake", "ready", "computed", "written"} [s from t0, NaN
    where not recorded] (:mod:`.stats`); ``status`` (N,) (:data:`.stats.ON_TIME`, ...); ``samples``
    what the device reported: {"q", "v", "a": (N, n_ind) [rad, rad/s, rad/s^2], "wrench": (N, n_task)
    [N, N m], "flags": (N,)}; ``tau_command`` the torque demand the law wrote [N m] (N, n_ind).
    """

    config: object
    law: str
    rate: float
    device: object
    """The device's :class:`~haptic_pin.device.DeviceInfo`."""
    joints: tuple[str, ...]
    task: object
    time: np.ndarray
    times: dict
    status: np.ndarray
    samples: dict
    tau_command: np.ndarray
    loop: LoopResult | None
    """The device's truth as ``haptic simulate``'s time series (f_des, f_user, f_sensor, tau, q,
    saturated; metrics over the periods run), None for a device that does not tell it."""
    stop: dict
    statistics: dict
    setup: dict
    """The real-time setup granted: SCHED_FIFO, CPU affinity, locked memory, as the thread ran."""
    device_facts: dict = field(default_factory=dict)
    load: dict = field(default_factory=dict)
    """The machine's load averages (1, 5, 15 min) before and after the run."""
    wall_time: dict = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        return self.stop["name"] == "completed"

    @property
    def exit_code(self) -> int:
        """0 complete, 130 SIGINT, 143 SIGTERM, 4 any other stop of the watchdog."""
        return self.stop["exit_code"]

    @classmethod
    def build(cls, config, law, mech, info, times, status, flags, samples, tau, truth, stop, out, setup, facts, load,
              wall) -> RealtimeResult:
        n = len(mech.independent_joints)
        periods = len(status)
        rate = config.rate
        time = np.arange(periods) / rate
        seconds = {name: np.where(times[:, i] >= 0, times[:, i] * 1e-9, np.nan) for i, name in enumerate(TIMES)}
        q, v, a, wrench = np.split(samples, np.cumsum([n, n, n]), axis=1)
        recorded = {"q": q, "v": v, "a": a, "wrench": wrench, "flags": flags}
        loop = None if truth is None else _truth_loop(law, truth, time, config, mech)
        statistics = deadline_statistics(seconds, status, 1.0 / rate, out["window_ns"] * 1e-9)
        statistics["device_late_commands"] = facts.get("late_commands")
        statistics["allocations"] = None if out["allocations"] < 0 else out["allocations"]
        return cls(config, law, rate, info, tuple(mech.independent_joints), mech.task, time, seconds, status,
                   recorded, tau, loop, stop, statistics, setup, facts, load, wall)

    def summary(self) -> dict:
        """summary.json: the stop, the deadline statistics, the setup and load, the device, the
        truth's metrics (as ``haptic simulate``'s), the parameters (enough to repeat the run)."""
        out = {
            "status": "completed" if self.completed else "stopped",
            "stopped": self.stop["reason"],
            "stop": self.stop,
            "exit_code": self.exit_code,
            "law": self.law,
            "rate": self.rate,
            "periods": len(self.status),
            "periods_run": int(np.sum(self.status != NOT_RUN)),
            "deadlines": self.statistics,
            "realtime": self.setup,
            "load": self.load,
            "device": self.device.to_dict(),
            "device_facts": self.device_facts,
            "joints": list(self.joints),
            "wall_time": self.wall_time,
        }
        if self.loop is not None:
            name = result_name(self.law)
            out[name] = dict(self.loop.metrics)
            out[name]["saturated_fraction"] = float(np.mean(self.loop.saturated[: self._truth_rows()]))
        out["parameters"] = self.config.to_dict()
        return out

    def _truth_rows(self) -> int:
        return int(np.sum(np.isfinite(self.loop.f_user[:, 0]))) if self.loop is not None else 0


def _truth_loop(law: str, truth, time: np.ndarray, config, mech) -> LoopResult:
    """The truth padded to every period (NaN after the last the device ran), with its metrics
    over the periods run."""
    periods, rows = len(time), len(truth.q)

    def pad(x):
        out = np.full((periods, *x.shape[1:]), np.nan)
        out[: min(rows, periods)] = x[:periods]
        return out

    saturated = np.zeros(periods, dtype=bool)
    saturated[: min(rows, periods)] = truth.saturated[:periods]
    f_des, f_user = pad(truth.f_des), pad(truth.f_user)
    metrics = {}
    if rows >= 2:
        try:
            metrics = force_error_metrics(time[:rows], (f_user - f_des)[:rows], config.steady_start,
                                          task=None if mech.task.is_paper else mech.task)
        except ConfigError:  # (a stop before the steady window begins)
            metrics = force_error_metrics(time[:rows], (f_user - f_des)[:rows], 0.0,
                                          task=None if mech.task.is_paper else mech.task)
    return LoopResult(result_name(law), f_des, f_user, pad(truth.f_sensor), pad(truth.tau), pad(truth.q), saturated,
                      metrics, joints=tuple(mech.independent_joints))
