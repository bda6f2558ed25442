"""Cost of ``haptic sweep`` on this machine (a table, not a test).

    python benchmarks/bench_sweep.py [--quick] [--stability-only] [--stability-points N]

Targets (issue 13, 2-core machine): overhead per point <= 50 ms beyond the simulation itself
(1-point tasks, local backend); two local workers run a 40-point coupled study >= 1.7x faster
than one; 1000 stability points <= 30 s.

What is timed:

* overhead: a sweep of N replay points (0.6 s sessions, closed loop) on one warm loky worker;
  overhead per point = (the sweep's wall time - the sum of the points' own time in the worker)
  / N: submitting, pickling the config and the row, writing the part file (flushed to disk),
  bookkeeping. The cold start (a fresh worker importing haptic_pin, the first simulate) is
  printed apart.
* speed-up: a 40-point coupled study (0.6 s sessions, closed loop: short sessions, so the
  per-point overhead weighs more than it would in a real 5-10 s study) on 1 then 2 warm workers,
  alternated three times, the best of each kept.
* stability: points of the "stability" task (issue 11's predictive analysis,
  ``config_stability``): the cost of one point with the analysis' fast numerics and with the
  former ones (``fast=False``), alternated in this process and in a warm loky worker (one BLAS
  thread, as the sweep's workers), median per point (wall and CPU time); then the whole sweep
  of ``--stability-points`` points (default 1000; 100 with --quick, extrapolated to 1000) on 2
  workers.

The machine is shared: the load average is printed with the table, and a loaded machine lowers
the speed-up (two workers cannot get two free cores).
"""

from __future__ import annotations

import os
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

from haptic_pin.sweep import load_sweep, run_sweep

SHORT = """
[overrides]
control = "closed"
mode = "{mode}"
steady_start = 0.3
[overrides.session]
duration = 0.6
"""


def _plan(folder: Path, name: str, n: int, mode: str = "replay", task: str = "simulate"):
    path = folder / f"{name}.toml"
    text = f'[sweep]\ntask = "{task}"\nsamples = {n}\n' + SHORT.format(mode=mode)
    text += '[axes]\n"device.mass_scale" = { uniform = [0.9, 1.1] }\n'
    path.write_text(textwrap.dedent(text))
    return load_sweep(path)


def _run(plan, folder: Path, workers: int):
    started = time.perf_counter()
    run = run_sweep(plan, folder, workers=workers)
    wall = time.perf_counter() - started
    inside = sum(run.table.column("wall_time").to_pylist())
    assert run.stats.failed == 0, run.table.column("status").to_pylist()
    return wall, inside


def _point_costs(configs, repeats: int = 1) -> dict:
    """{fast: (median wall [s], median CPU [s])} of ``config_stability`` over ``configs``, the
    fast and the former numerics alternated point by point, called as a sweep's point calls it
    (:func:`haptic_pin.sweep.tasks.stability_metrics`)."""
    from haptic_pin.stability import config_stability
    from haptic_pin.sweep.tasks import _mechanism

    times = {True: ([], []), False: ([], [])}
    config_stability(configs[0], _mechanism())  # (warm: first-call imports and caches)
    for _ in range(repeats):
        for config in configs:
            for fast in (True, False):
                wall, cpu = time.perf_counter(), time.process_time()
                config_stability(config, _mechanism(), fast=fast)
                times[fast][0].append(time.perf_counter() - wall)
                times[fast][1].append(time.process_time() - cpu)
    return {fast: (float(np.median(w)), float(np.median(c))) for fast, (w, c) in times.items()}


def _stability_rows(work: Path, n_points: int, n_cost: int) -> list:
    from joblib.externals.loky import get_reusable_executor

    from haptic_pin.sweep.engine import _SINGLE_THREAD
    from haptic_pin.sweep.tasks import warm_up

    rows = []
    try:
        plan = _plan(work, "stab", n_points, task="stability")
    except Exception as exc:  # the stability task needs issue 11's analysis
        return [("stability points", "n/a", str(exc))]
    configs = [p.config for p in plan.points[:n_cost]]
    here = _point_costs(configs, repeats=2)
    executor = get_reusable_executor(max_workers=1, env=_SINGLE_THREAD, initializer=warm_up)
    there = executor.submit(_point_costs, configs, 2).result()
    for where, cost in (("this process", here), ("a warm worker (1 BLAS thread)", there)):
        for fast, label in ((False, "former numerics"), (True, "fast numerics")):
            wall, cpu = cost[fast]
            rows.append((f"stability point in {where}, {label}", f"{1e3 * wall:.1f} ms",
                         f"CPU {1e3 * cpu:.1f} ms; median of {2 * len(configs)}"))
        rows.append(("  fast / former", f"{cost[True][0] / cost[False][0]:.2f}", ""))
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    wall, inside = _run(plan, work / "stab", 2)
    per_point = f"{1e3 * inside / n_points:.0f} ms a point in the worker; load before {load}"
    rows.append((f"{n_points} stability points, 2 workers", f"{wall:.1f} s", per_point))
    if n_points != 1000:
        rows.append(("  extrapolated to 1000 points", f"{1000 * wall / n_points:.0f} s", "target <= 30 s"))
    else:
        rows.append(("  target", "<= 30 s", "met" if wall <= 30.0 else "NOT met (on this load)"))
    # (not a measurement: what the sweep would take with two free cores, from the CPU time of a
    # point in a worker above and the sweep's own overhead per point measured at the top)
    rows.append(("  projected on 2 free cores: 1000 x worker CPU per point / 2", f"{500 * there[True][1]:.0f} s",
                 "plus the sweep's overhead per point / 2"))
    return rows


def main(quick: bool = False, stability_only: bool = False, stability_points: int | None = None) -> None:
    work = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    n_over, n_coupled, n_stab = (10, 12, 100) if quick else (30, 40, 1000)
    n_stab = stability_points or n_stab
    repeats = 1 if quick else 3
    rows = []
    if stability_only:
        rows += _stability_rows(work, n_stab, 10 if quick else 20)
        _print(rows)
        return

    cold_plan = _plan(work, "cold", 1)
    wall, inside = _run(cold_plan, work / "cold", 1)
    rows.append(("cold start: 1 point on a fresh worker", f"{wall:.2f} s", f"point itself {inside:.2f} s"))

    plan = _plan(work, "overhead", n_over)
    wall, inside = _run(plan, work / "overhead", 1)
    per = (wall - inside) / n_over
    rows.append(
        (f"overhead per point ({n_over} replay points, 1 warm worker)", f"{1e3 * per:.1f} ms", "target <= 50 ms")
    )
    rows.append(("  mean point time in the worker", f"{1e3 * inside / n_over:.0f} ms", ""))

    plan = _plan(work, "coupled", n_coupled, mode="coupled")
    results = {1: [], 2: []}  # (wall, time in the workers), alternated: the load drifts
    for rep in range(repeats):
        for workers in (1, 2):
            _run(_plan(work, f"warm{workers}", 2 * workers, mode="coupled"), work / f"w{workers}-{rep}", workers)
            results[workers].append(_run(plan, work / f"c{workers}-{rep}", workers))
    (one, inside_one), (two, inside_two) = (min(results[w]) for w in (1, 2))
    per_one, per_two = (f"{1e3 * x / n_coupled:.0f} ms a point in the worker" for x in (inside_one, inside_two))
    best = f"best of {repeats}, "
    rows.append((f"{n_coupled}-point coupled study (0.6 s sessions), 1 worker", f"{one:.1f} s", best + per_one))
    rows.append((f"{n_coupled}-point coupled study (0.6 s sessions), 2 workers", f"{two:.1f} s", best + per_two))
    rows.append(("  speed-up 1 -> 2 workers", f"{one / two:.2f}x", "target >= 1.7x"))
    # a point slower with 2 workers than with 1 is the machine's other load taking the 2nd core
    ideal = 2 * inside_one / inside_two
    rows.append(("  ideal on this load (2 x 1-worker point time / 2-worker point time)", f"{ideal:.2f}x", ""))

    rows += _stability_rows(work, n_stab, 10 if quick else 20)
    _print(rows)


def _print(rows) -> None:
    width = max(len(r[0]) for r in rows)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"haptic sweep on {os.cpu_count()} CPUs (load average {load}); loky backend")
    print(f"{'':{width}}  {'value':>10}  note")
    for name, value, note in rows:
        print(f"{name:{width}}  {value:>10}  {note}")


if __name__ == "__main__":
    points = None
    if "--stability-points" in sys.argv:
        points = int(sys.argv[sys.argv.index("--stability-points") + 1])
    main(quick="--quick" in sys.argv, stability_only="--stability-only" in sys.argv, stability_points=points)
