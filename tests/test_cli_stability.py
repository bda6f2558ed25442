"""`haptic stability` through click's CliRunner."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from haptic_pin.cli.main import main


@pytest.mark.slow
def test_default_run_writes_figures(tmp_path):
    out = tmp_path / "st"
    result = CliRunner().invoke(main, ["stability", "--out", str(out), "--points", "50"])
    assert result.exit_code == 0, result.output
    assert "k_max continuous: unbounded" in result.output
    assert (out / ".haptic-manifest.json").is_file()
    assert {p.name for p in out.iterdir() if not p.name.startswith(".")} == {
        "root_locus.png",
        "k_sweep.png",
        "step_response.png",
        "stability_map.png",
    }
    again = CliRunner().invoke(main, ["stability", "--out", str(out)])
    assert again.exit_code == 1 and "not empty" in again.output


def test_json_has_the_named_keys():
    result = CliRunner().invoke(main, ["stability", "--json", "--no-plots", "--model", "physical", "--kp", "20"])
    assert result.exit_code == 0
    data = json.loads(result.stdout)
    for key in (
        "numerator",
        "denominator",
        "characteristic_polynomial",
        "routh_array",
        "stable",
        "k_max_continuous",
        "k_max_sampled",
        "parameters",
    ):
        assert key in data
    assert data["k_max_continuous"] is None and data["stable"] is True
    assert 4000 < data["k_max_sampled"] < 5000
    assert data["parameters"]["Kp"] == 20


def test_bad_input_one_line():
    for args, code in (
        (["--device-mass", "-1"], 2),
        (["--sample-time", "-0.001"], 2),
        (["--k-max", "inf"], 2),
        (["--k-min", "nan"], 2),
        (["--kp", "nan"], 2),
        (["--pose", "0,0.16,0,0"], 2),
        (["--pose", "0,nan,0,0,0"], 2),
        (["--pose", "0.5,0.16,0,0,0"], 1),
        (["--config", "/nonexistent.toml"], 1),
        (["--config", "/dev/null", "--device-mass", "0.3"], 1),
        (["--device-mass", "1e-9"], 2),  # (below its stated range, 1e-6 kg)
        (["--sample-time", "1e-300"], 2),
        (["--sample-time", "1e300"], 2),
        (["--k-min", "10", "--k-max", "1"], 2),
        (["--kp", "abc"], 2),
    ):
        result = CliRunner().invoke(main, ["stability", "--no-plots", *args])
        assert result.exit_code == code, (args, result.output)
        assert "Traceback" not in result.output


@pytest.mark.slow
def test_verdicts_agree_on_one_screen():
    """K_i = 0 and a huge virtual mass: no spurious root decides the continuous verdict, and a
    zero k_max comes with the stable range beside it (issue: contradictory lines)."""
    out = CliRunner().invoke(main, ["stability", "--no-plots", "--ki", "0", "--kp", "20"]).output
    assert "k = 331 N/m: continuous stable" in out and "k_max continuous: unbounded" in out
    out = CliRunner().invoke(main, ["stability", "--no-plots", "--virtual-mass", "1000"]).output
    assert "continuous time: stable for k from" in out and "k_max = 0: unstable just above k = 0" in out
    result = CliRunner().invoke(main, ["stability", "--no-plots", "--sample-time", "0.05"])
    assert result.exit_code == 0 and "k_max sampled (T = 0.05 s" in result.output


@pytest.mark.slow
def test_loop_that_runs_json_and_files(tmp_path):
    result = CliRunner().invoke(main, ["stability", "--config", "/dev/null", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    run = data["loop_that_runs"]
    assert run["stable"] is True and 300 < run["k_max_sampled"] < 600
    assert data["reduced"]["k_max_sampled"] == pytest.approx(run["k_max_sampled"], rel=0.01)
    assert run["unstable_mode"]["frequency"] > 0 and data["figures"] is None
    # the hand set, by default: the configured hand (its k_max the line above's), 3 grips, 8 corners
    # of the published spread and the released handle, the worst the lowest; released, the default
    # law (K_i = 200 1/s) winds up on the bias along the path's x, y
    hand_set = data["hand_set"]
    cases = hand_set["cases"]
    assert [c["kind"] for c in cases] == ["configured"] + ["grip"] * 3 + ["corner"] * 8 + ["released"]
    assert cases[0]["k_max_sampled"] == pytest.approx(run["k_max_sampled"], rel=2e-3)  # (not refined)
    lowest = min(cases, key=lambda c: 2e4 if c["k_max_sampled"] is None else c["k_max_sampled"])
    assert hand_set["k_max_worst"] == lowest["k_max_sampled"] and hand_set["stable"] is False
    assert hand_set["released_drift"]["rows"] == ["x", "y"] and hand_set["released_drift"]["rate"][0] > 0
    out = tmp_path / "z"
    result = CliRunner().invoke(main, ["stability", "--zwidth", "--out", str(out), "--k-max", "6000",
                                       "--configured-hand"])
    assert result.exit_code == 0, result.output
    assert {p.name for p in out.iterdir() if not p.name.startswith(".")} == {
        "loop_k_sweep.png", "zwidth.png", "zwidth.csv", "zwidth.json"
    }
    rows = np.loadtxt(out / "zwidth.csv", delimiter=",", skiprows=1)
    assert np.all(np.diff(rows[:, 1]) > 0)  # damping widens the stable range here


def test_a_failing_zwidth_writes_nothing(tmp_path):
    out = tmp_path / "nothing"
    result = CliRunner().invoke(main, ["stability", "--zwidth", "--pose", "0.5,0.16,0,0,0", "--out", str(out)])
    assert result.exit_code == 1 and "outside the workspace" in result.output
    assert not out.exists()


@pytest.mark.slow
def test_reduced_reading_prints_its_routh_array_and_draws_its_root_locus(tmp_path):
    out = tmp_path / "r"
    result = CliRunner().invoke(main, ["stability", "--model", "reduced", "--out", str(out), "--configured-hand"])
    assert result.exit_code == 0, result.output
    assert "continuous-time Routh array at the configured k:" in result.output and "s^0:" in result.output
    assert (out / "root_locus_reduced.png").exists()
