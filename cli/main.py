"""The ``haptic`` command: a thin click layer over the haptic_pin library.

Errors are reported here, in one place, as one line ``Error: ...`` on stderr without a
traceback: every HapticError and OS error (exit code 1) and click's usage errors (exit code 2).
A :class:`~haptic_pin.exceptions.HapticWarning` the library issues is one line ``Warning: ...``
on stderr. No physics lives here.
"""

from __future__ import annotations

import importlib
import os
import sys
import warnings

import click

from haptic_pin.exceptions import HapticError, HapticWarning

from ._commands import COMMANDS

EXIT_CODES = {
    0: "success",
    1: "an error: bad input, an unreadable or malformed file, a pose out of reach, a result folder "
    "that cannot be written (an existing file as --out too), a target no law reaches, Ctrl-C (\"Aborted!\")",
    2: "a usage error: unknown option or command, an option value of the wrong kind",
    3: "a simulation that diverged (results written, metrics NaN)",
    4: "a real-time run stopped by its watchdog (results so far written, with the reason)",
    130: "a real-time run stopped by SIGINT (Ctrl-C; results so far written)",
    143: "a real-time run stopped by SIGTERM (results so far written)",
}
"""The exit codes of ``haptic`` (also in ``haptic --help``)."""


class _UsageError(click.ClickException):
    """A click usage error shown as one line (exit code 2)."""

    exit_code = 2


def _one_line(exc: click.UsageError) -> _UsageError:
    hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
    return _UsageError(" ".join(exc.format_message().split()) + hint)


def _numeric_failure(exc: BaseException, ctx) -> str:
    """One line for a computation that overflowed or met a singular matrix: what failed and the
    numeric options given on the command line (the values to look at)."""
    args = [*ctx.protected_args, *ctx.args]
    given = []
    for name, value in zip(args, args[1:]):
        if name.startswith("--") and "=" not in name:
            try:
                float(value)
            except ValueError:
                continue
            given.append(f"{name} {value}")
    given += [a for a in args if a.startswith("--") and "=" in a]
    what = f"{type(exc).__name__}: {' '.join(str(exc).split())[:120]}"
    hint = f" with {', '.join(given)}" if given else ""
    return f"a computation failed ({what}){hint}: a value too large or too small for it"


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Every warning as one line on stderr (a numerical one names its kind)."""
    kind = "" if issubclass(category, HapticWarning) else f" ({category.__name__})"
    click.echo(f"Warning: {' '.join(str(message).split())}{kind}", err=True)


class HapticGroup(click.Group):
    """A click group that reports library errors and usage errors as one line, without a
    traceback, prints the library's warnings as one line, and lists each command with the
    first paragraph of its help."""

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.UsageError as exc:
            raise _one_line(exc) from None

    def invoke(self, ctx):
        with warnings.catch_warnings():
            warnings.simplefilter("always", HapticWarning)
            warnings.showwarning = _show_warning
            try:
                return super().invoke(ctx)
            except click.UsageError as exc:
                raise _one_line(exc) from None
            except HapticError as exc:
                raise click.ClickException(" ".join(str(exc).split())) from None
            except OSError as exc:
                where = exc.filename if exc.filename is not None else "(no file named)"
                raise click.ClickException(f"{exc.strerror or exc}: {where}") from None
            except MemoryError:
                raise click.ClickException("out of memory: shorten --duration or lower --rate") from None
            except (ArithmeticError, ValueError) as exc:
                # a number the options let through that overflows (NumPy's LinAlgError is a
                # ValueError; a command runs only after NumPy is imported, so the check is cheap)
                linalg = sys.modules.get("numpy.linalg")
                if isinstance(exc, ArithmeticError) or (linalg is not None and isinstance(exc, linalg.LinAlgError)):
                    raise click.ClickException(_numeric_failure(exc, ctx)) from None
                raise
            finally:  # whatever the error path: no staging folder, lock or empty result folder left
                from haptic_pin.resultdir import discard_open_folders

                discard_open_folders()

    def list_commands(self, ctx):
        return sorted({*COMMANDS, *self.commands})

    def get_command(self, ctx, name):
        """The command ``name``, its module imported now (and only now: ``haptic --help`` and
        every other command start without it)."""
        if name in self.commands or name not in COMMANDS:
            return self.commands.get(name)
        entry = COMMANDS[name]
        command = getattr(importlib.import_module(f"{__package__}.{entry.module}"), entry.attribute)
        self.add_command(command, name)
        return command

    def format_commands(self, ctx, formatter):
        """The command list from :data:`cli._commands.COMMANDS` (no command module imported)."""
        rows = [(name, " ".join(COMMANDS[name].help.split())) for name in sorted(COMMANDS)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


_EPILOG = "Exit codes: " + "; ".join(f"{code} {meaning}" for code, meaning in EXIT_CODES.items()) + "."


@click.group(
    cls=HapticGroup,
    invoke_without_command=True,
    epilog=_EPILOG,
    context_settings={"help_option_names": ["-h", "--help"]},
)
@click.version_option(package_name="haptic-pin")
@click.pass_context
def main(ctx):
    """Design and verify force-control laws of closed-chain haptic mechanisms.

    The built-in device is the five-dof haptic mechanism of Vlachos & Papadopoulos: a planar
    five-bar linkage carrying a spherical wrist and an endoscope. Units are SI throughout.
    Errors are one line on stderr ("Error: ..."), warnings too ("Warning: ...").
    """
    if ctx.invoked_subcommand is None:
        click.echo(ctx.get_help())


# the CLI writes figure files and never opens a window: the Agg backend, chosen without importing
# matplotlib (0.2 s) until a command draws
if "matplotlib" in sys.modules:
    sys.modules["matplotlib"].use("Agg")
else:
    os.environ["MPLBACKEND"] = "Agg"

if __name__ == "__main__":  # pragma: no cover
    main()
