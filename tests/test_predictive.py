"""The predictive stability analysis of the simulated loop (haptic_pin.stability.predictive),
checked against a second derivation of its map, against its own integrator limit (the exact
zero-order hold of the linearised plant) and against the nonlinear coupled simulation it
predicts: decaying at 0.9 k_max, growing at 1.1 k_max."""

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.environment import FULL_SCALE
from haptic_pin.simulation import SimulationConfig, simulate
from haptic_pin.simulation.coupled import HandReference
from haptic_pin.stability import predictive as P

IDEAL = SimulationConfig.ideal(mode="coupled", control="closed")
DEFAULT = SimulationConfig().replace({"mode": "coupled", "control": "closed"})
NO_COULOMB = DEFAULT.replace({"device": {"coulomb_friction": [0.0] * 5}})


@pytest.fixture(scope="module")
def mech():
    return Mechanism.default()


def _growth(config, mech, prediction, factor, duration=2.5):
    """Late over early oscillation amplitude of the coupled run at factor x k_max (inf if it
    diverged): the hand holds still 1 mm off the path at the analysed pose."""
    k = factor * prediction.k_max_sampled
    stiffness = [k, k] + list(config.environment.stiffness[2:])
    cfg = config.replace({"environment": {"stiffness": stiffness}, "session": {"duration": duration}})
    session = P.still_session(cfg, prediction.operating_point.pose, 0.001, duration)
    loop = simulate(cfg, mech, session).loops["closed_loop"]
    if loop.diverged_at is not None:
        return np.inf
    e = (loop.f_user - np.median(loop.f_user[-300:], axis=0)) / FULL_SCALE
    early = np.abs(e[300:800]).max()
    late = np.abs(e[-600:-100]).max()
    return late / early


def test_the_map_two_ways(mech):
    """The Jacobian composed from the tick's and the plant's equals central differences of whole
    periods of the simulator's step."""
    small = P._analysis_config(DEFAULT)
    point = P.operating_point(small, mech, [0.0, 0.16, 0.1, 0.05, 0.0])
    loop, _ = P._build_loop(small, mech, 331.0, 0.4, None)
    position, rotation = mech.tool_pose(point.q_ind)
    reference = HandReference.still(position[:2].copy(), rotation.copy())
    x, found = P._equilibrium(loop, point, reference)
    assert found
    composed = P._jacobian(loop, x, reference)
    h = P._steps(loop, x)
    whole = np.empty_like(composed)
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = h[i]
        whole[:, i] = (P._period(loop, x + e, reference) - P._period(loop, x - e, reference)) / (2 * h[i])
    assert np.allclose(composed, whole, rtol=1e-5, atol=1e-6 * np.abs(whole).max())
    assert np.all(np.abs(P._period(loop, x, reference) - x) <= 1e-9 * np.maximum(1, np.abs(x)))  # equilibrium


@pytest.mark.parametrize("config", [IDEAL, DEFAULT], ids=["ideal", "default"])
def test_k_max_does_not_depend_on_the_integrator(config, mech):
    """1 and 2 RK4 steps per period and the exact ZOH of the linearised plant: one k_max."""
    exact = P.predict(config, mech, exact_zoh=True).k_max_sampled
    for substeps in (1, 2):
        assert P.predict(config, mech, substeps=substeps).k_max_sampled == pytest.approx(exact, rel=1e-4)


@pytest.mark.parametrize("gains", [(0.5, 200.0), (0.2, 100.0), (1.0, 300.0)])
def test_prediction_confirmed_by_the_nonlinear_simulation_ideal_device(gains, mech):
    config = IDEAL.replace({"controller": {"kp": gains[0], "ki": gains[1]}})
    prediction = P.predict(config, mech)
    assert prediction.k_max_sampled is not None and 1000.0 < prediction.k_max_sampled < 20000.0
    assert _growth(config, mech, prediction, 0.9) < 0.7
    assert _growth(config, mech, prediction, 1.1) > 1.5


def test_prediction_confirmed_default_device_without_coulomb_friction(mech):
    """Every default imperfection (quantised encoders, filters, sensor noise, bias and lag,
    heavier links, drive gains, viscous friction, current limit) but the Coulomb friction, which
    the small-signal model leaves out."""
    prediction = P.predict(NO_COULOMB, mech)
    assert 200.0 < prediction.k_max_sampled < 1000.0
    assert _growth(NO_COULOMB, mech, prediction, 0.9, duration=3.0) < 0.7
    assert _growth(NO_COULOMB, mech, prediction, 1.1, duration=3.0) > 1.5  # |z| - 1 ~ 5e-4 per sample


def test_with_coulomb_friction_the_prediction_is_a_lower_bound(mech):
    """The default device's Coulomb friction damps small oscillations: stable at 0.9 and 1.1
    k_max (the simulated boundary lies higher; notebook 03 measures it)."""
    prediction = P.predict(DEFAULT, mech)
    assert prediction.k_max_sampled == pytest.approx(P.predict(NO_COULOMB, mech).k_max_sampled, rel=1e-9)
    assert _growth(DEFAULT, mech, prediction, 0.9) < 0.7
    assert _growth(DEFAULT, mech, prediction, 1.1) < 1.0


def test_a_proportional_gain_of_20_is_unstable_at_every_stiffness(mech):
    """K_p = 20: the 1-dof physical reading gives k_max ~ 4400 N/m; the loop that runs has a
    Nyquist-frequency mode at any k, and the simulation diverges at soft tissue."""
    config = IDEAL.replace({"controller": {"kp": 20.0, "ki": 100.0}})
    prediction = P.predict(config, mech)
    assert prediction.k_max_sampled == 0.0 and not prediction.stable
    assert prediction.unstable_mode["frequency"] == pytest.approx(500.0, rel=1e-6)
    session = P.still_session(config, prediction.operating_point.pose, 0.001, 0.5)
    assert simulate(config.replace({"session": {"duration": 0.5}}), mech, session).loops["closed_loop"].diverged_at


def test_no_integral_no_spurious_unit_eigenvalue(mech):
    """K_i = 0: the integral is not a state (it would be an eigenvalue at exactly 1)."""
    prediction = P.predict(IDEAL.replace({"controller": {"ki": 0.0}}), mech)
    assert "law_integral" not in prediction.linearised.layout
    assert prediction.stable and prediction.spectral_radius < 1.0


@pytest.mark.parametrize(
    "pose", [[0.0, 0.16, 0.0, 0.0], [0.0, float("nan"), 0.0, 0.0, 0.0], [0.5, 0.16, 0.0, 0.0, 0.0]]
)
def test_bad_poses_are_one_line_errors(pose, mech):
    with pytest.raises(P.LinearisationError) as info:
        P.predict(IDEAL, mech, pose=pose)
    assert "\n" not in str(info.value)


def test_one_sample_of_delay_predicted_and_confirmed(mech):
    config = IDEAL.replace({"device": {"delay": 1}})
    prediction = P.predict(config, mech)
    assert prediction.k_max_sampled < 0.6 * P.predict(IDEAL, mech).k_max_sampled  # delay costs margin
    assert _growth(config, mech, prediction, 0.9) < 0.7
    assert _growth(config, mech, prediction, 1.1) > 1.5


def test_the_1dof_reduction_agrees_with_the_five_dof_prediction(mech):
    """The 1-dof law along the path's normal (the task inertia e^T M_m e, the hand, the same
    filters, law, hold and delay) against the five-dof map: k_max within 1 %."""
    from haptic_pin.stability.reduced import reduced_loop

    for config in (IDEAL, IDEAL.replace({"controller": {"kp": 0.2, "ki": 100.0}}), DEFAULT,
                   IDEAL.replace({"device": {"delay": 1}}), IDEAL.replace({"control": "open"})):
        prediction = P.predict(config, mech)
        reduced = reduced_loop(config, mech, prediction.operating_point.pose)
        assert reduced.k_max_sampled(b=config.environment.damping[0]) == pytest.approx(
            prediction.k_max_sampled, rel=0.01
        )
