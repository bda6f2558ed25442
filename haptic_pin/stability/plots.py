"""Figures of the 1-dof analysis (matplotlib; each function draws on a new or given Axes and
returns the Figure; nothing is shown)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from .analysis import PAPER_STIFFNESSES, StabilityReport
from .rootlocus import RootLocus

__all__ = ["plot_k_sweep", "plot_root_locus", "plot_stability_map", "plot_step"]


def plot_root_locus(locus: RootLocus, title: str = "Root locus"):
    """Branches of the closed-loop poles (Fig. 13), the crossing marked."""
    fig, ax = plt.subplots(figsize=(6, 5))
    for j in range(locus.loci.shape[1]):
        ax.plot(locus.loci[:, j].real, locus.loci[:, j].imag, lw=1.2)
    ax.plot(locus.loci[0].real, locus.loci[0].imag, "kx", label=f"{locus.parameter} = {locus.values[0]:.3g}")
    ax.plot(
        locus.loci[-1].real, locus.loci[-1].imag, "ko", mfc="none", label=f"{locus.parameter} = {locus.values[-1]:.3g}"
    )
    if locus.crossing_poles is not None:
        ax.plot(
            locus.crossing_poles.real,
            locus.crossing_poles.imag,
            "r*",
            ms=10,
            label=f"enters RHP at {locus.parameter} = {locus.crossing:.4g}",
        )
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.set_xscale("symlog", linthresh=10.0)
    ax.set_xlabel("Re(s) [rad/s]")
    ax.set_ylabel("Im(s) [rad/s]")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_k_sweep(report: StabilityReport):
    """Spectral radius of the sampled loop over k, with the continuous-time verdict."""
    fig, ax = plt.subplots(figsize=(7, 4))
    ks = report.k_values
    ax.semilogx(ks, report.spectral_radius_sweep, label=f"sampled, T = {report.sample_time:g} s, delay {report.delay}")
    ax.axhline(1.0, color="r", lw=0.8, ls="--", label="|z| = 1")
    unstable_c = ~report.stable_continuous_sweep
    if unstable_c.any():
        ax.fill_between(
            ks,
            0,
            1,
            where=unstable_c,
            color="r",
            alpha=0.15,
            transform=ax.get_xaxis_transform(),
            label="continuous: unstable",
        )
    for k in PAPER_STIFFNESSES:
        ax.axvline(k, color="0.4", lw=0.8, ls=":")
    ax.set_xlabel("virtual stiffness k [N/m]")
    ax.set_ylabel("spectral radius [-]")
    ax.set_title(f"k sweep ({report.model} model); dotted: 331 and 2483 N/m")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_step(curves: list[tuple[np.ndarray, np.ndarray, str]]):
    """Sensed force for a unit step of the desired force (Fig. 14); curves: (t [s], F [-], label)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for t, y, label in curves:
        ax.plot(t, y, label=label, drawstyle="steps-post" if "sampled" in label else "default")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("F_sen / F_ref step [-]")
    ax.set_title("Response to a step of the desired force")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_stability_map(ks, name: str, values, continuous: np.ndarray, sampled: np.ndarray, sample_time: float):
    """Stable regions over (k, second parameter), continuous and sampled, side by side."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, grid, title in ((axes[0], continuous, "continuous"), (axes[1], sampled, f"sampled T = {sample_time:g} s")):
        ax.pcolormesh(ks, values, grid.astype(float), cmap="RdYlGn", vmin=0, vmax=1, shading="auto")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("virtual stiffness k [N/m]")
        ax.set_title(f"{title}: green = stable")
    axes[0].set_ylabel(name)
    fig.tight_layout()
    return fig
