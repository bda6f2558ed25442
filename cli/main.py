"""The ``haptic`` command: a thin click layer over the haptic_pin library.

Every HapticError (and a few OS errors) becomes a one-line ``Error: ...`` and exit code 1; usage
errors exit with 2 (click's convention). No physics lives here.
"""

from __future__ import annotations

import os
import sys

import click

from haptic_pin import HapticError


class HapticGroup(click.Group):
    """A click group that reports library errors as one line, without a traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except HapticError as exc:
            raise click.ClickException(str(exc)) from None
        except OSError as exc:
            raise click.ClickException(f"{exc.strerror}: {exc.filename}") from None


@click.group(cls=HapticGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="haptic-pin")
def main():
    """Design and verify force-control laws of closed-chain haptic mechanisms.

    The built-in device is the five-dof haptic mechanism of Vlachos & Papadopoulos: a planar
    five-bar linkage carrying a spherical wrist and an endoscope. Units are SI throughout.
    """


def _register():
    # the CLI writes figure files and never opens a window: the Agg backend, chosen without
    # importing matplotlib (0.2 s) until a command draws
    if "matplotlib" in sys.modules:
        sys.modules["matplotlib"].use("Agg")
    else:
        os.environ["MPLBACKEND"] = "Agg"
    from . import model_cmd, simulate_cmd, stability_cmd, sweep_cmd, tune_cmd

    main.add_command(model_cmd.model)
    main.add_command(simulate_cmd.simulate_cmd, name="simulate")
    main.add_command(stability_cmd.stability)
    main.add_command(tune_cmd.tune)
    main.add_command(sweep_cmd.sweep)


_register()

if __name__ == "__main__":  # pragma: no cover
    main()
