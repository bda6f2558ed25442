"""Identification validated outside its class: how far each device effect the identified model does
not have biases the identified parameters and the predicted torque (a table; nothing asserted).

python benchmarks/bench_identification_out_of_class.py [--truth 0] [--duration 10] [--validation 5]

One hidden truth (haptic_pin.identification.truth.hidden_truth, --truth seed: per-body inertias,
armatures, friction and drive gains drawn around the CAD model), identified as
benchmarks/bench_identification_coverage.py does (the fixture push, a --duration s random
excitation of seed 100 + truth with the truth's friction fed forward, 3 Hz cut-off, rows near
|v| < 10 mrad/s unfitted, the weighted least squares), first as it is, then carrying each effect
the model lacks, one at a time and all together but the compliance (levels illustrative, at the
motor shaft where a torque):

  Stribeck   static friction 1.5 x Coulomb (device.stribeck_friction = c / 2), decaying over
             device.stribeck_velocity = 10 mrad/s;
  cogging    device.cogging_torque = c (the Coulomb level), 14 periods per motor revolution;
  compliance the five-bar's two capstan drives a spring to their link, the rotor (the joint's
             armature J_m) ringing at 200 Hz on it alone, k = J_m (2 pi 200 Hz)^2 = 275 N m/rad,
             2 % damping (device.joint_stiffness, joint_damping; 2 substeps a period). Softer
             (50 Hz), or on the wrist's yaw and pitch (whose links are 70 x their rotors: even at
             400 Hz), the identification's tracking law -- PD gains of the rigid model's inertia
             acting on the light rotor the encoder reads, through the velocity filter and the
             period's delay -- is unstable: the drives sit at their current limit;
  delay      the F/T reading 2 control periods late (sensor.delay; identification reads the
             sensor only in the static fixture push, so no effect is expected).

Then a validation run (a --validation s random excitation of seed 200 + truth) on the same
device predicts the commanded torques with the identified base parameters and gains. Reported:
the fraction of the 40 true base parameters within 2 HAC sigma and the median |error| / sigma;
the drive gains' and the Coulomb levels' largest relative error; and three relative rms torque
errors (rms over the validation samples / rms of the torque, mean over the joints) --
  parameters  W_b (theta_hat - theta_true) / gain: the predicted torque moved by the biased
              parameters alone (what the effect does to the model);
  open loop   W_b theta_hat / gain_hat - tau: what the identified model leaves of the torque on the
              device with the effect (the open-loop force error's cause, J^-T of it at the tool);
  floor       W_b theta_true / gain_true - tau: the true in-class model's own error on the same
              device (the effect's torque plus the processing's error: no fit of the model's class
              can go below it).
The effects run in the Python coupled loop (the compiled one refuses them): ~5 s of CPU per
simulated second.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from haptic_pin import Mechanism
from haptic_pin.config import SimulationConfig
from haptic_pin.exceptions import IdentificationError, WorkspaceError
from haptic_pin.identification import (
    ClosedChainRegressor,
    base_parameters,
    predict_torques,
    preprocess,
    random_excitation,
)
from haptic_pin.identification.bootstrap import Experiment
from haptic_pin.identification.experiment import run_excitation
from haptic_pin.identification.model import DriveCompensation
from haptic_pin.identification.pipeline import relative_rms
from haptic_pin.identification.truth import hidden_truth
from haptic_pin.simulation.device import Drives

PREPROCESSING = {"cutoff": 3.0, "stiction_speed": 0.01}


def effects(mech) -> dict[str, dict]:
    """The configuration changes of each case (module docstring)."""
    device = SimulationConfig().for_joints(mech.independent_joints).device
    coulomb = np.asarray(device.coulomb_friction, dtype=float)
    armature = np.asarray(mech.model.armature)[np.asarray(mech.chain.idx_ind)]
    five_bar = np.array([j in ("motor_left", "motor_right") for j in mech.independent_joints])
    k = np.where(five_bar, armature * (2.0 * np.pi * 200.0) ** 2, 0.0)  # [N m/rad]
    d = 2.0 * 0.02 * np.sqrt(k * armature)  # 2 % of the rotor's critical damping [N m s/rad]
    cases = {
        "none": {},
        "Stribeck": {"device": {"stribeck_friction": (0.5 * coulomb).tolist()}},
        "cogging": {"device": {"cogging_torque": coulomb.tolist()}},
        "compliance": {"device": {"joint_stiffness": k.tolist(), "joint_damping": d.tolist()}, "substeps": 2},
        "delay": {"sensor": {"delay": 2}},
    }
    together: dict = {}
    for name in ("Stribeck", "cogging", "delay"):
        for section, fields in cases[name].items():
            if isinstance(fields, dict):
                together.setdefault(section, {}).update(fields)
            else:
                together[section] = fields
    cases["all but compliance"] = together
    return cases


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--truth", type=int, default=0, help="seed of the hidden truth")
    parser.add_argument("--duration", type=float, default=10.0, help="the estimation run [s]")
    parser.add_argument("--validation", type=float, default=5.0, help="the validation run [s]")
    parser.add_argument("--cases", nargs="*", default=None, help="a subset of the cases, by name")
    args = parser.parse_args()
    mech = Mechanism.default()
    base = base_parameters(ClosedChainRegressor(mech, 1e-3))
    estimation = random_excitation(base, seed=100 + args.truth)
    validation = random_excitation(base, seed=200 + args.truth)
    rows = []
    t0, c0 = time.perf_counter(), time.process_time()
    for name, changes in effects(mech).items():
        if args.cases and name not in args.cases:
            continue
        truth = hidden_truth(mech, SimulationConfig().replace(changes), seed=args.truth)
        config = truth.config.for_joints(mech.independent_joints)
        drives = Drives(mech.actuators, config.device)
        law = DriveCompensation(truth.drive_gain, drives.coulomb, drives.viscous, drives.friction_velocity)
        experiment = Experiment(config, mech, base, estimation, args.duration, law, dict(PREPROCESSING))
        try:
            result, gain = experiment.run(truth.mech, config, truth.seed)
        except (IdentificationError, WorkspaceError) as exc:  # (the compliant drives: the tracking unstable)
            rows.append((name, str(exc)))
            print(f"{name}: failed ({exc})", flush=True)
            continue
        true = truth.base_parameters(base)
        z = (result.theta_base - true) / (result.sigma_percent * np.abs(result.theta_base) / 100.0)
        data = run_excitation(config, mech, validation, args.validation, friction=law, true_mech=truth.mech,
                              seed=truth.seed)
        processed = preprocess(data, mech, drives.friction_velocity, **PREPROCESSING)
        tau = processed.tau
        scale = np.sqrt(np.mean(tau**2, axis=0))
        moved = predict_torques(base, result.theta_base - true, processed, truth.drive_gain)
        errors = {
            "parameters": np.mean(np.sqrt(np.mean(moved**2, axis=0)) / scale),
            "open loop": np.mean(relative_rms(predict_torques(base, result.theta_base, processed, gain), tau)),
            "floor": np.mean(relative_rms(predict_torques(base, true, processed, truth.drive_gain), tau)),
        }
        coulomb = [i for i, n in enumerate(base.names) if n.endswith(".coulomb")]
        rows.append((name, np.mean(np.abs(z) <= 2), np.median(np.abs(z)),
                     np.max(np.abs(gain / truth.drive_gain - 1)),
                     np.max(np.abs(result.theta_base[coulomb] / true[coulomb] - 1)), errors))
        print(f"{name}: done ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"\nhidden truth {args.truth}; {args.duration:g} s estimation, {args.validation:g} s validation run")
    print(f"{'effect':<19} {'2-sigma cov.':>12} {'med |z|':>8} {'gain err':>9} {'Coulomb err':>11}  "
          f"{'torque error: parameters':>24} {'open loop':>10} {'floor':>8}")
    for row in rows:
        if len(row) == 2:
            print(f"{row[0]:<19} identification failed: {row[1]}")
            continue
        name, cov, med, g, c, e = row
        print(f"{name:<19} {100 * cov:>11.1f}% {med:>8.2f} {100 * g:>8.2f}% {100 * c:>10.1f}%  "
              f"{100 * e['parameters']:>23.2f}% {100 * e['open loop']:>9.2f}% {100 * e['floor']:>7.2f}%")
    print(f"({time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU, "
          f"load {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
