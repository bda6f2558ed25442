"""`haptic tune` and haptic_pin.tuning: the tuned law's margin re-derived by an independent
analysis run and confirmed by the nonlinear coupled simulation at bone stiffness; bad targets."""

import json

import numpy as np
from click.testing import CliRunner

from haptic_pin.cli.main import main
from haptic_pin.simulation import load_config, simulate
from haptic_pin.stability.predictive import predict


def test_tune_for_bone_writes_a_config_that_renders_it(tmp_path):
    out = tmp_path / "bone.toml"
    result = CliRunner().invoke(main, ["tune", "--target", "2483", "--duration", "1.5", "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["file"] == str(out) and out.read_text().startswith("# haptic tune --target 2483")
    config = load_config(out)
    assert config.mode == "coupled" and config.environment.stiffness[:2] == (2483.0, 2483.0)
    # the margin, re-derived (with the equilibrium refined) and 1.25 x 2483 = 3104 N/m
    prediction = predict(config)
    assert prediction.stable and (prediction.k_max_sampled is None or prediction.k_max_sampled >= 3104.0)
    # the nonlinear check: the default session, every imperfection on, bone-stiff, no limit cycle
    run = simulate(config.replace({"session": {"duration": 2.0}})).loops["closed_loop"]
    assert run.diverged_at is None and not run.saturated.any()
    assert np.sqrt(np.mean(run.error[:, :2] ** 2)) < 0.2


def test_bad_and_unreachable_targets_are_one_line_errors(tmp_path):
    for target in ("0", "-5", "nan"):
        result = CliRunner().invoke(main, ["tune", "--target", target])
        assert result.exit_code == 2 and "Traceback" not in result.output
    out = tmp_path / "never.toml"
    result = CliRunner().invoke(main, ["tune", "--target", "1e6", "--out", str(out)])
    assert result.exit_code == 1, result.output
    message = result.output.strip().splitlines()[-1]
    assert message.startswith("Error: no law reaches") and "best k_max found" in message and "made ideal" in message
    assert not out.exists()
