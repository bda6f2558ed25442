"""Helpers shared by the CLI commands: loading the mechanism, JSON output."""

from __future__ import annotations

import math
from pathlib import Path

import click

from haptic_pin._json import to_json

__all__ = ["SEED", "Quantity", "backend_option", "identified_law", "load_mechanism", "mechanism_options",
           "model_option", "to_json"]

SEED = click.IntRange(0, 2**63 - 1)
"""A seed: an integer in [0, 2^63) (what NumPy's generators and the configs take)."""


class Quantity(click.ParamType):
    """A float option: a finite number within a stated range (the range of the physics it
    describes, wide enough for any device the toolkit models, narrow enough that no computation
    overflows), shown in ``--help`` as its metavar. A value outside is a usage error (exit 2)
    naming the option, the range and the unit."""

    name = "number"

    def __init__(self, low: float, high: float, unit: str = "", low_open: bool = False):
        self.low, self.high, self.unit, self.low_open = low, high, unit, low_open

    def get_metavar(self, param, ctx=None) -> str:
        return f"{'(' if self.low_open else '['}{self.low:g}..{self.high:g}]"

    def convert(self, value, param, ctx):
        if isinstance(value, float):
            x = value
        else:
            try:
                x = float(str(value).strip())
            except ValueError:
                self.fail(f"must be a number, got {str(value)[:40]!r}", param, ctx)
        unit = f" {self.unit}" if self.unit else ""
        if not math.isfinite(x):
            self.fail(f"must be a finite number{unit}, got {value}", param, ctx)
        inside = (self.low < x if self.low_open else self.low <= x) and x <= self.high
        if not inside:
            bracket = "(" if self.low_open else "["
            self.fail(f"must be in {bracket}{self.low:g}, {self.high:g}]{unit}, got {x:g}", param, ctx)
        return x


GAIN_RANGES = {"kp": (1e6, "[-]"), "ki": (1e8, "1/s"), "kd": (1e6, "s")}
"""The force law's gains: |K_p| <= 1e6, |K_i| <= 1e8 1/s, |K_d| <= 1e6 s: far beyond any gain a
device runs (the paper's 1-dof readings use K_p = 1000, the stability maps reach 1e4), and small
enough that the analyses and the simulation stay finite (tests/test_hostile.py runs both at the
bounds)."""


def gain(name: str) -> Quantity:
    """The type of ``--kp``/``--ki``/``--kd`` (negative allowed: a warning, not an error)."""
    bound, unit = GAIN_RANGES[name]
    return Quantity(-bound, bound, unit)

backend_option = click.option(
    "--backend",
    type=click.Choice(["kernel", "python"]),
    default=None,
    help="What computes the kinematics and dynamics: the compiled kernel, or the Python reference (slower).  "
    "[default: the config's [mechanism] backend, else kernel]",
)


def mechanism_options(command):
    """``--urdf`` and ``--loops``: another mechanism than the built-in device (the same two
    options on every command that takes one; :func:`load_mechanism` reads them)."""
    command = click.option(
        "--loops",
        type=click.Path(dir_okay=False),
        help="Its loop-closure file declaring the loops, joints and task: TOML, or a Gepetto robot.yaml "
        "(default: the config's [mechanism] loops).",
    )(command)
    return click.option(
        "--urdf",
        type=click.Path(dir_okay=False),
        help="URDF of another mechanism (default: the config's [mechanism] urdf, else the built-in device).",
    )(command)


def load_mechanism(urdf: str | None, loops: str | None, backend: str | None = None, config=None):
    """The mechanism of a command: ``--urdf``/``--loops`` when given, else the config's
    ``[mechanism]`` (the built-in device without one), on ``--backend`` or the config's backend.

    Returns:
        the :class:`~haptic_pin.Mechanism` alone when no ``config`` is given, else
        (the config with its ``[mechanism]`` set to what was loaded, the mechanism): a run's
        summary.json then names the device it ran on.
    """
    # (imported here: the paper's 1-dof readings of `haptic stability` need neither Pinocchio
    # nor the configuration's schema, ~1 s of a 1.5 s start)
    from haptic_pin.config import SimulationConfig
    from haptic_pin.mechanism import Mechanism

    section = {}
    if urdf is not None or loops is not None:
        section = {"urdf": _absolute(urdf), "loops": _absolute(loops)}
    if backend is not None:
        section["backend"] = backend
    if config is None:
        config = SimulationConfig()
        mech = Mechanism.from_config(config.replace({"mechanism": section}) if section else config)
        return mech
    config = config.replace({"mechanism": section}) if section else config
    return config, Mechanism.from_config(config)


model_option = click.option(
    "--model",
    "model_dir",
    type=click.Path(),
    help="An identified model (folder of 'haptic identify'): the controller's model and its friction and "
    "drive-gain compensation (no Coulomb term in coupled mode); the simulated device stays the configured one.",
)


def identified_law(model_dir: str | None, mech, config, coupled: bool) -> dict:
    """The law's model of ``--model DIR`` as :func:`haptic_pin.simulate` and
    :func:`haptic_pin.realtime.run_realtime` take it: {"controller_mech": the identified
    Mechanism, "torque_compensation": its DriveCompensation}, without the Coulomb term when the
    device moves under the law (``coupled``: a note on stderr says so); {} without a model (then a
    warning when ``controller.bias_cutoff`` trusts the CAD model of a closed loop).

    Raises:
        ModelError: a missing or invalid model folder, or a model of another mechanism.
    """
    if model_dir is None:
        if config.controller.bias_cutoff and config.control in ("closed", "both"):
            click.echo(
                "Warning: controller.bias_cutoff trusts the law's model below its cut-off, and without --model that "
                "is the CAD model: the closed loop's mean error becomes the open-loop law's",
                err=True,
            )
        return {}
    # (imported here, as load_mechanism's: the commands that take no model do not load identification)
    from haptic_pin.identification.model import load_identified_model

    identified = load_identified_model(model_dir)
    controller_mech = identified.mechanism(mech)  # (a model of another mechanism's joints or bodies: ModelError)
    if coupled:  # (a lagged Coulomb term feeds a limit cycle when the device moves under the law)
        click.echo("note: coupled mode: the identified Coulomb friction is not compensated", err=True)
    return {"controller_mech": controller_mech, "torque_compensation": identified.compensation(coulomb=not coupled)}


def _absolute(path: str | None) -> str | None:
    """An existing file's absolute path (a result's summary.json then repeats the run from any
    folder); a missing one as given, so that the error names the user's own path."""
    if path is None:
        return None
    return str(Path(path).resolve()) if Path(path).is_file() else path
