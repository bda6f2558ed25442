"""Design sweeps and robustness studies: many simulations and stability evaluations of one
configuration varied over axes, on joblib's loky processes or a Dask cluster, with results that
survive (see :func:`run_sweep`; the file format in :mod:`.spec`, the table in :mod:`.store`)."""

from .criterion import Criterion
from .engine import RunStats, open_backend, run_points
from .runner import SweepRun, run_sweep
from .spec import TASKS, Axis, Point, SweepPlan, load_sweep, parse_sweep
from .store import ResultStore, result_schema
from .summary import default_objective, grid_map, objective_values, stable_fraction, summarise
from .tasks import metric_columns, run_point

__all__ = [
    "TASKS",
    "Axis",
    "Criterion",
    "Point",
    "ResultStore",
    "RunStats",
    "SweepPlan",
    "SweepRun",
    "default_objective",
    "grid_map",
    "load_sweep",
    "metric_columns",
    "objective_values",
    "open_backend",
    "parse_sweep",
    "result_schema",
    "run_point",
    "run_points",
    "run_sweep",
    "stable_fraction",
    "summarise",
]
