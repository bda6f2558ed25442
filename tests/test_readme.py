"""The README is true: every command it shows exists and its options are real (``--help`` lists
them), the Quick start has exactly two commands, the figures it shows exist, and its Python
snippets run."""

import re
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner

from haptic_pin.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _blocks(language):
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def _haptic_lines():
    lines = []
    for block in _blocks("bash") + _blocks("text"):
        for line in block.splitlines():
            line = line.strip().removeprefix("$ ")
            if line.startswith("haptic "):
                lines.append(line)
    for inline in re.findall(r"`(haptic [^`]+)`", README):
        lines.append(inline)
    return lines


def test_quick_start_has_two_commands():
    section = README.split("## Quick start", 1)[1].split("##", 1)[0]
    (block,) = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    commands = [line for line in block.splitlines() if line.strip()]
    assert commands == ["pip install . && haptic simulate", 'pip install -e ".[test]" && pytest']


@pytest.mark.parametrize("line", sorted(set(_haptic_lines())))
def test_every_readme_command_and_option_exists(line):
    words = shlex.split(line.replace("[", "").replace("]", ""))
    command = words[1]
    result = CliRunner().invoke(main, [command, "--help"])
    assert result.exit_code == 0, f"haptic {command} does not exist"
    for word in words[2:]:
        if word.startswith("--"):
            option = word.split("=")[0]
            assert option in result.output, f"{option} is not an option of haptic {command}"


def test_every_option_named_in_the_cli_section_exists():
    section = README.split("## Command line", 1)[1].split("## Notebooks", 1)[0]
    for part in re.split(r"\n### ", section)[1:]:
        command = part.split("`haptic ", 1)[1].split("`", 1)[0]
        help_text = CliRunner().invoke(main, [command, "--help"]).output
        for option in set(re.findall(r"(--[a-z][a-z-]*)", part)):
            assert option in help_text, f"{option} is not an option of haptic {command}"


def test_figures_shown_exist():
    for path in re.findall(r"\]\((docs/[^)]+\.png)\)", README):
        assert (ROOT / path).exists(), path
    for name in ("fig06_actuator_angles.png", "fig07_desired_forces.png"):
        assert (ROOT / "docs" / "figures" / "simulate" / name).exists()


def test_python_snippets_run(monkeypatch):
    monkeypatch.chdir(ROOT)
    for block in _blocks("python"):
        exec(compile(block, "README.md", "exec"), {})
