"""What a Jupyter user meets: errors from the HapticError tree with their data, names that
tab-complete, reprs, read-only states, one definition of each shared constant, metrics as a
table, and URDF physics checked."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import haptic_pin
from haptic_pin import HapticError, Mechanism, ModelError
from haptic_pin.cli.main import main
from haptic_pin.exceptions import ConfigError, InputError, SingularityError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "fivebar_planar"


def example_with(tmp_path, old, new, count=1):
    """A copy of the five-bar example with ``old`` replaced by ``new`` in its URDF."""
    for f in EXAMPLE.iterdir():
        shutil.copy(f, tmp_path / f.name)
    urdf = tmp_path / "fivebar_planar.urdf"
    text = urdf.read_text()
    assert old in text
    urdf.write_text(text.replace(old, new, count))
    return tmp_path / "fivebar_planar.toml"


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('<mass value="0.05"/>', '<mass value="-0.05"/>', "link 'proximal_a' has a negative mass (-0.05 kg)"),
        ('<mass value="0.05"/>', '<mass value="nan"/>', "link 'proximal_a': mass value='nan' is not a finite number"),
        ('izz="4.2e-5"', 'izz="-4.2e-5"', "link 'proximal_a' has an inertia that is not a rigid body's"),
        ('iyy="4.2e-5"', 'iyy="1e-3"', "link 'proximal_a' has an inertia that is not a rigid body's"),  # triangle
        ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', "has axis xyz='0 0 0': an axis must be three finite numbers"),
    ],
)
def test_urdf_physics_is_checked(tmp_path, old, new, message):
    loops = example_with(tmp_path, old, new)
    with pytest.raises(ModelError, match=None) as info:
        Mechanism.from_urdf(None, loops=loops)
    assert message in str(info.value) and str(tmp_path / "fivebar_planar.urdf") in str(info.value)
    result = CliRunner().invoke(main, ["model", "--loops", str(loops)])
    assert result.exit_code == 1 and result.stderr.startswith("Error: ") and message in result.stderr


def test_the_shipped_urdfs_pass_the_physics_check(mech):
    from haptic_pin.model import check_urdf_physics

    check_urdf_physics(mech.urdf_path)
    check_urdf_physics(EXAMPLE / "fivebar_planar.urdf")


def test_singular_task_jacobian_raises_singularity_error_with_the_pose(mech):
    from haptic_pin import dynamics

    state = mech.state(mech.home, np.zeros(5))
    singular = state._replace(jacobian=np.zeros((5, 5)))
    with pytest.raises(SingularityError) as info:
        dynamics.task_space_terms(mech.model, mech.data, singular)
    err = info.value
    assert isinstance(err, HapticError) and isinstance(err, np.linalg.LinAlgError)
    np.testing.assert_array_equal(err.q, state.q)
    np.testing.assert_array_equal(err.position, state.position_tool_in_world)
    assert "task Jacobian is singular at q = [" in str(err)


def test_workspace_report_counts_a_singular_pose(mech, monkeypatch):
    from haptic_pin import design

    calls = {"n": 0}
    real = Mechanism.task_dynamics

    def sometimes_singular(self, q_ind, v_ind):
        calls["n"] += 1
        if calls["n"] == 2:
            raise SingularityError("singular", q=None)
        return real(self, q_ind, v_ind)

    monkeypatch.setattr(Mechanism, "task_dynamics", sometimes_singular)
    report = design.workspace_report(mech, points=2)
    monkeypatch.undo()
    plain = design.workspace_report(mech, points=2)
    assert report.n_unreachable == plain.n_unreachable + 1


def test_stability_errors_are_haptic_errors():
    from haptic_pin.stability import TABLE_1, root_locus
    from haptic_pin.stability.margins import affine_polynomials
    from haptic_pin.stability.routh import routh

    with pytest.raises(InputError):
        routh([1.0, np.nan, 2.0])
    with pytest.raises(InputError):
        routh([0.0, 0.0])
    with pytest.raises(ConfigError):
        root_locus(TABLE_1, "paper", "sideways")
    with pytest.raises(ConfigError):
        affine_polynomials(lambda x: np.array([1.0, x * x, 1.0]))


def test_environment_errors_are_config_errors():
    from haptic_pin.environment import UrethraPath, VirtualEnvironment

    with pytest.raises(ConfigError):
        UrethraPath(a=(0.0, 0.0), b=(0.0, 0.0))
    with pytest.raises(ConfigError):
        VirtualEnvironment(stiffness=(1.0, -1.0, 0.0, 0.0, 0.0))


def test_one_det_for_both_stability_modules():
    """margins' Hurwitz determinants are loop's polynomial determinant; checked against
    numpy's determinant of the Hurwitz matrix at sample values of k."""
    from haptic_pin.stability import margins
    from haptic_pin.stability.loop import polynomial_det

    assert not hasattr(margins, "_det_poly") and margins.polynomial_det is polynomial_det
    p0, p1 = np.array([1.0, 3.0, 2.0, 5.0, 1.0]), np.array([0.0, 0.0, 1.0, 0.5, 2.0])
    conditions = dict(margins.hurwitz_conditions(p0, p1))
    for k in (0.0, 0.7, 3.0):
        a = p0 + k * p1  # a_4 .. a_0
        hurwitz3 = np.array([[a[1], a[3], 0.0], [a[0], a[2], a[4]], [0.0, a[1], a[3]]])
        assert conditions["Delta_3"](k) == pytest.approx(np.linalg.det(hurwitz3))


def test_dir_lists_the_lazy_names():
    names = dir(haptic_pin)
    for name in ("Mechanism", "simulate", "FULL_SCALE", "TASK_AXES", "SimulationConfig", "HapticError"):
        assert name in names


def test_reprs(mech):
    from haptic_pin.simulation import SimulationConfig, simulate
    from haptic_pin.stability import TABLE_1

    assert repr(mech).startswith("Mechanism('fivebar_haptic.urdf', 5 independent joints ['motor_left'")
    assert repr(TABLE_1).startswith("LoopParameters(M=0.27, B=0.2")
    result = simulate(SimulationConfig.ideal(control="open").replace({"session": {"duration": 0.2}}), mech)
    assert (
        repr(result) == "SimulationResult(replay, 0.2 s at 1000 Hz, loops=['open_loop'], session='generated(seed=0)')"
    )
    assert repr(result.loops["open_loop"]) == "LoopResult('open_loop', 201 samples)"
    assert "steady mean" in repr(result.loops["open_loop"].table)


def test_state_arrays_are_read_only(mech):
    state = mech.state(mech.home, np.zeros(5))
    for array in (state.q, state.v, state.S, state.jacobian, state.position_tool_in_world):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    again = mech.state(mech.home, np.zeros(5))  # the next state is fresh: nothing shared was frozen
    np.testing.assert_array_equal(again.q, state.q)


def test_one_full_scale_and_one_tuple_of_axis_names():
    from haptic_pin import design, environment, session, taskspace
    from haptic_pin.simulation import metrics, output

    assert environment.FULL_SCALE is taskspace.FULL_SCALE is design.PEAK_WRENCH is haptic_pin.FULL_SCALE
    assert not taskspace.FULL_SCALE.flags.writeable
    assert haptic_pin.TASK_AXES is taskspace.TASK_AXES and session.CSV_COLUMNS == ("t", *taskspace.TASK_AXES)
    assert metrics.AXES is taskspace.WRENCH_AXES == ("fx", "fy", "tx", "ty", "tz")
    assert output.CSV_COLUMNS is session.CSV_COLUMNS


def test_one_json_cleaner():
    from haptic_pin._json import to_json
    from haptic_pin.cli import _common
    from haptic_pin.simulation import output

    assert _common.to_json is to_json and output.to_json is to_json
    data = {"a": np.array([1.0, np.nan]), "b": np.float32(np.inf), 3: np.int64(2), "c": (np.bool_(True),)}
    assert json.loads(to_json(data)) == {"a": [1.0, None], "b": None, "3": 2, "c": [True]}


def test_metrics_table_has_the_same_json(mech):
    from haptic_pin.simulation import AxisMetrics, SimulationConfig, simulate

    result = simulate(SimulationConfig().replace({"control": "open", "session": {"duration": 0.3}}), mech)
    loop = result.loops["open_loop"]
    table = loop.table
    assert isinstance(table["fx"], AxisMetrics) and len(table) == 5
    assert table.to_dict() == loop.metrics
    assert table["ty"].rms == loop.metrics["ty"]["rms"]
    np.testing.assert_array_equal(table.column("max_abs"), [loop.metrics[a]["max_abs"] for a in loop.metrics])


def test_force_error_figures_explain_the_dotted_lines(mech):
    import matplotlib

    matplotlib.use("Agg")
    from haptic_pin.simulation import SimulationConfig, simulate
    from haptic_pin.simulation.plots import plot_force_errors
    from haptic_pin.taskspace import FULL_SCALE

    result = simulate(SimulationConfig().replace({"control": "open", "session": {"duration": 0.2}}), mech)
    fig = plot_force_errors(result.loops["open_loop"], result.time, "8")
    first = fig.axes[0]
    assert [t.get_text() for t in first.get_legend().get_texts()] == ["±5 % of full scale"]
    dotted = [line for line in first.get_lines() if line.get_linestyle() == ":"]
    assert sorted(line.get_ydata()[0] for line in dotted) == pytest.approx(
        [-0.05 * FULL_SCALE[0], 0.05 * FULL_SCALE[0]]
    )


def test_the_example_outside_the_repository_root_says_where_it_is(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, ["model", "--loops", "examples/fivebar_planar/fivebar_planar.toml"])
    assert result.exit_code == 1 and "not installed with the package: run from the repository's root" in result.stderr
    monkeypatch.chdir(EXAMPLE.parents[1])  # from the root it works
    assert CliRunner().invoke(main, ["model", "--loops", "examples/fivebar_planar/fivebar_planar.toml"]).exit_code == 0
