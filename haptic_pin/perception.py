"""What the hand can feel: a published vibrotactile detection threshold over frequency.

:func:`pen_hold_threshold` is the threshold of the hand holding a stylus in a pen-hold posture
(Israr, Choi & Tan 2006, IROS; the data and how they were read: ``haptic_pin/data/
pen_hold_threshold.csv``, whose comments are the source of every number). The source measured a
**displacement** threshold of the held stylus (:meth:`DetectionThreshold.displacement_at`) and the
hand's mechanical impedance at the same threshold levels; its force threshold is their product,
F = |Z| 2 pi f x (:func:`force_from_displacement`, :meth:`DetectionThreshold.at`), valid only for
a hand of the measured impedance (about 1 N s/m at 160-320 Hz).

The displacement is what the simulator's buzz metric compares (:mod:`haptic_pin.simulation.
rendering`): a force ratio read on a simulated hand of another impedance is off by the ratio of
the two impedances (:func:`hand_impedance`; a 0.2 kg rigid hand has |j w m| ~ 200 N s/m at
160 Hz against the source's 1 N s/m, so its force compared with the source's force threshold
overstates the buzz 190-400 x at 160-500 Hz, 16 x at 80 Hz: ``python benchmarks/bench_buzz.py``),
while a displacement compared with the displacement threshold does not depend on the hand's
impedance at the threshold level (it still depends on the simulated hand through the
displacement the device produces: stated where it is used).

Assumptions (each stated where the threshold is used): the hand holds the handle like a stylus
(the source's grasp); the threshold is applied to every translation axis alike (the source vibrated
along the stylus only: Zhang, Boyles & Abbott 2022, IEEE ToH 15(1), report lower sensitivity to
forces along the shaft than across it at low frequencies, so an axis other than the source's may
be less sensitive); a sinusoid's peak amplitude is compared with the threshold, and a broadband
motion by its power in a one-third-octave band (the bandwidth hand-arm vibration is analysed in,
ISO 5349-1: an assumption, not a measured summation band of the Pacinian channel). The source has
no rotational threshold: rotation rows are not compared.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib.resources import files

import numpy as np

from .exceptions import DataError

__all__ = ["DetectionThreshold", "force_from_displacement", "hand_impedance", "pen_hold_threshold"]

PEN_HOLD_SOURCE = (
    "Israr, Choi & Tan 2006 (IEEE/RSJ IROS, pp. 472-477): stylus in a pen-hold posture, "
    "the held stylus's displacement threshold (its force threshold: that displacement's velocity x the hand's "
    "measured impedance)"
)


def force_from_displacement(frequency, displacement, impedance) -> np.ndarray:
    """Peak force [N] of a sinusoid of peak ``displacement`` [m] at ``frequency`` [Hz] through a
    mechanical impedance of magnitude ``impedance`` [N s/m]: |F| = |Z| 2 pi f |x| (arrays of one
    shape, or broadcastable)."""
    return np.asarray(impedance, dtype=float) * 2.0 * np.pi * np.asarray(frequency, dtype=float) * np.asarray(
        displacement, dtype=float
    )


def hand_impedance(frequency, mass, stiffness, damping) -> np.ndarray:
    """|Z(j w)| [N s/m] of a mass-spring-damper hand, Z = j w m + b + k / (j w), w = 2 pi f
    (``frequency`` [Hz], any shape; ``mass`` [kg], ``stiffness`` [N/m], ``damping`` [N s/m]):
    the force [N] it takes per velocity [m/s] of a sinusoidal motion (the simulator's
    :class:`~haptic_pin.simulation.hand.Hand` on a translation row, its arm still)."""
    w = 2.0 * np.pi * np.asarray(frequency, dtype=float)
    return np.abs(1j * w * mass + damping + stiffness / (1j * w))


@dataclass(frozen=True)
class DetectionThreshold:
    """A vibrotactile detection threshold over frequency: the peak amplitude of a sinusoidal
    displacement of the held handle [m] at which it is just detected (what the source measured),
    and the peak force [N] that takes through the hand's measured impedance.

    Arrays, shape (n,): ``frequency`` [Hz] (increasing), ``force`` [N, peak], and the source's own
    quantities ``displacement`` [m, peak] and ``impedance`` [N s/m] (NaN where the source reports
    none: :meth:`displacement_at` interpolates). ``source``: the citation; ``grasp``: the posture
    it was measured in.
    """

    frequency: np.ndarray
    force: np.ndarray
    displacement: np.ndarray
    impedance: np.ndarray
    source: str
    grasp: str
    name: str = "detection threshold"
    """A short name for one line of output (e.g. the pen-hold threshold's citation)."""

    def at(self, frequency) -> np.ndarray:
        """The threshold [N, peak] at ``frequency`` [Hz] (any shape): interpolated linearly in
        log force over log frequency (the source's dB-per-octave reading) and held at the end
        values outside the measured range. Held above the top frequency (500 Hz for the pen
        hold), it is lower than the true threshold, which rises there: a ratio to it overstates
        a buzz above 500 Hz (a control rate above 1 kHz)."""
        f = np.clip(np.asarray(frequency, dtype=float), self.frequency[0], self.frequency[-1])
        return np.exp(np.interp(np.log(f), np.log(self.frequency), np.log(self.force)))

    def displacement_at(self, frequency) -> np.ndarray:
        """The displacement threshold [m, peak] at ``frequency`` [Hz] (any shape): the source's
        reported values interpolated linearly in log displacement over log frequency (its
        dB-per-octave reading; between 20 and 160 Hz its -13 dB/octave mean slope), held at the
        end values outside the measured range and beyond the last reported row (the pen hold's
        320 Hz minimum, 0.06 um: above 320 Hz the true threshold rises, so a ratio to it there
        overstates the buzz)."""
        ok = np.isfinite(self.displacement)
        f = np.clip(np.asarray(frequency, dtype=float), self.frequency[ok][0], self.frequency[ok][-1])
        return np.exp(np.interp(np.log(f), np.log(self.frequency[ok]), np.log(self.displacement[ok])))

    def describe(self) -> str:
        """One line: the source, the grasp and the range measured."""
        return f"{self.source}; {self.grasp}; measured {self.frequency[0]:g}-{self.frequency[-1]:g} Hz"

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "source": self.source,
            "grasp": self.grasp,
            "frequency": self.frequency.tolist(),
            "force": self.force.tolist(),
            "displacement": self.displacement_at(self.frequency).tolist(),
        }


def _log_fill(frequency: np.ndarray, values: np.ndarray) -> np.ndarray:
    """NaN entries filled: log-log interpolation between the reported ones, the last reported
    value held beyond it (and the first before it)."""
    ok = np.isfinite(values)
    if not ok.any():
        raise DataError("a threshold column has no reported value", _table_path())
    return np.exp(np.interp(np.log(frequency), np.log(frequency[ok]), np.log(values[ok])))


def _table_path() -> str:
    return str(files("haptic_pin.data").joinpath("pen_hold_threshold.csv"))


@functools.lru_cache(maxsize=1)
def pen_hold_threshold() -> DetectionThreshold:
    """The hand holding a stylus in a pen-hold posture (Israr, Choi & Tan 2006; see the module
    docstring and the data file's comments): 10-500 Hz.

    The displacement thresholds the source does not report at 40, 80 and 500 Hz are interpolated
    log-log between its reported ones (20 and 160 Hz: the straight line of its dB-per-octave
    reading) or, at 500 Hz, held at the 320 Hz minimum (the true one is higher: the force there
    is a lower bound). Impedance: the reported dB levels and slopes.

    Raises:
        DataError: the shipped table is unreadable (a broken installation).
    """
    path = _table_path()
    try:
        table = np.loadtxt(path, delimiter=",", comments="#", ndmin=2)
    except (OSError, ValueError) as exc:
        raise DataError(f"the pen-hold threshold table is unreadable ({exc})", path) from None
    frequency = table[:, 0]
    displacement = table[:, 1] * 1e-6  # [um] -> [m]
    impedance = 10.0 ** (table[:, 2] / 20.0) * 1e3  # [dB re 1 N s/mm] -> [N s/m]
    if not (np.all(np.diff(frequency) > 0) and np.all(np.isfinite(impedance))):
        raise DataError("the pen-hold threshold table is malformed (frequencies not increasing or an impedance "
                        "missing)", path)
    force = force_from_displacement(frequency, _log_fill(frequency, displacement), impedance)
    for array in (frequency, force, displacement, impedance):
        array.setflags(write=False)
    return DetectionThreshold(frequency, force, displacement, impedance, PEN_HOLD_SOURCE,
                              "a stylus held like a pen, forearm supported, vibration along the stylus",
                              "the pen-hold detection threshold of Israr, Choi & Tan 2006")
