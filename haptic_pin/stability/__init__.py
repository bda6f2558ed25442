"""Stability of the 1-dof force-controlled haptic loop (paper Sec. 5, Eq. 13-18), no Pinocchio.

* :mod:`.loop` — the loop of Fig. 12 derived by polynomial algebra; ``model="paper"`` reproduces
  Eq. 18, ``model="physical"`` is the device of Eq. 13 held by a hand with a real force sensor.
* :mod:`.routh` — Routh-Hurwitz for any real polynomial.
* :mod:`.margins` — k_max in continuous time, from the Hurwitz conditions as polynomials in k.
* :mod:`.rootlocus` — root loci over a controller gain scale or over k.
* :mod:`.sampled` — ZOH, discrete PID and environment, n-sample delay; k_max(T, delay); the
  virtual wall's exact boundary.
* :mod:`.analysis` — the paper's 1-dof readings at once (``haptic stability``); :mod:`.plots` — the
  figures; :mod:`.output` — the command's files.
* :mod:`.predictive` — the loop that ``haptic simulate`` runs (five dofs, the law with its
  filters, the hand), linearised from the simulator's own step (its names, gathered from
  :mod:`.operating`, :mod:`.linearisation`, :mod:`.prediction`, :mod:`.maps`, :mod:`.describing`,
  :mod:`.nonlinear`); :mod:`.reduced` — its 1-dof reduction; :mod:`.buzz` — where the stable
  region buzzes, by short coupled runs against a force-detection threshold; :mod:`.running` —
  all of it as ``haptic stability --config`` reports it (these import the simulator, and
  Pinocchio, when first used); :mod:`.ksearch` — the first unstable k of them all.

What it says about the paper's claims: the README's table of claims and docs/guide/checks.md.
"""

from .analysis import PAPER_STIFFNESSES, StabilityReport, analyse, stability_map
from .loop import TABLE_1, LoopParameters, characteristic_polynomial, closed_loop, step_input_response
from .margins import KMargin, hurwitz_conditions, k_margin, stable_over_k
from .rootlocus import RootLocus, root_locus
from .routh import RouthResult, hurwitz_cubic, hurwitz_quartic, routh
from .sampled import k_margin_sampled, spectral_radius, step_response_sampled, virtual_wall_k_max

_LAZY = {  # the loop that runs needs the simulator (and Pinocchio): imported when asked for
    "config_stability": "prediction",
    "predict": "prediction",
    "zwidth": "zwidth",
    "stiffness_map": "maps",
    "limiting_factors": "prediction",
    "LinearisationError": "operating",
    "reduced_loop": "reduced",
    "BuzzMap": "buzz",
    "buzz_map": "buzz",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))


__all__ = [
    "PAPER_STIFFNESSES",
    "TABLE_1",
    "KMargin",
    "LoopParameters",
    "RootLocus",
    "RouthResult",
    "StabilityReport",
    "analyse",
    "characteristic_polynomial",
    "closed_loop",
    "hurwitz_conditions",
    "hurwitz_cubic",
    "hurwitz_quartic",
    "k_margin",
    "k_margin_sampled",
    "root_locus",
    "routh",
    "spectral_radius",
    "stability_map",
    "stable_over_k",
    "step_input_response",
    "step_response_sampled",
    "virtual_wall_k_max",
]
