"""The delta haptic device example (examples/delta): its closed chain against the delta's closed-form
kinematics (Clavel's sphere intersection and the per-leg inverse), J against finite differences,
the kernel against the Python reference, gravity against the potential energy's gradient, and the
task-space declaration's errors."""

from pathlib import Path

import numpy as np
import pytest

from haptic_pin import Mechanism, ModelError
from haptic_pin.sidecar import load_spec

ROOT = Path(__file__).resolve().parents[1]
DELTA = ROOT / "examples" / "delta" / "delta.toml"
# geometry declared in examples/delta/delta.urdf (its header comment)
R, r, LA, LB = 0.080, 0.030, 0.100, 0.170
FD_STEP = 1e-6  # [rad]
FD_TOL = 1e-7  # central differences at 1e-6: error ~ h^2 |f'''| ~ 1e-12, round-off ~ 1e-16 / 1e-6


def _leg(i):
    phi = 2.0 * np.pi * i / 3.0
    return np.array([np.cos(phi), np.sin(phi), 0.0]), np.array([-np.sin(phi), np.cos(phi), 0.0])


def forward_closed_form(theta):
    """Platform point [m] by the intersection of the three spheres of radius L_b centred at the
    elbows moved by -r u_i (the solution above the elbows)."""
    z = np.array([0.0, 0.0, 1.0])
    centres = np.array([(R - r + LA * np.cos(t)) * _leg(i)[0] + LA * np.sin(t) * z for i, t in enumerate(theta)])
    c1, c2, c3 = centres
    ex = (c2 - c1) / np.linalg.norm(c2 - c1)
    i_ = ex @ (c3 - c1)
    ey = c3 - c1 - i_ * ex
    ey /= np.linalg.norm(ey)
    ez = np.cross(ex, ey)
    d, j = np.linalg.norm(c2 - c1), ey @ (c3 - c1)
    x = d / 2.0
    y = (i_**2 + j**2) / (2.0 * j) - i_ * x / j
    h = np.sqrt(LB**2 - x**2 - y**2)
    candidates = [c1 + x * ex + y * ey + s * h * ez for s in (1.0, -1.0)]
    return max(candidates, key=lambda p: p[2])


def inverse_closed_form(p):
    """Motor angles [rad] of a platform point (elbows out), leg by leg."""
    out = []
    for i in range(3):
        u, t = _leg(i)
        a, b, c = p @ u + r - R, p @ t, p[2]
        k = (a * a + b * b + c * c + LA * LA - LB * LB) / (2.0 * LA)
        base, spread = np.arctan2(c, a), np.arccos(k / np.hypot(a, c))
        out.append(max((base + spread, base - spread), key=np.cos))
    return np.array(out)


@pytest.fixture(scope="module", params=["kernel", "python"])
def delta(request):
    return Mechanism.from_urdf(None, loops=DELTA, backend=request.param)


def _poses(mech, n=6, seed=1):
    rng = np.random.default_rng(seed)
    return [mech.home + rng.uniform(-0.3, 0.3, 3) for _ in range(n)]


def test_loads_with_a_three_translation_task(delta):
    assert delta.task.axes == ("x", "y", "z") and delta.n_ind == 3 and len(delta.loop_links) == 3
    assert np.allclose(delta.task_coordinates(delta.home), [0.0, 0.0, 0.14], atol=1e-12)
    np.testing.assert_allclose(delta.task.full_scale, [8.9, 8.9, 8.9])


def test_loop_closure_against_the_sphere_intersection(delta):
    for q_ind in _poses(delta):
        np.testing.assert_allclose(delta.task_coordinates(q_ind), forward_closed_form(q_ind), atol=1e-12)
        _, rotation = delta.tool_pose(q_ind)
        np.testing.assert_allclose(rotation, np.eye(3), atol=1e-14)  # the platform translates


def test_inverse_kinematics_against_the_closed_form(delta):
    rng = np.random.default_rng(2)
    for _ in range(6):
        p = np.array([0.0, 0.0, 0.14]) + rng.uniform(-0.05, 0.05, 3)
        np.testing.assert_allclose(delta.inverse_kinematics(p), inverse_closed_form(p), atol=1e-10)


def test_jacobian_and_jdot_v_against_finite_differences(delta):
    rng = np.random.default_rng(3)
    for q_ind in _poses(delta, 4):
        st = delta.state(q_ind, rng.normal(size=3))
        fd = np.column_stack([
            (delta.task_coordinates(q_ind + FD_STEP * e) - delta.task_coordinates(q_ind - FD_STEP * e)) / (2 * FD_STEP)
            for e in np.eye(3)
        ])
        np.testing.assert_allclose(st.jacobian, fd, atol=FD_TOL)
        v = st.v[delta.chain.idx_ind]
        j_plus = delta.state(q_ind + FD_STEP * v, v).jacobian
        j_minus = delta.state(q_ind - FD_STEP * v, v).jacobian
        np.testing.assert_allclose(st.jacobian_dot_v, (j_plus - j_minus) @ v / (2 * FD_STEP), atol=FD_TOL)


def test_kernel_against_the_python_reference():
    kernel = Mechanism.from_urdf(None, loops=DELTA, backend="kernel")
    python = Mechanism.from_urdf(None, loops=DELTA, backend="python")
    rng = np.random.default_rng(4)
    for q_ind in _poses(kernel):
        v, a = rng.normal(size=3), rng.normal(size=3)
        tau_k, tau_p = kernel.inverse_dynamics(q_ind, v, a), python.inverse_dynamics(q_ind, v, a)
        np.testing.assert_allclose(tau_k, tau_p, rtol=1e-10, atol=1e-12)
        for x, y in zip(kernel.task_dynamics(q_ind, v), python.task_dynamics(q_ind, v)):
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12)
        # forward dynamics inverts the inverse dynamics
        np.testing.assert_allclose(kernel.forward_dynamics(q_ind, v, tau_k), a, rtol=1e-9, atol=1e-10)


def test_gravity_is_the_gradient_of_the_potential_energy(delta):
    for q_ind in _poses(delta, 3):
        grad = np.array([
            (delta.potential_energy(q_ind + FD_STEP * e) - delta.potential_energy(q_ind - FD_STEP * e)) / (2 * FD_STEP)
            for e in np.eye(3)
        ])
        np.testing.assert_allclose(delta.gravity(q_ind), grad, atol=1e-8)


def test_a_task_row_the_mechanism_cannot_move_along_is_named(tmp_path):
    text = DELTA.read_text().replace('{ name = "z", translation = [0, 0, 1], wrench = "fz", full_scale = 8.9 }',
                                     '{ name = "rz", rotation = "z", wrench = "tz", full_scale = 0.1 }')
    text = text.replace('workspace_centre = [0.0, 0.0, 0.14]', 'workspace_centre = [0.0, 0.0]')
    text = text.replace('workspace_size = [0.1, 0.1, 0.1]', 'workspace_size = [0.1, 0.1]')
    text = text.replace('urdf = "delta.urdf"', f'urdf = "{DELTA.parent / "delta.urdf"}"')
    spec = tmp_path / "rz.toml"
    spec.write_text(text)
    with pytest.raises(ModelError, match="cannot move along task row 'rz'"):
        Mechanism.from_urdf(None, loops=spec)


@pytest.mark.parametrize(
    "row, message",
    [
        ('{ name = "x", translation = [0, 0, 0], full_scale = 1 }', r"translation must be a world direction"),
        ('{ name = "x", rotation = "w", full_scale = 1 }', r"rotation must be 'x', 'y' or 'z', got 'w'"),
        ('{ name = "x", translation = [1, 0, 0], full_scale = -1 }', r"full_scale must be a finite number > 0"),
        ('{ name = "x", full_scale = 1 }', r"exactly one of 'translation' or 'rotation'"),
    ],
)
def test_malformed_task_rows_are_one_line_errors(tmp_path, row, message):
    spec = tmp_path / "bad.toml"
    spec.write_text(f'[independent]\njoints = ["a"]\n[task]\nrows = [{row}]\n')
    with pytest.raises(ModelError, match=message) as info:
        load_spec(spec)
    assert "\n" not in str(info.value) and f"{spec}: task.rows[0]" in str(info.value)


# ---------------------------------------------------------------- simulate and stability on the delta
SIM = ROOT / "examples" / "delta" / "delta_sim.toml"


def test_the_wall_renders_its_closed_form_on_the_translation_rows():
    from haptic_pin.environment import VirtualWall

    mech = Mechanism.from_urdf(None, loops=DELTA)
    normal = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    wall = VirtualWall(stiffness=3000.0, damping=2.0, point=(0.0, 0.0, 0.12), normal=tuple(normal)).for_task(mech.task)
    p, v = np.array([0.002, 0.0, 0.116]), np.array([0.0, 0.0, -0.05])
    depth = (np.array([0.0, 0.0, 0.12]) - p) @ normal
    assert depth > 0
    np.testing.assert_allclose(wall.wrench(p, None, v), (3000.0 * depth - 2.0 * normal @ v) * normal, rtol=1e-12)
    np.testing.assert_array_equal(wall.wrench(np.array([0.0, 0.0, 0.13]), None, v), np.zeros(3))  # outside


def test_replay_and_coupled_runs_on_the_delta_against_a_wall():
    from haptic_pin.config import load_config
    from haptic_pin.simulation import simulate

    mech = Mechanism.from_urdf(None, loops=DELTA)
    config = load_config(SIM).replace({"session": {"duration": 1.0}})
    for mode in ("replay", "coupled"):
        result = simulate(config.replace({"mode": mode}), mech)
        assert set(result.loops["closed_loop"].metrics) == {"fx", "fy", "fz"}
        assert all(loop.diverged_at is None for loop in result.loops.values())
        f_des = result.loops["closed_loop"].f_des
        assert np.abs(f_des[:, 2]).max() > 0.5 and np.abs(f_des[:, :2]).max() == 0.0  # the floor pushes up only
        if mode == "replay":  # the force loop corrects what open loop leaves
            open_rms = result.loops["open_loop"].metrics["fz"]["rms"]
            assert result.loops["closed_loop"].metrics["fz"]["rms"] < open_rms


def test_the_urethra_environment_is_refused_on_the_delta_in_one_line():
    from haptic_pin import ConfigError
    from haptic_pin.simulation import SimulationConfig, simulate

    with pytest.raises(ConfigError, match="urethra environment renders on the paper's five task rows"):
        simulate(SimulationConfig.ideal(), Mechanism.from_urdf(None, loops=DELTA))


def test_predictive_stability_on_the_delta_agrees_with_the_simulation():
    """k_max of the linearised loop that runs on the delta pressing into the wall: the spectral
    radius crosses 1 there (the affine family A(k) against the bisection's k)."""
    from haptic_pin.config import load_config
    from haptic_pin.stability.predictive import predict

    mech = Mechanism.from_urdf(None, loops=DELTA)
    config = load_config(SIM)
    p = predict(config, mech, refine=False)
    assert p.k_max_sampled is not None and 0.0 < p.k_max_sampled < 20000.0
    assert p.unstable_mode["axis"] in ("fx", "fy", "fz")
    lin = p.linearised
    assert lin.radius(np.array([0.9 * p.k_max_sampled]))[0] < 1.0 < lin.radius(np.array([1.1 * p.k_max_sampled]))[0]


# ---------------------------------------------------------------- the command line and the passivity layer
def _cli(*args):
    import json

    from click.testing import CliRunner

    from haptic_pin.cli.main import main

    result = CliRunner().invoke(main, list(args))
    assert "Traceback" not in result.output
    return result, (json.loads(result.stdout) if result.exit_code == 0 and "--json" in args else None)


@pytest.mark.slow
def test_stability_cli_on_the_delta_agrees_with_its_1dof_reduction_and_zwidth():
    """`haptic stability --loops delta --config delta_sim --zwidth --json`: k_max of the 3-row loop
    that runs against the 1-dof reduction along the wall's normal (a second derivation: the task
    inertia, the law and its filters in one dof), and the Z-width's b = 0 end against it."""
    result, data = _cli("stability", "--loops", str(DELTA), "--config", str(SIM), "--zwidth", "--json",
                        "--configured-hand")
    assert result.exit_code == 0, result.output
    assert data["task"] == ["x", "y", "z"] and data["environment"] == "wall"
    k_max = data["loop_that_runs"]["k_max_sampled"]
    assert data["loop_that_runs"]["unstable_mode"]["axis"] == "fz"  # the wall's normal
    assert data["reduced"]["k_max_sampled"] == pytest.approx(k_max, rel=0.05)
    z = data["zwidth"]["k_max_sampled"]
    assert z[0] == pytest.approx(k_max, rel=0.01)  # (the prediction refines its equilibrium at k_max)
    assert all(b >= a for a, b in zip(z, z[1:]) if a is not None and b is not None)  # damping widens it


@pytest.mark.parametrize("args, code, words", [
    (["--pose", "0,0,0.14,0,0"], 2, "3 task coordinates"),
    (["--amplitude", "-1"], 2, ""),
])
def test_stability_cli_on_the_delta_refuses_paper_only_options_in_one_line(args, code, words):
    result, _ = _cli("stability", "--loops", str(DELTA), "--config", str(SIM), "--no-plots", *args)
    assert result.exit_code == code and words in result.output
    assert len(result.output.strip().splitlines()) <= 3  # (click's usage lines for exit code 2)


def test_stability_cli_on_the_delta_without_a_config_names_what_is_missing():
    result, _ = _cli("stability", "--loops", str(DELTA), "--no-plots")
    assert result.exit_code == 1 and "--config" in result.output and len(result.output.strip().splitlines()) == 1


@pytest.mark.slow
def test_stiffness_map_over_the_delta_wall_against_the_1dof_reduction():
    """`--workspace` on the delta's floor: k_max at each corner of the x, y grid (the tool 1 mm
    into the wall there) against the 1-dof reduction along the wall's normal at that pose (a
    second derivation); a sphere has no map (one-line error)."""
    from haptic_pin import ConfigError
    from haptic_pin.config import load_config
    from haptic_pin.stability.predictive import stiffness_map
    from haptic_pin.stability.reduced import reduced_loop

    result, data = _cli("stability", "--loops", str(DELTA), "--config", str(SIM), "--configured-hand", "--workspace",
                        "--grid", "2", "--json")
    assert result.exit_code == 0, result.output
    ws = data["workspace"]
    assert ws["coordinates"] == ["x", "y"] and ws["minimum"] == min(min(row) for row in ws["k_max"])
    mech, config = Mechanism.from_urdf(None, loops=DELTA), load_config(SIM)
    for i, y in enumerate(ws["y"]):
        for j, x in enumerate(ws["x"]):
            reduced = reduced_loop(config, mech, [x, y, 0.119]).k_max_sampled(b=0.0, k_hi=2e4)
            assert ws["k_max"][i][j] == pytest.approx(reduced, rel=0.05)
    with pytest.raises(ConfigError, match="not a sphere"):
        stiffness_map(config.replace({"environment": {"type": "sphere"}}), mech, 2, 2)


def test_pressing_session_ramps_the_hand_into_the_wall_from_its_surface():
    from haptic_pin.config import load_config
    from haptic_pin.stability.predictive import pressing_session

    mech = Mechanism.from_urdf(None, loops=DELTA)
    session = pressing_session(load_config(SIM), [0.01, -0.02, 0.119], 0.003, 1.0, 0.5, task=mech.task)
    np.testing.assert_allclose(session.pose[0], [0.01, -0.02, 0.12], atol=1e-15)  # at the floor z = 0.12 m
    np.testing.assert_allclose(session.pose[500:], np.tile([0.01, -0.02, 0.117], (501, 1)), atol=1e-15)
    step = np.abs(np.diff(session.pose[:, 2])).max()  # [m per period]: the minimum-jerk peak speed 1.875 d / t_ramp
    assert np.all(np.diff(session.pose[:, 2]) <= 0) and step == pytest.approx(1.875 * 0.003 / 0.5 * 1e-3, rel=1e-3)


def test_still_session_moves_the_hand_along_the_walls_normal():
    from haptic_pin.config import load_config
    from haptic_pin.stability.predictive import still_session

    mech = Mechanism.from_urdf(None, loops=DELTA)
    pose = np.array([0.01, -0.02, 0.119])
    session = still_session(load_config(SIM), pose, -0.002, 0.01, task=mech.task)
    np.testing.assert_allclose(session.pose - pose, np.tile([0.0, 0.0, -0.002], (len(session.time), 1)), atol=1e-15)


def test_passivity_layer_on_the_delta_task_sizes_its_rows_by_the_task():
    """The port's rows are the task's (x, y, z), the default damping limit the full scale at
    0.1 m/s; a port on z alone neither observes nor damps x and y; names the task lacks and a
    damping limit of another length are one-line errors; and the energy the controller expects
    stays >= 0 unless the damping hit its limit (as on the paper's five rows)."""
    from haptic_pin import ConfigError
    from haptic_pin.passivity import PassivityConfig, PassivityLayer

    task = Mechanism.from_urdf(None, loops=DELTA).task
    layer = PassivityLayer(PassivityConfig(mode="axis"), 1e-3, task=task)
    np.testing.assert_allclose(layer.limit, task.full_scale / 0.1)
    assert len(layer.energy) == 3
    rng = np.random.default_rng(1)
    for axes in (None, ("z",)):
        layer = PassivityLayer(PassivityConfig(mode="port", axes=axes), 1e-3, task=task)
        outside = ~np.isin(task.axes, axes or task.axes)
        q = np.zeros(3)
        for _ in range(1000):
            q = q + rng.normal(scale=1e-4, size=3)
            out = layer.apply(np.zeros(3), rng.normal(scale=2.0, size=3), np.eye(3), q)
            assert out.shape == (3,) and np.all(layer.added[outside] == 0) and np.all(layer.alpha >= 0)
            clipped = np.any(layer.alpha[~outside] >= layer.limit[~outside] - 1e-12)
            assert clipped or np.all(layer.expected >= -1e-12)
    with pytest.raises(ConfigError, match="not rows of the device's task"):
        PassivityLayer(PassivityConfig(mode="port", axes=("x", "rz")), 1e-3, task=task)
    with pytest.raises(ConfigError, match="5 values for the task's 3 rows"):
        PassivityLayer(PassivityConfig(mode="port", damping_limit=(1.0,) * 5), 1e-3, task=task)


@pytest.mark.slow
def test_passivity_layer_damps_the_delta_on_a_wall_beyond_its_k_max():
    """3000 N/m on the delta with the default law is beyond k_max (predicted |z| > 1): the hand
    pressing slowly 3 mm into the wall (a ramp over 0.5 s, then still) makes an oscillation that
    grows into a limit cycle; the port layer on x, y, z holds it at a few % of that. (Coulomb
    friction off: it holds the slowly pressed hand's small oscillation -- the small-signal
    prediction is a lower bound with it --, and the hand put into the wall at once, as this test
    did before, made the tool bounce off: a transient, not the loop's growth.)"""
    from haptic_pin.config import load_config
    from haptic_pin.simulation import simulate
    from haptic_pin.stability.predictive import predict, pressing_session

    mech = Mechanism.from_urdf(None, loops=DELTA)
    config = load_config(SIM).replace({"control": "closed", "device": {"coulomb_friction": [0.0] * 3}})
    p = predict(config, mech, refine=False)
    assert not p.stable
    session = pressing_session(config, p.operating_point.pose, 0.003, 2.5, 0.5, task=mech.task)
    speeds = {}
    for mode in ("off", "port"):
        loop = simulate(config.replace({"passivity": {"mode": mode}}), mech, session).loops["closed_loop"]
        assert loop.diverged_at is None
        speed = np.abs(np.diff(loop.q, axis=0)).max(axis=1)  # [rad per period]
        speeds[mode] = (speed[500:1000].max(), speed[-500:].max())  # (after the ramp, and the last 0.5 s)
    assert speeds["off"][1] > 0.5 * speeds["off"][0] > 1e-4  # sustained: a limit cycle [rad per period]
    assert speeds["port"][1] < 0.05 * speeds["off"][1]  # held


@pytest.mark.slow
def test_simulate_cli_on_the_delta_draws_its_figures_on_the_task_rows(tmp_path):
    """The figures and the CSV of a delta run are on its rows fx, fy, fz (not skipped): one
    panel per row in Figs. 7/10, the CSV header naming the task's coordinates and wrenches, and
    Fig. 5's depth into the wall equal to the wall's closed form on the session."""
    import matplotlib.image

    out = tmp_path / "run"
    result, data = _cli("simulate", "--loops", str(DELTA), "--config", str(SIM), "--duration", "0.5",
                        "--control", "closed", "--out", str(out), "--json")
    assert result.exit_code == 0, result.output
    for name in ("fig05_path.png", "fig06_actuator_angles.png", "fig07_desired_forces.png",
                 "fig10_closed_loop_errors.png"):
        assert matplotlib.image.imread(out / name).shape[0] > 100
    header = (out / "timeseries_closed_loop.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "x", "y", "z"] and "error_fz" in header and "error_tx" not in header

    from haptic_pin.config import load_config
    from haptic_pin.simulation import simulate
    from haptic_pin.simulation.plots import plot_contact_path, plot_force_errors

    mech = Mechanism.from_urdf(None, loops=DELTA)
    run = simulate(load_config(SIM).replace({"session": {"duration": 0.3}, "control": "closed"}), mech)
    fig = plot_force_errors(run.loops["closed_loop"], run.time, "10", run.task)
    assert [ax.get_ylabel() for ax in fig.axes] == ["error fx [N]", "error fy [N]", "error fz [N]"]
    depth = plot_contact_path(run).axes[1].lines[0].get_ydata()
    np.testing.assert_allclose(depth, 1e3 * (0.12 - run.session.pose[:, 2]), atol=1e-9)  # the floor z = 0.12 m


@pytest.mark.parametrize("k", [3000.0, 5000.0])
@pytest.mark.slow
def test_the_tuned_delta_law_renders_the_chai3d_presets_and_the_default_law_does_not(k):
    """examples/delta/delta_wall_3000.toml (`haptic tune --target 3000 --robust` on the delta: no
    inertia feed-forward, K_p = 1.5, K_i = 15 1/s) at the CHAI3D presets 3000 and 5000 N/m: the
    linearised loop that runs is stable (and stays so with the hand's grip /4), and the
    nonlinear coupled run with every imperfection (Coulomb friction, quantised encoders, noise,
    the current limit), the hand pressed 2 mm into the wall, settles; the paper's default law
    (predicted unstable there) keeps bouncing on the wall."""
    from haptic_pin.config import load_config
    from haptic_pin.simulation import simulate
    from haptic_pin.stability.predictive import predict, still_session

    mech = Mechanism.from_urdf(None, loops=DELTA)
    tuned = load_config(ROOT / "examples" / "delta" / "delta_wall_3000.toml").replace({"environment": {"stiffness": k}})
    default = load_config(SIM).replace({"control": "closed", "environment": {"stiffness": k}})
    pose = predict(default, mech, refine=False).operating_point.pose
    light = {"hand": {"stiffness": [75.0] * 3, "damping": [1.0] * 3}}
    assert predict(tuned, mech, pose, refine=False).stable
    assert predict(tuned.replace(light), mech, pose, refine=False).stable
    assert not predict(default, mech, pose, refine=False).stable
    swing = {}
    for name, config in (("tuned", tuned), ("default", default)):
        loop = simulate(config, mech, still_session(config, pose, -0.002, 2.0, task=mech.task)).loops["closed_loop"]
        assert loop.diverged_at is None
        swing[name] = np.ptp(loop.f_user[-500:, 2])  # the force on the hand along the normal, last 0.5 s [N]
    assert swing["tuned"] < 0.2 * swing["default"]


def test_tune_cli_on_the_delta_without_a_config_is_a_one_line_error():
    result, _ = _cli("tune", "--loops", str(DELTA), "--target", "3000", "--json")
    assert result.exit_code == 1 and "--config" in result.output and len(result.output.strip().splitlines()) == 1


@pytest.mark.slow
def test_tune_cli_on_the_delta_writes_a_law_that_renders_the_falcon_preset(tmp_path):
    """`haptic tune --loops delta --config delta_sim --target 3000 --allow-damping --json --out`:
    the written config's margin re-derived by a fresh analysis (the equilibrium refined), its header
    naming the mechanism, and the ranking's force errors on the delta's rows fx, fy, fz. (Virtual
    damping allowed: with the handle released only it holds the contact; without it the tune
    refuses every law, test_tuning's bone case.)"""
    from haptic_pin.config import load_config
    from haptic_pin.stability.predictive import predict

    out = tmp_path / "wall.toml"
    result, data = _cli("tune", "--loops", str(DELTA), "--config", str(SIM), "--target", "3000",
                        "--allow-damping", "--duration", "0.5", "--out", str(out), "--json")
    assert result.exit_code == 0, result.output
    assert f"--loops {DELTA}" in out.read_text().splitlines()[0]
    assert set(data["candidate"]["errors"]["coupled"]) >= {"fx_rms", "fy_rms", "fz_rms"}
    config = load_config(out)
    assert config.environment.type == "wall" and config.environment.stiffness == 3000.0
    p = predict(config, Mechanism.from_urdf(None, loops=DELTA))
    assert p.stable and (p.k_max_sampled is None or p.k_max_sampled >= 1.25 * 3000.0)


def test_a_stiffness_above_the_analysed_range_warns_with_the_mode_that_grows():
    """The former tuned wall law at 1.9e5 N/m: stable over the analysed 0-20000 N/m, unstable at the
    configured k. The warning (it was a TypeError) names the range and the mode at the configured
    k; a second analysis whose range reaches that k finds the boundary between the two and the
    same spectral radius there."""
    from haptic_pin.config import load_config
    from haptic_pin.stability.predictive import predict, stability_warning

    mech = Mechanism.from_urdf(None, loops=DELTA)
    config = load_config(SIM).replace(  # (the former tuned wall law: no inertia feed-forward, K_p 1.5, K_i 15)
        {"control": "closed", "controller": {"kp": 1.5, "ki": 15.0, "inertia": "none"},
         "environment": {"stiffness": 1.9e5}})
    p = predict(config, mech, refine=False)
    assert not p.stable and p.k_max_sampled is None  # stable over the range, unstable above it
    warning = stability_warning(config, mech)
    mode = p.linearised.mode(p.k_configured)
    assert "stable to 20000 N/m, the top of the analysed range" in warning
    assert f"|z| = {mode['abs_z']:.5g}" in warning and mode["abs_z"] > 1.0
    wide = predict(config, mech, k_range=(0.0, 2.0e5), refine=False)
    assert 2.0e4 < wide.k_max_sampled < 1.9e5
    assert wide.spectral_radius == pytest.approx(p.spectral_radius, rel=1e-9)
