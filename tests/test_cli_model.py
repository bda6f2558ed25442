"""`haptic model` through click's CliRunner."""

import json

from click.testing import CliRunner
from test_model import erd_urdf

from haptic_pin.cli.main import main


def test_model_summary_default():
    result = CliRunner().invoke(main, ["model"])
    assert result.exit_code == 0, result.output
    assert "distal_left_tip = distal_right_tip" in result.output
    assert "every joint meets the peak loads" in result.output


def test_model_json_is_only_json():
    result = CliRunner().invoke(main, ["model", "--json", "--points", "3"])
    assert result.exit_code == 0
    data = json.loads(result.stdout)
    assert data["loops"] == [["distal_left_tip", "distal_right_tip"]]
    assert data["loop_residual_home"] < 1e-12
    assert data["workspace"]["unreachable"] == 0
    assert data["force_capability"]["capable"] is True
    assert [j["role"] for j in data["joints"]].count("passive") == 2


def test_model_another_mechanism_without_loops():
    result = CliRunner().invoke(main, ["model", "--urdf", str(erd_urdf("double_pendulum.urdf")), "--json"])
    assert json.loads(result.stdout)["loops"] == []  # the summary is printed,
    # then the default task (the paper's five rows) on a 2-dof tree is an error, one line, exit 1
    assert result.exit_code == 1 and result.stderr.count("\n") == 1
    assert result.stderr.startswith("Error: the task has 5 rows") and "mobility 2" in result.stderr


def test_model_bad_inputs_one_line_no_traceback(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot")
    loops = tmp_path / "loops.toml"
    loops.write_text('[independent]\njoints = ["nope"]\n')
    for args in (
        ["model", "--urdf", str(tmp_path / "missing.urdf")],
        ["model", "--urdf", str(bad)],
        ["model", "--loops", str(loops)],
    ):
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 1, (args, result.output)
        assert "Traceback" not in result.output
        assert result.output.startswith("Error: ") and result.output.count("\n") == 1
