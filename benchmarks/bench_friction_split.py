"""The coupled physics' friction split against converged runs: the position's share of the friction's
velocity change (CoupledLoop.friction_position_share: 1/2, the loop's; 0, the plain Lie split main had
before) at the default step and at finer ones, on the cases whose tests moved with it (a table; nothing
asserted).

python benchmarks/bench_friction_split.py [--substeps 1 4 16] [--cases light delta bone] [--seeds 0]
                                         [--stiffness 20e3]

Each case at each share and each number of physics substeps per control period (the step dt = T /
substeps, T = 1 ms): the limit as the step falls is the truth both shares converge to. (A joint
held by its friction, against its closed form: tests/test_coupled.py's creep test.)

  light  docs/bone_passive.toml with the light grip (tests/test_passivity.py), 2 s: the true port
         energy's minimum [mJ] (what the device gave the hand) and the layer's active fraction;
         with --seeds N, also the sensor-noise seeds 0..N-1 (the session's motion of seed 0) whose
         run gives the hand more than 0.5 mJ (the limit cycle starting);
  delta  the delta's tuned law at 20 kN/m (--stiffness: others [N/m]), the hand 3 mm in
         (tests/test_rendering.py), 2 s: the
         buzz ratio along the wall's normal (the handle's displacement over its threshold), the 95 %
         range of F_T there over the steady window [N], the share of its power above 30 Hz in
         260-500 Hz and its spectral peak [Hz];
  bone   the paper's bone law at 20 kN/m, the hand 2 mm in: the buzz ratio, the fraction of samples
         at the current limit and the last one [s].

The share 0 runs in Python (the compiled loop has the share 1/2 only); light runs in Python at
either share (the passivity layer). CPU: ~5 s per simulated second and substep in Python.
"""

from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

import numpy as np

from haptic_pin import Mechanism
from haptic_pin.config import load_config
from haptic_pin.simulation import simulate
from haptic_pin.simulation.coupled import CoupledLoop
from haptic_pin.simulation.rendering import buzz_spectrum
from haptic_pin.simulation.sessions import make_session
from haptic_pin.stability.predictive import operating_point, still_session

ROOT = Path(__file__).resolve().parents[1]
LIGHT_GRIP = {"stiffness": [75.0, 75.0, 0.025, 0.1875, 0.1875], "damping": [1.0, 1.0, 2.5e-4, 2.5e-3, 2.5e-3]}
"""tests/test_passivity.py's light grip: the default hand's stiffness and damping / 4."""


def _bone_passive(**overrides):
    config = load_config(ROOT / "docs" / "bone_passive.toml").replace({"session": {"duration": 2.0}})
    return config.replace(overrides)


def light(substeps: int, seed: int | None = None) -> dict:
    mech = Mechanism.default()
    config = _bone_passive(hand=LIGHT_GRIP, substeps=substeps)
    session = make_session(config, mech.task)  # (seed 0's motion: a seed varies the sensor noise only)
    if seed is not None:
        config = config.replace({"seed": seed})
    summary = simulate(config, mech, session).loops["closed_loop"].passivity_metrics()
    return {"true min [mJ]": 1e3 * summary["true_min_energy"], "active": summary["active_fraction"]}


def delta(substeps: int, stiffness: float = 20e3) -> dict:
    mech = Mechanism.from_urdf(None, loops=ROOT / "examples" / "delta" / "delta.toml")
    tuned = load_config(ROOT / "examples" / "delta" / "delta_wall_3000.toml").replace(
        {"environment": {"stiffness": stiffness}, "substeps": substeps})
    pose = operating_point(tuned, mech).pose
    result = simulate(tuned, mech, still_session(tuned, pose, -0.003, 2.0, task=mech.task))
    loop = result.loops["closed_loop"]
    force = loop.f_user[result.time >= 1.0, 2]
    f, psd = buzz_spectrum(force[:, None], tuned.rate)
    fz = loop.rendering["axes"]["fz"]
    return {"ratio": fz["buzz_ratio"], "range95 [N]": np.percentile(force, 97.5) - np.percentile(force, 2.5),
            "260-500 Hz": psd[(f >= 260.0) & (f <= 500.0), 0].sum() / psd[f >= 30.0, 0].sum(),
            "peak [Hz]": fz["buzz_frequency"]}


def bone(substeps: int) -> dict:
    mech = Mechanism.default()
    config = load_config(ROOT / "docs" / "bone.toml").replace(
        {"environment": {"stiffness": [20e3, 20e3, 0.2, 1.2, 0.05]}, "substeps": substeps})
    pose = operating_point(config.replace({"mode": "coupled"}), mech).pose
    result = simulate(config, mech, still_session(config, pose, -0.002, 2.0))
    loop = result.loops["closed_loop"]
    limited = np.flatnonzero(loop.saturated)
    return {"ratio": loop.rendering["buzz_ratio"], "saturated": float(loop.saturated.mean()),
            "last saturated [s]": float(result.time[limited[-1]]) if limited.size else float("nan")}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--substeps", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--cases", nargs="+", default=["light", "delta", "bone"], choices=["light", "delta", "bone"])
    parser.add_argument("--seeds", type=int, default=0, help="light: also count the events over seeds 0..N-1")
    parser.add_argument("--stiffness", type=float, nargs="+", default=[20e3], help="delta: the wall's [N/m]")
    args = parser.parse_args()
    cases = [("light", light), *((f"delta {k:g} N/m", partial(delta, stiffness=k)) for k in args.stiffness),
             ("bone", bone)]
    for name, case in cases:
        if name.split()[0] not in args.cases:
            continue
        print(f"\n{name}")
        for share in (0.5, 0.0):
            CoupledLoop.friction_position_share = share
            for substeps in args.substeps:
                started = time.process_time()
                row = case(substeps)
                if name == "light" and args.seeds:
                    events = [s for s in range(args.seeds) if light(substeps, s)["true min [mJ]"] < -0.5]
                    row["seeds giving > 0.5 mJ"] = " ".join(map(str, events)) or "none"
                cells = "  ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items())
                cpu = time.process_time() - started
                print(f"  share {share:<4g} substeps {substeps:<3d} {cells}  ({cpu:.0f} s CPU)", flush=True)
    CoupledLoop.friction_position_share = 0.5


if __name__ == "__main__":
    main()
