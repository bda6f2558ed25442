"""Pre-processing of an identification experiment (:func:`preprocess`): the encoder angles and the
commanded torques through the same zero-phase Butterworth low-pass (``scipy.signal.filtfilt``:
"parallel filtering", so that both sides of tau = W theta see the same filter), velocities and
accelerations from the filtered angles by Savitzky-Golay differentiation (``savgol_filter``), the
filters' edges trimmed, samples near a current-limit hit dropped, then decimation (the signal is
already low-passed, so taking every k-th sample does not alias). Ideal-sensor data (exact v, a
recorded) skip the filters. The least squares on the result: :mod:`haptic_pin.identification.estimation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from ..exceptions import IdentificationError
from .experiment import ExperimentData

__all__ = ["ProcessedData", "preprocess"]


@dataclass(frozen=True)
class ProcessedData:
    """Filtered, differentiated, decimated samples, M of them."""

    time: np.ndarray
    """[s], shape (M,)."""
    q: np.ndarray
    """[rad], shape (M, n_ind)."""
    v: np.ndarray
    """[rad/s], shape (M, n_ind)."""
    a: np.ndarray
    """[rad/s^2], shape (M, n_ind)."""
    tau: np.ndarray
    """Commanded torques, filtered like q [N m], shape (M, n_ind)."""
    coulomb: np.ndarray | None = None
    """The Coulomb columns tanh(v / v_s) passed through the same zero-phase filter as the torques,
    shape (M, n_ind) (None: computed from v). The friction torque steps at each reversal; the
    filtered torque holds the filtered step, not the step of the filtered velocity."""
    rows: np.ndarray | None = None
    """Which (sample, joint) rows the fit uses, shape (M, n_ind) bool (None: all): see
    ``stiction_speed`` of :func:`preprocess`. Predictions and errors are of every row."""
    reach: float = 0.0
    """The low-pass filter's reach in processed samples, rate / (cut-off x decimation) (0: not
    filtered): how far apart two samples still share filtered noise."""


def preprocess(
    data: ExperimentData,
    mech,
    friction_velocity: float = 1e-3,
    sign_velocity: float = 0.003,
    cutoff: float = 4.0,
    decimate: int = 10,
    window: float = 0.025,
    trim: float = 0.5,
    saturation_fraction: float = 0.95,
    stiction_speed: float = 0.0,
    hold: bool = True,
) -> ProcessedData:
    """Filter, differentiate and decimate a recording (module docstring).

    Args:
        friction_velocity: v_s of the Coulomb model [rad/s].
        sign_velocity: for filtered data, the Coulomb columns use tanh(v / max(v_s, this))
            [rad/s]: a sign sharper than the filtered velocity's uncertainty flickers where the
            joint dwells at rest (where the friction torque is whatever stiction holds, not +-c);
            a wider one misses the step at a clean reversal.
        cutoff: Butterworth (4th order, zero phase) cut-off [Hz]; a few times the excitation's
            highest harmonic (0.8 Hz by default) keeps the motion and drops the quantisation
            noise. Choose both on estimation data
            (:func:`~haptic_pin.identification.selection.select_preprocessing`): on a joint whose
            torque is mostly friction they move the error a lot.
        decimate: keep every ``decimate``-th sample.
        window: Savitzky-Golay window [s] (polynomial order 4).
        trim: seconds dropped at both ends (filter edges).
        saturation_fraction: samples with |tau_cmd| above this fraction of a drive's peak joint
            torque (or flagged saturated), and 20 ms around them, are dropped.
        stiction_speed: [rad/s]; a joint's rows within the filter's reach, 1/cutoff [s], of a
            sample where its estimated |v| is below this are left out of the fit
            (:attr:`ProcessedData.rows`): where a joint may stick, its friction is whatever holds
            it, not +-c, and the zero-phase filter spreads that over its neighbours. 0: every row.
        hold: each command was held over the period after its sample (the zero-order hold of a
            sampled law's drives: the simulated device's and a real one's): the torques are
            aligned to the sample times as (tau_(k-1) + tau_k) / 2 before filtering, the half
            period a hold delays them by (unaligned, a 1 kHz record's torques lead the motion
            they cause by 0.5 ms: over 3 hidden truths the rms error / sigma fell from 6.1 to
            2.3 with the alignment). False: each torque acts at its sample. (Ideal-sensor data,
            whose acceleration is the one under the sample's torque, are never shifted.)

    Raises:
        IdentificationError: too few samples remain.
    """
    rate = data.rate
    dt = 1.0 / rate
    q, tau = np.asarray(data.q, float), np.asarray(data.tau, float)
    if data.v is not None and data.a is not None:
        v, a = np.asarray(data.v, float), np.asarray(data.a, float)
        coulomb = None
        keep = np.ones(len(q), dtype=bool)
        reach = 0  # (nothing filtered)
    else:
        nyquist = 0.5 * rate
        if cutoff >= nyquist:
            raise IdentificationError(f"the filter cut-off {cutoff} Hz is above the data's Nyquist frequency")
        b, a_coef = scipy.signal.butter(4, cutoff / nyquist)
        if len(q) <= 3 * max(len(b), len(a_coef)) + 10:
            raise IdentificationError(f"only {len(q)} samples: too short to filter")
        if hold:
            tau = np.concatenate((tau[:1], 0.5 * (tau[1:] + tau[:-1])))
        q = scipy.signal.filtfilt(b, a_coef, q, axis=0)
        tau = scipy.signal.filtfilt(b, a_coef, tau, axis=0)
        n_win = max(7, int(round(window * rate)) | 1)
        v = scipy.signal.savgol_filter(q, n_win, 4, deriv=1, delta=dt, axis=0)
        a = scipy.signal.savgol_filter(q, n_win, 4, deriv=2, delta=dt, axis=0)
        coulomb = scipy.signal.filtfilt(b, a_coef, np.tanh(v / max(friction_velocity, sign_velocity)), axis=0)
        n_trim = int(round(trim * rate))
        reach = int(round(rate / cutoff))
        keep = np.zeros(len(q), dtype=bool)
        keep[n_trim : len(q) - n_trim] = True
    peak = np.array([act.peak_joint_torque for act in mech.actuators])
    hit = np.any(np.abs(data.tau) >= saturation_fraction * peak, axis=1)
    if data.saturated is not None:
        hit |= data.saturated
    if hit.any():
        spread = int(round(0.02 * rate))
        hit = np.convolve(hit.astype(float), np.ones(2 * spread + 1), mode="same") > 0
        keep &= ~hit
    index = np.flatnonzero(keep)[:: max(1, int(decimate))]
    if len(index) < 20:
        raise IdentificationError(f"only {len(index)} usable samples remain after filtering and trimming")
    rows = None
    if stiction_speed > 0:
        slow = (np.abs(v) < stiction_speed).astype(float)
        rows = scipy.signal.oaconvolve(slow, np.ones((2 * reach + 1, 1)), mode="same", axes=0)[index] < 0.5
    return ProcessedData(
        data.time[index],
        q[index],
        v[index],
        a[index],
        tau[index],
        None if coulomb is None else coulomb[index],
        rows,
        reach / max(1, int(decimate)),
    )
