"""Figures of a sweep's results (drawing only; the numbers come from the table and the summary).

- :func:`plot_heatmap`: a 2-axis grid, the objective per cell (worst case over the cell's draws)
  with the stability boundary: the 0.5 contour of the fraction of the cell's draws that are
  stable, and unstable cells crossed out (the numbers: :func:`~.summary.grid_map`).
- :func:`plot_draws`: random draws, the objective against each random axis (colour: meets the
  criterion or not) and its histogram.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from .summary import grid_map

__all__ = ["plot_draws", "plot_heatmap", "write_figures"]


def plot_heatmap(table: pa.Table, plan, column: str, goal: str = "min"):
    """The objective over a 2-axis grid (worst case over draws) and the stability boundary.

    Returns:
        a matplotlib Figure.
    """
    import matplotlib.pyplot as plt

    ax_x, ax_y = plan.grid_axes[-1], plan.grid_axes[-2]  # the last axis varies fastest: columns
    worst, frac = grid_map(table, plan, column, goal)
    shape = worst.shape
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    x = np.arange(shape[1])
    y = np.arange(shape[0])
    finite = worst[np.isfinite(worst)]
    norm = None  # a log colour scale when the objective spans decades
    if len(finite) and finite.min() > 0 and finite.max() > 20 * finite.min():
        from matplotlib.colors import LogNorm

        norm = LogNorm(finite.min(), finite.max())
    mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(worst), shading="nearest", cmap="viridis", norm=norm)
    label = column + (" (worst over draws)" if plan.samples > 1 else "")
    fig.colorbar(mesh, ax=ax, label=label)
    if np.any(np.isfinite(frac)):
        if shape[0] > 1 and shape[1] > 1 and np.nanmin(frac) < 0.5 < np.nanmax(frac):
            ax.contour(x, y, np.nan_to_num(frac, nan=0.0), levels=[0.5], colors="red", linewidths=2)
        rr, cc = np.nonzero(frac < 0.5)
        ax.plot(cc, rr, "x", color="red", markersize=10, label="unstable")
        if len(rr):
            ax.legend(loc="upper right", fontsize=8)
    ax.set_xticks(x, [f"{v:.4g}" if isinstance(v, float) else str(v) for v in ax_x.values], rotation=45)
    ax.set_yticks(y, [f"{v:.4g}" if isinstance(v, float) else str(v) for v in ax_y.values])
    ax.set_xlabel(ax_x.name)
    ax.set_ylabel(ax_y.name)
    ax.set_title("sweep: objective and stability boundary (red)")
    return fig


def plot_draws(table: pa.Table, plan, column: str, goal: str = "min", met: np.ndarray | None = None):
    """The objective against each random axis (scatter) and its histogram.

    Returns:
        a matplotlib Figure.
    """
    import matplotlib.pyplot as plt

    axes = plan.random_axes
    values = np.asarray(table.column(column).cast(pa.float64()).fill_null(np.nan).to_numpy(zero_copy_only=False))
    n = len(axes) + 1
    fig, subplots = plt.subplots(1, n, figsize=(3.2 * n, 3.2), constrained_layout=True, squeeze=False)
    colour = np.where(met, "tab:green", "tab:red") if met is not None else "tab:blue"
    for ax, axis in zip(subplots[0], axes):
        x = np.asarray(table.column(axis.name).to_numpy(zero_copy_only=False), dtype=float)
        ax.scatter(x, values, s=12, c=colour)
        ax.set_xlabel(axis.name + (" [x base]" if axis.relative else ""))
        ax.set_ylabel(column)
        if axis.form == "loguniform":
            ax.set_xscale("log")
    hist = subplots[0][-1]
    finite = values[np.isfinite(values)]
    if len(finite):
        hist.hist(finite, bins=min(30, max(5, len(finite) // 3)), color="tab:blue")
    hist.set_xlabel(column)
    hist.set_ylabel("points")
    if met is not None:
        fig.suptitle(f"green: meets the criterion ({met.mean():.0%} of the points)")
    return fig


def write_figures(table: pa.Table, plan, column: str, goal: str, folder, met: np.ndarray | None = None) -> list:
    """Draw the figures that apply to this sweep into ``folder``; returns the paths written."""
    import matplotlib.pyplot as plt

    written = []
    if table.num_rows == 0:
        return written
    grid = plan.grid_axes
    if len(grid) == 2 and all(len(a.values) > 1 for a in grid):
        path = folder / "heatmap.png"
        plot_heatmap(table, plan, column, goal).savefig(path, dpi=110)
        written.append(path)
    if plan.random_axes:
        path = folder / "draws.png"
        plot_draws(table, plan, column, goal, met).savefig(path, dpi=110)
        written.append(path)
    plt.close("all")
    return written
