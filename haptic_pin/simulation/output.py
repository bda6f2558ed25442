"""Writing a run's results: time series (CSV, NPZ), ``summary.json`` and the figures.

Everything is first written into a hidden staging folder and moved in at the end, so a failure
leaves nothing half-written, and a folder holds one run (see :mod:`haptic_pin.resultdir`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._json import to_json
from ..resultdir import ResultFolder
from ..session import CSV_COLUMNS

__all__ = ["PATTERNS", "summary_json", "write_csv", "write_results"]

PATTERNS = (
    "summary.json",
    "timeseries.npz",
    "timeseries_open_loop.csv",
    "timeseries_closed_loop.csv",
    "fig05_path.png",
    "fig06_actuator_angles.png",
    "fig07_desired_forces.png",
    "fig08_open_loop_errors.png",
    "fig10_closed_loop_errors.png",
    "fig11_open_loop_passivity.png",
    "fig11_closed_loop_passivity.png",
)
"""The files :func:`write_results` writes for the paper's two laws (a user's file by one of these
names in a ``--force`` folder is refused before the run; another law's ``timeseries_<law>.csv``
is checked when the files are moved in)."""


def summary_json(result) -> str:
    """``result.summary()`` as JSON text (NaN and inf as null)."""
    return to_json(result.summary())


def _loop_table(result, loop, joints) -> tuple[list[str], np.ndarray]:
    columns = list(CSV_COLUMNS) if result.task.is_paper else ["t", *result.task.axes]  # (a session file's)
    columns += [f"q_{j}" for j in joints]
    for prefix in ("f_des", "f_user", "f_sensor", "error"):
        columns += [f"{prefix}_{a}" for a in result.task.wrench_axes]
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


def write_results(result, folder: str | Path | ResultFolder, joints=None, plots: bool = True) -> list[Path]:
    """Write the time series, summary and figures of ``result`` into ``folder`` (created).

    Files: ``summary.json``; ``timeseries.npz`` (every array); ``timeseries_<loop>.csv`` per
    control law (units in the module docs of haptic_pin.simulation: s, m, rad, N, N m);
    the PNGs of :data:`haptic_pin.simulation.plots.FIGURES` unless ``plots`` is False.

    Args:
        result: a :class:`~haptic_pin.simulation.SimulationResult`.
        folder: target folder, or a :class:`~haptic_pin.resultdir.ResultFolder` opened before the
            run (a path may exist: the files of an earlier run there are replaced, other files
            are kept).
        joints: names of the independent joints (CSV headers, Fig. 6); default ``result.joints``.

    Returns:
        the paths written.

    Raises:
        OutputError: the folder cannot be written (names ``folder``).
    """
    joints = tuple(result.joints if joints is None else joints)
    if not isinstance(folder, ResultFolder):
        folder = ResultFolder(folder, force=True, patterns=PATTERNS)
    with folder.writing() as staging:
        (staging / "summary.json").write_text(summary_json(result) + "\n")
        arrays = {
            "time": result.time,
            "session_pose": result.session.pose,
            "q": result.trajectory.q,
            "v": result.trajectory.v,
            "a": result.trajectory.a,
            "joint_names": np.array(joints, dtype=str),
        }
        for name, loop in result.loops.items():
            columns, data = _loop_table(result, loop, joints)
            write_csv(staging / f"timeseries_{name}.csv", columns, data)
            for key in ("f_des", "f_user", "f_sensor", "tau", "q", "saturated"):
                arrays[f"{name}_{key}"] = getattr(loop, key)
            if loop.passivity is not None:
                for key in ("energy", "expected", "bound", "shortfall", "margin", "added", "true_energy"):
                    if key in loop.passivity:
                        arrays[f"{name}_passivity_{key}"] = loop.passivity[key]
        np.savez(staging / "timeseries.npz", **arrays)  # (deflate saved 7 % of noisy float64 for 0.2 s)
        if plots:
            _figures(result, staging, joints)
    return folder.written


def write_csv(path: Path, columns, data: np.ndarray) -> None:
    """A header line, then the rows of ``data`` (N, len(columns)), each number in its shortest
    exact decimal form (pyarrow's CSV writer: ~4x faster than numpy.savetxt)."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    table = pa.table([pa.array(column) for column in data.T], names=[f"c{i}" for i in range(data.shape[1])])
    with open(path, "wb") as stream:
        stream.write((",".join(columns) + "\n").encode())
        pa_csv.write_csv(table, stream, pa_csv.WriteOptions(include_header=False))




def _figures(result, folder: Path, joints) -> None:
    import matplotlib.pyplot as plt

    from .plots import plot_actuator_angles, plot_desired_forces, plot_force_errors, plot_passivity, plot_path

    plot_path(result).savefig(folder / "fig05_path.png", dpi=110)
    plot_actuator_angles(result, joints).savefig(folder / "fig06_actuator_angles.png", dpi=110)
    plot_desired_forces(result).savefig(folder / "fig07_desired_forces.png", dpi=110)
    for name, figure, file in (("open_loop", "8", "fig08"), ("closed_loop", "10", "fig10")):
        if name in result.loops:
            fig = plot_force_errors(result.loops[name], result.time, figure, result.task)
            fig.savefig(folder / f"{file}_{name}_errors.png", dpi=110)
    for name, loop in result.loops.items():
        if loop.passivity is not None:
            plot_passivity(loop, result.time, result.task).savefig(folder / f"fig11_{name}_passivity.png", dpi=110)
    plt.close("all")
