"""``haptic simulate``: open- and closed-loop force control of the device against a session."""

from __future__ import annotations

import contextlib
import sys

import click

from haptic_pin.control import LAWS
from haptic_pin.design import check_task
from haptic_pin.environment import FULL_SCALE
from haptic_pin.simulation import (
    PATTERNS,
    SimulationConfig,
    load_config,
    make_session,
    progress_total,
    simulate,
    summary_json,
    write_results,
)
from haptic_pin.simulation.metrics import steady_window_start

from ._common import (
    SEED,
    Quantity,
    backend_option,
    gain,
    identified_law,
    load_mechanism,
    mechanism_options,
    model_option,
)
from ._output import result_folder


class DivergedRun(click.ClickException):
    """A coupled run that left the workspace or blew up: exit code 3 (results still written)."""

    exit_code = 3


@click.command()
@click.option(
    "--control",
    type=click.Choice([*LAWS, "both"]),
    default=None,
    help="Control law: open loop (Eq. 9), closed-loop PI(D) (Eq. 12), or both.  [default: both]",
)
@click.option(
    "--mode",
    type=click.Choice(["replay", "coupled"]),
    default=None,
    help="replay: the hand imposes the recorded motion (the paper's test); coupled: the hand is a "
    "mass-spring-damper and the device's dynamics are integrated.  [default: replay]",
)
@click.option(
    "--duration",
    type=Quantity(0.0, 3600.0, "s", low_open=True),
    help="Session length [s] (a generated one: at least 0.1 s); cuts a --session file (with a warning).  "
    "[default: 10 s generated, a file whole]",
)
@click.option(
    "--session",
    "session_file",
    type=click.Path(dir_okay=False),
    help="Session CSV (columns t,x,y,rx,ry,rz in s, m, rad) instead of the generated one.",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False),
    help="TOML or JSON file of parameters (sections as in summary.json's 'parameters'; a summary.json works).",
)
@click.option("--kp", type=gain("kp"), help="Proportional gain K_p [-].  [default: 0.5]")
@click.option("--ki", type=gain("ki"), help="Integral gain K_i [1/s].  [default: 200]")
@click.option("--kd", type=gain("kd"), help="Derivative gain K_d [s].  [default: 0]")
@click.option(
    "--sensor-noise",
    type=Quantity(0.0, 100.0, "N"),
    help="F/T sensor noise std on the force axes [N]; the torque axes get the same fraction of "
    "their full scale.  [default: 0.018]",
)
@click.option(
    "--seed", type=SEED, help="Seed of the generated session and the sensor noise.  [default: 0]"
)
@click.option("--rate", type=Quantity(1.0, 1e6, "Hz"), help="Control rate [Hz].  [default: 1000]")
@click.option("--out", type=click.Path(), metavar="DIRECTORY", help="Result folder (default: new, timestamped).")
@click.option("--force", is_flag=True, help="Write into a non-empty --out folder.")
@click.option("--no-plots", is_flag=True, help="Write no figures.")
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print summary.json on stdout (nothing else there); files are then written only with --out.",
)
@mechanism_options
@model_option
@backend_option
def simulate_cmd(
    control,
    mode,
    duration,
    session_file,
    config_file,
    kp,
    ki,
    kd,
    sensor_noise,
    seed,
    rate,
    out,
    force,
    no_plots,
    as_json,
    urdf,
    loops,
    model_dir,
    backend,
):
    """Force control of the haptic device against a testing session (Figs. 5-10).

    With no options: a generated 10 s session at 1 kHz, open and closed loop, replay mode, the
    default device imperfections (10 % heavier links, friction, drive-gain errors, encoder
    quantisation, sensor noise and bias, zero-order hold). Prints the force-error table and
    writes summary.json, the time series (CSV, NPZ) and the figures into a new folder under
    ./haptic-results/. Options override the --config file, which overrides the defaults.
    """
    config = load_config(config_file) if config_file else SimulationConfig()
    overrides: dict = {}
    for key, value in (("control", control), ("mode", mode), ("seed", seed), ("rate", rate)):
        if value is not None:
            overrides[key] = value
    session = {}
    if duration is not None:
        session["duration"] = duration
    if session_file is not None:
        session["file"] = session_file
    if session:
        overrides["session"] = session
    gains = {k: v for k, v in (("kp", kp), ("ki", ki), ("kd", kd)) if v is not None}
    if gains:
        overrides["controller"] = gains
    config, mech = load_mechanism(urdf, loops, backend, config)
    check_task(mech)
    full_scale = FULL_SCALE if mech.task.is_paper else mech.task.full_scale
    if sensor_noise is not None:
        fraction = sensor_noise / full_scale[0]  # the same fraction of every axis' full scale
        overrides["sensor"] = {"noise": [fraction * fs for fs in full_scale.tolist()]}
    config = config.replace(overrides)
    extra = identified_law(model_dir, mech, config, coupled=config.mode == "coupled")
    # the destination is checked (and its staging folder made) before the run is computed
    folder = None if (as_json and out is None) else result_folder(out, force, "simulate", PATTERNS)
    with folder if folder is not None else contextlib.nullcontext():
        session = make_session(config, mech.task)
        if config.mode == "coupled":  # (replay: the library warns by the force loop's Jury test)
            from haptic_pin.stability.predictive import stability_warning

            warning = stability_warning(config, mech)
            if warning:
                click.echo(f"Warning: {warning}; running it anyway", err=True)
        total = progress_total(config, session)
        # a progress bar (on stderr) for runs longer than about a second
        show = total > 3000 and sys.stderr.isatty()
        if show:
            with click.progressbar(length=total, label="simulating", file=sys.stderr, show_eta=True) as bar:
                result = simulate(config, mech, session, progress=bar.update, **extra)
        else:
            result = simulate(config, mech, session, **extra)
        written = [] if folder is None else write_results(result, folder, plots=not no_plots)
    if as_json:
        click.echo(summary_json(result))
    else:
        _table(result)
        if folder is not None:
            click.echo(f"{len(written)} files in {folder.path}/")
    diverged = [
        f"{name} at t = {loop.diverged_at:.3f} s" for name, loop in result.loops.items() if loop.diverged_at is not None
    ]
    if diverged:
        raise DivergedRun(
            f"the {result.config.mode} run diverged ({', '.join(diverged)}: the device left the workspace or its "
            "joint limits); metrics over the run are NaN"
        )


def _table(result) -> None:
    c = result.config
    click.echo(
        f"{c.mode} mode, {result.session.duration:g} s session ({result.session.source}) at {c.rate:g} Hz, "
        f"K_p = {c.controller.kp:g}, K_i = {c.controller.ki:g} 1/s, K_d = {c.controller.kd:g} s"
    )
    start = steady_window_start(result.time, c.steady_start)
    window = f"t >= {start:g} s" if start > 0 else f"the whole run: it is shorter than {1:g} s"
    click.echo(f"force error F_T - F_des per axis (steady window {window}); % of full scale")
    header = f"{'':12}{'axis':>5}{'rms':>12}{'max |e|':>12}{'steady mean':>13}{'% FS':>9}{'noise':>11}"
    click.echo(header)
    for name, loop in result.loops.items():
        axes = result.task.wrench_axes
        for axis in axes:
            m = loop.metrics[axis]
            unit = "N" if result.task.rows[result.task.index(axis)].kind == "translation" else "N m"
            click.echo(
                f"{name if axis == axes[0] else '':12}{axis:>5}{m['rms']:>12.4g}{m['max_abs']:>12.4g}"
                f"{m['steady_mean']:>13.4g} {m['steady_mean_percent_fs']:>8.2f}{m['noise_rms']:>11.3g} {unit}"
            )
        if loop.diverged_at is not None:
            click.echo(f"{'':12}diverged at t = {loop.diverged_at:.3f} s (left the workspace)")
        layer = loop.passivity_metrics()
        if layer is not None:
            added = layer["added_rms"] or {}
            click.echo(
                f"{'':12}passivity layer: damped {100 * layer['active_fraction']:.1f} % of the samples, added RMS "
                f"fx {added.get('fx', float('nan')):.3g} N, fy {added.get('fy', float('nan')):.3g} N; observed energy "
                f"min {1e3 * layer['min_energy']:.3g} mJ, final {1e3 * layer['final_energy']:.3g} mJ"
            )
            if "not_passive_samples" in layer:
                click.echo(
                    f"{'':12}not passive on {layer['not_passive_samples']} samples "
                    f"({100 * layer['not_passive_fraction']:.1f} %: damping at its limit or the port still; worst "
                    f"deficit left {1e3 * layer['max_shortfall']:.3g} mJ); observer drift bound "
                    f"{1e3 * layer['drift_bound']:.3g} mJ"
                    + (f", true drift {1e3 * layer['drift']:.3g} mJ (true port energy min "
                       f"{1e3 * layer['true_min_energy']:.3g} mJ)" if "drift" in layer else "")
                )
        saturated = float(loop.saturated.mean())
        if saturated > 0:
            click.echo(f"{'':12}drives saturated (current limit) {100 * saturated:.1f} % of the time")
    _rendering_table(result)
    click.echo("wall time: " + ", ".join(f"{k} {v:.2f} s" for k, v in result.wall_time.items()))


def _rendering_table(result) -> None:
    """What the hand feels besides the RMS error (the loops' ``rendering``, same steady window)."""
    first = next(iter(result.loops.values())).rendering
    if not first:
        return
    click.echo(
        "rendered quality (steady window): the error above 30 and 100 Hz; the buzz on the hand F_T: its peak above "
        f"30 Hz, that peak's amplitude; the handle's displacement: its loudest one-third-octave band over "
        f"{first['threshold']} (x threshold; > 1 is felt; coupled mode, with the configured hand)"
    )
    click.echo(
        f"{'':12}{'axis':>5}{'>30Hz rms':>12}{'>30Hz p2p':>12}{'>100Hz rms':>12}{'>100Hz p2p':>12}{'buzz Hz':>9}"
        f"{'amplitude':>11}{'x threshold':>13}"
    )
    fmt = lambda v: f"{'-':>13}" if v is None else f"{v:>13.3g}"  # noqa: E731
    for name, loop in result.loops.items():
        axes = result.task.wrench_axes
        for axis in axes:
            m = loop.rendering["axes"][axis]
            click.echo(
                f"{name if axis == axes[0] else '':12}{axis:>5}{m['hf30_rms']:>12.4g}{m['hf30_p2p']:>12.4g}"
                f"{m['hf100_rms']:>12.4g}{m['hf100_p2p']:>12.4g}{m['buzz_frequency']:>9.0f}{m['buzz_amplitude']:>11.3g}"
                f"{fmt(m['buzz_ratio'])}"
            )
        r = loop.rendering
        felt = "" if r["buzz_axis"] is None else (
            f"buzz {r['buzz_ratio']:.3g} x the threshold on {r['buzz_axis']} "
            f"({'perceptible' if r['buzz_ratio'] > 1 else 'below it'}); ")
        if r.get("hand") is None:  # (a replay: the handle follows the imposed motion)
            felt = "buzz unknown (replay: the hand imposes the motion; --mode coupled reads it); "
        saturated = 100 * r["steady_saturated_fraction"]
        click.echo(f"{'':12}{felt}at the current limit {saturated:.1f} % of the steady window")
