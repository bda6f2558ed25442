"""Hardening round 3 (issue 25): no user file is ever deleted, and the surfaces added since
(identified models, sweeps, nesting, special files, extreme numbers, XML entities) refuse what is
hostile in one line. The whole sample runs in ``python tests/hostile/run.py``; here, the data-loss
cases each plant the user's files and assert they survive, and one or more cases per category
assert exit code 1 (or 2 for usage), one line on stderr, no traceback, nothing left behind and
nothing touched outside the result folder."""

import json
import os
import shutil
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parent / "hostile"))

import cases as hostile  # noqa: E402

from haptic_pin.cli.main import main  # noqa: E402
from haptic_pin.exceptions import ConfigError, HapticError, OutputError  # noqa: E402
from haptic_pin.resultdir import LOCK, MANIFEST, ResultFolder  # noqa: E402


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def one_line(result, code, fragment=None):
    assert result.exit_code == code, (result.exit_code, result.output)
    assert "Traceback" not in result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    if fragment:
        assert fragment in lines[0], lines[0]
    return lines[0]


# --- data loss: the library ---------------------------------------------------------------------


def test_force_without_a_manifest_removes_nothing(tmp_path):
    out = tmp_path / "out"
    hostile.write(out, "timeseries_open_loop_2023.csv", "mine")
    before = hostile.snapshot(tmp_path)
    with pytest.raises(ConfigError, match="cannot tell from yours"):
        ResultFolder(out, force=True).open()
    assert hostile.snapshot(tmp_path) == before


def test_unreadable_manifest_removes_nothing_even_by_the_toolkits_names(tmp_path):
    out = tmp_path / "out"
    with ResultFolder(out).open().writing() as stage:
        (stage / "summary.json").write_text("run")
    (out / MANIFEST).write_text('{"files": ["timeseries_lab_2024.csv", "fig01_sketch.png"]}')  # an old or forged one
    hostile.write(out, "timeseries_lab_2024.csv", "mine")
    hostile.write(out, "fig01_sketch.png", "mine")
    before = hostile.snapshot(tmp_path)
    with pytest.raises(ConfigError, match="manifest cannot be read"):
        ResultFolder(out, force=True, patterns=("timeseries_*.csv", "fig0*.png")).open()
    assert hostile.snapshot(tmp_path) == before


def test_force_replaces_only_the_listed_files_still_as_written(tmp_path):
    out = tmp_path / "out"
    with ResultFolder(out).open().writing() as stage:
        for name in ("a.png", "summary.json"):
            (stage / name).write_text("run 1")
    hostile.write(out, "notes.md", "mine")
    with ResultFolder(out, force=True).open().writing() as stage:
        (stage / "b.png").write_text("run 2")
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["b.png", "notes.md"]
    (out / "b.png").write_text("edited by the user")  # listed, but no longer what the toolkit wrote
    with pytest.raises(ConfigError, match="was changed since the toolkit wrote it"):
        ResultFolder(out, force=True).open()
    assert (out / "b.png").read_text() == "edited by the user"


def test_a_users_file_by_a_name_the_run_writes_is_refused_before_computing(tmp_path):
    out = tmp_path / "out"
    with ResultFolder(out).open().writing() as stage:
        (stage / "a.png").write_text("run 1")
    hostile.write(out, "summary.json", "mine, not in the manifest")
    with pytest.raises(ConfigError, match="not the toolkit's"):
        ResultFolder(out, force=True, patterns=("summary.json",)).open()
    assert (out / "summary.json").read_text() == "mine, not in the manifest"


@pytest.mark.parametrize("existing", [False, True])
def test_a_file_appearing_during_the_run_is_kept(tmp_path, existing):
    out = tmp_path / "out"
    if existing:
        out.mkdir()
    folder = ResultFolder(out).open()
    (folder.staging / "timeseries.npz").write_text("the run's")
    hostile.write(out, "timeseries.npz", "saved by the user meanwhile")
    hostile.write(out, "notes.md", "mine")
    with pytest.raises(OutputError, match="appeared or changed during the run"):
        folder.commit()
    folder.discard()
    assert (out / "timeseries.npz").read_text() == "saved by the user meanwhile"
    assert {p.name for p in out.iterdir()} == {"timeseries.npz", "notes.md"}  # no lock, staging or manifest


def test_two_runs_into_one_new_folder_cannot_both_succeed(tmp_path):
    first = ResultFolder(tmp_path / "out").open()
    with pytest.raises(ConfigError, match=f"being written by another haptic run \\(process {os.getpid()}"):
        ResultFolder(tmp_path / "out").open()
    with pytest.raises(ConfigError, match="another haptic run"):
        ResultFolder(tmp_path / "out", force=True).open()
    with first.writing() as stage:
        (stage / "x").write_text("1")
    assert not (tmp_path / "out" / LOCK).exists()
    with pytest.raises(ConfigError, match="not empty"):  # the lock is gone; the folder holds a run
        ResultFolder(tmp_path / "out").open()


def test_every_command_error_path_leaves_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    hostile.write(tmp_path, "log.csv", "t [s],q.motor_left [rad]\n0,0\n")
    for args in (["identify", "--data", "log.csv"], ["identify", "--data", "log.csv", "--fixture", "nope.csv"]):
        one_line(invoke(*args), 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv"]  # no haptic-results/.haptic-stage-*


# --- data loss: the sweep -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    """A finished two-point sweep (its folder: sweep.json, results/, summary.json, a manifest)."""
    root = tmp_path_factory.mktemp("sweep")
    hostile.write(root, "sw.toml", hostile.SHORT_SWEEP + '[axes]\n"controller.kp" = [0.4, 0.5]\n')
    result = invoke("sweep", root / "sw.toml", "--out", root / "out", "--workers", "1", "--no-plots")
    assert result.exit_code == 0, result.output
    return root / "out"


def copy_of(folder, tmp_path):
    target = tmp_path / "out"
    shutil.copytree(folder, target)  # (copy2: the modification times the manifest records are kept)
    return target


@pytest.mark.slow
def test_sweep_force_over_a_users_results_folder(tmp_path, sweep_folder):
    out = tmp_path / "mine"
    hostile.write(out, "results/lab-data.csv", "a,b\n1,2\n")
    hostile.write(tmp_path, "sw.toml", hostile.SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')
    before = hostile.snapshot(tmp_path)
    one_line(invoke("sweep", tmp_path / "sw.toml", "--out", out, "--force", "--workers", "1"), 1, str(out))
    assert hostile.snapshot(tmp_path) == before
    # a sweep folder of the toolkit's, with the user's file put into its results/: refused too
    out = copy_of(sweep_folder, tmp_path)
    hostile.write(out, "results/lab-data.csv", "a,b\n1,2\n")
    one_line(invoke("sweep", tmp_path / "sw.toml", "--out", out, "--force", "--workers", "1"), 1, "lab-data.csv")
    assert (out / "results" / "lab-data.csv").read_text() == "a,b\n1,2\n" and (out / "sweep.json").exists()


@pytest.mark.slow
def test_resume_refuses_a_tampered_manifest_and_keeps_the_plan(tmp_path, sweep_folder):
    out = copy_of(sweep_folder, tmp_path)
    data = json.loads((out / MANIFEST).read_text())
    data["files"]["sweep.json"]["size"] += 1
    (out / MANIFEST).write_text(json.dumps(data))
    (out / "results" / "part-0000001.parquet").unlink()
    before = hostile.snapshot(tmp_path)
    one_line(invoke("sweep", "--resume", out, "--workers", "1"), 1, "sweep.json was changed")
    assert hostile.snapshot(tmp_path) == before


@pytest.mark.parametrize("part", ["garbage", "foreign", "misnamed"])
def test_resume_refuses_a_part_it_did_not_write(tmp_path, sweep_folder, part):
    import pyarrow.parquet as pq

    out = copy_of(sweep_folder, tmp_path)
    results = out / "results"
    if part == "garbage":
        (results / "part-0000001.parquet").write_bytes(b"PAR1 not parquet")
    elif part == "foreign":  # the same columns, another plan's metadata
        table = pq.read_table(results / "part-0000001.parquet")
        foreign = table.replace_schema_metadata({b"haptic-sweep-plan": b"0" * 64})
        pq.write_table(foreign, results / "part-0000001.parquet")
    else:
        os.replace(results / "part-0000001.parquet", results / "part-0000009.parquet")
    before = hostile.snapshot(tmp_path)
    one_line(invoke("sweep", "--resume", out, "--workers", "1"), 1, "not a part this sweep wrote")
    assert hostile.snapshot(tmp_path) == before


def test_resume_runs_the_missing_point_and_keeps_the_plan(tmp_path, sweep_folder):
    out = copy_of(sweep_folder, tmp_path)
    (out / "results" / "part-0000001.parquet").unlink()
    result = invoke("sweep", "--resume", out, "--workers", "1", "--json", "--no-plots")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["run"]["ran"] == 1
    assert (out / "sweep.json").read_bytes() == (sweep_folder / "sweep.json").read_bytes()
    manifest = json.loads((out / MANIFEST).read_text())
    assert "sweep.json" in manifest["files"] and "results" in manifest["folders"]


@pytest.mark.parametrize("args", [["--workers", "0"], ["--workers", "1", "--dask-local", "1"]])
def test_a_bad_engine_option_leaves_nothing(tmp_path, args):
    hostile.write(tmp_path, "sw.toml", hostile.SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')
    one_line(invoke("sweep", tmp_path / "sw.toml", "--out", tmp_path / "o", *args), 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sw.toml"]


def test_a_cluster_without_workers_is_an_error_after_the_timeout_with_the_points_kept(tmp_path, sweep_folder):
    """run_points on an engine whose futures never finish and that reports no worker."""
    import concurrent.futures as cf

    from haptic_pin.exceptions import SweepError
    from haptic_pin.sweep.engine import Backend, run_points
    from haptic_pin.sweep.store import ResultStore

    class Lost(cf.Executor):
        def submit(self, fn, *args):
            return cf.Future()  # never runs

    backend = Backend("dask (lost)", 2, Lost, ())
    backend.workers = lambda: 0
    out = copy_of(sweep_folder, tmp_path)
    folder = ResultFolder(out, force=True).open()
    store = ResultStore.open(folder)
    (out / "results" / "part-0000001.parquet").unlink()
    with pytest.raises(SweepError, match="no worker for 0.2 s"):
        run_points(backend, store, [1], lost_timeout=0.2)
    folder.discard()
    assert (out / "results" / "part-0000000.parquet").exists() and (out / "sweep.json").exists()


# --- one command case per category, in-process ---------------------------------------------------

CASES = {c.name: c for c in hostile.command_cases()}
SAMPLE = [
    "sweep: unreachable scheduler",
    "samples = inf",
    "linspace n = nan",
    "a grid of 10^10 points",
    "a Latin-1 sweep file",
    "a deep spec",
    "a criterion of a long sum",
    "a deeply nested not",
    "a negative mass",
    "friction_velocity 0",
    "a missing key",
    "parameters as a list",
    "a binary model.json",
    "a deep JSON config",
    "a YAML alias bomb",
    "/dev/zero as a session",
    "a FIFO as a session",
    "a socket as a session",
    "a session with a 2 MB cell",
    "a symlink to /etc/passwd as a session",
    "a session row of secrets",
    "--seed 1e26",
    "--kd 1e308",
    "stability --sample-time 1e-300",
    "billion laughs",
    "an external entity",
    "run --rate 20 kHz",
    "run: [realtime] priority = 1000",
    "run: a log whose summary is /etc/passwd",
    "run: a log's torque limits a string",
    "run: a log's velocities of the wrong length",
]


@pytest.mark.parametrize("name", SAMPLE)
@pytest.mark.slow
def test_hostile_case_is_one_line_and_leaves_nothing(name, tmp_path, monkeypatch):
    case = CASES[name]
    monkeypatch.chdir(tmp_path)
    if case.setup is not None:
        case.setup(tmp_path)
    before = hostile.snapshot(tmp_path)
    line = one_line(invoke(*case.args), case.code, case.fragment)
    if case.secret:
        assert case.secret not in line
    assert hostile.snapshot(tmp_path) == before  # nothing left, nothing touched


def test_simulate_refuses_arguments_of_the_wrong_kind():
    from haptic_pin import simulate

    for args in (({"controller": {"kp": 1.0}},), ({},), (None, "fivebar_haptic"), ("x",), (None, None, "s.csv")):
        with pytest.raises(HapticError):
            simulate(*args)


def test_the_bounds_of_the_gains_run_through_the_analysis():
    """The stated gain bounds (cli/_common.py GAIN_RANGES) stay finite in the 1-dof analysis."""
    result = invoke("stability", "--no-plots", "--kp", "1e6", "--ki", "1e8", "--kd", "1e6", "--stiffness", "1e9")
    assert result.exit_code == 0 and "Traceback" not in result.output, result.output


def test_the_reader_caps_size_and_depth(tmp_path, monkeypatch):
    from haptic_pin.reader import LIMIT_VARIABLE, load_tree, read_text

    path = hostile.write(tmp_path, "c.toml", "a = 1\n" * 1000)
    monkeypatch.setenv(LIMIT_VARIABLE, "0.001")
    with pytest.raises(ConfigError, match=f"larger than the limit of 1048 bytes \\(set {LIMIT_VARIABLE}"):
        read_text(path, "config", error=ConfigError)
    monkeypatch.delenv(LIMIT_VARIABLE)
    assert read_text(path, "config", error=ConfigError).count("\n") == 1000
    deep = hostile.write(tmp_path, "d.toml", "a = " + "[" * 33 + "]" * 33)
    with pytest.raises(ConfigError, match="nested too deeply"):
        load_tree(deep, "config")
    ok = hostile.write(tmp_path, "e.toml", "a = " + "[" * 32 + "]" * 32)
    assert load_tree(ok, "config")["a"] is not None
    assert load_tree("/dev/null", "config") == {}
