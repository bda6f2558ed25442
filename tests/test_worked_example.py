"""The worked example (examples/fivebar_planar, docs/guide/own-mechanism.md) end to end, and the
messages of issue 27 item 5: per-joint defaults sized from the mechanism, the task checked against
the mobility, example-robot-data's robots by name, the marginal mode, exit codes, sweep --resume."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from test_model import erd_urdf

from haptic_pin import Mechanism, ModelError
from haptic_pin.cli.main import EXIT_CODES, main
from haptic_pin.config import SimulationConfig
from haptic_pin.robot_data import example_robot_names, example_robot_urdf
from haptic_pin.sidecar import Actuator
from haptic_pin.stability.predictive import describe_mode

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "fivebar_planar"
SIM = EXAMPLE / "fivebar_planar_sim.toml"


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def one_error_line(result, code, *fragments):
    assert result.exit_code == code, (result.exit_code, result.output)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


# ---------------------------------------------------------------------------- the worked example
@pytest.mark.slow
def test_the_worked_example_runs_from_an_empty_folder(tmp_path, monkeypatch):
    """model, simulate, stability --config, tune, and the tuned config simulated: each from an
    empty folder, the config alone naming the device. The stability prediction is checked against
    a second derivation (the 1-dof reduction along the wall's normal) and the tuned law against
    the nonlinear coupled simulation at the target wall."""
    monkeypatch.chdir(tmp_path)
    result = invoke("model", "--loops", EXAMPLE / "fivebar_planar.toml", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["mobility"] == 2 and summary["task"]["axes"] == ["x", "y"]
    assert summary["workspace"]["unreachable"] == 0 and summary["force_capability"]["capable"]

    result = invoke("simulate", "--config", SIM, "--out", "run", "--no-plots", "--json")
    assert result.exit_code == 0, result.output
    run = json.loads(result.stdout)
    run_warning = result.stderr
    assert "unstable at k = 2000 N/m" in run_warning  # the default law on this wall (stability below)
    assert run["parameters"]["axes"] == 2 and run["parameters"]["environment"]["type"] == "wall"
    # the defaults sized from the mechanism: the 25 mm motor's friction on both joints
    assert run["parameters"]["device"]["coulomb_friction"] == [1.5e-3, 1.5e-3]

    result = invoke("stability", "--config", SIM, "--json", "--out", "stability")
    assert result.exit_code == 0, result.output
    loop = json.loads(result.stdout)
    k_max, k_reduced = loop["loop_that_runs"]["k_max_sampled"], loop["reduced"]["k_max_sampled"]
    assert 500 < k_max < 2000 and not loop["loop_that_runs"]["stable"]  # the default law: below the wall
    assert k_reduced == pytest.approx(k_max, rel=0.01)  # two derivations of the same margin
    # simulate's warning names the mode that grows at the configured k: the loop's spectral radius
    warning = run_warning.split("at this k: ")[1]
    assert f"|z| = {loop['loop_that_runs']['spectral_radius']:.4f} per sample" in warning, warning
    growth = np.log(loop["loop_that_runs"]["spectral_radius"]) * 1000.0  # [1/s] at the 1 kHz rate
    assert f"doubles in {np.log(2) / growth:.3g} s" in warning

    # (virtual damping allowed: the released handle needs it, as tune's refusal without it says)
    result = invoke("tune", "--config", SIM, "--target", 2000, "--allow-damping", "--out", "tuned.toml", "--json")
    assert result.exit_code == 0, result.output
    tuned_k_max = json.loads(result.stdout)["candidate"]["k_max_sampled"]  # None: stable to the top of the range
    assert tuned_k_max is None or tuned_k_max >= 1.25 * 2000
    result = invoke("simulate", "--config", "tuned.toml", "--out", "tuned", "--no-plots", "--json")
    assert result.exit_code == 0, result.output
    assert "Warning" not in result.stderr  # the tuned law is stable by the loop's own analysis
    tuned = json.loads(result.stdout)["closed_loop"]
    assert tuned["diverged_at"] is None
    for axis in ("fx", "fy"):  # bounded and small: 2 % of the 4.5 N full scale
        assert np.isfinite(tuned[axis]["rms"]) and tuned[axis]["rms"] < 0.02 * 4.5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "stability", "tuned", "tuned.toml"]


def test_a_task_that_does_not_match_the_mobility_is_reported_by_model(tmp_path):
    """The example's sidecar without its [task]: the paper's five rows on a 2-dof linkage."""
    text = (EXAMPLE / "fivebar_planar.toml").read_text()
    start = text.index("[task]")
    end = text.index("]\n", text.index("rows = [")) + 2
    shutil.copy(EXAMPLE / "fivebar_planar.urdf", tmp_path)
    (tmp_path / "loops.toml").write_text(text[:start] + text[end:])
    result = invoke("model", "--loops", tmp_path / "loops.toml")
    one_error_line(result, 1, "the task has 5 rows", "mobility 2", "declare 2 rows", "loops.toml")
    assert "Mobility   2" in result.stdout  # the summary that shows it is printed first
    one_error_line(invoke("simulate", "--loops", tmp_path / "loops.toml"), 1, "mobility 2")


# ---------------------------------------------------------------------------- per-joint defaults
def _drive(rotor_inertia):
    return Actuator(torque_constant=0.02, amplifier_gain=0.4, rotor_inertia=rotor_inertia, ratio=10.0,
                    peak_current=4.0)


def test_per_joint_defaults_are_sized_from_the_mechanism():
    config = SimulationConfig()
    five = config.for_joints(["a", "b", "c", "d", "e"])  # the built-in's count: its own values
    assert five.device.coulomb_friction == (1.5e-3, 1.5e-3, 1e-4, 1e-4, 1e-4)
    two = config.for_joints(["a", "b"], [_drive(1.03e-6), _drive(8.6e-8)])  # one drive of each class
    assert two.device.coulomb_friction == (1.5e-3, 1e-4)
    assert two.device.viscous_friction == (2e-6, 2e-7)
    assert two.encoder.counts_per_rev == (2000.0, 4096.0)
    near = config.for_joints(["a", "b", "c"], [_drive(5e-7), _drive(2e-7), None])  # nearest on a log scale
    assert near.device.coulomb_friction == (1.5e-3, 1e-4, 1.5e-3)  # (no drive: the 25 mm motor's)
    # a value the user set is never resized
    given = config.replace({"device": {"coulomb_friction": [1e-3, 2e-3, 3e-3]}})
    with pytest.raises(Exception, match="3 values for 2 independent joints"):
        given.for_joints(["a", "b"])
    # the built-in device is unchanged
    mech = Mechanism.default()
    assert config.for_joints(mech.independent_joints, mech.actuators).device == config.device


# ---------------------------------------------------------------------------- example-robot-data
def test_example_robot_data_by_name():
    mech = Mechanism.from_example_robot_data("double_pendulum", backend="python")
    reference = Mechanism.from_urdf(erd_urdf("double_pendulum.urdf"), backend="python")  # found another way
    assert Path(mech.urdf_path) == Path(reference.urdf_path)
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(mech.mass_matrix(q), reference.mass_matrix(q), rtol=1e-12)
    assert example_robot_urdf("ur5_robot.urdf").name == "ur5_robot.urdf"
    assert "double_pendulum" in example_robot_names()
    with pytest.raises(ModelError, match="closest: double_pendulum"):
        example_robot_urdf("double_pendulm")
    with pytest.raises(ModelError, match="2 URDFs named 'anymal'"):
        example_robot_urdf("anymal")
    names = [n for n in example_robot_names() if n.endswith("/anymal")]
    assert len(names) == 2 and all(example_robot_urdf(n).name == "anymal.urdf" for n in names)


# ---------------------------------------------------------------------------- messages
def test_the_marginal_mode_is_named_with_its_doubling_time():
    rate = 1000.0
    growth = 3.14e-5
    text = describe_mode({"abs_z": 1.0 + growth, "frequency": 3.23}, rate)
    assert "|z| = 1 + 3.14e-05 per sample (marginal" in text
    doubling = float(text.split("doubles in ")[1].split(" s")[0])
    # closed form: |z|^n = 2 at n = ln 2 / ln |z| samples
    assert doubling == pytest.approx(np.log(2) / np.log1p(growth) / rate, abs=0.05)  # (3 digits printed)
    assert "marginal" not in describe_mode({"abs_z": 1.05, "frequency": 40.0}, rate)
    assert "|z| = 1.0500 per sample; its amplitude doubles in 0.0142 s" in describe_mode(
        {"abs_z": 1.05, "frequency": 40.0}, rate)
    assert "neither grows nor decays" in describe_mode({"abs_z": 1.0, "frequency": 0.0}, rate)


def test_help_lists_every_exit_code_the_docs_list():
    """The exit-code table of docs/guide/commands.md (the README's summary line is its short form)."""
    flat = " ".join(invoke("--help").output.split())
    guide = (ROOT / "docs" / "guide" / "commands.md").read_text()
    table = guide[guide.index("| code | meaning |"):].split("\n\n")[0]
    for line in table.splitlines()[2:]:
        code, meaning = (cell.strip() for cell in line.strip("|").split("|"))
        assert int(code) in EXIT_CODES
        for item in meaning.replace("(", ",").replace(")", ",").replace(";", ",").split(","):
            item = item.strip().strip('"').removeprefix("the ").strip()
            if len(item) > 3:
                assert item.split()[0] in flat, (code, item)
    assert "a target no law reaches" in flat and 'Ctrl-C ("Aborted!")' in flat
    readme = " ".join((ROOT / "README.md").read_text().split())
    line = readme[readme.index("Exit codes: "):].split(".")[0]
    assert all(f"{code} " in line for code in EXIT_CODES)


@pytest.mark.parametrize("command", ["simulate", "stability", "identify"])
def test_out_on_an_existing_file_exits_1(tmp_path, command):
    file = tmp_path / "a_file"
    file.write_text("mine\n")
    one_error_line(invoke(command, "--out", file), 1, str(file), "not a folder")
    assert file.read_text() == "mine\n"


def test_sweep_resume_keeps_the_criterion_and_objective(tmp_path):
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        '[overrides]\ncontrol = "closed"\nsteady_start = 0.3\n[overrides.session]\nduration = 0.6\n'
        '[axes]\n"controller.kp" = [0.3, 0.8]\n'
    )
    out = tmp_path / "out"
    chosen = ("--criterion", "closed_loop.fx.rms < 1", "--objective", "closed_loop.fx.rms", "--goal", "max")
    first = invoke("sweep", sweep, "--out", out, "--workers", 1, "--json", "--no-plots", *chosen)
    assert first.exit_code == 0, first.output
    resumed = invoke("sweep", "--resume", out, "--json", "--no-plots")
    assert resumed.exit_code == 0, resumed.output
    a, b = json.loads(first.stdout), json.loads(resumed.stdout)
    assert b["run"]["ran"] == 0
    assert b["criterion"]["expression"] == "closed_loop.fx.rms < 1" and b["criterion"] == a["criterion"]
    assert b["objective"] == a["objective"] == {"column": "closed_loop.fx.rms", "goal": "max"}
    again = invoke("sweep", "--resume", out, "--json", "--no-plots", "--objective", "closed_loop.fy.rms")
    assert json.loads(again.stdout)["objective"]["column"] == "closed_loop.fy.rms"  # given again: it rules
