"""The passivity layer's bounds on the paper's device, measured (tables; nothing asserted).

python benchmarks/bench_passivity.py [--duration 10] [--jobs 2]
python benchmarks/bench_passivity.py --timing [--duration 10]

docs/bone_passive.toml (the bone law, the layer on the x, y port) in coupled mode, the default
10 s session, every imperfection on, on four cases: the nominal grip; the light grip (the hand's
stiffness and damping / 4, docs/bone_passive_light.toml); two periods of command delay; and the
tissue's damping made -3 N s/m on x, y (an active virtual environment). Each with the law alone
(the layer observing only: a margin of 1 kJ, so the dynamics are the law's) and with the layer.

Table 1, per run: the drives' saturated fraction, the force error's RMS on x and y [N], the
fraction of samples the layer damped and the samples it could not keep passive, the observed
and the true port energy's minimum [mJ] (true: the simulator's wrench on the hand times the
tool's true velocity, integrated with the physics), the observer's largest drift from the truth
and its drift bound [mJ], and whether the drift stayed within the bound at every sample.

Table 2: the drift's sources, on the layer's run of each case: the recorded readings and
angles replayed through observers with one correction each taken away (no matched filter, the
sensor's filter not inverted, the true angles instead of the counts, the true bias subtracted):
each observer's largest drift from the same true energy [mJ].

--timing: the cost of a docs/bone_passive.toml coupled session with the layer, one after the other
in the same process: the compiled loop (src/law_elements.cpp) against the Python loop (what ran
before issue 26 item 9: the reference), docs/bone.toml's law without the layer compiled, and
Pinocchio's own crba + rnea of the tree at as many calls as the loop makes (five per period: four
RK4 stages and the period's end; no loop closure) beside; the load average with it.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import time

import numpy as np
from joblib import Parallel, delayed

from haptic_pin import Mechanism
from haptic_pin.config import load_config
from haptic_pin.passivity import PassivityLayer
from haptic_pin.simulation import runner, simulate
from haptic_pin.simulation.device import Drives, JointEstimator
from haptic_pin.simulation.loop import build_loop

LIGHT_GRIP = {"stiffness": [75.0, 75.0, 0.025, 0.1875, 0.1875], "damping": [1.0, 1.0, 2.5e-4, 2.5e-3, 2.5e-3]}
CASES = {"nominal grip": {}, "light grip": {"hand": LIGHT_GRIP}, "delay 2": {"device": {"delay": 2}},
         "damping -3 N s/m": "negative"}


def case_config(name: str, duration: float, overrides=None):
    """The case's config (``overrides`` applied first: a negative damping cannot be re-validated)."""
    config = load_config("docs/bone_passive.toml").replace({"session": {"duration": duration}, **(overrides or {})})
    change = CASES[name]
    if change == "negative":  # the config's checker refuses a negative damping; the environment takes it
        env = dataclasses.replace(config.environment)
        object.__setattr__(env, "damping", (-3.0, -3.0) + tuple(config.environment.damping[2:]))
        env.__dict__.pop("_gains", None)
        return dataclasses.replace(config, environment=env)
    return config.replace(change)


def run(name: str, layered: bool, duration: float) -> dict:
    config = case_config(name, duration, None if layered else {"passivity": {"energy_margin": 1e3}})
    mech = Mechanism.default()
    started = time.perf_counter()
    loop = simulate(config, mech).loops["closed_loop"]
    out = {"case": name, "layer": layered, "wall": time.perf_counter() - started,
           "saturated": float(loop.saturated.mean()),
           "rms": (loop.metrics["fx"]["rms"], loop.metrics["fy"]["rms"]), "summary": loop.passivity_metrics()}
    if layered:
        out["sources"] = drift_sources(config, mech, loop)
    return out


def drift_sources(config, mech, loop) -> dict:
    """The largest drift from the true port energy of observers fed the run's own readings and
    angles, each with one correction taken away [J]."""
    true = loop.passivity["true_energy"][:, 0]
    q = loop.q
    ratio = Drives(mech.actuators, config.device).ratio
    estimator = JointEstimator(config.encoder, ratio, 1.0 / config.rate)
    counted = estimator.quantise(q)
    jac = {"counts": np.array([mech.state(x, np.zeros(mech.n_ind)).jacobian for x in counted]),
           "true": np.array([mech.state(x, np.zeros(mech.n_ind)).jacobian for x in q])}
    readings = np.vstack((loop.f_sensor[:1], loop.f_sensor[:-1]))  # the reading the tick at t_k sees
    bias = np.asarray(config.sensor.bias)
    variants = {"as configured": ({}, "counts", 0.0),
                "no matched filter": ({"observer_cutoff": float("inf")}, "counts", 0.0),
                "sensor filter not inverted": ({"invert_sensor_filter": False}, "counts", 0.0),
                "true angles": ({}, "true", 0.0), "true bias subtracted": ({}, "counts", 1.0)}
    out = {}
    for label, (change, angles, unbias) in variants.items():
        layer_config = dataclasses.replace(config.passivity, energy_margin=1e3, **change)
        layer = PassivityLayer(layer_config, 1.0 / config.rate, config.device.delay, mech.task,
                               sensor_bandwidth=config.sensor.bandwidth)
        angle = counted if angles == "counts" else q
        energy = np.empty(len(q))
        for k in range(len(q)):
            layer.apply(np.zeros(mech.task.n), readings[k] - unbias * bias, jac[angles][k], angle[k])
            energy[k] = layer.energy[0]
        out[label] = float(np.abs(energy - true).max())
        if label == "as configured":  # the replay is the run's own observer (but its first sample's reading)
            out["replay vs run"] = float(np.abs(energy - loop.passivity["energy"][:, 0]).max())
    return out


def timing(duration: float) -> None:
    """The --timing table (the module docstring)."""
    import os

    import pinocchio as pin

    config = load_config("docs/bone_passive.toml").replace({"session": {"duration": duration}})
    python_loop = functools.partial(build_loop, backend="python")
    runs = {}
    simulate(config.replace({"session": {"duration": 0.2}}), Mechanism.default())  # (imports, first calls: untimed)
    bare = config.replace({"passivity": {"mode": "off"}})
    for label, cfg, fallback in (("bone_passive, compiled loop", config, False),
                                 ("bone_passive, Python loop", config, True),
                                 ("bone (no layer), compiled loop", bare, False)):
        runner.build_loop = python_loop if fallback else build_loop
        try:
            load = os.getloadavg()[0]
            started, cpu = time.perf_counter(), time.process_time()
            result = simulate(cfg, Mechanism.default())
            total, cpu = time.perf_counter() - started, time.process_time() - cpu
            runs[label] = (result.wall_time["closed_loop"], total, cpu, load, result.loops["closed_loop"])
        finally:
            runner.build_loop = build_loop
    mech = Mechanism.default()
    model, data = mech.model, mech.model.createData()
    q, zero = pin.neutral(model), np.zeros(model.nv)
    calls = 5 * (int(round(duration * config.rate)) + 1)
    started = time.perf_counter()
    for _ in range(calls):
        pin.crba(model, data, q)
        pin.rnea(model, data, q, zero, zero)
    pinocchio = time.perf_counter() - started
    print(f"{duration:g} s coupled sessions at {config.rate:g} Hz [s] (closed loop: its wall time in simulate; "
          "simulate(): wall and CPU time of the call; load: the 1-min average at the start)")
    print(f"{'run':34}{'closed loop':>13}{'simulate()':>12}{'CPU':>8}{'load':>7}")
    for label, (loop_wall, total, cpu, load, _) in runs.items():
        print(f"{label:34}{loop_wall:>13.2f}{total:>12.2f}{cpu:>8.2f}{load:>7.2f}")
    print(f"{'Pinocchio crba + rnea x ' + str(calls):34}{pinocchio:>13.2f}{'':>20}{os.getloadavg()[0]:>7.2f}")
    fast, slow = runs["bone_passive, compiled loop"][4], runs["bone_passive, Python loop"][4]
    speedup = runs["bone_passive, Python loop"][0] / runs["bone_passive, compiled loop"][0]
    differences = (np.abs(fast.f_user - slow.f_user).max(), np.abs(fast.tau - slow.tau).max(),
                   np.abs(fast.passivity["energy"] - slow.passivity["energy"]).max())
    print(f"compiled / Python: {speedup:.1f}x faster; largest difference: F_T {differences[0]:.2g} N, "
          f"tau {differences[1]:.2g} N m, the layer's energy {differences[2]:.2g} J")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--timing", action="store_true", help="the compiled loop against the Python loop only")
    args = parser.parse_args()
    if args.timing:
        timing(args.duration)
        return
    jobs = [(name, layered) for name in CASES for layered in (False, True)]
    results = Parallel(n_jobs=args.jobs)(delayed(run)(name, layered, args.duration) for name, layered in jobs)
    print(f"Table 1: {args.duration:g} s sessions, docs/bone_passive.toml")
    print(f"{'case':18}{'layer':>7}{'sat %':>7}{'rms fx':>8}{'rms fy':>8}{'damped %':>9}{'not passive (max)':>24}"
          f"{'E min':>10}{'true min':>10}{'drift':>8}{'bound':>8}{'within':>7}{'wall s':>8}")
    for r in results:
        s = r["summary"]
        not_passive = (f"{s['not_passive_samples']} ({100 * s['not_passive_fraction']:.1f}%, "
                       f"{1e3 * s['max_shortfall']:.2g})" if r["layer"] else "-")
        print(f"{r['case']:18}{'on' if r['layer'] else 'off':>7}{100 * r['saturated']:>7.1f}{r['rms'][0]:>8.3f}"
              f"{r['rms'][1]:>8.3f}{100 * s['active_fraction']:>9.1f}{not_passive:>24}{1e3 * s['min_energy']:>10.3g}"
              f"{1e3 * s['true_min_energy']:>10.3g}{1e3 * s['drift']:>8.3g}{1e3 * s['drift_bound']:>8.3g}"
              f"{str(s['drift_within_bound']):>7}{r['wall']:>8.1f}")
    print("(not passive: samples, fraction and the largest deficit left; that, E min, true min, drift and bound in mJ;"
          " off: the layer observing only)")
    print("\nTable 2: the observer's largest drift [mJ] on the layer's runs, one correction taken away")
    labels = list(next(r for r in results if r["layer"])["sources"])
    print(f"{'case':18}" + "".join(f"{label:>28}" for label in labels))  # (replay vs run: the replay's check)
    for r in results:
        if r["layer"]:
            print(f"{r['case']:18}" + "".join(f"{1e3 * r['sources'][label]:>28.3g}" for label in labels))


if __name__ == "__main__":
    main()
