"""The user's hand at the grip: published grips, their spread, and the hand set robust analyses run over.

The coupled simulation's hand (:class:`haptic_pin.simulation.hand.Hand`) is a diagonal
mass-spring-damper per task row beyond the device's force/torque sensor: the sensor reads
F_T = M (J a + Jdot v) + g - F_s with M everything rigidly beyond it. That mass has two owners:

* the **device's handle** (``device.handle_mass``): the grip and the sensor's tool-side flange,
  part of the device, there whether a hand holds it or not;
* the **hand** (``hand.mass``, ``hand.stiffness``, ``hand.damping``): what of the user moves with
  the grip, and the arm's spring and damper to where it holds it.

The hand's numbers come from a config, or from a named grip of a grasp in ``data/hands.toml``
(``[hand] grasp = "stylus" | "handle"``, ``grip = "light" | "nominal" | "firm"``; every number
there carries its source). ``grip = "released"`` is no hand at all: the sensor then sees the
handle's inertia only (with no handle either, nothing: the force loop is open, and the analyses
say so rather than guess).

:func:`hand_set` lists the cases a robust analysis covers: the configured hand, every grip of
the grasp, the corners of the grasp's published spread, and the released handle.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from .exceptions import ConfigError

__all__ = [
    "GRASPS",
    "GRIPS",
    "PAPER_HANDLE",
    "HandCase",
    "grip_impedance",
    "hand_set",
    "handle_mass",
    "resolved_hand",
]

_DATA = Path(__file__).with_name("data") / "hands.toml"

GRIPS = ("light", "nominal", "firm")
"""The named grips of every grasp; ``"released"`` (no hand) is a grip name too."""

PAPER_HANDLE = (0.02, 0.02, 1e-6, 5e-5, 5e-5)
"""The paper device's mass beyond its F/T sensor, per task row [kg, kg, kg m^2 x 3]: a grip
sleeve on the endoscope and the sensor's tool-side flange (assumed: a Nano17-class sensor weighs
~10 g whole), 0.02 kg; its roll inertia about X' (a ~1 cm radius sleeve, rounded up) and, about
Y' and Z', the 0.02 kg at the fingers' 5 cm from the wrist centre (m r^2)."""

_FIELDS = ("mass", "damping", "stiffness", "roll_inertia", "roll_damping", "roll_stiffness")


@functools.cache
def _data() -> dict:
    with open(_DATA, "rb") as f:
        return tomllib.load(f)


def _grasps() -> tuple[str, ...]:
    return tuple(_data())


GRASPS = _grasps()
"""The grasps of ``data/hands.toml``: "stylus" (pen-hold), "handle" (power grasp)."""


def _grasp(grasp: str) -> dict:
    data = _data()
    if grasp not in data:
        raise ConfigError(f"hand.grasp must be one of {', '.join(data)}, got {grasp!r}", "hand.grasp")
    return data[grasp]


def _rows(values: dict, radius: float, task) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mass, stiffness, damping) per task row from one grip's numbers (see the module docstring of
    ``data/hands.toml``): translations take the translational values, a rotation about X' the
    roll values, about Y' or Z' the translational ones times r^2."""
    n = task.n
    mass, stiffness, damping = np.zeros(n), np.zeros(n), np.zeros(n)
    t = task.translation
    mass[t], stiffness[t], damping[t] = values["mass"], values["stiffness"], values["damping"]
    for i, axis in zip(task.rotation, task.rotation_axes):
        if axis == 0:  # about X': the fingers roll the grip
            mass[i], stiffness[i], damping[i] = values["roll_inertia"], values["roll_stiffness"], values["roll_damping"]
        else:  # about Y', Z': the grip swung about the wrist centre at the fingers' radius
            r2 = radius**2
            mass[i], stiffness[i], damping[i] = values["mass"] * r2, values["stiffness"] * r2, values["damping"] * r2
    return mass, stiffness, damping


def grip_impedance(grasp: str, grip: str, task) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A named grip's (mass, stiffness, damping) on a task's rows, shapes (n_task,) each
    ([kg, kg m^2], [N/m, N m/rad], [N s/m, N m s/rad]); "released": zeros.

    Raises:
        ConfigError: an unknown grasp or grip.
    """
    data = _grasp(grasp)
    if grip == "released":
        return np.zeros(task.n), np.zeros(task.n), np.zeros(task.n)
    if grip not in GRIPS:
        raise ConfigError(f"hand.grip must be one of {', '.join((*GRIPS, 'released'))}, got {grip!r}", "hand.grip")
    return _rows(data[grip], float(data["tilt_radius"]), task)


def _corner(grasp: str, lows: tuple[bool, bool, bool], task):
    """The spread's corner: mass, damping, stiffness each at its low (True) or high end; the roll
    values follow the translational ones."""
    data = _grasp(grasp)
    spread = data["spread"]
    pick = dict(zip(("mass", "damping", "stiffness"), lows))
    values = {}
    for name in _FIELDS:
        base = name.removeprefix("roll_").replace("inertia", "mass")
        values[name] = spread[name][0 if pick[base] else 1]
    return _rows(values, float(data["tilt_radius"]), task)


def resolved_hand(hand, task) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand config's (mass, stiffness, damping) on a task's rows: its numbers, or its grip's.

    Args:
        hand: :class:`~haptic_pin.config.HandConfig`. task: the device's task rows.
    """
    if hand.grip is not None:
        return grip_impedance(hand.grasp, hand.grip, task)
    return tuple(np.array(getattr(hand, name), dtype=float) for name in ("mass", "stiffness", "damping"))


def handle_mass(device, task) -> np.ndarray:
    """The device's mass beyond its F/T sensor on a task's rows [kg, kg m^2], shape (n_task,):
    ``device.handle_mass``, or when not given the paper device's :data:`PAPER_HANDLE` on the
    paper's task and nothing on any other (a device that declares no handle)."""
    if device.handle_mass is not None:
        return np.array(device.handle_mass, dtype=float)
    return np.array(PAPER_HANDLE) if task.is_paper else np.zeros(task.n)


@dataclass(frozen=True)
class HandCase:
    """One hand of a hand set: ``name`` (what it is, for reports), ``kind`` ("configured",
    "grip", "corner", "released") and ``hand`` (the ``[hand]`` overrides that make a config hold
    it: numbers per task row, or {"grip": "released"})."""

    name: str
    kind: str
    hand: dict

    def apply(self, config):
        """``config`` holding this hand."""
        return config.replace({"hand": self.hand})


def _numbers(mass, stiffness, damping) -> dict:
    return {"grip": None, "mass": mass.tolist(), "stiffness": stiffness.tolist(), "damping": damping.tolist()}


def hand_set(config, task, configured: bool = True) -> list[HandCase]:
    """The hands a robust analysis covers, for the config's grasp on a task's rows: the configured
    hand (``configured``), every named grip, the 8 corners of the grasp's published spread (mass,
    damping, stiffness each low or high) and the released handle (no hand)."""
    grasp = config.hand.grasp
    out = []
    if configured:
        label = f"configured ({config.hand.grip} {grasp})" if config.hand.grip else "configured hand"
        out.append(HandCase(label, "configured", _numbers(*resolved_hand(config.hand, task))))
    for grip in GRIPS:
        out.append(HandCase(f"{grip} {grasp} grip", "grip", _numbers(*grip_impedance(grasp, grip, task))))
    for lows in itertools.product((True, False), repeat=3):
        names = ("mass", "damping", "stiffness")
        text = ", ".join(f"{name} {'low' if low else 'high'}" for name, low in zip(names, lows))
        out.append(HandCase(f"{grasp} spread: {text}", "corner", _numbers(*_corner(grasp, lows, task))))
    out.append(HandCase("released handle (no hand)", "released", {"grip": "released"}))
    return out
