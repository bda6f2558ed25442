"""Identification: the closed-chain regressor against inverse dynamics and finite differences in
the parameters, base parameters against the full model, excitation derivatives, the fit on
noise-free data of the simulated true device, drive gains, consistency, CSV logs, and the
identified model used by the controller."""

import numpy as np
import pinocchio as pin
import pytest

from haptic_pin import DataError, IdentificationError
from haptic_pin.identification import (
    ClosedChainRegressor,
    FourierTrajectory,
    ProcessedData,
    base_parameters,
    blocked_folds,
    consistency_violations,
    design_excitation,
    drive_gains,
    fit,
    predict_torques,
    preprocess,
    random_excitation,
    random_states,
    read_log_csv,
    run_excitation,
    run_fixture_push,
    write_log_csv,
)
from haptic_pin.identification.consistency import from_log_cholesky, log_cholesky, pseudo_inertia
from haptic_pin.identification.model import IdentifiedModel, load_identified_model
from haptic_pin.simulation import SimulationConfig, simulate
from haptic_pin.simulation.device import Drives

V_S = SimulationConfig().device.friction_velocity
EXACT = 1e-10  # [-] relative to the torques' scale: the regressor is an identity, not a fit


@pytest.fixture(scope="module")
def reg(mech):
    return ClosedChainRegressor(mech, V_S)


@pytest.fixture(scope="module")
def base(reg):
    return base_parameters(reg)


@pytest.fixture(scope="module")
def states(mech):
    return random_states(mech, 15, seed=3)


def _friction(v, coulomb, viscous):
    return coulomb * np.tanh(v / V_S) + viscous * v


def test_regressor_is_inverse_dynamics_plus_friction(mech, reg, states):
    """W theta = S^T rnea(q, S v, S a + Sdot v) (Mechanism.inverse_dynamics, armature included)
    plus the Drives' friction model, at random closed states."""
    drives = Drives(mech.actuators, SimulationConfig().device)
    theta = reg.parameters(mech, drives.coulomb, drives.viscous)
    W = reg.along(*states)
    for k, (q, v, a) in enumerate(zip(*states)):
        expected = mech.inverse_dynamics(q, v, a) + drives.friction(v)
        scale = np.abs(expected).max()
        assert np.abs(W[k] @ theta - expected).max() < EXACT * scale
        assert np.abs(reg.at(q, v, a) - W[k]).max() < 1e-12 * np.abs(W[k]).max()


def test_regressor_columns_are_parameter_derivatives(mech, reg, states):
    """Each column is d tau / d theta_j, by central differences of inverse dynamics with the
    model's inertias rebuilt from perturbed parameters (pin.Inertia.FromDynamicParameters), its
    armature and the friction changed: checks the meaning and order of every parameter."""
    h = 1e-4  # [parameter units]; tau is linear in theta, so the differences are exact to rounding
    coulomb, viscous = np.full(5, 0.01), np.full(5, 1e-3)
    theta0 = reg.parameters(mech, coulomb, viscous)
    q, v, a = (x[0] for x in states)
    W = reg.at(q, v, a)
    work = mech.clone()

    def torque(theta):
        for i in range(1, work.model.njoints):
            work.model.inertias[i] = pin.Inertia.FromDynamicParameters(theta[10 * (i - 1) : 10 * i])
        n0 = reg.n_inertial
        work.model.armature[work.chain.idx_ind] = theta[n0 : n0 + 5]
        work.sync_backend()
        return work.inverse_dynamics(q, v, a) + _friction(v, theta[n0 + 5 : n0 + 10], theta[n0 + 10 :])

    for j in range(reg.n_params):
        e = np.zeros(reg.n_params)
        e[j] = h
        column = (torque(theta0 + e) - torque(theta0 - e)) / (2 * h)
        assert np.allclose(column, W[:, j], rtol=1e-6, atol=1e-7 * np.abs(W).max()), reg.names[j]


def test_base_parameters_predict_the_full_model(mech, reg, base):
    """W theta = W_b (K theta) at states not used to find the base, for random parameters; the rank
    gap is many orders wide; the unidentifiable parameters have zero columns."""
    assert base.rank == 40  # 28 inertial + 2 separable armatures + 10 friction (the paper's device)
    assert base.diagonal[base.rank - 1] > 1e6 * base.tolerance and base.diagonal[base.rank] < base.tolerance
    q, v, a = random_states(mech, 20, seed=11)
    W = reg.along(q, v, a)
    theta = np.random.default_rng(0).normal(size=reg.n_params)
    assert np.abs(base.reduce(W) @ base.from_standard(theta) - W @ theta).max() < 1e-10 * np.abs(W @ theta).max()
    names = list(reg.names)
    for name in base.unidentifiable:
        assert np.abs(W[:, :, names.index(name)]).max() < 1e-12


def test_fourier_trajectory_derivatives_and_start_at_rest():
    rng = np.random.default_rng(1)
    traj = FourierTrajectory.from_free(0.3, rng.normal(size=3), rng.normal(size=(3, 4)), rng.normal(size=(3, 4)))
    t = np.linspace(0.0, 4.0, 9)
    h = 1e-5  # [s]
    q, v, a = traj.evaluate(t)
    qp, vp, _ = traj.evaluate(t + h)
    qm, vm, _ = traj.evaluate(t - h)
    assert np.allclose((qp - qm) / (2 * h), v, atol=1e-7)
    assert np.allclose((vp - vm) / (2 * h), a, atol=1e-6)
    _, v0, a0 = traj.evaluate([0.0])
    assert np.abs(v0).max() < 1e-12 and np.abs(a0).max() < 1e-12
    q_period, _, _ = traj.evaluate([traj.period])
    assert np.allclose(q_period, q[:1], atol=1e-12)


def test_design_lowers_cond_and_stays_feasible(base):
    design = design_excitation(base, max_evaluations=60)
    assert design.cond_after <= design.cond_before
    from haptic_pin.identification.excitation import _Checker

    checker = _Checker(base, 100, 0.1, 3.0, 0.5, 0.3)
    viol, cond = checker.evaluate(design.trajectory)
    assert viol == 0.0 and cond == pytest.approx(design.cond_after, rel=1e-9)


def test_singularity_margin_is_the_same_on_both_backends():
    """The excitation's distance-to-singularity threshold, a fraction of |det| of the passive
    loop Jacobian at home, is positive and the same on the compiled and the Python closure (the
    compiled one once left it 0: the constraint never acted)."""
    from haptic_pin import Mechanism
    from haptic_pin.identification.excitation import _Checker

    margins = []
    for backend in ("kernel", "python"):
        mech = Mechanism.default(backend=backend)
        margins.append(_Checker(base_parameters(ClosedChainRegressor(mech, V_S)), 10, 0.1, 3.0, 0.5, 0.3).det_min)
    assert margins[0] > 0 and margins[0] == pytest.approx(margins[1], rel=1e-9)


@pytest.fixture(scope="module")
def ideal_config():
    """The default device (heavier links, friction, gain errors, current limit) with ideal
    encoders and an ideal F/T sensor."""
    return SimulationConfig().replace({"encoder": {"counts_per_rev": [0] * 5}, "sensor": {"noise": [0] * 5}})


def test_drive_gains_from_the_fixture_push(mech, ideal_config):
    """The static push recovers the drives' true gain K_T' K_amp' / (K_T K_amp), exactly with an
    ideal sensor and to 2e-3 with the default noisy, biased one."""
    true_gain = Drives(mech.actuators, ideal_config.device)._demand_gain
    gain, _ = drive_gains(run_fixture_push(ideal_config, mech), mech)
    assert np.abs(gain - true_gain).max() < 1e-9
    gain, sigma = drive_gains(run_fixture_push(SimulationConfig(), mech), mech)
    assert np.abs(gain - true_gain).max() < 2e-3 and np.all(sigma < 2e-3)


@pytest.mark.slow
def test_noise_free_data_give_the_true_base_parameters(mech, reg, base, ideal_config):
    """The whole chain on the simulated true device with ideal sensors: run (the coupled loop's
    plant, tracking law), gains from the fixture, WLS: base parameters within 1e-6 of K theta_true."""
    traj = random_excitation(base, seed=2)
    data = run_excitation(ideal_config, mech, traj, 5.0)
    gain, _ = drive_gains(run_fixture_push(ideal_config, mech), mech)
    result = fit(base, preprocess(data, mech, V_S, decimate=5), reg.parameters(mech), gain)
    true = mech.with_mass_scale(ideal_config.device.mass_scale)
    drives = Drives(mech.actuators, ideal_config.device)
    expected = base.from_standard(reg.parameters(true, drives.coulomb, drives.viscous))
    error = np.abs(result.theta_base - expected)
    assert np.all(error <= 1e-6 * np.abs(expected) + 1e-12), np.max(error / (np.abs(expected) + 1e-12))
    # the consistent standard parameters reproduce the same torques
    assert not consistency_violations(reg, result.theta)
    assert np.abs(result.theta_base_consistent - expected).max() < 1e-6 * np.abs(expected).max()


def test_the_excitation_runs_on_the_coupled_plant(mech, base, ideal_config, monkeypatch):
    """The excitation's physics is the coupled loop's: compiled (the kernel's RK4 + friction step)
    and in Python (CoupledLoop.physics) the same record to rounding (ideal encoders: no count to
    flip). (That the recorded acceleration is the plant's: the noise-free fit below, 1e-6.)"""
    from haptic_pin.identification import experiment

    traj = random_excitation(base, seed=2)
    compiled = run_excitation(ideal_config, mech, traj, 0.5)
    monkeypatch.setattr(experiment, "compiled_plant", lambda loop: None)
    python = run_excitation(ideal_config, mech, traj, 0.5)
    for name in ("q", "tau", "v", "a"):
        x, y = getattr(compiled, name), getattr(python, name)
        assert np.abs(x - y).max() <= 1e-9 * np.abs(y).max(), name


def _exact_data(mech, traj, t, theta, reg):
    q, v, a = traj.evaluate(t)
    tau = reg.along(q, v, a) @ theta
    return ProcessedData(t, q, v, a, tau)


@pytest.mark.slow
def test_a_joint_that_does_not_move_is_named(mech, reg, base):
    traj = random_excitation(base, seed=4)
    still = FourierTrajectory(traj.f0, traj.q0, traj.a.copy(), traj.b.copy())
    still.a[4] = 0.0
    still.b[4] = 0.0  # the roll stays at q0
    data = _exact_data(mech, still, np.linspace(0, 5, 200), reg.parameters(mech), reg)
    with pytest.raises(IdentificationError) as info:
        fit(base, data, reg.parameters(mech))
    assert any("wrist_roll" in p for p in info.value.parameters)


def test_log_cholesky_round_trip_and_consistency(mech, reg):
    theta = reg.parameters(mech)
    assert not consistency_violations(reg, theta)
    for b in range(len(reg.bodies)):
        p = theta[10 * b : 10 * b + 10]
        assert np.allclose(from_log_cholesky(log_cholesky(pseudo_inertia(p))), p, rtol=1e-9, atol=1e-15)
    bad = theta.copy()
    bad[0] = -0.01  # a negative mass
    bad[reg.n_inertial] = -1e-6  # a negative armature
    problems = consistency_violations(reg, bad)
    assert any("mass" in p for p in problems) and any("armature" in p for p in problems)


@pytest.mark.slow
def test_inconsistent_fit_is_made_consistent(mech, reg, base):
    """Noisy torques on an excitation that barely moves the wrist: the plain completion violates
    consistency; the log-Cholesky fit is consistent and fits the data nearly as well."""
    traj = random_excitation(base, seed=5)
    theta = reg.parameters(mech)
    data = _exact_data(mech, traj, np.linspace(0, 5, 300), theta, reg)
    rng = np.random.default_rng(0)
    noisy = ProcessedData(data.time, data.q, data.v, data.a, data.tau + rng.normal(0, 5e-3, data.tau.shape))
    result = fit(base, noisy, theta * 0.5, force_consistent=True)
    assert not consistency_violations(reg, result.theta)
    plain = predict_torques(base, result.theta_base, noisy)
    consistent = predict_torques(base, result.theta_base_consistent, noisy)
    rms = lambda x: np.sqrt(np.mean((x - noisy.tau) ** 2))  # noqa: E731
    assert rms(consistent) < 1.5 * rms(plain)


def test_log_csv_round_trip_and_bad_files(mech, tmp_path):
    t = np.arange(50) / 1000.0
    q = mech.home + 0.01 * np.sin(2 * np.pi * t)[:, None]
    from haptic_pin.identification import ExperimentData

    data = ExperimentData(t, q, np.sin(t)[:, None] * np.ones(5))
    path = tmp_path / "log.csv"
    write_log_csv(path, data, mech.independent_joints)
    back = read_log_csv(path, mech)
    assert np.array_equal(back.q, q) and np.array_equal(back.tau, data.tau)
    lines = path.read_text().splitlines()

    def bad(name, text):
        p = tmp_path / name
        p.write_text("\n".join(text) + "\n")
        with pytest.raises(DataError) as info:
            read_log_csv(p, mech)
        return info.value

    assert bad("missing.csv", [lines[0].replace("tau.wrist_roll", "x")] + lines[1:]).line == 1
    fields = lines[5].split(",")
    fields[3] = "nan"
    assert bad("nan.csv", lines[:5] + [",".join(fields)] + lines[6:]).line == 6
    swapped = lines[:8] + [lines[9], lines[8]] + lines[10:]
    err = bad("time.csv", swapped)
    assert err.line == 10 and "time" in str(err)
    fields = lines[20].split(",")
    fields[1] = "10.0"
    err = bad("limits.csv", lines[:20] + [",".join(fields)] + lines[21:])
    assert err.line == 21 and "motor_left" in str(err) and str(tmp_path / "limits.csv") in str(err)
    assert bad("units.csv", [lines[0].replace("[rad]", "[furlong]", 1)] + lines[1:]).line == 1


def test_controller_with_the_true_model_closes_the_open_loop_gap(mech, reg, tmp_path):
    """The hooks of simulate: the controller given the TRUE device's inertias, friction and drive
    gains (through a model file) removes the open-loop bias the nominal model leaves; with a
    neutral compensation and the nominal model the run is the plain one, bit for bit."""
    config = SimulationConfig().replace({"control": "open", "session": {"duration": 3.0}})
    true = mech.with_mass_scale(config.device.mass_scale)
    drives = Drives(mech.actuators, config.device)
    model = IdentifiedModel(
        reg.names,
        reg.parameters(true, drives.coulomb, drives.viscous),
        tuple(mech.independent_joints),
        drives._demand_gain.copy(),
        np.zeros(5),
        V_S,
        urdf=mech.urdf_path,
        loops=mech.spec.path,
    )
    model.write(tmp_path)
    loaded = load_identified_model(tmp_path)
    plain = simulate(config, mech).loops["open_loop"]
    neutral = IdentifiedModel(
        reg.names, reg.parameters(mech), model.joints, np.ones(5), np.zeros(5), V_S
    ).compensation()
    same = simulate(config, mech, controller_mech=mech, torque_compensation=neutral).loops["open_loop"]
    assert np.array_equal(same.f_user, plain.f_user)
    best = simulate(config, mech, controller_mech=loaded.mechanism(), torque_compensation=loaded.compensation())
    best = best.loops["open_loop"]
    for axis in ("fx", "fy"):
        assert abs(best.metrics[axis]["steady_mean"]) < 0.02 < abs(plain.metrics[axis]["steady_mean"])


def test_fixture_csv_round_trip_and_a_moved_pose(mech, tmp_path):
    from haptic_pin.identification import read_fixture_csv, write_fixture_csv

    pushes = run_fixture_push(SimulationConfig(), mech)
    path = tmp_path / "fixture.csv"
    write_fixture_csv(path, pushes, mech.independent_joints)
    back = read_fixture_csv(path, mech)
    assert np.array_equal(back.tau, pushes.tau) and np.array_equal(back.wrench, pushes.wrench)
    assert np.array_equal(drive_gains(back, mech)[0], drive_gains(pushes, mech)[0])
    lines = path.read_text().splitlines()
    fields = lines[3].split(",")
    fields[0] = repr(float(fields[0]) + 0.01)
    moved = tmp_path / "moved.csv"
    moved.write_text("\n".join(lines[:3] + [",".join(fields)] + lines[4:]) + "\n")
    with pytest.raises(DataError) as info:
        read_fixture_csv(moved, mech)
    assert info.value.line == 4 and "pose" in str(info.value)


# ---------------------------------------------------------------------- friction law and the choice
def _stuck(data, traj, joint, speed):
    """Fraction of the run after its first 0.5 s in which the joint is slower than ``speed``
    [rad/s] (true v) while the desired motion is faster than twice that."""
    _, v_d, _ = traj.evaluate(data.time)
    stuck = (np.abs(data.v[:, joint]) < speed) & (np.abs(v_d[:, joint]) > 2 * speed)
    return float(np.mean(stuck[data.time > 0.5]))


@pytest.mark.slow
def test_friction_feed_forward_removes_the_stick_slip(mech, base, ideal_config):
    """The friction-blind tracking law leaves the wrist roll (torque nearly all Coulomb) stuck at
    each reversal while the desired motion goes on, until the PD error reaches the Coulomb level;
    with the TRUE friction fed forward from the desired velocity it is never stuck. True
    velocities (ideal encoders); one period of the trajectory."""
    from haptic_pin.identification.model import DriveCompensation

    drives = Drives(mech.actuators, ideal_config.device)
    law = DriveCompensation(drives._demand_gain, drives.coulomb, drives.viscous, V_S)
    traj = random_excitation(base, seed=1)
    blind = run_excitation(ideal_config, mech, traj, traj.period)
    fed = run_excitation(ideal_config, mech, traj, traj.period, friction=law)
    roll = mech.independent_joints.index("wrist_roll")
    slow = 10 * V_S  # [rad/s]
    assert _stuck(blind, traj, roll, slow) > 0.05  # ~0.15 s at each of its reversals
    assert _stuck(fed, traj, roll, slow) < 1e-3
    # the law's command is the friction-blind one plus the feed-forward of the desired velocity
    _, v_d, _ = traj.evaluate(fed.time[:1])
    assert np.allclose(fed.tau[0] - blind.tau[0], law.friction(v_d[0]) / law.gain, rtol=0, atol=1e-15)


@pytest.mark.slow
def test_coulomb_level_from_the_rows_away_from_sticking(mech, reg, base):
    """A friction-blind run of the default device (quantised encoders): fitted on every row, the
    roll's Coulomb level is off (its sticking samples hold anything between -c and c); leaving
    out the rows within the filter's reach of a joint slower than 10 v_s, every drive's Coulomb
    level is within 1 % of DeviceConfig's. The rows left out are exactly those (decimation 1)."""
    config = SimulationConfig()
    drives = Drives(mech.actuators, config.device)
    blind = run_excitation(config, mech, random_excitation(base, seed=1), 5.0)
    gain = drives._demand_gain
    coulomb = {}
    for speed in (0.0, 10 * V_S):
        d = preprocess(blind, mech, V_S, cutoff=4.0, stiction_speed=speed, decimate=1)
        theta = fit(base, d, reg.parameters(mech), gain, consistent=False).theta
        coulomb[speed] = theta[reg.n_inertial + 5 : reg.n_inertial + 10]
    roll = mech.independent_joints.index("wrist_roll")
    assert np.all(np.abs(coulomb[10 * V_S] / drives.coulomb - 1.0) < 0.01), coulomb[10 * V_S] / drives.coulomb
    error = {k: abs(c[roll] / drives.coulomb[roll] - 1.0) for k, c in coulomb.items()}
    assert error[0.0] > 0.01 and error[0.0] > 2 * error[10 * V_S], error
    reach = int(round(blind.rate / 4.0))  # [samples]
    slow = np.abs(d.v) < 10 * V_S
    inner = slice(reach, len(d.time) - reach)  # (slow samples in the trimmed ends count too)
    near = np.array([slow[max(0, k - reach) : k + reach + 1].any(axis=0) for k in range(len(d.time))])
    assert d.rows is not None and np.array_equal(d.rows[inner], ~near[inner])


def test_blocked_folds_partition_and_keep_the_guard():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.015, 700))  # [s], uneven sampling
    guard = 0.3  # [s]
    folds = blocked_folds(t, 5, guard)
    tests = np.concatenate([test for test, _ in folds])
    assert np.array_equal(np.sort(tests), np.arange(len(t)))  # a partition, contiguous blocks
    for test, train in folds:
        assert np.all(np.diff(test) == 1) and len(train) > 0
        gap = np.abs(t[train][:, None] - t[test][None, :]).min()
        assert gap > guard
        near = np.setdiff1d(np.arange(len(t)), np.concatenate((test, train)))
        assert np.all(np.abs(t[near][:, None] - t[test][None, :]).min(axis=1) <= guard)
    with pytest.raises(IdentificationError):
        blocked_folds(t, 1, guard)


SHORT = dict(duration=5.0, validation_duration=5.0, max_evaluations=30)  # one 5 s period per run


@pytest.fixture(scope="module")
def identified(mech):
    from haptic_pin.identification.pipeline import identify

    return identify(SimulationConfig(), mech, **SHORT)


@pytest.mark.slow
def test_identified_friction_matches_the_configured_device(mech, identified):
    """The default device (quantised encoders, noisy F/T sensor, current limit): the Coulomb
    friction of every drive, in the tracking law's feed-forward (the friction-blind run's fit)
    and in the model, within 1 % of DeviceConfig's (x the ratio), the wrist roll's viscous
    friction within 5 %, the drive gains within 2e-3 of the true ones; the pre-processing was
    chosen (not given) and the validation error of every joint is within the issue's 5 %."""
    drives = Drives(mech.actuators, SimulationConfig().device)
    model = identified.model
    assert np.all(np.abs(model.coulomb / drives.coulomb - 1.0) < 0.01), model.coulomb / drives.coulomb
    law = identified.tracking_friction.coulomb
    assert np.all(np.abs(law / drives.coulomb - 1.0) < 0.01), law / drives.coulomb
    roll = mech.independent_joints.index("wrist_roll")
    assert abs(model.viscous[roll] / drives.viscous[roll] - 1.0) < 0.05
    assert np.abs(model.gain - drives._demand_gain).max() < 2e-3
    assert identified.selection is not None and identified.tracking_friction is not None
    assert np.all(identified.validation_error < 0.05), identified.validation_error


def _corrupting(monkeypatch, pipeline, trajectory):
    """Make pipeline.run_excitation return noise for the torques of ``trajectory``'s runs."""
    real = pipeline.run_excitation
    hits = []

    def fake(config, mech, traj, duration, *args, **kwargs):
        out = real(config, mech, traj, duration, *args, **kwargs)
        if np.array_equal(traj.a, trajectory.a) and np.array_equal(traj.b, trajectory.b):
            hits.append(duration)
            noise = np.random.default_rng(0).normal(0.0, 1e-2, out.tau.shape)
            return type(out)(out.time, out.q, noise, out.v, out.a, out.saturated, out.source)
        return out

    monkeypatch.setattr(pipeline, "run_excitation", fake)
    return hits


@pytest.mark.slow
def test_the_choice_never_reads_the_validation_run(mech, identified, monkeypatch):
    """The validation run's torques replaced by noise: the same pre-processing is chosen (the
    same scores) and the same model fitted, bit for bit; only the validation error changes."""
    from haptic_pin.identification import pipeline

    validation_traj = random_excitation(identified.fit.base, 1.0 / 5.0, 4, 0 + 1)  # identify's seed + 1
    hits = _corrupting(monkeypatch, pipeline, validation_traj)
    again = pipeline.identify(SimulationConfig(), mech, base=identified.fit.base, **SHORT)
    assert hits == [SHORT["validation_duration"]]  # the validation run, and only it, was corrupted
    assert (again.cutoff, again.sign_velocity) == (identified.cutoff, identified.sign_velocity)
    assert np.array_equal(again.selection.scores, identified.selection.scores)
    assert np.array_equal(again.model.theta, identified.model.theta)
    assert np.all(again.validation_error > 0.5)  # (noise is not predicted)


@pytest.mark.slow
def test_a_logs_choice_reads_only_its_fitted_part(mech, base, identified):
    """A device log (the simulated estimation run's record): the pre-processing is chosen by
    k-fold cross-validation of its first 70 %; the last 30 % replaced by noise changes neither
    the choice nor the model."""
    from haptic_pin.identification import ExperimentData
    from haptic_pin.identification.pipeline import identify

    raw = identified.data
    log = ExperimentData(raw.time, raw.q, raw.tau, source="log")
    cut = int(round(0.7 * len(log.time)))
    tau = log.tau.copy()
    tau[cut:] = np.random.default_rng(1).normal(0.0, 1e-2, tau[cut:].shape)
    spoiled = ExperimentData(log.time, log.q, tau, source="log")
    clean, bad = (identify(SimulationConfig(), mech, data=d, base=base) for d in (log, spoiled))
    assert "fold" in clean.selection.method
    assert (bad.cutoff, bad.sign_velocity) == (clean.cutoff, clean.sign_velocity)
    assert np.array_equal(bad.model.theta, clean.model.theta)
    assert np.all(bad.validation_error > 0.5) and np.all(clean.validation_error < 0.5)


def _hidden_truth_coverage(mech, base, truths=10, duration=5.0):
    """Coverage of the 2-sigma intervals (HAC, iid) per truth, one 5 s period of a random
    excitation each (identification.truth)."""
    from haptic_pin.identification.truth import coverage, fit_hidden_truth, hidden_truth

    hac, iid = [], []
    for seed in range(truths):
        truth = hidden_truth(mech, seed=seed)
        result, true, _ = fit_hidden_truth(mech, base, truth, random_excitation(base, seed=100 + seed), duration,
                                           cutoff=3.0, stiction_speed=0.01)
        scale = np.abs(result.theta_base) / 100.0
        hac.append(coverage(result.theta_base, result.sigma_percent * scale, true))
        iid.append(coverage(result.theta_base, result.sigma_percent_iid * scale, true))
    return np.array(hac), np.array(iid)


@pytest.fixture(scope="module")
def truth_coverage(mech, base):
    return _hidden_truth_coverage(mech, base)


@pytest.mark.slow
def test_hac_sigma_covers_more_of_the_hidden_truths(truth_coverage):
    """The sandwich (HAC) sigma of the correlated residuals covers the true base parameters of
    10 hidden truths (per-body inertias, friction, gains the estimator is not told) at least
    twice as often as the independent-residual sigma of before."""
    hac, iid = truth_coverage
    assert np.mean(hac) >= 2.0 * np.mean(iid), (hac, iid)


@pytest.mark.slow
def test_the_bootstrap_sigma_covers_the_hidden_truths(mech, base):
    """The parametric bootstrap (identification.bootstrap: the whole experiment repeated 4 times on
    the identified model, new sensor noise and encoder count grids) on 2 hidden truths, one 5 s
    period of a random excitation each: at least 85 % of the 80 true base parameters lie within
    2 sigma of the bias-corrected estimate (issue 21's target: 90-98 %; measured 94 %), and the
    intervals are not merely wide: the median |error| / sigma is that of calibrated Gaussian
    errors (0.67) within a factor 2 (the least squares' HAC sigma: 3.0 over 12 truths)."""
    from haptic_pin.identification.truth import coverage, fit_hidden_truth, hidden_truth

    covered, z = [], []
    for seed in (0, 1):
        truth = hidden_truth(mech, seed=seed)
        _, true, boot = fit_hidden_truth(mech, base, truth, random_excitation(base, seed=100 + seed), 5.0,
                                         cutoff=3.0, stiction_speed=0.01, replicates=4)
        covered.append(coverage(boot.theta_base, boot.sigma, true))
        z.append(np.abs(boot.theta_base - true) / boot.sigma)
        assert boot.replicates.shape == (4, len(true)) and np.all(boot.sigma > 0)
    assert np.mean(covered) >= 0.85, covered
    assert 0.67 / 2 < np.median(np.concatenate(z)) < 0.67 * 2, np.median(np.concatenate(z))


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the least squares' HAC sigma does not meet issue 21 item 6's target: the "
                   "errors are mostly bias (58 % over 12 truths; the bootstrap's 95 %: docs/guide/identification.md); "
                   "strict: passing means the least squares alone reaches it")
def test_sigma_is_calibrated_on_hidden_truths(truth_coverage):
    """The target: at least 85 % of the 400 true base parameters within 2 sigma (about 95 % for
    Gaussian errors)."""
    hac, _ = truth_coverage
    assert np.mean(hac) >= 0.85, hac
