"""`haptic stability` through click's CliRunner."""

import json

from click.testing import CliRunner

from haptic_pin.cli.main import main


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
        (["--device-mass", "-1"], 1),
        (["--sample-time", "-0.001"], 1),
        (["--k-min", "10", "--k-max", "1"], 2),
        (["--kp", "abc"], 2),
    ):
        result = CliRunner().invoke(main, ["stability", "--no-plots", *args])
        assert result.exit_code == code, (args, result.output)
        assert "Traceback" not in result.output
