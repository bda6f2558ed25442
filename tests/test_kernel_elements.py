"""The law's elements in the compiled loop (src/law_elements.cpp, haptic_pin.simulation.kernel_loop)
against their Python references: the passivity layer (haptic_pin.passivity, its record and the
true port energy), inertia "observer" (haptic_pin.observer), the sensor-bias observer
(``controller.bias_cutoff``) and an identified torque compensation, each alone and all together.

Period by period from the Python loop's state (``pull``, one compiled tick and physics, ``push``)
the two agree to rounding: the matrix-vector products are Eigen's in C++ and OpenBLAS's in NumPy,
which round differently (the sums follow NumPy's order). Whole sessions, where the closed loop
carries rounding on, are compared at the twin tests' 1e-9 N (tests/test_kernel_loop.py)."""

import functools

import numpy as np
import pytest
from test_kernel_loop import DELTA, DELTA_SIM, FORCE_ATOL, ROOT

from haptic_pin import Mechanism
from haptic_pin.identification.model import DriveCompensation
from haptic_pin.simulation import SimulationConfig, load_config, runner, simulate
from haptic_pin.simulation.coupled import CoupledLoop, HandReference
from haptic_pin.simulation.kernel_loop import CompiledLoop, unsupported
from haptic_pin.simulation.loop import build_loop

BONE_PASSIVE = ROOT / "docs/bone_passive.toml"
COMPENSATION = DriveCompensation(gain=np.array([1.05, 0.95, 1.0, 1.02, 0.98]), coulomb=np.full(5, 0.004),
                                 viscous=np.full(5, 2e-4), velocity=0.05)
"""An identified model's compensation (drive gains 2-5 % off, friction, a sign velocity)."""
TORQUE_ATOL = 1e-10  # [N m] whole sessions (the observer's and the layer's feedback carry rounding on)
ENERGY_ATOL = 1e-12  # [J] the layer's record over whole sessions (energies of ~1e-2 J)

ELEMENTS = {
    "passivity port (bone_passive.toml)": ({}, None),
    "passivity per axis, 50 ms window": ({"passivity": {"mode": "axis", "axes": None, "window": 0.05}}, None),
    "inertia observer": ({"passivity": {"mode": "off"}, "controller": {"inertia": "observer"}}, None),
    "sensor-bias observer": ({"passivity": {"mode": "off"}, "controller": {"bias_cutoff": 0.5}}, None),
    "torque compensation": ({"passivity": {"mode": "off"}}, COMPENSATION),
    "all together": ({"controller": {"inertia": "observer", "bias_cutoff": 0.5},
                      "passivity": {"mode": "axis", "axes": None, "window": 0.05}}, COMPENSATION),
}


def _config(overrides, duration):
    return load_config(BONE_PASSIVE).replace({"session": {"duration": duration}, **overrides})


def _setup(config, compensation, mech=None):
    """The closed loop as simulate builds it (runner.coupled_setup), with the compensation given."""
    setup = runner.coupled_setup(config, mech or Mechanism.default(), "closed")
    setup.loop.controller.torque_compensation = compensation
    return setup


def _target(reference, k):
    p, r, v = reference
    kn = min(k + 1, len(p) - 1)
    return HandReference(p[k], p[kn], r[k], v[k], v[kn])


def _relative(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / (1.0 + np.abs(np.asarray(b))), initial=0.0))


def _layer_state(loop):
    layer = loop.controller.passivity
    return {} if layer is None else layer.kernel_state(loop.n)


@pytest.mark.parametrize("element", list(ELEMENTS))
def test_one_period_equals_the_python_loop_and_its_state_goes_through_pull_and_push(element):
    """From the Python loop's state at each period of a 0.3 s session (pull), one compiled tick and
    physics give the Python period's torque, wrenches, reading, true port work and the next state
    (push: the loop's state vector, the layer's whole state, the observers'), to rounding."""
    overrides, compensation = ELEMENTS[element]
    config = _config(overrides, 0.3)
    python, twin = (_setup(config, compensation) for _ in range(2))
    for loop in (python.loop, twin.loop):
        loop.measure_port_work = loop.controller.passivity is not None
    compiled = CompiledLoop(twin.loop, twin.environment)
    worst = dict.fromkeys(("tau", "wrench", "state", "layer", "port_work"), 0.0)
    damped = False
    for k in range(len(python.trajectory.time)):
        compiled.pull(python.loop)
        tau_p, f_user_p, _, _ = python.loop.step(_target(python.reference, k), python.loop.controller.environment)
        tau_c = compiled.tick()
        f_user_c, _ = compiled.physics(tau_c, _target(python.reference, k))
        compiled.push()
        assert compiled.saturated == python.loop.saturated
        worst["tau"] = max(worst["tau"], _relative(tau_c, tau_p))
        worst["wrench"] = max(worst["wrench"], _relative(f_user_c, f_user_p), _relative(twin.loop.reading,
                                                                                          python.loop.reading))
        assert twin.loop.state_layout() == python.loop.state_layout()
        worst["state"] = max(worst["state"], _relative(twin.loop.state_vector(), python.loop.state_vector()))
        got, want = _layer_state(twin.loop), _layer_state(python.loop)
        assert got.keys() == want.keys()
        for key in want:
            worst["layer"] = max(worst["layer"], _relative(got[key], want[key]))
        damped = damped or bool(got and got["alpha"].any())
        if python.loop.port_work is not None:
            work = float(np.abs(compiled.port_work - python.loop.port_work).max())
            worst["port_work"] = max(worst["port_work"], work)
    # (relative to 1 + |x|; the state's largest is the device's acceleration at the period's end,
    # from the mass solve, as without the elements: tests/test_kernel_loop.py)
    assert max(worst["tau"], worst["wrench"], worst["layer"]) < 1e-13 and worst["state"] < 1e-11, worst
    assert worst["port_work"] < 1e-15, worst  # [J] (a period's work: ~1e-5 J)
    if python.loop.controller.passivity is not None:
        assert damped, "the layer never damped"
    if python.loop.controller.observer is not None:
        assert np.abs(python.loop.controller.observer.x[:, 2]).max() > 0.1  # (it estimated accelerations)


def _session_pair(config, compensation=None, mech=None, monkeypatch=None):
    """simulate() compiled (checked to be) and on the Python loop, same config."""
    ran = []
    monkeypatch.setattr(runner, "build_loop", lambda *args, **kw: ran.append(type(built := build_loop(*args, **kw)))
                        or built)
    kwargs = {"torque_compensation": compensation}
    compiled = simulate(config, mech=mech() if mech else Mechanism.default(), **kwargs)
    assert ran and set(ran) == {CompiledLoop}, "the compiled loop did not run"
    monkeypatch.setattr(runner, "build_loop", functools.partial(build_loop, backend="python"))
    reference = simulate(config, mech=mech() if mech else Mechanism.default(), **kwargs)
    return compiled, reference


def _assert_close_metrics(got, want, key="passivity"):
    if isinstance(want, dict):
        assert got.keys() == want.keys(), key
        for k in want:
            _assert_close_metrics(got[k], want[k], f"{key}.{k}")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), key
    else:
        assert got == want, key


def _assert_equal_sessions(compiled, reference):
    for name, loop in compiled.loops.items():
        ref = reference.loops[name]
        for field in ("f_des", "f_user", "f_sensor"):
            np.testing.assert_allclose(getattr(loop, field), getattr(ref, field), rtol=0, atol=FORCE_ATOL,
                                       err_msg=f"{name} {field}")
        np.testing.assert_allclose(loop.tau, ref.tau, rtol=0, atol=TORQUE_ATOL, err_msg=name)
        np.testing.assert_array_equal(loop.saturated, ref.saturated)
        assert (loop.passivity is None) == (ref.passivity is None)
        if ref.passivity is not None:
            assert loop.passivity.keys() == ref.passivity.keys() and loop.passivity["axes"] == ref.passivity["axes"]
            for key, value in ref.passivity.items():
                if key != "axes":
                    atol = FORCE_ATOL if key == "added" else ENERGY_ATOL
                    np.testing.assert_allclose(loop.passivity[key], value, rtol=0, atol=atol, err_msg=f"{name} {key}")
            _assert_close_metrics(loop.passivity_metrics(), ref.passivity_metrics())
        assert np.abs(ref.f_user).max() > 0.1 and loop.diverged_at is None


@pytest.mark.slow
@pytest.mark.parametrize("element", list(ELEMENTS))
def test_whole_session_equals_the_python_loop(element, monkeypatch):
    """simulate() of a 0.5 s coupled bone session with the element runs the compiled loop and gives
    the Python loop's wrenches (1e-9 N), torques, saturation and passivity record."""
    overrides, compensation = ELEMENTS[element]
    compiled, reference = _session_pair(_config(overrides, 0.5), compensation, monkeypatch=monkeypatch)
    _assert_equal_sessions(compiled, reference)
    if reference.loops["closed_loop"].passivity is not None:  # (the layer damped)
        assert reference.loops["closed_loop"].passivity_metrics()["active_fraction"] > 0.05


@pytest.mark.slow
def test_whole_delta_session_with_every_element_equals_the_python_loop(monkeypatch):
    """The delta (three translations, n_ind = 3) with the per-axis layer and both observers."""
    config = load_config(DELTA_SIM).replace({"session": {"duration": 0.5}, "control": "closed", "controller": {
        "inertia": "observer", "bias_cutoff": 1.0}, "passivity": {"mode": "axis"}})
    compiled, reference = _session_pair(config, mech=lambda: Mechanism.from_urdf(None, loops=DELTA),
                                        monkeypatch=monkeypatch)
    _assert_equal_sessions(compiled, reference)


def test_run_from_a_pulled_state_and_pushed_back_equals_the_python_loop():
    """State round trip mid-session, every element on: the Python loop steps 150 periods; the
    compiled one pulls that state, runs the last 250 in one call and pushes it back. Against a
    Python loop stepped all 400: the wrenches of those 250, then the state vector, the layer's
    whole state and the observers' at the push, and one more Python period from there."""
    overrides, compensation = ELEMENTS["all together"]
    config = _config(overrides, 0.4)
    reference, mixed = (_setup(config, compensation) for _ in range(2))
    env = reference.environment
    n = len(reference.trajectory.time)
    f_ref = np.array([reference.loop.step(_target(reference.reference, k), env)[1] for k in range(n)])
    for k in range(150):
        mixed.loop.step(_target(mixed.reference, k), env)
    compiled = CompiledLoop(mixed.loop, mixed.environment)  # (pulls the state)
    out = compiled.run(*(x[150:] for x in mixed.reference))
    compiled.push()
    np.testing.assert_allclose(out["f_user"], f_ref[150:], rtol=0, atol=FORCE_ATOL)
    assert mixed.loop.state_layout() == reference.loop.state_layout()
    assert _relative(mixed.loop.state_vector(), reference.loop.state_vector()) < 1e-9
    got, want = _layer_state(mixed.loop), _layer_state(reference.loop)
    assert got.keys() == want.keys() and got["tick"] == want["tick"] == n and got["started"] == 1.0
    for key in want:
        assert _relative(got[key], want[key]) < 1e-9, key
    for loop in (mixed.loop, reference.loop):
        assert loop.controller.observer.x is not None and loop.controller._last_f_in is not None
    last = [loop.step(_target(reference.reference, n - 1), env)[1] for loop in (mixed.loop, reference.loop)]
    np.testing.assert_allclose(last[0], last[1], rtol=0, atol=FORCE_ATOL)


@pytest.mark.parametrize("overrides", [{}, {"device": {"zero_order_hold": False, "delay": 2}},
                                       {"passivity": {"mode": "port", "axes": None, "window": 0.05},
                                        "controller": {"bias_cutoff": 0.5}}],
                         ids=["per axis, hold", "per axis, no hold, delay 2", "port, window, bias observer"])
def test_replay_with_the_passivity_layer_equals_the_python_loop(overrides, monkeypatch):
    """A 1 s replay of both default laws on a stiffer tissue with the layer on every row (no bias
    margin: it damps 9-60 % of the samples): the compiled force loop gives the Python loop's
    wrenches, readings, torques and the layer's record. (Rounding apart: the damper's
    deficit / (T |v_f|^2) at small speeds amplifies it, to ~1e-11 N over the second.)"""
    config = SimulationConfig().replace({"session": {"duration": 1.0}, "environment": {
        "stiffness": [2483.0, 2483.0, 0.2, 1.2, 0.05]}, "passivity": {"mode": "axis", "bias_margin": False}})
    config = config.replace(overrides)
    compiled = simulate(config, mech=Mechanism.default())
    monkeypatch.setattr(runner, "replay_force_loop", lambda *args: None)
    reference = simulate(config, mech=Mechanism.default())
    for name, loop in compiled.loops.items():
        ref = reference.loops[name]
        for field in ("f_user", "f_sensor", "tau"):
            np.testing.assert_allclose(getattr(loop, field), getattr(ref, field), rtol=0, atol=FORCE_ATOL,
                                       err_msg=f"{name} {field}")
        np.testing.assert_array_equal(loop.saturated, ref.saturated)
        assert loop.passivity.keys() == ref.passivity.keys()
        for key, value in ref.passivity.items():
            if key != "axes":
                atol = FORCE_ATOL if key == "added" else ENERGY_ATOL
                np.testing.assert_allclose(loop.passivity[key], value, rtol=0, atol=atol, err_msg=f"{name} {key}")
        assert ref.passivity_metrics()["active_fraction"] > 0.05, name


def test_what_the_kernel_still_does_not_cover_runs_the_python_loop(monkeypatch):
    """unsupported() names each element of another kind than the Python reference's, and simulate()
    then runs the Python loop; the four elements covered never run the Python loop's step."""
    config = _config({"controller": {"inertia": "observer", "bias_cutoff": 0.5}}, 0.1)
    setup = _setup(config, COMPENSATION)
    env = setup.environment
    assert unsupported(setup.loop, env) is None
    controller = setup.loop.controller
    controller.torque_compensation = lambda tau, v: tau
    assert "torque compensation of another kind" in unsupported(setup.loop, env)
    controller.torque_compensation = None

    class Layer(type(controller.passivity)):
        pass

    class Observer(type(controller.observer)):
        pass

    layer, observer = controller.passivity, controller.observer
    controller.passivity = Layer.__new__(Layer)
    assert "passivity layer Layer" in unsupported(setup.loop, env)
    controller.passivity = layer
    controller.observer = Observer.__new__(Observer)
    assert "observer Observer" in unsupported(setup.loop, env)
    controller.observer = observer
    assert unsupported(setup.loop, env) is None

    def refuse(*args, **kwargs):
        raise AssertionError("the Python loop ran")

    monkeypatch.setattr(CoupledLoop, "step", refuse)
    result = simulate(config, mech=Mechanism.default(), torque_compensation=COMPENSATION)
    assert np.all(np.isfinite(result.loops["closed_loop"].f_user))
    monkeypatch.undo()
    ran = []
    monkeypatch.setattr(runner, "build_loop", lambda *args, **kw: ran.append(type(built := build_loop(*args, **kw)))
                        or built)
    simulate(config, mech=Mechanism.default(), torque_compensation=lambda tau, v: tau)
    assert ran == [CoupledLoop]


def test_the_python_loop_and_the_layer_start_alike():
    """start() resets the compiled layer and observers as CoupledLoop.start resets the law."""
    overrides, compensation = ELEMENTS["all together"]
    setup = _setup(_config(overrides, 0.1), compensation)
    compiled = CompiledLoop(setup.loop, setup.environment)
    compiled.run(*setup.reference)
    compiled._kernel.start(*(np.ascontiguousarray(x) for x in (setup.trajectory.q[0], setup.trajectory.v[0],
                                                               setup.trajectory.a[0])))
    compiled.push()
    fresh = _setup(_config(overrides, 0.1), compensation)
    assert _layer_state(setup.loop).keys() == _layer_state(fresh.loop).keys()
    for key, value in _layer_state(fresh.loop).items():
        np.testing.assert_array_equal(_layer_state(setup.loop)[key], value, err_msg=key)
    assert setup.loop.controller.observer.x is None and setup.loop.controller._last_f_in is None
    np.testing.assert_array_equal(setup.loop.controller.bias, 0.0)


def test_the_default_config_still_runs_without_elements():
    """No element configured: the kernel holds none (no state to carry)."""
    setup = runner.coupled_setup(SimulationConfig().replace({"session": {"duration": 0.1}}), Mechanism.default(),
                                 "closed")
    kernel = CompiledLoop(setup.loop, setup.environment)._kernel
    assert kernel.get_passivity_state() is None and kernel.get_observer_state() is None


def test_the_loop_protocols_state_vector_carries_the_elements_memory():
    """CompiledLoop.state_vector / set_state_vector (the Loop protocol, laid out as the Python
    loop's state_layout) with every element on: the observer's [q, v, a], the bias estimate and
    the last F_in in the law's memory, the passivity layer's state; set from a vector, the next
    periods are the Python loop's set from the same vector."""
    overrides, compensation = ELEMENTS["all together"]
    python, twin = (_setup(_config(overrides, 0.2), compensation) for _ in range(2))
    for setup in (python, twin):
        for k in range(100):
            setup.loop.step(_target(setup.reference, k), setup.environment)
    compiled = CompiledLoop(twin.loop, twin.environment)
    layout = python.loop.state_layout()
    assert compiled.state_layout() == layout and {"law_observer", "law_sensor_bias", "law_last_f_in"} <= set(layout)
    np.testing.assert_array_equal(compiled.state_vector(), python.loop.state_vector())
    # a state neither loop was in (the layer's entries as they are: its flags and counters are integers)
    scale = np.concatenate([np.full(size, 1.0 if name.startswith("passivity_") else 1.0 + 1e-6)
                            for name, size in layout.items()])
    x = python.loop.state_vector() * scale
    python.loop.set_state_vector(x)
    compiled.set_state_vector(x)
    np.testing.assert_array_equal(compiled.state_vector(), x)
    for k in range(100, 150):
        target = _target(python.reference, k)
        tau_p, f_user_p, _, _ = python.loop.step(target, python.environment)
        tau_c, f_user_c, _, _ = compiled.step(target)
        assert _relative(tau_c, tau_p) < 1e-12 and _relative(f_user_c, f_user_p) < 1e-12, k
    assert _relative(compiled.state_vector(), python.loop.state_vector()) < 1e-9
