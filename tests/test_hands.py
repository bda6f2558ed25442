"""The hand model (haptic_pin.hands, data/hands.toml): grips and spread read from the data file with
their sources, a config's grip or numbers, the device's handle beyond the sensor, the hand set;
the sensor of the coupled loop against the hand's and handle's inertia it must read; and the
analysis' neutral eigenvalues against a reduced matrix built apart."""

import re
from pathlib import Path

import numpy as np
import pytest

from haptic_pin import ConfigError, Mechanism
from haptic_pin.hands import GRIPS, PAPER_HANDLE, grip_impedance, hand_set, handle_mass
from haptic_pin.simulation import SimulationConfig
from haptic_pin.simulation.coupled import coupled_hand
from haptic_pin.taskspace import PAPER_TASK

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "haptic_pin" / "data" / "hands.toml"
DELTA = ROOT / "examples" / "delta" / "delta.toml"


def test_every_number_of_the_data_file_names_its_source():
    """Each value line of hands.toml carries a comment, or sits in a grip/spread table whose header
    line does, and every source key cited is defined in the file's header."""
    text = DATA.read_text()
    defined = set(re.findall(r"^#\s+\[([A-Za-z]+\d+)\]", text, flags=re.M))
    assert {"FC12", "ICT06", "HH97", "HC02", "vB15", "Ts95"} <= defined
    assert set(re.findall(r"\[([A-Za-z]+\d\d)\]", text)) <= defined
    header_commented = False
    for line in text.splitlines():
        if line.startswith("["):
            header_commented = "#" in line or line.strip() in ("[stylus]", "[handle]")
        elif re.match(r"^[a-z_]+ = [\[\d.]", line) and line.split("=", 1)[0].strip() not in ("tilt_radius",):
            assert "#" in line or header_commented, line


@pytest.mark.parametrize("grasp", ["stylus", "handle"])
def test_grips_lie_inside_the_spread_and_rise_with_the_grip(grasp):
    task = PAPER_TASK
    values = [grip_impedance(grasp, grip, task) for grip in GRIPS]
    corners = [case for case in hand_set(SimulationConfig().replace({"hand": {"grasp": grasp}}), task)
               if case.kind == "corner"]
    low = np.min([c.hand["mass"] for c in corners], axis=0), np.min([c.hand["stiffness"] for c in corners], axis=0)
    high = np.max([c.hand["mass"] for c in corners], axis=0), np.max([c.hand["stiffness"] for c in corners], axis=0)
    for mass, stiffness, _ in values:
        assert np.all(low[0] <= mass) and np.all(mass <= high[0])
        assert np.all(low[1] <= stiffness) and np.all(stiffness <= high[1])
    # light -> firm: damping and stiffness rise with the grip force (Hasser & Cutkosky 2002, Fu & Cavusoglu 2012)
    assert np.all(np.diff([v[2] for v in values], axis=0) > 0) and np.all(np.diff([v[1] for v in values], axis=0) > 0)


def test_a_grip_maps_onto_the_task_rows():
    """Translations take the translational impedance, the roll about X' the roll values, the tilts
    about Y' and Z' the translational ones at the fingers' 5 cm (m r^2, k r^2, b r^2); a three-row
    translation task (the delta) the translational values only."""
    mass, stiffness, damping = grip_impedance("stylus", "nominal", PAPER_TASK)
    np.testing.assert_allclose(mass, [0.1, 0.1, 1e-5, 0.1 * 0.05**2, 0.1 * 0.05**2])
    np.testing.assert_allclose(stiffness, [300.0, 300.0, 0.1, 300.0 * 0.05**2, 300.0 * 0.05**2])
    delta = Mechanism.from_urdf(None, loops=DELTA).task
    mass, stiffness, damping = grip_impedance("handle", "nominal", delta)
    np.testing.assert_allclose(mass, [0.554] * 3) and np.testing.assert_allclose(damping, [6.45] * 3)


def test_a_config_gives_a_grip_or_numbers_and_the_run_keeps_the_numbers():
    light = SimulationConfig().replace({"hand": {"grip": "light"}})
    assert light.hand.mass is None
    resolved = light.for_task(PAPER_TASK)
    assert resolved.hand.grip is None and resolved.hand.mass == tuple(grip_impedance("stylus", "light", PAPER_TASK)[0])
    assert resolved.device.handle_mass == PAPER_HANDLE
    again = SimulationConfig.from_mapping(resolved.to_dict())  # what summary.json repeats
    assert again.for_task(PAPER_TASK) == resolved
    assert SimulationConfig.from_mapping(light.to_dict()).hand == light.hand  # (None numbers: the grip's)
    with pytest.raises(ConfigError, match="a grip or its mass, stiffness and damping, not both"):
        SimulationConfig().replace({"hand": {"grip": "firm", "mass": [0.1] * 5}})
    for key, value in (("grip", "tight"), ("grasp", "fist")):
        with pytest.raises(ConfigError) as info:
            SimulationConfig().replace({"hand": {key: value}})
        assert info.value.key == f"hand.{key}"
    numbers = light.replace({"hand": {"mass": [0.1] * 5, "stiffness": [1.0] * 5, "damping": [1.0] * 5}})
    assert numbers.hand.grip is None  # numbers replace a grip


def test_the_handle_is_the_devices_and_the_released_hand_leaves_it_alone():
    delta = Mechanism.from_urdf(None, loops=DELTA).task
    config = SimulationConfig()
    np.testing.assert_array_equal(handle_mass(config.device, PAPER_TASK), PAPER_HANDLE)
    np.testing.assert_array_equal(handle_mass(config.device, delta), np.zeros(3))  # none declared
    hand = coupled_hand(config, PAPER_TASK)
    np.testing.assert_allclose(hand.mass, np.add(PAPER_HANDLE, config.hand.mass))
    released = coupled_hand(config.replace({"hand": {"grip": "released"}}), PAPER_TASK)
    np.testing.assert_array_equal(released.mass, PAPER_HANDLE)
    assert not released.stiffness.any() and not released.damping.any()
    with pytest.raises(ConfigError, match="device.handle_mass"):
        SimulationConfig().replace({"device": {"handle_mass": [0.1, 0.1]}})


def test_the_hand_set():
    cases = hand_set(SimulationConfig(), PAPER_TASK)
    kinds = [c.kind for c in cases]
    assert kinds == ["configured"] + ["grip"] * 3 + ["corner"] * 8 + ["released"]
    assert len({c.name for c in cases}) == len(cases)
    spread = [np.array(c.hand["mass"])[0] for c in cases if c.kind == "corner"]
    assert min(spread) == 0.005 and max(spread) == 0.3  # the stylus spread's ends


def test_the_sensor_reads_the_handles_and_hands_inertia():
    """The coupled loop's F_T on an ideal device, released: M_handle (J a + Jdot v) + the handle's
    gyroscopic term, with a computed independently from the device's and handle's joint-space
    dynamics; with a hand its spring and damper are subtracted too (F_T = M (J a + Jdot v) + g - F_s)."""
    from haptic_pin import dynamics
    from haptic_pin.simulation.coupled import HandReference

    mech = Mechanism.default()
    q, v = mech.home + 0.1, np.array([0.2, -0.1, 0.3, 0.1, -0.2])
    tau = np.array([0.01, -0.02, 1e-3, 2e-3, -1e-3])
    for grip in ("released", None):
        config = SimulationConfig.ideal(mode="coupled")
        if grip:
            config = config.replace({"hand": {"grip": grip}})
        hand = coupled_hand(config, PAPER_TASK)
        from haptic_pin.simulation.coupled import CoupledLoop

        loop = CoupledLoop(None, mech, type("D", (), {"friction": lambda self, v: 0 * v})(), None, None, hand,
                           1e-3, 1)
        st = mech.state(q, v)
        position, rotation = st.position_tool_in_world, st.rotation_tool_to_world
        ref = HandReference.still(position[:2] + 1e-3, rotation)
        a, wrench, _, _ = loop.acceleration(q, v, tau, ref, 0.0)
        M, h = dynamics.mass_and_bias(mech.model, mech.data, st)
        J, jdv = st.jacobian, st.jacobian_dot_v
        spring = hand.stiffness * np.r_[1e-3, 1e-3, 0, 0, 0] + hand.damping * (-(J @ v))
        gyro = hand.gyroscopic(J @ v)
        a_ref = np.linalg.solve(M + J.T @ np.diag(hand.mass) @ J, tau - h + J.T @ (spring - hand.mass * jdv - gyro))
        np.testing.assert_allclose(a, a_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(wrench, hand.mass * (J @ a_ref + jdv) + gyro - spring, rtol=1e-10, atol=1e-14)
        if grip == "released":
            assert not np.any(spring) and np.abs(wrench).max() > 0  # the handle's inertia alone


def test_neutral_eigenvalues_are_left_out_as_a_reduced_matrix_says():
    """rotation_scale = 0 with an integral: the three rotational integral states never change
    (rows of A equal to unit rows, eigenvalues exactly 1). The radius and mode leave them out;
    the reference: the same matrices with those states' rows and columns deleted."""
    from haptic_pin.stability import predictive as P
    from haptic_pin.stability.linearised import layout_offset

    mech = Mechanism.default()
    config = SimulationConfig.ideal(mode="coupled", control="closed").replace({"controller": {"rotation_scale": 0.0}})
    lin, _ = P.linearise(config, mech)
    assert lin.neutral == 3 and any("neutral" in a for a in lin.assumptions)
    start = layout_offset(lin.layout, "law_integral")
    frozen = np.arange(start + 2, start + 5)
    np.testing.assert_allclose(lin.A0[frozen], np.eye(len(lin.A0))[frozen], atol=1e-12)
    keep = np.setdiff1d(np.arange(len(lin.A0)), frozen)
    for k in (300.0, 3000.0, 15000.0):
        reduced = lin.matrix(k)[np.ix_(keep, keep)]
        assert lin.radius([k])[0] == pytest.approx(np.abs(np.linalg.eigvals(reduced)).max(), rel=1e-9)
    unreduced = np.abs(np.linalg.eigvals(lin.matrix(300.0))).max()
    assert unreduced >= 1.0 - 1e-9 > lin.radius([300.0])[0]  # (the frozen states would read "unstable")


def test_released_with_nothing_beyond_the_sensor_is_an_open_loop_named_so():
    from haptic_pin.stability.predictive import LinearisationError, predict

    config = SimulationConfig().replace({"mode": "coupled", "control": "closed", "hand": {"grip": "released"},
                                         "device": {"handle_mass": [0.0] * 5}})
    with pytest.raises(LinearisationError, match="force loop is open"):
        predict(config)


def test_a_bilateral_wall_holds_the_tool_outside_too_and_the_kernel_agrees():
    """environment.bilateral: the spring acts for d < 0 too (F = k d n); the compiled coupled loop
    equals the Python reference with it (a run that leaves the wall's surface both ways)."""
    from haptic_pin.environment import VirtualWall
    from haptic_pin.simulation import load_config, simulate

    task = Mechanism.from_urdf(None, loops=DELTA).task
    wall = VirtualWall(bilateral=True).for_task(task)
    outside = np.array([0.0, 0.0, 0.121])  # 1 mm above the floor z = 0.12
    np.testing.assert_allclose(wall.wrench(outside, None, np.zeros(3)), [0.0, 0.0, -3.0])
    assert not VirtualWall().for_task(task).wrench(outside, None, np.zeros(3)).any()
    config = load_config(ROOT / "examples" / "delta" / "delta_sim.toml").replace(
        {"control": "closed", "environment": {"bilateral": True}, "session": {"duration": 0.3}})
    runs = [simulate(config, Mechanism.from_urdf(None, loops=DELTA, backend=b)).loops["closed_loop"]
            for b in ("kernel", "python")]
    np.testing.assert_allclose(runs[0].f_user, runs[1].f_user, atol=1e-9)
