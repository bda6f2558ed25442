"""Writing a run's results: time series (CSV, NPZ), ``summary.json`` and the figures.

Everything is first written into a hidden temporary folder next to the target and moved in at
the end, so a failure leaves nothing half-written.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .metrics import AXES

__all__ = ["summary_json", "write_results"]


def _clean(obj):
    """JSON-ready copy: numpy to Python, NaN and inf to null."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def summary_json(result) -> str:
    """``result.summary()`` as JSON text (NaN and inf as null)."""
    return json.dumps(_clean(result.summary()), indent=2)


def _loop_table(result, loop, joints) -> tuple[list[str], np.ndarray]:
    columns = ["t", "x", "y", "rx", "ry", "rz"]
    columns += [f"q_{j}" for j in joints]
    for prefix in ("f_des", "f_user", "f_sensor", "error"):
        columns += [f"{prefix}_{a}" for a in AXES]
    columns += [f"tau_{j}" for j in joints] + ["saturated"]
    data = np.column_stack(
        (
            result.time,
            result.session.pose,
            loop.q,
            loop.f_des,
            loop.f_user,
            loop.f_sensor,
            loop.error,
            loop.tau,
            loop.saturated.astype(float),
        )
    )
    return columns, data


def write_results(result, folder: str | Path, joints, plots: bool = True) -> list[Path]:
    """Write the time series, summary and figures of ``result`` into ``folder`` (created).

    Files: ``summary.json``; ``timeseries.npz`` (every array); ``timeseries_<loop>.csv`` per
    control law (units in the module docs of haptic_pin.simulation: s, m, rad, N, N m);
    the PNGs of :data:`haptic_pin.simulation.plots.FIGURES` unless ``plots`` is False.

    Args:
        result: a :class:`~haptic_pin.simulation.SimulationResult`.
        folder: target folder (may exist; files of the same names are replaced).
        joints: names of the independent joints (CSV headers, Fig. 6).

    Returns:
        the paths written.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    try:
        (staging / "summary.json").write_text(summary_json(result) + "\n")
        arrays = {
            "time": result.time,
            "session_pose": result.session.pose,
            "q": result.trajectory.q,
            "v": result.trajectory.v,
            "a": result.trajectory.a,
        }
        for name, loop in result.loops.items():
            columns, data = _loop_table(result, loop, joints)
            np.savetxt(staging / f"timeseries_{name}.csv", data, delimiter=",", header=",".join(columns), comments="")
            for key in ("f_des", "f_user", "f_sensor", "tau", "q", "saturated"):
                arrays[f"{name}_{key}"] = getattr(loop, key)
        np.savez_compressed(staging / "timeseries.npz", **arrays)
        if plots:
            _figures(result, staging, joints)
        folder.mkdir(exist_ok=True)
        written = []
        for item in sorted(staging.iterdir()):
            target = folder / item.name
            item.replace(target)
            written.append(target)
        return written
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _figures(result, folder: Path, joints) -> None:
    import matplotlib.pyplot as plt

    from .plots import plot_actuator_angles, plot_desired_forces, plot_force_errors, plot_path

    plot_path(result).savefig(folder / "fig05_path.png", dpi=110)
    plot_actuator_angles(result, joints).savefig(folder / "fig06_actuator_angles.png", dpi=110)
    plot_desired_forces(result).savefig(folder / "fig07_desired_forces.png", dpi=110)
    for name, figure, file in (("open_loop", "8", "fig08"), ("closed_loop", "10", "fig10")):
        if name in result.loops:
            fig = plot_force_errors(result.loops[name], result.time, figure)
            fig.savefig(folder / f"{file}_{name}_errors.png", dpi=110)
    plt.close("all")
