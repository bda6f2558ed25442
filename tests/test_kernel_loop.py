"""The compiled coupled loop (haptic_pin.simulation.kernel_loop, src/loop.cpp) against the Python
CoupledLoop: the period map along whole sessions with every default imperfection on, whole
sessions, the per-tick entry, failures, the fallback to the Python loop and bad input.

The coupled loop with Coulomb friction amplifies rounding: the Python loop itself, started one
ulp of q_0 apart, is 1e-6 N apart after 0.3 s and 0.05 N after 2 s (the friction's linearised
implicit kick at speeds of the order of v_s). So the two implementations are compared period by
period from the same state along 2 s sessions (the map the simulation iterates, everything on),
and whole 2 s sessions are compared where rounding is not amplified (Coulomb friction off)."""

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.control import ClosedLoopController, make_law
from haptic_pin.environment import FULL_SCALE
from haptic_pin.exceptions import InputError, LoopClosureError
from haptic_pin.passivity import PassivityLayer
from haptic_pin.simulation import SimulationConfig, load_config, runner, simulate
from haptic_pin.simulation.coupled import CoupledLoop, Hand, HandReference
from haptic_pin.simulation.kernel_loop import CompiledLoop, compiled_loop, unsupported
from haptic_pin.simulation.loop import build_loop

ROOT = Path(__file__).resolve().parent.parent
FORCE_ATOL = 1e-9  # [N, N m]
DELTA, DELTA_SIM = ROOT / "examples/delta/delta.toml", ROOT / "examples/delta/delta_sim.toml"


def _config(overrides=None, base=None):
    base = base or SimulationConfig().replace({"mode": "coupled", "control": "closed"})
    return base.replace({"session": {"duration": 2.0}, **(overrides or {})})


CONFIGS = {
    "default closed loop": _config(),
    "bone.toml": _config(base=load_config(ROOT / "docs/bone.toml")),
    "open loop, delay 2, 2 substeps": _config({"control": "open", "device": {"delay": 2}, "substeps": 2}),
    # the delta (three translations, three point loops) probing its wall, and a damped sphere
    "delta, wall": _config({"control": "closed"}, base=load_config(DELTA_SIM)),
    "delta, sphere, open loop": _config({"control": "open", "environment": {
        "type": "sphere", "stiffness": 2000.0, "damping": 3.0, "centre": [0.01, 0.0, 0.08], "radius": 0.04}},
        base=load_config(DELTA_SIM)),
}


class _Setup:
    """The session of a config and a factory of coupled loops on it (as runner._run_coupled)."""

    def __init__(self, config, backend="kernel", mech=None):
        self.mech = mech or Mechanism.default(backend=backend)
        self.config = config.for_joints(self.mech.independent_joints).for_task(self.mech.task)
        session = runner.make_session(self.config, self.mech.task)
        self.traj = session.joint_trajectory(self.mech.clone())
        self.true_mech = self.mech.with_mass_scale(self.config.device.mass_scale)
        self.reference = runner._reference(self.true_mech.clone(), self.traj)

    def loop(self, seed=5, law=None, passivity=None):
        config = self.config
        task = self.mech.task
        controller = make_law(law or config.control, self.mech.clone(), config.environment, config.controller,
                              task.full_scale, passivity)
        return build_loop(config, self.mech, controller=controller, backend="python",
                          rng=np.random.default_rng(seed), start=(self.traj.q[0], self.traj.v[0], self.traj.a[0]),
                          true_mech=self.true_mech.clone())

    def target(self, k):
        p, r, v = self.reference
        kn = min(k + 1, len(p) - 1)
        return HandReference(p[k], p[kn], r[k], v[k], v[kn])


@pytest.fixture(scope="module", params=list(CONFIGS))
def setup(request):
    mech = Mechanism.from_urdf(None, loops=DELTA) if request.param.startswith("delta") else None
    return _Setup(CONFIGS[request.param], mech=mech)


@pytest.mark.slow
def test_one_period_equals_the_python_loop_along_a_session(setup):
    """From the Python loop's state at every period of a 2 s session (every default
    imperfection on), one compiled period gives the Python period's torque, wrenches, reading,
    saturation and next state."""
    python = setup.loop()
    twin_source = setup.loop()  # the same instruments and seeds: its sensor draws the same noise
    compiled = CompiledLoop(twin_source, setup.config.environment)
    env = python.controller.environment  # (bound to the task, as runner._run_coupled passes it)
    worst = dict.fromkeys(("tau", "f_user", "f_des", "reading", "state"), 0.0)
    saturated = 0
    for k in range(len(setup.traj.time)):
        compiled.pull(python)
        tau_p, f_user_p, f_des_p, _ = python.step(setup.target(k), env)
        tau_c = compiled.tick()
        f_user_c, f_des_c = compiled.physics(tau_c, setup.target(k))
        compiled.push()
        assert compiled.saturated == python.saturated
        saturated += python.saturated
        for key, a, b in (("tau", tau_c, tau_p), ("f_user", f_user_c, f_user_p), ("f_des", f_des_c, f_des_p),
                          ("reading", twin_source.reading, python.reading)):
            worst[key] = max(worst[key], float(np.abs(a - b).max()))
        x_c, x_p = twin_source.state_vector(), python.state_vector()
        worst["state"] = max(worst["state"], float(np.max(np.abs(x_c - x_p) / (1.0 + np.abs(x_p)))))
    assert max(worst["f_user"], worst["f_des"], worst["reading"]) < FORCE_ATOL, worst
    assert worst["tau"] < 1e-11 and worst["state"] < 1e-9, worst
    assert np.abs(python.q - setup.traj.q[0]).max() > 1e-3  # the device moved
    assert np.abs(python.reading).max() > 0.1  # (and pressed into the environment)


@pytest.mark.slow
def test_whole_session_is_the_period_map_iterated(setup):
    """run() (one compiled call) gives what the compiled tick and physics give period by period,
    to the bit, and fills the outputs as runner._run_coupled does."""
    a, b = setup.loop(), setup.loop()
    out = CompiledLoop(a, setup.config.environment).run(*setup.reference)
    stepped = CompiledLoop(b, setup.config.environment)
    rows = {key: [] for key in ("tau", "f_user", "f_des", "f_sensor", "q", "saturated")}
    for k in range(len(setup.traj.time)):
        rows["q"].append(stepped.loop.q.copy())  # (push() keeps the Python loop at t_k)
        tau = stepped.tick()
        f_user, f_des = stepped.physics(tau, setup.target(k))
        stepped.push()
        for key, value in (("tau", tau), ("f_user", f_user), ("f_des", f_des), ("f_sensor", stepped.loop.reading),
                           ("saturated", stepped.saturated)):
            rows[key].append(np.copy(value))
    assert out["diverged"] is None and out["error"] is None
    for key, value in rows.items():
        np.testing.assert_array_equal(out[key], np.array(value), err_msg=key)


@pytest.mark.parametrize("coulomb", [True, False], ids=["every imperfection", "no Coulomb friction"])
@pytest.mark.parametrize("backend", ["kernel", "python"])
@pytest.mark.slow
def test_whole_session_equals_the_python_loop(backend, coulomb, monkeypatch):
    """simulate() of a 2 s coupled session, closed loop, every default imperfection on (mass
    error, Coulomb and viscous friction, drive gains, saturation, encoders, sensor noise, bias
    and filter) runs the compiled loop and equals the Python loop's session to 1e-9 N, on either
    backend. (With the friction step solved to convergence the loop no longer amplifies rounding:
    a single linearised step made two implementations drift apart by 5e-2 N within 2 s.)"""
    config = _config({} if coulomb else {"device": {"coulomb_friction": [0.0] * 5}})
    compiled = simulate(config, mech=Mechanism.default())
    monkeypatch.setattr(runner, "build_loop", functools.partial(build_loop, backend="python"))
    reference = simulate(config, mech=Mechanism.default(backend=backend))
    for name, loop in compiled.loops.items():
        ref = reference.loops[name]
        for field in ("f_des", "f_user", "f_sensor"):
            np.testing.assert_allclose(getattr(loop, field), getattr(ref, field), rtol=0, atol=FORCE_ATOL,
                                       err_msg=f"{name} {field}")
        np.testing.assert_allclose(loop.tau, ref.tau, rtol=0, atol=1e-11)
        np.testing.assert_array_equal(loop.saturated, ref.saturated)
        assert np.abs(ref.f_user).max() > 0.1 and loop.diverged_at is None


@pytest.mark.parametrize("environment", [{}, {"type": "sphere", "damping": 2.0}], ids=["wall", "sphere"])
@pytest.mark.slow
def test_whole_delta_session_equals_the_python_loop(environment, monkeypatch):
    """simulate() of a 2 s coupled session of the delta (three point loops, task x, y, z) pressing
    into its wall or a damped sphere, closed loop, with the example's friction, encoders and
    sensor noise: the compiled loop runs and equals the Python loop to 1e-9 N."""
    config = load_config(DELTA_SIM).replace({"session": {"duration": 2.0}, "control": "closed",
                                             "environment": environment})
    ran = []
    monkeypatch.setattr(runner, "build_loop", lambda *args, **kw: ran.append(type(built := build_loop(*args, **kw)))
                        or built)
    compiled = simulate(config, mech=Mechanism.from_urdf(None, loops=DELTA))
    assert ran == [CompiledLoop]
    monkeypatch.setattr(runner, "build_loop", functools.partial(build_loop, backend="python"))
    reference = simulate(config, mech=Mechanism.from_urdf(None, loops=DELTA))
    loop, ref = compiled.loops["closed_loop"], reference.loops["closed_loop"]
    for field in ("f_des", "f_user", "f_sensor"):
        np.testing.assert_allclose(getattr(loop, field), getattr(ref, field), rtol=0, atol=FORCE_ATOL, err_msg=field)
    np.testing.assert_allclose(loop.tau, ref.tau, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(loop.saturated, ref.saturated)
    assert np.abs(ref.f_des[:, 2]).max() > 0.5 and loop.diverged_at is None


def test_per_tick_entry_equals_the_python_tick():
    """tick_at(q, v, a, reading) along a session (PID with a derivative, the integral clamped,
    quantised and filtered encoders) gives CoupledLoop.tick's torque and saturation, and leaves
    the same law memory and encoder filters."""
    setup = _Setup(_config({"controller": {"kd": 2e-4, "integral_limit": 0.05}, "device": {"delay": 1}}))
    python, twin_source = setup.loop(), setup.loop()
    compiled = CompiledLoop(twin_source, setup.config.environment)
    traj, rng = setup.traj, np.random.default_rng(3)
    out = np.empty(5)
    clamped = 0
    for k in range(0, 600):
        reading = rng.normal(0.0, 0.3, 5) * FULL_SCALE
        python.q, python.v, python.a, python.reading = traj.q[k], traj.v[k], traj.a[k], reading
        tau_p = python.tick()
        tau_c = compiled.tick_at(traj.q[k], traj.v[k], traj.a[k], reading, out)
        assert tau_c is out
        np.testing.assert_allclose(tau_c, tau_p, rtol=0, atol=1e-12)
        assert compiled.saturated == python.saturated
        clamped += bool(np.any(np.abs(python.controller.integral) >= python.controller.limit))
    assert clamped > 0  # (the clamp was exercised)
    compiled.push()
    np.testing.assert_allclose(twin_source.controller.integral, python.controller.integral, rtol=0, atol=1e-12)
    np.testing.assert_allclose(twin_source.controller.previous_error, python.controller.previous_error, atol=1e-12)
    for name in ("q", "v", "a"):
        np.testing.assert_allclose(getattr(twin_source.estimator, name), getattr(python.estimator, name), atol=1e-9)
    np.testing.assert_allclose(twin_source._pending, python._pending, rtol=0, atol=1e-12)


def test_bad_input_to_the_tick_raises_what_the_python_checks_raise():
    setup = _Setup(_config())
    compiled = CompiledLoop(setup.loop(), setup.config.environment)
    q, zero = setup.traj.q[0], np.zeros(5)
    python_mech = setup.mech.clone(backend="python")
    for bad in (np.zeros(4), np.zeros((5, 1)), [0, 0, np.nan, 0, 0], np.array([0, np.inf, 0, 0, 0]), "abc"):
        for i, name in enumerate(("q_ind", "v_ind", "a_ind", "reading")):
            args = [q, zero, zero, zero]
            args[i] = bad
            with pytest.raises(InputError) as info:
                compiled.tick_at(*args)
            assert info.value.name == name
            if i < 3:  # the same joint arrays to the Python backend's checks
                with pytest.raises(InputError) as info:
                    python_mech.inverse_dynamics(*args[:3])
                assert info.value.name == name
    with pytest.raises(InputError, match="out"):
        compiled.tick_at(q, zero, zero, zero, np.zeros(4))
    p, r, v = setup.reference
    for args in ((p[:, :1], r, v), (p, r[:, :2], v), (p, r, np.where(v == v.max(), np.nan, v))):
        with pytest.raises(InputError):
            compiled.run(*args)
    target = setup.target(0)
    for bad in (dataclasses.replace(target, position=np.zeros(3)),
                dataclasses.replace(target, velocity=np.full(5, np.inf))):
        with pytest.raises(InputError):
            compiled.physics(zero, bad)
    with pytest.raises(InputError):
        compiled.physics(np.zeros(4), target)
    # a list is taken as the checks convert it; the state is untouched by the refused calls
    tau = compiled.tick_at(list(q), [0.0] * 5, zero, zero)
    python = setup.loop()
    python.reading = zero
    np.testing.assert_allclose(tau, python.tick(), rtol=0, atol=1e-12)


def test_a_closure_failure_raises_the_python_loops_error():
    """The encoders at a configuration where the controller's loop cannot close: the same
    LoopClosureError (reason) from the compiled tick as from the Python tick."""
    from conftest import BASE_HALF_SEPARATION, L_PROXIMAL

    c = BASE_HALF_SEPARATION / L_PROXIMAL  # elbows coincide: singular
    singular = np.array([np.arccos(c), np.arccos(-c), 0.0, 0.0, 0.0])
    setup = _Setup(_config({"encoder": {"counts_per_rev": [0.0] * 5}}))
    errors = []
    for compiled in (False, True):
        loop = setup.loop()
        loop.q, loop.v, loop.a = singular, np.zeros(5), np.zeros(5)
        with pytest.raises(LoopClosureError) as info:
            CompiledLoop(loop, setup.config.environment).tick() if compiled else loop.tick()
        errors.append(info.value)
    assert type(errors[0]) is type(errors[1]) and errors[0].reason == errors[1].reason


def test_a_diverging_session_stops_where_the_python_loop_stops():
    """The device thrown out of its joint limits: run() reports the period and the error the
    Python loop raises there, and leaves the rows from that period on NaN."""
    setup = _Setup(_config({"session": {"duration": 0.3}}))
    python, twin_source = setup.loop(), setup.loop()
    for loop in (python, twin_source):
        loop.v = np.array([40.0, -40.0, 0.0, 0.0, 0.0])
    compiled = CompiledLoop(twin_source, setup.config.environment)
    failed = None
    for k in range(len(setup.traj.time)):
        try:
            python.step(setup.target(k), setup.config.environment)
        except (LoopClosureError, np.linalg.LinAlgError) as exc:
            failed = (k, exc)
            break
    assert failed is not None
    out = compiled.run(*setup.reference)
    assert out["diverged"] == failed[0]
    assert type(out["error"]) is type(failed[1]) and str(out["error"]) == str(failed[1])
    assert np.all(np.isnan(out["f_user"][failed[0]:])) and np.all(np.isfinite(out["f_user"][: failed[0]]))


@pytest.mark.slow
def test_options_the_kernel_does_not_cover_run_the_python_loop(monkeypatch):
    """unsupported() names the reason, and simulate() then runs the Python loop (the compiled
    one is never built); a covered session never runs the Python loop's step."""
    setup = _Setup(_config({"session": {"duration": 0.1}}))
    env = setup.config.environment
    assert unsupported(setup.loop(), env) is None
    layer = PassivityLayer(dataclasses.replace(setup.config.passivity, mode="axis"), 1e-3)
    assert "passivity" in unsupported(setup.loop(passivity=layer), env)
    assert "Python backend" in unsupported(_Setup(_config({"session": {"duration": 0.1}}), "python").loop(), env)

    class Law(ClosedLoopController):
        pass

    loop = setup.loop()
    loop.controller.__class__ = Law
    assert "law Law" in unsupported(loop, env)
    assert compiled_loop(loop, env) is None
    loop = setup.loop()
    loop.controller.torque_compensation = lambda tau, v: tau
    assert "torque compensation" in unsupported(loop, env)
    assert "environment" in unsupported(setup.loop(), dataclasses.replace(env, damping=(0.0,) * 5))
    delta = _Setup(load_config(DELTA_SIM).replace({"session": {"duration": 0.1}, "control": "closed"}),
                   mech=Mechanism.from_urdf(None, loops=DELTA))
    wall = delta.config.environment
    assert unsupported(delta.loop(), wall) is None
    assert "environment" in unsupported(delta.loop(), dataclasses.replace(wall, stiffness=1000.0))
    loop = delta.loop()
    object.__setattr__(loop, "hand", Hand.from_config(delta.config.hand))  # (the paper's rows)
    assert "task rows" in unsupported(loop, wall)

    def refuse(*args, **kwargs):
        raise AssertionError("the compiled loop ran")

    base = {"mode": "coupled", "control": "closed", "session": {"duration": 0.1}}
    monkeypatch.setattr(CompiledLoop, "run", refuse)
    for overrides in ({"passivity": {"mode": "axis"}}, {"controller": {"inertia": "observer"}}):
        result = simulate(SimulationConfig().replace({**base, **overrides}))
        assert np.all(np.isfinite(result.loops["closed_loop"].f_user))
    monkeypatch.undo()
    monkeypatch.setattr(CoupledLoop, "step", refuse)
    result = simulate(SimulationConfig().replace(base))
    assert np.all(np.isfinite(result.loops["closed_loop"].f_user))


@pytest.mark.parametrize(
    "overrides",
    [{}, {"device": {"zero_order_hold": False, "delay": 2}, "controller": {"kd": 2e-4, "integral_limit": 0.05}},
     {"sensor": {"noise": [0.0] * 5, "bandwidth": float("inf")}, "device": {"saturation": False}}],
    ids=["defaults", "no hold, delay 2, PID, clamp", "ideal sensor"],
)
def test_replay_force_loop_equals_the_python_loop(overrides, monkeypatch):
    """A 2 s replay of both laws: the compiled force loop gives the Python loop's wrenches,
    readings, torques and saturation."""
    config = SimulationConfig().replace({"session": {"duration": 2.0}, **overrides})
    compiled = simulate(config, mech=Mechanism.default())
    monkeypatch.setattr(runner, "replay_force_loop", lambda *args: None)
    reference = simulate(config, mech=Mechanism.default())
    for name, loop in compiled.loops.items():
        ref = reference.loops[name]
        for field in ("f_des", "f_user", "f_sensor"):
            np.testing.assert_allclose(getattr(loop, field), getattr(ref, field), rtol=0, atol=1e-12,
                                       err_msg=f"{name} {field}")
        np.testing.assert_allclose(loop.tau, ref.tau, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(loop.saturated, ref.saturated)
    assert np.abs(reference.loops["closed_loop"].f_user).max() > 0.1


@pytest.mark.parametrize("counts", [(2000.0, 2000.0, 4096.0, 4096.0, 4096.0), (2000.0, 0.0, 4096.0, 0.0, 4096.0)])
@pytest.mark.parametrize("quantise", [True, False])
def test_compiled_encoder_estimates_equal_the_python_filters(counts, quantise):
    """estimates_along (the compiled JointEstimator.update recursion) against JointEstimator.along
    (scipy's lfilter) and against update() sample by sample, quantised or not, partly exact."""
    from haptic_pin.config import EncoderConfig
    from haptic_pin.simulation.device import JointEstimator
    from haptic_pin.simulation.kernel_loop import estimates_along

    traj = _Setup(_config({"session": {"duration": 0.5}})).traj
    ratio = np.array([10.0, 10.0, 5.0, 5.0, 5.0])
    make = lambda: JointEstimator(EncoderConfig(counts_per_rev=counts), ratio, 1e-3, quantise)  # noqa: E731
    compiled, lfilter, stepped = make(), make(), make()
    got = estimates_along(compiled, traj.q, traj.v, traj.a)
    want = lfilter.along(traj.q, traj.v, traj.a)
    steps = np.array([np.concatenate(stepped.update(*x)) for x in zip(traj.q, traj.v, traj.a)])
    for i, (x, y) in enumerate(zip(got, want)):
        scale = np.abs(y).max()
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-14 * scale)
        np.testing.assert_allclose(x, steps[:, 5 * i : 5 * i + 5], rtol=0, atol=1e-14 * scale)
    for name in ("q", "v", "a"):
        np.testing.assert_array_equal(getattr(compiled, name), getattr(stepped, name))
    assert np.abs(got[2]).max() > 0.1
