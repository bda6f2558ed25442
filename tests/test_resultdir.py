"""Result folders (haptic_pin.resultdir) and the commands writing them: checked before the run,
staged where a rename works (mount points, read-only parents), one run per folder, nothing left
behind on failure, stale staging folders of killed runs removed, errors naming the user's path."""

import contextlib
import errno
import json
import os
import shutil
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

from haptic_pin.cli.main import main
from haptic_pin.exceptions import ConfigError, OutputError
from haptic_pin.resultdir import LOCK, MANIFEST, MANIFEST_FORMAT, ResultFolder
from haptic_pin.session import generate_session


def invoke(*args):
    return CliRunner().invoke(main, list(args))


def visible(folder):
    return {p.name for p in folder.iterdir() if not p.name.startswith(".")}


def hidden(folder):
    return {p.name for p in folder.iterdir() if p.name.startswith(".")}


@contextlib.contextmanager
def read_only(folder):
    """``folder`` made read-only for this process (root: the immutable attribute), or skip."""
    if os.geteuid() == 0:
        if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(folder)]).returncode:
            pytest.skip("cannot make a folder read-only as root here")
        try:
            yield
        finally:
            subprocess.run(["chattr", "-i", str(folder)])
    else:
        folder.chmod(0o555)
        try:
            yield
        finally:
            folder.chmod(0o755)


def dead_pid():
    process = subprocess.Popen(["true"])
    process.wait()
    return process.pid


# --- the library class ------------------------------------------------------------------------


def test_new_folder_holds_only_the_run_with_a_manifest(tmp_path):
    run = tmp_path / "a" / "b" / "run"
    folder = ResultFolder(run).open()
    assert visible(run) == set() and LOCK in hidden(run)  # made at once, locked, staged inside
    with folder.writing() as staging:
        (staging / "one.txt").write_text("1")
    assert visible(run) == {"one.txt"} and hidden(run) == {MANIFEST}  # lock and staging gone
    manifest = json.loads((run / MANIFEST).read_text())
    assert manifest["format"] == MANIFEST_FORMAT and set(manifest["files"]) == {"one.txt"}
    assert manifest["files"]["one.txt"]["size"] == 1 and hidden(tmp_path / "a" / "b") == set()


def test_new_folders_get_the_umasks_mode(tmp_path):
    old = os.umask(0o027)
    try:
        with ResultFolder(tmp_path / "x" / "run").open().writing() as staging:
            (staging / "one.txt").write_text("1")
    finally:
        os.umask(old)
    assert (tmp_path / "x" / "run").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "x").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "x" / "run" / MANIFEST).stat().st_mode & 0o777 == 0o640


def test_failure_leaves_nothing_not_even_the_parents_it_made(tmp_path):
    folder = ResultFolder(tmp_path / "a" / "b" / "run").open()
    with pytest.raises(KeyboardInterrupt), folder.writing() as staging:
        (staging / "one.txt").write_text("1")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_no_space_names_the_users_path_not_the_staging_folder(tmp_path):
    folder = ResultFolder(tmp_path / "run").open()
    with pytest.raises(OutputError) as info, folder.writing():
        raise OSError(errno.ENOSPC, "No space left on device")  # (no file name, as numpy's writers)
    assert str(info.value) == f"cannot write the results into {tmp_path / 'run'}: No space left on device"
    assert info.value.path == str(tmp_path / "run") and isinstance(info.value, OSError)
    assert list(tmp_path.iterdir()) == []


def test_force_replaces_the_toolkits_files_only(tmp_path):
    out = tmp_path / "run"
    with ResultFolder(out).open().writing() as staging:
        for name in ("a.png", "b.png", "summary.json"):
            (staging / name).write_text("old")
    (out / "my_notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not empty; use --force"):
        ResultFolder(out).open()
    with ResultFolder(out, force=True).open().writing() as staging:
        (staging / "summary.json").write_text("new")
    assert visible(out) == {"summary.json", "my_notes.txt"}
    assert (out / "summary.json").read_text() == "new" and (out / "my_notes.txt").read_text() == "mine"


def test_folder_without_manifest_is_refused_and_untouched(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "fig08_open_loop_errors.png").write_text("theirs, or an old run's: nobody knows")
    (out / "photo.jpg").write_text("mine")
    with pytest.raises(ConfigError, match="cannot tell from yours"):
        ResultFolder(out, force=True, patterns=("fig0*.png",)).open()
    assert visible(out) == {"fig08_open_loop_errors.png", "photo.jpg"} and hidden(out) == set()


def test_stale_staging_of_a_killed_run_is_removed(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    stale = out / f".haptic-stage-{dead_pid()}-x1"
    stale.mkdir()
    (stale / "timeseries.npz").write_bytes(b"0" * 1000)
    alive = out / f".haptic-stage-{os.getppid()}-x2"  # a live writer's: kept
    alive.mkdir()
    with ResultFolder(out).open().writing() as staging:
        (staging / "x").write_text("1")
    assert not stale.exists() and alive.exists()


def test_a_file_is_not_a_folder(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="exists and is not a folder"):
        ResultFolder(tmp_path / "f").open()
    with pytest.raises(OutputError, match="is not a folder"):
        ResultFolder(tmp_path / "f" / "run").open()


def test_writable_folder_under_a_read_only_parent(tmp_path):
    out = tmp_path / "parent" / "out"
    out.mkdir(parents=True)
    with read_only(tmp_path / "parent"):
        with ResultFolder(out).open().writing() as staging:  # staged inside the folder
            (staging / "one.txt").write_text("1")
        assert visible(out) == {"one.txt"} and hidden(out) == {MANIFEST}
        with pytest.raises(OutputError) as info:  # a new folder there cannot be made: said before computing
            ResultFolder(tmp_path / "parent" / "new").open()
        assert str(tmp_path / "parent" / "new") in str(info.value)


# --- through the commands -----------------------------------------------------------------------


def write_session(path, duration, seed=9):
    session = generate_session(duration, 1000.0, seed=seed)
    np.savetxt(path, np.column_stack((session.time, session.pose)), delimiter=",", header="t,x,y,rx,ry,rz", comments="")
    return path


def test_session_file_runs_whole_unless_duration_is_given(tmp_path):
    path = write_session(tmp_path / "s.csv", 1.2)
    whole = invoke("simulate", "--session", str(path), "--control", "open", "--json")
    assert whole.exit_code == 0, whole.output
    assert json.loads(whole.stdout)["session"]["samples"] == 1201 and "Warning" not in whole.stderr
    cut = invoke("simulate", "--session", str(path), "--control", "open", "--duration", "0.7", "--json")
    assert cut.exit_code == 0 and json.loads(cut.stdout)["session"]["samples"] == 701
    assert f"Warning: the session file {path} lasts 1.2 s; only its first 0.7 s are run" in cut.stderr


@pytest.mark.slow
def test_force_over_an_earlier_run_leaves_one_run(tmp_path):
    out = tmp_path / "run"
    assert invoke("simulate", "--duration", "0.6", "--out", str(out)).exit_code == 0
    assert {"fig08_open_loop_errors.png", "timeseries_open_loop.csv"} <= visible(out)
    (out / "notes.md").write_text("mine")
    again = invoke("simulate", "--duration", "0.6", "--control", "closed", "--no-plots", "--out", str(out), "--force")
    assert again.exit_code == 0, again.output
    assert visible(out) == {"summary.json", "timeseries.npz", "timeseries_closed_loop.csv", "notes.md"}
    assert "open_loop" not in json.loads((out / "summary.json").read_text())


def test_unwritable_destination_is_refused_before_computing(tmp_path, monkeypatch):
    import haptic_pin.cli.simulate_cmd as cmd

    monkeypatch.setattr(cmd, "simulate", lambda *a, **k: pytest.fail("computed before checking --out"))
    parent = tmp_path / "locked"
    parent.mkdir()
    with read_only(parent):
        result = invoke("simulate", "--duration", "0.6", "--out", str(parent / "new"))
    assert result.exit_code == 1 and result.output.count("\n") == 1
    assert f"Error: cannot create {parent / 'new'}" in result.output and ".haptic-stage" not in result.output
    assert list(parent.iterdir()) == []


def test_no_space_through_the_command(tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    out = tmp_path / "run"
    result = invoke("simulate", "--duration", "0.6", "--no-plots", "--out", str(out))
    assert result.exit_code == 1
    assert result.output == f"Error: cannot write the results into {out}: No space left on device\n"
    assert list(tmp_path.iterdir()) == []


def test_failed_run_leaves_no_folder(tmp_path):
    out = tmp_path / "deep" / "run"
    result = invoke("simulate", "--duration", "0.6", "--kp", "nan", "--out", str(out))  # (a usage error)
    assert result.exit_code == 2 and list(tmp_path.iterdir()) == []
    result = invoke("simulate", "--duration", "0.6", "--session", str(tmp_path / "none.csv"), "--out", str(out))
    assert result.exit_code == 1 and list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_stability_is_staged_ctrl_c_leaves_nothing(tmp_path, monkeypatch):
    import haptic_pin.stability.output as output

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(output, "plot_step", interrupted)  # after root_locus.png and k_sweep.png
    out = tmp_path / "st"
    result = invoke("stability", "--points", "20", "--out", str(out))
    assert result.exit_code == 1 and "Aborted" in result.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_stability_json_writes_files_only_with_out(tmp_path, monkeypatch):
    import haptic_pin.stability.output as output

    def figures(folder, *args):  # (the real figures: tests/test_cli_stability.py)
        (folder / "root_locus.png").write_bytes(b"png")

    monkeypatch.setattr(output, "write_readings_figures", figures)
    monkeypatch.chdir(tmp_path)
    result = invoke("stability", "--points", "20", "--json")
    assert result.exit_code == 0 and json.loads(result.stdout)["figures"] is None
    assert list(tmp_path.iterdir()) == []
    result = invoke("stability", "--points", "20", "--json", "--out", "st")
    assert result.exit_code == 0 and json.loads(result.stdout)["figures"] == "st"
    assert visible(tmp_path / "st") == {"root_locus.png"}


def test_mount_point_as_destination(tmp_path):
    """--out on a mount point: the staging folder is inside it, so no rename crosses devices."""
    point = tmp_path / "mnt"
    point.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "none", str(point)]).returncode:
        pytest.skip("needs root and tmpfs to mount a file system")
    try:
        result = invoke("simulate", "--duration", "0.2", "--no-plots", "--out", str(point), "--force")
        assert result.exit_code == 0, result.output
        assert "summary.json" in visible(point) and hidden(point) == {MANIFEST}
    finally:
        subprocess.run(["umount", str(point)])


@pytest.mark.slow
def test_a_run_killed_while_writing_is_cleaned_by_the_next(tmp_path):
    """A process SIGKILLed half-way through writing leaves its staging folder; the next run
    that opens a folder there removes it."""
    import signal
    import sys

    script = (
        "import os, signal, sys\n"
        "from haptic_pin.resultdir import ResultFolder\n"
        "folder = ResultFolder(sys.argv[1]).open()\n"
        "(folder.staging / 'timeseries.npz').write_bytes(b'0' * 100000)\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    killed = subprocess.run([sys.executable, "-c", script, str(tmp_path / "run")])
    assert killed.returncode == -signal.SIGKILL
    left = hidden(tmp_path / "run")  # the killed run's lock and staging folder, and nothing else
    assert visible(tmp_path / "run") == set() and LOCK in left and len(left) == 2
    result = invoke("simulate", "--duration", "0.2", "--no-plots", "--out", str(tmp_path / "run"))
    assert result.exit_code == 0 and hidden(tmp_path / "run") == {MANIFEST}
    # a folder a killed run made and left empty is removed by the next run beside it
    killed = subprocess.run([sys.executable, "-c", script, str(tmp_path / "other")])
    assert killed.returncode == -signal.SIGKILL and (tmp_path / "other").exists()
    result = invoke("simulate", "--duration", "0.2", "--no-plots", "--out", str(tmp_path / "third"))
    assert result.exit_code == 0 and visible(tmp_path) == {"run", "third"}


def test_simulate_json_writes_files_only_with_out(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = invoke("simulate", "--duration", "0.2", "--control", "open", "--json")
    assert result.exit_code == 0 and "open_loop" in json.loads(result.stdout)
    assert list(tmp_path.iterdir()) == []  # not even ./haptic-results


def test_make_figures_keeps_timings_and_manifests_out_of_the_tree(tmp_path):
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "docs" / "make_figures.py"
    spec = importlib.util.spec_from_file_location("make_figures", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "simulate"
    assert invoke("simulate", "--duration", "0.2", "--no-plots", "--out", str(out)).exit_code == 0
    module.tidy(tmp_path)
    assert {p.name for p in out.iterdir()} == {"summary.json"}
    first = (out / "summary.json").read_text()
    assert "wall_time" not in json.loads(first)
    # without its manifest the folder is no longer known to be the toolkit's: --force refuses it,
    # so the script writes each folder anew
    assert invoke("simulate", "--duration", "0.2", "--no-plots", "--out", str(out), "--force").exit_code == 1
    shutil.rmtree(out)
    assert invoke("simulate", "--duration", "0.2", "--no-plots", "--out", str(out), "--force").exit_code == 0
    module.tidy(tmp_path)
    assert (out / "summary.json").read_text() == first  # a second run changes nothing
