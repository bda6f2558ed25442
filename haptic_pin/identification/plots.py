"""Figures of an identification (matplotlib; each function returns a new Figure; nothing shown)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_excitation", "plot_validation"]


def plot_validation(result, joints):
    """Commanded torque measured on the validation run against the identified model's prediction,
    one panel per independent joint (with the relative RMS error)."""
    d, pred = result.validation, result.predicted
    n = len(joints)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.7 * n + 0.6), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(d.time, 1e3 * d.tau[:, i], lw=1.4, label="measured (commanded)")
        ax.plot(d.time, 1e3 * pred[:, i], lw=1.0, ls="--", label="identified model")
        ax.set_ylabel(f"{joints[i]}\n[mN m]", fontsize=8)
        ax.set_title(f"relative RMS error {100 * result.validation_error[i]:.2f} %", fontsize=8, loc="right")
    axes[0].legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Validation trajectory: joint torque measured and predicted", fontsize=10)
    fig.tight_layout()
    return fig


def plot_excitation(result, joints):
    """The excitation: recorded joint angles (encoder) over time."""
    data = result.data
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, name in enumerate(joints):
        ax.plot(data.time, data.q[:, i] - data.q[0, i], lw=1.0, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q - q(0) [rad]")
    title = "Excitation: encoder angles"
    if result.design is not None:
        title += f" (cond {result.design.cond_before:.4g} -> {result.design.cond_after:.4g})"
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    return fig
