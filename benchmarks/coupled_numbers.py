"""Coupled-mode numbers that tests of test_delta.py, test_tuning.py and test_coupled.py assert on, printed as
JSON, to compare two checkouts (e.g. main against a branch that changes the coupled physics).

python benchmarks/coupled_numbers.py [ROOT] [--lie]    (ROOT: the checkout whose examples/ to read; default
this one; --lie: the friction step without the position's share, CoupledLoop.friction_position_share = 0,
the coupled physics main had before: it runs in Python)

Run it with each checkout's own environment (its haptic_pin and kernel). Printed: the delta on its wall,
1 s coupled, the closed loop's fz rms [N]; the delta's k_max of the loop that runs [N/m]; the tuned delta law
(examples/delta/delta_wall_3000.toml) and the paper's law at 3000 N/m, the force swing along the wall's
normal over the last 0.5 s of a 2 s press 2 mm into the wall [N]; the five-bar's default session, 1 s
coupled, the rms xy force error [N]; the five-bar's k_max [N/m].
"""

import json
import sys
from pathlib import Path

import numpy as np

from haptic_pin import Mechanism
from haptic_pin.config import load_config
from haptic_pin.simulation import SimulationConfig, simulate
from haptic_pin.stability.predictive import predict, still_session


def main():
    args = [a for a in sys.argv[1:] if a != "--lie"]
    if "--lie" in sys.argv[1:]:
        from haptic_pin.simulation.coupled import CoupledLoop

        CoupledLoop.friction_position_share = 0.0
    root = Path(args[0]) if args else Path(__file__).resolve().parents[1]
    delta, sim = root / "examples" / "delta" / "delta.toml", root / "examples" / "delta" / "delta_sim.toml"
    out = {}
    mech = Mechanism.from_urdf(None, loops=delta)
    run = simulate(load_config(sim).replace({"session": {"duration": 1.0}, "mode": "coupled"}), mech)
    out["delta_wall_coupled_fz_rms"] = run.loops["closed_loop"].metrics["fz"]["rms"]
    out["delta_k_max_sampled"] = predict(load_config(sim), mech, refine=False).k_max_sampled
    tuned = load_config(root / "examples" / "delta" / "delta_wall_3000.toml").replace(
        {"environment": {"stiffness": 3000.0}})
    default = load_config(sim).replace({"control": "closed", "environment": {"stiffness": 3000.0}})
    pose = predict(default, mech, refine=False).operating_point.pose
    for name, config in (("tuned", tuned), ("default", default)):
        loop = simulate(config, mech, still_session(config, pose, -0.002, 2.0, task=mech.task)).loops["closed_loop"]
        out[f"delta_3000_{name}_swing"] = float(np.ptp(loop.f_user[-500:, 2]))
    run = simulate(SimulationConfig().replace({"mode": "coupled", "session": {"duration": 1.0}}))
    out["fivebar_default_coupled_rms_xy"] = float(np.sqrt(np.mean(run.loops["closed_loop"].error[:, :2] ** 2)))
    out["fivebar_default_k_max"] = predict(SimulationConfig().replace({"mode": "coupled"})).k_max_sampled
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
