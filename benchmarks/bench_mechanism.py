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


def along_path(mech):
    """(q_ind, v_ind, a_ind, along): a state of the default device and ``along(fn)``, a call of
    fn(q_ind) at the next sample of a 1 kHz trajectory each time (warm-started from the previous
    one: the motors move by 1 ms of v_ind per call, back and forth), as in a control tick."""
    q_ind = mech.inverse_kinematics([0.02, 0.15, 0.3, 0.2, -0.1])
    v_ind = np.array([0.5, -0.3, 1.0, 0.5, -1.0])
    a_ind = np.array([2.0, 1.0, -3.0, 0.5, 4.0])
    path = [q_ind + 1e-3 * k * v_ind for k in range(50)]
    path = path + path[::-1]
    counter = [0]

    def along(fn):
        def call():
            counter[0] = (counter[0] + 1) % len(path)
            return fn(path[counter[0]])

        return call

    return q_ind, v_ind, a_ind, along


def main() -> None:
    mech = Mechanism.default()
    q_ind, v_ind, a_ind, along = along_path(mech)

    q = mech.full_configuration(q_ind)
    data = mech.model.createData()
    rows = [
        ("loop closure, warm-started (1 kHz path)", along(lambda x: mech.chain.close(x)), None),
        ("state, same pose as last call", lambda: mech.state(q_ind, v_ind), None),
        ("state (1 kHz path)", along(lambda x: mech.state(x, v_ind)), None),
        ("inverse_dynamics, same pose", lambda: mech.inverse_dynamics(q_ind, v_ind, a_ind), 20.0),
        ("inverse_dynamics (1 kHz path)", along(lambda x: mech.inverse_dynamics(x, v_ind, a_ind)), 20.0),
        ("task_dynamics, same pose", lambda: mech.task_dynamics(q_ind, v_ind), 40.0),
        ("task_dynamics (1 kHz path)", along(lambda x: mech.task_dynamics(x, v_ind)), 40.0),
        ("forward_dynamics (1 kHz path)", along(lambda x: mech.forward_dynamics(x, v_ind, a_ind)), None),
        ("pinocchio rnea (reference)", lambda: pin.rnea(mech.model, data, q, q, q), None),
        ("pinocchio crba (reference)", lambda: pin.crba(mech.model, data, q), None),
    ]
    print(f"{'call':<44}{'median [us]':>12}{'target [us]':>13}")
    for name, fn, target in rows:
        us = median_us(fn)
        mark = "" if target is None else f"{target:>10.0f} {'ok' if us <= target else 'MISSED'}"
        print(f"{name:<44}{us:>12.1f}{mark:>13}")


if __name__ == "__main__":
    main()
