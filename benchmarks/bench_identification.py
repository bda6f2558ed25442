"""The identification targets of issue 14, measured (a table; nothing asserted).

python benchmarks/bench_identification.py

1. noise-free data (default device, ideal encoders and F/T sensor): base parameters against the
   true device's, max relative error (|error| / |true|, over parameters with |true| > 1e-9) and
   max absolute error of the others;
2. default device: validation torque error per motor, relative RMS, of `identify` as it is
   (friction feed-forward in the tracking law, pre-processing chosen on a held-out estimation
   run) and, beside it, of the earlier pipeline (friction-blind law, a fixed 4 Hz cut-off); the
   range over that and two more validation trajectories (seeds 2, 3), and over five fresh
   trajectories (seeds 11 to 15) run only here, after every choice was made; and the final
   model's error on friction-blind runs of the three validation trajectories (what the stick-slip
   of a friction-blind law costs any model); the identified friction against the configured one;
3. open-loop force error, default session, replay: CAD model against the identified model
   (with its friction and drive-gain compensation);
4. `identify` end to end (design, runs, fit; the CLI adds start-up and writing).
"""

from __future__ import annotations

import os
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
    # 2 and 4: the default device, as `identify` runs it and as it ran before
    t0, c0 = time.perf_counter(), time.process_time()
    out = identify(SimulationConfig(), mech)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    old = identify(SimulationConfig(), mech, feedforward=False, cutoff=4.0)

    def errors_on(result, seeds, law):
        """The result's model on validation runs of random_excitation(seed) under ``law``."""
        options = {"cutoff": result.cutoff, "sign_velocity": result.sign_velocity}  # (the rows: all scored)
        errors = []
        for seed in seeds:
            raw = run_excitation(
                SimulationConfig(), mech, random_excitation(result.fit.base, seed=seed), 10.0, friction=law
            )
            d = preprocess(raw, mech, ideal.device.friction_velocity, **options)
            predicted = predict_torques(result.fit.base, result.fit.theta_base_consistent, d, result.model.gain)
            errors.append(relative_rms(predicted, d.tau))
        return np.array(errors)

    law = out.tracking_friction
    now3 = np.vstack((out.validation_error, errors_on(out, (2, 3), law)))
    old3 = np.vstack((old.validation_error, errors_on(old, (2, 3), None)))
    fresh = errors_on(out, range(11, 16), law)
    blind = errors_on(out, (1, 2, 3), None)
    rows.append(
        (
            "pre-processing chosen (held-out estimation run)",
            f"cut-off {out.cutoff:g} Hz, sign width {1e3 * out.sign_velocity:g} mrad/s, rows near |v| < "
            f"{1e3 * out.stiction_speed:g} mrad/s unfitted (before: 4 Hz, 3 mrad/s, all)",
            "-",
        )
    )

    def span(e):
        return f"{100 * e.min():.2f} - {100 * e.max():.2f} %"

    for i, joint in enumerate(mech.independent_joints):
        rows.append(
            (
                f"validation torque error, {joint}",
                f"{100 * out.validation_error[i]:.2f} % (before {100 * old.validation_error[i]:.2f} %)",
                "<= 5 %",
            )
        )
        rows.append(
            (f"  over 3 validation trajectories, {joint}", f"{span(now3[:, i])} (before {span(old3[:, i])})", "<= 5 %")
        )
        rows.append((f"  over 5 fresh trajectories, {joint}", span(fresh[:, i]), "<= 5 %"))
        rows.append((f"  the 3 run friction-blind, {joint}", span(blind[:, i]), "-"))
    drives = Drives(mech.actuators, SimulationConfig().device)
    for name, got, true in (
        ("Coulomb", out.model.coulomb, drives.coulomb),
        ("viscous", out.model.viscous, drives.viscous),
    ):
        rel = (got - true) / true
        rows.append(
            (
                f"identified {name} friction against the configured, per joint",
                " ".join(f"{100 * r:+.1f}" for r in rel) + " %",
                "-",
            )
        )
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
            f"{wall:.1f} s, CPU {cpu:.1f} s "
            f"(design {out.wall_time['design']:.1f}, runs {out.wall_time['experiments']:.1f}, "
            f"choice and fits {out.wall_time['fit']:.1f}; load {os.getloadavg()[0]:.1f})",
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
