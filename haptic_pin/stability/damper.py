"""Which modes the passivity layer's damper can hold, and along which velocity filter.

The layer (:mod:`haptic_pin.passivity`) adds a damping wrench -alpha v_f to the law's
reference, v_f the port velocity through a first-order low-pass. While it acts with a steady
alpha it is a virtual damper of the reference, exactly as the environment's own damping
B_r v (Eq. 8), whose velocity is the encoders' filtered difference: the linearised loop that runs
(:func:`~haptic_pin.stability.predictive.linearise`) already carries its derivative, A(k, b) =
A_0 + k A_k + b A_b. So for each candidate cut-off f_c (the encoders' velocity filter set to
it) first-order eigenvalue perturbation gives, for every unstable mode z (|z| >= 1),

    d|z|/db = Re(conj(z) (w^H A_b v) / (w^H v)) / |z|        (v, w: right and left eigenvectors)

and the damping that would bring it to the unit circle, b_hold = (|z| - 1) / (-d|z|/db) (a
linear extrapolation; infinite when the damper feeds the mode, d|z|/db >= 0). The layer can hold
the mode when b_hold is within its damping limit. :func:`choose_velocity_cutoff` picks the
cut-off that holds the modes it can with little damping (the lowest within :data:`SLACK` of
the least), and names those it cannot.

What it finds on the paper's device with the bone law (``docs/bone.toml``): the modes that the
delay or a light grip make unstable (16-17 Hz) are held by 1.2-2.8 N s/m along any filter from
30 Hz up (8-9 N s/m at 10 Hz); the force loop's own delay modes (155 Hz with two periods of
delay and K_p = 3, 234 Hz with one) need 116-720 N s/m (the layer's limit is 45), and along a
filter from 200 Hz up the damping feeds them: a velocity damper on the reference does not hold
them (docs/guide/passivity.md has the numbers and the command).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..passivity import default_damping_limit
from .linearisation import linearise

__all__ = ["CUTOFFS", "SLACK", "DamperMode", "choose_velocity_cutoff", "damper_modes"]

CUTOFFS = (10.0, 20.0, 30.0, 50.0, 100.0, 200.0, float("inf"))
"""Candidate cut-offs of the damper's velocity low-pass [Hz] (inf: the raw difference)."""
SLACK = 1.5
"""The chosen cut-off is the lowest whose damping to hold the modes is at most this times the
least over the candidates: the raw difference often needs the least, but it carries a count
per period of quantisation noise into the damping."""


@dataclass(frozen=True)
class DamperMode:
    """One unstable mode of the loop against a damper along a velocity filtered at ``cutoff``.

    cutoff [Hz]; abs_z; frequency [Hz]; sensitivity d|z|/db [1/(N s/m)]; hold: the damping that
    brings it to |z| = 1 [N s/m] (inf: the damper feeds the mode or leaves it)."""

    cutoff: float
    abs_z: float
    frequency: float
    sensitivity: float
    hold: float

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in dataclasses.asdict(self).items()}


def damper_modes(config, mech=None, cutoffs=CUTOFFS, pose=None) -> list[DamperMode]:
    """The unstable modes at the configured stiffness and damping, per candidate cut-off.

    Args:
        config: a coupled :class:`~haptic_pin.simulation.SimulationConfig` (its passivity layer
            is left out: the damper is what is being analysed).
        mech: the device (default: the paper's). cutoffs: candidate cut-offs [Hz].
        pose: the operating point (default: the analysis's, see ``predict``).

    Returns:
        one :class:`DamperMode` per (cut-off, unstable mode), modes in decreasing |z|; none for
        a cut-off at which the loop is stable.

    Raises:
        LinearisationError, ConfigError: as :func:`~haptic_pin.stability.predictive.linearise`.
    """
    out = []
    base = config.replace({"passivity": {"mode": "off"}})
    for cutoff in cutoffs:
        lin, _ = linearise(base.replace({"encoder": {"velocity_cutoff": float(cutoff)}}), mech, pose)
        z, right = np.linalg.eig(lin.matrix(lin.k0, lin.b0))
        left = np.linalg.inv(right)  # rows: left eigenvectors, normalised so that w^H v = 1
        for i in np.argsort(-np.abs(z)):
            if abs(z[i]) < 1.0:
                break
            if z[i].imag < 0:  # (one of each complex pair)
                continue
            dz = left[i] @ lin.Ab @ right[:, i]
            sensitivity = float(np.real(np.conj(z[i]) * dz) / abs(z[i]))
            hold = (abs(z[i]) - 1.0) / -sensitivity if sensitivity < 0 else float("inf")
            frequency = abs(np.angle(z[i])) / (2.0 * np.pi * lin.period)
            out.append(DamperMode(float(cutoff), float(abs(z[i])), float(frequency), sensitivity, float(hold)))
    return out


def choose_velocity_cutoff(config, mech=None, limit: float | None = None, cutoffs=CUTOFFS, pose=None):
    """The damper's velocity cut-off for the configured loop [Hz], chosen from its unstable modes.

    Of the unstable modes, those some candidate filter lets a damper within ``limit`` hold are
    the damper's to hold; the cut-off chosen is the lowest that holds all of them with at most
    :data:`SLACK` times the least damping (the lower, the less quantisation noise in the
    damping). The others -- a mode the port's damping does not reach (a rotation outside the
    port), or the force loop's own delay modes, which a damper on its reference feeds or hardly
    moves -- are returned as not held. The candidate filter replaces the encoders' velocity
    filter in the analysed law (where the environment's own damping acts too): an approximation
    of a damper with a filter of its own, stated.

    Args:
        config, mech, cutoffs, pose: as :func:`damper_modes`.
        limit: the layer's damping limit on the port [N s/m] (default: its default limit on x).

    Returns:
        (cutoff [Hz] or None, held, not_held): cutoff None when no mode can be held (or the loop
        has none unstable); ``held`` the :class:`DamperMode` rows at the chosen cut-off of the
        modes it holds, ``not_held`` the rows (at the chosen cut-off, or the lowest candidate
        when none is chosen) of those no filter lets it hold.
    """
    modes = damper_modes(config, mech, cutoffs, pose)
    if limit is None:
        limit = float(default_damping_limit(*(() if mech is None else (mech.task,)))[0])
    cutoffs = [float(c) for c in cutoffs]

    holdable_frequencies = [m.frequency for m in modes if m.hold <= limit]

    def holdable(m):  # the same mode across cut-offs: within 2 Hz (it moves a little with f_c)
        return any(abs(m.frequency - f) < 2.0 for f in holdable_frequencies)

    worst = {c: max([m.hold for m in modes if m.cutoff == c and holdable(m)], default=0.0) for c in cutoffs}
    chosen = None
    if holdable_frequencies:
        best = min(worst.values())
        chosen = min(c for c in cutoffs if worst[c] <= SLACK * best + 1e-12)
    at = chosen if chosen is not None else cutoffs[0]
    held = [m for m in modes if m.cutoff == at and holdable(m)]
    not_held = [m for m in modes if m.cutoff == at and not holdable(m)]
    return chosen, held, not_held
