"""Issue 21's buzz numbers, measured (tables; nothing asserted).

python benchmarks/bench_buzz.py

1. Why the buzz is compared as a displacement: the pen-hold source's hand impedance (Israr, Choi &
   Tan 2006, the force threshold's |Z|) beside the simulated hand's |j w m + b + k / (j w)| (the
   default 0.2 kg, 300 N/m, 4 N s/m, and a 0.02 kg one) and a compliant grasp without a mass
   beyond the sensor (Fu & Cavusoglu 2012: k 380-770 N/m, b 0.8-3.6 N s/m): a force read on the
   simulated hand and compared with the source's force threshold is off by their ratio.
2. The stable stiff laws with quantised encoders (issue 21, item 3): the delta's tuned law
   (examples/delta/delta_wall_3000.toml, K_p 1.5, K_i 15 1/s, no inertia feed-forward) at 20, 100
   and 170 kN/m, and the paper device's bone law (docs/bone.toml) at 20 kN/m, each a coupled run
   with every imperfection of its config on, the hand held still ``offset`` beyond the analysed
   contact (the delta: 3 mm into the wall; the paper's: 2 mm into the tissue along the path's
   normal), 2 s (:func:`haptic_pin.stability.predictive.still_session`). Columns: the force on the
   hand F_T along the normal over the last 0.5 s (raw p2p, mean [N]: the issue's measure); the
   force error above 30 Hz p2p [N] and F_T's dominant frequency above 30 Hz; the buzz metric
   (:mod:`haptic_pin.simulation.rendering`: the handle's displacement against the displacement
   threshold, its band, its amplitude [nm]); beside it the force ratio (F_T against the force
   threshold, what the metric was before) and the fraction of the steady window (and of the
   whole run) at the current limit.
3. The hand's mass: the same runs (and the delta at 3 kN/m) with the hand's translation mass
   0.2 kg (the default), 0.1, 0.05 and 0.02 kg, both ratios, and whether the run stayed stable
   (not diverged, no saturation in the steady window); beside, the device's own mass along the
   axis at the pose.
4. Where the buzz comes from: the same runs (and the delta at CHAI3D's 3000 N/m) with the
   encoders exact, with the sensor noise off, and with both: the displacement ratio.
"""

from __future__ import annotations

import os
import time

import numpy as np

from haptic_pin import Mechanism
from haptic_pin.perception import hand_impedance, pen_hold_threshold
from haptic_pin.simulation import load_config, simulate
from haptic_pin.simulation.rendering import buzz_spectrum, perceptibility
from haptic_pin.stability.predictive import operating_point, still_session

ROOT = os.path.join(os.path.dirname(__file__), "..")
MASSES = (0.2, 0.1, 0.05, 0.02)  # [kg] the hand's translation mass: the default down to a light one


def _cases(soft: bool = False):
    delta = Mechanism.from_urdf(None, loops=os.path.join(ROOT, "examples", "delta", "delta.toml"))
    tuned = load_config(os.path.join(ROOT, "examples", "delta", "delta_wall_3000.toml"))
    pose = operating_point(tuned, delta).pose
    for k in ((3e3,) if soft else ()) + (20e3, 100e3, 170e3):
        config = tuned.replace({"environment": {"stiffness": k}})
        yield f"delta, tuned law, {k / 1e3:g} kN/m", delta, config, pose, -0.003, 2  # fz
    paper = Mechanism.default()
    bone = load_config(os.path.join(ROOT, "docs", "bone.toml"))
    config = bone.replace({"environment": {"stiffness": [20e3, 20e3, 0.2, 1.2, 0.05]}})
    pose = operating_point(config.replace({"mode": "coupled"}), paper).pose
    yield "paper device, bone law, 20 kN/m", paper, config, pose, -0.002, 1  # fy


def _with_hand_mass(config, mech, mass: float):
    """The config with the hand's translation rows' mass [kg] set (rotation inertias kept)."""
    masses = np.array(config.for_task(mech.task).hand.mass, dtype=float)
    masses[mech.task.translation] = mass
    return config.replace({"hand": {"mass": masses.tolist()}})


def _force_ratio(loop, result, steady_start: float = 1.0) -> float:
    """F_T against the force threshold (the comparison the metric was), largest over the force rows."""
    frequency, psd = buzz_spectrum(loop.f_user[result.time >= steady_start], result.config.rate)
    threshold = pen_hold_threshold()
    return max(perceptibility(frequency, psd[:, j], threshold, quantity="force")[0] for j in result.task.translation)


def impedance_table() -> None:
    t = pen_hold_threshold()
    f = t.frequency
    print("1. hand impedance |Z| [N s/m]: the source's (at threshold) and the simulated hand's; ratio to the source's")
    print(f"{'f [Hz]':34}" + "".join(f"{x:>9g}" for x in f))
    print(f"{'source (Israr et al. 2006)':34}" + "".join(f"{x:>9.3g}" for x in t.impedance))
    hands = [(f"rigid {m:g} kg, 300 N/m, 4 N s/m", m, 300.0, 4.0) for m in (MASSES[0], MASSES[-1])]
    hands += [(f"compliant grasp k {k:g}, b {b:g}", 0.0, k, b) for k, b in ((380.0, 0.8), (770.0, 3.6))]
    for name, m, k, b in hands:
        z = hand_impedance(f, m, k, b)
        print(f"{name:34}" + "".join(f"{x:>9.3g}" for x in z))
        print(f"{'   / source':34}" + "".join(f"{x:>9.3g}" for x in z / t.impedance))
    print()


def main() -> None:
    impedance_table()
    print("2. issue 21's cases (hand 0.2 kg)")
    header = (f"{'case':34}{'raw p2p':>9}{'mean':>8}{'err>30 p2p':>12}{'F_T Hz':>8}{'x disp.thr':>12}"
              f"{'band Hz':>9}{'disp nm':>9}{'x force.thr':>13}{'sat steady':>12}{'sat run':>9}{'wall s':>8}")
    print(header)
    cases = list(_cases())
    for name, mech, config, pose, offset, axis in cases:
        t0 = time.perf_counter()
        session = still_session(config, pose, offset, 2.0, task=mech.task)
        result = simulate(config, mech, session)
        loop = result.loops["closed_loop"]
        wall = time.perf_counter() - t0
        f = loop.f_user[-500:, axis]
        r = loop.rendering
        a = r["axes"][mech.task.wrench_axes[axis]]
        worst = r["axes"][r["buzz_axis"]]
        print(f"{name:34}{np.ptp(f):>9.3f}{f.mean():>8.3f}{a['hf30_p2p']:>12.3f}{a['buzz_frequency']:>8.0f}"
              f"{r['buzz_ratio']:>12.3g}{worst['buzz_band']:>9.0f}{1e9 * worst['buzz_displacement']:>9.3g}"
              f"{_force_ratio(loop, result):>13.3g}{100 * r['steady_saturated_fraction']:>11.1f}%"
              f"{100 * loop.saturated.mean():>8.1f}%{wall:>8.2f}")
    print(f"threshold: {r['threshold']} (haptic_pin/data/pen_hold_threshold.csv); measure: {r['buzz_measure']}")
    print()
    print("3. the hand's translation mass: displacement ratio, force ratio, stable (not diverged, the steady window "
          "never saturated); M_dev: the device's own mass along the axis [kg] (1 / (M_m^-1)_jj at the pose)")
    print(f"{'case':34}{'M_dev':>7}" + "".join(f"{f'{m:g} kg: x disp':>16}{'x force':>9}{'ok':>4}" for m in MASSES))
    for name, mech, config, pose, offset, axis in _cases(soft=True):
        session = still_session(config, pose, offset, 2.0, task=mech.task)
        q = operating_point(config.replace({"mode": "coupled"}), mech).q_ind
        mass_matrix = mech.with_mass_scale(config.device.mass_scale).task_dynamics(q, np.zeros_like(q))[0]
        cells = [f"{1.0 / np.linalg.inv(mass_matrix)[axis, axis]:>7.3f}"]
        for m in MASSES:
            run = _with_hand_mass(config, mech, m)
            result = simulate(run, mech, session)
            loop = result.loops["closed_loop"]
            r = loop.rendering
            stable = loop.diverged_at is None and r["steady_saturated_fraction"] == 0.0
            cells.append(f"{r['buzz_ratio']:>16.3g}{_force_ratio(loop, result):>9.3g}{'yes' if stable else 'no':>4}")
        print(f"{name:34}" + "".join(cells))
    print()
    variants = (("as configured", {}), ("exact encoders", {"encoder": {"counts_per_rev": 0.0}}),
                ("no sensor noise", {"sensor": {"noise": 0.0}}),
                ("neither", {"encoder": {"counts_per_rev": 0.0}, "sensor": {"noise": 0.0}}))
    print("4. where it comes from: the displacement ratio")
    print(f"{'buzz / displacement threshold':34}" + "".join(f"{name:>17}" for name, _ in variants))
    delta, tuned, pose = cases[0][1], cases[0][2], cases[0][3]
    extra = ("delta, tuned law, 3 kN/m", delta, tuned.replace({"environment": {"stiffness": 3000.0}}), pose, -0.003, 2)
    for name, mech, config, pose, offset, _ in [extra, *cases]:
        session = still_session(config, pose, offset, 2.0, task=mech.task)
        ratios = []
        for _, change in variants:
            per_row = {key: {field: [value] * mech.n_ind if field == "counts_per_rev" else [value] * mech.task.n
                             for field, value in fields.items()} for key, fields in change.items()}
            ratios.append(simulate(config.replace(per_row), mech, session).loops["closed_loop"].rendering["buzz_ratio"])
        print(f"{name:34}" + "".join(f"{x:>17.3g}" for x in ratios))


if __name__ == "__main__":
    main()
