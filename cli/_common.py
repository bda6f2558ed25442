"""Helpers shared by the CLI commands: loading the mechanism, JSON output."""

from __future__ import annotations

import json

import click
import numpy as np

from haptic_pin import Mechanism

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


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def to_json(data) -> str:
    """JSON text of nested dicts/lists of numbers and numpy arrays (inf and NaN become null)."""

    def clean(obj):
        if isinstance(obj, dict):
            return {k: clean(v) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)):
            return [clean(v) for v in obj]
        if isinstance(obj, np.ndarray):
            return clean(obj.tolist())
        if isinstance(obj, (float, np.floating)) and not np.isfinite(obj):
            return None
        return obj

    return json.dumps(clean(data), indent=2, default=_plain)
