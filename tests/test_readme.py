"""The README and the guides are true: every command they show exists and its options are real
(``--help`` lists them), the Quick start has exactly two commands, the figures and pages they link
exist, the README's Python runs and its exit codes are the CLI's. The numbers it quotes from a run
are checked with the guides' in tests/test_docs_numbers.py."""

import re
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner

from haptic_pin.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
GUIDES = {p.name: p.read_text() for p in sorted((ROOT / "docs" / "guide").glob("*.md"))}


def _blocks(text, language):
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def _haptic_lines(text):
    lines = []
    for block in _blocks(text, "bash") + _blocks(text, "text") + _blocks(text, "console"):
        for line in block.splitlines():
            line = line.strip().removeprefix("$ ")
            for command in line.split(" # ", 1)[0].split("&&"):
                if command.strip().startswith("haptic "):
                    lines.append(command.strip())
    for inline in re.findall(r"`(haptic [^`]+)`", text):
        lines += [c.strip() for c in inline.split("&&") if c.strip().startswith("haptic ")]
    return lines


COMMANDS = sorted({(name, line) for name, text in {"README.md": README, **GUIDES}.items()
                   for line in _haptic_lines(text)})


def test_quick_start_has_two_commands():
    section = README.split("## Quick start", 1)[1].split("##", 1)[0]
    (block,) = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    commands = [line for line in block.splitlines() if line.strip()]
    assert commands == ["pip install . && haptic simulate", 'pip install -e ".[test]" && pytest']


def test_the_readme_is_a_map():
    """Issue 27: at most 250 lines; the package map and the Python API right after the Quick start."""
    assert len(README.splitlines()) <= 250
    headings = re.findall(r"^## (.+)$", README, flags=re.M)
    assert headings[:3] == ["Quick start", "The package", "Python"]


@pytest.mark.parametrize("where, line", COMMANDS, ids=[f"{w}: {c[:60]}" for w, c in COMMANDS])
def test_every_command_and_option_shown_exists(where, line):
    words = shlex.split(line.replace("[", "").replace("]", "").replace("...", ""))
    command = words[1]
    result = CliRunner().invoke(main, [command, "--help"])
    assert result.exit_code == 0, f"{where}: haptic {command} does not exist"
    for word in words[2:]:
        if word.startswith("--"):
            option = word.split("=")[0]
            assert option in result.output, f"{where}: {option} is not an option of haptic {command}"


def test_every_option_named_in_the_commands_guide_exists():
    for part in re.split(r"\n## ", GUIDES["commands.md"])[1:]:
        if not part.startswith("`haptic "):
            continue
        command = part.split("`haptic ", 1)[1].split("`", 1)[0]
        help_text = CliRunner().invoke(main, [command, "--help"]).output
        for option in set(re.findall(r"(--[a-z][a-z-]*)", part)):
            assert option in help_text, f"{option} is not an option of haptic {command}"


def test_figures_and_pages_linked_exist():
    for path in re.findall(r"\]\(((?:docs|examples|urdf)/[^)#]+)\)", README):
        assert (ROOT / path).exists(), path
    for name, text in GUIDES.items():
        for path in re.findall(r"\]\((\.\./[^)#]+\.png)\)", text):
            assert (ROOT / "docs" / "guide" / path).resolve().exists(), f"{name}: {path}"


def test_exit_codes_are_the_clis():
    """The README's exit codes are exactly those `haptic --help` lists."""
    readme = " ".join(README.split("Exit codes:", 1)[1].split("\n\n", 1)[0].split()).strip()
    help_text = " ".join(CliRunner().invoke(main, ["--help"]).output.split()).split("Exit codes:", 1)[1].strip()

    def codes(text):
        return set(re.findall(r"(?:^|; |, | and )(\d+)(?= (?:success|an?|and|one)\b)", text))

    assert codes(readme) == codes(help_text) >= {"0", "1", "2", "3"}, (codes(readme), codes(help_text))


def test_python_snippets_run(monkeypatch):
    monkeypatch.chdir(ROOT)
    for block in _blocks(README, "python"):
        exec(compile(block, "README.md", "exec"), {})


# Every number the README and the guides quote from a run: tests/test_docs_numbers.py (docs/regenerate.py).
