"""Writing ``haptic stability``'s files into a (staging) folder: the paper's 1-dof readings'
figures, and the loop that runs' figures, Z-width table and workspace map.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np

from .._json import to_json
from .analysis import StabilityReport, stability_map
from .loop import LoopParameters, step_input_response
from .plots import (
    plot_k_sweep,
    plot_loop_sweep,
    plot_root_locus,
    plot_stability_map,
    plot_step,
    plot_stiffness_map,
    plot_zwidth,
)
from .rootlocus import root_locus
from .sampled import step_response_sampled

if TYPE_CHECKING:  # (the loop that runs imports the simulator, which the 1-dof readings' figures do without)
    from .running import RunningLoopReport

__all__ = ["LOOP_FILES", "READINGS_FILES", "write_loop_files", "write_readings_figures"]

READINGS_FILES = ("root_locus.png", "k_sweep.png", "step_response.png", "stability_map.png")
LOOP_FILES = ("loop_k_sweep.png", "root_locus_reduced.png", "zwidth.png", "zwidth.csv", "zwidth.json",
              "stiffness_map.png", "stiffness_map.npz")


def write_readings_figures(folder: Path, p: LoopParameters, report: StabilityReport, k_min: float, k_max: float):
    """:data:`READINGS_FILES` of a 1-dof reading (:func:`~.analysis.analyse`'s ``report`` at ``p``;
    the stability map over k_min..k_max [N/m] and K_p 0.1..1e4)."""
    model, sample_time, delay = report.model, report.sample_time, report.delay
    title = f"Root locus over g: (K_p, K_i, K_d) = g x ({p.Kp:g}, {p.Ki:g}, {p.Kd:g}) ({model})"
    plot_root_locus(root_locus(p, model, "gain"), title, nominal=(1.0, np.roots(report.characteristic_polynomial))
                    ).savefig(folder / "root_locus.png", dpi=110)
    plot_k_sweep(report).savefig(folder / "k_sweep.png", dpi=110)
    t, y, _ = step_input_response(p, model, duration=0.3)
    curves = [(t, y, "continuous")]
    ts, ys = step_response_sampled(p, model, sample_time, delay, duration=0.3)
    curves.append((ts, ys, f"sampled T = {sample_time:g} s"))
    plot_step(curves).savefig(folder / "step_response.png", dpi=110)
    ks = np.geomspace(max(k_min, 1e-3), k_max, 80)
    gains = np.geomspace(0.1, 10000, 60)
    cont = stability_map(p, model, ks, "Kp", gains)
    samp = stability_map(p, model, ks, "Kp", gains, sample_time, delay)
    plot_stability_map(ks, "K_p [-]", gains, cont, samp, sample_time, nominal=(p.k, p.Kp)).savefig(
        folder / "stability_map.png", dpi=110)
    plt.close("all")


def write_loop_files(folder: Path, report: RunningLoopReport) -> None:
    """:data:`LOOP_FILES` of the loop that runs, those its ``report`` holds: the spectral radius over
    k (the loop and its 1-dof reduction), the reduction's root locus over k, the Z-width (figure,
    CSV, JSON), the workspace map (figure, NPZ)."""
    prediction, reduced, b, k_range, task = (report.prediction, report.reduced, report.damping, report.k_range,
                                             report.task)
    ks = np.linspace(k_range[0], k_range[1], 400)
    label = "five-dof loop that runs" if task.is_paper else f"{task.n}-row loop that runs ({', '.join(task.axes)})"
    plot_loop_sweep(ks, prediction.linearised.radius(ks), reduced.radius(ks, b), prediction.k_max_sampled,
                    prediction.k_configured, label).savefig(folder / "loop_k_sweep.png", dpi=110)
    if report.reduced_locus is not None:  # the 1-dof reduction's continuous closed-loop poles over k
        plot_root_locus(report.reduced_locus, "Root locus over k [N/m]: the 1-dof reduction, continuous time").savefig(
            folder / "root_locus_reduced.png", dpi=110)
    z, buzz, m = report.zwidth, report.buzz, report.workspace
    if z is not None:
        (plot_zwidth(z, b, buzz=buzz) if task.is_paper else plot_zwidth(z, b, paper=(), buzz=buzz)).savefig(
            folder / "zwidth.png", dpi=110)
        np.savetxt(folder / "zwidth.csv", np.column_stack((z.b, z.k_max_sampled, z.k_max_continuous, z.k_max_passive)),
                   delimiter=",", comments="",
                   header="b [N s/m],k_max_sampled [N/m],k_max_continuous [N/m],k_max_passive [N/m]")
        (folder / "zwidth.json").write_text(to_json(z.to_dict() | ({} if buzz is None else {"buzz": buzz.to_dict()})))
    if m is not None:
        plot_stiffness_map(m).savefig(folder / "stiffness_map.png", dpi=110)
        np.savez(folder / "stiffness_map.npz", x=m.xs, y=m.ys, k_max=m.k_max, frequency=m.frequency, axis=m.axis)
    plt.close("all")
