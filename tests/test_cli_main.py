"""The ``haptic`` group: its command list comes from a table, each command loads only when it
runs, and the list agrees with the commands' own help."""

import importlib
import subprocess
import sys

from click.testing import CliRunner

from haptic_pin.cli._commands import COMMANDS
from haptic_pin.cli.main import main


def test_the_listed_help_is_each_commands_own_first_paragraph():
    for name, entry in COMMANDS.items():
        command = getattr(importlib.import_module(f"haptic_pin.cli.{entry.module}"), entry.attribute)
        first = " ".join((command.help or "").split("\n\n")[0].split())
        assert " ".join(entry.help.split()) == first, name


def test_help_lists_every_command_without_importing_any():
    code = (
        "import sys; from click.testing import CliRunner; from haptic_pin.cli.main import main; "
        "r = CliRunner().invoke(main, ['--help']); assert r.exit_code == 0, r.output; "
        "heavy = ('haptic_pin.cli.', 'pinocchio', 'scipy', 'matplotlib', 'numpy'); "
        "loaded = [m for m in sys.modules if m.startswith(heavy)]; "
        "print(' '.join(sorted(m for m in loaded if m not in ('haptic_pin.cli.main', 'haptic_pin.cli._commands'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == []
    listed = CliRunner().invoke(main, ["--help"]).output
    assert all(name in listed for name in COMMANDS)


def test_an_unknown_command_is_a_usage_error():
    result = CliRunner().invoke(main, ["simulat"])
    assert result.exit_code == 2 and "No such command" in result.output
