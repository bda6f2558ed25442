"""Cost of the force-control simulation on this machine (a table, not a test).

    python benchmarks/bench_simulation.py

Targets (issue 3): closed-loop control tick (state update, dynamics, control law, sensor model)
<= 50 us median; a 10 s, 1 kHz session in replay <= 1 s and in coupled mode <= 5 s.

The tick is timed as a real-time controller runs it, one state at a time (coupled mode does
that). A replay does not: the hand imposes the motion, so the states, the model terms and F_des
are computed for the whole motion first and only the force loop runs tick by tick; its
per-tick share is printed too.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from haptic_pin import Mechanism
from haptic_pin.control import ClosedLoopController
from haptic_pin.environment import FULL_SCALE
from haptic_pin.session import generate_session
from haptic_pin.simulation import SimulationConfig, simulate
from haptic_pin.simulation.device import Drives, ForceSensor, JointEstimator


def tick_costs(n: int = 3000, backend: str = "kernel") -> dict:
    """Median us of each part of a closed-loop control tick run one state at a time (as a
    real-time controller and the coupled mode run it), along a real session."""
    config = SimulationConfig()
    mech = Mechanism.default(backend=backend)
    traj = generate_session(n / 1000.0 + 0.5, 1000.0, seed=0).joint_trajectory(Mechanism.default())
    controller = ClosedLoopController(mech, config.environment, config.controller, FULL_SCALE)
    drives = Drives(mech.actuators, config.device)
    estimator = JointEstimator(config.encoder, drives.ratio, 1e-3)
    sensor = ForceSensor(config.sensor, 1e-3, np.random.default_rng(0))
    friction = [drives.friction(v) for v in traj.v]
    parts = {k: [] for k in ("encoders", "state", "law", "drives", "sensor", "tick")}
    jit = np.eye(5)
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        q, v, a = estimator.update(traj.q[k], traj.v[k], traj.a[k])
        t1 = clock()
        st = mech.chain.state(q, v, False)
        t2 = clock()
        tau, _ = controller.command(st, v, a, np.zeros(5), False, 1e-3)
        t3 = clock()
        tau_applied, _ = drives.apply(tau)
        wrench = jit @ (tau_applied - friction[k])
        t4 = clock()
        sensor.read(wrench)
        t5 = clock()
        for key, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t5 - t0)):
            parts[key].append(dt)
    return {k: 1e6 * float(np.median(v)) for k, v in parts.items()}


def pinocchio_floor(n: int = 3000) -> float:
    """Median us of the Pinocchio calls alone that one tick makes (two Newton evaluations of
    the loop, the velocity pass, the tool Jacobians, one RNEA): the floor under the Python glue."""
    mech = Mechanism.default()
    chain, model = mech.chain, mech.model
    data = model.createData()
    loop = chain.loops[0]
    q = mech.full_configuration(mech.home)
    v = np.full(model.nv, 0.1)
    zero = np.zeros(model.nv)
    frame = chain.tool_frame
    lwa, local = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, pin.ReferenceFrame.LOCAL
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        for _ in range(2):
            pin.computeJointJacobians(model, data, q)
            loop.constraint.calc(model, data, loop.data)
            loop.constraint.jacobian(model, data, loop.data)
        pin.forwardKinematics(model, data, q, v, zero)
        loop.constraint.calc(model, data, loop.data)
        pin.getFrameJacobian(model, data, frame, lwa)
        pin.getFrameJacobian(model, data, frame, local)
        pin.rnea(model, data, q, v, zero)
        samples.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(samples))


def run_time(mode: str, control: str, repeat: int = 3) -> dict:
    """Wall times [s] of a 10 s session (the run with the median total of ``repeat``, after a
    short warm-up run that pays the one-time imports and caches)."""
    config = SimulationConfig().replace({"mode": mode, "control": control, "session": {"duration": 10.0}})
    simulate(config.replace({"session": {"duration": 1.0}}))
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = simulate(config)
        runs.append({"total": time.perf_counter() - t0, **result.wall_time})
    return sorted(runs, key=lambda r: r["total"])[repeat // 2]


def main() -> None:
    costs = tick_costs()
    print(f"{'control tick, one state at a time: part':<40}{'median [us]':>12}{'target':>10}")
    for key, us in costs.items():
        target = "50" if key == "tick" else ""
        mark = "" if not target else (" ok" if us <= 50 else " MISSED")
        print(f"{key:<40}{us:>12.1f}{target:>10}{mark}")
    print(f"{'(Pinocchio calls alone in a tick)':<40}{pinocchio_floor():>12.1f}")
    print()
    print(f"{'10 s session at 1 kHz':<40}{'prepare [s]':>12}{'law [s]':>10}{'total [s]':>11}{'target':>8}")
    for mode, target in (("replay", 1.0), ("coupled", 5.0)):
        times = run_time(mode, "closed")
        law = times["closed_loop"]
        mark = "ok" if law + times["prepare"] <= target else "MISSED"
        row = f"{mode + ', closed loop':<40}{times['prepare']:>12.2f}{law:>10.2f}{times['total']:>11.2f}"
        print(f"{row}{target:>7.0f} {mark}")
        if mode == "replay":
            per_tick = 1e2 * (times["prepare"] + law)  # [us] per sample: 10 000 samples
            print(f"{'  (replay, all of it per 1 ms sample)':<40}{per_tick:>12.1f} us")
    times = run_time("replay", "both")
    print(
        f"{'replay, open and closed (the default)':<40}{times['prepare']:>12.2f}"
        f"{times['open_loop'] + times['closed_loop']:>10.2f}{times['total']:>11.2f}"
    )


if __name__ == "__main__":
    main()
