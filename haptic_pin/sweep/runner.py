"""One call runs (or resumes) a sweep into a folder: :func:`run_sweep`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa

from ..exceptions import ConfigError
from .engine import RunStats, open_backend, run_points
from .spec import SweepPlan, load_sweep
from .store import ResultStore
from .tasks import check_task

__all__ = ["SweepRun", "run_sweep"]


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` did and found."""

    plan: SweepPlan
    folder: Path
    table: pa.Table
    """Every row of the folder's results (this run's and earlier ones'), sorted by point."""
    stats: RunStats
    backend: str
    """The engine it ran on."""
    skipped: int
    """Points already in the folder (resume)."""


def run_sweep(
    sweep: SweepPlan | str | Path | None,
    folder: str | Path,
    resume: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    progress=None,
    on_start=None,
    faults: dict | None = None,
) -> SweepRun:
    """Run a sweep's points into ``folder`` (``folder/results`` is the Parquet dataset).

    Args:
        sweep: a plan or a sweep file; None with ``resume`` (the folder's own plan).
        folder: where the results go. Without ``resume`` a previous sweep's results there are
            replaced (the CLI refuses a non-empty folder unless ``--force``).
        resume: run only the points missing from ``folder``; a ``sweep`` given must then expand
            to the same points as the folder's.
        workers, scheduler, dask_local: the engine (see :func:`~haptic_pin.sweep.engine.open_backend`).
        progress: optional callable(row) after each row written.
        on_start: optional callable(store, n_to_run, backend) once the engine is up.
        faults: test-only fault injection (see :func:`~haptic_pin.sweep.tasks.run_point`).

    Raises:
        ConfigError: a bad sweep, a mismatch with the folder's plan, an unreachable engine.
        SweepError: the engine failed (the rows written stay; resume runs the rest).
    """
    plan = load_sweep(sweep) if isinstance(sweep, (str, Path)) else sweep
    if resume:
        store = ResultStore.open(folder)
        if plan is not None and plan.to_dict()["points"] != store.plan.to_dict()["points"]:
            raise ConfigError(f"--resume {folder}: the sweep file does not match the sweep in that folder")
        plan = store.plan
        check_task(plan.task)
    else:
        if plan is None:
            raise ConfigError("no sweep file given")
        check_task(plan.task)
        store = ResultStore.create(folder, plan)
    todo = store.missing()
    skipped = len(plan.points) - len(todo)
    if not todo:  # nothing to run: no engine to start
        return SweepRun(plan, Path(folder), store.read(), RunStats(0, 0, 0, 0.0), "none", skipped)
    with open_backend(workers, scheduler, dask_local) as backend:
        if on_start is not None:
            on_start(store, len(todo), backend.name)
        stats = run_points(backend, store, todo, progress, faults)
    return SweepRun(plan, Path(folder), store.read(), stats, backend.name, skipped)
