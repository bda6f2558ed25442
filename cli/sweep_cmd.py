"""``haptic sweep``: design sweeps and robustness studies, locally (loky) or on a Dask cluster."""

from __future__ import annotations

import dataclasses
import sys

import click

from haptic_pin.exceptions import SweepError

from ._common import to_json
from ._output import result_folder

_FILES = ("summary.json", "heatmap.png", "draws.png")
"""The files a sweep writes at its end (beside its dataset results/ and its plan sweep.json)."""


class _Progress:
    """A progress bar on stderr (points done / failed / ETA), only on a terminal."""

    def __init__(self):
        self.bar = None
        self.failed = 0

    def start(self, store, n, backend):
        if n and sys.stderr.isatty():
            self.bar = click.progressbar(
                length=n,
                label=f"{n} points on {backend}",
                file=sys.stderr,
                show_eta=True,
                show_pos=True,
                item_show_func=lambda _: f"{self.failed} failed" if self.failed else None,
            )
            self.bar.__enter__()

    def update(self, row):
        self.failed += row["status"] != "ok"
        if self.bar is not None:
            self.bar.update(1, row)

    def close(self):
        if self.bar is not None:
            self.bar.__exit__(None, None, None)


@click.command()
@click.argument("sweep_file", required=False, type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(), metavar="DIRECTORY", help="Result folder (default: new, timestamped).")
@click.option("--force", is_flag=True, help="Write into a non-empty --out folder (its previous results are replaced).")
@click.option(
    "--resume",
    type=click.Path(file_okay=False, exists=True),
    help="Run only the points missing from this sweep folder (a killed or interrupted sweep).",
)
@click.option("--workers", type=int, help="Local loky worker processes.  [default: the number of CPUs]")
@click.option("--scheduler", help="Run on an existing Dask cluster: its scheduler's address, tcp://HOST:PORT.")
@click.option("--dask-local", type=int, help="Start a Dask LocalCluster of N worker processes here and run on it.")
@click.option(
    "--lost-timeout",
    type=click.FloatRange(1.0, 86400.0),
    default=None,
    help="A Dask cluster with no worker for this long [s] stops the sweep with an error (the points done are "
    "kept for --resume).  [default: 300: a nanny restarting a dead worker on a loaded machine takes tens of s]",
)
@click.option(
    "--criterion",
    help='Report the fraction of points meeting it, e.g. "closed_loop.fy.rms < 0.05 and stable" '
    "(column names, numbers, < <= > >= == !=, and/or/not, + - * /, abs()).",
)
@click.option("--objective", help="Column to rank the points by.  [default: closed_loop.fy.rms]")
@click.option("--goal", type=click.Choice(["min", "max"]), help="Rank by lowest or highest objective.  [default: min]")
@click.option("--top", type=click.IntRange(1), default=5, show_default=True, help="Best points to list.")
@click.option("--no-plots", is_flag=True, help="Write no figures.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout (nothing else there).")
def sweep(
    sweep_file,
    out,
    force,
    resume,
    workers,
    scheduler,
    dask_local,
    lost_timeout,
    criterion,
    objective,
    goal,
    top,
    no_plots,
    as_json,
):
    """Run a design sweep or robustness study described by SWEEP_FILE (TOML).

    \b
    [sweep]                  task = "simulate" | "stability" | "both", base = "config.toml",
                             samples = N (draws of the random axes), seed = 0
    [overrides.<section>]    config values, as in a simulate config file
    [axes]                   "controller.kp" = [0.3, 0.5]              grid values
                             "controller.ki" = { geomspace = [50, 400, 4] }   or linspace
                             "device.mass_scale" = { uniform = [0.8, 1.2] }   or normal, loguniform
                             "environment.stiffness[0]" = [331, 2483]   a list element

    In an axis table, relative = true makes the values factors of the base value, and keys =
    ["hand.stiffness", "hand.damping"] lets one axis set several parameters. The points are the
    grid's product times the random draws; each gets its own seed. Rows go
    to the Parquet dataset OUT/results as points finish: a killed sweep loses only the points in
    flight, and --resume OUT runs the rest. Prints the best points, the worst case and the
    fraction meeting --criterion; writes summary.json and figures (heat map of a 2-axis grid
    with the stability boundary, scatter and histogram of random draws).
    """
    # the library (pyarrow, dask, joblib) is imported when the command runs, not for haptic --help
    from haptic_pin.resultdir import ResultFolder
    from haptic_pin.sweep import Criterion, ResultStore, load_sweep, result_schema, run_sweep, summarise
    from haptic_pin.sweep.engine import check_engine
    from haptic_pin.sweep.plots import write_figures
    from haptic_pin.sweep.store import PLAN_FILE, RESULTS
    from haptic_pin.sweep.summary import objective_values

    if resume and (out or force):
        raise click.UsageError("--resume runs into its own folder: give no --out/--force with it")
    if not resume and not sweep_file:
        raise click.UsageError("give a SWEEP_FILE (or --resume DIR)")
    check_engine(workers, scheduler, dask_local)  # (before any folder is opened)
    plan = load_sweep(sweep_file) if sweep_file else None
    if plan is not None:  # the run's own ranking and criterion go into its plan (sweep.json): --resume keeps them
        chosen = {"criterion": criterion, "objective": objective, "goal": goal}
        plan = dataclasses.replace(plan, **{key: value for key, value in chosen.items() if value is not None})
    checked = ResultStore.read_plan(resume)[0] if resume else plan  # (a resumed run: its own plan's choices)
    schema = result_schema(checked)
    criterion = criterion if criterion is not None else checked.criterion
    if criterion:
        Criterion(criterion, schema)  # a bad criterion fails now, before anything runs
    if objective is not None:
        objective_values(schema.empty_table(), objective, goal or "min")
    # the folder is checked before anything runs (a non-empty one needs --force and a manifest of
    # an earlier run); the dataset (results/, sweep.json) is written into it as points finish
    # (listed in its manifest from the start), the summary and figures are staged and moved in at
    # the end (haptic_pin.resultdir: one run per folder, nothing of the user's removed)
    if resume:
        staged = ResultFolder(resume, True, _FILES).open()
    else:
        staged = result_folder(out, force, "sweep", (*_FILES, PLAN_FILE, RESULTS))
    folder = staged.path
    progress = _Progress()
    try:
        run = run_sweep(
            plan,
            staged,
            resume=bool(resume),
            workers=workers,
            scheduler=scheduler,
            dask_local=dask_local,
            progress=progress.update,
            on_start=progress.start,
            **({} if lost_timeout is None else {"lost_timeout": lost_timeout}),
        )
    except KeyboardInterrupt:
        staged.discard()
        if (folder / RESULTS).is_dir():
            msg = f"interrupted; the points done are in {folder}/{RESULTS}: haptic sweep --resume {folder}"
        else:
            msg = "interrupted before any point was done; nothing was written"
        raise click.ClickException(msg) from None
    except SweepError as exc:
        staged.discard()
        kept = f"; the points done are in {folder}/{RESULTS}: haptic sweep --resume {folder}"
        raise SweepError(str(exc) + (kept if (folder / RESULTS).is_dir() else ""), exc.point) from None
    except BaseException:
        staged.discard()
        raise
    finally:
        progress.close()
    summary = summarise(run.table, run.plan, objective, goal, criterion, top)
    summary["run"] = {
        "folder": str(folder),
        "backend": run.backend,
        "ran": run.stats.ran,
        "skipped": run.skipped,
        "retried": run.stats.retried,
        "wall_time": run.stats.wall_time,
    }
    with staged.writing() as stage:
        figures = []
        if not no_plots:
            met = Criterion(criterion, run.table.schema).evaluate(run.table) if criterion else None
            column, direction = summary["objective"]["column"], summary["objective"]["goal"]
            figures = write_figures(run.table, run.plan, column, direction, stage, met)
        summary["figures"] = [p.name for p in figures]
        text = to_json(summary)
        (stage / "summary.json").write_text(text + "\n")
    if as_json:
        click.echo(text)
        return
    _report(run, summary, folder)


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if value is None:
        return "-"
    return str(value)


def _rows(entries: list[dict], columns: list[str]) -> None:
    widths = [max(len(c), *(len(_fmt(e.get(c))) for e in entries)) for c in columns]
    click.echo("  " + "  ".join(c.rjust(w) for c, w in zip(columns, widths)))
    for e in entries:
        click.echo("  " + "  ".join(_fmt(e.get(c)).rjust(w) for c, w in zip(columns, widths)))


def _report(run, summary, folder) -> None:
    plan = run.plan
    grid = " x ".join(str(len(a.values)) for a in plan.grid_axes) or "no grid"
    randoms = len(plan.random_axes)
    draws = f"{plan.samples} draw{'s' * (plan.samples > 1)}" + (f" of {randoms} random axes" if randoms else "")
    click.echo(
        f"sweep {plan.source or folder}: {summary['points']} points "
        f"({plan.task}; grid {grid}, {draws}), seed {plan.seed}"
    )
    stats = run.stats
    if stats.ran == 0:
        done = f"{summary['ok']} ok, {summary['failed']} failed"
        click.echo(f"nothing to run: the {run.skipped} points are done ({done})")
    else:
        resumed = f" ({run.skipped} already done)" if run.skipped else ""
        retried = f", {stats.retried} retried after a worker died" if stats.retried else ""
        click.echo(
            f"ran {stats.ran} points{resumed} on {run.backend} in {stats.wall_time:.1f} s: "
            f"{summary['ok']} ok, {summary['failed']} failed{retried}"
        )
    column, goal = summary["objective"]["column"], summary["objective"]["goal"]
    axes = [a.name for a in plan.axes]
    extra = [c for c in ("stable", "meets_criterion") if any(c in e for e in summary["best"])]
    if summary["best"]:
        click.echo(f"best points by {column} ({'lowest' if goal == 'min' else 'highest'} first):")
        _rows(summary["best"], ["point", *axes, column, *extra])
    if summary["worst"] is not None:
        w = summary["worst"]
        where = ", ".join(f"{a} = {_fmt(w[a])}" for a in axes)
        status = f" [{w['status']}]" if "status" in w else ""
        if "stable" in w and w["stable"] is not None:
            status += ", stable" if w["stable"] else ", unstable"
        click.echo(f"worst case: point {w['point']} ({where}): {column} = {_fmt(w[column])}{status}")
    if "cells" in summary:
        cells = summary["cells"]
        click.echo(
            f"grid cells by their worst case over {plan.samples} draws (best {len(cells['best'])} of {cells['count']}):"
        )
        _rows(
            cells["best"],
            [a.name for a in plan.grid_axes]
            + ["worst", "median"]
            + (["met_fraction"] if "met_fraction" in cells["best"][0] else []),
        )
    if "criterion" in summary:
        c = summary["criterion"]
        fraction = "" if c["fraction"] is None else f" ({100 * c['fraction']:.1f} %)"
        click.echo(f'criterion "{c["expression"]}": met by {c["met"]} of {c["of"]} points{fraction}')
    for failure in summary["failures"][:3]:
        click.echo(f"failed: point {failure['point']}: {failure['status']}")
    click.echo(
        f"results: {folder}/results ({summary['done']} rows), summary.json"
        + "".join(f", {f}" for f in summary["figures"])
    )
