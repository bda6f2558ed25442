"""The subcommands of ``haptic``, by name: where each lives and its one-line help.

``haptic --help`` lists them from this table without importing any of them (each pulls in its
part of the library: the simulator, identification, sweeps); a command's module is imported only
when that command runs (click's lazy-group pattern, :class:`cli.main.HapticGroup`). The help here
is the first paragraph of each command's own help (tested equal).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["COMMANDS", "Command"]


class Command(NamedTuple):
    module: str
    """The module of this package that defines it."""
    attribute: str
    """The click command's name in that module."""
    help: str
    """Its one-line help (the first line of ``haptic --help``'s list)."""


COMMANDS = {
    "identify": Command(
        "identify_cmd", "identify_cmd",
        "Identify the device's dynamics from its own motion: base parameters, friction, drive gains.",
    ),
    "model": Command(
        "model_cmd", "model",
        "Summarise a mechanism: joints, masses, loop closure, workspace and force capability.",
    ),
    "simulate": Command(
        "simulate_cmd", "simulate_cmd", "Force control of the haptic device against a testing session (Figs. 5-10)."
    ),
    "stability": Command(
        "stability_cmd", "stability",
        "Stability of the force loop: the paper's 1-dof readings (Eq. 13-18) or the loop that runs.",
    ),
    "run": Command(
        "run_cmd", "run_cmd", "Run the config's law in real time against a device, with its deadlines measured."
    ),
    "sweep": Command("sweep_cmd", "sweep", "Run a design sweep or robustness study described by SWEEP_FILE (TOML)."),
    "tune": Command("tune_cmd", "tune", "Search the force law's gains and filters for a target stiffness."),
    "view": Command("view_cmd", "view", "Show the mechanism in 3-D in a browser, its loops closed."),
}
"""Every subcommand: name -> where it lives and its one-line help."""
