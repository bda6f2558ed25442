"""The sweep file: what to vary, how, and the list of points it expands to.

A sweep file is TOML with three tables (every other key is an error)::

    [sweep]
    task = "simulate"          # "simulate" (replay or coupled, per the config), "stability" or "both"
    base = "base.toml"         # optional: a simulate config file, relative to the sweep file
    samples = 50               # draws of the random axes (default 1)
    seed = 0                   # the sweep's seed (draws and per-point seeds)
    seeds = "spawn"            # "spawn": each point its own seed; "fixed": every point the config's
    objective = "closed_loop.fy.rms"   # optional: the column the summary ranks by
    goal = "min"               # or "max"
    criterion = "closed_loop.fy.rms < 0.05"   # optional (the CLI's --criterion overrides it)
    [overrides.session]        # optional: inline config tables, as in a simulate config
    duration = 2.0
    [axes]                     # any config parameter by its dotted name, a list element as [i]
    "controller.kp" = [0.3, 0.5, 0.8]                     # grid values
    "controller.ki" = { geomspace = [50.0, 400.0, 4] }    # or linspace = [a, b, n], values = [...]
    "device.mass_scale" = { uniform = [0.8, 1.2] }        # random: uniform = [low, high],
    "environment.stiffness[0]" = [331.0, 2483.0]          #   normal = [mean, sd], loguniform
    "device.coulomb_friction" = { uniform = [0, 2], relative = true }   # factors of the base value
    grip = { values = [0.5, 1, 2], relative = true, keys = ["hand.stiffness", "hand.damping"] }

``relative = true`` makes the axis' values factors of the base value (a list parameter is
scaled element by element); ``keys`` applies one axis to several parameters, the axis name being
then a free label. The points are the product of the grid axes (the last one varying fastest)
times ``samples`` draws of the random axes: point ``i`` is grid cell ``i // samples``, draw
``i % samples``, and every grid cell sees the same draws. With no random axis, ``samples > 1``
repeats each grid point, each with its own seed.

Seeds: ``SeedSequence(seed).spawn(2)`` gives the draws' stream and the points' parent; the
points' parent spawns one child per point, whose first 32-bit word is the point's
``config.seed`` (its session and sensor noise). So a point's seed depends on its index alone,
never on the backend, the worker count or the order of execution.

Every point's configuration is built (and so checked) here, before anything runs.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import SimulationConfig, load_config
from ..exceptions import ConfigError
from ..reader import load_tree
from ..schema import validate
from .file import GRID_FORMS, MAX_POINTS, MAX_SEED, RANDOM_FORMS, AxisTable, SweepFile, SweepTable, short_repr
from .keys import KEY, key_text, lookup, parse_key

__all__ = [
    "MAX_POINTS",
    "MAX_SEED",
    "TASKS",
    "Axis",
    "AxisTable",
    "Point",
    "SweepFile",
    "SweepPlan",
    "SweepTable",
    "load_sweep",
    "parse_sweep",
]

TASKS = ("simulate", "stability", "both")
_RESERVED = ("point", "seed", "status", "wall_time", "attempts", "k_max_sampled", "stable", "spectral_radius")


@dataclass(frozen=True)
class Axis:
    """One swept dimension."""

    name: str
    """Column name: the dotted parameter key, or the label of a ``keys`` axis."""
    targets: tuple[tuple, ...]
    """Parameter paths it sets, each a tuple of table keys (str) and list indices (int)."""
    form: str
    """"values", "linspace", "geomspace" (grid) or "uniform", "normal", "loguniform" (random)."""
    values: tuple = ()
    """Grid values (empty for a random axis)."""
    params: tuple = ()
    """Random axis parameters: (low, high) or (mean, sd)."""
    relative: bool = False
    """Values are factors of the base value."""

    @property
    def random(self) -> bool:
        return self.form in RANDOM_FORMS

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n draws [the parameter's unit, or factors when relative], shape (n,)."""
        a, b = self.params
        if self.form == "uniform":
            return rng.uniform(a, b, n)
        if self.form == "normal":
            return rng.normal(a, b, n)
        return np.exp(rng.uniform(math.log(a), math.log(b), n))

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "targets": [key_text(t) for t in self.targets],
            "form": self.form,
            "values": list(self.values),
            "params": list(self.params),
            "relative": self.relative,
        }


@dataclass(frozen=True)
class Point:
    """One configuration of the sweep."""

    index: int
    values: dict
    """{axis name: value}."""
    seed: int
    config: SimulationConfig = field(repr=False)


@dataclass(frozen=True)
class SweepPlan:
    """A parsed, checked sweep: its definition and every point."""

    task: str
    samples: int
    seed: int
    seeds: str
    axes: tuple[Axis, ...]
    base: SimulationConfig = field(repr=False)
    """The base config with the overrides applied."""
    points: tuple[Point, ...] = field(repr=False)
    objective: str | None = None
    goal: str = "min"
    criterion: str | None = None
    source: str = ""
    """The sweep file's path (informative)."""

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.random)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.grid_axes)

    def to_dict(self) -> dict:
        """Plain data (JSON-ready) that :meth:`from_dict` reads back exactly, the points' values
        and seeds included: what ``--resume`` runs from."""
        return {
            "version": 1,
            "source": self.source,
            "task": self.task,
            "samples": self.samples,
            "seed": self.seed,
            "seeds": self.seeds,
            "objective": self.objective,
            "goal": self.goal,
            "criterion": self.criterion,
            "axes": [a.to_dict() for a in self.axes],
            "base": self.base.to_dict(),
            "points": [{"point": p.index, "seed": p.seed, "values": p.values} for p in self.points],
        }

    @classmethod
    def from_dict(cls, data: dict) -> SweepPlan:
        """The plan :meth:`to_dict` wrote (the configs rebuilt from the base and the values)."""
        try:
            base = SimulationConfig.from_mapping(data["base"])
            axes = tuple(
                Axis(
                    a["name"],
                    tuple(parse_key(t) for t in a["targets"]),
                    a["form"],
                    tuple(a["values"]),
                    tuple(a["params"]),
                    a["relative"],
                )
                for a in data["axes"]
            )
            base_tree = base.to_dict()
            points = tuple(
                Point(p["point"], p["values"], p["seed"], _point_config(base_tree, axes, p["values"], p["seed"]))
                for p in data["points"]
            )
            return cls(
                data["task"],
                data["samples"],
                data["seed"],
                data["seeds"],
                axes,
                base,
                points,
                data["objective"],
                data["goal"],
                data["criterion"],
                data["source"],
            )
        except (KeyError, TypeError, IndexError, ValueError, AttributeError) as exc:
            raise ConfigError(f"unreadable sweep plan: {type(exc).__name__} {short_repr(str(exc))}") from None


def load_sweep(path: str | Path) -> SweepPlan:
    """Parse and check a sweep file (see the module docstring).

    Raises:
        ConfigError: unreadable file (not a regular file, too large, not UTF-8, nested too
            deeply), unknown key, impossible range, zero points or more than :data:`MAX_POINTS`,
            or a point whose configuration is invalid (the message names the point and its values).
    """
    path = Path(path)
    data = load_tree(path, "sweep file", fmt="toml", error=ConfigError)
    return parse_sweep(data, path.parent, source=str(path))


def parse_sweep(data: dict, folder: str | Path = ".", source: str = "") -> SweepPlan:
    """:func:`load_sweep` on already-parsed TOML; ``folder`` resolves ``base``."""
    spec = validate(SweepFile, data, source or None)
    sweep = spec.sweep
    task, samples, seed, seeds, goal = sweep.task, sweep.samples, sweep.seed, sweep.seeds, sweep.goal

    base = SimulationConfig()
    if sweep.base is not None:
        base = load_config(Path(folder) / sweep.base)
    try:
        base = base.replace(spec.overrides)
    except ConfigError as exc:
        raise ConfigError(f"overrides: {exc}", exc.key) from None
    base_tree = base.to_dict()

    axes = tuple(_parse_axis(name, table, base_tree) for name, table in spec.axes.items())
    for axis in axes:
        if ("seed",) in axis.targets:
            raise ConfigError("axes: the seed is set per point by the sweep ([sweep] seed and seeds)", "seed")
        if axis.name in _RESERVED or axis.name.startswith(("open_loop.", "closed_loop.")):
            raise ConfigError(f"axes: {axis.name!r} is the name of a result column", axis.name)
    names = [t for a in axes for t in a.targets]
    if len(set(names)) != len(names):
        raise ConfigError("axes: a parameter is set by two axes", "axes")

    grid = [a for a in axes if not a.random]
    randoms = [a for a in axes if a.random]
    n_cells = math.prod(len(a.values) for a in grid)
    if n_cells * samples == 0:
        raise ConfigError(f"the sweep has zero points ({n_cells} grid cells x {samples} samples)", "sweep.samples")

    draws_seq, points_seq = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(draws_seq)
    draws = {a.name: a.draw(rng, samples).tolist() for a in randoms}
    point_seeds = [int(s.generate_state(1)[0]) for s in points_seq.spawn(n_cells * samples)]
    points = []
    for cell, grid_values in enumerate(itertools.product(*(a.values for a in grid))):
        for s in range(samples):
            index = cell * samples + s
            values = {a.name: v for a, v in zip(grid, grid_values)}
            values |= {a.name: draws[a.name][s] for a in randoms}
            values = {a.name: values[a.name] for a in axes}  # file order
            point_seed = point_seeds[index] if seeds == "spawn" else base.seed
            points.append(Point(index, values, point_seed, _point_config(base_tree, axes, values, point_seed)))
    return SweepPlan(
        task,
        samples,
        seed,
        seeds,
        axes,
        base,
        tuple(points),
        sweep.objective,
        goal,
        sweep.criterion,
        source,
    )


def _parse_axis(name: str, table: AxisTable, base_tree: dict) -> Axis:
    """One checked axis: its targets looked up in the base config, its grid values or its
    random parameters (the table's own ranges are :class:`AxisTable`'s)."""
    where = f"axes.{name!r}" if not KEY.fullmatch(str(name)) else f"axes.{name}"
    keys = list(table.keys) if table.keys is not None else [name]
    targets = tuple(parse_key(k) for k in keys)
    leaves = [lookup(base_tree, t, k) for t, k in zip(targets, keys)]
    form = table.form
    arg = getattr(table, form)
    values: tuple = ()
    params: tuple = ()
    if form == "values":
        values = tuple(arg)
    elif form in ("linspace", "geomspace"):
        values = tuple((np.linspace if form == "linspace" else np.geomspace)(*arg).tolist())
    else:
        params = tuple(arg)
        for leaf, key in zip(leaves, keys):
            numeric = isinstance(leaf, (int, float)) and not isinstance(leaf, bool)
            if not (numeric or (table.relative and isinstance(leaf, list))):
                raise ConfigError(f"{where}: {key} is not a number, so it cannot be drawn at random", name)
    if form in GRID_FORMS and not values:
        raise ConfigError(f"{where}: no values (the sweep would have zero points)", name)
    if table.relative:
        for leaf, key in zip(leaves, keys):
            if not isinstance(leaf, (int, float, list)) or isinstance(leaf, bool):
                raise ConfigError(f"{where}: {key} is not numeric, so it cannot be relative", name)
    return Axis(str(name), targets, form, values, params, table.relative)


def _point_config(base_tree: dict, axes, values: dict, seed: int) -> SimulationConfig:
    """The configuration of one point: the base with each axis' value set (and the seed)."""
    tree = copy.deepcopy(base_tree)
    for axis in axes:
        value = values[axis.name]
        for path in axis.targets:
            node = tree
            for part in path[:-1]:
                node = node[part]
            if axis.relative:
                current = node[path[-1]]
                value_here = (
                    [float(value) * x for x in current] if isinstance(current, list) else float(value) * current
                )
            else:
                value_here = value
            node[path[-1]] = value_here
    tree["seed"] = seed
    try:
        return SimulationConfig.from_mapping(tree)
    except ConfigError as exc:
        shown = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        raise ConfigError(f"point with {shown}: {exc}", exc.key) from None
