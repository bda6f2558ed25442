"""The sweep's folder: its plan (``sweep.json``) and its results, a Parquet dataset that survives.

Layout of ``DIR``:

- ``sweep.json``: the plan (:meth:`SweepPlan.to_dict`: the definition, the base config, every
  point's values and seed): what ``--resume`` runs from.
- ``results/part-NNNNNNN.parquet``: one file per finished point (``NNNNNNN`` its index), written
  to a hidden temporary file, flushed to disk and renamed into place, so a file under its final
  name is always complete; ``pyarrow.parquet.read_table("DIR/results")`` reads them as one table
  (pyarrow skips the hidden ``.`` files). A killed sweep (SIGKILL included) loses only the points
  in flight, and as a point's file has its index for a name, a point is in the table at most once.

Columns (one row per point): ``point`` (int), one per axis under its name, ``seed`` (the point's
``config.seed``), the metrics of :func:`haptic_pin.sweep.tasks.metric_columns`, ``status``
("ok" or the error's one-line message), ``wall_time`` [s] in the worker, ``attempts`` (times the
point was submitted: 1, more when a worker died while it was in flight, see :mod:`.engine`).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..exceptions import ConfigError
from .spec import SweepPlan, _lookup
from .tasks import metric_columns

__all__ = ["PLAN_FILE", "RESULTS", "ResultStore", "result_schema"]

PLAN_FILE = "sweep.json"
RESULTS = "results"
_TYPES = {
    "float": pa.float64(),
    "bool": pa.bool_(),
    "int": pa.int64(),
    "str": pa.string(),
    "list": pa.list_(pa.float64()),
}


def _axis_kind(axis, base_tree: dict) -> str:
    if axis.random or axis.relative:
        return "float"
    leaf = _lookup(base_tree, axis.targets[0], axis.name)
    if isinstance(leaf, bool):
        return "bool"
    if isinstance(leaf, int):
        return "int"
    if isinstance(leaf, float):
        return "float"
    if isinstance(leaf, list):
        return "list"
    return "str"  # strings, and None (an optional file name)


def result_schema(plan: SweepPlan) -> pa.Schema:
    """The table's columns and types (see the module docstring)."""
    base_tree = plan.base.to_dict()
    fields = [pa.field("point", pa.int64())]
    fields += [pa.field(a.name, _TYPES[_axis_kind(a, base_tree)]) for a in plan.axes]
    fields.append(pa.field("seed", pa.int64()))
    fields += [pa.field(k, _TYPES[t]) for k, t in metric_columns(plan.task, [p.config for p in plan.points]).items()]
    fields += [pa.field("status", pa.string()), pa.field("wall_time", pa.float64()), pa.field("attempts", pa.int64())]
    return pa.schema(fields)


class ResultStore:
    """Reads and writes one sweep folder (see the module docstring)."""

    def __init__(self, folder: str | Path, plan: SweepPlan):
        self.folder = Path(folder)
        self.results = self.folder / RESULTS
        self.plan = plan
        self.schema = result_schema(plan)
        self._points = {p.index: p for p in plan.points}

    @classmethod
    def create(cls, folder: str | Path, plan: SweepPlan) -> ResultStore:
        """Start a sweep in ``folder`` (created; a previous sweep's results there are removed:
        the caller has checked that replacing them was asked for)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(folder / RESULTS, ignore_errors=True)
        (folder / RESULTS).mkdir()
        _atomic_write(folder / PLAN_FILE, json.dumps(plan.to_dict(), indent=1).encode())
        return cls(folder, plan)

    @classmethod
    def open(cls, folder: str | Path) -> ResultStore:
        """An existing sweep folder (for ``--resume``).

        Raises:
            ConfigError: no sweep there.
        """
        folder = Path(folder)
        try:
            data = json.loads((folder / PLAN_FILE).read_text())
        except OSError:
            raise ConfigError(f"--resume {folder}: no sweep there ({PLAN_FILE} missing)") from None
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--resume {folder}: {PLAN_FILE} is unreadable ({exc})") from None
        (folder / RESULTS).mkdir(exist_ok=True)
        for stale in (folder / RESULTS).glob(".*"):  # temporary files of points in flight at a kill
            stale.unlink(missing_ok=True)
        return cls(folder, SweepPlan.from_dict(data))

    def done(self) -> set[int]:
        """Indices of the points whose rows are on disk."""
        out = set()
        for path in self.results.glob("part-*.parquet"):
            try:
                out.add(int(path.stem.removeprefix("part-")))
            except ValueError:
                continue
        return out

    def missing(self) -> list[int]:
        """Indices of the points still to run, in order."""
        done = self.done()
        return [p.index for p in self.plan.points if p.index not in done]

    def row(self, result: dict, attempts: int = 1) -> dict:
        """The full row of a worker's result: the point's axis values and seed added."""
        point = self._points[result["point"]]
        return {**point.values, "seed": point.seed, **result, "attempts": attempts}

    def write(self, row: dict) -> Path:
        """Write one point's row as its part file, atomically."""
        columns = {}
        for f in self.schema:
            value = row.get(f.name)
            if value is not None and pa.types.is_floating(f.type):
                value = float(value)
            columns[f.name] = pa.array([value], type=f.type)
        table = pa.table(columns, schema=self.schema)
        target = self.results / f"part-{int(row['point']):07d}.parquet"
        buffer = pa.BufferOutputStream()
        pq.write_table(table, buffer)
        _atomic_write(target, buffer.getvalue().to_pybytes())
        return target

    def read(self) -> pa.Table:
        """Every row written so far, sorted by point."""
        if not self.done():
            return self.schema.empty_table()
        table = pq.read_table(self.results, schema=self.schema)
        return table.sort_by("point")


def _atomic_write(target: Path, data: bytes) -> None:
    """Write to a hidden temporary file beside ``target``, flush it to disk, rename it over."""
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
