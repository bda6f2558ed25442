"""Tune the force law for a target stiffness: the predictive analysis searches, the simulation ranks.

``tune`` searches the law's gains and filters — K_p, K_i (down to a slow integral, which a
released handle needs), the rotational gain scale, the inertia compensation ("full": the paper's
M_m vdot on the filtered acceleration; "none"), the acceleration and velocity filter cut-offs, and
(``allow_damping``) the virtual tissue damping b — for the loop that runs
(:func:`haptic_pin.stability.predictive.predict`, coupled mode, at the config's operating pose),
keeps the candidates stable with margin (k_max >= ``margin`` x target) with the configured hand
*and with the handle released* (a law that a user letting go of the handle makes unstable renders
nothing: always checked), with ``robust`` at every corner of :func:`robust_corners` (device mass
+-20 % and friction x0 / x2 with the configured hand; every hand of the published hand set,
:func:`haptic_pin.hands.hand_set`), then simulates the best few — a replay and a coupled run of the
default session at the target stiffness — and ranks them (:func:`rank_candidates`): those that run
stable and whose buzz on the hand stays below the force-detection threshold
(:mod:`haptic_pin.perception`; the coupled run's ``buzz_ratio``,
:mod:`haptic_pin.simulation.rendering`) first, then those that buzz perceptibly, then those that
diverge or saturate; by the force error within each group. With ``buzz_limit`` the buzz is a
condition, not only a rank: a law whose coupled run's ratio exceeds it is refused. With ``robust``
the chosen law is run coupled at every hand of the set too and must run stable and unsaturated
there (and, with ``buzz_limit``, within it wherever a hand holds the handle). The search is
staged (coarse over K_p, inertia and rotation scale, then finer around the best), so that a tune
costs tens of seconds to a few minutes, not hours.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field

import numpy as np

from .exceptions import ConfigError, HapticError
from .hands import hand_set
from .mechanism import Mechanism
from .perception import pen_hold_threshold
from .simulation import simulate
from .stability.nonlinear import still_session
from .stability.operating import LinearisationError, operating_point, rest_pose, with_stiffness
from .stability.prediction import limiting_factors, predict, stability_warning
from .taskspace import PAPER_TASK

__all__ = ["TuneResult", "TuningError", "buzz_summary", "describe", "error_summary", "rank_candidates",
           "robust_corners", "tune"]


class TuningError(HapticError, ValueError):
    """No candidate meets the target; ``best_k_max`` [N/m] and ``limits`` (what limits it) say
    how close the search came."""

    def __init__(self, message: str, best_k_max: float | None = None, limits: str = ""):
        super().__init__(message)
        self.best_k_max = best_k_max
        self.limits = limits


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` found: ``config`` (the base config with the tuned law; mode and control
    as the base's), ``candidate`` (its parameters, k_max [N/m], the robust worst case, the force
    errors), ``ranked`` (every simulated candidate, best first, :func:`rank_candidates`) and
    ``evaluated`` (how many analyses ran); ``threshold``: the force-detection threshold the
    ranking used (its name and source)."""

    config: object
    candidate: dict
    ranked: list = field(default_factory=list)
    evaluated: int = 0
    target: float = 0.0
    margin: float = 1.25
    threshold: dict = field(default_factory=dict)


def robust_corners(config, task=None) -> list[tuple[str, dict]]:
    """The tolerance grid of ``robust``: (name, overrides) for device mass x0.8 / x1.2 and
    friction x0 / x2 with the configured hand (4 corners), then every hand of the published hand
    set of the config's grasp on ``task``'s rows (default: the paper's) but the configured one
    (:func:`haptic_pin.hands.hand_set`: the grips, the spread's 8 corners, the released handle)."""
    d = config.device
    out = []
    for mass, friction in itertools.product((0.8, 1.2), (0.0, 2.0)):
        out.append(
            (
                f"mass x{mass:g}, friction x{friction:g}",
                {
                    "device": {
                        "mass_scale": d.mass_scale * mass,
                        "viscous_friction": [friction * x for x in d.viscous_friction],
                        "coulomb_friction": [friction * x for x in d.coulomb_friction],
                    },
                },
            )
        )
    for case in hand_set(config, task or PAPER_TASK, configured=False):
        out.append((case.name, {"hand": case.hand}))
    return out


def _law(config, p: dict):
    changes = {
        "controller": {"kp": p["kp"], "ki": p["ki"], "rotation_scale": p["rotation_scale"], "inertia": p["inertia"]},
        "encoder": {"velocity_cutoff": p["velocity_cutoff"], "acceleration_cutoff": p["acceleration_cutoff"]},
    }
    config = config.replace(changes)
    if p.get("damping") is not None:  # the environment's translational damping (the rotations' kept)
        env = config.environment
        config = dataclasses.replace(config, environment=env.with_gains(env.translational_gains()[0], p["damping"]))
    return config


def tune(
    config,
    target: float,
    margin: float = 1.25,
    robust: bool = False,
    allow_damping: bool = False,
    mech=None,
    pose=None,
    simulate_best: int = 3,
    duration: float = 3.0,
    progress=None,
    buzz_limit: float | None = None,
) -> TuneResult:
    """Tune the law of ``config`` for a wall of ``target`` [N/m] (the environment's translational
    stiffness: the paper's x and y, a wall's).

    Args:
        config: the base :class:`~haptic_pin.simulation.SimulationConfig` (device, instruments,
            hand, delay, rate: kept; the law's gains and filters: searched).
        target: the stiffness to render [N/m].
        margin: the stability margin asked, k_max >= margin x target, with the configured hand and
            with the handle released.
        robust: the margin must hold at every corner of :func:`robust_corners` (device tolerances
            and the published hand set), and the chosen law is run coupled at every hand of the set.
        allow_damping: search the virtual damping b too (the tissue model changes).
        mech, pose: as :func:`~haptic_pin.stability.predictive.predict`.
        simulate_best: how many of the analysed candidates are simulated to rank them.
        duration: length of the ranking sessions [s].
        progress: callable(message: str) for progress lines.
        buzz_limit: None: the buzz on the hand ranks the simulated laws (:func:`rank_candidates`,
            quiet first) but refuses none; a ratio [-] (1: the published force-detection
            threshold, :func:`haptic_pin.perception.pen_hold_threshold`): a law whose coupled
            run's ``buzz_ratio`` exceeds it is refused (and with ``robust``, at any hand of the
            set that holds the handle).

    Returns:
        :class:`TuneResult`.

    Raises:
        ConfigError: target not a finite positive number. TuningError: no candidate reaches
        margin x target, with the hand and released (the message names the best k_max found and
        what limits it), or none renders it in the coupled runs.
    """
    if not (np.isfinite(target) and target > 0):
        raise ConfigError(f"the target stiffness must be a finite number > 0 N/m, got {target}", "target")
    if not (np.isfinite(margin) and margin >= 1):
        raise ConfigError(f"the margin must be >= 1, got {margin}", "margin")
    if buzz_limit is not None and not (np.isfinite(buzz_limit) and buzz_limit > 0):
        raise ConfigError(f"the buzz limit must be a finite ratio > 0, got {buzz_limit}", "buzz_limit")
    say = progress or (lambda message: None)
    mech = mech or Mechanism.from_config(config)
    config = config.for_joints(mech.independent_joints, mech.actuators)  # (the robust corners scale these)
    base = config.replace({"control": "closed"} if config.control == "both" else {})
    base = base.for_joints(mech.independent_joints).for_task(mech.task)  # (a named grip as its numbers)
    coupled = base.replace({"mode": "coupled"})
    point = operating_point(coupled, mech, pose)
    k_need = margin * target
    k_top = max(2.0 * k_need, 2e4)
    search = _Search(coupled, mech, point.pose, target, k_top)

    e = base.encoder
    rotation_scales = (1.0, 0.3, 0.1) if len(mech.task.rotation) else (1.0,)  # (no rotation rows: irrelevant)
    coarse = []
    for kp, inertia, rs in itertools.product((0.3, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0), ("full", "none"), rotation_scales):
        coarse.append(
            {
                "kp": kp,
                "ki": 100.0 * kp if kp > 1 else 200.0,
                "rotation_scale": rs,
                "inertia": inertia,
                "velocity_cutoff": e.velocity_cutoff,
                "acceleration_cutoff": e.acceleration_cutoff,
                "damping": None,
            }
        )
    say(f"coarse search: {len(coarse)} laws")
    scored = sorted(((search.k_max(p), i, p) for i, p in enumerate(coarse)), key=lambda t: (-t[0], t[1]))
    fine = []
    for _, _, p in scored[:4]:
        for ki_scale, vc, ac in itertools.product(
            # (0.1: the integral's phase lag at the hand-on-wall mode limits the delta; 0.01: a
            # released handle's contact, which only its inertia and the damping hold, needs a slow one)
            (0.01, 0.1, 0.5, 1.0, 2.0),
            (e.velocity_cutoff, 2 * e.velocity_cutoff),
            (e.acceleration_cutoff, 3 * e.acceleration_cutoff),
        ):
            if p["inertia"] == "none" and ac != e.acceleration_cutoff:
                continue  # the acceleration estimate is not used
            fine.append({**p, "ki": p["ki"] * ki_scale, "velocity_cutoff": vc, "acceleration_cutoff": ac})
    if allow_damping:  # the virtual damping, with a slower integral, around the best laws
        for _, _, p in scored[:6]:
            for b, ki_scale in itertools.product((1.0, 2.0, 5.0, 10.0), (0.01, 0.1, 1.0)):
                fine.append({**p, "ki": p["ki"] * ki_scale, "damping": b})
    say(f"fine search: {len(fine)} laws around the best")
    candidates = {tuple(sorted(p.items())): p for p in coarse + fine}
    analysed = [(search.k_max(p), p) for p in candidates.values()]
    # the candidates in the order they are simulated: stable with margin (capped at twice what is
    # asked), then the least virtual damping and proportional gain (the least that can buzz)
    passing = sorted(((k, p) for k, p in analysed if k >= k_need),
                     key=lambda t: (-min(t[0], 2 * k_need), t[1]["damping"] or 0.0, t[1]["kp"]))
    wanted = max(1, simulate_best) * (2 if robust else 1)
    say(f"the handle released: the {len(passing)} laws stable with the hand, until {wanted} are with it released")
    released_k = {}
    kept = []
    for k, p in passing:
        kr = search.k_max(p, search.released)
        released_k[id(p)] = kr
        if kr >= k_need:
            kept.append((k, {**p, "released_k_max": None if kr >= search.k_top else kr}))
            if len(kept) >= wanted:
                break
    released_failed = bool(passing) and not kept
    passing = kept
    if robust and passing:
        corners = robust_corners(coupled, mech.task)
        corners = [(name, change) for name, change in corners if name != "released handle (no hand)"]
        say(f"robustness: {len(corners)} corners for the {len(passing)} best")
        kept = []
        for k, p in passing:
            worst, worst_name = min(k, p["released_k_max"] or k_top), "released handle (no hand)"
            if worst >= k:
                worst_name = "nominal"
            for name, change in corners:
                kc = search.k_max(p, coupled.replace(change))
                if kc < worst:
                    worst, worst_name = kc, name
            if worst >= k_need:
                kept.append((k, {**p, "worst_k_max": worst, "worst_case": worst_name}))
        passing = kept
    if not passing:
        best_k, best_p = max(analysed, key=lambda t: t[0])
        rows = limiting_factors(_law(with_stiffness(coupled, target), best_p), mech, point.pose, (0.0, k_top))
        gains = sorted(rows[1:], key=lambda r: -(r["k_max_sampled"] or k_top))[:2]
        limits = "; ".join(f"{r['element']}: {_fmt(r['k_max_sampled'], k_top)}" for r in gains)
        if released_failed:
            best_released = max(released_k.values())
            raise TuningError(
                f"no law reaches {margin:g} x {target:g} N/m with the handle released: {len(released_k)} laws do with "
                f"the hand, but with only the handle's inertia beyond the sensor the best k_max is "
                f"{_fmt(best_released, k_top)}"
                + ("" if allow_damping else " (virtual damping holds a released handle: --allow-damping)")
                + " (a device change: --device-options)",
                best_released,
                "the released handle",
            )
        raise TuningError(
            f"no law reaches {margin:g} x {target:g} N/m{' robustly' if robust else ''}: the best k_max found is "
            f"{_fmt(best_k, k_top)} ({describe(best_p)}); made ideal, {limits}",
            best_k,
            limits,
        )
    # rank the best analysed candidates by the buzz and the force error of a replay and a coupled run
    top = passing[: max(1, simulate_best)]
    say(f"simulating the {len(top)} best: replay and coupled, {duration:g} s at {target:g} N/m")
    ranked = rank_candidates([_rank(search, base, k, p, duration, buzz_limit) for k, p in top])
    if robust:  # the chosen law coupled at every hand of the set
        for row in ranked:
            if not np.isfinite(row["score"]):
                break
            say(f"coupled runs at every hand of the set: {describe(row)}")
            row["hand_set_runs"] = _hand_set_runs(search, base, row, duration, buzz_limit)
            if all(r["accepted"] for r in row["hand_set_runs"]):
                break
            row["score"] = np.inf
            row["refused"] = "a hand of the set: " + next(r["hand"] + r["why"] for r in row["hand_set_runs"]
                                                          if not r["accepted"])
        ranked = rank_candidates(ranked)
    best = ranked[0]
    if not np.isfinite(best["score"]):
        reasons = sorted({r.get("refused", "") for r in ranked} - {""})
        raise TuningError(
            f"every candidate stable by the analysis fails in the coupled runs at {target:g} N/m "
            f"(best analysed k_max {_fmt(top[0][0], k_top)}): " + "; ".join(reasons),
            top[0][0],
        )
    law = {
        key: best[key]
        for key in ("kp", "ki", "rotation_scale", "inertia", "velocity_cutoff", "acceleration_cutoff", "damping")
    }
    tuned = with_stiffness(_law(config, law), target).replace({"mode": "coupled", "control": "closed"})
    threshold = pen_hold_threshold()
    return TuneResult(tuned, best, ranked, search.evaluated, target, margin,
                      {"name": threshold.name, "source": threshold.describe()})


class _Search:
    """The analyses of a tune: k_max of a candidate law [N/m] (k_top for stable to the top, 0 for
    no equilibrium), cached by law and base config."""

    def __init__(self, coupled, mech, pose, target, k_top):
        self.coupled, self.mech, self.pose, self.target, self.k_top = coupled, mech, pose, target, k_top
        self.released = coupled.replace({"hand": {"grip": "released"}})
        self.evaluated = 0
        self._cache = {}

    def k_max(self, p: dict, cfg=None) -> float:
        key = tuple(sorted(p.items())) + ((id(cfg),) if cfg is not None else ())
        if key not in self._cache:
            self.evaluated += 1
            try:
                found = predict(_law(with_stiffness(cfg or self.coupled, self.target), p), self.mech, self.pose,
                                (0.0, self.k_top), refine=False).k_max_sampled
                value = self.k_top if found is None else found
            except LinearisationError:
                value = 0.0  # no equilibrium: the loop drifts or diverges at this law
            self._cache[key] = value
        return self._cache[key]


def _coupled_errors(run_cfg, mech, session=None) -> dict:
    """A coupled run's force-error RMS on the translation rows [N], divergence, saturation and
    the buzz on the hand (:func:`_buzz_of`)."""
    rows = mech.task.translation
    names = [f"{mech.task.wrench_axes[i]}_rms" for i in rows]
    loop = simulate(run_cfg.replace({"mode": "coupled", "control": "closed"}), mech, session).loops["closed_loop"]
    diverged = loop.diverged_at is not None or not np.all(np.isfinite(loop.error))
    rms = np.full(len(rows), np.inf) if diverged else np.sqrt(np.nanmean(loop.error[:, rows] ** 2, axis=0))
    return {
        **{name: float(x) for name, x in zip(names, rms)},
        "diverged": diverged,
        "saturated_fraction": float(np.mean(loop.saturated)),
        **_buzz_of(loop.rendering),
    }


def _buzz_refusal(errors: dict, buzz_limit: float | None) -> str | None:
    """Why a stable coupled run's buzz refuses its law (None: it does not): its ``buzz_ratio``
    above ``buzz_limit``, or unknown (NaN) while a limit is asked."""
    if buzz_limit is None:
        return None
    ratio = errors["buzz_ratio"]
    if not np.isfinite(ratio):
        return "buzz on the hand unknown"
    if ratio > buzz_limit:
        return (f"buzz on the hand {ratio:.3g} x the detection threshold on {errors['buzz_axis']} "
                f"({errors['buzz_band']:.0f} Hz), above {buzz_limit:g}")
    return None


def _rank(search, base, k, p, duration, buzz_limit) -> dict:
    """One candidate's replay and coupled errors, its buzz and its score [N] (the force errors;
    inf: refused, with ``refused`` saying why)."""
    mech = search.mech
    run = with_stiffness(_law(base, p), search.target).replace({"session": {"duration": duration}})
    names = [f"{mech.task.wrench_axes[i]}_rms" for i in mech.task.translation]
    errors = {}
    replay_warning = stability_warning(run.replace({"mode": "replay", "control": "closed"}), mech)
    if replay_warning:  # (K_p > 1: the imposed motion's loop cannot hold it)
        errors["replay"] = {**dict.fromkeys(names, np.inf), "diverged": True, "saturated_fraction": 0.0,
                            "why": replay_warning}
    else:
        loop = simulate(run.replace({"mode": "replay", "control": "closed"}), mech).loops["closed_loop"]
        diverged = loop.diverged_at is not None or not np.all(np.isfinite(loop.error))
        rms = (np.full(len(names), np.inf) if diverged
               else np.sqrt(np.nanmean(loop.error[:, mech.task.translation] ** 2, axis=0)))
        errors["replay"] = {**{n: float(x) for n, x in zip(names, rms)}, "diverged": diverged,
                            "saturated_fraction": float(np.mean(loop.saturated)), **_buzz_of(loop.rendering)}
    errors["coupled"] = c = _coupled_errors(run, mech)
    score = sum(c[name] for name in names)
    score += 1.0 if errors["replay"]["diverged"] else sum(errors["replay"][name] for name in names)
    # (a law the imposed-motion test cannot run ranks after those it can)
    row = {**p, "k_max_sampled": None if k >= search.k_top else k, "errors": errors, "score": score,
           "buzz_ratio": c["buzz_ratio"]}
    refusal = _buzz_refusal(c, buzz_limit)
    if c["diverged"] or c["saturated_fraction"] > 0.01:
        row["score"], row["refused"] = np.inf, "the coupled run limit-cycles or saturates"
    elif refusal:
        row["score"], row["refused"] = np.inf, refusal
    return row


def _hand_set_runs(search, base, row, duration, buzz_limit) -> list[dict]:
    """The candidate coupled at every hand of the set (the released handle left where it rests),
    every imperfection on: [{"hand", "accepted", "why", errors...}]; accepted: not diverged,
    saturated at most 1 % of the time, and -- with a hand, which would feel it -- within
    ``buzz_limit`` (when given)."""
    mech = search.mech
    law = {key: row[key] for key in ("kp", "ki", "rotation_scale", "inertia", "velocity_cutoff",
                                     "acceleration_cutoff", "damping")}
    run = with_stiffness(_law(base, law), search.target).replace({"session": {"duration": duration}})
    out = []
    for case in hand_set(run, mech.task, configured=False):
        cfg = case.apply(run)
        session = None
        if case.kind == "released":  # no hand to follow the session: the handle left where it rests
            rest = rest_pose(cfg, mech.task, search.pose)
            session = still_session(cfg, rest, 0.0, duration, task=mech.task)
        errors = _coupled_errors(cfg, mech, session)
        why = ""
        if errors["diverged"] or errors["saturated_fraction"] > 0.01:
            why = ": the coupled run limit-cycles or saturates"
        elif case.kind != "released":  # (released, no hand feels a buzz: stable and unsaturated is what counts)
            refusal = _buzz_refusal(errors, buzz_limit)
            why = f": {refusal}" if refusal else ""
        out.append({"hand": case.name, "accepted": not why, "why": why, **errors})
    return out


def _buzz_of(rendering: dict) -> dict:
    """The buzz entries of a run's errors: the largest ratio to the detection threshold over the
    force axes [-] (NaN: diverged), the axis and the frequency of its loudest band [Hz]."""
    axis = rendering.get("buzz_axis")
    band = rendering["axes"][axis]["buzz_band"] if axis is not None else float("nan")
    return {"buzz_ratio": float(rendering.get("buzz_ratio", float("nan"))), "buzz_axis": axis, "buzz_band": band}


def rank_candidates(rows: list[dict], limit: float = 1.0) -> list[dict]:
    """Simulated candidates, best first: stable (a finite ``score``) and quiet (``buzz_ratio`` <=
    ``limit``: the buzz on the hand below the force-detection threshold), then stable but
    buzzing perceptibly (or of unknown buzz), then unstable (an infinite score: diverged or
    saturating); by ``score`` (the force error [N]) within each group, ties kept in order.

    Args:
        rows: dicts with ``score`` [N] (inf: unstable) and ``buzz_ratio`` [-] (NaN or missing:
            unknown).
        limit: the ratio to the threshold above which a buzz counts as felt.

    Returns:
        a new list of the same dicts.
    """

    def group(row) -> int:
        if not np.isfinite(row["score"]):
            return 2
        ratio = row.get("buzz_ratio")
        return 0 if ratio is not None and np.isfinite(ratio) and ratio <= limit else 1

    return sorted(rows, key=lambda row: (group(row), row["score"]))


def buzz_summary(ranked_row: dict) -> str:
    """One line of a ranked candidate's buzz in the coupled run, against the detection threshold."""
    e = ranked_row["errors"]["coupled"]
    ratio = e.get("buzz_ratio", float("nan"))
    if not np.isfinite(ratio):
        return "buzz on the hand: unknown (the coupled run diverged)"
    felt = "felt" if ratio > 1 else "below it"
    return (f"buzz on the hand (coupled run): {ratio:.3g} x the detection threshold on {e['buzz_axis']} "
            f"(its loudest one-third-octave band, {e['buzz_band']:.0f} Hz; {felt})")


def _fmt(k, top):
    return f"above {top:g} N/m" if k is None or k >= top else f"{k:.4g} N/m"


def describe(p: dict) -> str:
    """One line of a candidate's law parameters."""
    text = (
        f"K_p = {p['kp']:g}, K_i = {p['ki']:g} 1/s, rotation x{p['rotation_scale']:g}, inertia {p['inertia']}, "
        f"filters {p['velocity_cutoff']:g}/{p['acceleration_cutoff']:g} Hz"
    )
    if p.get("damping") is not None:
        text += f", b = {p['damping']:g} N s/m"
    return text


def error_summary(ranked_row: dict) -> str:
    """One line of a ranked candidate's force errors [N]."""
    e = ranked_row["errors"]
    parts = []
    for mode in ("replay", "coupled"):
        if e[mode].get("why"):
            parts.append(f"{mode}: unstable (K_p > 1 with the motion imposed)")
        elif e[mode]["diverged"]:
            parts.append(f"{mode}: diverges")
        else:
            rms = [f"{key[:-4]} {value:.4f} N" for key, value in e[mode].items() if key.endswith("_rms")]
            parts.append(f"{mode}: RMS " + ", ".join(rms))
    return "; ".join(parts)
