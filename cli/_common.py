"""Helpers shared by the CLI commands: loading the mechanism, JSON output."""

from __future__ import annotations

import click

from haptic_pin import Mechanism
from haptic_pin._json import to_json

__all__ = ["backend_option", "load_mechanism", "mechanism_options", "to_json"]

backend_option = click.option(
    "--backend",
    type=click.Choice(["kernel", "python"]),
    default="kernel",
    show_default=True,
    help="What computes the kinematics and dynamics: the compiled kernel, or the Python reference (slower).",
)



def mechanism_options(command):
    """``--urdf`` and ``--loops``: another mechanism than the built-in device (the same two
    options on every command that takes one; :func:`load_mechanism` reads them)."""
    command = click.option(
        "--loops",
        type=click.Path(dir_okay=False),
        help="Its loop-closure file declaring the loops, joints and task: TOML, or a Gepetto robot.yaml.",
    )(command)
    return click.option(
        "--urdf", type=click.Path(dir_okay=False), help="URDF of another mechanism (default: the built-in device)."
    )(command)


def load_mechanism(urdf: str | None, loops: str | None, backend: str = "kernel") -> Mechanism:
    """The built-in device, or the user's URDF and loop-closure file, on the given backend."""
    if urdf is None and loops is None:
        return Mechanism.default(backend=backend)
    return Mechanism.from_urdf(urdf, loops=loops, backend=backend)
