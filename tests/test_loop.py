"""The one loop (issue 26 items 1, 2, 4): build_loop assembles the coupled loop the simulator runs,
the Python reference and the compiled loop keep one declared state (the same layout, tested equal
step for step), and the predictive analysis linearises the compiled loop -- the map the simulator
iterates -- to what it finds on the Python reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.config import load_config
from haptic_pin.exceptions import ConfigError
from haptic_pin.simulation import SimulationConfig, runner
from haptic_pin.simulation.coupled import CoupledLoop, HandReference
from haptic_pin.simulation.kernel_loop import CompiledLoop
from haptic_pin.simulation.loop import Loop, build_loop
from haptic_pin.stability import predictive as P

ROOT = Path(__file__).resolve().parents[1]
DELTA, DELTA_SIM = ROOT / "examples/delta/delta.toml", ROOT / "examples/delta/delta_sim.toml"
CLOSED = SimulationConfig().replace({"mode": "coupled", "control": "closed", "session": {"duration": 0.3}})


def _delta_config():
    return load_config(DELTA_SIM).replace({"mode": "coupled", "control": "closed", "session": {"duration": 0.3}})


def test_build_loop_backends(paper):
    """"auto" gives the compiled loop where the kernel covers the law, "python" the reference;
    both are Loops; "compiled" where the kernel does not cover the law, and an unknown backend,
    are one-line ConfigErrors naming the backend."""
    auto, python = build_loop(CLOSED, paper), build_loop(CLOSED, paper, backend="python")
    assert type(auto) is CompiledLoop and type(python) is CoupledLoop
    assert isinstance(auto, Loop) and isinstance(python, Loop)
    assert auto.state_layout() == python.state_layout()
    python_backend = Mechanism.default(backend="python")
    assert type(build_loop(CLOSED, python_backend)) is CoupledLoop
    with pytest.raises(ConfigError, match="does not run the Python backend") as info:
        build_loop(CLOSED, python_backend, backend="compiled")
    assert info.value.key == "backend" and "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="unknown backend 'gpu'"):
        build_loop(CLOSED, paper, backend="gpu")


@pytest.mark.parametrize("which", ["paper", "delta"])
def test_the_compiled_loop_keeps_the_python_loops_state(which, request):
    """A session stepped by both loops from the same start through the Loop protocol: the state
    vectors agree at every period (the same layout), and a state set mid-run from one loop's
    vector continues as the other loop does (set_state_vector / state_vector round trip)."""
    mech = request.getfixturevalue(which)
    config = CLOSED if which == "paper" else _delta_config()
    setup = runner.coupled_setup(config, mech, "closed")
    start = (setup.trajectory.q[0], setup.trajectory.v[0], setup.trajectory.a[0])
    loops = [build_loop(setup.config, mech, law="closed", backend=b, start=start) for b in ("python", "compiled")]
    p, r, v = setup.reference
    worst = 0.0
    for k in range(200):
        kn = min(k + 1, len(p) - 1)
        target = HandReference(p[k], p[kn], r[k], v[k], v[kn])
        out = [loop.step(target) for loop in loops]
        x = [loop.state_vector() for loop in loops]
        assert len(x[0]) == sum(loops[0].state_layout().values())
        worst = max(worst, np.abs(x[0] - x[1]).max() / max(1.0, np.abs(x[0]).max()))
        np.testing.assert_allclose(out[1][0], out[0][0], rtol=0, atol=1e-9)  # the torque [N m]
        np.testing.assert_allclose(out[1][1], out[0][1], rtol=0, atol=1e-7)  # F_T [N, N m]
    assert worst < 1e-9, worst
    assert np.abs(loops[0].q - start[0]).max() > 1e-4  # (the device moved)
    # the round trip: both loops set from the Python loop's state vector continue as one
    x = loops[0].state_vector()
    for loop in loops:
        loop.set_state_vector(x)
        np.testing.assert_array_equal(loop.state_vector(), x)
    target = HandReference(p[200], p[201], r[200], v[200], v[201])
    for loop in loops:
        loop.step(target)
    np.testing.assert_allclose(loops[1].state_vector(), loops[0].state_vector(), rtol=1e-12, atol=1e-12)


def test_simulate_runs_the_loop_build_loop_builds(paper):
    """simulate's coupled run is the compiled loop build_loop returns, stepped over the session."""
    from haptic_pin.simulation import simulate

    result = simulate(CLOSED, paper).loops["closed_loop"]
    setup = runner.coupled_setup(CLOSED, paper, "closed")
    start = (setup.trajectory.q[0], setup.trajectory.v[0], setup.trajectory.a[0])
    loop = build_loop(setup.config, paper, law="closed", start=start)
    assert type(loop) is CompiledLoop
    out = loop.run(*setup.reference)
    np.testing.assert_array_equal(out["f_user"], result.f_user)


# reproducibility floor of the finite-difference analysis: the Jacobians are central differences
# (steps ~1e-6 relative) of a period map that holds iterative loop-closure solves, so two
# implementations that agree to ~1e-14 per period give A(k) that agree to ~1e-8 and a k_max --
# where the least stable mode crosses |z| = 1 at a shallow slope -- to ~1e-6 (measured on the
# paper's device: Python and compiled 7.1e-7; the Python loop's own default against its
# reference numerics, fast=False, 3.7e-7). Checked: the spectral radius at the configured k to
# 1e-8, k_max to 1e-5, the same unstable mode.
@pytest.mark.parametrize("which", ["paper", "delta"])
def test_the_analysis_of_the_compiled_loop_is_the_python_loops(which, request):
    mech = request.getfixturevalue(which)
    config = CLOSED if which == "paper" else _delta_config()
    python = P.predict(config, mech, backend="python")
    compiled = P.predict(config, mech, backend="compiled")
    assert python.k_max_sampled is not None and compiled.k_max_sampled is not None
    assert compiled.spectral_radius == pytest.approx(python.spectral_radius, rel=1e-8, abs=0)
    assert compiled.k_max_sampled == pytest.approx(python.k_max_sampled, rel=1e-5)
    assert compiled.unstable_mode["axis"] == python.unstable_mode["axis"]
    assert compiled.unstable_mode["frequency"] == pytest.approx(python.unstable_mode["frequency"], rel=1e-5)
    np.testing.assert_allclose(compiled.linearised.x_eq, python.linearised.x_eq, rtol=1e-9, atol=1e-12)
    # the default is the compiled loop (what simulate runs)
    assert P.predict(config, mech).k_max_sampled == compiled.k_max_sampled


@pytest.mark.slow
def test_replay_is_a_loop_whose_plant_is_the_motion(paper):
    """The replay's force loop as a Loop: a state saved mid-run and set again repeats the run
    from there to the last bit (the sensor noiseless: its stream is not state), and its periods
    are the compiled replay's."""
    from haptic_pin.simulation.device import Drives, ForceSensor
    from haptic_pin.simulation.kernel_loop import replay_force_loop
    from haptic_pin.simulation.loop import build_law
    from haptic_pin.simulation.replay import ReplayEstimates, ReplayLoop, ReplayPlant
    from haptic_pin.simulation.sessions import make_session

    config = SimulationConfig().replace({"session": {"duration": 0.3}, "control": "closed", "device": {"delay": 1},
                                         "sensor": {"noise": [0.0] * 5}})
    config = config.for_joints(paper.independent_joints, paper.actuators).for_task(paper.task)
    traj = make_session(config, paper.task).joint_trajectory(paper.clone())
    env = config.environment.for_task(paper.task)
    plant = ReplayPlant(paper.with_mass_scale(config.device.mass_scale), Drives(paper.actuators, config.device), env,
                        traj, None)
    law = build_law(config, paper, "closed", environment=env)
    estimates = ReplayEstimates(law, config, plant, traj, None)
    loop = ReplayLoop(law, plant.drives, ForceSensor(config.sensor, 1e-3, np.random.default_rng(0)), 1e-3, True,
                      plant, estimates)
    assert isinstance(loop, Loop)
    loop.start()
    rows = [np.concatenate(loop.step(k)[:3]) for k in range(150)]
    x = loop.state_vector()
    assert len(x) == sum(loop.state_layout().values()) and set(loop.state_layout()) == {
        "tau", "reading", "pending_0", "law_integral"}
    n = len(traj.time)
    first = [np.concatenate(loop.step(k)[:3]) for k in range(150, n)]
    loop.set_state_vector(x)
    again = [np.concatenate(loop.step(k)[:3]) for k in range(150, n)]
    np.testing.assert_array_equal(np.array(again), np.array(first))
    f_user, f_sensor, tau, _ = replay_force_loop(law, plant.drives, ForceSensor(config.sensor, 1e-3,
                                                 np.random.default_rng(0)), 1e-3, True, plant, estimates)
    np.testing.assert_allclose(np.array(rows + first)[:, :5], tau, rtol=0, atol=1e-11)
    np.testing.assert_allclose(np.array(rows + first)[:, 5:10], f_user, rtol=0, atol=1e-9)
