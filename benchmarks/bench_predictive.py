"""Wall time of the predictive analysis of the loop that runs, and of a tune (issue 11 and 12
targets): one pose (`haptic stability --config` end to end, and the library call) <= 1 s, a
20 x 20 Z-width <= 5 s, a workspace map of 100 poses <= 20 s, `haptic tune --target 2483` <= 60 s.
Beside them, the cost of one simulated control period (what every linearisation column costs
twice) and of one Pinocchio RNEA call, in the same run.

python benchmarks/bench_predictive.py [--quick]   (--quick: a 25-pose map, no tune)
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pinocchio as pin

from haptic_pin import Mechanism
from haptic_pin.simulation import SimulationConfig
from haptic_pin.simulation.coupled import HandReference
from haptic_pin.simulation.loop import build_loop, small_signal_config
from haptic_pin.stability import linearisation as L
from haptic_pin.stability import predictive as P
from haptic_pin.stability.zwidth import zwidth


def timed(fn, repeat=1):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(quick: bool):
    mech = Mechanism.default()
    config = SimulationConfig().replace({"mode": "coupled", "control": "closed"})
    P.predict(config, mech)  # warm the imports
    # the unit costs the analysis is made of
    small = small_signal_config(config)
    point = P.operating_point(small, mech)
    loop = build_loop(small, mech, small_signal=True, gains=(331.0, 0.4), backend="python")
    position, rotation = mech.tool_pose(point.q_ind)
    reference = HandReference.still(position[:2].copy(), rotation.copy())
    x = L._initial_state(loop, point)
    period = timed(lambda: [L._period(loop, x, reference) for _ in range(200)], 3) / 200
    q = mech.full_configuration(point.q_ind)
    v = np.zeros(mech.model.nv)
    rnea = timed(lambda: [pin.rnea(mech.model, mech.data, q, v, v) for _ in range(2000)], 3) / 2000
    n_map = 25 if quick else 100
    side = int(np.sqrt(n_map))
    rows = [
        ("one simulated control period (tick + RK4 physics) [ms]", period * 1e3, None),
        ("  one pin.rnea call from Python [ms]", rnea * 1e3, None),
        ("predict(config): one pose, k_max refined [s]", timed(lambda: P.predict(config, mech), 3), 1.0),
        (
            "haptic stability --config (process start to exit) [s]",
            timed(lambda: subprocess.run(
                [sys.executable, "-m", "haptic_pin.cli.main", "stability", "--config", "/dev/null", "--json"],
                check=True, capture_output=True)),
            None,
        ),
        ("Z-width 20 x 20 [s]", timed(lambda: zwidth(config, mech, point.pose, (0, 20), (0, 8000), 20)), 5.0),
        (f"workspace map, {side * side} poses [s]", timed(lambda: P.stiffness_map(config, mech, side, side)),
         20.0 * side * side / 100),
    ]
    if not quick:
        rows.append((
            "haptic tune --target 2483 (process start to exit) [s]",
            timed(lambda: subprocess.run(
                [sys.executable, "-m", "haptic_pin.cli.main", "tune", "--target", "2483", "--json"],
                check=True, capture_output=True)),
            60.0,
        ))
    print(f"{'predictive analysis':<60}{'measured':>10}{'target':>10}")
    for name, value, target in rows:
        verdict = "" if target is None else ("  ok" if value <= target else "  MISSED")
        print(f"{name:<60}{value:>10.3f}{'' if target is None else f'{target:>10.1f}'}{verdict}")


if __name__ == "__main__":
    main("--quick" in sys.argv)
