"""Is identification's %sigma calibrated? Coverage of the base parameters' 2-sigma intervals over
hidden truths (a table; nothing asserted).

python benchmarks/bench_identification_coverage.py [--truths 12] [--replicates 10] [--duration 15]

Each hidden truth (haptic_pin.identification.truth.hidden_truth, seed 0, 1, ...) is a device the
estimator is not told: per-body masses, centres of mass and inertias, armatures, friction and
drive gains drawn around the CAD model. For each: a run of a random excitation (seed 100 + truth)
with the truth's friction fed forward, the pre-processing of a 3 Hz cut-off (the one identify
chooses on the default device), 3 mrad/s sign width, rows near |v| < 10 mrad/s unfitted, the
torques aligned to their zero-order hold, the weighted least squares
(truth.fit_hidden_truth); then the parametric bootstrap of that experiment (identification.
bootstrap: --replicates repetitions on the identified model, each with new sensor noise in the
fixture push and a new encoder count grid). Reported per truth and over all: the fraction of the
40 base parameters whose true value lies within 2 sigma of the estimate -- the least squares'
with the independent-residual sigma and the sandwich (HAC) one, and the bias-corrected estimate
with the bootstrap's sigma -- and the median |error| / sigma. --replicates 0: the least squares
only.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from haptic_pin import Mechanism
from haptic_pin.identification import ClosedChainRegressor, base_parameters, random_excitation
from haptic_pin.identification.truth import fit_hidden_truth, hidden_truth


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--truths", type=int, default=12)
    parser.add_argument("--first", type=int, default=0, help="seed of the first truth")
    parser.add_argument("--duration", type=float, default=15.0)
    parser.add_argument("--replicates", type=int, default=10)
    args = parser.parse_args()
    mech = Mechanism.default()
    base = base_parameters(ClosedChainRegressor(mech, 1e-3))
    rows, z = [], {"iid": [], "hac": [], "boot": []}
    t0, c0 = time.perf_counter(), time.process_time()
    for seed in range(args.first, args.first + args.truths):
        truth = hidden_truth(mech, seed=seed)
        trajectory = random_excitation(base, seed=100 + seed)
        result, true, boot = fit_hidden_truth(mech, base, truth, trajectory, args.duration, cutoff=3.0,
                                              stiction_speed=0.01, replicates=args.replicates)
        scale = np.abs(result.theta_base) / 100.0
        here = {"iid": (result.theta_base - true) / (result.sigma_percent_iid * scale),
                "hac": (result.theta_base - true) / (result.sigma_percent * scale)}
        if boot is not None:
            here["boot"] = (boot.theta_base - true) / boot.sigma
        for key, value in here.items():
            z[key].append(value)
        cells = {k: (np.mean(np.abs(v) <= 2), np.median(np.abs(v))) for k, v in here.items()}
        rows.append((seed, result.hac_lags, cells,
                     None if boot is None else np.median(np.abs(boot.bias) / np.sqrt(np.diag(boot.covariance)))))
        print(f"truth {seed}: done ({time.perf_counter() - t0:.0f} s)", flush=True)
    keys = [k for k in ("iid", "hac", "boot") if z[k]]
    names = {"iid": "LS, iid", "hac": "LS, HAC", "boot": "bootstrap"}
    print("\ncoverage of the 2-sigma intervals (median |error| / sigma)")
    print(f"{'truth':>5}  {'HAC lags':>8}  " + "  ".join(f"{names[k]:>18}" for k in keys) + "  |bias| / spread")
    for seed, lags, cells, ratio in rows:
        text = "  ".join(f"{100 * cells[k][0]:>8.1f}% ({cells[k][1]:>6.2f})" for k in keys)
        print(f"{seed:>5}  {lags:>8}  {text}  " + ("" if ratio is None else f"{ratio:>8.2f}"))
    total = {k: np.concatenate(z[k]) for k in keys}
    text = "  ".join(f"{100 * np.mean(np.abs(total[k]) <= 2):>8.1f}% ({np.median(np.abs(total[k])):>6.2f})"
                     for k in keys)
    print(f"{'all':>5}  {'':>8}  {text}")
    n = len(total[keys[0]])
    print(f"({n} parameter estimates over {len(rows)} truths; target 90-98 %; {args.replicates} replicates; "
          f"{time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU, "
          f"load {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
