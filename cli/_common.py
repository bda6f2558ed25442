"""Helpers shared by the CLI commands: loading the mechanism, JSON output."""

from __future__ import annotations

from haptic_pin import Mechanism
from haptic_pin._json import to_json

__all__ = ["load_mechanism", "to_json"]


def load_mechanism(urdf: str | None, loops: str | None) -> Mechanism:
    """The built-in device, or the user's URDF and loop-closure file."""
    if urdf is None and loops is None:
        return Mechanism.default()
    return Mechanism.from_urdf(urdf, loops=loops)
