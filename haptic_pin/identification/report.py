"""Writing an identification: the model file, the report (table, JSON), the recorded log and
the figures, staged in a hidden folder and moved in at the end (a failure writes nothing)."""

from __future__ import annotations

from pathlib import Path

from ..resultdir import ResultFolder
from ..simulation.output import summary_json
from .experiment import write_fixture_csv, write_log_csv

__all__ = ["report_table", "summary_json", "write_identification"]


def report_table(result) -> str:
    """The report as text: parameter table with %sigma, cond, gains, validation error per joint."""
    f, m = result.fit, result.model
    lines = []
    if result.design is not None:
        d = result.design
        lines.append(
            f"excitation: cond(W_b, unit columns) {d.cond_before:.4g} -> {d.cond_after:.4g} "
            f"({d.evaluations} evaluations)"
        )
    lines.append(
        f"data: {f.samples} samples fitted, cond {f.cond:.4g}; {f.base.rank} base parameters "
        f"(rank tolerance {f.base.tolerance:g}); plain fit "
        + (
            "physically consistent"
            if f.consistent_plain
            else f"inconsistent ({len(f.violations_plain)} issues): consistent log-Cholesky fit used"
        )
    )
    sel = result.selection
    lines.append(
        f"pre-processing: cut-off {result.cutoff:g} Hz, Coulomb sign width {result.sign_velocity:g} rad/s, "
        + (
            f"rows near |v| < {result.stiction_speed:g} rad/s left out of the fit "
            if result.stiction_speed > 0
            else "every row fitted "
        )
        + (
            "(given)"
            if sel is None
            else f"(chosen on estimation data only: {sel.method}; worst joint {100 * sel.score.max():.2f} %)"
        )
    )
    if result.tracking_friction is not None:
        lines.append(
            "tracking law: friction feed-forward of the desired velocity from a first, friction-blind run's fit"
        )
    boot = getattr(result, "bootstrap", None)
    lines.append(
        "sigma: the least squares' sandwich (HAC) covariance; blind to the estimator's bias" if boot is None
        else f"WLS less its bias and %sigma (2 sigma: 95 %) from a parametric bootstrap of {len(boot.replicates)} "
        "repeated experiments on the identified model"
    )
    lines.append("")
    lines.append(f"{'base parameter':<60}{'WLS' if boot is None else 'WLS - bias':>13}{'%sigma':>9}{'consistent':>13}")
    for name, value, sigma, cons in zip(f.base.names, m.theta_base, m.sigma_percent, f.theta_base_consistent):
        shown = name if len(name) <= 58 else name[:55] + "..."
        lines.append(f"{shown:<60}{value:>13.5g}{sigma:>8.2f}%{cons:>13.5g}")
    lines.append("")
    lines.append(f"{'joint':<14}{'drive gain':>12}{'sigma':>10}{'validation rel. RMS':>22}")
    for j, g, s, e in zip(m.joints, m.gain, m.gain_sigma, result.validation_error):
        lines.append(f"{j:<14}{g:>12.5f}{s:>10.2g}{100 * e:>21.2f}%")
    return "\n".join(lines)


IDENTIFY_FILES = (
    "model.json",
    "report.json",
    "report.txt",
    "excitation.csv",
    "fixture.csv",
    "validation_torques.png",
    "excitation.png",
)
"""The files :func:`write_identification` writes."""


def write_identification(result, folder: str | Path, plots: bool = True) -> list[Path]:
    """Write ``model.json``, ``report.json``, ``report.txt``, ``excitation.csv`` (the recorded
    log, in the format ``--data`` reads), ``fixture.csv`` (the pushes, as ``--fixture`` reads)
    and the figures into ``folder`` (created).

    Returns:
        the paths written.
    """
    if not isinstance(folder, ResultFolder):  # a path: the toolkit's earlier files there replaced, never the user's
        folder = ResultFolder(folder, force=True, patterns=IDENTIFY_FILES)
    with folder.writing() as staging:
        names = _write_into(result, staging, plots)
    return [folder.path / name for name in names]


def _write_into(result, staging: Path, plots: bool) -> list[str]:
    """Every file of an identification into ``staging``; their names."""
    joints = result.model.joints
    result.model.write(staging)
    (staging / "report.json").write_text(summary_json(result) + "\n")
    (staging / "report.txt").write_text(report_table(result) + "\n")
    write_log_csv(staging / "excitation.csv", result.data, joints)
    if result.fixture is not None:
        write_fixture_csv(staging / "fixture.csv", result.fixture, joints)
    if plots:
        import matplotlib.pyplot as plt

        from .plots import plot_excitation, plot_validation

        plot_validation(result, joints).savefig(staging / "validation_torques.png", dpi=110)
        plot_excitation(result, joints).savefig(staging / "excitation.png", dpi=110)
        plt.close("all")
    return sorted(item.name for item in staging.iterdir())
