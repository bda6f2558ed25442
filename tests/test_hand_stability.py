"""k_max of the loop that runs with the hand's mass at 0, 0.05, 0.1 and 0.2 kg and with the handle
released, on the paper's device and on the delta, against the nonlinear coupled simulation it
predicts: decaying at 0.9 k_max, growing at 1.1 k_max, at the rate the linearisation says
(haptic_pin.stability.validation). The laws differ by case so that k_max lies inside the analysed
range (a law stable to the top of it says nothing about the prediction's boundary). Here a subset;
benchmarks/bench_hand_stability.py runs every case and prints the table.

The paper's device: from the analysed equilibrium plus its least stable mode (the unstable modes
turn about Z', and a start from rest reaches the integral's clamp, which caps a growing mode as a
limit cycle), the encoders' quantisation and the sensor's noise off (near k_max they drive the
lightly damped mode into a sustained random swing: the rendering criterion's concern, not the
linear prediction's). The delta with a hand: the hand presses slowly 3 mm into the floor (a ramp,
then still), the encoders 64 x finer and the sensor quiet (the tool sits 0.1-2 mm deep: a few
counts); released: from its rest at the surface, the contact held both ways as analysed, the
contact mode followed (below k_max a 0.1 Hz drift along the floor is the least stable)."""

from pathlib import Path

import numpy as np
import pytest

from haptic_pin.simulation import load_config
from haptic_pin.stability import predictive as P
from haptic_pin.stability.validation import agrees, boundary_check

ROOT = Path(__file__).resolve().parents[1]
DELTA = ROOT / "examples" / "delta" / "delta.toml"
BONE = load_config(ROOT / "docs" / "bone.toml").replace(
    {"device": {"coulomb_friction": [0.0] * 5}, "sensor": {"noise": [0.0] * 5}})
PAPER_LAW = BONE.replace({"controller": {"kp": 0.5, "ki": 200.0, "rotation_scale": 1.0, "inertia": "full"}})
RELEASED_LAW = BONE.replace({"controller": {"ki": 2.0}, "environment": {"damping": [5.0, 5.0, 2e-3, 1.2e-2, 5e-4]},
                             "hand": {"grip": "released"}})
DELTA_QUIET = {"device": {"coulomb_friction": [0.0] * 3}, "sensor": {"noise": [0.0] * 3}}
DELTA_SIM = load_config(ROOT / "examples" / "delta" / "delta_sim.toml").replace({"control": "closed", **DELTA_QUIET})
DELTA_TUNED = load_config(ROOT / "examples" / "delta" / "delta_wall_3000.toml").replace(DELTA_QUIET)
DELTA_RELEASED = DELTA_TUNED.replace({"controller": {"ki": 5.0}, "environment": {"damping": 2.0},
                                     "hand": {"grip": "released"}})


def hand_of_mass(config, mass):
    """The config's hand (its stiffness and damping) with its mass scaled to ``mass`` [kg] on the
    translation rows (the rotation rows' inertia with it)."""
    h = config.hand
    scale = mass / h.mass[0]
    return config.replace({"hand": {"mass": [x * scale for x in h.mass], "stiffness": list(h.stiffness),
                                    "damping": list(h.damping)}})


def _both_sides(config, prediction, mech, **kwargs):
    for factor in (0.9, 1.1):
        measured, predicted = boundary_check(config, prediction, factor, mech, **kwargs)
        assert (predicted < 0.5) if factor < 1 else (predicted > 2.0)
        assert agrees(measured, predicted), (factor, measured, predicted)


@pytest.mark.slow
@pytest.mark.parametrize("mass, base", [(0.2, PAPER_LAW), (0.1, BONE), (0.05, BONE), (0.0, BONE),
                                        ("released", RELEASED_LAW)])
def test_paper_device_k_max_by_hand_mass_against_the_simulation(mass, base, mech):
    config = base if mass == "released" else hand_of_mass(base, mass)
    prediction = P.predict(config, mech)
    assert prediction.k_max_sampled is not None and 100.0 < prediction.k_max_sampled < 20000.0
    _both_sides(config, prediction, mech, quantise=False)


@pytest.mark.slow
@pytest.mark.parametrize("mass", [0.2, 0.0])  # (0.1 and 0.05 too: benchmarks/bench_hand_stability.py)
def test_delta_k_max_by_hand_mass_against_the_simulation_pressing_slowly(mass, delta):
    config = hand_of_mass(DELTA_TUNED if mass == 0.0 else DELTA_SIM, mass)  # (the paper's law: unstable at every
    config = config.replace({"encoder": {"counts_per_rev": [128000.0] * 3}})  # k with no mass beyond the sensor)
    surface = P.rest_pose(config, delta.task, P.predict(config, delta, refine=False).operating_point.pose)
    pose = surface.copy()
    pose[2] -= 0.003  # the hand's reference 3 mm into the floor: where the analysis holds it, where it presses to
    prediction = P.predict(config, delta, pose)
    assert prediction.k_max_sampled is not None and 100.0 < prediction.k_max_sampled < 20000.0
    assert prediction.unstable_mode["axis"] == "fz"
    for factor in (0.9, 1.1):
        measured, predicted = boundary_check(config, prediction, factor, delta, pressing=0.003)
        assert (measured > 1.0) == (predicted > 1.0) and abs(measured - 1.0) > 0.1, (factor, measured, predicted)


@pytest.mark.slow
def test_delta_released_handle_k_max_against_the_simulation(delta):
    """The handle released on the delta's floor (a slow integral and 2 N s/m of virtual damping: a
    law a released handle holds)."""
    prediction = P.predict(DELTA_RELEASED, delta)
    assert "released" in prediction.linearised.assumptions[4] and prediction.unstable_mode["axis"] == "fz"
    _both_sides(DELTA_RELEASED, prediction, delta, quantise=False, follow_boundary_mode=True, cap=3.0)


def _one_dof_k_max(M, m, B, g, kp, ki, b, alpha_s, alpha_v, T, k_hi=2e4):
    """k_max of a released handle's contact along one axis, derived here apart from the toolkit:
    device (mass M before the sensor, viscous B) and handle (m beyond it) move as one,
    (M + m) xdd = g u - B xd with u held over each period T (exact zero-order hold); the sensor reads
    F_T = m xdd at the period's end through r+ = alpha_s r + (1 - alpha_s) F_T; the law (no inertia
    feed-forward) u = F_des + kp (F_des - r) + I, I+ = I + ki T (F_des - r), F_des = -k x - b v_e,
    v_e+ = alpha_v v_e + (1 - alpha_v) (x+ - x) / T. State [x, xd, r, I, v_e]; k_max: the first
    k of |eig| >= 1 (a scan, then bisection)."""
    from scipy.linalg import expm

    mt = M + m
    e = expm(np.array([[0.0, 1.0, 0.0], [0.0, -B / mt, g / mt], [0.0, 0.0, 0.0]]) * T)
    phi, gamma = e[:2, :2], e[:2, 2]

    def radius(k):
        # u = c . s with s = [x, xd, r, I, v_e]: F_des = -k x - b v_e
        f_des = np.array([-k, 0.0, 0.0, 0.0, -b])
        u = (1.0 + kp) * f_des + np.array([0.0, 0.0, -kp, 1.0, 0.0])
        A = np.zeros((5, 5))
        A[:2, :2] = phi
        A[:2] += np.outer(gamma, u)  # x+, xd+
        # F_T at the period's end: m (g u - B xd+) / mt
        f_t = (m / mt) * (g * u - B * A[1])
        A[2] = (1.0 - alpha_s) * f_t
        A[2, 2] += alpha_s
        A[3] = np.eye(5)[3] + ki * T * (f_des - np.eye(5)[2])
        A[4] = (1.0 - alpha_v) * (A[0] - np.eye(5)[0]) / T
        A[4, 4] += alpha_v
        return np.abs(np.linalg.eigvals(A)).max()

    ks = np.geomspace(1.0, k_hi, 400)
    bad = next(i for i, k in enumerate(ks) if radius(k) >= 1.0)
    lo, hi = ks[bad - 1], ks[bad]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if radius(mid) >= 1.0 else (mid, hi)
    return 0.5 * (lo + hi)


def test_released_delta_k_max_against_a_1dof_model_derived_apart(delta):
    """The released delta's k_max (the 3-row loop that runs, contact mode on fz) against the
    1-dof contact of :func:`_one_dof_k_max` along the floor's normal with the true device's task
    inertia there (the x, y rows decoupled at the rest pose), its viscous friction, the drive
    gains, the handle's mass, the law and the filters: within 3 %."""
    config = DELTA_RELEASED.for_joints(delta.independent_joints).for_task(delta.task)
    prediction = P.predict(config, delta)
    pose = prediction.operating_point.pose
    true = delta.with_mass_scale(config.device.mass_scale)
    q = delta.inverse_kinematics(pose)
    st = true.state(q, np.zeros(3))
    jinv = np.linalg.inv(st.jacobian)
    from haptic_pin import dynamics
    from haptic_pin.simulation.device import Drives

    mass = dynamics.mass_and_bias(true.model, true.data, st)[0]
    drives = Drives(delta.actuators, config.device)
    M_z = (jinv.T @ mass @ jinv)[2, 2]
    B_z = (jinv.T @ np.diag(drives.viscous) @ jinv)[2, 2]
    g = float(np.mean(drives._demand_gain))
    T = 1.0 / config.rate
    c = config.controller
    k_1dof = _one_dof_k_max(M_z, config.device.handle_mass[2], B_z, g, c.kp, c.ki, config.environment.damping,
                            np.exp(-2 * np.pi * config.sensor.bandwidth * T),
                            np.exp(-2 * np.pi * config.encoder.velocity_cutoff * T), T)
    assert k_1dof == pytest.approx(prediction.k_max_sampled, rel=0.03)
