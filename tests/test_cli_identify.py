"""``haptic identify``: the files, the report, --data logs, --json, bad input as one-line errors
with nothing written, and ``haptic simulate --model``."""

import json

import pytest
from click.testing import CliRunner

from haptic_pin.cli.main import main
from haptic_pin.identification.model import load_identified_model


def run(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("ident") / "run"
    result = run("identify", "--duration", "5", "--validation-duration", "5", "--evaluations", "30", "--out", str(out))
    assert result.exit_code == 0, result.output
    return out, result.stdout


@pytest.mark.slow
def test_writes_the_model_and_the_report(folder):
    out, text = folder
    names = {p.name for p in out.iterdir()}
    assert {
        "model.json",
        "report.json",
        "report.txt",
        "excitation.csv",
        "fixture.csv",
        "validation_torques.png",
    } <= names
    assert "validation rel. RMS" in text and "%sigma" in text and "cond" in text
    report = json.loads((out / "report.json").read_text())
    assert report["rank"] == 40 and len(report["base_parameters"]) == 40
    assert report["excitation"]["cond_after"] <= report["excitation"]["cond_before"]
    # the pre-processing chosen on a held-out estimation run, among its candidates, and the
    # friction feed-forward of the tracking law reported
    chosen = report["preprocessing"]
    assert "held-out estimation run" in chosen["method"] and "pre-processing" in text
    assert {"cutoff_hz": chosen["cutoff_hz"], "sign_velocity": chosen["sign_velocity"]} in [
        {k: c[k] for k in ("cutoff_hz", "sign_velocity")} for c in chosen["candidates"]
    ]
    assert set(report["tracking_law_friction_feedforward"]["coulomb"]) == set(report["drive_gain"])
    model = load_identified_model(out)
    assert model.mechanism().model.nv == 7
    for gain in report["drive_gain"].values():  # the default device's 0.95 x 1.02
        assert gain == pytest.approx(0.969, abs=3e-3)


@pytest.mark.slow
def test_simulate_with_the_identified_model(folder):
    out, _ = folder
    result = run("simulate", "--model", str(out), "--duration", "1", "--control", "open", "--json")
    assert result.exit_code == 0, result.output
    assert "open_loop" in json.loads(result.stdout)


@pytest.mark.slow
def test_identify_from_a_device_log(folder, tmp_path):
    out, _ = folder
    result = run("identify", "--data", str(out / "excitation.csv"), "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["source"].endswith("excitation.csv") and "excitation" not in report
    assert set(report["drive_gain"].values()) == {1.0}  # no fixture data: gains taken as 1
    assert "fold" in report["preprocessing"]["method"] and "tracking_law_friction_feedforward" not in report
    assert not any(tmp_path.iterdir())
    result = run("identify", "--data", str(out / "excitation.csv"), "--fixture", str(out / "fixture.csv"), "--json")
    assert result.exit_code == 0, result.output
    simulated = json.loads((out / "report.json").read_text())["drive_gain"]
    assert json.loads(result.stdout)["drive_gain"] == pytest.approx(simulated, rel=1e-12)
    assert run("identify", "--fixture", str(out / "fixture.csv")).exit_code == 2


@pytest.mark.slow
def test_bad_log_is_one_line_and_writes_nothing(folder, tmp_path):
    out, _ = folder
    lines = (out / "excitation.csv").read_text().splitlines()
    fields = lines[100].split(",")
    fields[2] = "nan"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines[:100] + [",".join(fields)] + lines[101:]) + "\n")
    target = tmp_path / "out"
    result = run("identify", "--data", str(bad), "--out", str(target))
    assert result.exit_code == 1
    # (column 2: q of the second joint)
    assert result.output.strip().splitlines()[-1] == f"Error: {bad}:101: non-finite value in column q.motor_right"
    assert "Traceback" not in result.output and not target.exists()


@pytest.mark.slow
def test_a_joint_that_does_not_move_is_named(folder, tmp_path):
    out, _ = folder
    lines = (out / "excitation.csv").read_text().splitlines()
    header = lines[0].split(",")
    roll = header.index("q.wrist_roll [rad]")
    still = [lines[0]]
    for line in lines[1:]:
        fields = line.split(",")
        fields[roll] = "0.0"
        still.append(",".join(fields))
    log = tmp_path / "still.csv"
    log.write_text("\n".join(still) + "\n")
    result = run("identify", "--data", str(log), "--out", str(tmp_path / "out"))
    assert result.exit_code == 1
    message = result.output.strip().splitlines()[-1]
    assert message.startswith("Error: the data cannot identify") and "wrist_roll" in message
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_options_are_checked(folder):
    out, _ = folder
    assert run("identify", "--harmonics", "1").exit_code == 2
    result = run("identify", "--out", str(out))
    assert result.exit_code == 1 and "not empty" in result.output


def test_too_short_an_excitation_is_named(tmp_path):
    """1.2 s of a 5 s excitation: the fit would be noise (cond ~5e8); the base parameters the
    data leave undetermined are named and nothing is written."""
    target = tmp_path / "out"
    result = run(
        "identify", "--duration", "1.2", "--validation-duration", "2", "--evaluations", "5", "--out", str(target)
    )
    assert result.exit_code == 1
    message = result.output.strip().splitlines()[-1]
    assert message.startswith("Error: the data cannot identify") and "motion too short" in message
    assert not target.exists()


def test_bootstrap_goes_with_the_simulated_device_only(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("t\n0\n")
    result = CliRunner().invoke(main, ["identify", "--data", str(log), "--bootstrap", "3"])
    assert result.exit_code == 2 and "cannot be repeated" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(main, ["identify", "--bootstrap", "1"])  # (refused before any run)
    assert result.exit_code == 2 and "at least 2 replicates" in result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_identify_with_the_bootstrap_says_which_sigma_it_reports(tmp_path):
    """`--bootstrap 2`: report.json's sigma is the bootstrap's, with its replicates, the least
    squares' values and the bias it subtracted (value = least squares - bias)."""
    result = run("identify", "--duration", "5", "--validation-duration", "5", "--evaluations", "30",
                 "--bootstrap", "2", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["sigma"] == "parametric bootstrap, 2 replicates"
    boot = report["bootstrap"]
    assert boot["replicates"] == 2 and len(boot["bias"]) == len(report["base_parameters"]) == 40
    values = [p["value"] for p in report["base_parameters"]]
    assert values == pytest.approx([ls - b for ls, b in zip(boot["least_squares_value"], boot["bias"])], rel=1e-9,
                                   abs=1e-15)
