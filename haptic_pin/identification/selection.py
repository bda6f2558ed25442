"""Choosing the pre-processing's hyper-parameters on the estimation data alone.

The filter cut-off, the width of the Coulomb columns' sign and the speed below which a joint's
rows are left out as possibly stuck (``cutoff``, ``sign_velocity``, ``stiction_speed`` of
:func:`~haptic_pin.identification.estimation.preprocess`) change what the fit sees; choosing
them on the validation runs would make the validation error a training error. Here each
combination of candidates is scored by how well the model it fits predicts torques it was not
fitted to, with the same measure as the validation error (per joint, the relative RMS of the
prediction against the filtered commanded torque, sqrt(sum e^2 / sum y^2), over every row), and
the one whose worst joint scores lowest is chosen (the targets are per joint). The held-out
torques are either

- a held-out estimation run (``held_out``): a different trajectory recorded for this purpose
  only, run under the same law; the fit is the whole estimation record's, the score the held-out
  run's. This scores what the validation measures, prediction along a motion not fitted, and is
  what :func:`~haptic_pin.identification.pipeline.identify` does on the simulated device; or
- blocked k-fold cross-validation of the estimation record (Arlot & Celisse 2010), for a log
  with nothing else: the record, filtered whole (the zero-phase filter needs its ends) at each
  cut-off, is cut into ``folds`` contiguous blocks in time; each block is predicted by the weighted
  least squares of :func:`~haptic_pin.identification.estimation.fit` (OLS, then rows weighted by
  each joint's OLS residual std) solved on the samples more than ``guard`` [s] from it (the
  filter spreads a sample over ~1/cutoff: the gap keeps the block's information out of its
  training set). On a periodic excitation a block's motion recurs in the other periods, so the
  score is closer to a training error: it cannot see an artefact that repeats with the motion
  (the stick-slip of a friction-blind tracking law, notebook 06), which a held-out run does. (The
  alternative for a periodic record, blocks of the phase held out in every period at once, left
  the held-out motion outside the training set's and scored mostly the extrapolation: its
  choices jumped with the number of folds.)

Nothing but estimation data enters: the validation runs are made, or cut from a log, apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._threads import single_blas_thread
from ..exceptions import IdentificationError
from .base import BaseParameters
from .estimation import _identifiability, _least_squares, _stack, preprocess
from .experiment import ExperimentData

__all__ = ["CUTOFFS", "SIGN_VELOCITIES", "STICTION_SPEEDS", "CrossValidation", "blocked_folds", "select_preprocessing"]

CUTOFFS = (2.0, 3.0, 4.0, 6.0, 8.0, 12.0)
"""Candidate Butterworth cut-offs [Hz]: 2.5 to 15 times the default excitation's highest
harmonic (0.8 Hz), from barely above the motion to well into the quantisation noise."""

SIGN_VELOCITIES = (1e-3, 3e-3, 1e-2)
"""Candidate widths of the Coulomb columns' sign [rad/s] (at least the model's v_s)."""

STICTION_SPEEDS = (0.0, 1e-2)
"""Candidate ``stiction_speed`` of :func:`preprocess` [rad/s]: every row fitted, or the rows
near a joint slower than 10 v_s of the default device left out."""


@dataclass(frozen=True)
class CrossValidation:
    """What :func:`select_preprocessing` tried and chose."""

    options: dict
    """The chosen pre-processing: ``cutoff`` [Hz], ``sign_velocity`` [rad/s], ``stiction_speed``
    [rad/s] (keywords of :func:`preprocess`)."""
    grid: dict
    """The candidates: the same keys, each a tuple of values (the scores' first three axes)."""
    scores: np.ndarray
    """Held-out relative RMS torque error per candidate and joint [-], shape
    (len(cutoffs), len(sign_velocities), len(stiction_speeds), n_ind)."""
    method: str
    """How the held-out torques were had (a held-out run, or k-fold blocks in time)."""
    samples: int
    """Processed estimation samples fitted (at the chosen cut-off)."""

    @property
    def cutoff(self) -> float:
        return self.options["cutoff"]

    @property
    def sign_velocity(self) -> float:
        return self.options["sign_velocity"]

    @property
    def stiction_speed(self) -> float:
        return self.options["stiction_speed"]

    @property
    def score(self) -> np.ndarray:
        """The chosen candidate's held-out error per joint [-], shape (n_ind,)."""
        return self.scores[tuple(self.grid[k].index(v) for k, v in self.options.items())]

    def to_dict(self, joints) -> dict:
        keys = tuple(self.grid)
        return {
            "method": self.method,
            **{f"{k}{'_hz' if k == 'cutoff' else ''}": v for k, v in self.options.items()},
            "held_out_relative_rms": dict(zip(joints, self.score.tolist())),
            "candidates": [
                {
                    **{f"{k}{'_hz' if k == 'cutoff' else ''}": self.grid[k][i] for k, i in zip(keys, index)},
                    "worst_joint_relative_rms": float(self.scores[index].max()),
                }
                for index in np.ndindex(self.scores.shape[:-1])
            ],
        }


def blocked_folds(time: np.ndarray, folds: int, guard: float):
    """Contiguous held-out blocks in time of a sample sequence and their training sets.

    Args:
        time: sample times [s], shape (M,), increasing.
        folds: number of blocks (>= 2).
        guard: [s]; training samples are those farther than this from every held-out sample.

    Returns:
        list of (test indices, train indices), one per block; the blocks partition range(M).
    """
    if folds < 2:
        raise IdentificationError(f"cross-validation needs at least 2 folds, got {folds}")
    time = np.asarray(time, dtype=float)
    out = []
    for test in np.array_split(np.arange(len(time)), folds):
        lo, hi = time[test[0]] - guard, time[test[-1]] + guard
        out.append((test, np.flatnonzero((time < lo) | (time > hi))))
    return out


def select_preprocessing(
    base: BaseParameters,
    data: ExperimentData,
    mech,
    gain=None,
    friction_velocity: float = 1e-3,
    held_out: ExperimentData | None = None,
    cutoffs=CUTOFFS,
    sign_velocities=SIGN_VELOCITIES,
    stiction_speeds=STICTION_SPEEDS,
    folds: int = 5,
    guard: float = 0.5,
    **preprocess_options,
) -> CrossValidation:
    """The pre-processing whose fit of ``data`` best predicts held-out torques (module
    docstring): those of ``held_out``, or of the blocks of ``data`` in k-fold cross-validation.

    Args:
        base: the base parameters fitted.
        data: the estimation record (never a validation run).
        gain: drive gains [-], shape (n_ind,) (None: 1).
        friction_velocity: the model's v_s [rad/s].
        held_out: a held-out estimation run (another trajectory, same law; never a validation
            run); None: blocked k-fold cross-validation of ``data``.
        cutoffs [Hz], sign_velocities [rad/s], stiction_speeds [rad/s]: the candidates, every
            combination (cut-offs at or above the data's Nyquist frequency are skipped). The
            held-out torques are scored on every row, whatever rows the fit left out.
        folds, guard [s]: of :func:`blocked_folds` (k-fold only).
        preprocess_options: passed on to :func:`preprocess` (decimation, window, trim).

    Raises:
        IdentificationError: the record leaves base parameters undetermined (names them, as
            :func:`~haptic_pin.identification.estimation.fit`); no candidate could be
            evaluated (record too short for the folds).
    """
    n = base.regressor.n_ind
    gain = np.ones(n) if gain is None else np.asarray(gain, dtype=float)
    nyquist = 0.5 * min(data.rate, np.inf if held_out is None else held_out.rate)
    grid = {
        "cutoff": tuple(float(c) for c in cutoffs if c < nyquist),
        "sign_velocity": tuple(float(x) for x in sign_velocities),
        "stiction_speed": tuple(float(x) for x in stiction_speeds),
    }
    if not all(grid.values()):
        raise IdentificationError("no pre-processing candidate (or no cut-off below the data's Nyquist frequency)")
    with single_blas_thread():
        scores, samples = _scores(
            base, data, mech, gain, friction_velocity, held_out, grid, folds, guard, preprocess_options
        )
    best = np.unravel_index(np.argmin(scores.max(axis=-1)), scores.shape[:-1])
    options = {k: grid[k][i] for k, i in zip(grid, best)}
    method = (
        "fit on the estimation run, scored on a held-out estimation run"
        if held_out is not None
        else f"blocked {folds}-fold cross-validation of the estimation record (blocks in time, guard {guard:g} s)"
    )
    return CrossValidation(options, grid, scores, method, samples[options["cutoff"]])


def _scores(base, data, mech, gain, v_s, held_out, grid, folds, guard, options):
    """Held-out relative RMS error per candidate and joint, and the samples per cut-off."""
    n = base.regressor.n_ind
    scores = np.full(tuple(len(v) for v in grid.values()) + (n,), np.inf)
    samples = {}
    for i, cutoff in enumerate(grid["cutoff"]):
        W = W_out = None
        for j, sign in enumerate(grid["sign_velocity"]):
            h = Wh = None
            for k, stiction in enumerate(grid["stiction_speed"]):
                d = preprocess(data, mech, v_s, sign_velocity=sign, cutoff=cutoff, stiction_speed=stiction, **options)
                if W is None:  # q, v, a depend on the cut-off only: one regressor per cut-off
                    W = base.regressor.along(d.q, d.v, d.a)
                Wb, y = _stack(base, d, W.copy()), d.tau * gain
                rows = np.ones(y.shape, dtype=bool) if d.rows is None else d.rows
                if not samples:  # a record that cannot identify the model says so, naming parameters
                    _identifiability(base, Wb[rows])
                samples[cutoff] = len(d.time)
                if held_out is not None:
                    if h is None:
                        h = preprocess(held_out, mech, v_s, sign_velocity=sign, cutoff=cutoff, **options)
                        if W_out is None:
                            W_out = base.regressor.along(h.q, h.v, h.a)
                        Wh = _stack(base, h, W_out.copy())
                    theta = _least_squares(Wb, y, rows=rows)[0]
                    err2 = np.sum((Wh @ theta - h.tau * gain) ** 2, axis=0)
                    ref2 = np.sum((h.tau * gain) ** 2, axis=0)
                else:
                    err2, ref2 = _k_fold(base, Wb, y, rows, d.time, folds, guard)
                scores[i, j, k] = np.sqrt(err2 / np.maximum(ref2, 1e-300))
    return scores, samples


def _k_fold(base, Wb, y, rows, time, folds, guard):
    """Held-out squared errors and squared torques per joint, summed over the blocks (every row
    of a block scored; the training rows those of ``rows``)."""
    n = Wb.shape[1]
    err2, ref2 = np.zeros(n), np.zeros(n)
    for test, train in blocked_folds(time, folds, guard):
        if rows[train].sum() < 2 * base.rank:
            raise IdentificationError(
                f"the estimation record is too short for {folds}-fold cross-validation "
                f"({len(time)} samples, guard {guard:g} s)"
            )
        theta = _least_squares(Wb[train], y[train], rows=rows[train])[0]
        err2 += np.sum((Wb[test] @ theta - y[test]) ** 2, axis=0)
        ref2 += np.sum(y[test] ** 2, axis=0)
    return err2, ref2
