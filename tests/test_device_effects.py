"""The device's effects beyond the identified model (haptic_pin.simulation.device): Stribeck
friction against its limits and the breakaway of a simulated joint, cogging against its Fourier
series over one motor revolution and in the coupled loop's dynamics, the F/T sensor's delay as an
exact shift; the compiled loop refuses each, naming it, and the Python loop runs it."""

import dataclasses

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.config import DeviceConfig, SensorConfig
from haptic_pin.simulation import SimulationConfig
from haptic_pin.simulation.coupled import CoupledLoop, Hand, HandReference
from haptic_pin.simulation.device import Drives, ForceSensor, JointEstimator
from haptic_pin.simulation.kernel_loop import unsupported_plant

ROLL = 4  # the wrist roll, the paper's device's lightest joint


@pytest.fixture(scope="module")
def mech():
    return Mechanism.default()


def _stribeck_device(s=5e-5, v_st=0.02):
    return dataclasses.replace(DeviceConfig(), stribeck_friction=(s,) * 5, stribeck_velocity=v_st)


def test_stribeck_friction_static_and_coulomb_levels(mech):
    """Just above v_s the friction is the static level N (c + s), far above v_st the Coulomb level
    N c plus the viscous term; the potential's derivative (central differences) is the friction,
    its quadrature included; off (s = 0) the friction is the default's, bit for bit."""
    config = _stribeck_device(s=5e-5, v_st=0.1)  # v_st = 100 v_s
    drives, plain = Drives(mech.actuators, config), Drives(mech.actuators, DeviceConfig())
    N = drives.ratio
    c, s = np.array(DeviceConfig().coulomb_friction) * N, 5e-5 * N
    v_s = drives.friction_velocity
    static = drives.friction(np.full(5, 10 * v_s)) - drives.viscous * 10 * v_s
    assert np.allclose(static, c + s, rtol=1e-2)  # tanh(10) ~ 1, exp(-0.01) ~ 0.99
    fast = 5 * 0.1  # [rad/s], 5 v_st
    assert np.allclose(drives.friction(np.full(5, fast)), c + drives.viscous * fast, rtol=1e-9)
    for v in (0.3 * v_s, 3 * v_s, 0.05, 0.4):
        w = np.full(5, v)
        h = 1e-7 * max(v, v_s)  # [rad/s]
        slope = (drives.friction_potential(w + h) - drives.friction_potential(w - h)) / (2 * h)
        assert np.allclose(slope, drives.friction(w), rtol=1e-6, atol=1e-12)
        assert np.allclose(drives.friction(-w), -drives.friction(w))
        dslope = (drives.friction(w + h) - drives.friction(w - h)) / (2 * h)
        assert np.allclose(drives.friction_slope(w), dslope, rtol=1e-5, atol=1e-9)
    v = np.linspace(-0.2, 0.2, 41)[:, None] * np.ones(5)
    off = Drives(mech.actuators, _stribeck_device(s=0.0))
    assert np.array_equal(off.friction(v), plain.friction(v)) and not off.has_stribeck


def _loop(mech, config, law_tau, seed=0, substeps=1):
    from tests.test_coupled import _HeldTorque

    config = config.for_joints(mech.independent_joints)
    period = 1.0 / config.rate
    drives = Drives(mech.actuators, config.device)
    estimator = JointEstimator(config.encoder, drives.ratio, period)
    sensor = ForceSensor(config.sensor, period, np.random.default_rng(seed))
    true = mech.with_mass_scale(config.device.mass_scale)
    hand = Hand(np.zeros(5), np.zeros(5), np.zeros(5))
    loop = CoupledLoop(_HeldTorque(mech.clone(), law_tau), true, drives, estimator, sensor, hand, period, substeps)
    return loop, true


def _slides(mech, device, torque):
    """Whether the roll, from rest under ``torque`` [N m] (gravity held, the other joints held),
    slides (|v| > 0.1 rad/s) within 0.3 s; ten physics steps a period (see DeviceConfig's
    stribeck_friction: the friction step resolves the falling branch when J / dt exceeds its slope)."""
    config = SimulationConfig().replace({"encoder": {"counts_per_rev": [0] * 5}, "sensor": {"noise": [0] * 5}})
    config = dataclasses.replace(config, device=device)
    loop, true = _loop(mech, config, None, substeps=10)
    q0 = mech.home.copy()
    push = np.zeros(5)
    push[ROLL] = torque
    loop.controller.tau = (true.gravity(q0) + push) / loop.drives._demand_gain
    loop.start(q0, np.zeros(5), np.zeros(5))
    reference = HandReference.still(np.zeros(2), np.eye(3))
    for _ in range(300):
        loop.physics(loop.tick(), reference)
        if abs(loop.v[ROLL]) > 0.1:
            return True
    return False


@pytest.mark.slow
def test_stribeck_breakaway_at_the_static_level(mech):
    """From rest, the roll holds (creeps) under 97 % of its static friction N (c + s) (the
    friction's maximum) and slides under 103 %; without Stribeck friction it slides already at
    103 % of the Coulomb level N c, which lies below."""
    N = mech.actuators[ROLL].ratio
    c, s = DeviceConfig().coulomb_friction[ROLL] * N, 5e-5 * N
    device = _stribeck_device(s=5e-5, v_st=0.02)
    v = np.linspace(1e-5, 0.1, 20001)[:, None] * np.ones(5)
    peak = Drives(mech.actuators, device).friction(v)[:, ROLL].max()
    assert peak == pytest.approx(c + s, rel=2e-2)
    assert not _slides(mech, device, 0.97 * peak) and _slides(mech, device, 1.03 * peak)
    assert _slides(mech, DeviceConfig(), 1.03 * c) and not _slides(mech, DeviceConfig(), 0.97 * c)


def test_cogging_over_one_motor_revolution(mech):
    """Over one revolution of each motor (q from 0 to 2 pi / N) the cogging torque has p periods
    of amplitude N A (its discrete Fourier transform: one harmonic, at p), and the coupled loop's
    dynamics take it: M (a_without - a_with) = the cogging torque at q."""
    A, p = 2e-4, 14
    device = dataclasses.replace(DeviceConfig(), cogging_torque=(A,) * 5, cogging_periods=p)
    drives = Drives(mech.actuators, device)
    for j in range(5):
        N = drives.ratio[j]
        q = np.arange(1024) / 1024 * 2 * np.pi / N
        tau = drives.cogging(np.outer(q, np.ones(5)))[:, j]
        spectrum = np.abs(np.fft.rfft(tau)) * 2 / len(q)
        assert np.argmax(spectrum) == p
        assert spectrum[p] == pytest.approx(N * A, rel=1e-9)
        assert np.delete(spectrum, p).max() < 1e-9 * N * A
    config = dataclasses.replace(SimulationConfig(), device=device)
    plain, _ = _loop(mech, SimulationConfig(), np.zeros(5))
    cog, _ = _loop(mech, config, np.zeros(5))
    q, v = mech.home + 0.01, np.full(5, 0.1)
    reference = HandReference.still(np.zeros(2), np.eye(3))
    a0, _, _, mass = plain.acceleration(q, v, np.zeros(5), reference, 0.0, friction=False)
    a1, _, _, _ = cog.acceleration(q, v, np.zeros(5), reference, 0.0, friction=False)
    assert np.allclose(mass @ (a0 - a1), drives.cogging(q), rtol=1e-8, atol=1e-12)


def test_sensor_delay_is_an_exact_shift():
    """The delayed sensor's readings are the undelayed sensor's of ``delay`` periods before, bit for
    bit (same noise stream), the first one until then."""
    rng = np.random.default_rng(0)
    wrenches = rng.normal(size=(50, 5))
    readings = {}
    for delay in (0, 3):
        sensor = ForceSensor(SensorConfig(delay=delay), 1e-3, np.random.default_rng(7))
        readings[delay] = np.array([sensor.read(w).copy() for w in wrenches])
    assert np.array_equal(readings[3][3:], readings[0][:-3])
    assert np.array_equal(readings[3][:3], np.repeat(readings[0][:1], 3, axis=0))


@pytest.mark.slow
def test_the_compiled_loop_refuses_each_effect_by_name(mech):
    """Each effect set makes the compiled plant refuse, naming its config field (the Python loop
    then runs it); unset, the compiled plant is available; a short coupled run with each effect
    runs (the Python loop) and differs from the run without."""
    from haptic_pin.simulation import simulate

    base = SimulationConfig().replace({"mode": "coupled", "control": "open", "session": {"duration": 0.1}})
    loop, _ = _loop(mech, base, np.zeros(5))
    assert unsupported_plant(loop) is None
    plain = simulate(base, mech).loops["open_loop"].f_user
    for changes, name in (
        ({"device": {"stribeck_friction": [5e-4, 5e-4, 5e-5, 5e-5, 5e-5]}}, "device.stribeck_friction"),
        ({"device": {"cogging_torque": [2e-3, 2e-3, 2e-4, 2e-4, 2e-4]}}, "device.cogging_torque"),
        ({"sensor": {"delay": 2}}, "sensor.delay"),
    ):
        config = base.replace(changes)
        loop, _ = _loop(mech, config, np.zeros(5))
        assert name in unsupported_plant(loop)
        f_user = simulate(config, mech).loops["open_loop"].f_user
        assert np.all(np.isfinite(f_user))
        if name != "sensor.delay":  # (the open loop does not read the sensor)
            assert np.abs(f_user - plain).max() > 1e-6
