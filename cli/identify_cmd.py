"""``haptic identify``: identify the device's dynamics from its own motion."""

from __future__ import annotations

import contextlib

import click

from haptic_pin import ConfigError
from haptic_pin.simulation import SimulationConfig, load_config

from ._common import SEED, Quantity, load_mechanism, mechanism_options
from ._output import result_folder

_DURATION = Quantity(0.0, 3600.0, "s", low_open=True)


@click.command()
@click.option(
    "--data",
    "data_file",
    type=click.Path(dir_okay=False),
    help="A real device's log (CSV: 't [s]', 'q.<joint> [rad]', 'tau.<joint> [N m]' per independent joint) "
    "instead of the simulated excitation; its last 30 % validates.",
)
@click.option(
    "--fixture",
    "fixture_file",
    type=click.Path(dir_okay=False),
    help="With --data: the device's pushes against a fixture (CSV: 'q.<joint> [rad]', 'tau.<joint> [N m]', "
    "'fx [N]', 'fy [N]', 'tx [N m]', 'ty [N m]', 'tz [N m]'; first row the reference) for the drive gains; "
    "without it the gains are taken as 1.",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False),
    help="TOML or JSON parameters of the simulated device (as for 'haptic simulate').",
)
@click.option("--duration", type=_DURATION, default=15.0, show_default=True, help="Excitation [s].")
@click.option("--validation-duration", type=_DURATION, default=10.0, show_default=True, help="Validation run [s].")
@click.option("--harmonics", type=int, default=4, show_default=True, help="Fourier harmonics per joint (>= 2).")
@click.option(
    "--period", type=Quantity(0.01, 600.0, "s"), default=5.0, show_default=True, help="Excitation period [s]."
)
@click.option(
    "--evaluations",
    type=click.IntRange(1, 10**6),
    default=600,
    show_default=True,
    help="Budget of the excitation optimiser.",
)
@click.option(
    "--bootstrap",
    type=click.IntRange(0, 1000),
    default=0,
    show_default=True,
    metavar="B",
    help="Repeat the simulated experiment B times on the identified model (new sensor noise and encoder "
    "count grids) for bias-corrected parameters and their sigma (docs/guide/identification.md; ~5 s of CPU "
    "a replicate; the guide's coverage used 10). 0: the least squares' HAC sigma. Not with --data.",
)
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seeds the excitation and the sensor noise.")
@click.option("--out", type=click.Path(), metavar="DIRECTORY", help="Result folder (default: new, timestamped).")
@click.option("--force", is_flag=True, help="Write into a non-empty --out folder.")
@click.option("--no-plots", is_flag=True, help="Write no figures.")
@click.option(
    "--json", "as_json", is_flag=True, help="Print report.json on stdout; files are then written only with --out."
)
@mechanism_options
def identify_cmd(
    data_file,
    fixture_file,
    config_file,
    duration,
    validation_duration,
    harmonics,
    period,
    evaluations,
    bootstrap,
    seed,
    out,
    force,
    no_plots,
    as_json,
    urdf,
    loops,
):
    """Identify the device's dynamics from its own motion: base parameters, friction, drive gains.

    Designs a Fourier excitation optimised for the condition number of the closed chain's base
    regressor, runs it on the simulated device (every imperfection of the config: heavier links,
    friction, drive-gain errors, quantised encoders, current limit) with a joint-space tracking
    law, pushes against a fixture to read the drive gains with the F/T sensor, fits (weighted
    least squares, physically consistent), and validates on a second trajectory. Writes
    model.json (use it with 'haptic simulate --model DIR'), report.txt/.json, the recorded log
    excitation.csv and the figures. Nothing is written when a step fails.
    """
    from haptic_pin.identification.experiment import read_fixture_csv, read_log_csv
    from haptic_pin.identification.pipeline import identify
    from haptic_pin.identification.report import IDENTIFY_FILES, report_table, summary_json, write_identification

    if not 2 <= harmonics <= 50:
        raise click.BadParameter(
            "must be in [2, 50] (the first harmonic is fixed by the start at rest)", param_hint="--harmonics"
        )
    if bootstrap == 1:
        raise click.BadParameter("0 (no bootstrap) or at least 2 replicates (a covariance needs two)",
                                 param_hint="--bootstrap")
    if bootstrap and data_file:
        raise click.UsageError("--bootstrap repeats the simulated experiment; a log given by --data cannot be "
                               "repeated (its trajectory and law are not known)")
    if fixture_file and not data_file:
        raise click.UsageError("--fixture goes with --data (the simulated device is pushed by itself)")
    config = load_config(config_file) if config_file else SimulationConfig()
    config = config.replace({"seed": seed})
    config, mech = load_mechanism(urdf, loops, None, config)
    if mech.n_ind != 5 and data_file is None:
        raise ConfigError(f"the simulated device needs five task dofs; this mechanism has {mech.n_ind}")
    data = read_log_csv(data_file, mech) if data_file else None
    fixture = read_fixture_csv(fixture_file, mech) if fixture_file else None
    # every input read and checked: the destination is checked (and its staging folder made) now
    folder = None if (as_json and out is None) else result_folder(out, force, "identify", IDENTIFY_FILES)

    with folder if folder is not None else contextlib.nullcontext():
        def progress(message):
            click.echo(f"identify: {message}", err=True)

        result = identify(
            config,
            mech,
            data=data,
            fixture=fixture,
            duration=duration,
            validation_duration=validation_duration,
            harmonics=harmonics,
            f0=1.0 / period,
            seed=seed,
            max_evaluations=evaluations,
            progress=progress,
            bootstrap=bootstrap,
        )
        written = [] if folder is None else write_identification(result, folder, plots=not no_plots)
    if as_json:
        click.echo(summary_json(result))
        return
    click.echo(report_table(result))
    click.echo("wall time: " + ", ".join(f"{k} {v:.1f} s" for k, v in result.wall_time.items()))
    if folder is not None:
        click.echo(f"{len(written)} files in {folder.path}/")
