"""``haptic model``: a summary of a mechanism."""

from __future__ import annotations

import click
import numpy as np

from haptic_pin.design import PEAK_WRENCH, check_task, workspace_report

from ._common import backend_option, load_mechanism, mechanism_options, to_json


@click.command()
@mechanism_options
@click.option(
    "--points",
    default=5,
    show_default=True,
    type=click.IntRange(2, 50),
    help="Workspace grid points per translational axis.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON (nothing else on stdout).")
@backend_option
def model(urdf, loops, points, as_json, backend):
    """Summarise a mechanism: joints, masses, loop closure, workspace and force capability.

    Without options it describes the built-in five-dof device. The workspace check solves the
    inverse kinematics on a grid of the declared workspace (with the corners of the orientation
    ranges) and reports the task Jacobian's condition number and the share of each motor's peak
    torque needed for the paper's peak loads (4.5 N; 150, 150, 10 mN m) plus gravity.

    A task whose rows do not match the mechanism's mobility (e.g. the paper's five rows, the
    default without a [task] table, on a two-dof linkage) is reported after the summary as an
    error (exit 1): simulate, stability and tune need one task row per degree of freedom.
    """
    mech = load_mechanism(urdf, loops, backend)
    m = mech.model
    joints = []
    for jid, (name, kind, nq, nv) in enumerate(mech.joint_kinds, start=1):
        idx_q, idx_v = m.joints[jid].idx_q, m.joints[jid].idx_v
        ranged = nq == nv == 1  # (a quaternion's or a (cos, sin)'s bounds are not a range)
        joints.append(
            {
                "name": name,
                "role": "independent" if name in mech.independent_joints else "passive",
                "kind": kind,
                "nq": nq,
                "nv": nv,
                "lower": float(m.lowerPositionLimit[idx_q]) if ranged else None,
                "upper": float(m.upperPositionLimit[idx_q]) if ranged else None,
                "armature": float(m.armature[idx_v]),
            }
        )
    bodies = [{"name": m.names[j], "mass": float(m.inertias[j].mass)} for j in range(1, m.njoints)]
    summary = {
        "urdf": mech.urdf_path,
        "loops": [list(pair) for pair in mech.loop_links],
        "loop_kinds": list(mech.loop_kinds),
        "constraint_rows": int(mech.chain.n_constraints),
        "mobility": int(mech.mobility),
        "tool_frame": mech.tool_frame,
        "task": {"axes": list(mech.task.axes), "wrench_axes": list(mech.task.wrench_axes),
                 "full_scale": mech.task.full_scale.tolist()},
        "joints": joints,
        "bodies": bodies,
        "total_mass": sum(b["mass"] for b in bodies),
        "home": mech.home,
        "loop_residual_home": float(np.linalg.norm(mech.chain.residual(mech.full_configuration(mech.home)))),
    }
    report = None
    if mech.spec.workspace_centre is not None and mech.n_ind == mech.task.n:
        report = workspace_report(mech, points=points)
        summary["workspace"] = {
            "centre": list(mech.spec.workspace_centre),
            "size": list(mech.spec.workspace_size),
            "orientation_range": list(mech.spec.orientation_range or ()),
            "poses_checked": report.n_poses,
            "unreachable": report.n_unreachable,
            "cond_jacobian_max": report.cond_jacobian_max,
            "cond_planar_max": report.cond_planar_max,
        }
        summary["force_capability"] = {
            "peak_wrench": PEAK_WRENCH if mech.task.is_paper else mech.task.full_scale,
            "wrench_axes": list(mech.task.wrench_axes),
            "torque_use_max": dict(zip(mech.independent_joints, report.torque_use_max.tolist())),
            "capable": report.force_capable,
        }
    if as_json:
        click.echo(to_json(summary))
        check_task(mech)  # (the summary above is printed; a task that does not fit is then an error, exit 1)
        return
    click.echo(f"Mechanism  {mech.urdf_path}")
    loops = [f"{' = '.join(p)} ({kind})" for p, kind in zip(mech.loop_links, mech.loop_kinds)]
    click.echo(f"Loops      {', '.join(loops) or 'none (a tree)'}")
    click.echo(
        f"Mobility   {mech.mobility} (nv {m.nv} minus {mech.chain.n_constraints} independent loop constraints; "
        f"{mech.chain.n_rows - mech.chain.n_constraints} redundant row(s) dropped)"
    )
    click.echo(f"Tool frame {mech.tool_frame}")
    click.echo(f"Task       {', '.join(mech.task.axes)}")
    click.echo("")
    click.echo(
        f"{'joint':<14}{'role':<13}{'kind':<12}{'nq':>3}{'nv':>3}{'limits [rad]':>20}{'armature [kg m^2]':>20}"
        f"{'body mass [kg]':>16}"
    )
    for j, b in zip(joints, bodies):
        limits = f"{j['lower']:+.3f} .. {j['upper']:+.3f}" if j["lower"] is not None else "-"
        click.echo(
            f"{j['name']:<14}{j['role']:<13}{j['kind']:<12}{j['nq']:>3}{j['nv']:>3}{limits:>20}{j['armature']:>20.3e}"
            f"{b['mass']:>16.3f}"
        )
    click.echo(f"configuration nq {m.nq}, velocity nv {m.nv}" + ("" if m.nq == m.nv else " (not a vector space)"))
    click.echo(f"total moving mass {summary['total_mass']:.3f} kg")
    click.echo("")
    click.echo(f"home q_ind [rad]        {np.array2string(mech.home, precision=4, suppress_small=True)}")
    click.echo(f"loop residual at home   {summary['loop_residual_home']:.2e} m")
    if report is not None:
        click.echo("")
        click.echo(f"workspace: {report.n_poses} poses, {report.n_unreachable} unreachable")
        click.echo(f"  cond(J) max {report.cond_jacobian_max:.2f}   planar block max {report.cond_planar_max:.3f}")
        loads = "the paper's peak loads" if mech.task.is_paper else (
            "the full scale " + ", ".join(f"{a} {v:g}" for a, v in zip(mech.task.wrench_axes, mech.task.full_scale)))
        click.echo(f"force capability (share of peak torque for {loads} + gravity):")
        for name, use in zip(mech.independent_joints, report.torque_use_max):
            click.echo(f"  {name:<12} {100 * use:6.1f} %")
        click.echo(f"  -> {'every joint meets the peak loads' if report.force_capable else 'NOT force capable'}")
    check_task(mech)  # (after the summary, which shows the mobility and the task)
