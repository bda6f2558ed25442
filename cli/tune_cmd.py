"""``haptic tune``: gains and filters for a target stiffness, from the loop that runs."""

from __future__ import annotations

import os
from pathlib import Path

import click
import numpy as np

from haptic_pin import ConfigError

from ._common import Quantity, backend_option, load_mechanism, mechanism_options, to_json


@click.command()
@click.option(
    "--target",
    type=Quantity(0.0, 1e7, "N/m", low_open=True),
    required=True,
    help="The wall to render [N/m] (the environment's translational stiffness: the paper's x and y, a wall's), "
    "e.g. 2483 (the paper's bone), 331, or 3000 / 5000 (CHAI3D's Falcon / omega presets) on the delta.",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False),
    help="Base config (TOML/JSON as for 'haptic simulate'): its device, instruments, hand and rate are kept.",
)
@click.option("--delay", type=click.IntRange(0, 20), default=None, help="Command delay [samples] to tune for.")
@click.option(
    "--margin",
    type=Quantity(0.0, 100.0, low_open=True),
    default=1.25,
    show_default=True,
    help="Stability margin: k_max >= margin x target.",
)
@click.option(
    "--robust",
    is_flag=True,
    help="The margin must hold for device mass +-20 % and friction x0-2, and for every hand of the published hand "
    "set (the grips, the spread's corners, the released handle; haptic_pin/data/hands.toml), and the chosen law "
    "is run coupled at every hand of the set. (The released handle is always checked.)",
)
@click.option(
    "--device-options",
    is_flag=True,
    help="When no law renders the target on the device as configured, tune again on the device changed one way "
    "at a time (F/T sensor bandwidth, finer encoders, a faster control rate, a physical joint damper), then two at "
    "a time, and write the first that renders it (implies --robust and --allow-damping).",
)
@click.option(
    "--buzz-limit",
    type=Quantity(0.0, 1e6, low_open=True),
    default=None,
    help="Refuse a law whose coupled run's buzz on the hand exceeds this many times the published detection "
    "threshold (with --robust: at any hand of the set that holds the handle). Without it the buzz ranks the laws "
    "but refuses none.  [default: none; 1 with --device-options]",
)
@click.option("--allow-damping", is_flag=True, help="Search the virtual tissue damping b too (it changes the tissue).")
@click.option(
    "--duration",
    type=click.FloatRange(0.5, 60.0),
    default=3.0,
    show_default=True,
    help="Length of the ranking simulations [s].",
)
@click.option(
    "--out",
    "out_file",
    type=click.Path(dir_okay=False),
    help="The tuned config TOML (default: tuned-<target>.toml here).",
)
@click.option("--force", is_flag=True, help="Overwrite --out.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON (the TOML is written only with --out).")
@mechanism_options
@backend_option
def tune(target, config_file, delay, margin, robust, device_options, buzz_limit, allow_damping, duration, out_file,
         force, as_json, urdf, loops, backend):
    """Search the force law's gains and filters for a target stiffness.

    The loop that runs (coupled mode: the device -- the paper's, or --urdf/--loops' -- with its
    imperfections, the hand, the law with its filters, the hold and the delay) is analysed for
    each candidate law — K_p, K_i, the rotational gain scale (when the task has rotation rows),
    the inertia compensation (the paper's M_m vdot on the filtered acceleration, or none), the
    velocity and acceleration filters, and with --allow-damping the tissue's damping — keeping
    those stable at margin x target; the best are simulated (a replay and a coupled run of the
    config's session) and ranked: stable and with the buzz on the hand below a published
    force-detection threshold (the pen hold's, Israr, Choi & Tan 2006; the threshold and its
    source are printed) first, then by the force error on the translation rows. Writes a TOML
    that 'haptic simulate --config' takes, with the margin, the errors and the buzz in its header.
    """
    from haptic_pin.simulation import SimulationConfig, load_config
    from haptic_pin.tuning import TuningError, buzz_summary, describe, error_summary
    from haptic_pin.tuning import tune as run_tune

    config = load_config(config_file) if config_file else SimulationConfig()
    config, mech = load_mechanism(urdf, loops, backend, config)
    if config_file is None and not mech.task.is_paper:
        raise ConfigError(
            f"the default config is the paper device's (five task rows, the urethra path): give a --config for the "
            f"task {', '.join(mech.task.axes)} (e.g. examples/delta/delta_sim.toml)"
        )
    config.for_joints(mech.independent_joints, mech.actuators).for_task(mech.task)  # (checked before the search)
    if delay is not None:
        config = config.replace({"device": {"delay": delay}})
    if not config.device.zero_order_hold:
        config = config.replace({"device": {"zero_order_hold": True}})
    path = Path(out_file) if out_file else (None if as_json else Path(f"tuned-{target:g}.toml"))
    if path is not None and path.exists() and not force:
        raise ConfigError(f"{path} exists; use --force to overwrite it")
    if path is not None and not path.parent.exists():
        raise ConfigError(f"the folder of {path} does not exist")
    say = (lambda message: click.echo(f"  {message}", err=True)) if not as_json else None
    design_lines = []
    if device_options:
        from haptic_pin.interface_design import design

        buzz_limit = 1.0 if buzz_limit is None else buzz_limit
        found = design(config, target, mech, margin=margin, duration=duration, progress=say, buzz_limit=buzz_limit)
        design_lines = [f"{o.name}: " + ("renders it" if o.renders else f"no ({o.error.split('; ')[0]})")
                        for o in [found.baseline, *found.outcomes]]
        if found.found is None:
            raise TuningError(f"no law renders {target:g} N/m on the device as configured or changed: "
                              + "; ".join(design_lines))
        result, change = found.found.result, found.found.option
        robust = allow_damping = True
    else:
        result, change = run_tune(config, target, margin, robust, allow_damping, mech=mech, duration=duration,
                                  progress=say, buzz_limit=buzz_limit), None
    best = result.candidate
    header = [
        "haptic tune"
        + (f" --urdf {urdf}" if urdf else "")
        + (f" --loops {loops}" if loops else "")
        + (f" --config {config_file}" if config_file else "")
        + f" --target {target:g} --margin {margin:g}"
        + (" --robust" if robust and not device_options else "")
        + (" --allow-damping" if allow_damping and not device_options else "")
        + (" --device-options" if device_options else "")
        + (f" --buzz-limit {buzz_limit:g}" if buzz_limit is not None else "")
        + (f" --delay {config.device.delay}" if delay else ""),
        f"law: {describe(best)}",
        "k_max (loop that runs): "
        + ("above the search range" if best["k_max_sampled"] is None else f"{best['k_max_sampled']:.5g} N/m")
        + f" >= {margin:g} x {target:g} N/m",
        f"force errors at {target:g} N/m: {error_summary(best)}",
        buzz_summary(best),
        f"ranked: stable and below {result.threshold['name']} first, then by the force error; threshold: "
        f"{result.threshold['source']}",
    ]
    rk = best.get("released_k_max")
    header.append("with the handle released: " + ("stable to the top of the range" if rk is None else
                                                   f"k_max {rk:.5g} N/m"))
    ratios = [row["buzz_ratio"] for row in result.ranked if np.isfinite(row["score"])]
    if not any(np.isfinite(r) and r <= 1.0 for r in ratios):
        quietest = min((r for r in ratios if np.isfinite(r)), default=float("nan"))
        header.append(
            f"no simulated candidate stays below the threshold: every stable one buzzes perceptibly (the chosen one "
            f"{best['buzz_ratio']:.3g} x; the quietest {quietest:.3g} x)"
        )
    if robust:
        header.append(f"robust worst case: {best['worst_k_max']:.5g} N/m ({best['worst_case']})")
        runs = best.get("hand_set_runs") or []
        held = [r for r in runs if np.isfinite(r["buzz_ratio"]) and not r["hand"].startswith("released")]
        if held:
            loudest = max(held, key=lambda r: r["buzz_ratio"])
            header.append(f"coupled at every hand of the set ({len(runs)}): all stable, unsaturated; buzz on the hand "
                          f"at most {loudest['buzz_ratio']:.3g} x the detection threshold ({loudest['hand']}, "
                          f"{loudest['buzz_band']:.0f} Hz)")
    if device_options:
        header.append("device: " + ("as configured, no change needed" if change is None else f"changed: {change.name}"))
        header += [f"  tried: {line}" for line in design_lines]
    if path is not None:
        import tomli_w

        body = tomli_w.dumps(_toml_ready(_relative_mechanism(result.config.to_dict(), path.parent)))
        tmp = path.with_name(f".{path.name}.partial")
        tmp.write_text("".join(f"# {line}\n" for line in header) + body)
        tmp.replace(path)
    if as_json:
        click.echo(
            to_json(
                {
                    "target": target,
                    "margin": margin,
                    "candidate": best,
                    "ranked": result.ranked,
                    "evaluated": result.evaluated,
                    "threshold": result.threshold,
                    "config": result.config.to_dict(),
                    "file": None if path is None else str(path),
                    "device_options": design_lines or None,
                }
            )
        )
        return
    click.echo("\n".join(header))
    click.echo(f"{result.evaluated} analyses, {len(result.ranked)} simulated; written to {path}")
    click.echo(f"run it (coupled mode, closed loop; its [mechanism] names the device): haptic simulate --config {path}")


def _relative_mechanism(data: dict, folder: Path) -> dict:
    """The written config's ``[mechanism]`` files relative to the folder it is written to (a config
    resolves them against its own folder) when both lie in one tree below the file system's root
    (a project's devices and designs move together); absolute otherwise (a path climbing to ``/``
    would break as soon as the config moved)."""
    mechanism = dict(data.get("mechanism") or {})
    folder = folder.resolve()
    for key in ("urdf", "loops"):
        value = mechanism.get(key)
        if isinstance(value, str) and Path(value).is_absolute():
            if Path(os.path.commonpath([value, folder])) != Path(folder.anchor):
                mechanism[key] = os.path.relpath(value, folder)
    return {**data, "mechanism": mechanism} if mechanism else data


def _toml_ready(obj):
    """None (a generated session) and inf are not TOML values: leave None out, keep inf."""
    if isinstance(obj, dict):
        return {k: _toml_ready(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_toml_ready(v) for v in obj]
    return obj
