"""The hostile sample of hardening round 3 (issue 25): what a hostile user tries, case by case.

A case is a command line run in a fresh folder that its ``setup`` fills (the user's files, planted
first), or a Python ``scenario``. A command case is *handled* when:

- it ends within the time limit (a FIFO or a lost cluster must not hang it);
- its exit code is the one expected (1: an error; 2: a usage error; 0: a whole run);
- on failure, stderr is one line ``Error: ...``, without a traceback, quoting no ``secret`` (a
  file's contents it must not echo);
- every file planted is still there, unchanged, and nothing else is left (no result folder, no
  staging folder, no ``sweep.json``) unless the case expects a whole run.

``owner`` names who fixes a case: "harden" (this branch) or "lead" (the configuration's own schema
and the loop sidecar's, on main). ``python tests/hostile/run.py`` runs them all.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SHORT_SWEEP = '[overrides]\ncontrol = "closed"\n[overrides.session]\nduration = 0.3\n'


@dataclass
class Case:
    category: str
    name: str
    args: list
    code: int = 1
    setup: object = None
    """callable(folder) planting the user's files (paths relative to the folder)."""
    secret: str | None = None
    owner: str = "harden"
    timeout: float = 240.0
    fragment: str | None = None
    """Text the error line must hold, if any."""
    env: dict | None = None
    """Environment variables of the run (then always a subprocess)."""


@dataclass
class Scenario:
    category: str
    name: str
    run: object
    """callable(folder) -> (handled, note)."""
    owner: str = "harden"
    timeout: float = 600.0


@dataclass
class Outcome:
    case: object
    handled: bool
    note: str = ""
    seconds: float = 0.0
    details: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------- helpers
IN_PROCESS = False
"""Run ``haptic`` in this process (click's CliRunner) rather than a subprocess: set by the runner's
worker process, whose own time limit catches a hang."""


def haptic(folder, *args, timeout=240.0, env=None):
    """``haptic ARGS`` in ``folder``: a subprocess (a hang is a timeout, not a stuck caller), or
    in this process when :data:`IN_PROCESS` (the same exit code, stdout and stderr)."""
    if IN_PROCESS and not env:
        from types import SimpleNamespace

        from click.testing import CliRunner

        from haptic_pin.cli.main import main

        here = os.getcwd()
        os.chdir(folder)
        try:
            result = CliRunner().invoke(main, [str(a) for a in args])
        finally:
            os.chdir(here)
        stderr = result.stderr
        if result.exception is not None and not isinstance(result.exception, SystemExit):  # (uncaught: a traceback)
            import traceback

            stderr += "Traceback (most recent call last):\n" + "".join(traceback.format_exception(result.exception))
        return SimpleNamespace(returncode=result.exit_code, stdout=result.stdout, stderr=stderr)
    full_env = {**os.environ, **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "haptic_pin.cli.main", *map(str, args)],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=full_env,
        stdin=subprocess.DEVNULL,
    )


def snapshot(folder: Path) -> dict:
    """{relative path: sha256 or 'dir' / 'fifo' / 'socket' / 'link->target'} of every entry."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = Path(root) / name
            rel = str(path.relative_to(folder))
            if path.is_symlink():
                out[rel] = f"link->{os.readlink(path)}"
            elif path.is_dir():
                out[rel] = "dir"
            elif path.is_fifo():
                out[rel] = "fifo"
            elif path.is_socket():
                out[rel] = "socket"
            else:
                out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def write(folder: Path, name: str, text: str | bytes) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    return path


def nested(depth: int, kind: str) -> str:
    if kind == "json":
        return '{"a": ' + "[" * depth + "]" * depth + "}"
    return "a = " + "[" * depth + "]" * depth + "\n"


def identified_model(folder: Path) -> dict:
    """A small valid model.json (the default device's nominal parameters), written to model/."""
    import numpy as np

    from haptic_pin import Mechanism
    from haptic_pin.identification.model import IdentifiedModel
    from haptic_pin.identification.regressor import INERTIAL_NAMES

    mech = Mechanism.default()
    m = mech.model
    names, theta = [], []
    for i in range(1, m.njoints):
        names += [f"{m.names[i]}.{p}" for p in INERTIAL_NAMES]
        theta += list(m.inertias[i].toDynamicParameters())
    for kind, value in (("armature", 1e-5), ("coulomb", 0.01), ("viscous", 1e-4)):
        names += [f"{j}.{kind}" for j in mech.independent_joints]
        theta += [value] * mech.n_ind
    n = mech.n_ind
    model = IdentifiedModel(tuple(names), np.array(theta), tuple(mech.independent_joints), np.ones(n), np.zeros(n),
                            1e-3)
    model.write(folder / "model")
    return json.loads((folder / "model" / "model.json").read_text())


def model_case(change):
    def setup(folder):
        data = identified_model(folder)
        change(data)
        write(folder, "model/model.json", json.dumps(data))

    return setup


def sidecar_case(change):
    """The default sidecar (its URDF by absolute path) with one change, as sc.toml."""

    def setup(folder):
        import tomli_w
        import tomllib

        from haptic_pin.sidecar import default_spec_path

        path = default_spec_path()
        data = tomllib.loads(path.read_text())
        data["urdf"] = str(path.parent / data["urdf"])
        change(data)
        write(folder, "sc.toml", tomli_w.dumps(data))

    return setup


def recorded_run(summary_change=None, series_change=None, periods=200, rate=1000.0):
    """A ``haptic run`` result folder of the built-in device, as a log device reads it (rec/:
    summary.json's rate and device, timeseries.npz's status and samples: the device resting at
    its home pose, no force), with one change to the summary's dict or the series' dict."""

    def setup(folder):
        import numpy as np

        from haptic_pin import Mechanism

        mech = Mechanism.default()
        n, m = mech.n_ind, mech.task.n
        summary = {"rate": rate, "device": {"name": "simulated", "mechanism": mech.model.name,
                                            "joints": list(mech.independent_joints), "task_axes": list(mech.task.axes),
                                            "max_rate": 1e4, "command_window": 0.5, "torque_limit": [None] * n,
                                            "measures": ["wrench"]}}
        series = {"status": np.ones(periods, dtype=np.int32), "sample_q": np.tile(mech.home, (periods, 1)),
                  "sample_v": np.zeros((periods, n)), "sample_a": np.zeros((periods, n)),
                  "sample_wrench": np.zeros((periods, m)), "sample_flags": np.full(periods, 4, dtype=np.uint32)}
        if summary_change is not None:
            summary_change(summary)
        if series_change is not None:
            series_change(series)
        write(folder, "rec/summary.json", json.dumps(summary))
        np.savez(folder / "rec" / "timeseries.npz", **series)

    return setup


def fifo(name):
    def setup(folder):
        os.mkfifo(folder / name)

    return setup


def sock(name):
    def setup(folder):
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(folder / name))
        setup.keep = s  # (kept open while the case runs)

    return setup


BILLION_LAUGHS = (
    '<?xml version="1.0"?>\n<!DOCTYPE robot [\n<!ENTITY a "aaaaaaaaaa">\n'
    + "".join(f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">\n' for i in range(9))
    + ']>\n<robot name="&j;"><link name="base"/></robot>\n'
)
EXTERNAL_ENTITY = (
    '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
    '<robot name="r"><link name="&x;"/></robot>\n'
)
EXTERNAL_DTD = '<?xml version="1.0"?>\n<!DOCTYPE robot SYSTEM "http://127.0.0.1:9/robot.dtd">\n<robot name="r"/>\n'


def passwd_first_line() -> str:
    try:
        return Path("/etc/passwd").read_text().splitlines()[0]
    except (OSError, IndexError):
        return "root:x:0:0"


# ---------------------------------------------------------------------------- command cases
def command_cases() -> list[Case]:
    C = []
    sim = ["simulate", "--duration", "0.3", "--no-plots"]
    # --- left behind on error
    C += [
        Case("left behind", "identify: bad --data", ["identify", "--data", "log.csv"], 1,
             lambda f: write(f, "log.csv", "t [s],q.motor_left [rad]\n0,0\n")),
        Case("left behind", "identify: --data missing", ["identify", "--data", "nope.csv"], 1),
        Case("left behind", "identify: bad --fixture", ["identify", "--data", "log.csv", "--fixture", "fx.csv"], 1,
             lambda f: (write(f, "log.csv", "garbage\n"), write(f, "fx.csv", "garbage\n"))),
        Case("left behind", "sweep --workers 0", ["sweep", "sw.toml", "--workers", "0", "--out", "o"], 1,
             lambda f: write(f, "sw.toml", SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')),
        Case("left behind", "sweep: two engines", ["sweep", "sw.toml", "--workers", "1", "--dask-local", "1"], 1,
             lambda f: write(f, "sw.toml", SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')),
        Case("left behind", "sweep: unreachable scheduler",
             ["sweep", "sw.toml", "--scheduler", "tcp://127.0.0.1:9", "--out", "o"], 1,
             lambda f: write(f, "sw.toml", SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')),
        Case("left behind", "sweep: a bad criterion", ["sweep", "sw.toml", "--criterion", "nope < 1", "--out", "o"], 1,
             lambda f: write(f, "sw.toml", SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')),
        Case("left behind", "simulate: a session leaving the workspace", [*sim, "--session", "far.csv", "--out", "o"],
             1, lambda f: write(f, "far.csv", "t,x,y,rx,ry,rz\n" + "".join(f"{i/100},1,1,0,0,0\n" for i in range(20)))),
    ]
    # --- sweeps
    def sweep_file(text):
        return lambda f: write(f, "sw.toml", text)

    axes = '[axes]\n"controller.kp" = '
    C += [
        Case("sweeps", "samples = inf", ["sweep", "sw.toml"], 1, sweep_file("[sweep]\nsamples = inf\n" + SHORT_SWEEP)),
        Case("sweeps", "samples = nan", ["sweep", "sw.toml"], 1, sweep_file("[sweep]\nsamples = nan\n" + SHORT_SWEEP)),
        Case("sweeps", "seed = 1e26", ["sweep", "sw.toml"], 1, sweep_file("[sweep]\nseed = 1e26\n" + SHORT_SWEEP)),
        Case("sweeps", "linspace of inf", ["sweep", "sw.toml"], 1,
             sweep_file(SHORT_SWEEP + axes + "{ linspace = [0.1, inf, 3] }\n")),
        Case("sweeps", "linspace n = nan", ["sweep", "sw.toml"], 1,
             sweep_file(SHORT_SWEEP + axes + "{ linspace = [0.1, 1, nan] }\n")),
        Case("sweeps", "linspace n = inf", ["sweep", "sw.toml"], 1,
             sweep_file(SHORT_SWEEP + axes + "{ linspace = [0.1, 1, inf] }\n")),
        Case("sweeps", "uniform of nan", ["sweep", "sw.toml"], 1,
             sweep_file(SHORT_SWEEP + '[axes]\n"device.mass_scale" = { uniform = [nan, 1] }\n')),
        Case("sweeps", "a grid of 10^10 points", ["sweep", "sw.toml"], 1,
             sweep_file(SHORT_SWEEP + '[axes]\n"controller.kp" = { linspace = [0.1, 1, 100000] }\n'
                        '"controller.ki" = { linspace = [1, 100, 100000] }\n'), fragment="more than 100000 points"),
        Case("sweeps", "samples = 10^12", ["sweep", "sw.toml"], 1,
             sweep_file("[sweep]\nsamples = 1000000000000\n" + SHORT_SWEEP)),
        Case("sweeps", "a binary sweep file", ["sweep", "sw.toml"], 1, lambda f: write(f, "sw.toml", os.urandom(256))),
        Case("sweeps", "a Latin-1 sweep file", ["sweep", "sw.toml"], 1,
             lambda f: write(f, "sw.toml", "# café\n[sweep]\n".encode("latin-1"))),
        Case("sweeps", "a deep spec", ["sweep", "sw.toml"], 1, lambda f: write(f, "sw.toml", nested(5000, "toml"))),
        Case("sweeps", "a deep inline table", ["sweep", "sw.toml"], 1,
             lambda f: write(f, "sw.toml", "a = " + "{b = " * 400 + "1" + "}" * 400 + "\n")),
        Case("sweeps", "a criterion of a long sum",
             ["sweep", "sw.toml", "--criterion", "+".join(["controller.kp"] * 120) + " < 1"], 1,
             sweep_file(SHORT_SWEEP + axes + "[0.5]\n")),
        Case("sweeps", "a deeply nested not",
             ["sweep", "sw.toml", "--criterion", "not " * 400 + "controller.kp < 1"], 1,
             sweep_file(SHORT_SWEEP + axes + "[0.5]\n")),
        Case("sweeps", "a criterion of 10^5 characters", ["sweep", "sw.toml", "--criterion", "(" * 50000 + ")" * 50000],
             1, sweep_file(SHORT_SWEEP + axes + "[0.5]\n")),
        Case("sweeps", "a sweep file that is a FIFO", ["sweep", "sw.toml"], 1, fifo("sw.toml"), timeout=60),
        Case("sweeps", "--resume of a folder that is not a sweep", ["sweep", "--resume", "d"], 1,
             lambda f: write(f, "d/notes.txt", "mine")),
        Case("sweeps", "--resume of a sweep.json that is /dev/zero", ["sweep", "--resume", "d"], 1,
             lambda f: (os.makedirs(f / "d"), os.symlink("/dev/zero", f / "d" / "sweep.json"))),
    ]
    # --- the identified model
    def model_args():
        return [*sim, "--control", "open", "--json", "--model", "model"]

    C += [
        Case("identified model", "a negative mass", model_args(), 1,
             model_case(lambda d: d["parameters"].__setitem__("motor_left.m", -1.0))),
        Case("identified model", "an infinite armature", model_args(), 1,
             model_case(lambda d: d["parameters"].__setitem__("motor_left.armature", float("inf")))),
        Case("identified model", "a negative Coulomb level", model_args(), 1,
             model_case(lambda d: d["parameters"].__setitem__("motor_left.coulomb", -0.1))),
        Case("identified model", "friction_velocity 0", model_args(), 1,
             model_case(lambda d: d.__setitem__("friction_velocity", 0.0))),
        Case("identified model", "friction_velocity negative", model_args(), 1,
             model_case(lambda d: d.__setitem__("friction_velocity", -1.0))),
        Case("identified model", "friction_velocity NaN", model_args(), 1,
             model_case(lambda d: d.__setitem__("friction_velocity", float("nan")))),
        Case("identified model", "an inertia that is not a rigid body's", model_args(), 1,
             model_case(lambda d: d["parameters"].__setitem__("motor_left.Ixx", 10.0))),
        Case("identified model", "a missing key", model_args(), 1,
             model_case(lambda d: d["parameters"].pop("motor_left.coulomb"))),
        Case("identified model", "parameters as a list", model_args(), 1,
             model_case(lambda d: d.__setitem__("parameters", [1, 2, 3]))),
        Case("identified model", "parameters as a string", model_args(), 1,
             model_case(lambda d: d.__setitem__("parameters", "abc"))),
        Case("identified model", "drive_gain of the wrong length", model_args(), 1,
             model_case(lambda d: d.__setitem__("drive_gain", [1.0]))),
        Case("identified model", "a binary model.json", model_args(), 1,
             lambda f: write(f, "model/model.json", os.urandom(300))),
        Case("identified model", "a deep model.json", model_args(), 1,
             lambda f: write(f, "model/model.json", nested(100000, "json"))),
        Case("identified model", "model.json is /dev/zero", model_args(), 1,
             lambda f: (os.makedirs(f / "model"), os.symlink("/dev/zero", f / "model" / "model.json"))),
        Case("identified model", "a valid model runs", model_args(), 0, model_case(lambda d: None)),
    ]
    # --- the sidecar's values of the wrong type (the sidecar's schema: the lead's)
    sc = ["model", "--loops", "sc.toml", "--points", "2", "--json"]
    C += [
        Case("sidecar types", "passive_seed a string", sc, 1,
             sidecar_case(lambda d: d["independent"].__setitem__("passive_seed", "abc")), owner="lead"),
        Case("sidecar types", "passive_seed a list", sc, 1,
             sidecar_case(lambda d: d["independent"].__setitem__("passive_seed", [1, 2])), owner="lead"),
        Case("sidecar types", "[tool] a string", sc, 1, sidecar_case(lambda d: d.__setitem__("tool", "x")),
             owner="lead"),
        Case("sidecar types", "the tool frame an integer", sc, 1,
             sidecar_case(lambda d: d["tool"].__setitem__("frame", 3)), owner="lead"),
        Case("sidecar types", "an actuator an integer", sc, 1,
             sidecar_case(lambda d: d["actuators"].__setitem__("motor_left", 3)), owner="lead"),
        Case("sidecar types", "urdf an integer", sc, 1, sidecar_case(lambda d: d.__setitem__("urdf", 3)), owner="lead"),
    ]
    # --- nesting
    C += [
        Case("nesting", "a deep TOML config", [*sim, "--config", "c.toml"], 1,
             lambda f: write(f, "c.toml", nested(10000, "toml"))),
        Case("nesting", "a deep JSON config", [*sim, "--config", "c.json"], 1,
             lambda f: write(f, "c.json", nested(100000, "json"))),
        Case("nesting", "a deep TOML sidecar", sc, 1, lambda f: write(f, "sc.toml", nested(10000, "toml"))),
        Case("nesting", "a deep YAML sidecar", ["model", "--loops", "r.yaml", "--urdf", "u.urdf"], 1,
             lambda f: (write(f, "r.yaml", "a: " + "[" * 5000 + "]" * 5000 + "\n"), write(f, "u.urdf", "<robot/>"))),
        Case("nesting", "a YAML alias bomb", ["model", "--loops", "r.yaml", "--urdf", "u.urdf"], 1,
             lambda f: (write(f, "r.yaml", 'a: &a ["x","x","x","x","x","x","x","x","x"]\n' + "".join(
                 f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 9) + "]\n" for i in range(9))),
                 write(f, "u.urdf", "<robot/>"))),
    ]
    # --- special files
    secret = passwd_first_line()
    C += [
        Case("special files", "/dev/zero as a session", [*sim, "--session", "/dev/zero"], 1),
        Case("special files", "/dev/zero as a config", [*sim, "--config", "/dev/zero"], 1),
        Case("special files", "/dev/zero as a URDF", ["model", "--urdf", "/dev/zero"], 1),
        Case("special files", "/dev/zero as a sidecar", ["model", "--loops", "/dev/zero"], 1),
        Case("special files", "/dev/urandom as a log", ["identify", "--data", "/dev/urandom"], 1),
        Case("special files", "a FIFO as a session", [*sim, "--session", "p"], 1, fifo("p"), timeout=60),
        Case("special files", "a FIFO as a config", [*sim, "--config", "p.toml"], 1, fifo("p.toml"), timeout=60),
        Case("special files", "a FIFO as a sidecar", ["model", "--loops", "p.toml"], 1, fifo("p.toml"), timeout=60),
        Case("special files", "a FIFO as a URDF", ["model", "--urdf", "p.urdf"], 1, fifo("p.urdf"), timeout=60),
        Case("special files", "a FIFO as a log", ["identify", "--data", "p.csv"], 1, fifo("p.csv"), timeout=60),
        Case("special files", "a socket as a session", [*sim, "--session", "s.sock"], 1, sock("s.sock"), timeout=60),
        Case("special files", "a folder as a config", [*sim, "--config", "d"], 2, lambda f: os.makedirs(f / "d")),
        Case("special files", "a folder as a session", [*sim, "--session", "d"], 2, lambda f: os.makedirs(f / "d")),
        Case("special files", "a folder as model.json", [*sim, "--model", "m"], 1,
             lambda f: os.makedirs(f / "m" / "model.json")),
        Case("special files", "a session with a 2 MB cell", [*sim, "--session", "big.csv"], 1,
             lambda f: write(f, "big.csv", "t,x,y,rx,ry,rz\n0," + "1" * 2_000_000 + ",0,0,0,0\n")),
        Case("special files", "a symlink to /etc/passwd as a session", [*sim, "--session", "s.csv"], 1,
             lambda f: os.symlink("/etc/passwd", f / "s.csv"), secret=secret),
        Case("special files", "a symlink to /etc/passwd as a log", ["identify", "--data", "s.csv"], 1,
             lambda f: os.symlink("/etc/passwd", f / "s.csv"), secret=secret),
        Case("special files", "a symlink to /etc/passwd as a sidecar", ["model", "--loops", "s.yaml"], 1,
             lambda f: os.symlink("/etc/passwd", f / "s.yaml"), secret=secret),
        Case("special files", "a session row of secrets", [*sim, "--session", "s.csv"], 1,
             lambda f: write(f, "s.csv", "t,x,y,rx,ry,rz\n0,0,0.16,0,0,0\n1,hunter2-secret,0,0,0,0\n"),
             secret="hunter2-secret"),
        Case("special files", "a session file over the size limit", [*sim, "--session", "s.csv"], 1,
             lambda f: write(f, "s.csv", "t,x,y,rx,ry,rz\n" + "0,0,0.16,0,0,0\n" * 2000),
             fragment="HAPTIC_MAX_FILE_MB", env={"HAPTIC_MAX_FILE_MB": "0.01"}),
    ]
    # --- extreme numbers
    C += [
        Case("extreme numbers", "--seed 1e26", [*sim, "--seed", "1e26"], 2),
        Case("extreme numbers", "--seed 2^64", [*sim, "--seed", str(2**64)], 2),
        Case("extreme numbers", "identify --seed -1", ["identify", "--seed", "-1"], 2),
        Case("extreme numbers", "--kd 1e308", [*sim, "--kd", "1e308"], 2),
        Case("extreme numbers", "--kp -inf", [*sim, "--kp", "-inf"], 2),
        Case("extreme numbers", "--rate 1e300", [*sim, "--rate", "1e300"], 2),
        Case("extreme numbers", "--duration 1e-300", [*sim, "--duration", "1e-300"], 1),
        Case("extreme numbers", "stability --sample-time 1e-300", ["stability", "--sample-time", "1e-300"], 2),
        Case("extreme numbers", "stability --sample-time 1e300", ["stability", "--sample-time", "1e300"], 2),
        Case("extreme numbers", "stability --stiffness 1e300", ["stability", "--stiffness", "1e300"], 2),
        Case("extreme numbers", "stability --device-mass 1e-300", ["stability", "--device-mass", "1e-300"], 2),
        Case("extreme numbers", "stability at the gain bounds", ["stability", "--no-plots", "--kp", "1e6", "--ki",
             "1e8", "--kd", "1e6", "--stiffness", "1e9"], 0),
        Case("extreme numbers", "tune --target 1e300", ["tune", "--target", "1e300"], 2),
        Case("extreme numbers", "tune --margin nan", ["tune", "--target", "331", "--margin", "nan"], 2),
        Case("extreme numbers", "identify --period 1e-300", ["identify", "--period", "1e-300"], 2),
        Case("extreme numbers", "sweep --lost-timeout 0", ["sweep", "sw.toml", "--lost-timeout", "0"], 2,
             lambda f: write(f, "sw.toml", SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')),
        Case("extreme numbers", "seed = 1e26 in a config", [*sim, "--config", "c.toml"], 1,
             lambda f: write(f, "c.toml", "seed = 1e26\n"), owner="lead"),
        Case("extreme numbers", "observer_jerk negative", [*sim, "--config", "c.toml"], 1,
             lambda f: write(f, "c.toml", '[controller]\ninertia = "observer"\nobserver_jerk = -5.0\n'), owner="lead"),
    ]
    # --- XML entities
    C += [
        Case("XML entities", "billion laughs", ["model", "--urdf", "b.urdf"], 1,
             lambda f: write(f, "b.urdf", BILLION_LAUGHS), fragment="entity"),
        Case("XML entities", "an external entity", ["model", "--urdf", "x.urdf"], 1,
             lambda f: write(f, "x.urdf", EXTERNAL_ENTITY), secret=secret),
        Case("XML entities", "an external DTD", ["model", "--urdf", "d.urdf"], 1,
             lambda f: write(f, "d.urdf", EXTERNAL_DTD)),
        Case("XML entities", "not a robot", ["model", "--urdf", "n.urdf"], 1,
             lambda f: write(f, "n.urdf", "<html><body>hello</body></html>")),
        Case("XML entities", "/etc/passwd as a URDF", ["model", "--urdf", "/etc/passwd"], 1, secret=secret),
    ]
    # --- haptic run (the real-time loop): its options, its config section, its log device
    run = ["run", "--control", "closed", "--no-plots"]
    log = [*run, "--device", "log:rec", "--duration", "0.1"]
    secret = passwd_first_line()

    def rt(owner="realtime", **kw):
        return {"owner": owner, **kw}

    C += [
        Case("haptic run", "run --duration 0", [*run, "--duration", "0"], 2, **rt()),
        Case("haptic run", "run --duration nan", [*run, "--duration", "nan"], 2, **rt()),
        Case("haptic run", "run --rate 1e300", [*run, "--rate", "1e300"], 2, **rt()),
        Case("haptic run", "run --rate 20 kHz", [*run, "--rate", "20000"], 2, **rt(fragment="10000")),
        Case("haptic run", "run --device-timeout -1", [*run, "--device-timeout", "-1"], 2, **rt()),
        Case("haptic run", "run --max-saturated inf", [*run, "--max-saturated", "inf"], 2, **rt()),
        Case("haptic run", "run --max-misses -1", [*run, "--max-misses", "-1"], 2, **rt()),
        Case("haptic run", "run --priority 100", [*run, "--priority", "100"], 2, **rt()),
        Case("haptic run", "run --seed 1e26", [*run, "--seed", "1e26"], 2, **rt()),
        Case("haptic run", "run: both laws", ["run", "--no-plots"], 1, **rt(fragment="one law")),
        Case("haptic run", "run: [realtime] priority = 1000", [*run, "--config", "c.toml"], 1,
             lambda f: write(f, "c.toml", "[realtime]\npriority = 1000\n"), **rt(fragment="realtime.priority")),
        Case("haptic run", "run: [realtime] device_timeout = nan", [*run, "--config", "c.toml"], 1,
             lambda f: write(f, "c.toml", "[realtime]\ndevice_timeout = nan\n"),
             **rt(fragment="realtime.device_timeout")),
        Case("haptic run", "run: [realtime] an unknown key", [*run, "--config", "c.toml"], 1,
             lambda f: write(f, "c.toml", "[realtime]\nwatchdog = 1\n"), **rt()),
        Case("haptic run", "run: /dev/zero as a config", [*run, "--config", "/dev/zero"], 1, **rt()),
        Case("haptic run", "run: a FIFO as a config", [*run, "--config", "p.toml"], 1, fifo("p.toml"),
             **rt(timeout=60)),
        Case("haptic run", "run: an unknown device", [*run, "--device", "usb"], 1, **rt(fragment="unknown device")),
        Case("haptic run", "run: a plugin that is not a library", [*run, "--device", "plugin:p.so"], 1,
             lambda f: write(f, "p.so", os.urandom(512)), **rt()),
        Case("haptic run", "run: a log folder missing", [*run, "--device", "log:nope"], 1, **rt()),
        Case("haptic run", "run: a log whose summary is /etc/passwd", log, 1,
             lambda f: (recorded_run()(f), os.remove(f / "rec" / "summary.json"),
                        os.symlink("/etc/passwd", f / "rec" / "summary.json")), **rt(secret=secret)),
        Case("haptic run", "run: a log whose summary is deep", log, 1,
             lambda f: (recorded_run()(f), write(f, "rec/summary.json", nested(100000, "json"))), **rt()),
        Case("haptic run", "run: a log whose device is a string", log, 1,
             recorded_run(lambda d: d.__setitem__("device", "abc")), **rt(fragment="device")),
        Case("haptic run", "run: a log's torque limits a string", log, 1,
             recorded_run(lambda d: d["device"].__setitem__("torque_limit", "big")), **rt(fragment="torque_limit")),
        Case("haptic run", "run: a log's rate negative", log, 1,
             recorded_run(lambda d: d.__setitem__("rate", -5.0)), **rt(fragment="rate")),
        Case("haptic run", "run: a log's series is random bytes", log, 1,
             lambda f: (recorded_run()(f), write(f, "rec/timeseries.npz", os.urandom(4096))), **rt()),
        Case("haptic run", "run: a log's angles of the wrong width", log, 1,
             recorded_run(series_change=lambda d: d.__setitem__("sample_q", d["sample_q"][:, :2])), **rt()),
        Case("haptic run", "run: a log's velocities of the wrong length", log, 1,
             recorded_run(series_change=lambda d: d.__setitem__("sample_v", d["sample_v"][:5])), **rt()),
        Case("haptic run", "run: a log of strings", log, 1,
             recorded_run(series_change=lambda d: d.__setitem__("sample_wrench", d["sample_wrench"].astype(str))),
             **rt()),
        Case("haptic run", "run: a log of another mechanism", log, 1,
             recorded_run(lambda d: d["device"].__setitem__("mechanism", "delta_haptic")), **rt(fragment="delta")),
        Case("haptic run", "run: a log at another rate", [*log, "--rate", "500"], 1, recorded_run(), **rt()),
        Case("haptic run", "run: a log replays", [*log, "--out", "o"], 0, recorded_run(), **rt()),
        Case("haptic run", "run --out a file", [*log, "--out", "o"], 2,
             lambda f: (recorded_run()(f), write(f, "o", "mine")), **rt()),
        Case("haptic run", "run --force over a user's summary.json", [*log, "--out", "o", "--force"], 1,
             lambda f: (recorded_run()(f), write(f, "o/summary.json", "mine")), **rt()),
    ]
    return C


# ---------------------------------------------------------------------------- scenarios
def _check_files(folder, planted: dict) -> str:
    now = snapshot(folder)
    lost = [p for p, h in planted.items() if now.get(p) != h]
    return f"lost or changed: {lost}" if lost else ""


def _one_error(proc) -> str:
    lines = proc.stderr.splitlines()
    if "Traceback" in proc.stderr or len(lines) != 1 or not lines[0].startswith("Error: "):
        return f"stderr not one error line: {proc.stderr[-300:]!r}"
    return ""


def scenario_force_without_manifest(folder):
    write(folder, "out/timeseries_open_loop_2023.csv", "t,x\n0,1\n")
    write(folder, "out/notes.md", "mine")
    planted = snapshot(folder)
    proc = haptic(folder, "simulate", "--duration", "0.3", "--no-plots", "--out", "out", "--force")
    problem = _check_files(folder, planted) or (proc.returncode != 1 and f"exit {proc.returncode}") or _one_error(proc)
    return not problem, problem or proc.stderr.strip()


def scenario_sweep_force_user_results(folder):
    write(folder, "out/results/lab-data.csv", "a,b\n1,2\n")
    write(folder, "sw.toml", SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')
    planted = snapshot(folder)
    proc = haptic(folder, "sweep", "sw.toml", "--out", "out", "--force", "--workers", "1", "--no-plots")
    problem = _check_files(folder, planted) or (proc.returncode != 1 and f"exit {proc.returncode}") or _one_error(proc)
    extra = set(snapshot(folder)) - set(planted)
    problem = problem or (extra and f"left behind: {sorted(extra)}")
    return not problem, problem or proc.stderr.strip()


def scenario_unreadable_manifest(folder):
    assert haptic(folder, "simulate", "--duration", "0.3", "--no-plots", "--out", "out").returncode == 0
    write(folder, "out/.haptic-manifest.json", "{ not json")
    write(folder, "out/timeseries_lab_2024.csv", "mine")
    write(folder, "out/fig01_sketch.png", b"\x89PNG mine")
    planted = snapshot(folder)
    proc = haptic(folder, "simulate", "--duration", "0.3", "--no-plots", "--out", "out", "--force")
    problem = _check_files(folder, planted) or (proc.returncode != 1 and f"exit {proc.returncode}") or _one_error(proc)
    return not problem, problem or proc.stderr.strip()


def scenario_force_keeps_users_files(folder):
    assert haptic(folder, "simulate", "--duration", "0.3", "--out", "out").returncode == 0
    write(folder, "out/notes.md", "mine")
    write(folder, "out/timeseries_open_loop_2023.csv", "mine")
    proc = haptic(folder, "simulate", "--duration", "0.3", "--control", "closed", "--no-plots", "--out", "out",
                  "--force")
    names = {p.name for p in (folder / "out").iterdir()}
    ok = proc.returncode == 0 and {"notes.md", "timeseries_open_loop_2023.csv"} <= names
    ok = ok and "fig08_open_loop_errors.png" not in names and (folder / "out/notes.md").read_text() == "mine"
    return ok, f"exit {proc.returncode}; {sorted(names)}"


def scenario_users_file_by_a_toolkit_name(folder):
    assert haptic(folder, "simulate", "--duration", "0.3", "--no-plots", "--out", "out").returncode == 0
    (folder / "out" / "summary.json").write_text("my own edit")  # a listed file, changed
    planted = snapshot(folder)
    proc = haptic(folder, "simulate", "--duration", "0.3", "--no-plots", "--out", "out", "--force")
    problem = _check_files(folder, planted) or (proc.returncode != 1 and f"exit {proc.returncode}") or _one_error(proc)
    return not problem, problem or proc.stderr.strip()


def scenario_file_appearing_during_the_run(folder):
    """A file the user saves into the folder while the run goes is kept (no --force)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "haptic_pin.cli.main", "simulate", "--duration", "8", "--mode", "coupled",
         "--no-plots", "--out", "out"],
        cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    for _ in range(600):
        if (folder / "out").exists():
            break
        time.sleep(0.1)
    mine = ("notes.md", "timeseries.npz")  # one by a free name, one by a name the run writes
    for name in mine:
        write(folder, f"out/{name}", "mine")
    out, err = proc.communicate(timeout=600)
    kept = all((folder / "out" / n).read_text() == "mine" for n in mine)
    return kept and proc.returncode == 1 and "appeared" in err, f"exit {proc.returncode}: {err.strip()[-200:]}"


def scenario_two_runs_one_folder(folder):
    """A second run into a folder the first is writing is refused at once; the first goes on."""
    args = [sys.executable, "-m", "haptic_pin.cli.main", "simulate", "--no-plots", "--out", "out"]
    first = subprocess.Popen([*args, "--duration", "6", "--mode", "coupled"], cwd=folder, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    for _ in range(1200):
        if (folder / "out" / ".haptic-lock").exists():
            break
        time.sleep(0.1)
    second = haptic(folder, "simulate", "--duration", "0.3", "--no-plots", "--out", "out", timeout=600)
    running = first.poll() is None
    first.communicate(timeout=900)
    names = sorted(p.name for p in (folder / "out").iterdir())
    ok = running and first.returncode == 0 and second.returncode == 1 and "another haptic run" in second.stderr
    ok = ok and not _one_error(second) and "timeseries.npz" in names
    return ok, f"exits {first.returncode}, {second.returncode} (first still running: {running}): " \
               f"{second.stderr.strip()[:160]}"


def _sweep(folder, points="[0.4, 0.5]"):
    write(folder, "sw.toml", SHORT_SWEEP + f'[axes]\n"controller.kp" = {points}\n')
    proc = haptic(folder, "sweep", "sw.toml", "--out", "out", "--workers", "1", "--no-plots")
    assert proc.returncode == 0, proc.stderr


def scenario_resume_tampered_manifest(folder):
    _sweep(folder)
    manifest = folder / "out" / ".haptic-manifest.json"
    data = json.loads(manifest.read_text())
    data["files"]["sweep.json"]["size"] += 1  # tampered: not what the toolkit wrote
    manifest.write_text(json.dumps(data))
    (folder / "out" / "results" / "part-0000001.parquet").unlink()  # a point to run
    planted = snapshot(folder)
    proc = haptic(folder, "sweep", "--resume", "out", "--workers", "1")
    problem = _check_files(folder, planted) or (proc.returncode != 1 and f"exit {proc.returncode}") or _one_error(proc)
    return not problem, problem or proc.stderr.strip()


def scenario_resume_corrupted_part(folder):
    _sweep(folder)
    (folder / "out" / "results" / "part-0000001.parquet").write_bytes(b"PAR1 garbage")
    planted = snapshot(folder)
    proc = haptic(folder, "sweep", "--resume", "out", "--workers", "1")
    problem = _check_files(folder, planted) or (proc.returncode != 1 and f"exit {proc.returncode}") or _one_error(proc)
    return not problem, problem or proc.stderr.strip()


def scenario_resume_foreign_part(folder):
    _sweep(folder)
    other = folder / "other"
    other.mkdir()
    _sweep(other, "[0.9, 1.0]")
    (folder / "out" / "results" / "part-0000001.parquet").unlink()
    os.replace(other / "out" / "results" / "part-0000001.parquet", folder / "out" / "results" / "part-0000001.parquet")
    planted = snapshot(folder)
    proc = haptic(folder, "sweep", "--resume", "out", "--workers", "1")
    problem = _check_files(folder, planted) or (proc.returncode != 1 and f"exit {proc.returncode}") or _one_error(proc)
    return not problem, problem or proc.stderr.strip()


def scenario_resume_runs_the_rest(folder):
    _sweep(folder, "[0.3, 0.4, 0.5]")
    (folder / "out" / "results" / "part-0000002.parquet").unlink()
    proc = haptic(folder, "sweep", "--resume", "out", "--workers", "1", "--json", "--no-plots")
    ok = proc.returncode == 0 and json.loads(proc.stdout)["run"]["ran"] == 1
    return ok, f"exit {proc.returncode}: {proc.stderr.strip()[-200:]}"


def scenario_lost_cluster(folder):
    """A Dask cluster whose every worker is gone: an error after --lost-timeout, the points done kept."""
    script = (
        "import glob, sys, threading, time\n"
        "from distributed import LocalCluster\n"
        "from haptic_pin.cli.main import main\n"
        "def kill(cluster):\n"
        "    while not glob.glob('out/results/part-*.parquet'):\n"
        "        time.sleep(0.2)\n"
        "    cluster.scale(0)\n"
        "if __name__ == '__main__':\n"
        "    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host='127.0.0.1', "
        "dashboard_address=None)\n"
        "    threading.Thread(target=kill, args=(cluster,), daemon=True).start()\n"
        "    sys.argv = ['haptic', 'sweep', 'sw.toml', '--out', 'out', '--scheduler', cluster.scheduler_address, "
        "'--lost-timeout', '5', '--no-plots']\n"
        "    main()\n"
    )
    write(folder, "sw.toml", "[sweep]\nsamples = 40\n" + SHORT_SWEEP + '[axes]\n"controller.kp" = [0.5]\n')
    write(folder, "lost.py", script)
    proc = subprocess.run([sys.executable, "lost.py"], cwd=folder, capture_output=True, text=True, timeout=600)
    errors = [line for line in proc.stderr.splitlines() if line.startswith("Error: ")]
    parts = list((folder / "out" / "results").glob("part-*.parquet")) if (folder / "out").exists() else []
    ok = proc.returncode == 1 and len(errors) == 1 and "no worker" in errors[0] and parts
    return ok, f"exit {proc.returncode}, {len(parts)} parts kept: {errors[-1] if errors else proc.stderr[-300:]}"


def _api(call):
    def run(folder):
        script = (
            "from haptic_pin import simulate, HapticError\n"
            "from haptic_pin.simulation import SimulationConfig\n"
            f"try:\n    {call}\n    print('NO ERROR')\n"
            "except HapticError as e:\n    print('HapticError:', e)\n"
        )
        proc = subprocess.run([sys.executable, "-c", script], cwd=folder, capture_output=True, text=True, timeout=300)
        ok = proc.returncode == 0 and proc.stdout.startswith("HapticError:") and "Traceback" not in proc.stderr
        return ok, (proc.stdout + proc.stderr).strip()[-200:]

    return run


def scenarios() -> list[Scenario]:
    return [
        Scenario("data loss", "--force into a user's folder without a manifest", scenario_force_without_manifest),
        Scenario("data loss", "sweep --force over a user's results/lab-data.csv", scenario_sweep_force_user_results),
        Scenario("data loss", "--force with an unreadable manifest", scenario_unreadable_manifest),
        Scenario("data loss", "--force keeps the user's files, replaces the run", scenario_force_keeps_users_files),
        Scenario("data loss", "--force over a listed file the user changed", scenario_users_file_by_a_toolkit_name),
        Scenario("data loss", "a file appearing in the folder during the run", scenario_file_appearing_during_the_run),
        Scenario("data loss", "two runs into one new folder", scenario_two_runs_one_folder),
        Scenario("data loss", "--resume with a tampered manifest", scenario_resume_tampered_manifest),
        Scenario("sweeps", "--resume over a corrupted part", scenario_resume_corrupted_part),
        Scenario("sweeps", "--resume over a foreign part", scenario_resume_foreign_part),
        Scenario("sweeps", "--resume runs the missing point", scenario_resume_runs_the_rest),
        Scenario("sweeps", "a Dask cluster that loses every worker", scenario_lost_cluster),
        Scenario("python API", "simulate(dict)", _api("simulate({'controller': {'kp': 1.0}})")),
        Scenario("python API", "simulate(None, mechanism name)", _api("simulate(None, 'fivebar_haptic')")),
        Scenario("python API", "simulate(a mechanism name)", _api("simulate('fivebar_haptic')")),
        Scenario("python API", "simulate(session a path)", _api("simulate(None, None, 's.csv')")),
        Scenario("python API", "a config with a string delay",
                 _api("SimulationConfig.from_mapping({'device': {'delay': '2'}})"), owner="lead"),
    ]


# ---------------------------------------------------------------------------- running
def run_case(case: Case, root: Path) -> Outcome:
    folder = root / f"case-{abs(hash((case.category, case.name))) % 10**8}"
    folder.mkdir(parents=True)
    started = time.perf_counter()
    if case.setup is not None:
        case.setup(folder)
    planted = snapshot(folder)
    try:
        proc = haptic(folder, *case.args, timeout=case.timeout, env=case.env)
    except subprocess.TimeoutExpired:
        return Outcome(case, False, f"hung (> {case.timeout:g} s)", time.perf_counter() - started)
    seconds = time.perf_counter() - started
    problems = []
    if proc.returncode != case.code:
        problems.append(f"exit {proc.returncode} (expected {case.code})")
    if "Traceback" in proc.stderr or "Traceback" in proc.stdout:
        problems.append("a traceback")
    if case.code != 0:
        lines = proc.stderr.splitlines()
        if len(lines) != 1 or not lines[0].startswith("Error: "):
            problems.append(f"stderr is not one 'Error:' line ({len(lines)} lines)")
        if case.fragment and case.fragment not in proc.stderr:
            problems.append(f"no {case.fragment!r} in the error")
    if case.secret and (case.secret in proc.stderr or case.secret in proc.stdout):
        problems.append("echoes the file's contents")
    now = snapshot(folder)
    changed = [p for p, h in planted.items() if now.get(p) != h]
    if changed:
        problems.append(f"user files lost or changed: {changed}")
    extra = sorted(set(now) - set(planted))
    if extra and case.code != 0:
        problems.append(f"left behind: {extra[:4]}")
    message = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else ""
    return Outcome(case, not problems, "; ".join(problems) or message[:160], seconds)


def run_scenario(scenario: Scenario, root: Path) -> Outcome:
    folder = root / f"scenario-{abs(hash((scenario.category, scenario.name))) % 10**8}"
    folder.mkdir(parents=True)
    started = time.perf_counter()
    try:
        handled, note = scenario.run(folder)
    except subprocess.TimeoutExpired:
        handled, note = False, "hung"
    except Exception as exc:  # a scenario's own step failing counts as not handled
        handled, note = False, f"{type(exc).__name__}: {exc}"[:200]
    return Outcome(scenario, bool(handled), str(note)[:200], time.perf_counter() - started)
