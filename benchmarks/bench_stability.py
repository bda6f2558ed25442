"""Wall time of a 10 000-point k sweep (issue 4 targets: continuous <= 0.2 s, sampled <= 0.5 s).

python benchmarks/bench_stability.py
"""

from __future__ import annotations

import time

import numpy as np

from haptic_pin.stability import TABLE_1, spectral_radius, stable_over_k


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    ks = np.geomspace(1.0, 1e5, 10_000)
    rows = [
        ("continuous, paper (Hurwitz polynomials in k)", lambda: stable_over_k(TABLE_1, "paper", ks), 0.2),
        ("continuous, physical", lambda: stable_over_k(TABLE_1, "physical", ks), 0.2),
        ("sampled 1 kHz, physical (batched eigenvalues)", lambda: spectral_radius(TABLE_1, "physical", ks, 1e-3), 0.5),
        (
            "sampled 1 kHz, paper (plant depends on k: batched expm)",
            lambda: spectral_radius(TABLE_1, "paper", ks, 1e-3),
            0.5,
        ),
        ("sampled 1 kHz, physical, 1-sample delay", lambda: spectral_radius(TABLE_1, "physical", ks, 1e-3, 1), 0.5),
    ]
    print(f"{'10 000-point k sweep':<58}{'time [s]':>10}{'target [s]':>12}")
    for name, fn, target in rows:
        t = best_of(fn)
        print(f"{name:<58}{t:>10.4f}{target:>9.1f} {'ok' if t <= target else 'MISSED'}")


if __name__ == "__main__":
    main()
