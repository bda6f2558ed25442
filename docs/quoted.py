"""What the README and the guides quote from a run, and the command that prints it (the
registry of ``docs/regenerate.py``, which runs it: read that script's docstring first).

Each fact's ``values`` reads the run as the page rounds it; a hole's value is the text the page
prints. Numbers a page gives from a benchmark script or a notebook-only computation are not
here: the benchmarks' tables are measurements (marked ``<!-- measured: ... -->`` in the pages),
and the few physics numbers that only a benchmark computes (``bench_passivity``,
``bench_buzz``, ``bench_hand_stability``, ``bench_identification``'s spreads) say so beside them.
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import tomllib
from regenerate import ROOT, WORDS, Config, Fact, Figure, Output, Problem, Run, minus, num, short_exp, sig

SIM = "examples/fivebar_planar/fivebar_planar_sim.toml"
DELTA = ("--loops", "examples/delta/delta.toml")
DELTA_SIM = "examples/delta/delta_sim.toml"
WALL_3000 = "examples/delta/delta_wall_3000.toml"
# the hand's grip divided by 4 on the delta (notebook 07, tests/test_delta.py): 300 N/m, 4 N s/m -> 75, 1
LIGHT = {"hand": {"stiffness": [75.0] * 3, "damping": [1.0] * 3}}


# -------------------- inputs
def _config_file(base: str | None, changes: dict, name: str):
    """A ``prepare``: the config ``base`` (None: the defaults) with ``changes``, written as ``name``
    by the toolkit's own schema (what ``haptic tune`` writes)."""

    def prepare(results, scratch: Path) -> None:
        import tomli_w

        from haptic_pin.cli.tune_cmd import _toml_ready  # (the TOML as haptic tune writes a config)
        from haptic_pin.config import SimulationConfig, load_config

        config = (load_config(ROOT / base) if base else SimulationConfig()).replace(changes)
        (scratch / name).write_text(tomli_w.dumps(_toml_ready(config.to_dict())))

    return prepare


def _sweep_file(results, scratch: Path) -> None:
    """The sweep file docs/guide/commands.md shows, as it shows it."""
    page = (ROOT / "docs" / "guide" / "commands.md").read_text()
    block = re.search(r"The sweep file is TOML:\n\n```toml\n(.*?)```", page, flags=re.S)
    if block is None:
        raise Problem("docs/guide/commands.md: the sweep file's TOML block is not where it was")
    (scratch / "gains.toml").write_text(block.group(1))


def _no_task(results, scratch: Path) -> None:
    """The worked example's sidecar without its [task] (docs/guide/own-mechanism.md)."""
    example = ROOT / "examples" / "fivebar_planar"
    text = (example / "fivebar_planar.toml").read_text()
    start, end = text.index("[task]"), text.index("]\n", text.index("rows = [")) + 2
    shutil.copy(example / "fivebar_planar.urdf", scratch)
    (scratch / "loops.toml").write_text(text[:start] + text[end:])


def _still(law: str | None, stiffness: float, offset: float, name: str):
    """A ``prepare`` for the delta guide's settle runs (notebook 07's): the law of ``law`` (None:
    delta_sim's, the paper's) against a wall of ``stiffness`` [N/m], the hand held still
    ``offset`` [m] along the wall's normal from the analysed contact (the pose the Z-width run
    analysed, read from its zwidth.json) for 2 s."""

    def prepare(results, scratch: Path) -> None:
        from haptic_pin.config import load_config
        from haptic_pin.mechanism import Mechanism
        from haptic_pin.stability.predictive import still_session

        pose = results["figure-delta"].summary("zwidth.json")["pose"]
        _config_file(law or DELTA_SIM, {"control": "closed", "environment": {"stiffness": stiffness}},
                     f"{name}.toml")(results, scratch)
        config = load_config(scratch / f"{name}.toml")
        task = Mechanism.from_urdf(None, loops=ROOT / DELTA[1]).task
        session = still_session(config, pose, offset, 2.0, task=task)
        rows = np.column_stack([session.time, session.pose])
        header = ",".join(("t", *task.axes))
        np.savetxt(scratch / f"{name}.csv", rows, delimiter=",", header=header, comments="", fmt="%.17g")

    return prepare


# -------------------- runs
def _simulate(name, *args, **kw):
    return Run(name, ("simulate", *args), **kw)


def _stability(name, *args, **kw):
    return Run(name, ("stability", *args), **kw)


def _swing(name, law, k, offset):
    return _simulate(name, *DELTA, "--config", f"{name}.toml", "--session", f"{name}.csv", "--no-plots", "--out",
                     name, needs=("figure-delta",), prepare=_still(law, k, offset, name), cost=1.0)


RUNS = [
    # the paper's device, its defaults
    Run("simulate", ("simulate",), folder="haptic-results/simulate-*", cost=4.0),
    _simulate("simulate-3s", "--duration", "3", "--no-plots", "--json", cost=1.5),
    _simulate("simulate-3s-kp", "--duration", "3", "--kp", "0.3", "--no-plots", "--json", cost=1.5),
    _simulate("simulate-coupled", "--mode", "coupled", "--no-plots", "--json", cost=1.5),
    _simulate("simulate-inertia-none", "--config", "inertia_none.toml", "--control", "closed", "--no-plots", "--json",
              prepare=_config_file(None, {"controller": {"inertia": "none"}}, "inertia_none.toml"), cost=1.5),
    _simulate("simulate-bone", "--mode", "coupled", "--control", "closed", "--duration", "3", "--config",
              "docs/bone.toml", "--no-plots", "--json", cost=1.5),
    Run("model", ("model",), cost=2.5),
    _stability("stability", "--no-plots", cost=0.8),
    _stability("stability-virtual-mass", "--kp", "1", "--virtual-mass", "0.5", "--no-plots", cost=0.8),
    _stability("figure-stability", "--model", "physical", "--kp", "20", "--out", "figures/stability", cost=2.0),
    _stability("stability-why", "--config", "/dev/null", "--why", "--no-plots", cost=6.0),
    _stability("stability-kp20", "--config", "/dev/null", "--kp", "20", "--configured-hand", "--no-plots", cost=1.0),
    _stability("stability-bone", "--config", "docs/bone.toml", "--no-plots", cost=4.0),
    _stability("figure-loop", "--config", "/dev/null", "--zwidth", "--k-max", "8000", "--out", "figures/loop",
               cost=10.0),
    _stability("figure-loop-tuned", "--config", "docs/bone.toml", "--zwidth", "--k-max", "8000", "--out",
               "figures/loop-tuned", cost=12.0),
    _simulate("figure-passivity", "--config", "docs/bone_passive_light.toml", "--out", "figures/passivity", cost=22.0),
    Run("tune-2483", ("tune", "--target", "2483"), exit_code=1, cost=18.0),
    Run("tune-delay", ("tune", "--target", "2483", "--delay", "1", "--allow-damping"), cost=28.0),
    Run("identify", ("identify", "--out", "ident"), cost=20.0),
    _simulate("simulate-ident", "--model", "ident", "--control", "open", needs=("identify",),
              folder="haptic-results/simulate-*", cost=2.5),
    _simulate("simulate-soft-identified", "--config", "docs/soft_identified.toml", "--model", "ident", "--no-plots",
              "--json", needs=("identify",), cost=3.0),
    Run("sweep", ("sweep", "gains.toml", "--out", "gains", "--criterion", "closed_loop.fy.rms < 0.05 and stable"),
        prepare=_sweep_file, cost=12.0),
    _simulate("simulate-run", "--no-plots", "--out", "run", cost=1.5),
    Run("view", ("view", "--result", "run", "--html", "run.html"), needs=("simulate-run",), cost=3.0),
    # the worked example (docs/guide/own-mechanism.md)
    Run("fivebar-model", ("model", "--loops", "examples/fivebar_planar/fivebar_planar.toml"), cost=1.0),
    Run("fivebar-no-task", ("model", "--loops", "loops.toml"), prepare=_no_task, exit_code=1, cost=1.0),
    _simulate("fivebar-simulate", "--config", SIM, "--no-plots", cost=1.5),
    _stability("fivebar-stability", "--config", SIM, "--out", "fivebar-stability", cost=3.0),
    Run("fivebar-tune", ("tune", "--config", SIM, "--target", "2000", "--out", "tuned.toml"), exit_code=1, cost=10.0),
    Run("fivebar-tune-damping", ("tune", "--config", SIM, "--target", "2000", "--allow-damping", "--out", "tuned.toml"),
        needs=("fivebar-tune",), cost=15.0),
    # the delta (docs/guide/delta.md)
    _stability("figure-delta", *DELTA, "--config", DELTA_SIM, "--zwidth", "--why", "--out", "figures/delta",
               cost=15.0),
    _simulate("figure-delta-simulate", *DELTA, "--config", WALL_3000, "--out", "figures/delta-simulate", cost=3.0),
    _stability("delta-tuned-range", *DELTA, "--config", WALL_3000, "--k-max", "200000", "--configured-hand",
               "--no-plots", cost=2.0),
    _stability("delta-tuned-light", *DELTA, "--config", "tuned_light.toml", "--k-max", "200000", "--configured-hand",
               "--no-plots", prepare=_config_file(WALL_3000, LIGHT, "tuned_light.toml"), cost=2.0),
    _stability("delta-open", *DELTA, "--config", "open.toml", "--k-max", "200000", "--configured-hand", "--no-plots",
               prepare=_config_file(DELTA_SIM, {"control": "open", "controller": {"inertia": "none"}}, "open.toml"),
               cost=2.0),
    _stability("delta-open-light", *DELTA, "--config", "open_light.toml", "--k-max", "200000", "--configured-hand",
               "--no-plots", prepare=_config_file(DELTA_SIM, {"control": "open", "controller": {"inertia": "none"},
                                                              **LIGHT}, "open_light.toml"), cost=2.0),
    _swing("swing-tuned-3000", WALL_3000, 3000.0, -0.002),
    _swing("swing-tuned-5000", WALL_3000, 5000.0, -0.002),
    _swing("swing-paper-3000", None, 3000.0, -0.002),
    _swing("swing-paper-5000", None, 5000.0, -0.002),
    _swing("swing-paper-3000-1mm", None, 3000.0, -0.001),
    _swing("swing-paper-5000-1mm", None, 5000.0, -0.001),
]


def _tuned(key: str, config: str, tune_args: tuple | None, loops: tuple = ()):
    """A tuned config's runs: the search that wrote it (minutes: ``record``; None: no command
    writes it any more), and what re-derives its header: its coupled and replay runs (tune's
    ranking runs: 3 s of the config's session) and its hand-set analysis."""
    search = [] if tune_args is None else [
        Run(f"tune-{key}", ("tune", *loops, *tune_args, "--out", f"{key}.toml"), record=config, cost=TUNE_COST[key])]
    return search + [
        _stability(f"stability-{key}", *loops, "--config", config, "--json", cost=6.0),
        _simulate(f"coupled-{key}", *loops, "--config", config, "--mode", "coupled", "--duration", "3", "--no-plots",
                  "--json", cost=1.5),
        _simulate(f"replay-{key}", *loops, "--config", config, "--mode", "replay", "--control", "closed",
                  "--duration", "3", "--no-plots", "--json", cost=1.5),
    ]


# CPU seconds of each search on the 2-core development machine (load 2-7): measured 2026-12-20
TUNE_COST = {"bone-every-hand": 142.0, "falcon": 31.0, "omega": 33.0}
TUNED = {
    "bone-every-hand": ("docs/bone_every_hand.toml", ("--target", "2483", "--device-options"), ()),
    "falcon": ("examples/delta/delta_falcon_every_hand.toml",
               ("--config", DELTA_SIM, "--target", "3000", "--device-options"), DELTA),
    "omega": ("examples/delta/delta_omega_every_hand.toml",
              ("--config", DELTA_SIM, "--target", "5000", "--device-options"), DELTA),
    # `haptic tune ... --target 3000 --robust` wrote these before tune asked every law to hold with
    # the handle released; it now refuses every law of that search (their headers say so)
    "wall-3000": (WALL_3000, None, DELTA),
    "wall-5000": ("examples/delta/delta_wall_5000.toml", None, DELTA),
}
for _key, (_config, _args, _loops) in TUNED.items():
    RUNS += _tuned(_key, _config, _args, _loops)


def check_tuned(key: str):
    """What a tuned config's header says that its own runs re-derive (the search is not re-run):
    the law's k_max and the released handle's (its hand-set analysis, to the digits the header
    prints), the robust worst case where it is a hand of the set, the force errors of its
    replay and coupled runs and the coupled run's buzz (tune's own formatting of them). The line
    on the coupled runs at every hand of the set is not re-derived (twelve more runs)."""

    def check(results, header: list[str]) -> list[tuple]:
        from haptic_pin.tuning import buzz_summary, error_summary

        stability = results[f"stability-{key}"].json()
        cases = {c["name"]: c for c in stability["hand_set"]["cases"]}
        top = stability["loop_that_runs"]["k_range"][1]
        rows = [a for a in stability["task"] if a in ("x", "y", "z")]
        errors = {"coupled": _errors(results[f"coupled-{key}"], rows)}
        replay = results[f"replay-{key}"]
        unstable = re.search(r"^Warning: .*unstable", replay.stderr, flags=re.M)  # (tune's stability_warning)
        errors["replay"] = {"why": unstable.group(0)} if unstable else _errors(replay, rows)
        row = {"errors": errors}
        configured = cases["configured hand"]["k_max_sampled"]
        released = next(c for c in cases.values() if c["kind"] == "released")["k_max_sampled"]
        k_text = "above the search range" if configured is None or configured >= top else f"{configured:.5g} N/m"
        expected = {  # each header line tune writes, from its old line (for the parts the runs do not give)
            "force errors at": lambda old: f"{old.split(': ', 1)[0]}: {error_summary(row)}",
            "buzz on the hand": lambda old: buzz_summary(row),
            "k_max (loop that runs): ": lambda old: f"k_max (loop that runs): {k_text}{old[old.index(' >= '):]}",
            "with the handle released: ": lambda old: "with the handle released: " + (
                "stable to the top of the range" if released is None else f"k_max {released:.5g} N/m"),
        }
        pairs = []
        for start, line_of in expected.items():
            old = next((h for h in header if h.startswith(start)), None)
            if old is None:  # (headers written before tune printed the buzz and the released handle)
                if start.startswith(("force", "k_max")):
                    pairs.append((None, start))
            elif line_of(old) != old:
                pairs.append((old, line_of(old)))
        worst = next((h for h in header if h.startswith("robust worst case: ")), None)
        if worst is not None and "(" in worst:
            name = worst.split("(", 1)[1].rsplit(")", 1)[0]
            if name in cases:
                k = cases[name]["k_max_sampled"]
                k_text = f"{top:.5g}" if k is None else f"{k:.5g}"
                if not worst.startswith(f"robust worst case: {k_text} N/m"):
                    pairs.append((worst, f"robust worst case: {k_text} N/m ({name})"))
        return pairs

    return check


def _errors(done, rows) -> dict:
    """A run's force errors as tune's ranking reads them: the RMS over the whole run on the
    translation rows [N], and the coupled run's buzz."""
    summary = done.json()["closed_loop"]
    out = {f"f{a}_rms": summary[f"f{a}"]["rms"] for a in rows}
    rendering = summary["rendering"]
    axis = rendering.get("buzz_axis")
    out.update(diverged=summary["diverged_at"] is not None, buzz_ratio=rendering.get("buzz_ratio") or math.nan,
               buzz_axis=axis, buzz_band=rendering["axes"][axis]["buzz_band"] if axis else math.nan)
    return out


CONFIGS = [Config(path, None if args is None else f"tune-{key}", f"{key}.toml",
                  (f"stability-{key}", f"coupled-{key}", f"replay-{key}"), check_tuned(key))
           for key, (path, args, _) in TUNED.items()]

FIGURES = [Figure("simulate", "simulate"), Figure("stability", "figure-stability"), Figure("loop", "figure-loop"),
           Figure("loop-tuned", "figure-loop-tuned"), Figure("passivity", "figure-passivity"),
           Figure("delta", "figure-delta"), Figure("delta-simulate", "figure-delta-simulate")]


# -------------------- outputs
COMMANDS, HAND, OWN, PASSIVITY = ("docs/guide/commands.md", "docs/guide/hand.md", "docs/guide/own-mechanism.md",
                                  "docs/guide/passivity.md")
README, CHECKS, PYTHON, RENDERING, DELTA_MD, VIEW = ("README.md", "docs/guide/checks.md", "docs/guide/python.md",
                                                    "docs/guide/rendering.md", "docs/guide/delta.md",
                                                    "docs/guide/view.md")
FIRST_TABLE = (r"^(replay|coupled) mode", r"^\s+tz\s")
OUTPUTS = [
    Output("simulate", COMMANDS, "simulate", "haptic simulate", (FIRST_TABLE, (r"^closed_loop\s+fx", r"^\s+tz\s"),
                                                                 (r"^wall time", r"files in"))),
    Output("simulate-ident", COMMANDS, "simulate-ident", "haptic simulate --model ident --control open",
           ((r"^replay mode", r"^\s+tz\s"),)),
    Output("model", COMMANDS, "model", "haptic model", ((r"^workspace:", r"-> every joint"),)),
    Output("stability", COMMANDS, "stability", "haptic stability --no-plots",
           ((r"^k = 331 N/m: continuous", r"^k_max sampled"),)),
    Output("stability-why", COMMANDS, "stability-why", "haptic stability --config /dev/null --why --no-plots",
           ((r"^the loop that runs", r"hand's damping doubled"),)),
    Output("tune-delay", COMMANDS, "tune-delay", "haptic tune --target 2483 --delay 1 --allow-damping"),
    Output("tune-delay-rendering", RENDERING, "tune-delay", "haptic tune --target 2483 --delay 1 --allow-damping",
           ((r"^law:", r"^no simulated candidate"),)),
    Output("identify", COMMANDS, "identify",
           "haptic identify --out ident        # (the 'identify:' lines are progress, on stderr)",
           ((r"^identify: designing", r"^elbow_left\.mcx "), (r"^wrist_pitch\.viscous", r"files in ident/"))),
    Output("sweep", COMMANDS, "sweep", 'haptic sweep gains.toml --out gains --criterion '
           '"closed_loop.fy.rms < 0.05 and stable"'),
    Output("stability-bone", HAND, "stability-bone", "haptic stability --config docs/bone.toml --no-plots",
           ((r"^k_max sampled", r"^the handle released"),)),
    Output("tune-2483", HAND, "tune-2483", "haptic tune --target 2483", ((r"^Error:", r"^Error:"),)),
    Output("tune-bone-design", HAND, "tune-bone-every-hand",
           "haptic tune --target 2483 --device-options --out bone_design.toml",
           ((r"^law:", r"^buzz on the hand"), (r"^with the handle", r"^  tried: .*renders it"))),
    Output("fivebar-model", OWN, "fivebar-model", "haptic model --loops examples/fivebar_planar/fivebar_planar.toml"),
    Output("fivebar-no-task", OWN, "fivebar-no-task", None, ((r"^Error:", r"^Error:"),)),
    Output("fivebar-simulate", OWN, "fivebar-simulate", f"haptic simulate --config {SIM} --no-plots",
           ((r"^Warning", r"^closed_loop\s+fx"), (r"^\s+fy\s", r"^\s+fy\s"))),
    Output("fivebar-stability", OWN, "fivebar-stability", f"haptic stability --config {SIM}",
           ((r"^the loop that runs", r"^1-dof reduction"),)),
    Output("fivebar-tune", OWN, "fivebar-tune", f"haptic tune --config {SIM} --target 2000 --out tuned.toml",
           ((r"^Error:", r"^Error:"),)),
    Output("fivebar-tune-damping", OWN, "fivebar-tune-damping",
           f"haptic tune --config {SIM} --target 2000 --allow-damping --out tuned.toml",
           ((r"^haptic tune", r"^buzz on the hand"), (r"^with the handle released", r"^run it"))),
    Output("not-passive", PASSIVITY, "figure-passivity", None, ((r"not passive on", r"not passive on"),), elide=False),
]


# -------------------- facts
def loops(results, name="simulate"):
    summary = results[name].summary()
    return summary.get("open_loop"), summary.get("closed_loop")


def worst_closed(results) -> str:
    return f"{max(abs(loops(results)[1][a]['steady_mean_percent_fs']) for a in ('fx', 'fy', 'tx', 'ty', 'tz')):.2f}"


def ratios(results) -> dict:
    open_, closed = loops(results)
    r = [open_[a]["rms"] / closed[a]["rms"] for a in ("fx", "fy")]
    return {"lo": f"{int(min(r))}", "hi": f"{int(max(r)) + 1}"}


SHARE = r"^  \w+\s+([\d.]+) %"  # a motor's share of its peak torque in haptic model's output


def n(done, pattern: str, spec: str) -> str:
    """The number ``pattern`` finds in a run's output, formatted by ``spec``."""
    return format(done.number(pattern), spec)


NUMBER = r"([\d.]+(?:e[+-]?\d+)?)"


def k_max(done, pattern=rf"^k_max sampled: {NUMBER} N/m") -> float:
    return done.number(pattern)


def why(done, element: str) -> float:
    return done.number(rf"^  {re.escape(element)}\s+([\d.]+) N/m")


def hand_set(done) -> dict[str, str]:
    """The hand set's rows of a ``haptic stability --config`` output, by name."""
    section = done.output.split("over the hand set", 1)[1].split("\nworst over the hand set", 1)[0]
    rows = (re.match(r"^  (\S.*?)\s*((?:k_max|UNSTABLE|stable to) .*)$", line) for line in section.splitlines()[1:])
    return {row.group(1): row.group(2) for row in rows if row}


def hand_k(done, name) -> float:
    return float(re.search(r"k_max ([\d.]+) N/m", hand_set(done)[name]).group(1))


def buzz(summary: dict) -> tuple[float, str]:
    rendering = summary["rendering"]
    return rendering["buzz_ratio"], rendering["buzz_axis"]


def rest(results, name, *keys):
    value = results[name].json()
    for key in keys:
        value = value[key]
    return value


def zwidth_b(results, k: float) -> str:
    """The virtual damping at which the Z-width's k_max(b) reaches ``k`` [N s/m], linear
    interpolation between its grid points (the delta guide's "about 6.2 / 10.1 N s/m")."""
    z = results["figure-delta"].summary("zwidth.json")
    b, kb = np.array(z["b"]), np.array([np.inf if v is None else v for v in z["k_max_sampled"]])
    i = int(np.nonzero(kb >= k)[0][0])
    return f"{b[i - 1] + (k - kb[i - 1]) / (kb[i] - kb[i - 1]) * (b[i] - b[i - 1]):.1f}"


def zwidth_ratios(results, k_index: int) -> str:
    z = results["figure-loop-tuned"].summary("zwidth.json")["buzz"]
    r = [x for x in z["ratio"][k_index] if x is not None]
    return f"{sig(min(r), 2)}–{sig(max(r), 2)}"


def swing(results, name) -> str:
    f_user = np.load(results[name].folder / "timeseries.npz")["closed_loop_f_user"]
    return f"{np.ptp(f_user[-500:, 2]):.2g}" if np.ptp(f_user[-500:, 2]) < 1 else f"{np.ptp(f_user[-500:, 2]):.1f}"


def config_value(path: str, *keys):
    """A committed config's value (a per-row list: its first row, x)."""
    value = tomllib.loads((ROOT / path).read_text())
    for key in keys:
        value = value[key]
    return value[0] if isinstance(value, list) else value


def header_line(path: str, start: str) -> str:
    return next(line[2:] for line in (ROOT / path).read_text().splitlines() if line.startswith(f"# {start}"))


def design_row(path: str) -> dict:
    """The delta hand guide's table row of a tuned config: its law and its header's margins."""
    released = re.search(r"k_max ([\d.]+) N/m", header_line(path, "with the handle released")).group(1)
    loud = re.search(r"at most ([\d.]+) x", header_line(path, "coupled at every hand")).group(1)  # (as printed)
    return {"kp": f"{config_value(path, 'controller', 'kp'):g}", "ki": f"{config_value(path, 'controller', 'ki'):g}",
            "b": f"{config_value(path, 'environment', 'damping'):g}", "rk": f"{float(released):.0f}",
            "bz": loud}


# the hands hand.md names as the first to fail the bone design's first two device options (a page's
# hole holds no spaces: a run that names another hand is a Problem to rewrite by hand)
FIRST_FAILS = ("light stylus grip", "stylus spread: mass low, damping low, stiffness high")


def _tried(done, option: str, suffix: str) -> dict:
    """The buzz ratio and band of the first hand that fails a device option `haptic tune
    --device-options` tried, as its ``tried:`` line prints them (the hand: FIRST_FAILS)."""
    line = done.line(rf"  tried: {re.escape(option)}")
    found = re.search(r"a hand of the set: (.+?): buzz on the hand ([\d.]+) x the detection threshold on \w+ "
                      r"\(([\d.]+) Hz\)", line)
    if found is None:
        raise Problem(f"tune-bone-every-hand: the line for {option!r} names no failing hand: {line}")
    if found.group(1) != FIRST_FAILS[int(suffix) - 1]:
        raise Problem(f"docs/guide/hand.md names {FIRST_FAILS[int(suffix) - 1]!r} as the first hand that fails "
                      f"{option!r}; the run names {found.group(1)!r}: rewrite the sentence")
    return {f"r{suffix}": found.group(2), f"f{suffix}": found.group(3)}


def _f(doc, phrase, runs, values):
    return Fact(doc, phrase, tuple(runs), values)


FACTS = [
    # ---- README
    _f(README, "steady mean {x} N (x), {y} N (y), from 10 %", ["simulate"], lambda r: {
        "x": num(loops(r)[0]["fx"]["steady_mean"]), "y": num(loops(r)[0]["fy"]["steady_mean"])}),
    _f(README, "steady mean ≤ {p} % of full scale on every axis, RMS {lo}–{hi}× below open loop", ["simulate"],
       lambda r: {"p": worst_closed(r), **ratios(r)}),
    _f(README, "the paper's 1-dof reading gives k_max = {k} N/m", ["stability"],
       lambda r: {"k": n(r["stability"], r'^k_max sampled \(T.*?\): ([\d.]+) N/m', ".0f")}),
    _f(README, "with the default law, is stable to ~{k} N/m for the configured hand", ["stability-why"],
       lambda r: {"k": f"{k_max(r['stability-why']):.0f}"}),
    _f(README, "p.k_max_sampled  # ~{k} N/m: the paper's law", ["stability-why"],
       lambda r: {"k": f"{k_max(r['stability-why']):.0f}"}),
    _f(README, '["steady_mean"]  # about {v} N: the unmodelled weight', ["simulate-3s"],
       lambda r: {"v": format(rest(r, "simulate-3s", "open_loop", "fy", "steady_mean"), ".2f")}),
    _f(README, "with encoders of 4× the counts, K_p {kp}, K_i {ki} 1/s and {b} N·s/m of virtual damping",
       ["stability-bone-every-hand"],
       lambda r: {k: design_row("docs/bone_every_hand.toml")[k] for k in ("kp", "ki", "b")}),
    # ---- the paper against the toolkit (checks.md)
    _f(CHECKS, "675 poses reachable, one assembly mode, cond(J) ≤ {c}, motors at ≤ {p} % of peak torque", ["model"],
       lambda r: {"c": r["model"].line(r"cond\(J\) max").split()[2],  # (as printed: no second rounding)
                  "p": f"{max(float(x) for x in re.findall(SHARE, r['model'].output, re.M)):.0f}"}),
    _f(CHECKS, "steady mean {x} N (x), {y} N (y), RMS {rx} / {ry} N", ["simulate"], lambda r: {
        "x": num(loops(r)[0]["fx"]["steady_mean"]), "y": num(loops(r)[0]["fy"]["steady_mean"]),
        "rx": num(loops(r)[0]["fx"]["rms"]), "ry": num(loops(r)[0]["fy"]["rms"])}),
    _f(CHECKS, "the endoscope's weight alone is {p} % of the small", ["simulate"],
       lambda r: {"p": f"{abs(loops(r)[0]['tz']['steady_mean_percent_fs']):.0f}"}),
    _f(CHECKS, "steady mean ≤ {p} % of full scale on every axis, RMS {lo}–{hi}× below open loop", ["simulate"],
       lambda r: {"p": worst_closed(r), **ratios(r)}),
    _f(CHECKS, "acceleration noise) stays, {n} N RMS", ["simulate"],
       lambda r: {"n": f"{max(loops(r)[1][a]['noise_rms'] for a in ('fx', 'fy')):.2f}"}),
    _f(CHECKS, "(paper's reading k_max = {k} N/m;", ["stability"],
       lambda r: {"k": n(r["stability"], r'^k_max sampled \(T.*?\): ([\d.]+) N/m', ".0f")}),
    _f(CHECKS, "gives K_p = 20 a k_max of {k} N/m", ["figure-stability"],
       lambda r: {"k": n(r["figure-stability"], r'^k_max sampled \(T.*?\): ([\d.]+) N/m', ".0f")}),
    _f(CHECKS, "unstable at every k with K_p = 20 (a {f} Hz mode) and stable to {k} N/m with the default gains",
       ["stability-kp20", "stability-why"],
       lambda r: {"f": n(r["stability-kp20"], r'UNSTABLE at every k from 0 N/m \(a ([\d.]+) Hz', ".0f"),
                  "k": f"{k_max(r['stability-why']):.0f}"}),
    _f(CHECKS, "limits the loop to ~{k} N/m ({k2} N/m without that filter)", ["stability-why"],
       lambda r: {"k": sig(k_max(r["stability-why"]), 2),
                  "k2": sig(why(r["stability-why"], "no acceleration filter (raw difference)"), 3)}),
    _f(CHECKS, "the coupled bone run is stable, unsaturated, RMS error {x} / {y} N", ["simulate-bone"],
       lambda r: {a: f"{rest(r, 'simulate-bone', 'closed_loop', f'f{a}', 'rms'):.2f}" for a in ("x", "y")}),
    _f(CHECKS, "the replay's RMS error falls from {x0} / {y0} N to {x1} / {y1} N (x / y); the steady mean, {px} / "
       "{py} % of full scale", ["simulate", "simulate-inertia-none"], lambda r: {
           "x0": f"{loops(r)[1]['fx']['rms']:.3f}", "y0": f"{loops(r)[1]['fy']['rms']:.3f}",
           **{f"{a}1": f"{rest(r, 'simulate-inertia-none', 'closed_loop', f'f{a}', 'rms'):.3f}" for a in "xy"},
           **{f"p{a}": num(rest(r, "simulate-inertia-none", "closed_loop", f"f{a}", "steady_mean_percent_fs"))
              for a in "xy"}}),
    # ---- Python (python.md)
    _f(PYTHON, '["steady_mean"]  # about {v} N: 10 % of the weight', ["simulate-3s-kp"],
       lambda r: {"v": f"{rest(r, 'simulate-3s-kp', 'open_loop', 'fy', 'steady_mean'):.1f}"}),
    _f(PYTHON, '"paper").k_max  # {k} N/m, Delta_2 = 0', ["stability-virtual-mass"],
       lambda r: {"k": n(r["stability-virtual-mass"], r'^k_max continuous: ([\d.]+) N/m', ".2f")}),
    _f(PYTHON, '"physical", 1e-3)  # {k} N/m at 1 kHz', ["figure-stability"],
       lambda r: {"k": n(r["figure-stability"], r'^k_max sampled \(T.*?\): ([\d.]+) N/m', ".1f")}),
    _f(PYTHON, '# ~{k} N/m, a ~{f} Hz mode (the configured hand)', ["stability-why"],
       lambda r: {"k": f"{k_max(r['stability-why']):.0f}",
                  "f": n(r["stability-why"], r'just above: a ([\d.]+) Hz mode', ".0f")}),
    # ---- the commands (commands.md)
    _f(COMMANDS, "(−{lo} … −{hi} % FS per axis here", ["simulate"], lambda r: {
        "lo": f"{min(-loops(r)[1][a]['steady_mean_percent_fs'] for a in ('fx', 'fy', 'tx', 'ty', 'tz')):.2f}",
        "hi": f"{max(-loops(r)[1][a]['steady_mean_percent_fs'] for a in ('fx', 'fy', 'tx', 'ty', 'tz')):.2f}"}),
    _f(COMMANDS, "the steady mean is at most {p} % FS on every axis (fx, fy: {x} / {y} %) and the RMS {rx} / {ry} N",
       ["simulate-soft-identified"], lambda r: {
           "p": f"{max(abs(rest(r, 'simulate-soft-identified', 'closed_loop', a, 'steady_mean_percent_fs')) for a in ('fx', 'fy', 'tx', 'ty', 'tz')):.2f}",  # noqa: E501
           **{a: minus(f"{rest(r, 'simulate-soft-identified', 'closed_loop', f'f{a}', 'steady_mean_percent_fs'):+.2f}")
              for a in "xy"},
           **{f"r{a}": f"{rest(r, 'simulate-soft-identified', 'closed_loop', f'f{a}', 'rms'):.3f}" for a in "xy"}}),
    _f(COMMANDS, "with the layer it renders 2483 N/m with no saturation, RMS {x} / {y} N, damping {d} % of the samples",
       ["figure-passivity"], lambda r: {
           **{a: f"{r['figure-passivity'].summary()['closed_loop'][f'f{a}']['rms']:.3f}" for a in "xy"},
           "d": f"{100 * r['figure-passivity'].summary()['closed_loop']['passivity']['active_fraction']:.1f}"}),
    _f(COMMANDS, "the tuned law of `docs/bone.toml` renders it (RMS error {x} N on x, {y} N on y)", ["simulate-bone"],
       lambda r: {a: f"{rest(r, 'simulate-bone', 'closed_loop', f'f{a}', 'rms'):.2f}" for a in "xy"}),
    _f(COMMANDS, "The default laws and the tuned bone law stay below it ({lo}–{hi} ×)",
       ["simulate-coupled", "simulate-bone"], lambda r: {
           "lo": f"{min(rest(r, 'simulate-coupled', l, 'rendering', 'buzz_ratio') for l in ('open_loop', 'closed_loop')):.2f}",  # noqa: E501
           "hi": f"{rest(r, 'simulate-bone', 'closed_loop', 'rendering', 'buzz_ratio'):.2f}"}),
    _f(COMMANDS, "the open-loop law's steady error drops from {x0} / {y0} N to {x1} / {y1} N and its RMS from {rx0} / "
       "{ry0} N to {rx1} / {ry1} N", ["simulate", "simulate-ident"], lambda r: {
           "x0": num(loops(r)[0]["fx"]["steady_mean"]).replace("−", "-"),
           "y0": num(loops(r)[0]["fy"]["steady_mean"]).replace("−", "-"),
           "x1": f"{loops(r, 'simulate-ident')[0]['fx']['steady_mean']:.3f}",
           "y1": f"{loops(r, 'simulate-ident')[0]['fy']['steady_mean']:.3f}",
           "rx0": f"{loops(r)[0]['fx']['rms']:.2f}", "ry0": f"{loops(r)[0]['fy']['rms']:.2f}",
           "rx1": f"{loops(r, 'simulate-ident')[0]['fx']['rms']:.3f}",
           "ry1": f"{loops(r, 'simulate-ident')[0]['fy']['rms']:.3f}"}),
    _f(COMMANDS, "it finds K_p = {kp} with b = {b} N s/m (k_max {k} N/m)", ["tune-delay"], lambda r: {
        "kp": n(r["tune-delay"], r'^law: K_p = ([\d.]+)', "g"),
        "b": n(r["tune-delay"], r'^law: .*b = ([\d.]+) N s/m', "g"),
        "k": n(r["tune-delay"], r'^k_max \(loop that runs\): ([\d.]+) N/m', ".0f")}),
    _f(COMMANDS, "the roll's validation error is {v} %", ["identify"],
       lambda r: {"v": n(r["identify"], r'^wrist_roll\s+[\d.]+\s+[\d.e-]+\s+([\d.]+)%', ".1f")}),
    # ---- the hand (hand.md)
    _f(HAND, "k_max {k} N/m with the configured hand, unstable at every k for the light grip, {n} corners of the "
       "spread and the released handle", ["stability-why"], lambda r: {
           "k": f"{k_max(r['stability-why']):.0f}",
           "n": WORDS[sum("UNSTABLE" in v for k, v in hand_set(r["stability-why"]).items() if "spread" in k)]}),
    _f(HAND, "the line above gives the rate ({v} N/s for K_i = 250 1/s", ["stability-bone"],
       lambda r: {"v": n(r["stability-bone"], r'nothing holds: ([\d.]+) N/s', "g")}),
    _f(HAND, "(k_max {a} and {b} N/m at the two light, lightly damped corners), {k} N/m with the handle released",
       ["stability-bone-every-hand"], lambda r: {
           "a": f"{_hand_json_k(r, 'stylus spread: mass low, damping low, stiffness high'):.0f}",
           "b": f"{_hand_json_k(r, 'stylus spread: mass low, damping low, stiffness low'):.0f}",
           "k": f"{_hand_json_k(r, 'released handle (no hand)'):.0f}"}),
    _f(HAND, "stable at every hand but buzz at or just above the threshold (the first hand that fails: "
       f"{FIRST_FAILS[0]}, {{r1}} x at {{f1}} Hz); a faster F/T sensor does not change that "
       f"({FIRST_FAILS[1]}, {{r2}} x at {{f2}} Hz)",
       ["tune-bone-every-hand"], lambda r: {**_tried(r["tune-bone-every-hand"], "the device as configured", "1"),
                                            **_tried(r["tune-bone-every-hand"], "F/T sensor bandwidth", "2")}),
    _f(HAND, "unsaturated and below the detection threshold at every hand of the set (at most {m} x)",
       ["stability-bone-every-hand"], lambda r: {"m": design_row("docs/bone_every_hand.toml")["bz"]}),
    _f(HAND, "its integral winds up on the sensor's bias at {v} N/s (at its clamp in {t} s)",
       ["stability-bone-every-hand"], lambda r: _drift(r["stability-bone-every-hand"])),
    _f(HAND, "| Falcon, 3000 N/m | K_p {kp}, K_i {ki} 1/s, b {b} N s/m | above 20000 / {rk} N/m | stable, unsaturated, "
       "buzz at most {bz} x |", ["stability-falcon"],
       lambda r: design_row("examples/delta/delta_falcon_every_hand.toml")),
    _f(HAND, "| omega.3, 5000 N/m | K_p {kp}, K_i {ki} 1/s, b {b} N s/m | above 20000 / {rk} N/m | stable, "
       "unsaturated, buzz at most {bz} x |", ["stability-omega"],
       lambda r: design_row("examples/delta/delta_omega_every_hand.toml")),
    # ---- the worked example (own-mechanism.md)
    _f(OWN, "4.5 N along both axes at once takes {p} % of each drive's peak", ["fivebar-model"],
       lambda r: {"p": n(r["fivebar-model"], r'^  motor_a\s+([\d.]+) %', ".0f")}),
    _f(OWN, "the default law renders at most ~{k} N/m on this wall, and at 2000 N/m a {f} Hz mode grows, doubling "
       "every {d} s", ["fivebar-simulate"], lambda r: {
           "k": sig(r["fivebar-simulate"].number(r"unstable for k above ([\d.]+) N/m"), 3),
           "f": n(r["fivebar-simulate"], r'at this k: a ([\d.]+) Hz mode', "g"),
           "d": n(r["fivebar-simulate"], r'doubles in ([\d.]+) s', ".2f")}),
    _f(OWN, "its 1-dof reduction along the wall's normal give k_max {k} N/m", ["fivebar-stability"],
       lambda r: {"k": f"{k_max(r['fivebar-stability']):.0f}"}),
    _f(OWN, "(|z| = {z} just above it)", ["fivebar-stability"],
       lambda r: {"z": r["fivebar-stability"].line(r"just above:").rsplit("|z| = ", 1)[1].split()[0]}),
    _f(OWN, "and with the handle released ({k} N/m, above 1.25 x 2000)", ["fivebar-tune-damping"],
       lambda r: {"k": n(r["fivebar-tune-damping"], r'with the handle released: k_max ([\d.]+)', ".0f")}),
    _f(OWN, "one-third-octave band is {v} of the pen-hold", ["fivebar-tune-damping"],
       lambda r: {"v": n(r["fivebar-tune-damping"], r'^buzz on the hand .*?: ([\d.]+) x', ".2f")}),
    # ---- the delta (delta.md)
    _f(DELTA_MD, "renders {k} N/m on the delta (the 1-dof reduction: {kr} N/m)", ["figure-delta"], lambda r: {
        "k": f"{k_max(r['figure-delta']):.0f}",
        "kr": n(r["figure-delta"], r'^1-dof reduction .*?: k_max ([\d.]+) N/m', ".0f")}),
    _f(DELTA_MD, "it needs a virtual damping of about {b3} / {b5} N s/m to reach them", ["figure-delta"],
       lambda r: {"b3": zwidth_b(r, 3000.0), "b5": zwidth_b(r, 5000.0)}),
    _f(DELTA_MD, "(exact encoders: {k} N/m), then the grip (the hand's damping doubled: {h} N/m) and the PI "
       "integral's lag at the ~{f} Hz", ["figure-delta"], lambda r: {
           "k": f"{why(r['figure-delta'], 'exact encoders (true q, v, a)'):.0f}",
           "h": f"{why(r['figure-delta'], 'hand' + chr(39) + 's damping doubled (a firmer grip)'):.0f}",
           "f": n(r["figure-delta"], r'just above: a ([\d.]+) Hz mode', ".0f")}),
    _f(DELTA_MD, "(no inertia feed-forward, K_p {kp}, K_i {ki} 1/s) is predicted stable to ~{k} N/m ({kl} with the "
       "grip ÷ 4)", ["delta-tuned-range", "delta-tuned-light"], lambda r: {
           "kp": f"{config_value(WALL_3000, 'controller', 'kp'):g}",
           "ki": f"{config_value(WALL_3000, 'controller', 'ki'):g}",
           "k": short_exp(k_max(r["delta-tuned-range"])), "kl": short_exp(k_max(r["delta-tuned-light"]))}),
    _f(DELTA_MD, "it settles ({a} / {b} N of swing over the last 0.5 s) at 3000 and 5000 N/m, where the paper's law "
       "bounces ({c} / {d} N; held 1 mm less deep, Coulomb friction holds the paper's law at 3000 N/m, {e} N, not at "
       "5000, {f} N)", [f"swing-{n}" for n in ("tuned-3000", "tuned-5000", "paper-3000", "paper-5000",
                                                "paper-3000-1mm", "paper-5000-1mm")], lambda r: {
           "a": swing(r, "swing-tuned-3000"), "b": swing(r, "swing-tuned-5000"), "c": swing(r, "swing-paper-3000"),
           "d": swing(r, "swing-paper-5000"), "e": swing(r, "swing-paper-3000-1mm"),
           "f": swing(r, "swing-paper-5000-1mm")}),
    _f(DELTA_MD, "the same delta reaches {k} N/m with the nominal grip, {kl} N/m with a light one",
       ["delta-open", "delta-open-light"],
       lambda r: {"k": f"{k_max(r['delta-open']):.0f}", "kl": f"{k_max(r['delta-open-light']):.0f}"}),
    # ---- what the user feels (rendering.md)
    _f(RENDERING, "open loop {o} × ({oa}), closed loop {c} × ({ca}) — while the force error above 100 Hz swings "
       "{lo}–{hi} N peak-to-peak", ["simulate-coupled"], lambda r: _coupled_buzz(r)),
    _f(RENDERING, "--no-plots`): {v} × on {a} (F_T {f} N at {hz} Hz)", ["simulate-bone"], lambda r: _bone_buzz(r)),
    _f(RENDERING, '"{n} of 16 points stable by the analysis were run; the buzz on the hand is felt at {felt} of {n2} '
       '({lo} to {hi} dB over', ["figure-delta"], lambda r: _zwidth_line(r["figure-delta"])),
    _f(RENDERING, "the whole grid): {n} of 16 run, felt at {felt} of {n2}, {lo} to {hi} dB over it ({r0} × at {k0} "
       "N/m, {r1} × at {k1} N/m, {r2} × at {k2} N/m, {r3} × at {k3} N/m", ["figure-loop-tuned"], lambda r: {
           **{k: v for k, v in _zwidth_line(r["figure-loop-tuned"]).items()},
           **{f"r{i}": zwidth_ratios(r, i) for i in range(4)},
           **{f"k{i}": sig(k, 3) for i, k in
              enumerate(r["figure-loop-tuned"].summary("zwidth.json")["buzz"]["k"])}}),
    # ---- the passivity layer, the view
    _f(PASSIVITY, "the worst error is larger (fy max {v} N against", ["figure-passivity"],
       lambda r: {"v": f"{r['figure-passivity'].summary()['closed_loop']['fy']['max_abs']:.2f}"}),
    _f(VIEW, "the default 10 s session): {n} frames, a {mb} MB page", ["view"], lambda r: {
        "n": n(r["view"], r'\((\d+) frame', ".0f"), "mb": n(r["view"], r'([\d.]+) MB', ".2f")}),
]


def _hand_json_k(results, name) -> float:
    """k_max of one hand of the bone design's hand-set analysis [N/m]."""
    cases = {c["name"]: c for c in results["stability-bone-every-hand"].json()["hand_set"]["cases"]}
    return cases[name]["k_max_sampled"]


def _drift(done) -> dict:
    drift = done.json()["hand_set"].get("released_drift")
    if not drift:
        raise Problem(f"run {done.run.name}: no released drift in its JSON")
    clamp = min(t for t in drift["time_to_clamp"] if t is not None)
    return {"v": f"{max(drift['rate']):.3g}", "t": f"{clamp:.3g}"}


def _coupled_buzz(results) -> dict:
    summary = results["simulate-coupled"].json()
    (o, oa), (c, ca) = buzz(summary["open_loop"]), buzz(summary["closed_loop"])
    p2p = [summary[l]["rendering"]["axes"][a]["hf100_p2p"] for l in ("open_loop", "closed_loop") for a in ("fx", "fy")]
    return {"o": f"{o:.3f}", "oa": oa, "c": f"{c:.3f}", "ca": ca, "lo": f"{min(p2p):.2f}", "hi": f"{max(p2p):.2f}"}


def _bone_buzz(results) -> dict:
    loop = results["simulate-bone"].json()["closed_loop"]
    ratio, axis = buzz(loop)
    axes = loop["rendering"]["axes"][axis]
    return {"v": f"{ratio:.3f}", "a": axis, "f": f"{axes['buzz_amplitude']:.3f}", "hz": f"{axes['buzz_frequency']:.0f}"}


def _zwidth_line(done) -> dict:
    match = re.search(r"(\d+) of 16 points stable by the analysis were run; the buzz on the hand is felt at (\d+) of "
                      r"(\d+) \((-?\d+) to (-?\d+) dB", done.output)
    if match is None:
        raise Problem(f"run {done.run.name}: no Z-width buzz line")
    return dict(zip(("n", "felt", "n2", "lo", "hi"), match.groups()))
