"""k_max with the hand's mass at 0, 0.05, 0.1, 0.2 kg and with the handle released, on the paper's
device and on the delta, against the nonlinear coupled simulation: a table of the predicted k_max,
its mode, and the amplitude ratio late/early at 0.9 and 1.1 k_max, measured beside predicted
(haptic_pin.stability.validation; the cases and their set-up as tests/test_hand_stability.py, which
runs a subset), then a second route to one number: the released delta's k_max bracketed by long
nonlinear runs (bisection on decay / growth).

    python benchmarks/bench_hand_stability.py [--no-bracket]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from haptic_pin import Mechanism
from haptic_pin.simulation import load_config
from haptic_pin.stability import predictive as P
from haptic_pin.stability.validation import agrees, boundary_check

ROOT = Path(__file__).resolve().parents[1]


def hand_of_mass(config, mass):
    h = config.hand
    scale = mass / h.mass[0]
    return config.replace({"hand": {"mass": [x * scale for x in h.mass], "stiffness": list(h.stiffness),
                                    "damping": list(h.damping)}})


def cases():
    """(device, label, config, pose or None, boundary_check options), as the test's."""
    quiet5 = {"device": {"coulomb_friction": [0.0] * 5}, "sensor": {"noise": [0.0] * 5}}
    bone = load_config(ROOT / "docs" / "bone.toml").replace(quiet5)
    paper_law = bone.replace({"controller": {"kp": 0.5, "ki": 200.0, "rotation_scale": 1.0, "inertia": "full"}})
    released = bone.replace({"controller": {"ki": 2.0}, "environment": {"damping": [5.0, 5.0, 2e-3, 1.2e-2, 5e-4]},
                             "hand": {"grip": "released"}})
    out = [("paper", "0.2 kg (the paper's law)", hand_of_mass(paper_law, 0.2), {"quantise": False})]
    out += [("paper", f"{m:g} kg (docs/bone.toml)", hand_of_mass(bone, m), {"quantise": False})
            for m in (0.1, 0.05, 0.0)]
    out += [("paper", "released (K_i 2, b 5)", released, {"quantise": False})]
    quiet3 = {"device": {"coulomb_friction": [0.0] * 3}, "sensor": {"noise": [0.0] * 3},
              "encoder": {"counts_per_rev": [128000.0] * 3}}
    sim = load_config(ROOT / "examples" / "delta" / "delta_sim.toml").replace({"control": "closed", **quiet3})
    tuned = load_config(ROOT / "examples" / "delta" / "delta_wall_3000.toml").replace(quiet3)
    out += [("delta", f"{m:g} kg (the paper's law)", hand_of_mass(sim, m), {"pressing": 0.003})
            for m in (0.2, 0.1, 0.05)]
    out += [("delta", "0 kg (K_p 1.5, K_i 15)", hand_of_mass(tuned, 0.0), {"pressing": 0.003})]
    released = tuned.replace({"controller": {"ki": 5.0}, "environment": {"damping": 2.0}, "hand": {"grip": "released"}})
    out += [("delta", "released (K_i 5, b 2)", released, {"quantise": False, "follow_boundary_mode": True, "cap": 3.0})]
    return out


def bracket(config, mech, k_lo, k_hi, steps=5, duration=4.0):
    """The stiffness between decay and growth of the released loop's contact mode, by bisection on
    long nonlinear runs from the analysed rest (each: the amplitude late over early > 1 or not)."""
    prediction = P.predict(config, mech)
    frequency = prediction.unstable_mode["frequency"]
    for _ in range(steps):
        k = 0.5 * (k_lo + k_hi)
        _, amplitude = P.perturbed_response(config, k, 1e-5, duration, mech, quantise=False, frequency=frequency)
        grows = np.nanmax(amplitude[-250:]) > np.nanmax(amplitude[:250])
        k_lo, k_hi = (k_lo, k) if grows else (k, k_hi)
    return k_lo, k_hi, prediction.k_max_sampled


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-bracket", action="store_true", help="skip the bisection of the released delta")
    args = parser.parse_args()
    delta = Mechanism.from_urdf(None, loops=ROOT / "examples" / "delta" / "delta.toml")
    mechs = {"paper": Mechanism.default(), "delta": delta}
    print(f"{'device':7s} {'hand':28s} {'k_max [N/m]':>12s} {'mode':>14s} {'0.9: meas./pred.':>18s} "
          f"{'1.1: meas./pred.':>18s} {'agree':>6s} {'s':>5s}")
    for device, label, config, options in cases():
        t0 = time.perf_counter()
        mech = mechs[device]
        pose = None
        if "pressing" in options:
            surface = P.rest_pose(config, mech.task, P.predict(config, mech, refine=False).operating_point.pose)
            pose = surface.copy()
            pose[2] -= options["pressing"]
        prediction = P.predict(config, mech, pose)
        mode = prediction.unstable_mode
        rows, ok = [], True
        for factor in (0.9, 1.1):
            measured, predicted = boundary_check(config, prediction, factor, mech, **options)
            rows.append(f"{measured:8.3g}/{predicted:<8.3g}")
            ok &= agrees(measured, predicted) if "pressing" not in options else (measured > 1) == (predicted > 1)
        print(f"{device:7s} {label:28s} {prediction.k_max_sampled:12.5g} {mode['frequency']:7.3g} Hz "
              f"{mode['axis']:3s} {rows[0]:>18s} {rows[1]:>18s} {str(ok):>6s} {time.perf_counter() - t0:5.0f}")
    if not args.no_bracket:
        config = cases()[-1][2]
        lo, hi, k_max = bracket(config, mechs["delta"], 3000.0, 5400.0)
        print(f"the released delta (K_i 5, b 2): nonlinear bracket {lo:.5g}-{hi:.5g} N/m; "
              f"predicted k_max {k_max:.5g} N/m")


if __name__ == "__main__":
    main()
