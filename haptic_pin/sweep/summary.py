"""What a sweep found: the best points, the worst case, the fraction meeting a criterion (plain data).

The objective is a column ranked by its value (``goal`` "min" or "max"); default: the closed
loop's RMS force error on fy (``closed_loop.fy.rms``, else the open loop's), or the spectral
radius for a stability-only sweep. A missing value ranks last: a failed point, a NaN metric of a
diverged run; except a null ``k_max_sampled`` on an ok row, which means stable to the top of the
range and counts as +inf.

With grid axes and several draws per grid cell (random axes, or ``samples > 1``), each cell is
also summarised over its draws (the tolerance band): worst and median objective and the fraction
of its draws meeting the criterion. Cells are ranked by their worst case: the robust choice.
"""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa

from ..exceptions import ConfigError
from .criterion import Criterion
from .spec import SweepPlan

__all__ = ["default_objective", "grid_map", "objective_values", "stable_fraction", "summarise"]


def default_objective(plan: SweepPlan, schema: pa.Schema) -> tuple[str, str]:
    """(column, goal) the summary ranks by (see the module docstring)."""
    if plan.objective:
        return plan.objective, plan.goal
    for column in ("closed_loop.fy.rms", "open_loop.fy.rms"):
        if column in schema.names:
            return column, "min"
    for column in [*(n for n in schema.names if n.endswith(".fy.rms")), "spectral_radius"]:  # another law
        if column in schema.names:
            return column, "min"
    raise ConfigError("no objective column to rank by", "objective")  # pragma: no cover


def objective_values(table: pa.Table, column: str, goal: str) -> np.ndarray:
    """The objective as a cost to minimise, NaN-free: missing values +inf, shape (rows,)."""
    if column not in table.schema.names:
        raise ConfigError(f"objective {column!r} is not a column of the results", "objective")
    col = table.column(column)
    if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
        raise ConfigError(f"objective {column!r} is not numeric", "objective")
    values = np.asarray(col.cast(pa.float64()).fill_null(np.nan).to_numpy(zero_copy_only=False), dtype=float)
    ok = np.asarray(table.column("status").to_numpy(zero_copy_only=False) == "ok", dtype=bool)
    if column == "k_max_sampled":
        values = np.where(np.isnan(values) & ok, np.inf, values)
    cost = values if goal == "min" else -values
    return np.where(ok & ~np.isnan(cost), cost, np.inf)


def _plain(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summarise(
    table: pa.Table,
    plan: SweepPlan,
    objective: str | None = None,
    goal: str | None = None,
    criterion: str | None = None,
    top: int = 5,
) -> dict:
    """The summary of a sweep's results (JSON-ready; see the module docstring).

    Args:
        table: the results (:meth:`ResultStore.read`).
        plan: the sweep.
        objective, goal: override the plan's (or the default) ranking column and direction.
        criterion: an expression (:class:`~haptic_pin.sweep.criterion.Criterion`), or None for the
            plan's.
        top: how many best points (and cells) to list.

    Raises:
        ConfigError: an unknown objective column or a bad criterion.
    """
    column, default_goal = default_objective(plan, table.schema) if objective is None else (objective, plan.goal)
    goal = goal or default_goal
    if goal not in ("min", "max"):
        raise ConfigError(f"goal must be 'min' or 'max', got {goal!r}", "goal")
    criterion = criterion if criterion is not None else plan.criterion
    check = Criterion(criterion, table.schema) if criterion else None
    cost = objective_values(table, column, goal)
    status = table.column("status").to_pylist()
    points = table.column("point").to_pylist()
    met = check.evaluate(table) if check else None
    names = [a.name for a in plan.axes]
    shown = names + [c for c in ("stable",) if c in table.schema.names and c != column]
    columns = {c: table.column(c).to_pylist() for c in [*shown, column]}

    def describe(k: int) -> dict:
        out = {"point": points[k], **{c: columns[c][k] for c in shown}, column: _plain(columns[column][k])}
        if met is not None:
            out["meets_criterion"] = bool(met[k])
        if status[k] != "ok":
            out["status"] = status[k]
        return out

    order = np.argsort(cost, kind="stable")
    finite = [k for k in order if cost[k] < np.inf]  # -inf: a null k_max_sampled maximised
    n_ok = sum(s == "ok" for s in status)
    summary = {
        "points": len(plan.points),
        "done": table.num_rows,
        "ok": n_ok,
        "failed": table.num_rows - n_ok,
        "missing": len(plan.points) - table.num_rows,
        "failures": [{"point": points[k], "status": status[k]} for k in range(table.num_rows) if status[k] != "ok"][
            :10
        ],
        "objective": {"column": column, "goal": goal},
        "best": [describe(k) for k in finite[:top]],
        "worst": describe(int(order[-1])) if table.num_rows else None,
    }
    if check is not None:
        summary["criterion"] = {
            "expression": criterion,
            "met": int(met.sum()),
            "of": table.num_rows,
            "fraction": float(met.mean()) if table.num_rows else None,
        }
    grid = plan.grid_axes
    if grid and plan.samples > 1 and table.num_rows:
        cells = {}
        for k, p in enumerate(points):
            cells.setdefault(p // plan.samples, []).append(k)
        rows = []
        for cell, ks in cells.items():
            first = ks[0]
            entry = {a.name: columns[a.name][first] for a in grid}
            costs = cost[ks]
            sign = 1.0 if goal == "min" else -1.0
            entry |= {
                "draws": len(ks),
                "worst": _plain(float(sign * costs.max())),
                "median": _plain(float(sign * np.median(costs))),
            }
            if met is not None:
                entry["met_fraction"] = float(met[ks].mean())
            rows.append((costs.max(), cell, entry))
        rows.sort(key=lambda r: (r[0], r[1]))
        summary["cells"] = {"count": len(rows), "best": [r[2] for r in rows[:top]], "worst": rows[-1][2]}
    return summary


def stable_fraction(table: pa.Table) -> np.ndarray | None:
    """Per row 1.0 stable, 0.0 not, NaN unknown (a failed point), shape (rows,): the ``stable``
    column (the predictive analysis) or, without it, whether the simulation did not diverge
    (``<loop>.diverged_at`` null); None when the table says nothing about stability."""
    ok = np.asarray(table.column("status").to_numpy(zero_copy_only=False) == "ok")
    if "stable" in table.schema.names:
        stable = table.column("stable").to_pylist()
        return np.array([np.nan if (s is None or not o) else float(s) for s, o in zip(stable, ok)])
    for loop in ("closed_loop", "open_loop"):
        name = f"{loop}.diverged_at"
        if name in table.schema.names and table.column(name).null_count < table.num_rows:
            diverged = table.column(name).to_pylist()
            return np.array([np.nan if not o else float(d is None) for d, o in zip(diverged, ok)])
        if name in table.schema.names:
            return np.where(ok, 1.0, np.nan)
    return None


def grid_map(table: pa.Table, plan: SweepPlan, column: str, goal: str = "min") -> tuple[np.ndarray, np.ndarray]:
    """The last two grid axes as a map: per cell the worst objective over its draws and the
    fraction of its draws that are stable (see :func:`stable_fraction`).

    Returns:
        (worst, stable) of shape (len(second-to-last axis), len(last axis)), NaN where unknown
        (the other grid axes, if any, must have one value).
    """
    ax_x, ax_y = plan.grid_axes[-1], plan.grid_axes[-2]  # the last axis varies fastest: columns
    shape = (len(ax_y.values), len(ax_x.values))
    if int(np.prod(plan.grid_shape)) != shape[0] * shape[1]:
        raise ConfigError("a map needs exactly two grid axes with more than one value", "axes")
    cost = objective_values(table, column, goal)
    stable = stable_fraction(table)
    worst = np.full(shape, np.nan)
    frac = np.full(shape, np.nan)
    cells = np.asarray(table.column("point").to_numpy()) // plan.samples
    for cell in np.unique(cells):
        rows = cells == cell
        r, c = divmod(int(cell), shape[1])
        value = cost[rows].max()
        worst[r, c] = np.nan if not np.isfinite(value) else (value if goal == "min" else -value)
        if stable is not None and np.any(np.isfinite(stable[rows])):
            frac[r, c] = np.nanmean(stable[rows])
    return worst, frac
