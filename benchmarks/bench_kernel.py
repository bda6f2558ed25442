"""The compiled kernel against the Python backend, per call and per session (a table, not a test).

    python benchmarks/bench_kernel.py

Targets (issue 10, kernel called from Python): inverse_dynamics along a 1 kHz path <= 4 us
(<= 4 x one pin.rnea call from Python, timed in the same run); task_dynamics <= 6 us; a
closed-loop tick one state at a time <= 10 us; a 10 s coupled session with preparation <= 0.5 s
(<= 1/8 of the Python backend); a 10 s replay of both laws with preparation <= 0.3 s.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from bench_mechanism import along_path, median_us
from bench_simulation import tick_costs

from haptic_pin import Mechanism
from haptic_pin.simulation import SimulationConfig, simulate

BACKENDS = ("kernel", "python")


def per_call(backend: str) -> dict:
    """Median us per call along a 1 kHz path (each call at the next sample, warm-started)."""
    mech = Mechanism.default(backend=backend)
    q_ind, v_ind, a_ind, along = along_path(mech)

    return {
        "loop closure": median_us(along(lambda x: mech.chain.close(x))),
        "chain.state (no Jdot v)": median_us(along(lambda x: mech.chain.state(x, v_ind, False))),
        "inverse_dynamics": median_us(along(lambda x: mech.inverse_dynamics(x, v_ind, a_ind))),
        "task_dynamics": median_us(along(lambda x: mech.task_dynamics(x, v_ind))),
        "closed-loop tick": tick_costs(2000, backend=backend)["tick"],
    }


def session_seconds(mode: str, backend: str, repeat: int = 2) -> float:
    """Best wall time [s] of a 10 s session (both laws in replay, closed loop coupled), with
    the preparation (the mechanism built inside, as ``haptic simulate`` does)."""
    control = "both" if mode == "replay" else "closed"
    config = SimulationConfig().replace({"mode": mode, "control": control})
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(config, mech=Mechanism.default(backend=backend))
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    mech = Mechanism.default(backend="python")
    q = mech.full_configuration(mech.home)
    data = mech.model.createData()
    v, a = np.full(mech.model.nv, 0.3), np.full(mech.model.nv, 1.0)
    rnea_us = median_us(lambda: pin.rnea(mech.model, data, q, v, a))
    calls = {b: per_call(b) for b in BACKENDS}
    print(f"{'per call [us], 1 kHz path':32s} {'kernel':>9s} {'python':>9s} {'ratio':>7s}")
    for name in calls["kernel"]:
        k, p = calls["kernel"][name], calls["python"][name]
        print(f"{name:32s} {k:9.2f} {p:9.2f} {p / k:7.1f}")
    print(f"{'pin.rnea alone (from Python)':32s} {rnea_us:9.2f}")
    print(f"inverse_dynamics / pin.rnea (kernel): {calls['kernel']['inverse_dynamics'] / rnea_us:.1f}")
    print()
    print(f"{'10 s session [s], with preparation':36s} {'kernel':>7s} {'python':>7s} {'ratio':>7s}")
    for mode, label in (("coupled", "coupled, closed loop"), ("replay", "replay, both laws")):
        k, p = session_seconds(mode, "kernel"), session_seconds(mode, "python", repeat=1)
        print(f"{label:36s} {k:7.2f} {p:7.2f} {p / k:7.1f}")


if __name__ == "__main__":
    main()
