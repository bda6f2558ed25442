"""A result folder of ``haptic simulate`` read back for a view: :func:`read_result`.

The folder holds (:func:`haptic_pin.simulation.output.write_results`) ``summary.json`` (the run's
``parameters``, the mechanism's independent ``joints``, the ``full_scale`` per wrench axis) and
``timeseries.npz`` (``time`` [s] (N,), ``session_pose`` (N, n_task), and per control law
``<law>_q`` [rad] (N, n_ind), ``<law>_f_des``, ``<law>_f_user`` [N, N m] (N, n_task),
``<law>_saturated`` (N,)). Nothing else is needed: the figures and CSVs may be missing.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import SimulationConfig
from ..exceptions import HapticError, ResultError

__all__ = ["Recording", "read_result"]

_ARRAYS = ("q", "f_des", "f_user", "saturated")


@dataclass(frozen=True)
class Recording:
    """One control law's run, as a result folder holds it. N samples."""

    path: str
    """The folder, as given."""
    law: str
    """The control law's result name ("open_loop", "closed_loop")."""
    laws: tuple[str, ...]
    """Every law the folder holds."""
    mode: str
    """"replay" (the recorded motion imposed) or "coupled"."""
    joints: tuple[str, ...]
    """The independent joints the run was made on (the columns of :attr:`q`)."""
    wrench_axes: tuple[str, ...]
    """The wrench axes of the device's task ("fx", ...): the columns of the wrenches."""
    time: np.ndarray
    """[s], shape (N,)."""
    session_pose: np.ndarray
    """The session's task coordinates (the hand's motion) [m, rad], shape (N, n_task)."""
    q: np.ndarray
    """The device's independent joint angles [rad], shape (N, n_ind)."""
    f_des: np.ndarray
    """F_des [N, N m], shape (N, n_task)."""
    f_user: np.ndarray
    """F_T [N, N m], shape (N, n_task)."""
    saturated: np.ndarray
    """Whether a drive saturated, shape (N,), bool."""
    environment: object
    """The run's virtual environment (from ``parameters``)."""
    diverged_at: float | None = None
    """When a coupled run diverged [s] (None: it did not)."""


def read_result(folder, law: str | None = None) -> Recording:
    """Read one law's run from a result folder.

    Args:
        folder: the folder ``haptic simulate`` wrote.
        law: "closed_loop" or "open_loop" (default: the closed loop when the folder holds it,
            else its only law).

    Raises:
        ResultError: the folder is not a result folder (missing or malformed ``summary.json`` or
            ``timeseries.npz``, arrays of inconsistent shapes) or does not hold ``law``.
    """
    path = Path(folder)
    where = str(folder)
    if not path.is_dir():
        raise ResultError("not a result folder of 'haptic simulate' (no such folder)", where)
    summary_path, series_path = path / "summary.json", path / "timeseries.npz"
    for required in (summary_path, series_path):
        if not required.is_file():
            raise ResultError(f"not a result folder of 'haptic simulate' (no {required.name})", where)
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultError(f"summary.json cannot be read: {exc}", where) from None
    if not isinstance(summary, dict) or not isinstance(summary.get("parameters"), dict):
        raise ResultError("summary.json holds no run 'parameters': not a result of 'haptic simulate'", where)
    joints, full_scale = summary.get("joints"), summary.get("full_scale")
    if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints) or not isinstance(full_scale, dict):
        raise ResultError("summary.json names no 'joints' and 'full_scale': not a result of 'haptic simulate'", where)
    try:
        with np.load(series_path, allow_pickle=False) as npz:
            series = {name: npz[name] for name in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ResultError(f"timeseries.npz cannot be read: {exc}", where) from None
    laws = tuple(sorted({name[: -len("_f_des")] for name in series if name.endswith("_f_des")}))
    if not laws:
        raise ResultError("timeseries.npz holds no control law's series", where)
    if law is None:
        law = "closed_loop" if "closed_loop" in laws else laws[0]
    if law not in laws:
        raise ResultError(f"the folder holds no {law!r} run (it holds {', '.join(laws)})", where)
    missing = [f"{law}_{name}" for name in _ARRAYS if f"{law}_{name}" not in series]
    missing += [name for name in ("time", "session_pose") if name not in series]
    if missing:
        raise ResultError(f"timeseries.npz lacks {', '.join(missing)}", where)
    time = np.asarray(series["time"], dtype=float)
    n, n_task = len(time), len(full_scale)
    arrays = {name: series[f"{law}_{name}"] for name in _ARRAYS}
    expected = {"q": (n, len(joints)), "f_des": (n, n_task), "f_user": (n, n_task), "saturated": (n,)}
    for name, shape in expected.items():
        if arrays[name].shape != shape:
            raise ResultError(f"timeseries.npz: {law}_{name} has shape {arrays[name].shape}, expected {shape}", where)
    if time.ndim != 1 or n == 0 or not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise ResultError("timeseries.npz: 'time' is not an increasing series", where)
    if series["session_pose"].shape != (n, n_task):
        raise ResultError(f"timeseries.npz: session_pose has shape {series['session_pose'].shape}", where)

    try:
        config = SimulationConfig.from_mapping(summary["parameters"])
    except HapticError as exc:
        raise ResultError(f"summary.json's parameters are not a run's: {exc}", where) from None
    diverged = summary.get(law, {}).get("diverged_at") if isinstance(summary.get(law), dict) else None
    return Recording(
        path=where,
        law=law,
        laws=laws,
        mode=config.mode,
        joints=tuple(joints),
        wrench_axes=tuple(full_scale),
        time=time,
        session_pose=np.asarray(series["session_pose"], dtype=float),
        q=np.asarray(arrays["q"], dtype=float),
        f_des=np.asarray(arrays["f_des"], dtype=float),
        f_user=np.asarray(arrays["f_user"], dtype=float),
        saturated=np.asarray(arrays["saturated"], dtype=bool),
        environment=config.environment,
        diverged_at=float(diverged) if isinstance(diverged, (int, float)) else None,
    )
