"""``haptic simulate``: files, --json, options, and one-line errors without tracebacks."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from haptic_pin.cli.main import main
from haptic_pin.session import generate_session


def run(*args):
    return CliRunner().invoke(main, ["simulate", *args], catch_exceptions=False)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "run"
    result = run("--duration", "1.5", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert "open_loop" in result.output and "closed_loop" in result.output
    return out


@pytest.mark.slow
def test_writes_every_file(folder):
    names = {p.name for p in folder.iterdir()}
    assert {"summary.json", "timeseries.npz", "timeseries_open_loop.csv", "timeseries_closed_loop.csv"} <= names
    assert {"fig05_path.png", "fig06_actuator_angles.png", "fig07_desired_forces.png"} <= names
    assert {"fig08_open_loop_errors.png", "fig10_closed_loop_errors.png"} <= names
    summary = json.loads((folder / "summary.json").read_text())
    for loop in ("open_loop", "closed_loop"):
        for axis in ("fx", "fy", "tx", "ty", "tz"):
            assert {"rms", "max_abs", "steady_mean", "steady_mean_percent_fs"} <= set(summary[loop][axis])
    assert summary["parameters"]["session"]["duration"] == 1.5
    data = np.load(folder / "timeseries.npz")
    assert data["open_loop_f_user"].shape == (1501, 5)
    header = (folder / "timeseries_open_loop.csv").read_text().splitlines()[0]
    assert header.startswith("t,x,y,rx,ry,rz,q_motor_left")
    table = np.loadtxt(folder / "timeseries_open_loop.csv", delimiter=",", skiprows=1)  # every number exact
    columns = header.split(",")
    assert table.shape == (1501, len(columns))
    np.testing.assert_array_equal(table[:, columns.index("t")], data["time"])
    f_user = table[:, [columns.index(f"f_user_{a}") for a in ("fx", "fy")]]
    np.testing.assert_array_equal(f_user, data["open_loop_f_user"][:, :2])


def test_summary_repeats_the_run(folder, tmp_path):
    """--config summary.json gives the same numbers (the parameters are complete)."""
    result = run("--config", str(folder / "summary.json"), "--json")
    assert result.exit_code == 0, result.output
    again = json.loads(result.output)
    first = json.loads((folder / "summary.json").read_text())
    assert again["open_loop"] == first["open_loop"] and again["closed_loop"] == first["closed_loop"]


def test_json_only_on_stdout_and_options_apply():
    result = run("--duration", "0.8", "--control", "closed", "--kp", "0.3", "--ki", "100", "--seed", "3", "--json")
    assert result.exit_code == 0
    data = json.loads(result.output)
    assert "open_loop" not in data and "closed_loop" in data
    assert data["parameters"]["controller"]["kp"] == 0.3 and data["parameters"]["seed"] == 3


def test_sensor_noise_and_rate_options():
    result = run("--duration", "0.8", "--control", "open", "--sensor-noise", "0.045", "--rate", "500", "--json")
    data = json.loads(result.stdout)
    assert "Warning: the control rate 500 Hz is below what the law needs" in result.stderr
    assert data["parameters"]["sensor"]["noise"][0] == pytest.approx(0.045)
    assert data["parameters"]["sensor"]["noise"][4] == pytest.approx(0.0001)
    assert data["parameters"]["rate"] == 500 and data["session"]["samples"] == 401


def test_no_plots(tmp_path):
    out = tmp_path / "np"
    assert run("--duration", "0.8", "--control", "open", "--no-plots", "--out", str(out)).exit_code == 0
    assert not list(out.glob("*.png")) and (out / "summary.json").exists()


def test_non_empty_folder_is_not_overwritten(folder):
    before = (folder / "summary.json").read_text()
    result = run("--duration", "0.8", "--out", str(folder))
    assert result.exit_code == 1 and "--force" in result.output
    assert (folder / "summary.json").read_text() == before


def test_session_file(tmp_path):
    session = generate_session(1.0, 1000.0, seed=9)
    path = tmp_path / "s.csv"
    np.savetxt(path, np.column_stack((session.time, session.pose)), delimiter=",", header="t,x,y,rx,ry,rz", comments="")
    result = run("--session", str(path), "--control", "open", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["session"]["source"] == str(path)


@pytest.mark.parametrize(
    "args, message, code",
    [
        (["--duration", "-1"], "must be in (0, 3600] s", 2),
        (["--rate", "0"], "must be in [1, 1e+06] Hz", 2),
        (["--control", "sideways"], "Invalid value", 2),
        (["--session", "missing.csv"], "cannot read the session file", 1),
        (["--config", "missing.toml"], "cannot read config", 1),
    ],
)
def test_bad_input_one_line_no_traceback(tmp_path, args, message, code):
    out = tmp_path / "never"
    result = CliRunner().invoke(main, ["simulate", *args, "--out", str(out)])
    assert result.exit_code == code
    assert message in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_malformed_session_and_unknown_config_key(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,rx,ry,rz\n0,0,0.16,0,0,0\n0.1,x,0.16,0,0,0\n")
    result = CliRunner().invoke(main, ["simulate", "--session", str(bad), "--out", str(tmp_path / "o")])
    assert result.exit_code == 1 and "not a number" in result.output and result.output.count("\n") == 1
    cfg = tmp_path / "c.toml"
    cfg.write_text("[device]\nmass_scael = 1.2\n")
    result = CliRunner().invoke(main, ["simulate", "--config", str(cfg), "--out", str(tmp_path / "o")])
    assert result.exit_code == 1 and "device.mass_scael" in result.output
    assert not (tmp_path / "o").exists()


def test_session_leaving_the_workspace(tmp_path):
    session = generate_session(1.0, 1000.0, seed=9)
    pose = session.pose.copy()
    pose[:, 0] += 0.4
    path = tmp_path / "far.csv"
    np.savetxt(path, np.column_stack((session.time, pose)), delimiter=",", header="t,x,y,rx,ry,rz", comments="")
    result = CliRunner().invoke(main, ["simulate", "--session", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 1 and "leaves the workspace at t = 0.000 s" in result.output
    assert not (tmp_path / "o").exists()
