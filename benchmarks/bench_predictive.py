"""Wall and CPU time of the predictive analysis of the loop that runs (issue 26 targets, kernel
backend: `predict` one pose <= 0.04 s, a 20 x 20 Z-width <= 0.2 s, a workspace map of 100 poses
<= 1.5 s), on the compiled loop and on the Python reference side by side, with the unit costs
they are made of (one control period, one tick, an eigenvalue problem of the map) and
Pinocchio's own cost of one forward dynamics (pin.aba) in the same run; `haptic tune` end to end.

    python benchmarks/bench_predictive.py [--quick]   (--quick: a 25-pose map, no tune)
    python benchmarks/bench_predictive.py --steps     (the finite-difference step study)

``--steps``: k_max of the paper's device and the delta (each at its session pose, refinement off)
by central differences with the analysis' steps times 1, 30 and 90, on both loops, against a
Richardson extrapolation (4 A(h) - A(2h)) / 3 of the steps times 60 and 120 on the compiled loop
(its error O(h^4)): how far each is off and how far the two loops are apart.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin  # (first: the kernel links Pinocchio's libraries this import loads)

from haptic_pin import Mechanism
from haptic_pin.config import load_config
from haptic_pin.simulation import SimulationConfig
from haptic_pin.simulation.loop import build_loop, small_signal_config
from haptic_pin.stability import linearisation as L
from haptic_pin.stability import predictive as P
from haptic_pin.stability.ksearch import AffineFamily
from haptic_pin.stability.operating import still_reference
from haptic_pin.stability.zwidth import zwidth

ROOT = Path(__file__).resolve().parents[1]
CONFIG = SimulationConfig().replace({"mode": "coupled", "control": "closed"})


def timed(fn, repeat=3) -> tuple[float, float]:
    """(best wall [s], best CPU of this process [s]) over ``repeat`` calls."""
    wall = cpu = np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return wall, cpu


def load() -> str:
    return f"load {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores"


def timings(quick: bool) -> None:
    mech = Mechanism.default()
    pose = P.predict(CONFIG, mech).operating_point.pose
    small = small_signal_config(CONFIG)
    point = P.operating_point(small, mech)
    q = mech.full_configuration(point.q_ind)
    v = np.zeros(mech.model.nv)
    aba = timed(lambda: [pin.aba(mech.model, mech.data, q, v, v) for _ in range(2000)])
    side = 5 if quick else 10
    rows = [("one pin.aba (Pinocchio's forward dynamics, open tree) [ms]", (aba[0] / 2, aba[1] / 2), None, None)]
    per_backend = {}
    for backend in ("compiled", "python"):
        loop = build_loop(small, mech, small_signal=True, gains=(331.0, 0.4), backend=backend)
        reference = still_reference(mech, *mech.tool_pose(point.q_ind))
        x = L._initial_state(loop, point)
        period = timed(lambda loop=loop, x=x, reference=reference: [L._period(loop, x, reference) for _ in range(100)])
        tick = timed(lambda loop=loop, x=x: [(loop.set_state_vector(x), loop.tick()) for _ in range(100)])
        per_backend[backend] = [
            (f"one control period, set + step + read the state ({backend}) [ms]", (period[0] * 10, period[1] * 10)),
            (f"one tick, set + tick ({backend}) [ms]", (tick[0] * 10, tick[1] * 10)),
        ]
    lin = L.linearise(CONFIG, mech)[0]
    live = AffineFamily(lin.A0, lin.Ak, lin.Ab).deflated().A0  # (the states the eigenvalue work keeps)
    eig = timed(lambda: [np.linalg.eigvals(live) for _ in range(200)])
    rows += [(name, t, None, None) for b in ("compiled", "python") for name, t in per_backend[b]]
    rows.append((f"one eigenvalue problem of the map ({len(live)} of {len(lin.A0)} states) [ms]",
                 (eig[0] * 5, eig[1] * 5), None, None))
    for backend, targets in (("compiled", (0.04, 0.2, 1.5)), ("python", (None, None, None))):
        rows += [
            (f"predict: one pose, k_max refined ({backend}) [s]",
             timed(lambda backend=backend: P.predict(CONFIG, mech, backend=backend), 5), targets[0], None),
        ]
    rows += [
        ("Z-width 20 x 20 (compiled) [s]",
         timed(lambda: zwidth(CONFIG, mech, pose, (0, 20), (0, 8000), 20)), 0.2, None),
        (f"workspace map, {side * side} poses (compiled) [s]",
         timed(lambda: P.stiffness_map(CONFIG, mech, side, side), 1), 1.5 * side * side / 100, None),
        ("haptic stability --config /dev/null --json (process start to exit) [s]", timed(lambda: subprocess.run(
            [sys.executable, "-m", "haptic_pin.cli.main", "stability", "--config", "/dev/null", "--json"], check=True,
            capture_output=True), 1), None, "child"),
    ]
    if not quick:
        rows.append(("haptic tune --target 2483 (process start to exit) [s]", timed(lambda: subprocess.run(
            [sys.executable, "-m", "haptic_pin.cli.main", "tune", "--target", "2483", "--json"], check=True,
            capture_output=True), 1), 60.0, "child"))
    print(f"predictive analysis ({load()})")
    print(f"{'measure':<72}{'wall':>9}{'CPU':>9}{'target':>9}")
    for name, (wall, cpu), target, note in rows:
        cpu_text = "-" if note == "child" else f"{cpu:.4f}"
        verdict = "" if target is None else ("  ok" if wall <= target else "  MISSED")
        print(f"{name:<72}{wall:>9.4f}{cpu_text:>9}{'' if target is None else f'{target:>9.2f}'}{verdict}")
    print(load())


def step_study() -> None:
    root = ROOT / "examples" / "delta"
    delta_config = load_config(root / "delta_sim.toml").replace({"mode": "coupled", "control": "closed"})
    cases = (("paper", CONFIG, Mechanism.default()),
             ("delta", delta_config, Mechanism.from_urdf(None, loops=root / "delta.toml")))
    steps, tau_step = L._steps, L._TAU_STEP

    def linearised(config, mech, backend, scale):
        L._steps, L._TAU_STEP = (lambda loop, x: scale * steps(loop, x)), scale * tau_step
        try:
            return L.linearise(config, mech, backend=backend)[0]
        finally:
            L._steps, L._TAU_STEP = steps, tau_step

    def k_max(lin):
        return lin.first_unstable(0.0, 20000.0)

    print(f"finite-difference steps: k_max [N/m] at the session pose, no refinement ({load()})")
    print(f"{'device':<7}{'steps':>7}{'Python loop':>18}{'compiled loop':>18}{'apart':>10}{'off (Richardson)':>18}")
    for name, config, mech in cases:
        two, four = (linearised(config, mech, "compiled", s) for s in (60.0, 120.0))
        reference = k_max(dataclasses.replace(two, A0=(4 * two.A0 - four.A0) / 3, Ak=(4 * two.Ak - four.Ak) / 3,
                                              Ab=(4 * two.Ab - four.Ab) / 3))
        for scale in (1.0, 30.0, 90.0):
            kp, kc = (k_max(linearised(config, mech, b, scale)) for b in ("python", "compiled"))
            print(f"{name:<7}{'x' + format(scale, '.3g'):>7}{kp:>18.9f}{kc:>18.9f}{abs(kc - kp) / kp:>10.1e}"
                  f"{abs(kc - reference) / reference:>18.1e}")
        print(f"{name:<7}{'Richardson x60, x120 (compiled)':>43}{reference:>18.9f}")


if __name__ == "__main__":
    if "--steps" in sys.argv:
        step_study()
    else:
        timings("--quick" in sys.argv)
