"""A real-time run's result folder: ``summary.json``, the time series (NPZ, CSV) and the figures,
written through :class:`haptic_pin.resultdir.ResultFolder` (whole or not at all).

``timeseries.npz`` holds the law's record of every period (the instants of :mod:`.stats` as
``t_release`` ... ``t_written`` [s from t0], ``lateness`` and ``compute`` [s], ``status``, the
samples the device reported ``sample_q`` ... ``sample_flags``, ``tau_command`` [N m]) and, for a
device that tells its truth (the simulated one), ``haptic simulate``'s series under its names
(``closed_loop_f_user``, ...). ``timeseries_<law>.csv`` has one row per period. The figures:
``fig_deadlines.png`` (lateness, wake latency and compute time histograms) and, with the truth,
the force errors (``fig10_closed_loop_errors.png``, as ``haptic simulate``'s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._json import to_json
from ..resultdir import ResultFolder
from ..simulation.output import write_csv
from .stats import LATE, ON_TIME, TIMES

__all__ = ["PATTERNS", "write_realtime_results"]

PATTERNS = ("summary.json", "timeseries.npz", "timeseries_*.csv", "fig_deadlines.png", "fig0*.png", "fig1*.png")
"""Glob patterns of the files :func:`write_realtime_results` writes."""


def _series(result) -> dict:
    """Every per-period array of the run by its name in ``timeseries.npz``."""
    times = result.times
    arrays = {"time": result.time, "status": result.status, "joint_names": np.array(result.joints, dtype=str)}
    arrays.update({f"t_{name}": times[name] for name in TIMES})
    arrays["lateness"] = times["written"] - times["release"]
    arrays["compute"] = times["computed"] - times["ready"]
    arrays.update({f"sample_{key}": value for key, value in result.samples.items()})
    arrays["tau_command"] = result.tau_command
    if result.loop is not None:
        for key in ("f_des", "f_user", "f_sensor", "tau", "q", "saturated"):
            arrays[f"{result.loop.name}_{key}"] = getattr(result.loop, key)
    return arrays


def _table(result, arrays) -> tuple[list[str], np.ndarray]:
    joints, rows = result.joints, result.task.wrench_axes
    columns = ["t", "status", "lateness", "compute"]
    data = [result.time, result.status.astype(float), arrays["lateness"], arrays["compute"]]
    loop = result.loop
    if loop is not None:  # haptic simulate's columns
        columns += [f"q_{j}" for j in joints]
        data.append(loop.q)
        for prefix in ("f_des", "f_user", "f_sensor", "error"):
            columns += [f"{prefix}_{a}" for a in rows]
            data.append(getattr(loop, prefix))
        columns += [f"tau_{j}" for j in joints] + ["saturated"]
        data += [loop.tau, loop.saturated.astype(float)]
    else:  # what the law saw
        columns += [f"sample_q_{j}" for j in joints] + [f"sample_wrench_{a}" for a in rows]
        data += [result.samples["q"], result.samples["wrench"]]
    columns += [f"tau_command_{j}" for j in joints]
    data.append(result.tau_command)
    return columns, np.column_stack(data)


def write_realtime_results(result, folder, plots: bool = True) -> list[Path]:
    """Write ``result`` (a :class:`~haptic_pin.realtime.RealtimeResult`, complete or stopped)
    into ``folder`` (a path or an opened :class:`~haptic_pin.resultdir.ResultFolder`).

    Returns:
        the paths written.

    Raises:
        OutputError: the folder cannot be written.
    """
    if not isinstance(folder, ResultFolder):
        folder = ResultFolder(folder, force=True, patterns=PATTERNS)
    arrays = _series(result)
    with folder.writing() as staging:
        (staging / "summary.json").write_text(to_json(result.summary()) + "\n")
        np.savez(staging / "timeseries.npz", **arrays)
        write_csv(staging / f"timeseries_{result.loop.name if result.loop else result.law}.csv",
                   *_table(result, arrays))
        if plots:
            _figures(result, staging)
    return folder.written


def _figures(result, folder: Path) -> None:
    import matplotlib.pyplot as plt

    plot_deadlines(result).savefig(folder / "fig_deadlines.png", dpi=110)
    loop = result.loop
    if loop is not None and loop.metrics:
        from ..simulation.plots import plot_force_errors

        figure = {"open_loop": ("8", "fig08"), "closed_loop": ("10", "fig10")}.get(loop.name, ("", "fig1x"))
        fig = plot_force_errors(loop, result.time, figure[0], result.task)
        fig.savefig(folder / f"{figure[1]}_{loop.name}_errors.png", dpi=110)
    plt.close("all")


def plot_deadlines(result):
    """Histograms [µs] of the periods' lateness (command written - t_k, the device's deadline
    marked), wake latency and law compute time, counts on a log scale; the statistics and the
    machine's load in the title."""
    import matplotlib.pyplot as plt

    commanded = (result.status == ON_TIME) | (result.status == LATE)
    times = result.times
    series = {
        "lateness (command written - t_k)": times["written"] - times["release"],
        "wake latency (wake - t_k)": times["wake"] - times["release"],
        "law compute": times["computed"] - times["ready"],
    }
    stats = result.statistics
    fig, axes = plt.subplots(len(series), 1, figsize=(7, 7))
    for ax, (label, x) in zip(axes, series.items()):
        x = 1e6 * x[commanded & np.isfinite(x)]
        if x.size:
            hi = max(float(x.max()), 1.0)
            ax.hist(x, bins=np.linspace(0.0, hi * 1.02, 120), color="C0")
        ax.set_yscale("log")
        ax.set_xlabel(f"{label} [µs]")
        ax.set_ylabel("periods")
    axes[0].axvline(stats["deadline_us"], color="C3", ls="--", lw=1, label=f"deadline {stats['deadline_us']:.0f} µs")
    axes[0].legend(fontsize=8)
    lateness, load = stats["lateness_us"], result.load.get("before", [float("nan")])[0]
    p99 = "n/a" if lateness["p99"] is None else f"{lateness['p99']:.0f}"
    fig.suptitle(
        f"{result.rate:g} Hz, {stats['commanded']} periods: {stats['misses']} missed, p99 lateness {p99} µs; "
        f"load {load:.2f} (1 min), {'SCHED_FIFO' if result.setup.get('fifo') else 'no SCHED_FIFO'}", fontsize=9)
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.08, top=0.93, hspace=0.45)
    return fig
