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
from haptic_pin.simulation.loop import build_loop, small_signal_config
from haptic_pin.stability import linearisation as L
from haptic_pin.stability import predictive as P
from haptic_pin.stability.linearised import layout_offset
from haptic_pin.stability.operating import with_stiffness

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


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_the_map_two_ways(mech, backend):
    """The Jacobian composed from the tick's and the plant's equals central differences of whole
    periods of the simulator's step (on the Python loop and on the compiled one)."""
    small = small_signal_config(DEFAULT)
    point = P.operating_point(small, mech, [0.0, 0.16, 0.1, 0.05, 0.0])
    loop = build_loop(small, mech, small_signal=True, gains=(331.0, 0.4), backend=backend)
    position, rotation = mech.tool_pose(point.q_ind)
    reference = HandReference.still(position[:2].copy(), rotation.copy())
    x, found = L._equilibrium(loop, point, reference)
    assert found
    composed = L._jacobian(loop, x, reference)
    h = L._steps(loop, x)
    whole = np.empty_like(composed)
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = h[i]
        whole[:, i] = (L._period(loop, x + e, reference) - L._period(loop, x - e, reference)) / (2 * h[i])
    assert np.allclose(composed, whole, rtol=1e-5, atol=1e-6 * np.abs(whole).max())
    assert np.all(np.abs(L._period(loop, x, reference) - x) <= 1e-9 * np.maximum(1, np.abs(x)))  # equilibrium


@pytest.mark.parametrize("config", [IDEAL, DEFAULT], ids=["ideal", "default"])
def test_k_max_does_not_depend_on_the_integrator(config, mech):
    """1 and 2 RK4 steps per period and the exact ZOH of the linearised plant: one k_max."""
    exact = P.predict(config, mech, exact_zoh=True).k_max_sampled
    for substeps in (1, 2):
        assert P.predict(config, mech, substeps=substeps).k_max_sampled == pytest.approx(exact, rel=1e-4)


@pytest.mark.parametrize("gains", [(0.5, 200.0), (0.2, 100.0), (1.0, 300.0)])
@pytest.mark.slow
def test_prediction_confirmed_by_the_nonlinear_simulation_ideal_device(gains, mech):
    config = IDEAL.replace({"controller": {"kp": gains[0], "ki": gains[1]}})
    prediction = P.predict(config, mech)
    assert prediction.k_max_sampled is not None and 1000.0 < prediction.k_max_sampled < 20000.0
    assert _growth(config, mech, prediction, 0.9) < 0.7
    assert _growth(config, mech, prediction, 1.1) > 1.5


@pytest.mark.slow
def test_prediction_confirmed_default_device_without_coulomb_friction(mech):
    """Every default imperfection (quantised encoders, filters, sensor noise, bias and lag,
    heavier links, drive gains, viscous friction, current limit) but the Coulomb friction, which
    the small-signal model leaves out."""
    prediction = P.predict(NO_COULOMB, mech)
    assert 200.0 < prediction.k_max_sampled < 1000.0
    assert _growth(NO_COULOMB, mech, prediction, 0.9, duration=3.0) < 0.7
    assert _growth(NO_COULOMB, mech, prediction, 1.1, duration=3.0) > 1.5  # |z| - 1 ~ 5e-4 per sample


@pytest.mark.slow
def test_with_coulomb_friction_the_small_signal_prediction_is_a_lower_bound(mech):
    """The default device's Coulomb friction damps small oscillations: stable at 0.9 and 1.1
    k_max of the friction-free small-signal loop (the describing function below says how much
    higher the boundary lies for a given amplitude)."""
    prediction = P.predict(DEFAULT, mech)
    assert prediction.k_max_sampled == pytest.approx(P.predict(NO_COULOMB, mech).k_max_sampled, rel=1e-9)
    for factor in (0.9, 1.1):  # neither grows (the late part is the noise floor of the sensor and encoders)
        assert _growth(DEFAULT, mech, prediction, factor) < 1.0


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


@pytest.mark.slow
def test_one_sample_of_delay_predicted_and_confirmed(mech):
    config = IDEAL.replace({"device": {"delay": 1}})
    prediction = P.predict(config, mech)
    assert prediction.k_max_sampled < 0.6 * P.predict(IDEAL, mech).k_max_sampled  # delay costs margin
    assert _growth(config, mech, prediction, 0.9) < 0.7
    assert _growth(config, mech, prediction, 1.1) > 1.5


@pytest.mark.slow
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


def test_coulomb_describing_function_limits():
    """c tanh(v / v_s): the equivalent damping is c / v_s for V << v_s and 4 c / (pi V) for V >> v_s."""
    c, vs = np.array([0.02, 0.001]), 1e-3
    assert np.allclose(P.coulomb_equivalent_damping(c, vs, np.full(2, 1e-7)), c / vs, rtol=1e-6)
    assert np.allclose(P.coulomb_equivalent_damping(c, vs, np.full(2, 10.0)), 4 * c / (np.pi * 10.0), rtol=1e-4)


@pytest.mark.slow
def test_with_coulomb_friction_the_describing_function_predicts_the_simulation(mech):
    """The default device with its Coulomb friction: k_max depends on the oscillation's amplitude
    (larger swings see less friction damping) and tends to the friction-free k_max; started on
    the mode at that amplitude, the nonlinear loop (quantised encoders, noise, current limit,
    Coulomb friction) decays at 0.9 k_max(A) and grows at 1.1 k_max(A)."""
    free = P.predict(DEFAULT, mech).k_max_sampled
    ks = [P.predict_with_coulomb(DEFAULT, a, mech)["k_max_sampled"] for a in (1e-3, 1e-2)]
    assert ks[0] > ks[1] > free and ks[1] == pytest.approx(free, rel=0.1)
    for factor, grows in ((0.9, False), (1.1, True)):
        _, swing = P.mode_response(DEFAULT, factor * ks[0], 1e-3, 2.0, mech)
        ratio = np.nanmax(np.abs(swing[-300:])) / np.nanmax(np.abs(swing[:300]))
        assert (ratio > 2.0) if grows else (ratio < 0.5), (factor, ratio)


# ---------------------------------------------------------------------------- the fast numerics
# ``fast`` (the default) takes the equilibrium's Newton chord by one-sided differences (the plant
# by its exact ZOH first) with Broyden's updates, the plant's torque columns one-sided, the
# environment's terms along the states that reach the estimate only, and scans the k grid at every
# 4th point with Brent's root; ``fast=False`` is the former numerics (full central-difference
# Jacobian, every column, the whole grid, bisection). Both linearise by central differences with
# steps ~1e-6 whose rounding noise is ~1e-10 relative in A, which moves k_max where the spectral
# radius crosses 1 slowly by up to ~1e-6 (measured): the tolerances below.
FAST_CONFIGS = {
    "default": DEFAULT,
    "ideal": IDEAL,
    "observer": DEFAULT.replace({"controller": {"inertia": "observer"}}),
    "delay": DEFAULT.replace({"device": {"delay": 2}}),
    "exact encoders": DEFAULT.replace({"encoder": {"counts_per_rev": [0.0] * 5}}),
    **{f"kp{kp}-ki{ki}": DEFAULT.replace({"controller": {"kp": kp, "ki": ki}}) for kp, ki in
       ((0.3, 400.0), (0.8, 50.0), (1.5, 400.0))},
}


def _bone():
    from pathlib import Path

    from haptic_pin.simulation import load_config

    return load_config(Path(__file__).parents[1] / "docs" / "bone.toml")


def _same_prediction(fast, slow):
    if slow.k_max_sampled is None:
        assert fast.k_max_sampled is None
    else:
        assert fast.k_max_sampled == pytest.approx(slow.k_max_sampled, rel=1e-5, abs=1e-9)
    assert fast.spectral_radius == pytest.approx(slow.spectral_radius, abs=1e-8)
    assert fast.stable == slow.stable
    if slow.unstable_mode is not None:
        assert fast.unstable_mode["abs_z"] == pytest.approx(slow.unstable_mode["abs_z"], abs=1e-8)
        assert fast.unstable_mode["frequency"] == pytest.approx(slow.unstable_mode["frequency"], rel=1e-5)
        assert fast.unstable_mode["axis"] == slow.unstable_mode["axis"]


@pytest.mark.parametrize("name", [*FAST_CONFIGS, "bone"])
@pytest.mark.slow
def test_the_fast_numerics_give_the_former_answers(name, mech):
    """k_max, spectral radius and the unstable mode of config_stability's path (no refinement),
    fast against the former numerics, on a fresh copy of the mechanism each (as a sweep runs)."""
    config = _bone() if name == "bone" else FAST_CONFIGS[name]
    fast = P.predict(config, mech.clone(), refine=False)
    slow = P.predict(config, mech.clone(), refine=False, fast=False)
    _same_prediction(fast, slow)
    assert np.allclose(fast.linearised.x_eq, slow.linearised.x_eq, rtol=1e-9, atol=1e-10)
    report = P.config_stability(config, mech.clone())
    assert report == {"k_max_sampled": fast.k_max_sampled, "stable": fast.stable,
                      "spectral_radius": fast.spectral_radius}


@pytest.mark.slow
def test_the_fast_numerics_on_the_python_backend_and_refined():
    python = Mechanism.default(backend="python")
    for refine in (False, True):
        _same_prediction(P.predict(DEFAULT, python.clone(), refine=refine),
                         P.predict(DEFAULT, python.clone(), refine=refine, fast=False))


@pytest.mark.slow
def test_the_environment_terms_along_the_states_that_see_it(mech):
    """A_k and A_b differentiated along the states that reach the estimated (q, v) only equal
    those differentiated along every state; the law's memory, the reading and the delay line are
    not among them (the law reads its environment at the estimate only)."""
    for config in (DEFAULT, IDEAL, DEFAULT.replace({"device": {"delay": 1}})):
        fast, _ = P.linearise(config, mech.clone())
        slow, _ = P.linearise(config, mech.clone(), fast=False)
        for name in ("Ak", "Ab"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert np.abs(a - b).max() <= 1e-6 * np.abs(b).max(), name
        loop = build_loop(config, mech, small_signal=True, gains=(331.0, 0.4))
        loop.set_state_vector(fast.x_eq)
        columns = L._environment_columns(loop, L._tick_jacobian(loop, fast.x_eq)[1])
        layout = fast.layout
        seen = {name for name, size in layout.items() if layout_offset(layout, name) in columns}
        assert "q" in seen and not seen & {"reading", "law_integral", "pending_0", "a"}


@pytest.mark.parametrize("name", ["default", "ideal", "bone"])
@pytest.mark.slow
def test_the_strided_scan_finds_the_full_scans_k_max(name, mech):
    """LinearisedLoop.first_unstable over the Z-width's damping values and the refinement's narrow
    ranges: the 4-strided scan with Brent's root against the full scan (the root to 1e-8)."""
    config = _bone() if name == "bone" else FAST_CONFIGS[name]
    lin, _ = P.linearise(config, mech.clone())
    for b in (None, 0.0, 2.0, 10.0, 20.0):
        for lo, hi in ((0.0, 20000.0), (300.0, 900.0), (100.0, 5000.0), (0.0, 0.5)):
            fast = lin.first_unstable(lo, hi, b=b)
            slow = lin.first_unstable(lo, hi, b=b, fast=False)
            assert (fast is None) == (slow is None), (b, lo, hi)
            if slow is not None:
                assert fast == pytest.approx(slow, rel=2e-8), (b, lo, hi)


@pytest.mark.slow
def test_a_stiff_viscous_friction_falls_back_to_the_simulators_plant(mech, monkeypatch):
    """0.5 N m s/rad of viscous friction on the light last joint: the simulator's implicit
    friction step is then far from the exact ZOH of the continuous plant, Newton's first chord
    fails to halve the residual and the closer one takes over; the same answers as the former
    numerics. (On the Python loop: the compiled loop's chord is the simulator's plant from the
    start, its substeps costing less than the Python loop's continuous dynamics.)"""
    from haptic_pin.simulation.device import Drives

    ratio = Drives(mech.actuators, DEFAULT.device).ratio
    viscous = np.array(DEFAULT.device.viscous_friction, dtype=float)
    viscous[4] += 0.5 / ratio[4] ** 2  # (the config's viscous friction is at the motor shaft)
    config = DEFAULT.replace({"device": {"viscous_friction": viscous.tolist()}})
    chords, chord = [], L._chord_jacobian

    def spy(*args, exact_zoh=False):
        chords.append(exact_zoh)
        return chord(*args, exact_zoh=exact_zoh)

    monkeypatch.setattr(L, "_chord_jacobian", spy)
    fast = P.predict(config, mech.clone(), refine=False, backend="python")
    assert chords[0] and not chords[-1]
    _same_prediction(fast, P.predict(config, mech.clone(), refine=False, fast=False, backend="python"))
    chords.clear()
    compiled = P.predict(config, mech.clone(), refine=False, backend="compiled")
    assert chords and not any(chords)
    _same_prediction(compiled, fast)


def test_the_fast_numerics_on_another_task_space():
    """The delta robot (three translations) pressing into a wall: fast against the former."""
    from pathlib import Path

    from haptic_pin.simulation import load_config

    root = Path(__file__).parents[1] / "examples" / "delta"
    delta = Mechanism.from_urdf(None, loops=root / "delta.toml")
    config = load_config(root / "delta_sim.toml")
    fast = P.predict(config, delta.clone(), refine=False)
    assert fast.k_max_sampled is not None
    _same_prediction(fast, P.predict(config, delta.clone(), refine=False, fast=False))


@pytest.mark.parametrize("backend", ["kernel", "python"])
@pytest.mark.slow
def test_the_reused_copy_gives_what_a_fresh_clone_gives(backend, monkeypatch):
    """The analysis' per-process copy of the caller's mechanism (reset to its built warm state
    on each call) against a clone made for the call: the same numbers, to the last bit, before
    and after an analysis elsewhere in the workspace."""
    mech = Mechanism.default(backend=backend)
    first = P.config_stability(IDEAL, mech)
    P.predict(DEFAULT, mech, pose=[0.0, 0.16, 0.1, 0.05, 0.0], refine=False)  # the copy's closure elsewhere
    again = P.config_stability(IDEAL, mech)
    monkeypatch.setattr(L, "_fresh_copy", lambda m, s=None: m.clone() if s is None else m.with_mass_scale(s))
    assert first == again == P.config_stability(IDEAL, mech)
    heavier = mech.with_mass_scale(1.1)  # another mechanism: its own copy
    monkeypatch.undo()
    assert P.config_stability(IDEAL, heavier) != first


def test_the_session_pose_memo_gives_what_the_session_gives(mech):
    """The analysis pose of a generated session is remembered by what generates it: the same
    pose as a fresh session's, a new one when the seed changes, and the memo never hands out its
    own array."""
    from haptic_pin.simulation.runner import make_session
    from haptic_pin.stability import operating, predictive

    operating._SESSION_POSES.clear()
    for seed in (0, 3):
        config = SimulationConfig().replace({"mode": "coupled", "seed": seed})
        session = make_session(config, mech.task)
        k = config.environment.for_task(mech.task).analysis_index(session)
        first = predictive.operating_point(config, mech).pose
        second = predictive.operating_point(config.replace({"device": {"mass_scale": 1.2}}), mech).pose
        np.testing.assert_array_equal(first, session.pose[k])
        np.testing.assert_array_equal(second, session.pose[k])
        first[0] += 1.0  # a caller's change does not reach the memo
        np.testing.assert_array_equal(predictive.operating_point(config, mech).pose, session.pose[k])
    assert len(operating._SESSION_POSES) == 2


def test_the_mode_just_above_k_max_is_unstable_on_the_linearisation_that_found_k_max(mech):
    """With refine, k_max comes from the loop re-linearised at k_max; the mode reported just
    above it is that loop's (on the configured k's linearisation it could read |z| < 1), and
    equals a direct evaluation there."""
    p = P.predict(DEFAULT, mech)
    assert p.k_max_sampled is not None and p.unstable_mode["abs_z"] > 1.0
    at_k_max = P.linearise(with_stiffness(DEFAULT, p.k_max_sampled), mech, p.operating_point.pose)[0]
    k = p.k_max_sampled * (1 + 1e-3)
    # (a second linearisation: its finite-difference Jacobians start from another warm start, ~1e-9)
    assert p.unstable_mode["abs_z"] == pytest.approx(at_k_max.mode(k)["abs_z"], rel=1e-7)
    assert at_k_max.radius(np.array([0.999 * p.k_max_sampled]))[0] < 1.0
