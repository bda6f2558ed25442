"""The sweep file's declared schema (pydantic records through :mod:`haptic_pin.schema`):
``[sweep]`` (:class:`SweepTable`), ``[overrides]`` and ``[axes]`` (:class:`AxisTable` each), the
whole file :class:`SweepFile`, and its limits. What the entries mean: :mod:`haptic_pin.sweep.spec`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, Strict

from ..exceptions import ConfigError
from ..schema import Boolean, Name, Real, integer, record

__all__ = [
    "GRID_FORMS", "MAX_POINTS", "MAX_SEED", "RANDOM_FORMS", "AxisTable", "SweepFile", "SweepTable", "short_repr",
]


GRID_FORMS = ("values", "linspace", "geomspace")


RANDOM_FORMS = ("uniform", "normal", "loguniform")


MAX_POINTS = 100_000
"""Most points a sweep may have (grid cells x samples): refused before any is built. (Building
and checking a point's configuration takes ~1 ms: 10^5 points are ~2 min before the first runs,
and a plan of ~10 MB.)"""


MAX_SEED = 2**63 - 1
"""Largest seed (a sweep's, as every seed of the toolkit: an integer in [0, 2^63))."""


_Count = integer(ge=0, le=MAX_POINTS)


_Text = Annotated[str, Strict(), Field(max_length=10_000)]


@record
class SweepTable:
    """``[sweep]``: what each point runs, how many draws, the seeds, the ranking."""

    task: Literal["simulate", "stability", "both"] = "simulate"
    """"simulate" (replay or coupled, per the config), "stability" or "both"."""
    base: Name | None = None
    """A simulate config file, relative to the sweep file (None: the defaults)."""
    samples: _Count = 1
    """Draws of the random axes (with none: repetitions of each grid point, each its own seed)."""
    seed: integer(ge=0, le=MAX_SEED) = 0
    """The sweep's seed: the random axes' draws and every point's seed derive from it."""
    seeds: Literal["spawn", "fixed"] = "spawn"
    """"spawn": each point its own seed; "fixed": every point the base config's seed."""
    objective: Name | None = None
    """The result column the summary ranks by."""
    goal: Literal["min", "max"] = "min"
    """Whether the objective is minimised or maximised."""
    criterion: _Text | None = None
    """A condition on the result columns (``haptic_pin.sweep.criterion``; the CLI's
    ``--criterion`` overrides it)."""


def _axis_table(value: Any) -> Any:
    """A bare list of values is the grid axis ``{values = [...]}``."""
    return {"values": value} if isinstance(value, list) else value


@record
class AxisTable:
    """One entry of ``[axes]``: exactly one form of values, and how they apply."""

    values: tuple[Any, ...] | None = None
    """Grid values, set as they are (a bare list is this form)."""
    linspace: tuple[Real, Real, _Count] | None = None
    """[start, stop, n]: n evenly spaced grid values."""
    geomspace: tuple[Real, Real, _Count] | None = None
    """[start, stop, n]: n values evenly spaced on a log scale (start and stop of one sign)."""
    uniform: tuple[Real, Real] | None = None
    """[low, high]: random draws, uniform."""
    normal: tuple[Real, Real] | None = None
    """[mean, standard deviation]: random draws, normal."""
    loguniform: tuple[Real, Real] | None = None
    """[low, high], 0 < low: random draws, uniform in log."""
    relative: Boolean = False
    """The values are factors of the base value (a list parameter scaled element by element)."""
    keys: tuple[Name, ...] | None = None
    """Parameters the axis sets (the axis' name then a free label; default: its name)."""

    def __post_init__(self):
        forms = [f for f in (*GRID_FORMS, *RANDOM_FORMS) if getattr(self, f) is not None]
        if len(forms) != 1:
            raise ConfigError(
                "give exactly one of a list of values, values, linspace, geomspace, uniform, normal, loguniform"
            )
        (form,) = forms
        arg = getattr(self, form)
        if form == "geomspace" and not arg[0] * arg[1] > 0:
            raise ConfigError("needs start and stop of the same sign, non-zero", form)
        if form == "uniform" and not arg[0] < arg[1]:
            raise ConfigError(f"needs low < high, got [{arg[0]:g}, {arg[1]:g}]", form)
        if form == "loguniform" and not 0 < arg[0] < arg[1]:
            raise ConfigError(f"needs 0 < low < high, got [{arg[0]:g}, {arg[1]:g}]", form)
        if form == "normal" and not arg[1] > 0:
            raise ConfigError(f"needs a standard deviation > 0, got {arg[1]:g}", form)
        if self.keys is not None and not self.keys:
            raise ConfigError("must be a non-empty list of parameter names", "keys")
        if self.relative and self.values is not None:
            for i, v in enumerate(self.values):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(
                        f"must be a finite number (a relative factor), got {short_repr(v)}", f"values[{i}]"
                    )

    @property
    def form(self) -> str:
        return next(f for f in (*GRID_FORMS, *RANDOM_FORMS) if getattr(self, f) is not None)

    @property
    def length(self) -> int | None:
        """Grid values it contributes (None for a random axis)."""
        if self.values is not None:
            return len(self.values)
        if self.linspace is not None or self.geomspace is not None:
            return (self.linspace or self.geomspace)[2]
        return None


@record
class SweepFile:
    """A sweep file: ``[sweep]``, ``[overrides]`` (a config tree, checked as a simulate config)
    and ``[axes]`` (see the module docstring)."""

    sweep: SweepTable = dataclasses.field(default_factory=SweepTable)
    """What each point runs and how the points are drawn."""
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Config tables applied to the base, as in a simulate config."""
    axes: dict[str, Annotated[AxisTable, BeforeValidator(_axis_table)]] = dataclasses.field(default_factory=dict)
    """``"dotted.key" = [values]`` or ``= {form = ...}``, in the order the file gives them."""

    def __post_init__(self):
        cells = 1
        for name, axis in self.axes.items():
            if axis.length is not None:
                cells *= axis.length
            if cells * max(self.sweep.samples, 1) > MAX_POINTS:
                raise ConfigError(
                    f"the sweep has more than {MAX_POINTS} points (the limit) at axis {name!r}: "
                    f"{cells} grid cells x {self.sweep.samples} samples",
                    "axes",
                )


def short_repr(value) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= 40 else text[:37] + "..."
