"""``haptic stability``: the 1-dof force-loop analysis of the paper's Sec. 5."""

from __future__ import annotations

import contextlib

import click
import numpy as np

from haptic_pin.stability import (
    TABLE_1,
    LoopParameters,
    analyse,
    root_locus,
    stability_map,
    step_input_response,
    step_response_sampled,
)

from ._common import to_json
from ._output import result_folder

_D = TABLE_1
_FIGURES = ("root_locus.png", "k_sweep.png", "step_response.png", "stability_map.png")


@click.command()
@click.option("--stiffness", "k", type=float, default=_D.k, show_default=True, help="Virtual stiffness k [N/m].")
@click.option("--virtual-damping", "b", type=float, default=_D.b, show_default=True, help="Virtual damping b [N s/m].")
@click.option("--virtual-mass", "m", type=float, default=_D.m, show_default=True, help="Virtual mass m [kg].")
@click.option("--device-mass", "M", type=float, default=_D.M, show_default=True, help="Device mass M [kg].")
@click.option(
    "--device-damping", "B", type=float, default=_D.B, show_default=True, help="Device viscous friction B [N s/m]."
)
@click.option("--kp", type=float, default=_D.Kp, show_default=True, help="Proportional force gain K_p [-].")
@click.option("--ki", type=float, default=_D.Ki, show_default=True, help="Integral force gain K_i [1/s].")
@click.option("--kd", type=float, default=_D.Kd, show_default=True, help="Derivative force gain K_d [s].")
@click.option(
    "--hand-stiffness", type=float, default=_D.k_hand, show_default=True, help="Hand stiffness [N/m] (physical model)."
)
@click.option(
    "--hand-damping", type=float, default=_D.b_hand, show_default=True, help="Hand damping [N s/m] (physical model)."
)
@click.option(
    "--model",
    type=click.Choice(["paper", "physical"]),
    default="paper",
    show_default=True,
    help="paper: the reading of Fig. 12 that gives Eq. 18; physical: Eq. 13 held by a hand.",
)
@click.option("--sample-time", type=float, default=1e-3, show_default=True, help="Sampling period T [s].")
@click.option("--delay", type=click.IntRange(0, 20), default=0, show_default=True, help="Delay [samples].")
@click.option("--k-min", type=float, default=1.0, show_default=True, help="Sweep start [N/m].")
@click.option("--k-max", type=float, default=1e4, show_default=True, help="Sweep end [N/m].")
@click.option("--points", type=click.IntRange(2, 100000), default=400, show_default=True, help="Sweep points.")
@click.option("--log/--linear", default=True, show_default=True, help="Log- or linearly spaced sweep.")
@click.option("--out", type=click.Path(file_okay=False), help="Folder for the figures (default: new, timestamped).")
@click.option("--force", is_flag=True, help="Write into a non-empty --out folder.")
@click.option("--no-plots", is_flag=True, help="Write no figures.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON (nothing else on stdout).")
def stability(
    k,
    b,
    m,
    M,
    B,
    kp,
    ki,
    kd,
    hand_stiffness,
    hand_damping,
    model,
    sample_time,
    delay,
    k_min,
    k_max,
    points,
    log,
    out,
    force,
    no_plots,
    as_json,
):
    """Stability of the 1-dof force loop (Eq. 13-18): Routh-Hurwitz, k margin, sampled time.

    With no options: the paper's Table 1 case (k = 331 N/m, b = 0.4 N s/m, K_p = 1000, K_i = 100,
    K_d = 0). Prints the characteristic polynomial, the Routh array, stability at the paper's
    331 and 2483 N/m, k_max in continuous time and sampled at --sample-time with --delay, and
    writes root locus, k sweep, step response and stability map PNGs.
    """
    if k_min <= 0 and log:
        raise click.BadParameter("must be > 0 for a log sweep", param_hint="--k-min")
    if k_min >= k_max:
        raise click.BadParameter(f"--k-min ({k_min}) must be below --k-max ({k_max})", param_hint="--k-min")
    p = LoopParameters(M=M, B=B, m=m, b=b, k=k, Kp=kp, Ki=ki, Kd=kd, k_hand=hand_stiffness, b_hand=hand_damping)
    # files only with --out under --json (as simulate); the folder is checked before computing
    folder = None if no_plots or (as_json and out is None) else result_folder(out, force, "stability", _FIGURES)
    with folder if folder is not None else contextlib.nullcontext():
        report = analyse(p, model, sample_time, delay, (k_min, k_max), points, log)
        if folder is not None:
            with folder.writing() as staging:  # a Ctrl-C or a failure leaves nothing half-written
                _figures(staging, p, model, report, sample_time, delay, k_min, k_max)
    data = {
        "model": model,
        "numerator": report.numerator,
        "denominator": report.denominator,
        "characteristic_polynomial": report.characteristic_polynomial,
        "routh_array": report.routh_array,
        "sign_changes": report.sign_changes,
        "stable": report.stable,
        "k_max_continuous": report.k_max_continuous,
        "k_max_continuous_reason": report.k_max_continuous_reason,
        "k_max_sampled": report.k_max_sampled,
        "sample_time": sample_time,
        "delay": delay,
        "paper_claims": {f"{k_:g}": v for k_, v in report.claims.items()},
        "parameters": report.parameters,
        "figures": None if folder is None else str(folder.path),
    }
    if as_json:
        click.echo(to_json(data))
        return
    fmt = lambda v: "unbounded" if v is None else f"{v:.6g} N/m"  # noqa: E731
    click.echo(f"1-dof force loop, {model} model, k = {k:g} N/m")
    click.echo(
        f"characteristic polynomial (s^n .. s^0): {np.array2string(report.characteristic_polynomial, precision=6)}"
    )
    click.echo("Routh array:")
    for i, row in enumerate(report.routh_array):
        click.echo(f"  s^{len(report.routh_array) - 1 - i}: " + "  ".join(f"{x:12.6g}" for x in row))
    click.echo(f"sign changes {report.sign_changes}: {'stable' if report.stable else 'NOT stable'} at k = {k:g} N/m")
    for k_, v in report.claims.items():
        click.echo(
            f"k = {k_:g} N/m: continuous {'stable' if v['continuous'] else 'UNSTABLE'}, "
            f"sampled {'stable' if v['sampled'] else 'UNSTABLE'}"
        )
    click.echo(f"k_max continuous: {fmt(report.k_max_continuous)}")
    if report.k_max_continuous is None:
        click.echo(f"  ({report.k_max_continuous_reason})")
    click.echo(
        f"k_max sampled (T = {sample_time:g} s, delay {delay}): "
        f"{'above 1e8 N/m' if report.k_max_sampled is None else fmt(report.k_max_sampled)}"
    )
    if folder is not None:
        click.echo(f"figures in {folder.path}/")


def _figures(folder, p, model, report, sample_time, delay, k_min, k_max):
    import matplotlib.pyplot as plt

    from haptic_pin.stability.plots import plot_k_sweep, plot_root_locus, plot_stability_map, plot_step

    fig = plot_root_locus(root_locus(p, model, "gain"), f"Root locus over a controller gain scale ({model})")
    fig.savefig(folder / "root_locus.png", dpi=110)
    fig = plot_k_sweep(report)
    fig.savefig(folder / "k_sweep.png", dpi=110)
    t, y, _ = step_input_response(p, model, duration=0.3)
    curves = [(t, y, "continuous")]
    ts, ys = step_response_sampled(p, model, sample_time, delay, duration=0.3)
    if np.all(np.isfinite(ys)) and np.abs(ys).max() < 1e3:
        curves.append((ts, ys, f"sampled T = {sample_time:g} s"))
    fig = plot_step(curves)
    fig.savefig(folder / "step_response.png", dpi=110)
    ks = np.geomspace(max(k_min, 1e-3), k_max, 80)
    gains = np.geomspace(0.1, 10000, 60)
    cont = stability_map(p, model, ks, "Kp", gains)
    samp = stability_map(p, model, ks, "Kp", gains, sample_time, delay)
    fig = plot_stability_map(ks, "K_p [-]", gains, cont, samp, sample_time)
    fig.savefig(folder / "stability_map.png", dpi=110)
    plt.close("all")
