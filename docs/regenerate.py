"""Every number the README and the guides quote from a run, produced by the command line.

    python docs/regenerate.py              # run everything, rewrite what changed (docs, configs, figures)
    python docs/regenerate.py --check      # run, write nothing, list every disagreement (exit 1 if any)
    python docs/regenerate.py --cheap      # leave out the searches that take minutes (see below)
    python docs/regenerate.py --list       # what is produced, by which command, at what cost
    python docs/regenerate.py --only NAME  # one group (see --list), e.g. --only identify

The single entry for the documentation's numbers (issue 27, item 3). Each **run** is one `haptic`
command (click's CliRunner against the real commands, from a scratch folder in which `docs/`,
`examples/` and `urdf/` are the repository's), and what the pages quote is made from its output:

- **outputs**: a command's output quoted in a page sits between ``<!-- output: NAME -->`` and
  ``<!-- /output -->`` and is rewritten whole from the run (``...`` marks lines left out);
- **facts**: a number in the prose is a phrase with holes (``"k_max = {k} N/m"``): the page
  must contain the phrase, and its numbers are the run's at the precision the page prints
  (rewritten in place when they are not);
- **configs**: a committed config that claims to be a command's output (its header says which)
  is that command's output, its ``[mechanism]`` paths made relative to its folder (the toolkit
  writes them resolved) so that it works from any checkout;
- **figures**: ``docs/figures/*`` are the figure runs' folders, without what changes from run
  to run (the wall times in ``summary.json``; time series and manifests are not committed).

What depends on timing (wall times, a sweep's duration, real-time lateness, the benchmarks'
tables) is a *measurement*, not an output: in an output block it is written as the regenerating
run measured it (on the shared 2-core development machine) and masked in the comparison
(``Run.measured``); the guides' benchmark and real-time tables are marked ``<!-- measured:
COMMAND -->`` and the tables only a benchmark computes ``<!-- not run: COMMAND -->``: neither is
regenerated here.

The searches that wrote the tuned configs take minutes (``haptic tune --device-options``: 3 min
for bone on two cores); ``--cheap`` (what ``tests/test_docs_numbers.py`` runs) leaves them out
and checks instead what re-derives each config's header: its coupled and replay runs (the force
errors and the buzz the header quotes) and its hand-set analysis (k_max with the handle
released, the worst case), and the pages quote those headers as they are committed.

Reproducibility: on one machine every run is bit-reproducible (two runs of this script leave the
tree clean). Across builds (BLAS, compiler, another CPU) the last digits of a coupled run can
differ: the comparison takes figures within a stated tolerance (:func:`same_figure`) and lists
the files it tolerated; a rewrite writes this machine's bytes. Outputs and facts are compared as
the pages print them (3 to 5 significant digits), exactly: a build whose rounding moves a printed
digit shows as stale, and the rewrite takes its digits.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import resource
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINKED = ("docs", "examples", "urdf")  # the repository's folders a run sees from its scratch folder
# what a run's output measures rather than computes: a wall-time line, a sweep's duration, a result
# folder's time stamp (each match is masked in the comparison)
MEASURED = (r"(?m)^wall time: .*$", r"(?m)(?<= in )[\d.]+ s(?=: \d+ ok)", r"\d{8}-\d{6}")


# -------------------- the registry
@dataclass(frozen=True)
class Run:
    """One `haptic` command, run from the scratch folder.

    Attributes:
        args: the command's arguments (paths relative to the repository's root, which the
            scratch folder mirrors; outputs go to the scratch folder).
        needs: runs that must be done first (their files are in the same scratch folder).
        prepare: writes the run's inputs into the scratch folder from the runs it needs,
            ``prepare(results, scratch)``.
        exit_code: what the command must exit with.
        folder: the result folder it writes (a glob in the scratch folder; default: ``--out``).
        measured: regexes of what the output measures (each match masked in the comparison).
        record: for a run that takes minutes, the committed file whose header is its output
            (the tuned config it wrote): ``--cheap`` reads the output from there.
        cost: CPU seconds on the 2-core development machine (for --list; measured by --list --time).
    """

    name: str
    args: tuple[str, ...]
    needs: tuple[str, ...] = ()
    prepare: Callable | None = None
    exit_code: int = 0
    folder: str | None = None
    measured: tuple[str, ...] = MEASURED
    record: str | None = None
    cost: float = 0.0


@dataclass(frozen=True)
class Output:
    """A run's output as a page quotes it, between ``<!-- output: NAME -->`` and ``<!-- /output -->``.

    ``keep``: (first, last) regex pairs of the line ranges kept, in order, ``...`` in each gap
    (empty: every line). ``shown``: the command line printed after ``$`` (None: no prompt); it is
    the run's command, or the run's with options that do not change the lines kept."""

    name: str
    doc: str
    run: str
    shown: str | None
    keep: tuple[tuple[str, str], ...] = ()
    elide: bool = True  # "..." where lines are left out (False: a page quoting one line as it is)


@dataclass(frozen=True)
class Fact:
    """Numbers in a page's prose: ``phrase`` with ``{holes}``, ``values(results)`` the holes'
    text (as the page prints it). Whitespace in the phrase matches any whitespace (lines wrap)."""

    doc: str
    phrase: str
    runs: tuple[str, ...]
    values: Callable


@dataclass(frozen=True)
class Config:
    """A committed config that is a command's output (``run`` writes it as ``out``; None: no
    command writes it any more, its header says so); ``check``: what ``--cheap`` re-derives of its
    header instead of the search, ``check(results, header) -> [(its line, the re-derived line)]``
    where they differ (its line None: missing), from the runs ``checks``
    (also run without ``--cheap`` when ``run`` is None)."""

    path: str
    run: str | None
    out: str
    checks: tuple[str, ...]
    check: Callable


@dataclass(frozen=True)
class Figure:
    """``docs/figures/<name>``: the folder ``run`` writes, without what changes run to run."""

    name: str
    run: str


@dataclass
class Done:
    """A finished run: what it printed (``output``: stdout and stderr as a terminal shows them),
    its exit code, its result folder, its CPU time [s]."""

    run: Run
    output: str
    stdout: str
    stderr: str
    exit_code: int
    scratch: Path
    cpu: float
    made: Path | None = None  # the result folder it made, for a run whose ``folder`` is a glob

    @property
    def folder(self) -> Path:
        if self.run.folder is not None:
            if self.made is None:
                raise Problem(f"run {self.run.name}: it made no new result folder {self.run.folder}")
            return self.made
        return self.scratch / self.run.args[self.run.args.index("--out") + 1]

    def summary(self, name: str = "summary.json") -> dict:
        return json.loads((self.folder / name).read_text())

    def json(self) -> dict:
        """The output of a ``--json`` run."""
        return json.loads(self.stdout)

    def number(self, pattern: str, group: int = 1) -> float:
        """A number the output prints (``pattern``'s first match, its group ``group``)."""
        match = re.search(pattern, self.output, flags=re.M)
        if match is None:
            raise Problem(f"run {self.run.name}: nothing in its output matches {pattern!r}")
        return float(match.group(group).replace("−", "-"))

    def line(self, pattern: str) -> str:
        match = re.search(rf"^.*{pattern}.*$", self.output, flags=re.M)
        if match is None:
            raise Problem(f"run {self.run.name}: no line of its output matches {pattern!r}")
        return match.group(0)


class Problem(Exception):
    """The registry and the pages or the code disagree in a way no rewrite fixes (a phrase no
    longer in its page, a run that failed): a one-line message."""


# -------------------- formatting
def minus(text: str) -> str:
    """The pages' minus sign (U+2212) for a leading ASCII one."""
    return "−" + text[1:] if text.startswith("-") else text


def num(x: float, digits: int = 2) -> str:
    """``x`` with ``digits`` decimals, the pages' minus sign."""
    return minus(f"{x:.{digits}f}")


def sig(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, without an exponent below 1e6 (``1520``, ``0.0225``)."""
    if x == 0:
        return "0"
    from math import floor, log10

    decimals = digits - 1 - floor(log10(abs(x)))
    return minus(f"{round(x, decimals):.{max(decimals, 0)}f}")


def short_exp(x: float, digits: int = 2) -> str:
    """``1.7e5`` (the pages' short exponent)."""
    mantissa, exponent = f"{x:.{digits - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


WORDS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")


# -------------------- running
def _scratch() -> Path:
    folder = Path(tempfile.mkdtemp(prefix="haptic-docs-"))
    for name in LINKED:
        (folder / name).symlink_to(ROOT / name)
    return folder


def _normalised(text: str, scratch: Path) -> str:
    """A run's output as the pages quote it: paths in the scratch folder relative to it, the
    repository's own files as ``.../`` (the reader's checkout is elsewhere)."""
    for prefix in {str(scratch.resolve()), str(scratch)}:
        text = text.replace(prefix + "/", "")
    for prefix in {str(ROOT.resolve()), str(ROOT)}:
        text = text.replace(prefix, "...")
    return text


def _cpu() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class Results:
    """The runs of one regeneration, each run once on first use (its ``needs`` first), in one
    scratch folder; ``cheap``: a run with a ``record`` is read from it instead."""

    def __init__(self, runs: dict[str, Run], cheap: bool = False, say: Callable = lambda text: None):
        self.runs, self.cheap, self.say = runs, cheap, say
        self.scratch = _scratch()
        self.done: dict[str, Done] = {}

    def __getitem__(self, name: str) -> Done:
        if name not in self.done:
            run = self.runs[name]
            for need in run.needs:
                self[need]
            self.done[name] = self._recorded(run) if self.cheap and run.record else self._run(run)
        return self.done[name]

    def _recorded(self, run: Run) -> Done:
        """The output of a run with a ``record``: the header of the config it wrote (its stdout's
        header as ``haptic tune`` writes both), then a line that stands for what tune prints after
        it and the config does not keep (the count of analyses, the command that runs it)."""
        lines = [line[2:] for line in (ROOT / run.record).read_text().splitlines() if line.startswith("# ")]
        text = "\n".join(lines + ["(not in the record)"]) + "\n"
        return Done(run, text, text, "", run.exit_code, self.scratch, 0.0)

    def _run(self, run: Run) -> Done:
        from click.testing import CliRunner

        from haptic_pin.cli.main import main

        self.say(f"$ haptic {' '.join(run.args)}")
        if run.prepare is not None:
            run.prepare(self, self.scratch)
        before = set(self.scratch.glob(run.folder)) if run.folder else set()
        started = _cpu()
        with contextlib.chdir(self.scratch):
            result = CliRunner().invoke(main, list(run.args), env={"MPLBACKEND": "Agg", "COLUMNS": "200"})
        cpu = _cpu() - started
        made = sorted(set(self.scratch.glob(run.folder)) - before) if run.folder else []
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            raise Problem(f"run {run.name}: {type(result.exception).__name__}: {result.exception}")
        if result.exit_code != run.exit_code:
            raise Problem(f"run {run.name} exited {result.exit_code} (expected {run.exit_code}): "
                          f"{result.output.strip().splitlines()[-1:]}")
        text = [_normalised(t, self.scratch) for t in (result.output, result.stdout, result.stderr)]
        return Done(run, *text, result.exit_code, self.scratch, cpu, made[-1] if made else None)

    def close(self) -> None:
        shutil.rmtree(self.scratch, ignore_errors=True)


# -------------------- outputs
OUTPUT_BLOCK = re.compile(r"<!-- output: (?P<name>[\w.-]+) -->\n(?P<body>.*?)<!-- /output -->", re.S)


def render(output: Output, done: Done) -> str:
    """The fenced block a page quotes: the prompt, then the lines kept."""
    lines = done.output.rstrip("\n").splitlines()
    if output.keep:
        kept, position = [], 0
        for first, last in output.keep:
            start = next((i for i in range(position, len(lines)) if re.search(first, lines[i])), None)
            if start is None:
                raise Problem(f"output {output.name}: no line matches {first!r} (after line {position})")
            end = next((i for i in range(start, len(lines)) if re.search(last, lines[i])), None)
            if end is None:
                raise Problem(f"output {output.name}: no line matches {last!r} after {first!r}")
            if start > position and output.elide:
                kept.append("...")
            kept += lines[start:end + 1]
            position = end + 1
        if position < len(lines) and output.elide:
            kept.append("...")
        lines = kept
    prompt = [f"$ {output.shown}"] if output.shown is not None else []
    return "```text\n" + "\n".join(prompt + lines) + "\n```\n"


def masked(block: str, measured: tuple[str, ...]) -> str:
    """The block without its measurements (each match of ``measured`` replaced by ``#``)."""
    for pattern in measured:
        block = re.sub(pattern, "#", block)
    return block


# -------------------- facts
HOLE = re.compile(r"\{(\w+)\}")


def _phrase_pattern(phrase: str) -> re.Pattern:
    parts, position = [], 0
    for match in HOLE.finditer(phrase):
        parts.append(_literal(phrase[position:match.start()]))
        parts.append(rf"(?P<{match.group(1)}>[^\s|]+?)")
        position = match.end()
    parts.append(_literal(phrase[position:]))
    return re.compile("".join(parts))


def _literal(text: str) -> str:
    return r"\s+".join(re.escape(word) for word in re.split(r"\s+", text)) if text.strip() else (
        r"\s+" if text else "")


def apply_fact(fact: Fact, text: str, values: dict[str, str], outside: list[tuple[int, int]]):
    """(the page with the fact's numbers written in, the disagreements [(hole, page's, run's)])."""
    pattern = _phrase_pattern(fact.phrase)
    matches = [m for m in pattern.finditer(text) if not any(a <= m.start() < b for a, b in outside)]
    if not matches:
        raise Problem(f"{fact.doc}: the phrase {fact.phrase!r} is not in the page (its words changed?)")
    wrong, pieces, position = [], [], 0
    for match in matches:
        for hole, value in sorted(values.items(), key=lambda kv: match.start(kv[0])):
            if match.group(hole) != value:
                wrong.append((hole, match.group(hole), value))
            pieces += [text[position:match.start(hole)], value]
            position = match.end(hole)
    pieces.append(text[position:])
    return "".join(pieces), wrong


# -------------------- configs
def relative_mechanism(text: str, path: Path, written: Path | None = None) -> str:
    """A config written at ``written`` (in the scratch folder) with its ``[mechanism]`` paths
    relative to ``path``'s folder, where it is committed (`haptic tune` writes them relative to
    where it wrote the file, which in the scratch folder goes through the repository's links)."""
    def relative(match):
        target = Path(match.group(2))
        if not target.is_absolute():
            if written is None:
                return match.group(0)
            target = (written.parent / target).resolve()
        for root in {ROOT.resolve(), ROOT}:
            with contextlib.suppress(ValueError):
                return f'{match.group(1)}"{os.path.relpath(root / target.relative_to(root), path.parent)}"'
        return match.group(0)

    return re.sub(r'^((?:urdf|loops) = )"([^"]+)"', relative, text, flags=re.M)


def header_of(path: Path) -> list[str]:
    return [line[2:] for line in path.read_text().splitlines() if line.startswith("# ")]


# -------------------- figures
def tidy(folder: Path) -> None:
    """Keep only what is the same from run to run: figures and summaries, without timings."""
    for pattern in ("*.npz", "*.csv", "*.json.tmp", ".haptic-manifest.json", ".haptic-lock"):
        for path in folder.rglob(pattern):
            path.unlink()
    for summary in folder.rglob("summary.json"):
        data = json.loads(summary.read_text())
        data.pop("wall_time", None)
        summary.write_text(json.dumps(_repository_relative(data), indent=2) + "\n")


def _repository_relative(obj):
    """A summary with the repository's files (the toolkit records them resolved, so that a result
    repeats from any folder) relative to the repository's root: the same on every checkout."""
    if isinstance(obj, dict):
        return {key: _repository_relative(value) for key, value in obj.items()}
    if isinstance(obj, list):
        return [_repository_relative(value) for value in obj]
    if isinstance(obj, str) and obj.startswith("/"):
        for root in {ROOT.resolve(), ROOT}:
            with contextlib.suppress(ValueError):
                return str(Path(obj).relative_to(root))
    return obj


def same_figure(fresh: Path, committed: Path) -> str | None:
    """None when ``fresh`` is ``committed`` byte for byte or within the tolerance across builds,
    else why not. JSON: every number within 1e-6 relative (1e-12 absolute): a coupled run's last
    digits depend on the build's floating-point rounding (BLAS, compiler, CPU). PNG: the decoded
    pixels, at most 0.2 % of them different: a curve moved by such rounding changes the
    anti-aliasing of a few pixels."""
    if not committed.exists():
        return "not committed"
    if fresh.read_bytes() == committed.read_bytes():
        return None
    if fresh.suffix == ".json":
        return _same_json(json.loads(fresh.read_text()), json.loads(committed.read_text()), fresh.name)
    if fresh.suffix == ".png":
        import matplotlib.image
        import numpy as np

        a, b = matplotlib.image.imread(fresh), matplotlib.image.imread(committed)
        if a.shape != b.shape:
            return f"{a.shape[1]}x{a.shape[0]} pixels, committed {b.shape[1]}x{b.shape[0]}"
        share = np.mean(np.any(a != b, axis=-1))
        return None if share <= 2e-3 else f"{100 * share:.2f} % of the pixels differ"
    return "differs"


def _same_json(a, b, where: str) -> str | None:
    import math

    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return f"{where}: keys {sorted(set(a) ^ set(b))} differ"
        return next((w for k in a if (w := _same_json(a[k], b[k], f"{where}.{k}"))), None)
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} items, committed {len(b)}"
        return next((w for i, (x, y) in enumerate(zip(a, b)) if (w := _same_json(x, y, f"{where}[{i}]"))), None)
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        return None if math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-12) else f"{where}: {a!r}, committed {b!r}"
    return None if a == b else f"{where}: {a!r}, committed {b!r}"


# -------------------- one pass
@dataclass
class Report:
    """What a pass found: ``stale`` (what was, or would be, rewritten), ``problems`` (what no
    rewrite fixes), ``identical`` figures bit for bit, ``tolerated`` ones within the tolerance."""

    stale: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    identical: int = 0
    tolerated: list[str] = field(default_factory=list)
    cpu: dict[str, float] = field(default_factory=dict)  # each group's runs' CPU time [s]


def regenerate(names: set[str] | None = None, write: bool = True, cheap: bool = False, say=print) -> Report:
    """Run what ``names`` (groups, outputs, facts' runs; None: everything) needs and compare it
    with the pages, the configs and the figures; rewrite what differs when ``write``."""
    from quoted import CONFIGS, FACTS, FIGURES, OUTPUTS, RUNS

    report = Report()
    runs = {r.name: r for r in RUNS}
    chosen = groups(names)
    for members in group_of().values():  # each group in a scratch folder of its own
        if not members & chosen:
            continue
        results = Results(runs, cheap=cheap, say=say)
        try:
            _outputs_and_facts(results, [o for o in OUTPUTS if o.run in members],
                               [f for f in FACTS if set(f.runs) <= members], write, report)
            for config in CONFIGS:
                if {config.run, *config.checks} & members:
                    _config(results, config, write, cheap, report)
            for figure in FIGURES:
                if figure.run in members:
                    _figure(results, figure, write, report)
            report.cpu[min(members, key=list(runs).index)] = sum(done.cpu for done in results.done.values())
        finally:
            results.close()
    return report


def _guarded(report: Report, action: Callable, *args):
    """``action(*args)``; a failure is one line in ``report.problems`` (None returned) and the
    pass goes on."""
    try:
        return action(*args)
    except Problem as problem:
        report.problems.append(str(problem))
    except Exception as error:  # (a registry entry that no longer reads its run: say which, go on)
        import traceback

        where = traceback.extract_tb(error.__traceback__)[-1]
        report.problems.append(f"{type(error).__name__}: {error} ({Path(where.filename).name}:{where.lineno})")
    return None


def _output_into(text: str, output: Output, results: Results, report: Report) -> str:
    """The page ``text`` with ``output``'s block made from its run (when more than its
    measurements differ)."""
    blocks = [m for m in OUTPUT_BLOCK.finditer(text) if m.group("name") == output.name]
    if len(blocks) != 1:
        raise Problem(f"{output.doc}: {len(blocks)} blocks <!-- output: {output.name} --> (expected 1)")
    done = results[output.run]
    fresh, old = render(output, done), blocks[0].group("body")
    if masked(fresh, done.run.measured) == masked(old, done.run.measured):
        return text
    report.stale.append(f"{output.doc}: output {output.name}\n" + _diff(old, fresh))
    return text[:blocks[0].start("body")] + fresh + text[blocks[0].end("body"):]


def _fact_into(text: str, fact: Fact, results: Results, report: Report) -> str:
    """The page ``text`` with ``fact``'s numbers the runs'."""
    outside = [m.span() for m in OUTPUT_BLOCK.finditer(text)]
    text, wrong = apply_fact(fact, text, fact.values(results), outside)
    report.stale += [f"{fact.doc}: {fact.phrase!r}: {hole} {old} -> {new}" for hole, old, new in wrong]
    return text


def _outputs_and_facts(results, outputs, facts, write, report) -> None:
    for doc in sorted({o.doc for o in outputs} | {f.doc for f in facts}):
        path = ROOT / doc
        text = original = path.read_text()
        for item in [o for o in outputs if o.doc == doc] + [f for f in facts if f.doc == doc]:
            into = _output_into if isinstance(item, Output) else _fact_into
            text = _guarded(report, into, text, item, results, report) or text
        if write and text != original:
            path.write_text(text)


def _diff(old: str, new: str) -> str:
    import difflib

    return "".join(difflib.unified_diff(old.splitlines(True), new.splitlines(True), "page", "run", n=0))


def _config(results, config: Config, write: bool, cheap: bool, report: Report) -> None:
    path = ROOT / config.path
    if cheap or config.run is None:
        def check():
            text = path.read_text()
            for old, new in config.check(results, header_of(path)):
                report.stale.append(f"{config.path}: its header says {old!r}, its runs {new!r}")
                if write and config.run is None and old is not None:  # (no search to re-run: the line)
                    text = text.replace(f"# {old}\n", f"# {new}\n")
            if write and text != path.read_text():
                path.write_text(text)
        _guarded(report, check)
        return

    def regenerate_it():
        done = results[config.run]
        fresh = relative_mechanism((done.scratch / config.out).read_text(), path, done.scratch / config.out)
        if fresh != path.read_text():
            report.stale.append(f"{config.path}\n" + _diff(path.read_text(), fresh))
            if write:
                path.write_text(fresh)
    _guarded(report, regenerate_it)


def _figure(results, figure: Figure, write: bool, report: Report) -> None:
    def one():
        fresh = results[figure.run].folder
        staged = results.scratch / f".figure-{figure.name}"
        shutil.copytree(fresh, staged)
        tidy(staged)
        committed = ROOT / "docs" / "figures" / figure.name
        names = {p.relative_to(staged) for p in staged.rglob("*") if p.is_file()}
        old = {p.relative_to(committed) for p in committed.rglob("*") if p.is_file()} if committed.exists() else set()
        changed, differ = [], bool(old - names)
        for name in sorted(names):
            why = same_figure(staged / name, committed / name)
            if why is None and (staged / name).read_bytes() == (committed / name).read_bytes():
                report.identical += 1
                continue
            differ = True
            if why is None:
                report.tolerated.append(f"docs/figures/{figure.name}/{name}")
            else:
                changed.append(f"docs/figures/{figure.name}/{name}: {why}")
        changed += [f"docs/figures/{figure.name}/{name}: no longer written" for name in sorted(old - names)]
        report.stale += changed
        if write and differ:  # (this machine's bytes, also where only the tolerance covered the change)
            shutil.rmtree(committed, ignore_errors=True)
            shutil.copytree(staged, committed)
    _guarded(report, one)


# -------------------- no run
GUIDES = sorted((ROOT / "docs" / "guide").glob("*.md"))
PAGES = ("README.md", "docs/index.md", *(f"docs/guide/{p.name}" for p in GUIDES))
SHELL_BLOCK = re.compile(r"```(?:text|console)\n\s*\$ (?:haptic|python) ")
NOT_RUN = re.compile(r"<!-- (?:measured|not run): [^>]+ -->\n(?:[^\n]*\n){0,3}?\s*```", re.S)


def check_pages() -> list[str]:
    """What needs no run: every output has one block in its page and every block a registered
    output; each fact's phrase is in its page (outside the blocks); and every block of a page
    that shows a command's output (``$ haptic``/``$ python`` in a text block) is an output or is
    marked ``<!-- measured: ... -->`` (timings, a benchmark) or ``<!-- not run: ... -->`` (data
    the repository does not ship) just above it."""
    from quoted import FACTS, OUTPUTS

    problems, names = [], {o.name: o for o in OUTPUTS}
    for page in PAGES:
        text = (ROOT / page).read_text()
        blocks = list(OUTPUT_BLOCK.finditer(text))
        for block in blocks:
            output = names.get(block.group("name"))
            if output is None or output.doc != page:
                problems.append(f"{page}: <!-- output: {block.group('name')} --> is not an output of this page "
                                "(docs/quoted.py)")
        covered = [b.span() for b in blocks] + [m.span() for m in NOT_RUN.finditer(text)]
        for shell in SHELL_BLOCK.finditer(text):
            if not any(a <= shell.start() < b for a, b in covered):
                line = text[:shell.start()].count("\n") + 1
                problems.append(f"{page}:{line}: a command's output that is neither an <!-- output: --> block nor "
                                "marked <!-- measured: ... --> or <!-- not run: ... -->")
    for output in OUTPUTS:
        found = [m for m in OUTPUT_BLOCK.finditer((ROOT / output.doc).read_text()) if m.group("name") == output.name]
        if len(found) != 1:
            problems.append(f"{output.doc}: {len(found)} blocks <!-- output: {output.name} --> (expected 1)")
    for fact in FACTS:
        text = (ROOT / fact.doc).read_text()
        outside = [m.span() for m in OUTPUT_BLOCK.finditer(text)]
        found = _phrase_pattern(fact.phrase).finditer(text)
        if not any(not any(a <= m.start() < b for a, b in outside) for m in found):
            problems.append(f"{fact.doc}: the phrase {fact.phrase!r} is not in the page")
    return problems


# -------------------- groups
def groups(names: set[str] | None = None) -> set[str]:
    """The runs of ``names`` (group names as :func:`group_of` gives them, or run names)."""
    from quoted import RUNS

    if names is None:
        return {r.name for r in RUNS}
    chosen = set()
    for group, members in group_of().items():
        if group in names or members & names:
            chosen |= members
    unknown = names - chosen - set(group_of())
    if unknown:
        raise Problem(f"unknown group or run: {', '.join(sorted(unknown))} (see --list)")
    return chosen


def group_of() -> dict[str, set[str]]:
    """The registry split into groups that share no run: the runs a group's outputs, facts,
    configs and figures need (and the runs those need), named by the group's first run. A test
    per group runs it apart (on its own worker)."""
    from quoted import CONFIGS, FACTS, RUNS

    runs = {r.name: r for r in RUNS}
    parent = {name: name for name in runs}

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def join(names):
        names = list(names)
        for other in names[1:]:
            parent[find(other)] = find(names[0])

    for run in RUNS:
        join([run.name, *run.needs])
    for fact in FACTS:
        join(fact.runs)
    for config in CONFIGS:
        join([name for name in (config.run, *config.checks) if name])
    out: dict[str, set[str]] = {}
    for name in runs:
        out.setdefault(find(name), set()).add(name)
    order = list(runs)
    return {min(members, key=order.index): members for members in out.values()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 on any disagreement")
    parser.add_argument("--cheap", action="store_true", help="leave out the runs that take minutes (see the docstring)")
    parser.add_argument("--only", action="append", help="a group or run (repeatable; see --list)")
    parser.add_argument("--list", action="store_true", help="the groups, their runs and their cost")
    options = parser.parse_args(argv)
    if options.list:
        from quoted import RUNS

        runs = {r.name: r for r in RUNS}
        for group, members in group_of().items():
            cost = sum(runs[m].cost for m in members if not (options.cheap and runs[m].record))
            print(f"{group}  (~{cost:.0f} s CPU)")
            for name in sorted(members, key=list(runs).index):
                run = runs[name]
                mark = "  [record: " + run.record + "]" if run.record else ""
                print(f"    {name:28s} haptic {' '.join(run.args)}{mark}")
        return 0
    if options.only:
        try:
            groups(set(options.only))
        except Problem as exc:
            parser.error(str(exc))  # (one line, exit 2)
    started, cpu = time.time(), _cpu()
    report = regenerate(set(options.only) if options.only else None, write=not options.check, cheap=options.cheap,
                        say=lambda text: print(text, file=sys.stderr, flush=True))
    for group, seconds in sorted(report.cpu.items(), key=lambda kv: -kv[1]):
        print(f"cpu: {group} {seconds:.1f} s")
    for line in report.stale:
        print(("stale: " if options.check else "rewritten: ") + line)
    for line in report.problems:
        print(f"problem: {line}")
    print(f"figures: {report.identical} files bit-identical, {len(report.tolerated)} within the tolerance across "
          f"builds{': ' + ', '.join(report.tolerated) if report.tolerated else ''}; "
          f"{time.time() - started:.0f} s wall, {_cpu() - cpu:.0f} s CPU ({sum(report.cpu.values()):.0f} s in the "
          f"runs), load {os.getloadavg()[0]:.1f}")
    if options.check and not report.stale and not report.problems:
        print("check: the pages, configs and figures agree with what the commands print")
    return 1 if report.problems or (options.check and report.stale) else 0


sys.path.insert(0, str(Path(__file__).resolve().parent))  # (quoted.py, the registry, beside this file)

if __name__ == "__main__":
    import regenerate  # (one copy of this module: the registry imports it by that name)

    sys.exit(regenerate.main())
