"""Rendered quality beside the RMS error: what the hand feels above its voluntary band.

A stable loop can still buzz: quantised encoders, sensor noise and limit cycles at the current
limit shake the handle at hundreds of hertz, which the force-error RMS mixes with the slow
tracking error and a linear stability margin does not show. Per task axis, over the steady window
(t >= ``steady_start``, as :mod:`.metrics`), after a zero-phase fourth-order Butterworth
high-pass of the whole run (:func:`scipy.signal.sosfiltfilt`: no phase shift, no start-up
transient inside the window; the last three periods of the cut-off, where the filter's edge
transient is, left out):

- ``hf30_rms``, ``hf30_p2p``: RMS and peak-to-peak of the force error e = F_T - F_des above
  30 Hz [N, N m] (above the hand's voluntary force control, which reaches about 7 Hz and at most
  20-30 Hz: Tan, Srinivasan, Eberman & Cheng 1994, ASME DSC-Vol. 55-1, Sec. 2, citing Brooks 1990;
  as quoted in the ledger named in ``haptic_pin/data/pen_hold_threshold.csv``);
- ``hf100_rms``, ``hf100_p2p``: the same above 100 Hz;
- ``buzz_frequency`` [Hz]: the peak of the Welch power spectral density of the force on the hand
  F_T above 30 Hz; ``buzz_amplitude`` [N, N m]: the peak amplitude of a sinusoid with F_T's power
  in the one-third-octave band centred there (the force, reported beside the displacement measure);
- ``buzz_ratio`` [-] (translation rows only; None on rotation rows): how far the **handle's
  vibratory displacement** above 30 Hz is above the source's displacement detection threshold
  (:meth:`haptic_pin.perception.DetectionThreshold.displacement_at`: what Israr, Choi & Tan 2006
  measured, the held stylus's displacement), the largest over one-third-octave bands slid along
  the spectrum of sqrt(sum over the band of 2 PSD df / x_threshold(f)^2): a sinusoidal motion of
  amplitude X at f gives X / x_threshold(f) (times the 30 Hz high-pass's gain, 1 / (1 + (30 /
  f)^8): >= 0.98 above 50 Hz), broadband motion its band power weighted by the threshold;
  > 1: perceptible. ``buzz_band`` [Hz]: the centre of that band; ``buzz_displacement`` [m]: the
  peak amplitude of a sinusoid with the displacement's power in it. The displacement is the tool
  point's task coordinate on that row (the handle: where the simulated hand holds it), high-passed
  at 30 Hz (the voluntary motion out) before its spectrum is taken.

Why displacement and not force: the source's force threshold is its displacement threshold times
the impedance of the hand it measured (about 1 N s/m at 160-320 Hz); the simulated hand is a
mass beyond the sensor (0.2 kg by default: |j w m| ~ 200 N s/m at 160 Hz), so F_T at buzz
frequencies is mostly that mass's inertia and a force ratio overstates the buzz by the ratio of
the impedances (:func:`haptic_pin.perception.hand_impedance`). The displacement still depends on
how the hand loads the handle (the configured :class:`~haptic_pin.config.HandConfig`, recorded in
the result's ``hand``): an assumption of every ratio, measured in ``benchmarks/bench_buzz.py``.
Rotation rows: the source has no angular threshold (an angle times a grip radius is not its
condition), so they carry no ratio. Without the handle's motion (a replay: the hand imposes the
recorded motion, the handle cannot vibrate), the ratio is NaN: unknown, not quiet.

Per loop: ``buzz_ratio`` (the largest over the translation rows) and ``buzz_axis``,
``steady_saturated_fraction`` (the fraction of the steady window at the current limit),
``threshold`` (the source), ``buzz_measure`` (what the ratio compares, one line) and ``hand`` (the
translation rows' mass [kg], stiffness [N/m], damping [N s/m] of the hand that loads the handle;
None when not given). A diverged run (NaN samples) gives NaN (None in JSON) everywhere.
"""

from __future__ import annotations

import numpy as np

from ..perception import pen_hold_threshold
from ..taskspace import PAPER_TASK
from .metrics import steady_window_start

__all__ = [
    "BUZZ_MEASURE",
    "CUTOFFS",
    "RENDERING_METRICS",
    "VOLUNTARY_BAND",
    "band_content",
    "buzz_spectrum",
    "dominant_frequency",
    "high_passed_window",
    "perceptibility",
    "rendering_metrics",
    "third_octave_amplitude",
]

VOLUNTARY_BAND = 30.0
"""[Hz] The top of the hand's voluntary force-control band (see the module docstring)."""
CUTOFFS = (30.0, 100.0)
"""[Hz] The high-pass cut-offs of the ``hf30_*`` and ``hf100_*`` metrics."""
RENDERING_METRICS = (
    "hf30_rms",
    "hf30_p2p",
    "hf100_rms",
    "hf100_p2p",
    "buzz_frequency",
    "buzz_amplitude",
    "buzz_ratio",
    "buzz_band",
    "buzz_displacement",
)
"""The per-axis metrics of :func:`rendering_metrics`, in order."""
_ORDER = 4
_GUARD = 3.0  # [periods of the cut-off] left out at each end of the record (the zero-phase filter's
# edge transient: a 211 Hz sine's error there falls from ~100 % of its amplitude at the last sample
# to 3e-4 at 3 periods of a 30 Hz cut-off, measured)
_THIRD = 2.0 ** (1.0 / 6.0)  # a one-third-octave band spans centre / _THIRD .. centre * _THIRD
BUZZ_MEASURE = ("the handle's displacement above 30 Hz (the tool point on the translation rows, its loudest "
                "one-third-octave band) over the pen-hold displacement threshold, with the configured hand "
                "loading the handle")
"""One line: what ``buzz_ratio`` compares (the result's ``buzz_measure``)."""


def _high_pass(x: np.ndarray, rate: float, cutoff: float) -> np.ndarray:
    from scipy import signal

    sos = signal.butter(_ORDER, cutoff, "highpass", fs=rate, output="sos")
    return signal.sosfiltfilt(sos, x, axis=0)


def band_content(x: np.ndarray, rate: float, cutoff: float, window=None):
    """RMS and peak-to-peak of ``x`` above ``cutoff`` [Hz] (zero-phase fourth-order Butterworth
    high-pass of the whole of ``x``), over the samples ``window`` (a bool mask or slice; default
    all) less three periods of the cut-off at each end of the record (where the filter's edge
    transient is).

    Args:
        x: samples at ``rate`` [Hz], shape (N,) or (N, m) (each column).

    Returns:
        (rms, p2p) in x's unit: floats, or arrays shape (m,) for columns; NaN for a column with
        non-finite samples, or when x is too short to filter.
    """
    x = np.asarray(x, dtype=float)
    high, finite = high_passed_window(x, rate, cutoff, window)
    rms, p2p = np.full(finite.shape, np.nan), np.full(finite.shape, np.nan)
    if high is not None:
        rms[finite], p2p[finite] = np.sqrt(np.mean(high**2, axis=0)), np.ptp(high, axis=0)
    if x.ndim == 1:
        return float(rms[0]), float(p2p[0])
    return rms, p2p


def high_passed_window(x: np.ndarray, rate: float, cutoff: float, window=None):
    """``x`` above ``cutoff`` [Hz] over ``window``, as :func:`band_content` reads it: the finite
    columns of x (shape (N,) or (N, m), at ``rate`` [Hz]) zero-phase high-passed whole, then the
    samples of ``window`` (a bool mask or slice; default all) less three periods of the cut-off
    at each end of the record.

    Returns:
        (high shape (n_kept, m_finite) or None when nothing is left or x is too short to filter,
        finite: bool shape (m,), the columns filtered).
    """
    columns = np.asarray(x, dtype=float).reshape(len(x), -1)
    keep = np.zeros(len(columns), dtype=bool)
    keep[slice(None) if window is None else window] = True
    guard = int(np.ceil(_GUARD * rate / cutoff))  # the filter's edge transients: left out
    keep[:guard] = keep[len(columns) - guard:] = False
    finite = np.all(np.isfinite(columns), axis=0)
    if not (keep.any() and finite.any() and len(columns) > 3 * (2 * _ORDER + 1) and cutoff < rate / 2):
        return None, finite
    return _high_pass(columns[:, finite], rate, cutoff)[keep], finite


def buzz_spectrum(x: np.ndarray, rate: float, resolution: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch power spectral density of ``x`` (shape (N,) or (N, m): each column, at
    ``rate`` [Hz]): its linear trend removed, Hann segments of about 1 / ``resolution`` [s] (the
    whole of x if shorter), half overlapping, each segment's mean removed.

    Returns:
        (frequency [Hz] shape (M,), psd [x's unit^2 / Hz] shape (M,) or (M, m)).
    """
    from scipy import signal

    x = signal.detrend(np.asarray(x, dtype=float), axis=0, type="linear")
    n = int(min(len(x), max(16, 2 ** int(np.ceil(np.log2(max(rate / resolution, 1.0)))))))
    return signal.welch(x, fs=rate, window="hann", nperseg=n, detrend="constant", scaling="density", axis=0)


def dominant_frequency(frequency: np.ndarray, psd: np.ndarray, f_min: float = VOLUNTARY_BAND) -> float:
    """The frequency [Hz] of the spectrum's peak at or above ``f_min`` (NaN if there is none)."""
    above = frequency >= f_min
    if len(frequency) < 2 or not above.any() or not np.all(np.isfinite(psd[above])):
        return float("nan")
    return float(frequency[above][np.argmax(psd[above])])


def _band_sums(frequency, weighted, centres):
    """Sum of ``weighted`` (per bin) over the one-third-octave band of each centre, shape (len(centres),)."""
    edges = np.concatenate(([0.0], np.cumsum(weighted)))
    lo = np.searchsorted(frequency, centres / _THIRD, side="left")
    hi = np.searchsorted(frequency, centres * _THIRD, side="right")
    return edges[hi] - edges[lo]


def third_octave_amplitude(frequency: np.ndarray, psd: np.ndarray, centre: float) -> float:
    """Peak amplitude of the sinusoid with the power of the one-third-octave band centred at
    ``centre`` [Hz]: sqrt(2 x the band's power)."""
    if len(frequency) < 2 or not np.isfinite(centre):
        return float("nan")
    df = frequency[1] - frequency[0]
    power = _band_sums(frequency, psd * df, np.array([centre]))[0]
    return float(np.sqrt(2.0 * power))


def perceptibility(frequency: np.ndarray, psd: np.ndarray, threshold, f_min: float = VOLUNTARY_BAND,
                   quantity: str = "displacement"):
    """How far a spectrum is above a detection threshold (the module docstring's ``buzz_ratio``):
    the largest over one-third-octave bands centred at each bin >= ``f_min`` of sqrt(sum over the
    band of 2 psd df / threshold(f)^2).

    Args:
        frequency, psd: a one-sided PSD [Hz], [m^2/Hz] (or [N^2/Hz] for a force), shape (M,)
            (:func:`buzz_spectrum`).
        threshold: a :class:`~haptic_pin.perception.DetectionThreshold`.
        quantity: "displacement" (the handle's motion against the source's displacement
            threshold: the buzz metric) or "force" (a force against the source's force threshold,
            valid only for a hand of the source's impedance: a comparison, not the metric).

    Returns:
        (ratio [-], band centre [Hz]); (NaN, NaN) without bins above ``f_min``.
    """
    if quantity not in ("displacement", "force"):
        raise ValueError(f"perceptibility: quantity must be 'displacement' or 'force', got {quantity!r}")
    centres = frequency[frequency >= f_min]
    if len(frequency) < 2 or centres.size == 0 or not np.all(np.isfinite(psd)):
        return float("nan"), float("nan")
    df = frequency[1] - frequency[0]
    level = threshold.displacement_at(frequency) if quantity == "displacement" else threshold.at(frequency)
    weighted = 2.0 * psd * df / level**2
    ratio = np.sqrt(_band_sums(frequency, weighted, centres))
    best = int(np.argmax(ratio))
    return float(ratio[best]), float(centres[best])


_DISPLACEMENT_METRICS = ("buzz_ratio", "buzz_band", "buzz_displacement")  # translation rows only


def _nan_axis(translation_row: bool) -> dict:
    out = dict.fromkeys(RENDERING_METRICS, float("nan"))
    if not translation_row:
        out |= dict.fromkeys(_DISPLACEMENT_METRICS)
    return out


def _displacement_buzz(position, n_t: int, rate: float, steady, threshold) -> list[tuple[float, float, float]]:
    """Per translation column of ``position`` [m] (N, n_t): (ratio, band [Hz], amplitude [m]) of
    its content above the voluntary band over the steady window (the module docstring); NaN for
    a column with non-finite samples or without the handle's motion (``position`` None)."""
    out = [(float("nan"),) * 3] * n_t
    if position is None:
        return out
    high, finite = high_passed_window(position, rate, VOLUNTARY_BAND, steady)
    if high is None:
        return out
    frequency, psd = buzz_spectrum(high, rate)
    for i, column in enumerate(np.flatnonzero(finite)):
        ratio, band = perceptibility(frequency, psd[:, i], threshold)
        out[column] = (ratio, band, third_octave_amplitude(frequency, psd[:, i], band))
    return out


def _hand_record(hand, task) -> dict | None:
    """The translation rows of the hand that loads the handle (per-row arrays of a
    :class:`~haptic_pin.config.HandConfig` or :class:`~.hand.Hand`), as lists; None."""
    if hand is None:
        return None
    rows = task.translation
    return {name: np.asarray(getattr(hand, name), dtype=float)[rows].tolist()
            for name in ("mass", "stiffness", "damping")}


def rendering_metrics(time, error, force, saturated, steady_start: float | None = None, task=None,
                      threshold=None, position=None, hand=None) -> dict:
    """The rendered-quality metrics of one law's run (definitions in the module docstring).

    Args:
        time: [s], shape (N,), uniformly sampled.
        error: F_T - F_des [N, N m], shape (N, n_task).
        force: F_T, the wrench on the hand [N, N m], shape (N, n_task).
        saturated: whether a drive was at its current limit, bool shape (N,).
        steady_start: start of the steady window [s] (None: :func:`~.metrics.steady_window_start`).
        task: the device's :class:`~haptic_pin.taskspace.TaskSpace` (default: the paper's).
        threshold: a :class:`~haptic_pin.perception.DetectionThreshold` (default: the pen hold's).
        position: the handle's motion: the tool point's task coordinates on the translation
            rows [m], shape (N, n_t), columns in ``task.translation`` order (world x, y for the
            paper's device); None (a replay, where the hand imposes the motion): the ratios are NaN.
        hand: the hand loading the handle (a :class:`~haptic_pin.config.HandConfig` or
            :class:`~.hand.Hand` with per-task-row arrays), recorded in the result; None.

    Returns:
        {"axes": {axis: {metric: value}}, "buzz_ratio", "buzz_axis", "steady_saturated_fraction",
        "threshold", "buzz_measure", "hand", "voluntary_band"}.
    """
    task = task or PAPER_TASK
    threshold = threshold or pen_hold_threshold()
    time = np.asarray(time, dtype=float)
    error, force = np.asarray(error, dtype=float), np.asarray(force, dtype=float)
    rate = 1.0 / float(time[1] - time[0])
    steady = time >= steady_window_start(time, steady_start)
    translation_rows = {int(j): i for i, j in enumerate(task.translation)}  # task row -> position column
    finite = np.all(np.isfinite(error), axis=0) & np.all(np.isfinite(force), axis=0)  # per axis
    columns = {}
    for cutoff in CUTOFFS:
        columns[f"hf{cutoff:g}_rms"], columns[f"hf{cutoff:g}_p2p"] = band_content(error, rate, cutoff, steady)
    frequency, psd = buzz_spectrum(np.nan_to_num(force[steady]), rate)  # (NaN columns: not read)
    if position is not None:
        position = np.asarray(position, dtype=float).reshape(len(time), len(translation_rows))
    moved = _displacement_buzz(position, len(translation_rows), rate, steady, threshold)
    axes = {}
    for j, axis in enumerate(task.wrench_axes):
        if not finite[j]:
            axes[axis] = _nan_axis(j in translation_rows)
            continue
        row = {name: float(values[j]) for name, values in columns.items()}
        row["buzz_frequency"] = dominant_frequency(frequency, psd[:, j])
        row["buzz_amplitude"] = third_octave_amplitude(frequency, psd[:, j], row["buzz_frequency"])
        if j in translation_rows:
            row |= dict(zip(_DISPLACEMENT_METRICS, moved[translation_rows[j]]))
        else:
            row |= dict.fromkeys(_DISPLACEMENT_METRICS)
        axes[axis] = row
    ratios = {a: axes[a]["buzz_ratio"] for a in task.wrench_axes if axes[a]["buzz_ratio"] is not None}
    finite = {a: r for a, r in ratios.items() if np.isfinite(r)}
    worst = max(finite, key=finite.get) if finite and len(finite) == len(ratios) else None
    sat = np.asarray(saturated, dtype=bool)[steady]
    return {
        "axes": axes,
        "buzz_ratio": finite[worst] if worst is not None else float("nan"),
        "buzz_axis": worst,
        "steady_saturated_fraction": float(np.mean(sat)) if sat.size else float("nan"),
        "threshold": threshold.name,
        "buzz_measure": BUZZ_MEASURE,
        "hand": _hand_record(hand, task),
        "voluntary_band": VOLUNTARY_BAND,
    }
