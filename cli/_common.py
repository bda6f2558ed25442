"""Helpers shared by the CLI commands: loading the mechanism, JSON output."""

from __future__ import annotations

import click

from haptic_pin import Mechanism
from haptic_pin._json import to_json

__all__ = ["load_mechanism", "to_json"]

backend_option = click.option(
    "--backend",
    type=click.Choice(["kernel", "python"]),
    default="kernel",
    show_default=True,
    help="What computes the kinematics and dynamics: the compiled kernel, or the Python reference (slower).",
)


def load_mechanism(urdf: str | None, loops: str | None, backend: str = "kernel") -> Mechanism:
    """The built-in device, or the user's URDF and loop-closure file, on the given backend."""
    if urdf is None and loops is None:
        return Mechanism.default(backend=backend)
    return Mechanism.from_urdf(urdf, loops=loops, backend=backend)
