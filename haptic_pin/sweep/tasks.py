"""What a worker does with one point: simulate it and/or evaluate its stability, as one flat row.

A row is a dict of plain Python values keyed by the result table's columns (see
:func:`metric_columns`): the force-error metrics of each control law as dotted names
``<loop>.<axis>.<metric>`` ([N] on fx, fy; [N m] on tx, ty, tz; ``*_percent_fs`` in % of the
axis' full scale; ``settling_time`` [s], null if it never settles), ``<loop>.saturated_fraction``
[-] and ``<loop>.diverged_at`` [s] (null: did not diverge); the rendered quality of each law
(:mod:`haptic_pin.simulation.rendering`): ``<loop>.<axis>.hf30_rms``, ``hf30_p2p``, ``hf100_rms``,
``hf100_p2p`` [N, N m] (the error above 30 and 100 Hz), ``buzz_frequency`` [Hz],
``buzz_amplitude`` [N, N m], ``buzz_ratio`` [-] and ``buzz_band`` [Hz] (null on torque axes), and per
law ``<loop>.buzz_ratio`` [-] (the largest over the force axes: > 1 felt) and
``<loop>.steady_saturated_fraction`` [-]; the stability task's
``k_max_sampled`` [N/m] (null: stable to the top of the range), ``stable`` and
``spectral_radius`` [-]; ``status`` ("ok" or the error's one-line message) and ``wall_time`` [s].
A point that raises gives a row with its message and no metrics: the sweep goes on.
"""

from __future__ import annotations

import functools
import os
import time
from pathlib import Path

from ..config import MechanismConfig, SimulationConfig, laws_of
from ..mechanism import Mechanism
from ..simulation.rendering import RENDERING_METRICS
from ..simulation.runner import result_name, simulate
from ..stability import config_stability

__all__ = [
    "LOOP_METRICS",
    "RENDERING_METRICS",
    "STABILITY_COLUMNS",
    "loops_of",
    "metric_columns",
    "one_line",
    "run_point",
    "simulation_metrics",
    "stability_metrics",
]

LOOP_METRICS = (
    "rms",
    "max_abs",
    "steady_mean",
    "rms_percent_fs",
    "max_abs_percent_fs",
    "steady_mean_percent_fs",
    "settling_time",
    "noise_rms",
)
"""Per axis, per control law (see :func:`haptic_pin.simulation.force_error_metrics`)."""
STABILITY_COLUMNS = {"k_max_sampled": "float", "stable": "bool", "spectral_radius": "float"}


def loops_of(config: SimulationConfig) -> tuple[str, ...]:
    """The result names of the laws a config runs ("open_loop", "closed_loop", or a registered
    law's own name), as :func:`haptic_pin.simulation.simulate` names them."""
    return tuple(result_name(law) for law in laws_of(config))


def metric_columns(task: str, configs) -> dict[str, str]:
    """{column: "float" | "bool"} of the metrics a task gives over these configs (in order)."""
    columns: dict[str, str] = {}
    if task in ("simulate", "both"):
        loops = []
        for c in configs:
            loops += [name for name in loops_of(c) if name not in loops]
        axes = []
        for c in configs:
            axes += [axis for axis in wrench_axes(c) if axis not in axes]
        for loop in loops:
            for axis in axes:
                columns |= {f"{loop}.{axis}.{m}": "float" for m in LOOP_METRICS}
            columns |= {f"{loop}.saturated_fraction": "float", f"{loop}.diverged_at": "float"}
            for axis in axes:
                columns |= {f"{loop}.{axis}.{m}": "float" for m in RENDERING_METRICS}
            columns |= {f"{loop}.buzz_ratio": "float", f"{loop}.steady_saturated_fraction": "float"}
    if task in ("stability", "both"):
        columns |= STABILITY_COLUMNS
    return columns


@functools.lru_cache(maxsize=4)
def _mechanism(section: MechanismConfig):
    """The controller's model of the device a point's ``[mechanism]`` names, loaded once per
    worker process (simulate clones it and scales the true device's masses itself, so points do
    not share state through it)."""
    return Mechanism.from_config(section)


def wrench_axes(config: SimulationConfig) -> tuple[str, ...]:
    """The wrench axes of the device a config names (fx, fy, tx, ty, tz for the built-in one)."""
    return tuple(_mechanism(config.mechanism).task.wrench_axes)


def warm_up() -> None:
    """Run in each new local worker before its first point (loky's initializer): the imports a
    first point would pay for (scipy.signal alone, imported lazily by the encoder filters, costs
    ~1 s; the simulator and the analysis come with this module's own imports) and the mechanism,
    so that a point's ``wall_time`` is its own cost."""
    import scipy.signal  # noqa: F401

    _mechanism(MechanismConfig())


def simulation_metrics(config: SimulationConfig) -> dict:
    """One :func:`haptic_pin.simulation.simulate` run, flattened to the row's metric columns."""
    result = simulate(config, _mechanism(config.mechanism))
    row = {}
    for name, loop in result.loops.items():
        for axis in result.task.wrench_axes:
            row |= {f"{name}.{axis}.{m}": loop.metrics[axis][m] for m in LOOP_METRICS}
        summary = result.summary()[name]
        row[f"{name}.saturated_fraction"] = summary["saturated_fraction"]
        row[f"{name}.diverged_at"] = summary["diverged_at"]
        rendering = loop.rendering
        for axis in result.task.wrench_axes:
            row |= {f"{name}.{axis}.{m}": _float(rendering["axes"][axis][m]) for m in RENDERING_METRICS}
        row[f"{name}.buzz_ratio"] = _float(rendering["buzz_ratio"])
        row[f"{name}.steady_saturated_fraction"] = _float(rendering["steady_saturated_fraction"])
    return row


def _float(value):
    """A metric as the table's float (None: null, as NaN is on write)."""
    return None if value is None else float(value)


def stability_metrics(config: SimulationConfig) -> dict:
    """The predictive stability of the simulated loop (the one call to issue 11's analysis,
    :func:`haptic_pin.stability.config_stability`): ``k_max_sampled`` [N/m] (None:
    stable to the top of its range), ``stable`` (at the configured stiffness) and
    ``spectral_radius`` [-] of the sampled closed-loop map."""
    # (the analysis works on a fresh copy of the mechanism: its Newton solves warm-start from the
    # mechanism's last state, which would make a point's result depend, at ~1e-10, on the points
    # its worker ran before)
    report = config_stability(config, _mechanism(config.mechanism))
    k = report["k_max_sampled"]
    return {
        "k_max_sampled": None if k is None else float(k),
        "stable": bool(report["stable"]),
        "spectral_radius": float(report["spectral_radius"]),
    }


def one_line(exc: BaseException, limit: int = 300) -> str:
    """``"SessionError: session duration must be > 0.5 s, got 0.4"``: the type and first line."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    line = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return line if len(line) <= limit else line[: limit - 3] + "..."


def run_point(task: str, config: SimulationConfig, point: int, fault=None) -> dict:
    """Run one point in a worker; never raises for the point's own errors.

    Args:
        task: "simulate", "stability" or "both".
        config: the point's configuration (its seed included).
        point: the point's index (returned in the row).
        fault: test-only fault injection, not exposed by the CLI: ("raise",) raises in the point,
            ("exit",) kills the worker process (os._exit), ("exit_once", marker) kills it unless
            the file ``marker`` exists (and creates it first).

    Returns:
        the row: {"point", metric columns..., "status", "wall_time"}.
    """
    started = time.perf_counter()
    try:
        if fault is not None:
            _inject(fault)
        row = {}
        if task in ("simulate", "both"):
            row |= simulation_metrics(config)
        if task in ("stability", "both"):
            row |= stability_metrics(config)
        status = "ok"
    except Exception as exc:  # the point's own failure is data: recorded, the sweep goes on
        row, status = {}, one_line(exc)
    return {"point": point, **row, "status": status, "wall_time": time.perf_counter() - started}


def _inject(fault) -> None:
    kind = fault[0]
    if kind == "raise":
        raise RuntimeError("injected fault")
    if kind == "exit":
        os._exit(3)
    if kind == "exit_once":
        marker = Path(fault[1])
        if not marker.exists():
            marker.touch()
            os._exit(3)
