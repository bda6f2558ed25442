"""Force-control simulation against independent derivations: exact open-loop errors of single
imperfections (task-space dynamics of both models), the closed loop's linear recursion, the
paper's claims on a short default session, seeds, and the coupled mode."""

import warnings

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.environment import FULL_SCALE
from haptic_pin.exceptions import HapticWarning
from haptic_pin.simulation import SimulationConfig, force_error_metrics, simulate
from haptic_pin.simulation.metrics import AXES

SHORT = {"session": {"duration": 1.5}}


def _task_terms(mech, q, v, a):
    """M_m vdot + V_m + G_m at a state, from task_dynamics (the task-space form of Eq. 3)."""
    M_m, V_m, G_m, J = mech.task_dynamics(q, v)
    return M_m @ (J @ a + mech.state(q, v).jacobian_dot_v) + V_m + G_m


@pytest.fixture(scope="module")
def ideal():
    return simulate(SimulationConfig.ideal().replace(SHORT))


def test_without_imperfections_open_and_closed_loop_render_the_environment_exactly(ideal):
    for loop in ideal.loops.values():
        assert np.abs(loop.error).max() < 1e-9 * FULL_SCALE.max()
        assert np.abs(loop.f_des).max(axis=0)[1] > 1.0  # and the environment did push


def _only(overrides):
    return SimulationConfig.ideal(control="open").replace(SHORT).replace(overrides)


def test_drive_gain_error_alone_scales_the_whole_command(mech):
    """F_T = J^-T (g tau), tau = J^T (M_m vdot + V_m + G_m + F_r): e = (g - 1)(M_m vdot + V_m + G_m + F_r)."""
    result = simulate(_only({"device": {"torque_constant_scale": 0.95, "amplifier_gain_scale": 1.02}}))
    loop, traj = result.loops["open_loop"], result.trajectory
    g = 0.95 * 1.02
    for k in range(0, len(traj.time), 101):
        expected = (g - 1.0) * (_task_terms(mech, traj.q[k], traj.v[k], traj.a[k]) + loop.f_des[k])
        np.testing.assert_allclose(loop.error[k], expected, atol=1e-9)


def test_friction_alone_is_felt_through_the_jacobian(mech):
    """e = -J^-T tau_f(v), tau_f = N c tanh(v / v_s) + N^2 b v (written out here)."""
    c, b = np.array([2e-3, 1e-3, 3e-4, 2e-4, 1e-4]), np.array([3e-6, 2e-6, 1e-6, 1e-6, 1e-6])
    result = simulate(_only({"device": {"coulomb_friction": c.tolist(), "viscous_friction": b.tolist()}}))
    loop, traj = result.loops["open_loop"], result.trajectory
    ratio = np.array([a.ratio for a in mech.actuators])
    for k in range(0, len(traj.time), 101):
        tau_f = ratio * c * np.tanh(traj.v[k] / 1e-3) + ratio**2 * b * traj.v[k]
        J = mech.state(traj.q[k], traj.v[k]).jacobian
        np.testing.assert_allclose(loop.error[k], -np.linalg.solve(J.T, tau_f), atol=1e-10)


def test_mass_error_alone_is_the_difference_of_the_two_models(mech):
    result = simulate(_only({"device": {"mass_scale": 1.1}}))
    loop, traj = result.loops["open_loop"], result.trajectory
    heavy = mech.with_mass_scale(1.1)
    for k in range(0, len(traj.time), 101):
        q, v, a = traj.q[k], traj.v[k], traj.a[k]
        np.testing.assert_allclose(loop.error[k], _task_terms(mech, q, v, a) - _task_terms(heavy, q, v, a), atol=1e-9)
    # mostly the weight: ~10 % of the device's gravity along y is not compensated
    G_y = mech.task_dynamics(traj.q[0], np.zeros(5))[2][1]
    assert loop.metrics["fy"]["steady_mean"] == pytest.approx(-0.1 * G_y, rel=0.1)


@pytest.mark.parametrize("kp, ki", [(0.5, 200.0), (1.2, 100.0)])
def test_closed_loop_follows_the_sampled_loop_recursion(mech, kp, ki):
    """With exact states and an ideal sensor the plant is linear in the held command: a torque
    J(k)^T F set at sample k gives J(k+1)^-T J(k)^T F at sample k+1. So the closed loop's error
    obeys e[k+1] = e_open[k+1] + P[k+1] (-K_p e[k] + I[k]), I[k] = I[k-1] - K_i T e[k], with
    P[k+1] = J(k+1)^-T J(k)^T (from the mechanism) and e_open from the open loop. K_p = 1.2
    breaks the Jury condition K_p < 1: it must diverge."""
    config = SimulationConfig.ideal().replace(
        {"session": {"duration": 0.6}, "device": {"mass_scale": 1.1, "zero_order_hold": True}}
    )
    config = config.replace({"controller": {"kp": kp, "ki": ki, "integral_limit": 1e9}})
    with warnings.catch_warnings(record=True) as caught:  # the run warns iff Jury says unstable
        warnings.simplefilter("always")
        result = simulate(config)
    jury = [w for w in caught if issubclass(w.category, HapticWarning) and "unstable (Jury" in str(w.message)]
    assert len(jury) == (kp >= 1.0)
    traj = result.trajectory
    e_open, e_closed = result.loops["open_loop"].error, result.loops["closed_loop"].error
    jac = [mech.state(q, v).jacobian for q, v in zip(traj.q, traj.v)]
    T = 1.0 / config.rate
    e = np.empty_like(e_open)
    e[0] = e_open[0]
    integral = np.zeros(5)
    for k in range(len(e) - 1):
        integral = integral - ki * T * e[k]
        carry = np.linalg.solve(jac[k + 1].T, jac[k].T)
        e[k + 1] = e_open[k + 1] + carry @ (-kp * e[k] + integral)
    # (the unstable run is compared before its integral reaches the clamp, 1e9 x full scale)
    n = len(e) if kp < 1 else 100
    scale = np.abs(e[:n]).max(axis=0) + 1e-12
    np.testing.assert_allclose(e_closed[:n] / scale, e[:n] / scale, atol=1e-9)
    grows = np.abs(e_closed[-50:, 1]).max() > 10 * np.abs(e_open[:, 1]).max()
    assert grows == (kp >= 1.0)


@pytest.fixture(scope="module")
def default_run():
    return simulate(SimulationConfig().replace({"session": {"duration": 4.0}}))


def test_paper_claims_on_a_default_session(default_run):
    """Fig. 8: open loop 0.2-0.4 N of persistent error along x and y; Fig. 10: closed loop
    zero-mean (steady mean < 1 % FS on every axis) and a far smaller RMS."""
    open_m = default_run.loops["open_loop"].metrics
    closed_m = default_run.loops["closed_loop"].metrics
    for axis in ("fx", "fy"):
        assert 0.15 < abs(open_m[axis]["steady_mean"]) < 0.45
        assert 0.15 < open_m[axis]["rms"] < 0.45
    for axis in AXES:
        assert abs(closed_m[axis]["steady_mean_percent_fs"]) < 1.0
        assert closed_m[axis]["rms"] < 0.5 * open_m[axis]["rms"]


def test_same_seed_same_numbers_and_seeds_matter():
    config = SimulationConfig().replace({"session": {"duration": 0.6}, "control": "closed"})
    a = simulate(config).loops["closed_loop"]
    b = simulate(config).loops["closed_loop"]
    c = simulate(config.replace({"seed": 1})).loops["closed_loop"]
    np.testing.assert_array_equal(a.f_user, b.f_user)
    assert np.abs(a.f_sensor - c.f_sensor).max() > 1e-3


def test_metrics_closed_forms():
    t = np.arange(5001) / 1000.0
    error = np.zeros((len(t), 5))
    error[:, 0] = 0.2  # constant
    error[:, 1] = 4.5 * np.exp(-t / 0.1)  # settles below 2 % FS when 4.5 e^(-t/0.1) < 0.09
    error[:, 2] = np.random.default_rng(0).normal(0.0, 1e-3, len(t))  # white noise
    m = force_error_metrics(t, error, steady_start=1.0)
    assert m["fx"]["rms"] == pytest.approx(0.2) and m["fx"]["steady_mean"] == pytest.approx(0.2)
    assert m["fx"]["steady_mean_percent_fs"] == pytest.approx(100 * 0.2 / 4.5)
    assert m["fy"]["settling_time"] == pytest.approx(0.1 * np.log(50.0), abs=0.03)
    assert m["tx"]["noise_rms"] == pytest.approx(1e-3, rel=0.05)
    assert m["ty"]["settling_time"] == 0.0


def test_coupled_mode_without_imperfections_renders_the_environment():
    result = simulate(SimulationConfig.ideal(mode="coupled").replace(SHORT))
    for loop in result.loops.values():
        assert loop.diverged_at is None
        for axis in ("fx", "fy", "tx", "ty"):
            assert loop.metrics[axis]["rms_percent_fs"] < 0.5


def test_coupled_mode_default_is_stable_and_bone_stiffness_saturates():
    config = SimulationConfig().replace({"mode": "coupled", "control": "closed", "session": {"duration": 2.5}})
    soft = simulate(config).loops["closed_loop"]
    assert soft.diverged_at is None
    assert abs(soft.metrics["fy"]["steady_mean_percent_fs"]) < 1.0
    bone = simulate(config.replace({"environment": {"stiffness": [2483.0, 2483.0, 0.2, 1.2, 0.05]}}))
    loop = bone.loops["closed_loop"]
    # the lagged acceleration estimate in M_m vdot destabilises the ~12 Hz hand-device-spring
    # resonance: a limit cycle bounded by the current limit
    assert loop.saturated.mean() > 0.1
    assert loop.metrics["fy"]["rms"] > 10 * soft.metrics["fy"]["rms"]
    # with exact joint velocities and accelerations the same environment is stable
    exact = simulate(bone.config.replace({"encoder": {"counts_per_rev": [0.0] * 5}})).loops["closed_loop"]
    assert exact.saturated.mean() == 0.0 and exact.metrics["fy"]["rms"] < 0.05


def test_mechanism_argument_is_used(mech):
    other = Mechanism.default()
    result = simulate(SimulationConfig.ideal(control="open").replace({"session": {"duration": 0.6}}), mech=other)
    assert result.trajectory.q.shape == (601, 5)


def test_the_mechanism_given_is_the_controllers_model(mech):
    """A controller model 10 % heavier than the files, and a device 'mass_scale' of 1/1.1:
    the device is then exactly the files' model, which the open loop does not know."""
    heavy = mech.with_mass_scale(1.1)
    base = SimulationConfig.ideal(control="open").replace({"session": {"duration": 0.6}})
    exact = simulate(base.replace({"device": {"mass_scale": 1.0}}), mech=heavy).loops["open_loop"]
    assert np.abs(exact.error).max() < 1e-9  # device = controller's model: exact
    off = simulate(base, mech=mech).loops["open_loop"]
    wrong = simulate(base.replace({"device": {"mass_scale": 1 / 1.1}}), mech=heavy).loops["open_loop"]
    # a device lighter than the model: gravity over-compensated, the error along y turns positive
    assert wrong.metrics["fy"]["steady_mean"] > 0.1 > abs(off.metrics["fy"]["steady_mean"])


def test_drives_apply_eq7_with_the_real_gains_and_the_current_limit(mech):
    """u = tau / (K_T K_amp N) with the model's constants; i = K_amp' u clipped to +-I_peak;
    tau' = N K_T' i (written out here from the actuators)."""
    from haptic_pin.simulation import DeviceConfig
    from haptic_pin.simulation.device import Drives

    config = DeviceConfig(torque_constant_scale=0.9, amplifier_gain_scale=1.1)
    drives = Drives(mech.actuators, config)
    demand = np.array([0.2, -5.0, 0.01, -0.02, 3.0])  # joints 2 and 5 beyond their peak
    out, saturated = drives.apply(demand)
    expected = []
    for a, tau in zip(mech.actuators, demand):
        u = tau / (a.torque_constant * a.amplifier_gain * a.ratio)
        i = np.clip(1.1 * a.amplifier_gain * u, -a.peak_current, a.peak_current)
        expected.append(a.ratio * 0.9 * a.torque_constant * i)
    np.testing.assert_allclose(out, expected, rtol=1e-12)
    assert saturated and not drives.apply(0.01 * demand)[1]


def _replay_tick_by_tick(config, mech, traj):
    """The replay written out with the per-state API, one sample at a time: the estimator's
    update, the controller's state and command at each tick, and the real device's dynamics
    and J at each sample (what :func:`simulate` computes along the whole motion first)."""
    from haptic_pin.control import ClosedLoopController, OpenLoopController, computed_torque
    from haptic_pin.simulation.device import Drives, ForceSensor, JointEstimator

    period = 1.0 / config.rate
    device = mech.with_mass_scale(config.device.mass_scale)
    drives = Drives(mech.actuators, config.device)
    out = {}
    for name, seed in zip(("open_loop", "closed_loop"), np.random.SeedSequence(config.seed).spawn(2)):
        model = mech.clone()
        if name == "open_loop":
            controller = OpenLoopController(model, config.environment)
        else:
            controller = ClosedLoopController(model, config.environment, config.controller, FULL_SCALE)
        estimator = JointEstimator(config.encoder, drives.ratio, period)
        sensor = ForceSensor(config.sensor, period, np.random.default_rng(seed))
        f_user = []
        for k in range(len(traj.time)):
            q, v, a = traj.q[k], traj.v[k], traj.a[k]
            q_e, v_e, a_e = estimator.update(q, v, a)
            st = model.state(q_e, v_e, False)
            jac_inv_t = np.linalg.inv(device.state(q, v).jacobian.T)
            taken = device.inverse_dynamics(q, v, a) + drives.friction(v)
            if k == 0:  # the first command: open loop, no error yet
                f_previous = controller.desired_wrench(st, v_e)
                tau_applied, sat = drives.apply(computed_torque(model, st, a_e, f_previous))
                if not config.device.zero_order_hold:
                    reading = sensor.read(jac_inv_t @ (tau_applied - taken))
            if config.device.zero_order_hold:  # the wrench of the held command, then the new command
                wrench = jac_inv_t @ (tau_applied - taken)
                tau_cmd, _ = controller.command(st, v_e, a_e, sensor.read(wrench), sat, period)
                tau_applied, sat = drives.apply(tau_cmd)
            else:  # the command from the last reading, then its wrench at once
                tau_cmd, f_previous = controller.command(st, v_e, a_e, reading, sat, period, f_previous)
                tau_applied, sat = drives.apply(tau_cmd)
                wrench = jac_inv_t @ (tau_applied - taken)
                reading = sensor.read(wrench)
            f_user.append(wrench)
        out[name] = np.array(f_user)
    return out


@pytest.mark.parametrize("hold", [True, False], ids=["zoh", "no-hold"])
def test_replay_along_the_motion_equals_the_replay_tick_by_tick(mech, hold):
    """Every imperfection on (friction, masses, gains, limit, encoders, sensor noise and bias)."""
    config = SimulationConfig().replace({"session": {"duration": 0.8}, "device": {"zero_order_hold": hold}})
    result = simulate(config)
    expected = _replay_tick_by_tick(config, mech, result.trajectory)
    for name, loop in result.loops.items():
        assert np.abs(expected[name]).max(axis=0)[1] > 0.5  # the device did push
        np.testing.assert_allclose(loop.f_user, expected[name], rtol=0, atol=1e-11)


def test_estimator_along_a_motion_equals_its_updates(mech):
    from haptic_pin.simulation.device import Drives, JointEstimator

    config = SimulationConfig()
    traj = simulate(config.replace({"session": {"duration": 0.6}, "control": "open"})).trajectory
    ratio = Drives(mech.actuators, config.device).ratio
    one, whole = JointEstimator(config.encoder, ratio, 1e-3), JointEstimator(config.encoder, ratio, 1e-3)
    steps = [one.update(q, v, a) for q, v, a in zip(traj.q, traj.v, traj.a)]
    for part, along in zip(zip(*steps), whole.along(traj.q, traj.v, traj.a)):
        np.testing.assert_allclose(along, np.array(part), rtol=0, atol=1e-12)
    assert np.abs(whole.along(traj.q, traj.v, traj.a)[0] - traj.q).max() > 0  # it did quantise


def test_command_delay_shifts_the_open_loop_torque_in_replay():
    """Open loop does not read the sensor: with a delay of d periods the drives apply exactly
    the torque of d samples before (the first one until then)."""
    base = SimulationConfig().replace({"control": "open", "session": {"duration": 1.0}})
    plain = simulate(base).loops["open_loop"].tau
    for d in (1, 3):
        delayed = simulate(base.replace({"device": {"delay": d}})).loops["open_loop"].tau
        assert np.array_equal(delayed[d:], plain[:-d]) and np.array_equal(delayed[:d], np.repeat(plain[:1], d, axis=0))


def test_results_know_the_joint_names(mech, tmp_path):
    """Per-joint arrays carry the sidecar's joint names: by-name access, per-joint metrics in
    the summary (peak and RMS torque, recomputed here from the arrays), the names in the NPZ."""
    from haptic_pin.simulation.output import write_results

    config = SimulationConfig().replace({"session": {"duration": 0.3}, "control": "closed"})
    result = simulate(config, mech)
    loop = result.loops["closed_loop"]
    assert result.joints == loop.joints == tuple(mech.independent_joints)
    for i, name in enumerate(mech.independent_joints):
        assert np.array_equal(loop.joint(name)["tau"], loop.tau[:, i])
        assert np.array_equal(loop.joint(name)["q"], loop.q[:, i])
        row = result.summary()["closed_loop"]["joints"][name]
        assert row["peak_torque"] == np.abs(loop.tau[:, i]).max()
        assert row["rms_torque"] == pytest.approx(np.sqrt(np.mean(loop.tau[:, i] ** 2)), rel=1e-12)
    with pytest.raises(KeyError, match="motor_left"):
        loop.joint("no_such_joint")
    write_results(result, tmp_path / "out", plots=False)
    with np.load(tmp_path / "out" / "timeseries.npz") as saved:
        assert tuple(saved["joint_names"]) == result.joints
    header = (tmp_path / "out" / "timeseries_closed_loop.csv").read_text().splitlines()[0].split(",")
    assert [f"tau_{j}" for j in result.joints] == [c for c in header if c.startswith("tau_")]


def test_soft_tissue_closed_loop_tracks_the_sensor_to_its_bias(mech):
    """Replay at 331 N/m, no inertia feed-forward, every imperfection: the integral drives the
    *reading* to F_des, so the steady error F_T - F_des is minus the sensor's bias (what taring
    leaves, 0.2 % FS per axis) plus the law's own share; with the bias removed that share is
    below 0.03 % FS on every axis, and the RMS on x, y below 0.03 N."""
    config = SimulationConfig().replace({"control": "closed", "controller": {"inertia": "none"}})
    bias = np.asarray(config.sensor.bias) / FULL_SCALE * 100  # [% FS]
    with_bias = simulate(config, mech).loops["closed_loop"].metrics
    without = simulate(config.replace({"sensor": {"bias": [0.0] * 5}}), mech).loops["closed_loop"].metrics
    for i, axis in enumerate(AXES):
        assert abs(without[axis]["steady_mean_percent_fs"]) < 0.03
        assert with_bias[axis]["steady_mean_percent_fs"] == pytest.approx(-bias[i], abs=0.03)
    assert with_bias["fx"]["rms"] < 0.03 and with_bias["fy"]["rms"] < 0.03
