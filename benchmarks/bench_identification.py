"""The identification targets of issue 14, measured (a table; nothing asserted).

python benchmarks/bench_identification.py

1. noise-free data (default device, ideal encoders and F/T sensor): base parameters against the
   true device's, max relative error (|error| / |true|, over parameters with |true| > 1e-9) and
   max absolute error of the others;
2. default device: validation torque error per motor, relative RMS (`identify` defaults), and
   the range over that and two more validation trajectories;
3. open-loop force error, default session, replay: CAD model against the identified model
   (with its friction and drive-gain compensation);
4. `identify` end to end (design, runs, fit; the CLI adds start-up and writing).
"""

from __future__ import annotations

import time

import numpy as np

from haptic_pin import Mechanism
from haptic_pin.identification import (
    ClosedChainRegressor,
    base_parameters,
    design_excitation,
    drive_gains,
    fit,
    predict_torques,
    preprocess,
    random_excitation,
    run_excitation,
    run_fixture_push,
)
from haptic_pin.identification.pipeline import identify, relative_rms
from haptic_pin.simulation import SimulationConfig, simulate
from haptic_pin.simulation.device import Drives


def main():
    mech = Mechanism.default()
    rows = []
    # 1. noise-free
    ideal = SimulationConfig().replace({"encoder": {"counts_per_rev": [0] * 5}, "sensor": {"noise": [0] * 5}})
    reg = ClosedChainRegressor(mech, ideal.device.friction_velocity)
    base = base_parameters(reg)
    design = design_excitation(base)
    data = run_excitation(ideal, mech, design.trajectory, 15.0)
    gain, _ = drive_gains(run_fixture_push(ideal, mech), mech)
    result = fit(base, preprocess(data, mech, ideal.device.friction_velocity), reg.parameters(mech), gain)
    drives = Drives(mech.actuators, ideal.device)
    true = base.from_standard(
        reg.parameters(mech.with_mass_scale(ideal.device.mass_scale), drives.coulomb, drives.viscous)
    )
    nonzero = np.abs(true) > 1e-9
    rel = np.max(np.abs(result.theta_base - true)[nonzero] / np.abs(true[nonzero]))
    absolute = np.max(np.abs(result.theta_base - true)[~nonzero]) if (~nonzero).any() else 0.0
    rows.append(
        ("noise-free base parameters, max relative error", f"{rel:.2e} (others: abs {absolute:.1e})", "<= 1e-6")
    )
    # 2 and 4: the default device
    t0 = time.perf_counter()
    out = identify(SimulationConfig(), mech)
    wall = time.perf_counter() - t0
    for joint, error in zip(mech.independent_joints, out.validation_error):
        rows.append((f"validation torque error, {joint}", f"{100 * error:.2f} %", "<= 5 %"))
    # the same model on two more validation trajectories (seeds 2 and 3): how much the number
    # depends on the trajectory
    errors = [out.validation_error]
    for seed in (2, 3):
        raw = run_excitation(SimulationConfig(), mech, random_excitation(out.fit.base, seed=seed), 10.0)
        d = preprocess(raw, mech, ideal.device.friction_velocity)
        predicted = predict_torques(out.fit.base, out.fit.theta_base_consistent, d, out.model.gain)
        errors.append(relative_rms(predicted, d.tau))
    low, high = np.min(errors, axis=0), np.max(errors, axis=0)
    for joint, lo, hi in zip(mech.independent_joints, low, high):
        rows.append((f"  over 3 validation trajectories, {joint}", f"{100 * lo:.2f} - {100 * hi:.2f} %", "<= 5 %"))
    rows.append(
        (
            "excitation cond (unit columns) before -> after",
            f"{out.design.cond_before:.1f} -> {out.design.cond_after:.1f}",
            "lower",
        )
    )
    # 3. open-loop force error
    run = SimulationConfig().replace({"control": "open"})
    before = simulate(run, mech).loops["open_loop"].metrics
    after = (
        simulate(run, mech, controller_mech=out.model.mechanism(mech), torque_compensation=out.model.compensation())
        .loops["open_loop"]
        .metrics
    )
    for axis in ("fx", "fy"):
        rows.append(
            (
                f"open loop steady mean |{axis}| CAD -> identified",
                f"{abs(before[axis]['steady_mean']):.3f} -> {abs(after[axis]['steady_mean']):.3f} N",
                "<= 0.05 N",
            )
        )
        rows.append(
            (
                f"open loop RMS {axis} CAD -> identified",
                f"{before[axis]['rms']:.3f} -> {after[axis]['rms']:.3f} N",
                "<= 0.1 N",
            )
        )
    rows.append(
        (
            "identify end to end (library call)",
            f"{wall:.1f} s "
            f"(design {out.wall_time['design']:.1f}, runs {out.wall_time['experiments']:.1f}, "
            f"fit {out.wall_time['fit']:.1f})",
            "<= 60 s",
        )
    )
    width = max(len(r[0]) for r in rows)
    vwidth = max(len(r[1]) for r in rows)
    print(f"{'measure':<{width}}  {'measured':<{vwidth}}  target")
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:<{vwidth}}  {target}")


if __name__ == "__main__":
    main()
