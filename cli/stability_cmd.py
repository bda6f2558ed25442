"""``haptic stability``: two analyses, each a library report printed here -- the paper's 1-dof
readings (Sec. 5; :func:`haptic_pin.stability.analyse`) and the loop that runs (the predictive
analysis; :func:`haptic_pin.stability.running.analyse_running_loop`)."""

from __future__ import annotations

import contextlib
import dataclasses

import click
import numpy as np

from haptic_pin import ConfigError
from haptic_pin.stability import TABLE_1, analyse
from haptic_pin.stability.analysis import READINGS

from ._common import Quantity, backend_option, gain, load_mechanism, mechanism_options, to_json
from ._output import result_folder

_LOOP_ONLY = ("device_mass", "device_damping", "virtual_mass", "hand_stiffness", "hand_damping")


def _pose(ctx, param, value):
    """Comma-separated finite numbers (how many: the task's, checked by the analysis)."""
    if value is None:
        return None
    try:
        pose = [float(x) for x in value.split(",")]
    except ValueError:
        raise click.BadParameter(f"must be the task coordinates [m, rad] separated by commas, got {value!r}") from None
    if not np.all(np.isfinite(pose)):
        raise click.BadParameter(f"must be finite task coordinates [m, rad], got {value!r}")
    return pose


_help = {
    "stiffness": "Virtual stiffness k [N/m] (with --config: the x and y stiffness).  [default: 331]",
    "damping": "Virtual damping b [N s/m] (with --config: x and y).  [default: 0.4]",
}


@click.command()
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False),
    help="Analyse the loop that runs: the config of 'haptic simulate' (TOML/JSON), its device, "
    "instruments, hand and law in coupled mode.",
)
@click.option(
    "--pose",
    callback=_pose,
    metavar="X,Y,RX,RY,RZ",
    help="Operating pose [m, rad] of the loop that runs, one value per task row (the paper's x,y,rx,ry,rz; the "
    "delta's x,y,z) (default: the session's first sample 10 mm along the path, or 1 mm into a wall).",
)
@mechanism_options
@backend_option
@click.option(
    "--model",
    type=click.Choice(["paper", "physical", "reduced"]),
    default=None,
    help="1-dof reading: paper (Eq. 18), physical (Eq. 13 held by a hand), reduced (the loop that "
    "runs along one axis; implies the default config without --config).  [default: paper]",
)
@click.option("--stiffness", "k", type=Quantity(0.0, 1e9, "N/m"), help=_help["stiffness"])
@click.option("--virtual-damping", "b", type=Quantity(0.0, 1e6, "N s/m"), help=_help["damping"])
@click.option(
    "--virtual-mass",
    "virtual_mass",
    type=Quantity(0.0, 1e3, "kg"),
    help="Virtual mass m [kg] (paper/physical).  [default: 0.5]",
)
@click.option(
    "--device-mass",
    "device_mass",
    type=Quantity(1e-6, 1e3, "kg"),
    help="Device mass M [kg] (paper/physical).  [default: 0.27]",
)
@click.option(
    "--device-damping",
    "device_damping",
    type=Quantity(0.0, 1e6, "N s/m"),
    help="Device viscous friction B [N s/m] (paper/physical).  [default: 0.2]",
)
@click.option("--kp", type=gain("kp"), help="Proportional force gain K_p [-].  [default: 1000, or the config's]")
@click.option("--ki", type=gain("ki"), help="Integral force gain K_i [1/s].  [default: 100, or the config's]")
@click.option("--kd", type=gain("kd"), help="Derivative force gain K_d [s].  [default: 0, or the config's]")
@click.option(
    "--hand-stiffness", type=Quantity(0.0, 1e9, "N/m"), help="Hand stiffness [N/m] (physical).  [default: 200]"
)
@click.option("--hand-damping", type=Quantity(0.0, 1e6, "N s/m"), help="Hand damping [N s/m] (physical).  [default: 2]")
@click.option(
    "--sample-time",
    type=Quantity(1e-7, 1.0, "s"),
    help="Sampling period T [s] (with --config: 1 / rate).  [default: 0.001]",
)
@click.option("--delay", type=click.IntRange(0, 20), default=None, help="Command delay [samples].  [default: 0]")
@click.option(
    "--k-min", type=Quantity(0.0, 1e9, "N/m"), default=None, help="Sweep start [N/m].  [default: 1; 0 with --config]"
)
@click.option(
    "--k-max",
    type=Quantity(0.0, 1e9, "N/m", low_open=True),
    default=None,
    help="Sweep end, and the top of the k_max search with --config [N/m].  [default: 1e4; 2e4]",
)
@click.option("--points", type=click.IntRange(2, 100000), default=400, show_default=True, help="Sweep points.")
@click.option("--log/--linear", default=True, show_default=True, help="Log- or linearly spaced sweep.")
@click.option("--why", is_flag=True, help="Loop that runs: k_max with each element made ideal in turn.")
@click.option(
    "--convergence",
    is_flag=True,
    help="Loop that runs: k_max with 1, 2, 4 integrator steps and the exact ZOH of the linearised plant.",
)
@click.option(
    "--amplitude",
    type=Quantity(0.0, 1.0, "m", low_open=True),
    help="Loop that runs: k_max with the device's Coulomb friction for an oscillation of this swing at the tool [m] "
    "(describing function).",
)
@click.option("--zwidth", is_flag=True, help="Loop that runs: the stable (k, b) region; writes zwidth.png/.csv/.json.")
@click.option(
    "--b-max",
    type=Quantity(0.0, 1e6, "N s/m", low_open=True),
    default=20.0,
    show_default=True,
    help="Z-width: top of the virtual damping range [N s/m].",
)
@click.option(
    "--buzz-points",
    type=click.IntRange(0, 20),
    default=4,
    show_default=True,
    help="Z-width: the buzz on the hand, by short coupled runs (the hand pressing 2 mm in, then holding) at this "
    "many k x this many b points of the stable region, marked on zwidth.png against the pen-hold force-detection "
    "threshold (Israr, Choi & Tan 2006); 0: none.",
)
@click.option(
    "--workspace",
    is_flag=True,
    help="Loop that runs: k_max over the workspace's plane (the paper's path, or along a wall); writes "
    "stiffness_map.png/.npz.",
)
@click.option(
    "--grid", type=click.IntRange(2, 50), default=10, show_default=True, help="--workspace: grid points per axis."
)
@click.option(
    "--hand-set/--configured-hand",
    "hand_set",
    default=True,
    show_default=True,
    help="Loop that runs: k_max also for every hand of the published hand set of the config's grasp (its grips, "
    "the corners of its spread, the released handle; haptic_pin/data/hands.toml), naming the worst.",
)
@click.option("--out", type=click.Path(), metavar="DIRECTORY", help="Folder for the files (default: new, timestamped).")
@click.option("--force", is_flag=True, help="Write into a non-empty --out folder.")
@click.option("--no-plots", is_flag=True, help="Write no files.")
@click.option(
    "--json", "as_json", is_flag=True, help="Print the results as JSON (nothing else on stdout; files only with --out)."
)
def stability(config_file, pose, model, urdf, loops, backend, out, force, no_plots, as_json, **opts):
    """Stability of the force loop: the paper's 1-dof readings (Eq. 13-18) or the loop that runs.

    Without --config: the paper's Table 1 case (k = 331 N/m, b = 0.4 N s/m, K_p = 1000, K_i = 100,
    K_d = 0) in the 1-dof reading --model: the characteristic polynomial, the Routh array,
    stability at the paper's 331 and 2483 N/m, the stable range of k in continuous time and
    sampled at --sample-time with --delay; figures: root locus, k sweep, step response,
    stability map.

    With --config (or --model reduced, --why, --convergence, --zwidth, --workspace, --urdf/--loops):
    the loop that 'haptic simulate --mode coupled' runs, linearised at a pose (every task row and
    joint, the law with its filters, the hand, the hold and delay): k_max of the translational
    stiffness, the unstable mode, and what limits it. Another mechanism (--urdf/--loops, e.g.
    examples/delta/delta.toml) takes a --config for its task, e.g. a wall.
    """
    loop_that_runs = (any(x is not None for x in (config_file, urdf, loops, pose)) or model == "reduced"
                      or any(opts[f] for f in ("why", "convergence", "zwidth", "workspace")))
    lo, hi = opts["k_min"], opts["k_max"]
    if lo is not None and hi is not None and lo >= hi:
        raise click.BadParameter(f"--k-min ({lo}) must be below --k-max ({hi})", param_hint="--k-min")
    files = (not no_plots) and (out is not None or not as_json)
    if loop_that_runs:
        config, mech = load_mechanism(urdf, loops, backend, _loop_config(config_file, opts))
        if pose is not None and len(pose) != mech.task.n:
            raise click.BadParameter(
                f"must be {mech.task.n} task coordinates {','.join(mech.task.axes)} [m, rad], got {len(pose)} numbers",
                param_hint="--pose",
            )
        _loop_that_runs(config, config_file, mech, pose, model, out, force, files, as_json, opts)
    else:
        _paper_readings(model or "paper", out, force, files, as_json, opts)


# ---------------------------------------------------------------------------- the paper's 1-dof readings
def _paper_readings(model, out, force, files, as_json, o):
    k_min = 1.0 if o["k_min"] is None else o["k_min"]
    k_max = 1e4 if o["k_max"] is None else o["k_max"]
    if k_min <= 0 and o["log"]:
        raise click.BadParameter("must be > 0 for a log sweep", param_hint="--k-min")
    if k_min >= k_max:
        raise click.BadParameter(f"--k-min ({k_min}) must be below --k-max ({k_max})", param_hint="--k-min")
    pick = lambda name, default: default if o[name] is None else o[name]  # noqa: E731
    fields = {"device_mass": "M", "device_damping": "B", "virtual_mass": "m", "b": "b", "k": "k", "kp": "Kp",
              "ki": "Ki", "kd": "Kd", "hand_stiffness": "k_hand", "hand_damping": "b_hand"}  # option: parameter
    p = TABLE_1.with_(**{field: o[name] for name, field in fields.items() if o[name] is not None})
    sample_time, delay = pick("sample_time", 1e-3), pick("delay", 0)
    # the folder is checked (and staged) before computing; a Ctrl-C or a failure leaves nothing
    folder = result_folder(out, force, "stability", _output().READINGS_FILES) if files else None
    with folder if folder is not None else contextlib.nullcontext():
        report = analyse(p, model, sample_time, delay, (k_min, k_max), o["points"], o["log"])
        if folder is not None:
            with folder.writing() as staging:
                _output().write_readings_figures(staging, p, report, k_min, k_max)
    if as_json:
        click.echo(to_json(report.to_dict() | {"figures": None if folder is None else str(folder.path)}))
        return
    click.echo(f"1-dof force loop, {model} model, k = {p.k:g} N/m")
    click.echo(f"assumes: {READINGS[model]}")
    click.echo(
        f"characteristic polynomial (s^n .. s^0): {np.array2string(report.characteristic_polynomial, precision=6)}"
    )
    click.echo("Routh array:")
    for i, row in enumerate(report.routh_array):
        click.echo(f"  s^{len(report.routh_array) - 1 - i}: " + "  ".join(f"{x:12.6g}" for x in row))
    click.echo(f"sign changes {report.sign_changes}: {'stable' if report.stable else 'NOT stable'} at k = {p.k:g} N/m")
    for k_, v in report.claims.items():
        click.echo(
            f"k = {k_:g} N/m: continuous {'stable' if v['continuous'] else 'UNSTABLE'}, "
            f"sampled {'stable' if v['sampled'] else 'UNSTABLE'}"
        )
    click.echo(f"continuous time: {_range_text(report.interval_continuous, p.k)}")
    if report.interval_continuous is not None and report.interval_continuous[1] is None:
        click.echo(f"  ({report.k_max_continuous_reason})")
    click.echo(f"sampled (T = {sample_time:g} s, delay {delay}): {_range_text(report.interval_sampled, p.k, 1e8)}")
    fmt = lambda v: "unbounded" if v is None else f"{v:.6g} N/m"  # noqa: E731
    click.echo(f"k_max continuous: {fmt(report.k_max_continuous)}")
    click.echo(
        f"k_max sampled (T = {sample_time:g} s, delay {delay}): "
        f"{'above 1e8 N/m' if report.k_max_sampled is None else fmt(report.k_max_sampled)}"
    )
    if report.k_max_continuous == 0.0 or report.k_max_sampled == 0.0:
        click.echo("  (k_max = 0: unstable just above k = 0; a stable range above it is given on the lines above)")
    if folder is not None:
        click.echo(f"figures in {folder.path}/")


def _range_text(interval, k, top=None):
    if interval is None:
        return f"UNSTABLE at k = {k:g} N/m"
    low, high = interval
    high_text = f"{high:.6g} N/m" if high is not None else ("above 1e8 N/m" if top else "unbounded")
    return f"stable for k from {low:.6g} to {high_text} (around k = {k:g} N/m)"


# ---------------------------------------------------------------------------- the loop that runs
def _loop_config(config_file, o):
    from haptic_pin.simulation import SimulationConfig, load_config

    given = [name for name in _LOOP_ONLY if o[name] is not None]
    if given:
        flags = ", ".join("--" + g.replace("_", "-") for g in given)
        raise ConfigError(
            f"{flags}: options of the 1-dof paper/physical readings; the loop that runs takes its "
            "device and hand from --config"
        )
    config = load_config(config_file) if config_file else SimulationConfig()
    changes = {"mode": "coupled"}
    if config.control == "both":
        changes["control"] = "closed"
    if o["k"] is not None or o["b"] is not None:  # the translational stiffness and damping (rotations kept)
        env = config.environment
        k = env.translational_gains()[0] if o["k"] is None else o["k"]
        config = dataclasses.replace(config, environment=env.with_gains(k, o["b"]))
    gains = {name: o[name] for name in ("kp", "ki", "kd") if o[name] is not None}
    if gains:
        changes["controller"] = gains
    if o["delay"] is not None:
        changes["device"] = {"delay": o["delay"]}
    if o["sample_time"] is not None:
        changes["rate"] = 1.0 / o["sample_time"]
    if not config.device.zero_order_hold:
        changes.setdefault("device", {})["zero_order_hold"] = True
    return config.replace(changes)


def _loop_that_runs(config, config_file, mech, pose, model, out, force, files, as_json, o):
    if config_file is None and not mech.task.is_paper:
        raise ConfigError(
            f"the default config is the paper device's (five task rows, the urethra path): give a --config for the "
            f"task {', '.join(mech.task.axes)} (e.g. examples/delta/delta_sim.toml)"
        )
    if o["workspace"] and config.environment.type not in ("urethra", "wall"):
        raise ConfigError(
            f"--workspace maps k_max along the paper's urethra path or over a wall; not a {config.environment.type} "
            "(--zwidth and --pose work on any environment)"
        )
    k_range = (0.0 if o["k_min"] is None else o["k_min"], 2e4 if o["k_max"] is None else o["k_max"])
    folder = result_folder(out, force, "stability", _output().LOOP_FILES) if files else None
    with folder if folder is not None else contextlib.nullcontext():
        # (imported here: the simulator, which the 1-dof readings do without)
        from haptic_pin.stability.running import analyse_running_loop

        say = None if as_json else (lambda message: click.echo(f"  {message}", err=True))
        report = analyse_running_loop(
            config, mech, pose, k_range, reduced_details=model == "reduced", why=o["why"],
            convergence=o["convergence"], amplitude=o["amplitude"], b_max=o["b_max"] if o["zwidth"] else None,
            buzz_points=o["buzz_points"], hand_set=o["hand_set"], workspace_grid=o["grid"] if o["workspace"] else None,
            progress=say)
        if folder is not None:
            with folder.writing() as staging:
                _output().write_loop_files(staging, report)
    if as_json:
        click.echo(to_json(report.to_dict() | {"figures": None if folder is None else str(folder.path)}))
        return
    click.echo("\n".join(_loop_lines(report) + ([f"files in {folder.path}/"] if folder else [])))


def _output():
    """haptic_pin.stability.output, imported when files are written (it imports matplotlib)."""
    from haptic_pin.stability import output

    return output


def _loop_lines(report) -> list[str]:
    """The loop that runs' report as text."""
    from haptic_pin.stability.prediction import describe_mode  # (the simulator: see _loop_that_runs)

    prediction, k_range, task = report.prediction, report.k_range, report.task
    point = prediction.operating_point
    fmt = lambda v: "none in range" if v is None else f"{v:.5g} N/m"  # noqa: E731
    pose_text = ", ".join(f"{x:.4g}" for x in point.pose)
    config = report.config
    urethra = config.environment.type == "urethra"
    stiffness = "x and y stiffness" if urethra else f"the {config.environment.type}'s stiffness"
    normal = "the path's normal" if urethra else f"the {config.environment.type}'s normal"
    lines = [
        f"the loop that runs: coupled mode, {report.law}, {config.rate:g} Hz, delay {config.device.delay}",
        f"pose [{', '.join(task.axes)}] = [{pose_text}] ({point.source}), the hand holding still",
        "small-signal model: " + "; ".join(prediction.linearised.assumptions),
        f"k = {prediction.k_configured:g} N/m (configured): {'stable' if prediction.stable else 'UNSTABLE'}, "
        f"spectral radius {prediction.spectral_radius:.6f}",
    ]
    if prediction.k_max_sampled is None:
        lines.append(f"k_max sampled: stable to the top of the range ({k_range[1]:g} N/m)")
    elif prediction.k_max_sampled <= k_range[0]:
        mode = prediction.unstable_mode
        lines.append(
            f"k_max sampled: UNSTABLE at every k from {k_range[0]:g} N/m "
            f"({describe_mode(mode, config.rate)}, largest on {mode['axis']} relative to full scale)"
        )
    else:
        mode = prediction.unstable_mode
        lines.append(
            f"k_max sampled: {prediction.k_max_sampled:.5g} N/m ({stiffness}; searched "
            f"{k_range[0]:g}-{k_range[1]:g} N/m)"
        )
        lines.append(
            f"  just above: a {mode['frequency']:.4g} Hz mode, largest on {mode['axis']} relative to full scale, "
            f"|z| = {mode['abs_z']:.7g} per sample"
        )
    lines.append(f"1-dof reduction along {normal} (--model reduced): k_max {fmt(report.k_max_reduced)}")
    if (r := report.reduced_routh) is not None:
        lines.append("  continuous-time Routh array at the configured k:")
        for i, row in enumerate(r.array):
            lines.append(f"    s^{len(r.array) - 1 - i}: " + "  ".join(f"{x:12.6g}" for x in row))
        lines.append(f"  continuous time: {'stable' if r.stable else 'UNSTABLE'} ({r.sign_changes} sign changes)")
    if (c := report.coulomb) is not None:
        lines.append(
            f"with the Coulomb friction, a {1e3 * c['amplitude']:g} mm swing at the tool (describing function): "
            f"k_max {fmt(c['k_max_sampled'])} (larger swings: lower, down to the line above)"
        )
    if report.why is not None:
        lines.append("what limits k_max (each element made ideal in turn):")
        lines += [f"  {row['element']:42s} {fmt(row['k_max_sampled'])}" for row in report.why]
    if report.convergence is not None:
        lines.append("integrator convergence:")
        lines += [f"  {row['integrator']:42s} {fmt(row['k_max_sampled'])}" for row in report.convergence]
    if (z := report.zwidth) is not None:
        lines.append(
            f"Z-width: k_max {fmt(_none(z.k_max_sampled[0]))} at b = 0 to {fmt(_none(z.k_max_sampled[-1]))} "
            f"at b = {z.b[-1]:g} N s/m; passive only below {max(0.0, z.k_max_passive[0]):.3g} N/m"
        )
    if report.buzz is not None:
        lines.append(_buzz_line(report.buzz))
    if (m := report.workspace) is not None:
        lines.append(
            f"workspace ({len(m.xs)} x {len(m.ys)} poses over {', '.join(m.coordinates)}): the stiffest wall stable "
            f"everywhere {m.minimum:.5g} N/m"
        )
    if report.hand_set is not None:
        lines += _hand_set_lines(report.hand_set)
    lines.append(
        "(the paper's readings: haptic stability --model paper|physical; they leave out this law's "
        "feed-forward, filters and the hand's mass)"
    )
    return lines


def _none(x):
    return None if not np.isfinite(x) else float(x)


def _hand_k_max(case, k_range) -> str:
    if case.error is not None:
        return "not analysable: " + case.error
    if case.k_max_sampled is None:
        return f"stable to {k_range[1]:g} N/m (the top of the range)"
    mode = case.mode or {}
    where = f" ({mode.get('frequency', float('nan')):.3g} Hz mode on {mode.get('axis')})" if mode else ""
    if case.k_max_sampled <= k_range[0]:
        return "UNSTABLE at every k" + where
    return f"k_max {case.k_max_sampled:.5g} N/m" + where


def _hand_set_lines(hand_set) -> list[str]:
    """The hand set's table: every case, the worst, the released handle's drift."""
    k_range = hand_set.k_range
    kinds = [c.kind for c in hand_set.cases]
    lines = [
        f"over the hand set ({hand_set.grasp} grasp, haptic_pin/data/hands.toml: {kinds.count('grip')} grips, "
        f"{kinds.count('corner')} corners of the published spread, the released handle):"
    ]
    lines += [f"  {c.name:54s} {_hand_k_max(c, k_range)}" for c in hand_set.cases]
    worst = hand_set.worst
    lines.append(f"worst over the hand set: {worst.name}: {_hand_k_max(worst, k_range)}")
    drift = hand_set.drift
    if drift["rows"]:
        rows = ", ".join(drift["rows"])
        rate = max(float(np.max(drift["rate"])), 0.0)
        clamp = float(np.min(drift["time_to_clamp"]))
        lines.append(
            f"the handle released, the integral winds up on the sensor's bias along {rows}, which nothing holds: "
            f"{rate:.3g} N/s, at its clamp in {clamp:.3g} s (the analysis leaves the bias out)"
        )
    return lines




def _buzz_line(buzz) -> str:
    """One line: where the stable region's short runs buzz above the detection threshold."""
    ran = buzz.simulated & ~buzz.diverged & np.isfinite(buzz.ratio)
    text = (f"Z-width buzz (coupled runs, the hand pressing {1e3 * buzz.depth:g} mm in over {buzz.ramp:g} s, read over "
            f"a {buzz.hold:g} s hold): {int(buzz.simulated.sum())} of {buzz.simulated.size} points stable by the "
            "analysis were run")
    if buzz.diverged.any():
        text += f", {int(buzz.diverged.sum())} diverged"
    if ran.any():
        felt = buzz.perceptible
        levels = 20.0 * np.log10(buzz.ratio[ran])
        text += (f"; the buzz on the hand is felt at {int(felt.sum())} of {int(ran.sum())} "
                 f"({levels.min():.0f} to {levels.max():.0f} dB over {buzz.threshold})")
    return text
