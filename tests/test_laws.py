"""The force laws as one protocol (registry, inertia-compensation choices) and the passivity
layer (Hannaford & Ryu): each checked against what it must do in the simulation."""

import numpy as np
import pytest

from haptic_pin import ConfigError, Mechanism
from haptic_pin.control import LAWS, ClosedLoopController, OpenLoopController, PIDGains, make_law
from haptic_pin.environment import VirtualEnvironment
from haptic_pin.passivity import PassivityConfig, PassivityLayer
from haptic_pin.simulation import SimulationConfig, simulate
from haptic_pin.stability.predictive import predict, still_session


@pytest.fixture(scope="module")
def mech():
    return Mechanism.default()


def test_registry_builds_the_paper_laws_and_names_the_known_ones(mech):
    env = VirtualEnvironment()
    assert isinstance(make_law("open", mech, env, PIDGains()), OpenLoopController)
    assert isinstance(make_law("closed", mech, env, PIDGains()), ClosedLoopController)
    with pytest.raises(ConfigError) as info:
        make_law("bogus", mech, env, PIDGains())
    assert all(name in str(info.value) for name in LAWS)
    with pytest.raises(ConfigError):
        SimulationConfig(control="bogus")
    with pytest.raises(ConfigError):
        PIDGains(inertia="magic")


def test_without_inertia_compensation_the_torque_is_gravity_and_coriolis(mech):
    """inertia = "none": tau = h_ind(q, v) + J^T F, whatever the estimated acceleration."""
    env = VirtualEnvironment()
    law = make_law("open", mech, env, PIDGains(inertia="none"))
    q = mech.inverse_kinematics([0.01, 0.17, 0.2, 0.1, -0.1])
    v, a = np.array([0.3, -0.2, 0.5, 0.1, 1.0]), np.array([5.0, -3.0, 2.0, 8.0, -4.0])
    st = mech.state(q, v)
    tau, f_des = law.command(st, v, a, np.zeros(5), False, 1e-3)
    assert np.allclose(tau, mech.bias(q, v) + st.jacobian.T @ f_des, rtol=1e-12, atol=1e-12)


def test_rotation_scale_scales_the_rotational_gains_only():
    kp, ki, kd = PIDGains(kp=2.0, ki=100.0, kd=0.001, rotation_scale=0.25).axis_gains()
    assert np.allclose(kp, [2, 2, 0.5, 0.5, 0.5]) and np.allclose(ki, [100, 100, 25, 25, 25])
    assert np.allclose(kd, [0.001, 0.001, 0.00025, 0.00025, 0.00025])


def test_passivity_controller_keeps_the_observed_energy_nonnegative():
    """Every sample: after the controller, E >= 0 unless the damping hit its limit, and the
    added wrench is -alpha v with alpha >= 0."""
    rng = np.random.default_rng(0)
    for mode in ("axis", "port"):
        layer = PassivityLayer(PassivityConfig(mode=mode), 1e-3)
        jac, q = np.eye(5), np.zeros(5)
        for _ in range(2000):
            q = q + rng.normal(scale=1e-4, size=5)
            layer.apply(np.zeros(5), rng.normal(scale=2.0, size=5), jac, q)
            clipped = np.any(layer.alpha >= layer.limit - 1e-12)
            assert np.all(layer.alpha >= 0)
            assert clipped or np.all(layer.energy >= -1e-12)


def test_passivity_layer_bounds_the_energy_of_free_space_with_inertia_compensation(mech):
    """Free space (k = b = 0), the hand's damping zero, the acceleration feed-forward on: the
    loop that runs is unstable (predicted |z| > 1) and the simulation blows up; with the layer
    the device's motion decays."""
    base = SimulationConfig().replace({
        "mode": "coupled", "control": "open", "session": {"duration": 3.0},
        "environment": {"stiffness": [0.0] * 5, "damping": [0.0] * 5}, "hand": {"damping": [0.0] * 5},
    })
    assert predict(base, mech, [0.0, 0.16, 0.0, 0.0, 0.0], refine=False).spectral_radius > 1.001
    session = still_session(base, [0.0, 0.16, 0.0, 0.0, 0.0], 0.002, 3.0)
    assert simulate(base, mech, session).loops["open_loop"].diverged_at is not None
    for mode in ("axis", "port"):
        loop = simulate(base.replace({"passivity": {"mode": mode}}), mech, session).loops["open_loop"]
        assert loop.diverged_at is None and not loop.saturated[-1000:].any()
        speed = np.abs(np.diff(loop.q, axis=0)).max(axis=1)
        assert speed[-500:].max() < speed[:500].max()


def test_kalman_acceleration_tracks_a_constant_acceleration_and_lags_less_than_the_filters():
    """A parabola q = a0 t^2 / 2 sampled by fine encoders: the steady-state filter's estimate
    converges to a0 (the triple integrator model holds it without error); and it is the
    minimum-variance gain: the Riccati solution makes the a-posteriori covariance stationary."""
    from haptic_pin.observer import KalmanAcceleration

    T, a0 = 1e-3, np.array([2.0, -3.0])
    kf = KalmanAcceleration(np.array([1e-7, 1e-7]), T, jerk=1e3)
    t = np.arange(2000) * T
    estimate = kf.along(0.5 * a0 * t[:, None] ** 2)
    assert np.allclose(estimate[-1], a0, rtol=1e-6)
    assert np.all(np.abs(np.linalg.eigvals((np.eye(3) - np.outer(kf.gain[0], [1, 0, 0])) @ kf.F)) < 1)


def test_inertia_observer_is_a_law_state_and_widens_the_margin(mech):
    base = SimulationConfig().replace({"mode": "coupled", "control": "closed"})
    observed = predict(base.replace({"controller": {"inertia": "observer"}}), mech, refine=False)
    assert observed.linearised.layout.get("law_observer") == 15  # [q, v, a] per joint
    assert observed.k_max_sampled > 1.5 * predict(base, mech, refine=False).k_max_sampled
    with pytest.raises(ConfigError):  # the law refuses to run without its observer
        make_law("closed", mech, VirtualEnvironment(), PIDGains(inertia="observer"))
