"""The coupled mode's physics (haptic_pin.simulation.coupled): the hand's Euler equations against
Pinocchio's rigid-body algebra, the energy of device + hand conserved by the integrator at its
order, and the explicit loop state."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from haptic_pin import Mechanism, dynamics
from haptic_pin.config import HandConfig
from haptic_pin.control import OpenLoopController
from haptic_pin.simulation import SimulationConfig
from haptic_pin.simulation.coupled import CoupledLoop, Hand, HandReference
from haptic_pin.simulation.device import Drives, ForceSensor, JointEstimator


def test_hand_gyroscopic_term_is_eulers_equation():
    """omega x (I omega) against Pinocchio's v x* (I v) of a rigid body turning about its centre."""
    rng = np.random.default_rng(0)
    hand = Hand.from_config(HandConfig())
    inertia = pin.Inertia(1.0, np.zeros(3), np.diag(hand.mass[2:]))
    for _ in range(5):
        v_task = rng.normal(size=5) * 3.0
        expected = inertia.vxiv(pin.Motion(np.zeros(3), v_task[2:])).angular
        assert np.allclose(hand.gyroscopic(v_task)[2:], expected, rtol=0, atol=1e-15)
        assert np.all(hand.gyroscopic(v_task)[:2] == 0)


def _free_loop(mech, hand, substeps, period=1e-3):
    """A coupled loop with ideal drives and no friction: the torque is what we hold."""
    config = SimulationConfig.ideal(mode="coupled")
    drives = Drives(mech.actuators, config.device)
    estimator = JointEstimator(config.encoder, drives.ratio, period)
    sensor = ForceSensor(config.sensor, period, np.random.default_rng(0))
    controller = OpenLoopController(mech.clone(), config.environment)
    return CoupledLoop(controller, mech, drives, estimator, sensor, hand, period, substeps)


def _energy(mech, hand, loop, reference, q, v):
    st = mech.chain.state(q, v)
    v_task = st.jacobian @ v
    kinetic = mech.kinetic_energy(q, v) + 0.5 * v_task @ (hand.mass * v_task)
    x_err = np.concatenate(
        (reference.position - st.position_tool_in_world[:2], pin.log3(st.rotation_tool_to_world.T @ reference.rotation))
    )
    return kinetic + mech.potential_energy(q) + 0.5 * x_err @ (hand.stiffness * x_err)


def test_device_and_hand_conserve_energy_at_the_integrators_order():
    """No damping, no friction, no drive torque: T + V (gravity, the hand's springs) is constant
    along the coupled physics; the drift falls >= 16x when the step halves (RK4). (The hand's
    rotational stiffness is isotropic here: then K log3 is a potential's gradient. The
    gyroscopic torque does no work, so it is checked against Euler's equations above.)"""
    mech = Mechanism.default()
    hand = Hand(np.array([0.2, 0.2, 1e-5, 5e-4, 5e-4]), np.array([300.0, 300.0, 0.5, 0.5, 0.5]), np.zeros(5))
    q0 = mech.inverse_kinematics([0.01, 0.17, 0.3, 0.1, -0.1])
    position, rotation = mech.tool_pose(mech.inverse_kinematics([0.0, 0.16, 0.0, 0.0, 0.0]))
    reference = HandReference.still(position[:2].copy(), rotation.copy())
    drift = []
    for period in (1e-3, 5e-4):
        loop = _free_loop(mech, hand, 1, period)
        loop.start(q0, np.array([0.5, -0.3, 1.0, 0.5, 2.0]), np.zeros(5))
        e0 = _energy(mech, hand, loop, reference, loop.q, loop.v)
        for _ in range(int(round(0.2 / period))):
            loop.physics(np.zeros(5), reference)
        drift.append(abs(_energy(mech, hand, loop, reference, loop.q, loop.v) - e0))
        assert drift[-1] < 1e-5 * abs(e0)
    assert drift[0] / drift[1] > 16.0  # RK4's local error: 2^5 = 32 per halving


def test_loop_state_vector_round_trips_and_steps_reproducibly():
    """set_state_vector(state_vector()) leaves the loop where it was: two runs of a period from
    the same vector give the same next vector."""
    config = SimulationConfig().replace({"mode": "coupled", "control": "closed"})
    mech = Mechanism.default()
    from haptic_pin.control import ClosedLoopController
    from haptic_pin.environment import FULL_SCALE

    period = 1.0 / config.rate
    drives = Drives(mech.actuators, config.device)
    loop = CoupledLoop(
        ClosedLoopController(mech.clone(), config.environment, config.controller, FULL_SCALE),
        mech.with_mass_scale(1.1),
        drives,
        JointEstimator(config.encoder, drives.ratio, period),
        ForceSensor(dataclasses.replace(config.sensor, noise=(0.0,) * 5), period, np.random.default_rng(0)),
        Hand.from_config(config.hand),
        period,
        1,
    )
    q0 = mech.inverse_kinematics([0.0, 0.16, 0.1, 0.0, 0.0])
    position, rotation = mech.tool_pose(q0)
    reference = HandReference.still(position[:2] + 0.001, rotation)
    loop.start(q0, np.zeros(5), np.zeros(5))
    for _ in range(20):
        loop.step(reference)
    x = loop.state_vector()
    assert len(x) == sum(loop.state_layout().values())
    loop.set_state_vector(x)
    loop.step(reference)
    first = loop.state_vector()
    loop.set_state_vector(x)
    loop.step(reference)
    assert np.allclose(first, loop.state_vector(), rtol=1e-12, atol=1e-13)  # (loop closures warm-started)


def test_friction_step_is_backward_euler_solved_exactly():
    """The friction step's dv solves M dv + dt f(v + dv) = 0 (backward Euler on the drives'
    friction, f = c tanh(v / v_s) + b v): against scipy's MINPACK hybrid solver started from the
    true answer's neighbourhood and against the residual itself, over velocities from rest to
    far past v_s, with the device's own mass matrix and a light joint; and it is unique: phi's
    gradient is the residual and phi is convex."""
    from scipy.optimize import root

    mech = Mechanism.default()
    config = SimulationConfig()
    drives = Drives(mech.actuators, config.device)
    hand = Hand.from_config(config.hand)
    period = 1e-3
    loop = _free_loop(mech, hand, 1, period)
    loop.drives = drives
    from haptic_pin import dynamics

    st = mech.chain.state(mech.inverse_kinematics([0.0, 0.16, 0.1, 0.05, -0.05]), np.zeros(5))
    mass = dynamics.mass_and_bias(mech.model, mech.data, st)[0] + st.jacobian.T @ np.diag(hand.mass) @ st.jacobian
    rng = np.random.default_rng(3)
    v_s = drives.friction_velocity
    for scale in (0.0, 0.3 * v_s, v_s, 3 * v_s, 100 * v_s, 1.0):
        v = scale * rng.choice([-1.0, 1.0], 5) * rng.uniform(0.5, 1.5, 5)
        dv = loop.friction_step(mass, v, period)
        residual = mass @ dv + period * drives.friction(v + dv)
        assert np.abs(residual).max() < 1e-15
        reference = root(lambda x, v=v: mass @ x + period * drives.friction(v + x), dv + 1e-6 * v_s, tol=1e-13)
        assert np.abs(reference.fun).max() < 1e-15  # (MINPACK may stop at "no further improvement")
        np.testing.assert_allclose(dv, reference.x, rtol=0, atol=1e-11 * v_s)
        # friction only dissipates: M(v+ - v) = -dt f(v+) with v+ . f(v+) >= 0 gives |v+|_M <= |v|_M
        assert (v + dv) @ mass @ (v + dv) <= v @ mass @ v * (1 + 1e-12) + 1e-30


class _HeldTorque:
    """A 'law' that commands a fixed torque (for the plant's physics alone)."""

    closed, passivity, torque_compensation, observer, environment = False, None, None, None, None

    def __init__(self, mech, tau):
        self.mech, self.tau = mech, tau

    def reset(self):
        pass

    def memory(self):
        return {}

    def set_memory(self, memory):
        pass

    def desired_wrench(self, state, v_ind):
        return np.zeros(self.mech.task.n)

    def command(self, state, v_ind, a_ind, f_sensor, saturated, period, f_des_of_reading=None):
        return self.tau, np.zeros(self.mech.task.n)


def test_a_joint_held_by_its_friction_creeps_at_the_closed_form_speed():
    """The wrist roll (its torque nearly all friction: 9.3e-6 kg m^2, c = 1e-3 N m) with half its
    Coulomb level applied and gravity held: it creeps at the speed where the friction balances the
    torque, c tanh(v / v_s) + b v = c / 2 (scipy's brentq), 0.55 v_s. The RK4 + backward-Euler
    split moved it at its friction-free acceleration x dt / 2 instead (27 mrad/s, 50 x too fast)
    until the position took the trapezoidal share of the friction's velocity change; the compiled
    physics is the same to rounding."""
    from scipy.optimize import brentq

    loop = _held_loop(1, np.zeros(5))
    drives, roll = loop.drives, loop.true_mech.independent_joints.index("wrist_roll")
    c, b, v_s = drives.coulomb[roll], drives.viscous[roll], drives.friction_velocity
    q0 = loop.q.copy()
    push = np.zeros(5)
    push[roll] = 0.5 * c
    demand = (loop.true_mech.gravity(q0) + push) / drives._demand_gain  # the drives deliver gain x demand
    speed = brentq(lambda v: c * np.tanh(v / v_s) + b * v - 0.5 * c, 0.0, 10 * v_s)  # [rad/s]
    moved = [_slide(_held_loop(1, np.zeros(5), demand), 1000, compiled)[0][-1, roll] - q0[roll]  # 1 s
             for compiled in (False, True)]
    assert moved[0] == pytest.approx(speed * 1.0, rel=0.02), (moved[0], speed)
    assert moved[1] == pytest.approx(moved[0], rel=1e-9, abs=1e-15)


def _held_loop(substeps, v0, demand=None, gravity=True, device=None):
    """The default device (masses x 1.1, its drives' friction, ideal encoders) under a held torque
    demand [N m] (shape (5,); None: none), started at (home, v0) [rad/s] (shape (5,)); ``gravity``
    False: a free slide against friction; ``device``: changes to its ``device`` section."""
    mech = Mechanism.default()
    config = SimulationConfig().replace({"encoder": {"counts_per_rev": [0] * 5}, "sensor": {"noise": [0] * 5},
                                         "device": device or {}})
    config = config.for_joints(mech.independent_joints)
    true = mech.with_mass_scale(config.device.mass_scale)
    if not gravity:
        true.model.gravity = pin.Motion.Zero()
        true.sync_backend()
    period = 1e-3
    drives = Drives(mech.actuators, config.device)
    estimator = JointEstimator(config.encoder, drives.ratio, period)
    sensor = ForceSensor(config.sensor, period, np.random.default_rng(0))
    hand = Hand(np.zeros(5), np.zeros(5), np.zeros(5))
    law = _HeldTorque(mech.clone(), np.zeros(5) if demand is None else demand)
    loop = CoupledLoop(law, true, drives, estimator, sensor, hand, period, substeps)
    loop.start(mech.home, v0, np.zeros(5))
    return loop


def _slide(loop, ticks, compiled=False):
    """(q, v) at each tick boundary, shapes (ticks + 1, n_ind), of ``loop`` run ``ticks`` periods."""
    from haptic_pin.simulation.kernel_loop import compiled_plant

    plant = compiled_plant(loop) if compiled else None
    if compiled:
        assert plant is not None
        plant.pull()
    reference = HandReference.still(np.zeros(2), np.eye(3))
    qs, vs = [loop.q.copy()], [loop.v.copy()]
    for _ in range(ticks):
        tau = loop.tick()
        if plant is None:
            loop.physics(tau, reference)
        else:
            plant.physics(tau, reference)
            plant.push_plant()
        qs.append(loop.q.copy())
        vs.append(loop.v.copy())
    return np.array(qs), np.array(vs)


def test_a_sliding_joint_follows_the_closed_form_at_first_order():
    """The wrist roll (decoupled at home, J = 9.39e-6 kg m^2, c = 1e-3 N m, b = 2e-5 N m s/rad at
    the joint) sliding from 10 rad/s with gravity off: while v >> v_s its motion is the closed
    form of J v' = -c - b v, v(t) = (v0 + c/b) e^(-b t / J) - c/b, q(t) - q0 = J/b (v0 + c/b)
    (1 - e^(-b t / J)) - c t / b, and the kinetic energy it loses is the friction work
    c (q - q0) + b int v^2 dt. The split (RK4, then backward-Euler friction: Lie splitting) is
    first order in the step: the errors halve with it (measured: 7.2e-3 rad/s and 2.3e-4 rad at
    1 ms over 60 ms); without the position's share of the friction's velocity change the angle's
    error is 17 x larger (3.8e-3 rad). The compiled physics is the same to rounding."""
    v0 = np.zeros(5)
    v0[4] = 10.0
    ticks, T = 60, 0.06
    errors = []
    for substeps in (1, 2):
        loop = _held_loop(substeps, v0, gravity=False)
        true = loop.true_mech
        J = dynamics.mass_and_bias(true.model, true.data, true.state(loop.q, loop.v))[0][4, 4]
        c, b = loop.drives.coulomb[4], loop.drives.viscous[4]
        qs, vs = _slide(loop, ticks)
        u = v0[4] + c / b
        v_T = u * np.exp(-b * T / J) - c / b
        q_T = J / b * u * (1.0 - np.exp(-b * T / J)) - c / b * T
        assert np.abs(qs[:, :4] - qs[0, :4]).max() == 0.0  # (the other joints stay held)
        errors.append((qs[-1, 4] - qs[0, 4] - q_T, vs[-1, 4] - v_T))
        if substeps == 1:
            # the energy lost against the friction work of the closed form
            work = c * q_T + b * (J / (2 * b) * u**2 * (1 - np.exp(-2 * b * T / J))
                                  - 2 * c / b * J / b * u * (1 - np.exp(-b * T / J)) + (c / b) ** 2 * T)
            lost = 0.5 * J * (v0[4] ** 2 - vs[-1, 4] ** 2)
            assert lost == pytest.approx(work, rel=1e-3)
            compiled = _slide(_held_loop(1, v0, gravity=False), ticks, compiled=True)
            np.testing.assert_allclose(compiled[0], qs, rtol=0, atol=1e-12)
            np.testing.assert_allclose(compiled[1], vs, rtol=0, atol=1e-9)
    (eq1, ev1), (eq2, ev2) = errors
    assert abs(ev1) < 1e-3 * v0[4] and abs(eq1) < 5e-4, errors  # (4e-3 without the position's share)
    assert 1.8 < eq1 / eq2 < 2.2 and 1.8 < ev1 / ev2 < 2.2, errors  # first order


def test_the_kinetic_energy_lost_is_the_friction_work():
    """Every joint sliding (the five-bar's coupled through the mass matrix), gravity off, no torque:
    over 30 ms the kinetic energy lost (Pinocchio's crba on the whole mechanism, armature
    included) equals the friction work int f(v) . v dt (Simpson's rule on the ticks) to first
    order in the physics step (1.7e-4 relative at 1 ms, 8e-5 at 0.5 ms)."""
    from scipy.integrate import simpson

    v0 = np.array([2.0, -1.5, 1.0, 0.8, 5.0])
    gaps = []
    for substeps in (1, 2):
        loop = _held_loop(substeps, v0, gravity=False)
        qs, vs = _slide(loop, 30)
        energy = np.array([loop.true_mech.kinetic_energy(q, v) for q, v in zip(qs, vs)])
        power = np.array([loop.drives.friction(v) @ v for v in vs])
        work = simpson(power, dx=loop.period)
        assert 0.1 * energy[0] < work < energy[0]  # (a real slide, not stopped)
        gaps.append((energy[0] - energy[-1] - work) / work)
    assert abs(gaps[0]) < 3e-4 and 1.7 < gaps[0] / gaps[1] < 2.3, gaps


def _compliant_loop(stiffness, substeps, demand=None):
    """The default device with compliant drives (``device.joint_stiffness`` [N m/rad], shape
    (5,)), no friction, gravity off, ideal encoders, a held torque demand (None: none), at rest
    at home with the springs relaxed."""
    device = {"joint_stiffness": list(stiffness), "coulomb_friction": [0] * 5, "viscous_friction": [0] * 5}
    return _held_loop(substeps, np.zeros(5), demand, gravity=False, device=device)


def test_a_compliant_drive_rings_at_the_two_mass_frequency():
    """The wrist roll's drive made compliant, k = 2 N m/rad: its rotor (J_m, the joint's
    armature, 8.6e-6 kg m^2) and its link (J_l, the rest of the roll's inertia, decoupled at
    home) twisted 1 mrad apart and let go ring at sqrt(k (1 / J_m + 1 / J_l)) (264 Hz), the
    twist theta_m - q = 1e-3 cos(w t) to RK4's phase error (4e-4 rad after 40 ms at 0.1 ms
    steps; sqrt(k / J_m) would be 76 Hz); their momentum J_m omega_m + J_l v stays 0;
    the encoder reads the rotor. The compiled loop refuses the config by its field."""
    from haptic_pin.simulation.kernel_loop import compiled_plant, unsupported_plant

    k = np.array([0.0, 0.0, 0.0, 0.0, 2.0])
    loop = _compliant_loop(k, substeps=10)
    assert list(loop.compliant) == [4]
    M = dynamics.mass_and_bias(loop.true_mech.model, loop.true_mech.data, loop.true_mech.state(loop.q, loop.v))[0]
    J_m = loop.rotor_inertia[0]
    J_l = M[4, 4] - J_m
    assert J_m == pytest.approx(loop.true_mech.model.armature[loop.true_mech.chain.idx_ind[4]])
    w = np.sqrt(k[4] * (1.0 / J_m + 1.0 / J_l))
    loop.motor_q = loop.motor_q + 1e-3
    reference = HandReference.still(np.zeros(2), np.eye(3))
    twist, momentum, read = [], [], []
    for _ in range(40):  # 40 ms, ~10 periods
        tau = loop.tick()
        read.append(loop.estimator.q if loop.estimator.q is not None else loop.measured()[0])
        loop.physics(tau, reference)
        twist.append(loop.motor_q[0] - loop.q[4])
        momentum.append(J_m * loop.motor_v[0] + J_l * loop.v[4])
    t = np.arange(1, 41) * loop.period
    np.testing.assert_allclose(twist, 1e-3 * np.cos(w * t), rtol=0, atol=1e-3 * 1e-3)  # (RK4's phase: 4e-4)
    assert np.abs(momentum).max() < 1e-15
    assert loop.measured()[0][4] == loop.motor_q[0] and loop.measured()[0][4] != loop.q[4]
    assert unsupported_plant(loop) == "device.joint_stiffness (a compliant drive)" and compiled_plant(loop) is None


def test_compliant_drives_conserve_energy_at_rk4s_order():
    """Every drive compliant (k from 0.5 to 50 N m/rad), the rotors set spinning, no friction,
    gravity off: the energy of links (Pinocchio's crba, less the rotors' share of the armature),
    rotors and springs, E = T(q, v) - J_m v_C^2 / 2 + J_m omega_m^2 / 2 + k (theta_m - q)^2 / 2,
    is conserved to RK4's order: its drift over 50 ms falls ~16 x as the step halves."""
    k = np.array([50.0, 40.0, 5.0, 5.0, 0.5])
    drift = []
    for substeps in (4, 8):
        loop = _compliant_loop(k, substeps)
        loop.motor_v = np.array([3.0, -2.0, 4.0, 2.0, 6.0])

        def energy(loop=loop):
            c = loop.compliant
            J_m = loop.rotor_inertia
            links = loop.true_mech.kinetic_energy(loop.q, loop.v) - 0.5 * J_m @ loop.v[c] ** 2
            return links + 0.5 * J_m @ loop.motor_v**2 + 0.5 * k[c] @ (loop.motor_q - loop.q[c]) ** 2

        start = energy()
        _slide(loop, 50)
        drift.append(abs(energy() - start) / start)
    assert drift[0] < 1e-4 and drift[0] / drift[1] > 10.0, drift


def test_a_compliant_drive_is_refused_where_it_is_not_modelled():
    """Replay imposes the links' motion and the stability analysis linearises rigid drives:
    both refuse ``device.joint_stiffness`` by name, before computing anything."""
    from haptic_pin import ConfigError, simulate
    from haptic_pin.stability.predictive import linearise

    config = SimulationConfig().replace({"device": {"joint_stiffness": [0, 0, 0, 0, 2.0]},
                                         "session": {"duration": 0.1}})
    with pytest.raises(ConfigError, match="device.joint_stiffness"):
        simulate(config)
    with pytest.raises(ConfigError, match="device.joint_stiffness"):
        linearise(config.replace({"mode": "coupled"}), Mechanism.default())


def test_port_work_is_the_devices_energy_balance():
    """The true port work (the hand's wrench on the device times the tool's velocity, integrated
    with the physics) against the device's own energy balance, with a held drive torque and the
    hand's spring and damper pulling the tool towards a point 1 cm off, no friction: the energy
    the hand put in plus what the drives put in (the held torque times the displacement: exact
    for a zero-order hold) is the device's kinetic and potential energy change, to RK4's order:
    the error falls by a ratio that tends to 16 as the step halves (13.4, 14.8, 15.4 from 2 ms to
    0.25 ms; asserted: an observed order above 3.8 from 1 ms to 0.5 ms)."""
    mech = Mechanism.default()
    hand = Hand(np.array([0.2, 0.2, 1e-5, 5e-4, 5e-4]), np.array([300.0, 300.0, 0.1, 0.75, 0.75]),
                np.array([4.0, 4.0, 1e-3, 1e-2, 1e-2]))
    q0 = mech.inverse_kinematics([0.01, 0.17, 0.3, 0.1, -0.1])
    position, rotation = mech.tool_pose(mech.inverse_kinematics([0.0, 0.16, 0.0, 0.0, 0.0]))
    tau = np.array([0.02, -0.015, 1e-3, -2e-3, 1e-3])
    errors = []
    for period in (1e-3, 5e-4):
        loop = _free_loop(mech, hand, 1, period)
        loop.measure_port_work = True
        loop.start(q0, np.array([0.3, -0.2, 0.5, 0.2, 1.0]), np.zeros(5))
        device_energy = mech.kinetic_energy(loop.q, loop.v) + mech.potential_energy(loop.q)
        port, drive = 0.0, 0.0
        steps = int(round(0.2 / period))
        reference = HandReference.still(position[:2] + np.array([0.01, -0.005]), rotation)  # the hand pulls
        for _ in range(steps):
            q_before = loop.q
            loop.physics(tau, reference)
            port += loop.port_work.sum()
            drive += tau @ (loop.q - q_before)
        change = mech.kinetic_energy(loop.q, loop.v) + mech.potential_energy(loop.q) - device_energy
        errors.append(abs(port + drive - change))
        assert errors[-1] < 1e-6 * abs(port)
    assert np.log2(errors[0] / errors[1]) > 3.8


def test_port_work_with_friction_is_the_hands_energy_balance():
    """The true port work is what the hand gives up. The hand a mass and a spring (no damper; its
    rotational stiffness isotropic, so K log3 is a potential's gradient: E_h = T_h + V_h) pulling
    the tool towards a still point 1 cm off, a held drive torque, the drives' friction on every
    joint (the default device's) as they slide: the port work W plus the change of E_h is 0 in
    continuous time. The friction step's position share moves the tool by J (dt / 2) dv against
    the hand's pull, and the port work integrates that displacement, so the balance holds at the
    split's first order (measured: 3.1e-5 of W at 0.5 ms, halving with the step; without the
    share's term it was off by 1 % of W, 7.5e-5 J at 1 ms). With the plain Lie split
    (friction_position_share 0: the friction moves no position) it holds to RK4's order (the
    error / 39 from 1 to 0.5 ms, measured)."""
    from haptic_pin.config import DeviceConfig

    mech = Mechanism.default()
    hand = Hand(np.array([0.2, 0.2, 1e-5, 5e-4, 5e-4]), np.array([300.0, 300.0, 0.5, 0.5, 0.5]), np.zeros(5))
    q0 = mech.inverse_kinematics([0.01, 0.17, 0.3, 0.1, -0.1])
    position, rotation = mech.tool_pose(mech.inverse_kinematics([0.0, 0.16, 0.0, 0.0, 0.0]))
    reference = HandReference.still(position[:2] + np.array([0.01, -0.005]), rotation)  # the hand pulls
    tau = np.array([0.02, -0.015, 1e-3, -2e-3, 1e-3])
    device = DeviceConfig()
    config = SimulationConfig.ideal(mode="coupled").replace({"device": {
        "coulomb_friction": list(device.coulomb_friction), "viscous_friction": list(device.viscous_friction)}})

    def hand_energy(q, v):
        st = mech.chain.state(q, v)
        v_task = st.jacobian @ v
        x_err = np.concatenate((reference.position - st.position_tool_in_world[:2],
                                pin.log3(st.rotation_tool_to_world.T @ reference.rotation)))
        return 0.5 * v_task @ (hand.mass * v_task) + 0.5 * x_err @ (hand.stiffness * x_err)

    def imbalance(period, share):
        """(W + Delta E_h, W) [J] over 0.2 s at the physics step ``period`` [s]."""
        drives = Drives(mech.actuators, config.device)
        loop = CoupledLoop(OpenLoopController(mech.clone(), config.environment), mech, drives,
                           JointEstimator(config.encoder, drives.ratio, period),
                           ForceSensor(config.sensor, period, np.random.default_rng(0)), hand, period, 1)
        loop.friction_position_share = share
        loop.measure_port_work = True
        loop.start(q0, np.array([0.3, -0.2, 0.5, 0.2, 1.0]), np.zeros(5))
        e0, work, slid = hand_energy(loop.q, loop.v), 0.0, 0.0
        for _ in range(int(round(0.2 / period))):
            loop.physics(tau, reference)
            work += loop.port_work.sum()
            slid = max(slid, float(np.min(np.abs(loop.v) / drives.friction_velocity)))
        assert slid > 10.0  # (every joint slid, its friction at the Coulomb level, at some time)
        return work + hand_energy(loop.q, loop.v) - e0, work

    shared = [imbalance(period, 0.5) for period in (5e-4, 2.5e-4)]
    for error, work in shared:
        assert abs(error) < 1e-4 * abs(work)
    assert 1.7 < shared[0][0] / shared[1][0] < 2.3  # first order, as the split
    lie = [imbalance(period, 0.0)[0] for period in (1e-3, 5e-4)]
    assert abs(lie[0]) / abs(lie[1]) > 12.0
