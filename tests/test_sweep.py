"""``haptic sweep``: the sweep file, the points and seeds, the engines (loky, a real Dask cluster),
results that survive a SIGKILL, failures recorded, the criterion grammar, the CLI.

Reference for the values: each point's metrics equal a plain in-process
:func:`haptic_pin.simulation.simulate` of the point's configuration; every engine, worker count
and order must give exactly those rows.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import dask
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from haptic_pin import ConfigError
from haptic_pin.cli.main import main
from haptic_pin.simulation import SimulationConfig, simulate
from haptic_pin.sweep import Criterion, grid_map, load_sweep, parse_sweep, run_sweep, summarise
from haptic_pin.sweep.spec import SweepPlan
from haptic_pin.sweep.tasks import LOOP_METRICS, RENDERING_METRICS

# short replay sessions (the generated session needs > 0.5 s), the closed loop only: ~0.1 s a point
SHORT = """
[overrides]
control = "closed"
steady_start = 0.3
[overrides.session]
duration = 0.6
"""

STUDY = (
    """
[sweep]
samples = 3
seed = 7
"""
    + SHORT
    + """
[axes]
"controller.kp" = [0.3, 0.8]
"device.mass_scale" = { uniform = [0.8, 1.2] }
"""
)


def write(tmp_path, text, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def cli(*args):
    return CliRunner().invoke(main, ["sweep", *map(str, args)], catch_exceptions=False)


def rows(table):
    """Rows as dicts, by point, without the run-dependent columns."""
    out = {}
    for row in table.sort_by("point").to_pylist():
        out[row["point"]] = {k: v for k, v in row.items() if k not in ("wall_time", "attempts")}
    return out


def same(a, b):
    """Equal rows, NaN equal to NaN."""
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, float) and isinstance(y, float) and np.isnan(x) and np.isnan(y):
            continue
        assert x == y, (key, x, y)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("study")
    return write(folder, STUDY)


@pytest.fixture(scope="module")
def reference(study, tmp_path_factory):
    """The study run once, uninterrupted, on 2 loky workers."""
    return run_sweep(study, tmp_path_factory.mktemp("ref") / "out", workers=2)


# --- the sweep file ------------------------------------------------------------------------------


def test_grid_times_samples_and_point_order(tmp_path):
    path = write(
        tmp_path,
        """
        [sweep]
        samples = 4
        seed = 3
        [axes]
        "controller.kp" = [0.3, 0.5, 0.8]
        "controller.ki" = { geomspace = [50.0, 400.0, 4] }
        "device.mass_scale" = { uniform = [0.8, 1.2] }
        "environment.stiffness[0]" = { linspace = [331.0, 2483.0, 2] }
        "hand.stiffness[1]" = { loguniform = [100.0, 1000.0] }
        """,
    )
    plan = load_sweep(path)
    assert len(plan.points) == 3 * 4 * 2 * 4
    ki = [p.values["controller.ki"] for p in plan.points[::8][:4]]  # cells of 4 draws, stiffness fastest
    np.testing.assert_allclose(ki[:4], [50.0, 100.0, 200.0, 400.0])
    # point i is grid cell i // samples, draw i % samples; every cell sees the same draws
    for p in plan.points:
        cell, draw = divmod(p.index, 4)
        assert p.values["device.mass_scale"] == plan.points[draw].values["device.mass_scale"]
        assert p.values["environment.stiffness[0]"] == (331.0, 2483.0)[cell % 2]
        assert p.values["controller.kp"] == (0.3, 0.5, 0.8)[cell // 8]
    # the values land in each point's configuration, a list element at its index
    p = plan.points[13]
    assert p.config.controller.kp == p.values["controller.kp"]
    assert p.config.controller.ki == pytest.approx(p.values["controller.ki"])
    assert p.config.device.mass_scale == p.values["device.mass_scale"]
    assert p.config.environment.stiffness[0] == p.values["environment.stiffness[0]"]
    assert p.config.environment.stiffness[1:] == SimulationConfig().environment.stiffness[1:]
    assert p.config.hand.stiffness[1] == p.values["hand.stiffness[1]"]
    assert p.config.seed == p.seed
    draws = np.array([q.values["hand.stiffness[1]"] for q in plan.points[:4]])
    assert np.all((draws >= 100) & (draws <= 1000))


@pytest.mark.slow
def test_draws_follow_their_distributions():
    plan = parse_sweep(
        {
            "sweep": {"samples": 400, "seed": 1},
            "axes": {"device.mass_scale": {"normal": [1.0, 0.1]}, "controller.kp": {"uniform": [0.2, 0.6]}},
        }
    )
    mass = np.array([p.values["device.mass_scale"] for p in plan.points])
    kp = np.array([p.values["controller.kp"] for p in plan.points])
    assert abs(mass.mean() - 1.0) < 4 * 0.1 / np.sqrt(400) and 0.085 < mass.std() < 0.115
    assert kp.min() >= 0.2 and kp.max() <= 0.6 and abs(kp.mean() - 0.4) < 4 * 0.4 / np.sqrt(12 * 400)
    assert np.corrcoef(mass, kp)[0, 1] ** 2 < 0.03  # independent streams per axis


def test_seeds_are_spawned_per_point_and_fixed_on_request():
    sweep = {"sweep": {"samples": 3, "seed": 11}, "axes": {"controller.kp": [0.3, 0.5]}}
    plan = parse_sweep(sweep)
    children = np.random.SeedSequence(11).spawn(2)[1].spawn(6)
    assert [p.seed for p in plan.points] == [int(c.generate_state(1)[0]) for c in children]
    assert len({p.seed for p in plan.points}) == 6  # samples > 1 without random axes: replicates
    fixed = parse_sweep({"sweep": {"samples": 3, "seeds": "fixed"}, "overrides": {"seed": 4}, "axes": sweep["axes"]})
    assert {p.seed for p in fixed.points} == {4}


def test_relative_and_multi_key_axes():
    base = SimulationConfig()
    plan = parse_sweep(
        {
            "axes": {
                "device.coulomb_friction": {"values": [0.0, 2.0], "relative": True},
                "grip": {"values": [0.5], "relative": True, "keys": ["hand.stiffness", "hand.damping"]},
            }
        }
    )
    zero, double = plan.points
    assert zero.config.device.coulomb_friction == (0.0,) * 5
    np.testing.assert_allclose(double.config.device.coulomb_friction, 2 * np.array(base.device.coulomb_friction))
    np.testing.assert_allclose(zero.config.hand.stiffness, 0.5 * np.array(base.hand.stiffness))
    np.testing.assert_allclose(zero.config.hand.damping, 0.5 * np.array(base.hand.damping))
    assert zero.config.hand.mass == base.hand.mass


def test_base_file_and_overrides(tmp_path):
    write(tmp_path, "mode = 'coupled'\n[controller]\nkp = 0.9\n", name="base.toml")
    plan = load_sweep(write(tmp_path, "[sweep]\nbase = 'base.toml'\n[overrides.session]\nduration = 2.0\n"))
    (p,) = plan.points
    assert p.config.mode == "coupled" and p.config.controller.kp == 0.9 and p.config.session.duration == 2.0


BAD = {
    "unknown table": ("[sweeps]\nsamples = 2\n",
                      "sweeps is not a known parameter (known here: axes, overrides, sweep)"),
    "unknown sweep key": ("[sweep]\nsample = 2\n", "sweep.sample is not a known parameter"),
    "unknown axis": ('[axes]\n"device.mas_scale" = [1.0]\n', "unknown parameter 'device.mas_scale'"),
    "unknown section": ('[axes]\n"devices.mass_scale" = [1.0]\n', "unknown parameter 'devices.mass_scale'"),
    "unknown override": ("[overrides.session]\nduraton = 1.0\n", "overrides: session.duraton is not a known parameter"),
    "index out of range": ('[axes]\n"environment.stiffness[5]" = [1.0]\n', "out of range"),
    "index on a number": ('[axes]\n"controller.kp[0]" = [1.0]\n', "not a list"),
    "table, not a parameter": ('[axes]\n"controller" = [1.0]\n', "is a table"),
    "not a name": ('[axes]\n"controller..kp" = [1.0]\n', "not a parameter name"),
    "uniform reversed": ('[axes]\n"controller.kp" = { uniform = [0.8, 0.3] }\n', "low < high"),
    "uniform empty": ('[axes]\n"controller.kp" = { uniform = [0.3, 0.3] }\n', "low < high"),
    "loguniform at 0": ('[axes]\n"controller.ki" = { loguniform = [0.0, 10.0] }\n', "0 < low < high"),
    "normal sd 0": ('[axes]\n"controller.kp" = { normal = [0.5, 0.0] }\n', "standard deviation > 0"),
    "geomspace through 0": ('[axes]\n"controller.ki" = { geomspace = [-1.0, 10.0, 3] }\n', "same sign"),
    "linspace of 0": ('[axes]\n"controller.kp" = { linspace = [0.1, 0.9, 0] }\n', "zero points"),
    "linspace of 2.5": ('[axes]\n"controller.kp" = { linspace = [0.1, 0.9, 2.5] }\n', "integer"),
    "empty grid": ('[axes]\n"controller.kp" = []\n', "zero points"),
    "no samples": ('[sweep]\nsamples = 0\n[axes]\n"controller.kp" = { uniform = [0.1, 0.9] }\n', "zero points"),
    "two forms": ('[axes]\n"controller.kp" = { values = [1.0], uniform = [0.0, 1.0] }\n', "exactly one"),
    "unknown axis key": ('[axes]\n"controller.kp" = { values = [1.0], step = 2 }\n',
                         "'controller.kp'.step is not a known parameter"),
    "random bool": ('[axes]\n"device.saturation" = { uniform = [0.0, 1.0] }\n', "cannot be drawn"),
    "bad task": ("[sweep]\ntask = 'simulation'\n", "sweep.task"),
    "bad value for its parameter": ('[axes]\n"controller.kp" = ["high"]\n', "controller.kp must be a number"),
    "impossible point": ('[axes]\n"device.coulomb_friction[0]" = [1e-3, -1e-3]\n', "point with"),
    "bad toml": ("[axes\n", "cannot parse"),
    "seed axis": ('[axes]\n"seed" = [1, 2]\n', "the seed is set per point"),
    "axis named as a column": ('[axes]\nstable = { values = [1.0], keys = ["controller.kp"] }\n', "result column"),
}


@pytest.mark.parametrize("text, message", BAD.values(), ids=BAD.keys())
def test_bad_sweep_files_are_one_line_errors_before_anything_runs(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=None) as info:
        load_sweep(path)
    assert message in str(info.value)
    out = tmp_path / "never"
    result = cli(path, "--out", out)
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and message in lines[0]
    assert not out.exists()


# --- the criterion ---------------------------------------------------------------------------------


@pytest.fixture()
def small_table():
    return pa.table(
        {
            "point": pa.array([0, 1, 2, 3, 4], pa.int64()),
            "controller.kp": [0.3, 0.5, 0.8, 0.3, 0.5],
            "closed_loop.fy.rms": pa.array([0.01, 0.06, None, float("nan"), 0.02], pa.float64()),
            "stable": pa.array([True, True, None, False, False]),
            "k_max_sampled": pa.array([500.0, None, 100.0, 50.0, 900.0]),
            "environment.stiffness[0]": [331.0, 331.0, 2483.0, 2483.0, 331.0],
            "status": ["ok", "ok", "SessionError: x", "ok", "ok"],
        }
    )


def test_criterion_evaluates_with_three_valued_logic(small_table):
    def met(text):
        return Criterion(text, small_table.schema).evaluate(small_table).tolist()

    assert met("closed_loop.fy.rms < 0.05 and stable") == [True, False, False, False, False]
    assert met("closed_loop.fy.rms < 0.05 or stable") == [True, True, False, False, True]
    # a missing value (null, NaN) is unknown: neither it nor its negation is met
    assert met("not closed_loop.fy.rms < 0.05") == [False, True, False, False, False]
    assert met("not (closed_loop.fy.rms >= 0.05)") == met("closed_loop.fy.rms < 0.05")
    # a known-false conjunct decides the conjunction even beside an unknown one
    assert met("not (stable and closed_loop.fy.rms < 0.05)") == [False, True, False, True, True]
    assert met("0.4 < controller.kp <= 0.8") == [False, True, True, False, True]
    assert met("environment.stiffness[0] == 331 and status == 'ok'") == [True, True, False, False, True]
    assert met("abs(-2 * closed_loop.fy.rms) / 2 < 0.03") == [True, False, False, False, True]
    assert met("stable == true") == met("stable") == [True, True, False, False, False]


@pytest.mark.parametrize(
    "text, message",
    [
        ("closed_loop.fy.rm < 1", "unknown column 'closed_loop.fy.rm' (did you mean 'closed_loop.fy.rms'?)"),
        ("__import__('os').system('true')", "outside the criterion grammar"),
        ("().__class__", "outside the criterion grammar"),
        ("(lambda: 1)() > 0", "outside the criterion grammar"),
        ("[1][0] > 0", "outside the criterion grammar"),
        ("closed_loop.fy.rms", "not a condition"),
        ("stable < 3", "compares a bool with a number"),
        ("closed_loop.fy.rms < 0.05 and 3", "is not a condition"),
        ("status < 'ok'", "only == and !="),
        ("controller.kp in [1, 2]", "outside the criterion grammar"),
        ("closed_loop.fy.rms < ", "syntax error"),
        ("max(controller.kp) > 1", "outside the criterion grammar"),
    ],
)
def test_criterion_rejects_what_is_outside_its_grammar(small_table, text, message):
    with pytest.raises(ConfigError) as info:
        Criterion(text, small_table.schema)
    assert message in str(info.value)


# --- running: values, seeds, engines ---------------------------------------------------------------


@pytest.mark.slow
def test_rows_equal_a_plain_simulate_and_have_their_columns(reference):
    table = pq.read_table(reference.folder / "results")  # the dataset as a user reads it
    assert table.num_rows == 6 and sorted(table.column("point").to_pylist()) == list(range(6))
    names = table.column_names
    assert names[:4] == ["point", "controller.kp", "device.mass_scale", "seed"]
    assert {"closed_loop.fy.rms", "closed_loop.tz.steady_mean_percent_fs", "closed_loop.saturated_fraction"} <= set(
        names
    )
    assert {"status", "wall_time", "attempts", "closed_loop.diverged_at"} <= set(names)
    assert not any(n.startswith("open_loop") for n in names)  # control = "closed"
    for point in (reference.plan.points[0], reference.plan.points[4]):
        row = rows(table)[point.index]
        result = simulate(point.config)
        for axis in ("fx", "fy", "tz"):
            for metric in LOOP_METRICS:
                assert row[f"closed_loop.{axis}.{metric}"] == result.loops["closed_loop"].metrics[axis][metric]
        rendering = result.loops["closed_loop"].rendering
        unknown = lambda x: x is None or np.isnan(x)  # noqa: E731  (NaN is null on write)
        for axis in ("fx", "tz"):
            for metric in RENDERING_METRICS:
                value, expected = row[f"closed_loop.{axis}.{metric}"], rendering["axes"][axis][metric]
                assert value == expected or (unknown(value) and unknown(expected))  # (None on tz's ratio)
        # a replay: the hand imposes the motion, the handle's buzz is unknown (the displacement measure)
        assert unknown(row["closed_loop.buzz_ratio"]) and unknown(rendering["buzz_ratio"])
        assert row["closed_loop.steady_saturated_fraction"] == rendering["steady_saturated_fraction"]
        assert row["seed"] == point.seed and row["status"] == "ok"
        assert row["controller.kp"] == point.values["controller.kp"]


@pytest.mark.slow
def test_one_worker_gives_the_same_rows_as_two(study, reference, tmp_path):
    one = run_sweep(study, tmp_path / "one", workers=1)
    assert one.backend == "loky (1 worker)" and reference.backend == "loky (2 workers)"
    a, b = rows(one.table), rows(reference.table)
    assert a.keys() == b.keys()
    for point in a:
        same(a[point], b[point])


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_rows_as_joblib(study, reference, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        out = tmp_path / "dask"
        result = cli(study, "--out", out, "--scheduler", cluster.scheduler_address, "--json", "--no-plots")
        assert result.exit_code == 0, result.output
        summary = json.loads(result.stdout)
        assert summary["run"]["backend"].startswith(f"dask ({cluster.scheduler_address}, 2 threads)")
    a, b = rows(pq.read_table(out / "results")), rows(reference.table)
    assert a.keys() == b.keys()
    for point in a:
        same(a[point], b[point])


@pytest.mark.slow
def test_kill_and_resume_gives_each_point_once_with_the_same_values(study, reference, tmp_path):
    out = tmp_path / "killed"
    haptic = os.path.join(os.path.dirname(sys.executable), "haptic")
    process = subprocess.Popen(
        [haptic, "sweep", str(study), "--out", str(out), "--workers", "1", "--no-plots"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the workers die with it
    )
    deadline = time.monotonic() + 90
    try:
        while time.monotonic() < deadline and process.poll() is None:
            if len(list((out / "results").glob("part-*.parquet"))) >= 2:
                break
            time.sleep(0.01)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    written = len(list((out / "results").glob("part-*.parquet")))
    assert 2 <= written < 6, "the sweep was not killed mid-run"
    table = pq.read_table(out / "results")  # what survived is a readable table
    assert table.num_rows == written
    result = cli("--resume", out, "--workers", "2", "--json", "--no-plots")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["run"]["skipped"] == written and summary["run"]["ran"] == 6 - written
    final = pq.read_table(out / "results")
    assert sorted(final.column("point").to_pylist()) == list(range(6))  # each point exactly once
    a, b = rows(final), rows(reference.table)
    for point in a:
        same(a[point], b[point])
    assert not [p for p in (out / "results").iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_a_point_that_raises_is_recorded_and_the_sweep_goes_on(tmp_path):
    # a session file that does not exist is a valid config, but simulate cannot read it
    missing = tmp_path / "missing.csv"
    path = write(tmp_path, SHORT + f'[axes]\n"session.file" = ["{missing}"]\n')
    plan = load_sweep(path)
    plan2 = parse_sweep({"overrides": {"control": "closed", "session": {"duration": 0.6}}, "sweep": {"samples": 2}})
    run = run_sweep(path, tmp_path / "out", workers=1)
    (row,) = run.table.to_pylist()
    assert row["status"].startswith(f"SessionError: {missing}: cannot read the session file")
    assert row["closed_loop.fy.rms"] is None and run.stats.failed == 1 and len(plan.points) == 1
    # an exception of any kind in a point: recorded, the next point runs
    run = run_sweep(plan2, tmp_path / "out2", workers=1, faults={0: ("raise",)})
    assert [r["status"] for r in run.table.to_pylist()] == ["RuntimeError: injected fault", "ok"]


@pytest.mark.slow
def test_a_worker_that_dies_is_retried_once_then_recorded(study, reference, tmp_path):
    # point 2 kills its worker every time: run again alone, where the death is known to be its
    # own, retried once more, then recorded as failed; point 4 kills it the first time only: it
    # ends with its normal values, as do the other points in flight when a worker died
    marker = tmp_path / "died-once"
    run = run_sweep(study, tmp_path / "dies", workers=2, faults={2: ("exit",), 4: ("exit_once", str(marker))})
    by_point = {r["point"]: r for r in run.table.to_pylist()}
    assert sorted(by_point) == list(range(6)) and marker.exists()
    assert by_point[2]["status"].startswith("worker died twice running this point")
    assert by_point[2]["attempts"] == 3 and by_point[2]["closed_loop.fy.rms"] is None
    assert by_point[4]["status"] == "ok" and by_point[4]["attempts"] in (2, 3)
    assert run.stats.failed == 1 and run.stats.retried >= 2
    expected = rows(reference.table)
    for point, row in rows(run.table).items():
        if point != 2:
            same(row, expected[point])


@pytest.mark.slow
def test_a_worker_that_dies_on_dask_is_recorded_and_the_rest_match(study, reference, tmp_path):
    # the LocalCluster started here lets the scheduler give up at the first death (KilledWorker):
    # the same policy as under loky, through the same code path
    run = run_sweep(study, tmp_path / "dask-dies", dask_local=2, faults={3: ("exit",)})
    assert run.backend.startswith("dask (tcp://127.0.0.1:")
    by_point = {r["point"]: r for r in run.table.to_pylist()}
    assert sorted(by_point) == list(range(6))
    assert by_point[3]["status"].startswith("worker died twice running this point: KilledWorker")
    expected = rows(reference.table)
    for point, row in rows(run.table).items():
        if point != 3:
            same(row, expected[point])


# --- the command -------------------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_report_criterion_figures_and_folders(tmp_path):
    path = write(
        tmp_path,
        "[sweep]\nsamples = 2\n"
        + SHORT
        + '[axes]\n"controller.kp" = [0.3, 0.8]\n"controller.ki" = [100.0, 300.0]\n'
        + '"device.mass_scale" = { uniform = [0.9, 1.1] }\n',
    )
    out = tmp_path / "out"
    result = cli(path, "--out", out, "--workers", "2", "--criterion", "closed_loop.fy.rms < 0.09")
    assert result.exit_code == 0, result.output
    text = result.output
    assert "8 points (simulate; grid 2 x 2, 2 draws of 1 random axes)" in text
    assert "best points by closed_loop.fy.rms" in text and "worst case: point" in text
    assert 'criterion "closed_loop.fy.rms < 0.09": met by' in text
    assert {"heatmap.png", "draws.png", "summary.json", "sweep.json"} <= {p.name for p in out.iterdir()}
    summary = json.loads((out / "summary.json").read_text())
    table = pq.read_table(out / "results")
    rms = np.array(table.column("closed_loop.fy.rms").to_pylist())
    assert summary["criterion"]["met"] == int(np.sum(rms < 0.09)) and summary["criterion"]["of"] == 8
    assert summary["best"][0]["closed_loop.fy.rms"] == rms.min()
    assert summary["worst"]["closed_loop.fy.rms"] == rms.max()
    worst_cell = max(rms.reshape(4, 2).max(axis=1))  # cells: 2 draws each
    assert summary["cells"]["worst"]["worst"] == worst_cell
    # the heat map's numbers: rows K_p, columns K_i, the worst of each cell's draws; stable
    # (no stability task: not diverged) everywhere
    worst, stable = grid_map(table, load_sweep(path), "closed_loop.fy.rms")
    np.testing.assert_array_equal(worst, rms.reshape(2, 2, 2).max(axis=2))
    np.testing.assert_array_equal(stable, np.ones((2, 2)))
    # never overwritten silently; --force replaces the previous sweep's rows
    result = cli(path, "--out", out)
    assert result.exit_code == 1 and "--force" in result.output
    one = write(tmp_path, SHORT + '[axes]\n"controller.kp" = [0.5]\n', name="one.toml")
    result = cli(one, "--out", out, "--force", "--workers", "1", "--json", "--no-plots")
    assert result.exit_code == 0 and json.loads(result.stdout)["points"] == 1, result.output[:300]
    assert pq.read_table(out / "results").num_rows == 1
    # resuming a complete sweep runs nothing; a different sweep file is refused
    result = cli(one, "--resume", out, "--json")
    assert result.exit_code == 0 and json.loads(result.stdout)["run"]["ran"] == 0
    result = cli(path, "--resume", out)
    assert result.exit_code == 1 and "does not match" in result.output


def test_cli_usage_errors(tmp_path, study):
    assert cli().exit_code == 2
    result = cli(study, "--out", tmp_path / "x", "--criterion", "stable")
    assert result.exit_code == 1 and "unknown column 'stable'" in result.output
    assert not (tmp_path / "x").exists()
    result = cli(study, "--out", tmp_path / "x", "--workers", "1", "--dask-local", "2")
    assert result.exit_code == 1 and "one of --workers" in result.output
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        result = cli(study, "--out", tmp_path / "y", "--scheduler", "tcp://127.0.0.1:1", "--no-plots")
    assert result.exit_code == 1 and "cannot reach the Dask scheduler" in result.output
    result = cli(study, "--out", tmp_path / "z", "--objective", "closed_loop.fy.rmss")
    assert result.exit_code == 1 and "not a column" in result.output


def test_summary_ranks_a_null_k_max_as_stable_to_the_top(small_table):
    from haptic_pin.sweep import parse_sweep as parse

    plan = parse({"sweep": {"objective": "k_max_sampled", "goal": "max"}, "axes": {"controller.kp": [0.3]}})
    summary = summarise(small_table, plan, criterion="stable")
    assert [b["point"] for b in summary["best"]] == [1, 4, 0, 3]  # null k_max first, the failed point out
    assert summary["worst"]["point"] == 2 and summary["criterion"]["met"] == 2


@pytest.mark.slow
def test_stability_and_both_tasks_give_the_analysis_values(tmp_path):
    from haptic_pin.stability import config_stability

    path = write(tmp_path, '[sweep]\ntask = "both"\n' + SHORT + '[axes]\n"controller.kp" = [0.5, 5.0]\n')
    plan = load_sweep(path)
    run = run_sweep(plan, tmp_path / "out", workers=1)  # point 1 runs after point 0 in one worker
    table = run.table
    assert {"k_max_sampled", "stable", "spectral_radius", "closed_loop.fy.rms"} <= set(table.column_names)
    for point, row in zip(plan.points, table.to_pylist()):
        expected = config_stability(point.config)  # in-process, a fresh mechanism: no order effect
        assert row["status"] == "ok"
        assert row["stable"] == expected["stable"] and row["spectral_radius"] == expected["spectral_radius"]
        assert row["k_max_sampled"] == expected["k_max_sampled"]
        assert row["stable"] == (row["spectral_radius"] < 1.0)
    # a criterion over both kinds of column
    summary = summarise(table, plan, criterion="closed_loop.fy.rms < 1 and stable")
    assert summary["criterion"]["met"] == sum(r["stable"] for r in table.to_pylist())


def test_progress_bar_counts_points_and_failures(monkeypatch):
    import io

    from haptic_pin.cli import sweep_cmd

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    progress = sweep_cmd._Progress()
    progress.start(None, 3, "loky (2 workers)")
    for status in ("ok", "SessionError: x", "ok"):
        progress.update({"status": status})
    progress.close()
    text = terminal.getvalue()
    assert "3 points on loky (2 workers)" in text and "3/3" in text and "1 failed" in text
    quiet = sweep_cmd._Progress()  # not a terminal: no bar
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    quiet.start(None, 3, "loky")
    quiet.update({"status": "ok"})
    quiet.close()
    assert quiet.bar is None and quiet.failed == 0


@pytest.mark.slow
def test_a_sweep_over_the_delta_runs_on_its_task_and_its_plan_repeats_it(tmp_path):
    """A non-default mechanism through the config's [mechanism] section: the rows carry the
    delta's wrench axes, and the point's config read back from the plan repeats the row."""
    from pathlib import Path

    from haptic_pin import Mechanism
    from haptic_pin.config import load_config

    root = Path(__file__).resolve().parents[1]
    base = tmp_path / "base.toml"
    base.write_text((root / "examples/delta/delta_sim.toml").read_text()
                    + f'\n[mechanism]\nloops = "{root}/examples/delta/delta.toml"\n')
    sweep = write(tmp_path, """
        [sweep]
        base = "base.toml"
        [overrides]
        control = "closed"
        [overrides.session]
        duration = 0.6
        [axes]
        "controller.kp" = [0.3, 0.6]
        """)
    run = run_sweep(sweep, tmp_path / "out", workers=1)
    table = rows(run.table)
    assert {"closed_loop.fz.rms", "closed_loop.fx.rms"} <= set(table[0]) and "closed_loop.tz.rms" not in table[0]
    plan = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert plan["base"]["mechanism"]["loops"] == str(root / "examples/delta/delta.toml")
    point = run.plan.points[1]
    summary = tmp_path / "point.json"
    summary.write_text(json.dumps({"parameters": point.config.to_dict()}))
    again = load_config(summary)  # a summary.json of the point's config repeats it, device included
    result = simulate(again, Mechanism.from_config(again))
    assert result.task.wrench_axes == ("fx", "fy", "fz")
    assert table[1]["closed_loop.fz.rms"] == result.loops["closed_loop"].metrics["fz"]["rms"]
    assert table[1]["closed_loop.fz.hf30_rms"] == result.loops["closed_loop"].rendering["axes"]["fz"]["hf30_rms"]


def test_the_rendered_quality_columns_can_be_a_criterion():
    """The buzz columns are in the results' schema, so a sweep can ask for a law that does not buzz
    perceptibly (``closed_loop.buzz_ratio <= 1``) and whose error above 100 Hz stays small."""
    from haptic_pin.sweep.tasks import metric_columns

    columns = metric_columns("simulate", [SimulationConfig().replace({"control": "closed"})])
    assert {"closed_loop.buzz_ratio", "closed_loop.steady_saturated_fraction", "closed_loop.fy.hf100_p2p",
            "closed_loop.fx.buzz_frequency", "closed_loop.tz.buzz_band"} <= set(columns)
    schema = pa.schema([pa.field(name, pa.float64()) for name in columns] + [pa.field("status", pa.string())])
    table = pa.table({name: [0.5, 3.0] if name.endswith("buzz_ratio") else [0.01, 0.01] for name in columns}
                     | {"status": ["ok", "ok"]}, schema=schema)
    met = Criterion("closed_loop.buzz_ratio <= 1 and closed_loop.fy.hf100_p2p < 0.05", schema).evaluate(table)
    assert met.tolist() == [True, False]


def test_random_values_at_random_keys_of_a_sweep_file_are_a_plan_or_one_config_error():
    """The sweep file's schema (haptic_pin.sweep.spec.SweepFile): any value of any type at any
    key of a small sweep reads as a whole plan or as one ConfigError line (numbers kept small,
    so that a valid draw stays a few points)."""
    import copy

    from hypothesis import given, settings
    from hypothesis import strategies as st

    base = {
        "sweep": {"task": "simulate", "samples": 2, "seed": 1, "goal": "min", "seeds": "spawn"},
        "overrides": {"session": {"duration": 0.1}},
        "axes": {"controller.kp": [0.3, 0.5], "device.mass_scale": {"uniform": [0.9, 1.1]},
                 "grip": {"values": [0.5, 1.0], "relative": True, "keys": ["hand.stiffness"]}},
    }
    keys = [("sweep", k) for k in base["sweep"]] + [("sweep", "objective"), ("sweep", "criterion"), ("bogus",),
                                                    ("overrides", "session"), ("axes", "controller.kp"),
                                                    ("axes", "device.mass_scale", "uniform"),
                                                    ("axes", "grip", "keys"), ("axes", "grip", "relative"),
                                                    ("axes", "device.mass_scale", "linspace")]
    leaf = st.one_of(st.none(), st.booleans(), st.integers(-3, 20), st.floats(allow_nan=True, width=32),
                     st.text(max_size=10), st.lists(st.floats(-5, 5), max_size=4))
    value = st.recursive(leaf, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                         max_leaves=6)

    @settings(max_examples=150, deadline=None)
    @given(st.sampled_from(keys), value)
    def check(key, v):
        data = copy.deepcopy(base)
        node = data
        for part in key[:-1]:
            node = node[part]
        node[key[-1]] = v
        try:
            plan = parse_sweep({k: x for k, x in data.items() if x is not None}, source="sw.toml")
        except ConfigError as exc:
            assert "\n" not in str(exc) and str(exc)
        else:
            assert 1 <= len(plan.points) <= 20 * 20 * 2
            assert SweepPlan.from_dict(plan.to_dict()).to_dict() == plan.to_dict()

    check()
