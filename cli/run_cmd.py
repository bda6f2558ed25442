"""``haptic run``: the config's law in a real-time loop against a device."""

from __future__ import annotations

import contextlib
import sys

import click

from haptic_pin.realtime.run import MAX_RATE

from ._common import SEED, Quantity, identified_law, load_mechanism, mechanism_options, model_option
from ._output import result_folder


@click.command()
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False),
    help="TOML or JSON file of parameters (as for 'haptic simulate'): the law, its rate, the simulated device, "
    "the loop's [realtime] settings.",
)
@click.option(
    "--device",
    default="sim",
    show_default=True,
    help="The device: 'sim' (the config's simulated device, coupled mode, in a process of its own), "
    "'log:FOLDER' (a 'haptic run' result folder replayed) or 'plugin:LIB.so[:ARGS]' (an adapter library).",
)
@click.option(
    "--duration", type=Quantity(0.0, 3600.0, "s", low_open=True),
    help="Run length [s] (a generated session: at least 0.1 s).  [default: the config's, 10 s]"
)
@click.option(
    "--rate", type=Quantity(1.0, MAX_RATE, "Hz"), help="Control rate [Hz].  [default: the config's, 1000 Hz]"
)
@click.option("--control", type=click.Choice(["open", "closed"]), help="The law (when the config says both).")
@click.option("--seed", type=SEED, help="Seed of the simulated device's sensor noise.  [default: the config's, 0]")
@click.option("--out", type=click.Path(file_okay=False), help="Result folder (default: new, timestamped).")
@click.option("--force", is_flag=True, help="Replace a previous run's files in --out (never files it did not write).")
@click.option("--no-plots", is_flag=True, help="Write no figures.")
@click.option("--json", "as_json", is_flag=True, help="Print summary.json on stdout (nothing else there).")
@click.option(
    "--cpu", type=click.IntRange(0, 4095), help="The loop's CPU.  [default: realtime.cpu, else the last one allowed]"
)
@click.option(
    "--priority", type=click.IntRange(0, 99),
    help="The loop's SCHED_FIFO priority (0: the normal scheduler).  [default: realtime.priority, 80]",
)
@click.option(
    "--device-timeout", type=Quantity(0.0, 10.0, "s", low_open=True),
    help="[s] after a period's instant without the device's sample: the run stops.  "
    "[default: realtime.device_timeout, 0.01]",
)
@click.option(
    "--max-misses", type=click.IntRange(0, 10**9),
    help="Missed deadlines in a row beyond which the run stops.  [default: realtime.max_misses, 10]",
)
@click.option(
    "--max-saturated", type=Quantity(0.0, 3600.0, "s"),
    help="[s] in a row of a command beyond the drives' torque limit beyond which the run stops.  "
    "[default: realtime.max_saturated, 0.25]",
)
@mechanism_options
@model_option
def run_cmd(config_file, device, duration, rate, control, seed, out, force, no_plots, as_json, cpu, priority,
            device_timeout, max_misses, max_saturated, urdf, loops, model_dir):
    """Run the config's law in real time against a device, with its deadlines measured.

    The law (encoders' filters, the open-loop or PI(D) law with its model, passivity layer and
    observers, as 'haptic simulate' runs it; with --model on the identified model and its drive
    compensation, as 'haptic simulate --mode coupled --model' runs it) runs in compiled code on a
    thread of its own at the configured rate: absolute deadlines on the monotonic clock, SCHED_FIFO
    and one CPU where the system allows it (else a warning), memory locked. With --device sim, the
    same config's device, hand and environment run in a process of their own; without a missed
    deadline the run repeats 'haptic simulate --mode coupled' period for period. Writes summary.json
    (deadline statistics: misses, lateness, jitter, compute time), the time series and the figures.

    A watchdog ends the run on Ctrl-C, SIGTERM, a device that stops answering, a non-finite
    reading or command, a saturated command or missed deadlines beyond their bounds: zero torque
    first, then the device disabled, then the results so far written with the reason. Exit code
    0 complete, 4 stopped by the watchdog, 130 by SIGINT, 143 by SIGTERM.
    """
    from haptic_pin.config import SimulationConfig, load_config
    from haptic_pin.device import open_device
    from haptic_pin.realtime import PATTERNS, default_cpus, run_realtime, write_realtime_results
    from haptic_pin.realtime.run import check_run, law_of
    from haptic_pin.stability.predictive import stability_warning

    config = load_config(config_file) if config_file else SimulationConfig()
    given = {"rate": rate, "seed": seed, "session": {"duration": duration},
             "realtime": {"cpu": cpu, "priority": priority, "device_timeout": device_timeout, "max_misses": max_misses,
                          "max_saturated": max_saturated}}
    config = config.replace(_given(given))
    law = law_of(config, control)
    config, mech = load_mechanism(urdf, loops, None, config)  # (--urdf/--loops, else the config's [mechanism])
    model = identified_law(model_dir, mech, config.replace({"control": law}), coupled=True)  # (the device moves)
    options = config.realtime
    device_cpu = default_cpus()[1] if options.cpu is None else options.cpu
    dev = open_device(device, config, mech, law, cpu=device_cpu, priority=max(options.priority - 10, 0))
    prepared = check_run(config, mech, dev, law, **model)  # (every check before the folder and the device start)
    warning = stability_warning(config.replace({"mode": "coupled", "control": law}), mech)  # (as simulate warns)
    if warning:
        click.echo(f"Warning: {warning}; running it anyway", err=True)
    folder = None if (as_json and out is None) else result_folder(out, force, "run", PATTERNS)
    with folder if folder is not None else contextlib.nullcontext():
        show = sys.stderr.isatty() and not as_json
        if show:
            with click.progressbar(length=prepared.periods, label="running", file=sys.stderr) as bar:
                result = run_realtime(config, mech, dev, law, progress=bar.update, prepared=prepared)
        else:
            result = run_realtime(config, mech, dev, law, prepared=prepared)
        written = [] if folder is None else write_realtime_results(result, folder, plots=not no_plots)
    if as_json:
        from haptic_pin._json import to_json

        click.echo(to_json(result.summary()))
    else:
        _report(result)
        if folder is not None:
            click.echo(f"{len(written)} files in {folder.path}/")
    if not result.completed:  # (the reason on stderr, one line; the exit code by the stop)
        click.echo(f"Error: {result.stop['reason']}", err=True)
        click.get_current_context().exit(result.exit_code)


def _given(options: dict) -> dict:
    """The options given on the command line as config overrides (those not given left out)."""
    out = {}
    for key, value in options.items():
        value = _given(value) if isinstance(value, dict) else value
        if value not in (None, {}):
            out[key] = value
    return out


def _report(result) -> None:
    s = result.statistics
    lateness, compute, jitter = s["lateness_us"], s["compute_us"], s["jitter_us"]

    def us(table, key):
        return "n/a" if table[key] is None else f"{table[key]:.1f}"

    setup = result.setup
    granted = ", ".join(f"{name} {'yes' if setup[key] else 'NO'}" for key, name in
                        (("fifo", "SCHED_FIFO"), ("affinity", f"CPU {setup['cpu']}"), ("locked_memory", "mlock")))
    load = result.load.get("before", [float("nan")] * 3)
    click.echo(f"{result.law} loop at {result.rate:g} Hz on the {result.device.name} device, {s['commanded']} periods "
               f"({granted}; load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")
    click.echo(f"deadline misses {s['misses']} ({100 * (s['miss_fraction'] or 0):.3f} %, deadline "
               f"{s['deadline_us']:.0f} us), skipped {s['skipped']}")
    click.echo(f"lateness p50 {us(lateness, 'p50')} p99 {us(lateness, 'p99')} p99.9 {us(lateness, 'p99.9')} max "
               f"{us(lateness, 'max')} us; jitter p99 {us(jitter, 'p99')} us; law compute p50 {us(compute, 'p50')} "
               f"p99 {us(compute, 'p99')} us")
    if result.loop is not None and result.loop.metrics:
        rms = ", ".join(f"{a} {result.loop.metrics[a]['rms']:.3g}" for a in result.task.wrench_axes)
        click.echo(f"force error rms (F_T - F_des): {rms}")
