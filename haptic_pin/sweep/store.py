"""The sweep's folder: its plan (``sweep.json``) and its results, a Parquet dataset that survives.

Layout of ``DIR``:

- ``sweep.json``: the plan (:meth:`SweepPlan.to_dict`: the definition, the base config, every
  point's values and seed): what ``--resume`` runs from. It and ``results/`` are listed in the
  folder's manifest (:mod:`haptic_pin.resultdir`) as soon as the sweep starts.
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

import hashlib
import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..exceptions import ConfigError
from ..reader import parse_tree, read_bytes
from ..resultdir import atomic_write
from .file import MAX_POINTS
from .keys import lookup
from .spec import SweepPlan
from .tasks import metric_columns

__all__ = ["PART_PATTERNS", "PLAN_FILE", "RESULTS", "ResultStore", "result_schema"]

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
    leaf = lookup(base_tree, axis.targets[0], axis.name)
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


PART_PATTERNS = ("part-*.parquet", ".part-*")
"""The files of ``results/``: the points' parts and the temporary files of points in flight."""
_PLAN_KEY = b"haptic-sweep-plan"
_POINT_KEY = b"haptic-sweep-point"


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class ResultStore:
    """Reads and writes one sweep folder (see the module docstring).

    Every part carries, in its Parquet key-value metadata, the SHA-256 of the plan it was run
    for and its point's index: ``--resume`` refuses a part that is unreadable, of another sweep
    or misnamed (it did not write it), and a plan changed since it was written.
    """

    def __init__(self, folder: str | Path, plan: SweepPlan, plan_digest: str = ""):
        self.folder = Path(folder)
        self.results = self.folder / RESULTS
        self.plan = plan
        self.plan_digest = plan_digest
        self.schema = result_schema(plan)
        self._points = {p.index: p for p in plan.points}

    @classmethod
    def create(cls, folder, plan: SweepPlan) -> ResultStore:
        """Start a sweep in ``folder``, an open :class:`~haptic_pin.resultdir.ResultFolder`: its
        plan and dataset folder are claimed (listed in its manifest at once; a previous sweep's
        parts there, by the manifest, removed; a user's file by those names refused)."""
        data = json.dumps(plan.to_dict(), indent=1).encode()
        folder.claim_folder(RESULTS, PART_PATTERNS)
        folder.claim_file(PLAN_FILE, data)
        return cls(folder.path, plan, _digest(data))

    @classmethod
    def read_plan(cls, path: str | Path) -> tuple[SweepPlan, str]:
        """A sweep folder's plan and its digest, read without opening the folder.

        Raises:
            ConfigError: no sweep there, or a plan that cannot be read.
        """
        path = Path(path)
        plan_file = path / PLAN_FILE
        if not plan_file.exists():
            raise ConfigError(f"--resume {path}: no sweep there ({PLAN_FILE} missing)")
        data = read_bytes(plan_file, "sweep plan", kind="data", error=ConfigError)
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"--resume {path}: {PLAN_FILE} is not UTF-8 text") from None
        tree = parse_tree(text, "json", str(plan_file), what="sweep plan", max_values=20 * MAX_POINTS + 10_000)
        if not isinstance(tree, dict):
            raise ConfigError(f"--resume {path}: {PLAN_FILE} is not a sweep plan")
        return SweepPlan.from_dict(tree), _digest(data)

    @classmethod
    def open(cls, folder) -> ResultStore:
        """An existing sweep folder (for ``--resume``), an open
        :class:`~haptic_pin.resultdir.ResultFolder` whose manifest lists its plan and dataset:
        the plan must be unchanged since written and every part one of its own.

        Raises:
            ConfigError: no sweep there, a plan or a part the sweep did not write (named).
        """
        path = folder.path
        if not (path / PLAN_FILE).exists():
            raise ConfigError(f"--resume {path}: no sweep there ({PLAN_FILE} missing)")
        folder.adopt_file(PLAN_FILE)
        plan, digest = cls.read_plan(path)
        folder.claim_folder(RESULTS, PART_PATTERNS, keep=True)
        store = cls(path, plan, digest)
        for stale in store.results.glob(".*"):  # temporary files of points in flight at a kill
            stale.unlink(missing_ok=True)
        store.check_parts()
        return store

    def check_parts(self) -> None:
        """Every file of ``results/`` a part of this plan's: named by a point of it, readable
        Parquet of one row, of this plan (its digest) and of its point.

        Raises:
            ConfigError: the first part that is not (named: move it away to run its point again).
        """
        for part in sorted(self.results.iterdir()):
            index = _part_index(part.name)
            problem = None
            if index is None or index not in self._points:
                problem = "not named after a point of this sweep"
            else:
                try:
                    meta = pq.read_metadata(part)
                    kv = meta.metadata or {}
                    if meta.num_rows != 1 or kv.get(_PLAN_KEY) != self.plan_digest.encode():
                        problem = "of another sweep (its plan differs)"
                    elif kv.get(_POINT_KEY) != str(index).encode():
                        problem = "the row of another point"
                except (OSError, pa.ArrowException):
                    problem = "not a readable Parquet file"
            if problem is not None:
                raise ConfigError(
                    f"--resume {self.folder}: {RESULTS}/{part.name} is {problem}, not a part this sweep wrote: move it "
                    "away (its point then runs again)"
                )

    def done(self) -> set[int]:
        """Indices of the points whose rows are on disk."""
        out = set()
        for path in self.results.glob("part-*.parquet"):
            index = _part_index(path.name)
            if index is not None:
                out.add(index)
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
        """Write one point's row as its part file, atomically (its plan and point in its metadata)."""
        columns = {}
        for f in self.schema:
            value = row.get(f.name)
            if value is not None and pa.types.is_floating(f.type):
                value = float(value)
            columns[f.name] = pa.array([value], type=f.type)
        index = int(row["point"])
        table = pa.table(columns, schema=self.schema).replace_schema_metadata(
            {_PLAN_KEY: self.plan_digest.encode(), _POINT_KEY: str(index).encode()}
        )
        target = self.results / f"part-{index:07d}.parquet"
        buffer = pa.BufferOutputStream()
        pq.write_table(table, buffer)
        atomic_write(target, buffer.getvalue().to_pybytes())
        return target

    def read(self) -> pa.Table:
        """Every row written so far, sorted by point."""
        if not self.done():
            return self.schema.empty_table()
        table = pq.read_table(self.results, schema=self.schema)
        return table.sort_by("point")


def _part_index(name: str) -> int | None:
    """The point index of a part file's name ``part-NNNNNNN.parquet``, or None."""
    stem = name.removeprefix("part-").removesuffix(".parquet")
    if not (name.startswith("part-") and name.endswith(".parquet") and stem.isdigit() and stem.isascii()):
        return None
    return int(stem)
