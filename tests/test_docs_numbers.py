"""The numbers the README and the guides quote are what the code prints now (issue 27, item 3).

``docs/regenerate.py`` runs every command the pages quote (its registry: ``docs/quoted.py``) and
compares the pages, the committed tuned configs and the figures with what the runs print; here
in four processes, each a share of the groups of runs that share nothing (``python
docs/regenerate.py --list``), so that pytest-xdist spreads them, with ``--cheap``: the tuned
configs' searches (minutes each) are not re-run, their headers are re-derived from the configs'
own runs instead. A failure names each disagreement; ``python docs/regenerate.py --only GROUP``
rewrites them from the fresh runs.

What this does not compare: measurements (wall times, the benchmarks' and real-time tables: the
pages mark them), and a figure within the stated cross-build tolerance
(:func:`regenerate.same_figure`). The fast tests check the machinery on closed examples.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))

import regenerate  # noqa: E402
from quoted import CONFIGS, FIGURES, OUTPUTS, RUNS  # noqa: E402

GROUPS = regenerate.group_of()


def test_every_quoted_output_is_registered_and_every_phrase_is_in_its_page():
    """No run: each output block names a registered output of its page, each registered output
    has one block, each fact's phrase is in its page, and every `$ haptic` or `$ python` output
    in a page is generated or marked as a measurement or as not run here."""
    problems = regenerate.check_pages()
    assert not problems, "\n".join(problems)


def test_the_registry_is_consistent():
    names = [r.name for r in RUNS]
    assert len(names) == len(set(names))
    for run in RUNS:
        assert set(run.needs) <= set(names), run.name
        assert run.record is None or (ROOT / run.record).is_file(), run.record
    for output in OUTPUTS:
        assert output.run in names, output.name
    for figure in FIGURES:
        assert figure.run in names and (ROOT / "docs" / "figures" / figure.name).is_dir(), figure.name
    assert set().union(*GROUPS.values()) == set(names)  # every run in exactly one group
    assert sum(len(g) for g in GROUPS.values()) == len(names)


def test_committed_configs_name_their_mechanism_relative_to_their_folder():
    """A config whose [mechanism] holds an absolute path works on one machine only (tune writes
    them resolved; the script makes them relative)."""
    for config in CONFIGS:
        for match in re.finditer(r'^(?:urdf|loops) = "([^"]+)"', (ROOT / config.path).read_text(), flags=re.M):
            assert not Path(match.group(1)).is_absolute(), (config.path, match.group(1))
            assert (ROOT / config.path).parent.joinpath(match.group(1)).is_file(), (config.path, match.group(1))


def test_a_fact_reads_and_rewrites_its_numbers_across_line_breaks():
    fact = regenerate.Fact("page", "k_max = {k} N/m, RMS {lo}–{hi}× below", (), lambda r: {})
    text = "the loop: k_max = 119 N/m, RMS 5–9×\nbelow open loop; ```k_max = 7 N/m, RMS 1–2× below```"
    inside = text.index("```")
    fixed, wrong = regenerate.apply_fact(fact, text, {"k": "120", "lo": "5", "hi": "8"}, [(inside, len(text))])
    assert wrong == [("k", "119", "120"), ("hi", "9", "8")]
    assert fixed == text.replace("119", "120").replace("5–9", "5–8")  # (the block's numbers untouched)
    with pytest.raises(regenerate.Problem, match="not in the page"):
        regenerate.apply_fact(fact, "k_max is 119 N/m", {"k": "1", "lo": "1", "hi": "1"}, [])


def test_an_output_keeps_its_ranges_marks_the_gaps_and_masks_measurements():
    run = regenerate.Run("r", ("x",))
    done = regenerate.Done(run, "a\nb 1\nc\nwall time: 0.5 s\nd\n", "", "", 0, ROOT, 0.0)
    output = regenerate.Output("o", "page", "r", "haptic x", ((r"^b", r"^b"), (r"^wall", r"^wall")))
    block = regenerate.render(output, done)
    assert block == "```text\n$ haptic x\n...\nb 1\n...\nwall time: 0.5 s\n...\n```\n"
    other = block.replace("0.5 s", "12.25 s")
    assert regenerate.masked(block, run.measured) == regenerate.masked(other, run.measured)  # a measurement
    assert regenerate.masked(block, run.measured) != regenerate.masked(block.replace("b 1", "b 2"), run.measured)
    with pytest.raises(regenerate.Problem, match="no line matches"):
        regenerate.render(regenerate.Output("o", "page", "r", None, ((r"^z", r"^z"),)), done)


def test_a_written_config_names_its_mechanism_relative_to_itself(tmp_path):
    path = ROOT / "examples" / "delta" / "x.toml"
    text = f'[mechanism]\nloops = "{ROOT / "examples" / "delta" / "delta.toml"}"\nurdf = "elsewhere.urdf"\n'
    assert regenerate.relative_mechanism(text, path) == '[mechanism]\nloops = "delta.toml"\nurdf = "elsewhere.urdf"\n'
    # as `haptic tune` writes it in the scratch folder: relative to where it wrote the file, through
    # the scratch folder's link to the repository's examples/
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    (scratch / "examples").symlink_to(ROOT / "examples")
    written = scratch / "tuned.toml"
    loops = os.path.relpath(ROOT.resolve() / "examples" / "delta" / "delta.toml", scratch.resolve())
    text = f'[mechanism]\nloops = "{loops}"\n'
    assert regenerate.relative_mechanism(text, path, written) == '[mechanism]\nloops = "delta.toml"\n'


def test_figures_are_compared_within_the_stated_tolerance(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text('{"x": [1.0, 2.0], "s": "k"}')
    b.write_text('{"x": [1.0, 2.0000000001], "s": "k"}')
    assert regenerate.same_figure(a, b) is None  # last digits: within 1e-6
    b.write_text('{"x": [1.0, 2.001], "s": "k"}')
    assert "x[1]" in regenerate.same_figure(a, b)
    png = sorted((ROOT / "docs" / "figures" / "simulate").glob("*.png"))[:2]
    assert regenerate.same_figure(png[0], png[0]) is None
    assert regenerate.same_figure(png[0], tmp_path / "missing.png") == "not committed"
    assert regenerate.same_figure(png[0], png[1]) is not None


def _chunks(count: int) -> list[list[str]]:
    """The groups in ``count`` chunks of about equal cost (``Run.cost``, --cheap), largest first."""
    runs = {r.name: r for r in RUNS}
    cost = {g: sum(runs[m].cost for m in members if not runs[m].record) for g, members in GROUPS.items()}
    chunks = [[] for _ in range(count)]
    for group in sorted(cost, key=lambda g: -cost[g]):
        min(chunks, key=lambda c: sum(cost[g] for g in c)).append(group)
    return chunks


CHUNKS = _chunks(4)


@pytest.mark.slow
@pytest.mark.parametrize("groups", CHUNKS, ids=[f"{len(c)} groups from {c[0]}" for c in CHUNKS])
def test_the_pages_say_what_the_code_prints(groups):
    """Each group's runs, fresh: its output blocks, facts, configs' headers and figures equal
    what the commands print now (measurements and the cross-build tolerance aside). In a process
    of its own, as a user runs the script: what other tests leave in this one (threads writing to
    stderr, warning filters, caches) must not reach a command's output."""
    command = [sys.executable, str(ROOT / "docs" / "regenerate.py"), "--check", "--cheap"]
    command += [arg for group in groups for arg in ("--only", group)]
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    report = [line for line in result.stdout.splitlines() if not line.startswith("cpu: ")]
    assert result.returncode == 0, "\n".join(report) + "\n" + result.stderr[-3000:] + (
        f"\n(python docs/regenerate.py {' '.join(command[4:])} rewrites them)")
