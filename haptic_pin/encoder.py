"""An incremental encoder seen from its joint: the angle one count stands for (one place for it:
the simulated encoders, :class:`haptic_pin.simulation.device.JointEstimator`, and the law's
acceleration observer, :class:`haptic_pin.observer.KalmanAcceleration`, read it).
"""

from __future__ import annotations

import numpy as np

__all__ = ["joint_counts", "joint_resolution"]


def joint_counts(counts_per_rev, ratio) -> np.ndarray:
    """Counts per joint revolution: the motor encoder's counts per motor revolution times the
    drive ratio (motor turns per joint turn), shape (n_ind,) (0: no encoder, an exact reading)."""
    return np.asarray(counts_per_rev) * ratio


def joint_resolution(counts: np.ndarray) -> np.ndarray:
    """Joint angle per count [rad] of ``counts`` counts per joint revolution (:func:`joint_counts`),
    shape (n_ind,): 2 pi / counts, 0 (exact) where counts is 0."""
    return np.where(counts > 0, 2.0 * np.pi / np.where(counts > 0, counts, 1.0), 0.0)
