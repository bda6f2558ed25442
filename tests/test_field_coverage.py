"""Every field of the configuration sections the coupled loop reads is either honoured by the
compiled loop or makes it refuse (issue 26 item 3's check): a field changed from its default, the
loop build_loop returns ("auto") runs the same periods as the Python reference loop of the same
config, or it is the Python loop itself and ``unsupported`` names why. A field the compiled loop
silently ignored would make the two loops differ here (the field changes the Python loop's
numbers: checked for the fields the coupled loop must feel).

The static check below reads the typed parameters the compiled loop is built from
(``kernel_loop.kernel_parameters``: each element's ``kernel_params()`` struct): each field,
changed, moves a struct field or makes ``unsupported`` refuse (or is listed with how else it
reaches the loop), and each struct field is moved by some config field or listed with its source."""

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
from haptic_pin.simulation.kernel_loop import kernel_parameters, unsupported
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


# ---------------------------------------------------------------- the typed parameters (static)
# Every field of the sections above, changed from its default, either moves a field of the
# kernel's typed parameters (kernel_loop.kernel_parameters: the structs each element builds with
# its kernel_params()) or makes unsupported() refuse; or it reaches the compiled loop another way,
# named here (and followed there: the dynamic check above runs both loops on it).
OUTSIDE_STRUCTS = {
    "seed": "the sensor's noise stream, drawn in Python and passed to the kernel per period",
    "sensor.noise": "the sensor's noise stream, drawn in Python and passed to the kernel per period",
    "device.mass_scale": "the simulated device's model: the plant's compiled chain",
    "passivity.velocity_cutoff_from_modes": "resolved into passivity.velocity_cutoff before the loop is built "
                                            "(runner.resolved_damper; the configured cut-off where no mode asks)",
    **NOT_READ,
}
# fields that do nothing on a device (the Python loop's periods do not move either: the check above)
NO_EFFECT = {"delta": {"controller.rotation_scale": "no rotation rows"}}
# fields read only with another one set (checked with it; j: the independent joints)
WITH = {
    "device.stribeck_velocity": lambda j: {"device": {"stribeck_friction": [1e-3] * j}},
    "device.cogging_periods": lambda j: {"device": {"cogging_torque": [1e-3] * j}},
    "device.joint_damping": lambda j: {"device": {"joint_stiffness": [50.0] * j}},
    "controller.observer_jerk": lambda j: {"controller": {"inertia": "observer"}},
    "hand.grasp": lambda j: {"hand": {"grip": "light"}},
}
# values to try where the default says nothing (None, or zeros sized later; n: the task rows, j: the
# independent joints)
CANDIDATES = {
    "device.handle_mass": lambda n, j: [(0.02,) * n],
    "device.stribeck_friction": lambda n, j: [(1e-3,) * j],
    "device.cogging_torque": lambda n, j: [(1e-3,) * j],
    "device.joint_stiffness": lambda n, j: [(50.0,) * j],
    "hand.grip": lambda n, j: ["light"],
    "passivity.axes": lambda n, j: [("x", "y")],
    "passivity.damping_limit": lambda n, j: [(5.0,) * n],
    "passivity.bias_bound": lambda n, j: [(0.05,) * n],
}
# struct fields no config field of these sections moves, and where they come from
FROM_ELSEWHERE = {
    "loop.lower", "loop.upper",  # the URDF's joint limits
    "loop.row_axes", "loop.translation_axes",  # the task rows ([mechanism], axes)
    "environment.kind",  # environment.type
    "environment.to_world", "environment.to_task",  # the task's translation rows
    "law.closed",  # the law ("closed" here)
    "drives.has_friction", "encoders.exact", "encoders.quantised", "encoders.partly_exact",  # derived flags
    "passivity.period", "passivity.per_axis", "passivity.window", "passivity.in_flight", "passivity.smoothing",
    "passivity.observer_gain", "passivity.sensor_pole", "passivity.energy_margin", "passivity.bias_margin",
    "passivity.has_resolution", "passivity.mask", "passivity.limit", "passivity.bias_bound", "passivity.resolution",
    "observer.F", "observer.gain", "compensation.gain", "compensation.coulomb", "compensation.viscous",
    "compensation.velocity",  # (elements present only with their section on: None in the base)
    "loop.period",  # (rate)
}


# each environment type's own fields of EnvironmentParams (the others' are not read)
KIND_FIELDS = {"urethra": {"stiffness", "damping", "path"},
               "wall": {"contact_stiffness", "contact_damping", "bilateral", "point", "normal"},
               "sphere": {"contact_stiffness", "contact_damping", "bilateral", "centre", "sphere_radius"}}


def _struct_fields(params: dict) -> dict:
    """{"element.field": value} of kernel_parameters' structs (nested structs by dotted name;
    an absent element: {"element": None})."""
    out = {}

    def walk(prefix, obj):
        if obj is None:
            out[prefix] = None
            return
        for name in dir(obj):
            value = getattr(obj, name)
            if name.startswith("_") or callable(value):
                continue
            if type(value).__name__.endswith("Params"):
                walk(f"{prefix}.{name}", value)
            else:
                kind = type(value).__name__.endswith("Kind")
                out[f"{prefix}.{name}"] = str(value) if kind else np.array(value, float)
    for key, value in params.items():
        walk(key, value)
    return out


def _moved(a: dict, b: dict) -> set:
    """The struct fields that differ between two _struct_fields (an element that appears or
    goes: its every field)."""
    keys = set(a) | set(b)
    return {k for k in keys if k not in a or k not in b or type(a[k]) is not type(b[k]) or (
        a[k] is not None and not (np.shape(a[k]) == np.shape(b[k]) and np.array_equal(a[k], b[k])))}


def _kernel_view(config, mech):
    """(unsupported's reason, or None and the kernel's typed parameters by field) of the loop of
    ``config`` (its session start; the Python loop, from which the compiled one is built)."""
    start, _ = _setup(config, mech)
    config = runner.resolved_damper(config.replace({"control": "closed"}), mech)
    loop = build_loop(config, mech, law="closed", backend="python", start=start)
    reason = unsupported(loop, loop.controller.environment)
    return reason, None if reason else _struct_fields(kernel_parameters(loop))


@pytest.mark.slow
@pytest.mark.parametrize("device", list(CASES))
def test_every_field_reaches_the_kernels_typed_parameters_or_is_refused(device, mechs):
    """Each config field of the loop's sections, changed, moves a field of the compiled loop's
    parameter structs or makes it refuse (or is listed above with how else it reaches the loop);
    and every struct field is moved by some config field or listed with where it comes from."""
    mech, make = mechs[device], CASES[device][0]
    base = make()
    n = mech.task.n
    reached, unreached = set(), []
    fields = _fields(base)
    if getattr(base.environment, "type", "") == "urethra":  # the path's record, field by field
        path = base.environment.path
        hints = typing.get_type_hints(type(path))
        fields += [("environment", "path", (f.name, hints.get(f.name))) for f in dataclasses.fields(path)]
    for field in fields:
        key = ".".join(field[:2])
        nested = key == "environment.path" and isinstance(field[2], tuple)
        if key == "environment.path" and not nested:  # (the record: its fields one by one)
            continue
        if key in OUTSIDE_STRUCTS or key in NO_EFFECT.get(device, {}):
            continue
        config = base.replace({"passivity": {"mode": "axis"}}) if field[0] == "passivity" else base
        if key in WITH:
            config = config.replace(WITH[key](mech.n_ind))
        if len(field) == 1:
            candidates, change = {"rate": [500.0], "substeps": [2]}[key], (lambda v, key=key: {key: v})
        elif nested:
            sub, hint = field[2]
            key = f"environment.path.{sub}"
            default = getattr(config.environment.path, sub)
            candidates = [tuple(x + 1e-3 for x in default)] if isinstance(default, tuple) else _perturbed(default, hint)
            def change(v, sub=sub):
                return {"environment": {"path": {sub: v}}}
        else:
            section, name, annotation = field
            default = getattr(getattr(config, section), name)
            candidates = CANDIDATES[key](n, mech.n_ind) if key in CANDIDATES else _perturbed(default, annotation)
            def change(v, section=section, name=name):
                return {section: {name: v}}
        _, before = _kernel_view(config, mech)
        for value in candidates:
            try:
                reason, after = _kernel_view(config.replace(change(value)), mech)
            except HapticError:
                continue
            break
        else:
            pytest.fail(f"{key}: no value to try runs")
        if reason is not None:
            continue
        moved = _moved(before, after) if before is not None else set()
        if not moved:
            unreached.append(key)
        reached |= moved
    assert not unreached, f"config fields the compiled loop's parameters ignore (and nothing refuses): {unreached}"
    _, base_fields = _kernel_view(base.replace({"passivity": {"mode": "axis"}}), mech)
    kind = getattr(base.environment, "type", "urethra")
    others = {"environment." + f for other in KIND_FIELDS.values() for f in other} - {
        "environment." + f for f in KIND_FIELDS[kind]}
    left = {k for k in base_fields if base_fields[k] is not None and not k.startswith(tuple(others))}
    left -= reached | FROM_ELSEWHERE
    assert not left, f"struct fields no config field moves, with no source named: {sorted(left)}"
