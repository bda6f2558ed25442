"""Every field of the configuration sections the coupled loop reads is either honoured by the
compiled loop or makes it refuse (issue 26 item 3's check): a field changed from its default, the
loop build_loop returns ("auto") runs the same periods as the Python reference loop of the same
config, or it is the Python loop itself and ``unsupported`` names why. A field the compiled loop
silently ignored would make the two loops differ here (the field changes the Python loop's
numbers: checked for the fields the coupled loop must feel)."""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.config import load_config
from haptic_pin.exceptions import HapticError
from haptic_pin.simulation import SimulationConfig, runner
from haptic_pin.simulation.coupled import CoupledLoop, HandReference
from haptic_pin.simulation.kernel_loop import unsupported
from haptic_pin.simulation.loop import build_loop

ROOT = Path(__file__).resolve().parents[1]
DELTA, DELTA_SIM = ROOT / "examples/delta/delta.toml", ROOT / "examples/delta/delta_sim.toml"
PERIODS = 30
BASE = {"mode": "coupled", "control": "closed", "session": {"duration": 0.1}}
SECTIONS = ("device", "encoder", "sensor", "controller", "hand", "passivity", "environment")
TOP = ("rate", "substeps", "seed")
# fields the coupled loop does not read, and why: checked to leave the Python loop's periods as
# they are (the others are checked to be followed by the compiled loop, or refused)
NOT_READ = {
    "device.zero_order_hold": "coupled mode holds every command (false is refused by simulate)",
    "environment.probe_depth": "the analysis' operating point, not the loop",
    "environment.approach": "the generated session's approach (the hand's reference), not the loop",
}


def _perturbed(value, annotation):
    """Values to try for a field of default ``value``, most telling first."""
    args = [a for a in typing.get_args(annotation) if isinstance(a, str)]
    if args:  # a Literal
        return [a for a in args if a != value]
    if isinstance(value, bool):
        return [not value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if value == 0:
            return [1, 0.5, 1e-3]
        if not np.isfinite(value):
            return [40.0]
        return [value * 1.5, value * 0.5, value + 1]
    if isinstance(value, tuple):
        if all(isinstance(x, (int, float)) for x in value):
            return [tuple(x * 1.5 if x else 0.01 for x in value), tuple(x * 0.5 for x in value)]
        return []
    if value is None:
        return [None]  # (a default of None: the check runs the config as it is)
    return []


def _fields(config):
    out = [(name,) for name in TOP]
    for section in SECTIONS:
        record = getattr(config, section)
        hints = typing.get_type_hints(type(record), include_extras=False)
        out += [(section, f.name, hints.get(f.name)) for f in dataclasses.fields(record) if f.name != "type"]
    return out


def _run(loop, reference, periods):
    out = []
    for k in range(min(periods, len(reference[0]))):
        kn = min(k + 1, len(reference[0]) - 1)
        tau, f_user, _, _ = loop.step(HandReference(reference[0][k], reference[0][kn], reference[1][k],
                                                    reference[2][k], reference[2][kn]))
        out.append(np.concatenate((tau, f_user)))
    return np.array(out)


_SETUPS: dict = {}


def _setup(config, mech):
    """The session's start and the hand's reference (runner.coupled_setup), kept per device and
    what the session depends on (the fields of the loop do not change it)."""
    key = (id(mech), config.rate, config.seed, repr(config.session), repr(config.environment))
    if key not in _SETUPS:
        setup = runner.coupled_setup(config, mech, "closed")
        _SETUPS[key] = (setup.trajectory.q[0], setup.trajectory.v[0], setup.trajectory.a[0]), setup.reference
    return _SETUPS[key]


def _both(config, mech, session_of=None):
    """(the auto loop's periods or its refusal, the Python loop's periods) on the session of
    ``session_of`` (default: of ``config``)."""
    start, reference = _setup(config if session_of is None else session_of, mech)
    config = runner.resolved_damper(config.replace({"control": "closed"}), mech)
    python = build_loop(config, mech, law="closed", backend="python", start=start)
    auto = build_loop(config, mech, law="closed", start=start)
    ref = _run(python, reference, PERIODS)
    if type(auto) is CoupledLoop:
        return unsupported(auto, auto.controller.environment), ref
    return _run(auto, reference, PERIODS), ref


CASES = {
    "paper": (lambda: SimulationConfig().replace(BASE), Mechanism.default),
    "delta": (lambda: load_config(DELTA_SIM).replace(BASE), lambda: Mechanism.from_urdf(None, loops=DELTA)),
}


def _cases():
    out = []
    for device, (make_config, _) in CASES.items():
        config = make_config()
        for field in _fields(config):
            key = ".".join(field[:2])
            if device == "delta" and field[0] == "environment" and getattr(config.environment, "type", "") == "urethra":
                continue
            out.append(pytest.param(device, field, id=f"{device}-{key}"))
    return out


@pytest.fixture(scope="module")
def mechs():
    return {name: make() for name, (_, make) in CASES.items()}


@pytest.mark.slow
@pytest.mark.parametrize("device, field", _cases())
def test_each_field_is_honoured_or_refused_by_the_compiled_loop(device, field, mechs):
    config = CASES[device][0]()
    if field[0] == "passivity":
        config = config.replace({"passivity": {"mode": "axis"}})
    if len(field) == 1:
        name = field[0]
        default, candidates = getattr(config, name), None
        candidates = {"rate": [500.0, 2000.0], "substeps": [2], "seed": [7]}[name]
        change = lambda value: {name: value}  # noqa: E731
    else:
        section, name, annotation = field
        default = getattr(getattr(config, section), name)
        candidates = _perturbed(default, annotation)
        change = lambda value: {section: {name: value}}  # noqa: E731
    key = ".".join(field[:2])
    tried = []
    for value in candidates:
        try:
            changed = config.replace(change(value))
            auto, python = _both(changed, mechs[device])
        except HapticError as exc:  # (a value this config cannot take: the next one)
            tried.append(f"{value!r}: {exc}")
            continue
        break
    else:
        pytest.skip(f"{key}: no value runs ({'; '.join(tried) or 'none to try'})")
    if key in NOT_READ:
        np.testing.assert_array_equal(python, _both(config, mechs[device], session_of=changed)[1], err_msg=key)
    if isinstance(auto, str):
        assert auto, f"{key}: the Python loop ran without a reason"
        return
    assert np.all(np.isfinite(python[: PERIODS // 2])), key
    np.testing.assert_allclose(auto, python, rtol=0, atol=1e-7, err_msg=f"{key} = {value!r}: the compiled loop "
                               "differs from the Python loop (a field it ignores?)")


@pytest.mark.slow
@pytest.mark.parametrize("change", [
    {"controller": {"kp": 0.9}}, {"device": {"viscous_friction": [2e-5] * 5}}, {"sensor": {"bandwidth": 80.0}},
    {"encoder": {"velocity_cutoff": 20.0}}, {"hand": {"damping": [8.0, 8.0, 1e-3, 1e-2, 1e-2]}},
    {"device": {"delay": 2}},
], ids=lambda c: next(iter(c)) + "." + next(iter(next(iter(c.values())))))
def test_the_check_has_teeth(change, mechs):
    """The fields above change the Python loop's periods (so an ignoring compiled loop would be
    caught), and the compiled loop follows them."""
    config = CASES["paper"][0]()
    auto0, python0 = _both(config, mechs["paper"])
    auto, python = _both(config.replace(change), mechs["paper"])
    assert np.abs(python - python0).max() > 1e-6
    np.testing.assert_allclose(auto, python, rtol=0, atol=1e-7)
