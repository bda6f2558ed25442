"""The compiled kernel against the Python backend, per call, per tick, per session and for the
whole ``haptic simulate`` (a table, not a test).

    python benchmarks/bench_kernel.py

Targets (issue 10, kernel called from Python): inverse_dynamics along a 1 kHz path <= 4 us
(<= 4 x one pin.rnea call from Python, timed in the same run); task_dynamics <= 6 us; a
closed-loop tick one state at a time <= 10 us; a 10 s coupled session with preparation <= 0.5 s
(<= 1/8 of the Python backend); a 10 s replay of both laws with preparation <= 0.3 s;
``haptic simulate`` (process start to exit, figures and files written) <= 2.5 s. The delta
(examples/delta, issue 16: three point loops, task x, y, z): its closed-chain inverse_dynamics
<= 8 us per call from Python, a 10 s coupled session (its wall, closed loop, with preparation)
<= 1 s.

The tick: the Python tick (encoders, chain state, law, drives, sensor model) on each backend, and
the compiled per-tick entry (``CompiledLoop.tick_at``: encoders, state, law, drives; the reading
is its input). Timings on a shared machine are noisy: the load average is printed beside them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from bench_mechanism import along_path, median_us
from bench_simulation import tick_costs

from haptic_pin import Mechanism
from haptic_pin.session import generate_session
from haptic_pin.simulation import SimulationConfig, load_config, simulate
from haptic_pin.simulation.loop import build_loop

BACKENDS = ("kernel", "python")
HAPTIC = Path(sys.executable).with_name("haptic")
DELTA = Path(__file__).resolve().parent.parent / "examples" / "delta"


def per_call(backend: str) -> dict:
    """Median us per call along a 1 kHz path (each call at the next sample, warm-started)."""
    mech = Mechanism.default(backend=backend)
    q_ind, v_ind, a_ind, along = along_path(mech)
    return {
        "loop closure": median_us(along(lambda x: mech.chain.close(x))),
        "chain.state (no Jdot v)": median_us(along(lambda x: mech.chain.state(x, v_ind, False))),
        "inverse_dynamics": median_us(along(lambda x: mech.inverse_dynamics(x, v_ind, a_ind))),
        "task_dynamics": median_us(along(lambda x: mech.task_dynamics(x, v_ind))),
    }


def delta_per_call(backend: str) -> float:
    """Median us of the delta's Mechanism.inverse_dynamics along a 1 kHz path (each call at the
    next sample, warm-started: the motors move by 1 ms of v_ind per call, back and forth)."""
    mech = Mechanism.from_urdf(None, loops=DELTA / "delta.toml", backend=backend)
    v_ind, a_ind = np.array([0.5, -0.3, 1.0]), np.array([2.0, 1.0, -3.0])
    path = [mech.home + 1e-3 * k * v_ind for k in range(50)]
    path = path + path[::-1]
    counter = [0]

    def call():
        counter[0] = (counter[0] + 1) % len(path)
        return mech.inverse_dynamics(path[counter[0]], v_ind, a_ind)

    return median_us(call)


def delta_session_seconds(backend: str, repeat: int = 3) -> float:
    """Median wall time [s] of a 10 s coupled session of the delta against its wall (closed
    loop, examples/delta/delta_sim.toml), with the preparation (the mechanism built inside)."""
    config = load_config(DELTA / "delta_sim.toml").replace({"session": {"duration": 10.0}, "control": "closed"})
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(config, mech=Mechanism.from_urdf(None, loops=DELTA / "delta.toml", backend=backend))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def compiled_tick_us(n: int = 3000) -> float:
    """Median us of ``CompiledLoop.tick_at`` (the default closed loop, quantised encoders) along
    a real session, one state at a time, the reading of the sensor given."""
    config = SimulationConfig()
    mech = Mechanism.default()
    traj = generate_session(n / 1000.0 + 0.5, 1000.0, seed=0).joint_trajectory(mech.clone())
    compiled = build_loop(config.replace({"control": "closed", "mode": "coupled"}), mech, backend="compiled",
                          start=(traj.q[0], traj.v[0], traj.a[0]))
    out, reading = np.empty(5), np.zeros(5)
    clock, samples = time.perf_counter, []
    for k in range(n):
        q, v, a = traj.q[k], traj.v[k], traj.a[k]
        t0 = clock()
        compiled.tick_at(q, v, a, reading, out)
        samples.append(clock() - t0)
    return 1e6 * float(np.median(samples))


def session_seconds(mode: str, backend: str, repeat: int = 3) -> float:
    """Median wall time [s] of a 10 s session (both laws in replay, closed loop coupled), with
    the preparation (the mechanism built inside, as ``haptic simulate`` does)."""
    control = "both" if mode == "replay" else "closed"
    config = SimulationConfig().replace({"mode": mode, "control": control})
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(config, mech=Mechanism.default(backend=backend))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def command_seconds(args: list[str], repeat: int = 3) -> float:
    """Median wall time [s] of ``haptic simulate ARGS`` from process start to exit."""
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            extra = [] if "--json" in args else ["--out", os.path.join(tmp, f"run{i}")]
            t0 = time.perf_counter()
            subprocess.run([str(HAPTIC), "simulate", *args, *extra], check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    mech = Mechanism.default(backend="python")
    q = mech.full_configuration(mech.home)
    data = mech.model.createData()
    v, a = np.full(mech.model.nv, 0.3), np.full(mech.model.nv, 1.0)
    rnea_us = median_us(lambda: pin.rnea(mech.model, data, q, v, a))
    calls = {b: per_call(b) for b in BACKENDS}
    ticks = {b: tick_costs(2000, backend=b)["tick"] for b in BACKENDS}
    print(f"{'per call [us], 1 kHz path':40s} {'kernel':>9s} {'python':>9s} {'ratio':>7s} {'target':>7s}")
    targets = {"inverse_dynamics": 4.0, "task_dynamics": 6.0}
    for name in calls["kernel"]:
        k, p = calls["kernel"][name], calls["python"][name]
        target = f"{targets[name]:.0f}" if name in targets else ""
        print(f"{name:40s} {k:9.2f} {p:9.2f} {p / k:7.1f} {target:>7s}")
    tick = compiled_tick_us()
    print(f"{'closed-loop tick (compiled tick_at)':40s} {tick:9.2f} {ticks['python']:9.2f} "
          f"{ticks['python'] / tick:7.1f} {'10':>7s}")
    print(f"{'  (the Python tick on the kernel backend)':40s} {ticks['kernel']:9.2f}")
    print(f"{'pin.rnea alone (from Python)':40s} {rnea_us:9.2f}")
    print(f"inverse_dynamics / pin.rnea (kernel): {calls['kernel']['inverse_dynamics'] / rnea_us:.1f} (target <= 4)")
    k, p = delta_per_call("kernel"), delta_per_call("python")
    print(f"{'delta inverse_dynamics (3 loops)':40s} {k:9.2f} {p:9.2f} {p / k:7.1f} {'8':>7s}")
    print()
    print(f"{'10 s session [s], with preparation':40s} {'kernel':>9s} {'python':>9s} {'ratio':>7s} {'target':>7s}")
    for mode, label, target in (("coupled", "coupled, closed loop", "0.5"), ("replay", "replay, both laws", "0.3")):
        k, p = session_seconds(mode, "kernel"), session_seconds(mode, "python", repeat=1)
        print(f"{label:40s} {k:9.2f} {p:9.2f} {p / k:7.1f} {target:>7s}")
    k, p = delta_session_seconds("kernel"), delta_session_seconds("python", repeat=1)
    print(f"{'delta coupled, closed loop, its wall':40s} {k:9.2f} {p:9.2f} {p / k:7.1f} {'1':>7s}")
    print()
    print(f"{'haptic simulate, start to exit [s]':40s} {'kernel':>9s} {'python':>9s} {'ratio':>7s} {'target':>7s}")
    for args, label, target in (([], "defaults (figures, CSV, npz)", "2.5"), (["--no-plots", "--json"],
                                                                                "--no-plots --json", "")):
        k = command_seconds(args)
        p = command_seconds([*args, "--backend", "python"], repeat=1)
        print(f"{label:40s} {k:9.2f} {p:9.2f} {p / k:7.1f} {target:>7s}")
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
