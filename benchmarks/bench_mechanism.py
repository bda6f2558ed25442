"""Median cost per call of the mechanism pipeline on this machine (a table, not a test).

    python benchmarks/bench_mechanism.py

Targets (issue 2): task_dynamics <= 40 us, inverse_dynamics <= 20 us. Each row also times
Pinocchio's own calls for scale.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from haptic_pin import Mechanism


def median_us(fn, repeat: int = 7, number: int = 500) -> float:
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number * 1e6)
    return float(np.median(samples))


def main() -> None:
    mech = Mechanism.default()
    q_ind = mech.inverse_kinematics([0.02, 0.15, 0.3, 0.2, -0.1])
    v_ind = np.array([0.5, -0.3, 1.0, 0.5, -1.0])
    a_ind = np.array([2.0, 1.0, -3.0, 0.5, 4.0])
    # a warm-started loop closure, as in a control tick: the motors moved by 1 ms of v_ind
    step = 1e-3 * v_ind
    toggle = [q_ind, q_ind + step]
    counter = [0]

    def closure():
        counter[0] ^= 1
        mech.chain.close(toggle[counter[0]])

    q = mech.full_configuration(q_ind)
    data = mech.model.createData()
    rows = [
        ("loop closure, warm-started", closure, None),
        ("state (closure, S, Sdot v, J, Jdot v)", lambda: mech.state(q_ind, v_ind), None),
        ("inverse_dynamics", lambda: mech.inverse_dynamics(q_ind, v_ind, a_ind), 20.0),
        ("task_dynamics", lambda: mech.task_dynamics(q_ind, v_ind), 40.0),
        ("forward_dynamics", lambda: mech.forward_dynamics(q_ind, v_ind, a_ind), None),
        ("pinocchio rnea (reference)", lambda: pin.rnea(mech.model, data, q, q, q), None),
        ("pinocchio crba (reference)", lambda: pin.crba(mech.model, data, q), None),
    ]
    print(f"{'call':<40}{'median [us]':>12}{'target [us]':>13}")
    for name, fn, target in rows:
        us = median_us(fn)
        mark = "" if target is None else f"{target:>10.0f} {'ok' if us <= target else 'MISSED'}"
        print(f"{name:<40}{us:>12.1f}{mark:>13}")


if __name__ == "__main__":
    main()
