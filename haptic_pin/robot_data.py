"""Where example-robot-data's URDFs are, by robot name.

The ``example-robot-data`` wheel (a cmeel package) installs no Python module, only a data prefix:
``<site-packages>/cmeel.prefix/share/example-robot-data/robots/<robot>_description/urdf/<name>.urdf``.
Its own loaders (``example_robot_data.robots_loader``, in the source distribution) find that folder
through ``getModelPath``; here the installed distribution's file list is the index, so nothing is
guessed about the prefix's location.
"""

from __future__ import annotations

import difflib
import importlib.metadata
from pathlib import Path

from .exceptions import ModelError

__all__ = ["example_robot_urdf", "example_robot_names"]

_DISTRIBUTION = "example-robot-data"


def _urdfs() -> dict[str, Path]:
    """{path under ``robots/`` without ".urdf": installed file} of every URDF the wheel ships."""
    try:
        files = importlib.metadata.files(_DISTRIBUTION) or []
    except importlib.metadata.PackageNotFoundError:
        raise ModelError(f"{_DISTRIBUTION} is not installed (pip install {_DISTRIBUTION})") from None
    out = {}
    for file in files:
        parts = file.parts
        if file.suffix == ".urdf" and "robots" in parts:
            key = "/".join(parts[parts.index("robots") + 1:])[: -len(".urdf")]
            out[key] = Path(file.locate())
    return out


def example_robot_names() -> list[str]:
    """The robot names :func:`example_robot_urdf` takes: each URDF's file name without ".urdf"
    (``"double_pendulum"``, ``"ur5_robot"``, ...), sorted; a name two robots share is listed by its
    path under ``robots/`` instead (``"anymal_c_simple_description/urdf/anymal"``)."""
    keys = _urdfs()
    stems = [key.rsplit("/", 1)[-1] for key in keys]
    return sorted(stem if stems.count(stem) == 1 else key for key, stem in zip(keys, stems))


def example_robot_urdf(name: str) -> Path:
    """The installed URDF of example-robot-data's robot ``name``: a URDF's file name without
    ".urdf" (``"double_pendulum"`` -> ``.../double_pendulum_description/urdf/double_pendulum.urdf``)
    or its path under the data's ``robots/`` folder (with or without ".urdf").

    Raises:
        ModelError: the package is not installed, no URDF has that name (the closest names
            listed), or two do (both paths listed).
    """
    keys = _urdfs()
    wanted = str(name).removesuffix(".urdf")
    if wanted in keys:
        return keys[wanted]
    found = [key for key in keys if key.rsplit("/", 1)[-1] == wanted]
    if len(found) == 1:
        return keys[found[0]]
    if found:
        raise ModelError(f"example-robot-data has {len(found)} URDFs named {wanted!r}: give one of {sorted(found)}")
    close = difflib.get_close_matches(wanted, example_robot_names(), n=4)
    hint = f" (closest: {', '.join(close)})" if close else ""
    raise ModelError(f"example-robot-data has no robot {wanted!r}{hint}; its names: haptic_pin.robot_data."
                     "example_robot_names()")
