"""One call runs (or resumes) a sweep into a folder: :func:`run_sweep`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa

from ..exceptions import ConfigError
from ..resultdir import ResultFolder
from .engine import LOST_TIMEOUT, RunStats, check_engine, open_backend, run_points
from .spec import SweepPlan, load_sweep
from .store import PLAN_FILE, RESULTS, ResultStore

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
    folder,
    resume: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    progress=None,
    on_start=None,
    faults: dict | None = None,
    lost_timeout: float = LOST_TIMEOUT,
) -> SweepRun:
    """Run a sweep's points into ``folder`` (``folder/results`` is the Parquet dataset).

    Args:
        sweep: a plan or a sweep file; None with ``resume`` (the folder's own plan).
        folder: where the results go: a path, or a :class:`~haptic_pin.resultdir.ResultFolder`
            the caller opened (and commits or discards: the CLI stages its summary there). A
            path is opened here with ``force`` (a previous sweep's results there, by the folder's
            manifest, are replaced; never a file of the user's) and committed at the end.
        resume: run only the points missing from ``folder``; a ``sweep`` given must then expand
            to the same points as the folder's.
        workers, scheduler, dask_local: the engine (see :func:`~haptic_pin.sweep.engine.open_backend`).
        progress: optional callable(row) after each row written.
        on_start: optional callable(store, n_to_run, backend) once the engine is up.
        faults: test-only fault injection (see :func:`~haptic_pin.sweep.tasks.run_point`).
        lost_timeout: [s] a Dask cluster may have no worker this long before the sweep stops
            with a SweepError (the points done are kept).

    The engine is started before anything is written: a bad engine option or an unreachable
    scheduler leaves the folder as it was.

    Raises:
        ConfigError: a bad sweep, a mismatch with the folder's plan, an unreachable engine, a
            folder that is not the toolkit's, a plan or part the sweep did not write.
        SweepError: the engine failed (the rows written stay; resume runs the rest).
    """
    plan = load_sweep(sweep) if isinstance(sweep, (str, Path)) else sweep
    check_engine(workers, scheduler, dask_local)
    if not resume and plan is None:
        raise ConfigError("no sweep file given")
    if not (isinstance(lost_timeout, (int, float)) and 0 < lost_timeout < 1e9):
        raise ConfigError(f"lost_timeout must be a positive number of seconds, got {lost_timeout!r}")
    own = not isinstance(folder, ResultFolder)
    opened = ResultFolder(folder, force=True, patterns=(PLAN_FILE, RESULTS)).open() if own else folder.open()
    try:
        run = _run(plan, opened, resume, workers, scheduler, dask_local, progress, on_start, faults, lost_timeout)
        if own:
            opened.commit()
        return run
    except BaseException:
        if own:
            opened.discard()
        raise


def _run(plan, folder, resume, workers, scheduler, dask_local, progress, on_start, faults, lost_timeout) -> SweepRun:
    path = folder.path
    store = None
    if resume:
        store = ResultStore.open(folder)
        if plan is not None and plan.to_dict()["points"] != store.plan.to_dict()["points"]:
            raise ConfigError(f"--resume {path}: the sweep file does not match the sweep in that folder")
        plan = store.plan
        todo = store.missing()
        if not todo:  # nothing to run: no engine to start
            return SweepRun(plan, path, store.read(), RunStats(0, 0, 0, 0.0), "none", len(plan.points))
    with open_backend(workers, scheduler, dask_local) as backend:
        if store is None:
            store = ResultStore.create(folder, plan)
        todo = store.missing()
        skipped = len(plan.points) - len(todo)
        if on_start is not None:
            on_start(store, len(todo), backend.name)
        stats = run_points(backend, store, todo, progress, faults, lost_timeout)
    return SweepRun(plan, path, store.read(), stats, backend.name, skipped)
