"""The loop that runs over the hand set: k_max for every published hand and the released handle.

A force loop's margin depends on what the sensor sees beyond it (:mod:`haptic_pin.hands`): the
hand's lagged inertial force acts like a damper at the loop's boundary modes, its damping feeds
the sensor directly, and with the handle released only the handle's inertia is left. So a law's
k_max is reported here for the configured hand and for every hand of the grasp's published set
(:func:`haptic_pin.hands.hand_set`: the grips, the spread's corners, the released handle), each
one :func:`~haptic_pin.stability.predictive.predict` at the configured hand's operating pose
(the released handle: relaxed to where it rests), and the worst of them named.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..hands import hand_set
from ..mechanism import Mechanism
from .operating import LinearisationError, released_drift
from .prediction import predict

__all__ = ["HandCaseStability", "HandSetStability", "hand_set_stability"]


@dataclass(frozen=True)
class HandCaseStability:
    """One hand of the set: ``name``, ``kind`` (:class:`~haptic_pin.hands.HandCase`),
    ``k_max_sampled`` [N/m] (None: stable to the top of the range; 0.0: unstable at its bottom, or
    not analysable), ``stable`` at the configured k, ``spectral_radius`` there, ``mode`` (the
    unstable mode just above k_max, or None) and ``error`` (why it could not be analysed: no
    equilibrium, the loop drifts; None)."""

    name: str
    kind: str
    k_max_sampled: float | None
    stable: bool
    spectral_radius: float | None
    mode: dict | None
    error: str | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "k_max_sampled": self.k_max_sampled, "stable": self.stable,
                "spectral_radius": self.spectral_radius, "unstable_mode": self.mode, "error": self.error}


@dataclass(frozen=True)
class HandSetStability:
    """:func:`hand_set_stability`'s result: every case (the configured hand first), the worst
    (lowest k_max; a case that cannot be analysed counts as 0), the grasp, the stiffness range and
    the released handle's integral windup on the sensor's bias
    (:func:`~haptic_pin.stability.predictive.released_drift`)."""

    cases: tuple
    grasp: str
    k_range: tuple
    drift: dict

    @property
    def configured(self) -> HandCaseStability:
        return self.cases[0]

    @property
    def worst(self) -> HandCaseStability:
        return min(self.cases, key=lambda c: (_value(c, self.k_range), c.kind != "released"))

    @property
    def k_max_worst(self) -> float | None:
        """The stiffness [N/m] below which every hand of the set is stable (None: all to the top)."""
        return self.worst.k_max_sampled

    @property
    def stable(self) -> bool:
        """Every hand of the set stable at the configured k."""
        return all(c.stable for c in self.cases)

    def to_dict(self) -> dict:
        drift = {"rows": self.drift["rows"], "rate": np.asarray(self.drift["rate"]).tolist(),
                 "time_to_clamp": [None if not np.isfinite(t) else float(t) for t in self.drift["time_to_clamp"]]}
        return {"grasp": self.grasp, "k_range": list(self.k_range), "cases": [c.to_dict() for c in self.cases],
                "worst": self.worst.name, "k_max_worst": self.k_max_worst, "stable": self.stable,
                "released_drift": drift}


def _value(case: HandCaseStability, k_range) -> float:
    if case.error is not None:
        return 0.0
    return float(k_range[1]) if case.k_max_sampled is None else float(case.k_max_sampled)


def hand_set_stability(config, mech=None, pose=None, k_range=(0.0, 20000.0), progress=None) -> HandSetStability:
    """k_max of the loop that runs for every hand of the config's hand set
    (:func:`haptic_pin.hands.hand_set`), at one operating pose (the configured hand's; the
    released handle relaxes it to where it rests). Each case is one :func:`predict` without the
    equilibrium's refinement at k_max (which moves it by < 0.1 %).

    Args:
        config, mech, pose, k_range: as :func:`~haptic_pin.stability.predictive.predict`.
        progress: optional callable(1) after each case.

    Raises:
        LinearisationError: the configured hand cannot be analysed (the others are recorded).
    """
    mech = mech or Mechanism.default()
    config = config.for_joints(mech.independent_joints)
    cases = hand_set(config, mech.task)
    first = predict(cases[0].apply(config), mech, pose, k_range, refine=False)
    pose = first.operating_point.pose
    out = [_case(cases[0], first)]
    if progress is not None:
        progress(1)
    for case in cases[1:]:
        try:
            out.append(_case(case, predict(case.apply(config), mech, pose, k_range, refine=False)))
        except LinearisationError as exc:
            out.append(HandCaseStability(case.name, case.kind, 0.0, False, None, None, str(exc)))
        if progress is not None:
            progress(1)
    drift = released_drift(config, mech)
    return HandSetStability(tuple(out), config.hand.grasp, tuple(float(k) for k in k_range), drift)


def _case(case, p) -> HandCaseStability:
    return HandCaseStability(case.name, case.kind, p.k_max_sampled, bool(p.stable), float(p.spectral_radius),
                             p.unstable_mode)
