"""Simulation parameters: defaults, round trip through files, and clear errors."""

import json

import pytest

from haptic_pin import ConfigError
from haptic_pin.simulation import SimulationConfig, load_config


def test_round_trip_through_a_mapping():
    config = SimulationConfig().replace({"rate": 500, "sensor": {"bandwidth": 150.0}, "controller": {"kp": 0.3}})
    again = SimulationConfig.from_mapping(config.to_dict())
    assert again == config
    assert again.rate == 500.0 and again.sensor.bandwidth == 150.0 and again.controller.kp == 0.3


def test_toml_and_summary_json_files(tmp_path):
    toml = tmp_path / "run.toml"
    toml.write_text('mode = "coupled"\n[device]\nmass_scale = 1.05\n[session]\nduration = 2.0\n')
    config = load_config(toml)
    assert config.mode == "coupled" and config.device.mass_scale == 1.05 and config.session.duration == 2.0
    summary = tmp_path / "summary.json"
    summary.write_text(json.dumps({"open_loop": {}, "parameters": config.to_dict()}))
    assert load_config(summary) == config


@pytest.mark.parametrize(
    "overrides, key",
    [
        ({"nope": 1}, "nope"),
        ({"device": {"mass": 1.0}}, "device.mass"),
        ({"rate": -5.0}, "rate"),
        ({"mode": "free"}, "mode"),
        ({"device": {"saturation": "yes"}}, "device.saturation"),
        ({"sensor": {"noise": [0.1, 0.2]}}, "sensor.noise"),
        ({"sensor": {"noise": [0.1, 0.2, 0.3, 0.4, -1.0]}}, "sensor.noise"),
        ({"substeps": 2.5}, "substeps"),
        ({"session": 3}, "session"),
        ({"controller": {"kp": "high"}}, "controller.kp"),
    ],
)
def test_bad_parameters_name_their_key(overrides, key):
    with pytest.raises(ConfigError) as info:
        SimulationConfig().replace(overrides)
    assert info.value.key == key
    assert key.split(".")[-1] in str(info.value)


def test_unreadable_config_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("mode = \n")
    with pytest.raises(ConfigError, match="cannot parse"):
        load_config(bad)


def test_ideal_switches_every_imperfection_off():
    ideal = SimulationConfig.ideal()
    assert ideal.device.mass_scale == 1.0 and not ideal.device.saturation and not ideal.device.zero_order_hold
    assert set(ideal.device.coulomb_friction) == {0.0} and set(ideal.sensor.noise) == {0.0}
    assert set(ideal.encoder.counts_per_rev) == {0.0}


# --- the declared schema: one line naming the dotted key, from a file or built in Python ---------
@pytest.mark.parametrize(
    "toml, key, words",
    [
        ("[device]\nmas_scale = 1.0\n", "device.mas_scale", "known here: amplifier_gain_scale"),
        ("rate = \"fast\"\n", "rate", "must be a number"),
        ("[environment]\ntype = \"wall\"\nstiffness = -3000.0\n", "environment.stiffness", "from 0 to 1e+09"),
        ("[device]\ncoulomb_friction = [1e-3, -1e-3]\n", "device.coulomb_friction", ">= 0"),
        ("[environment]\ntype = \"cube\"\n", "environment.type", "'urethra', 'wall', 'sphere'"),
        ("[environment]\nstiffness = [1.0, 2.0]\n", "environment.stiffness", "a list of 5 numbers, got 2"),
        ("[device]\ndelay = 2.5\n", "device.delay", "an integer"),
        ("[device]\nsaturation = 1\n", "device.saturation", "true or false"),
        ("[mechanism]\nbackend = \"gpu\"\n", "mechanism.backend", "kernel"),
        ("seed = 1e26\n", "seed", "must be an integer, got 1e+26"),
        ("seed = -1\n", "seed", "must be an integer >= 0 and < 2^63"),
    ],
)
def test_a_bad_file_names_the_dotted_key_and_the_file(tmp_path, toml, key, words):
    path = tmp_path / "run.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.key == key
    message = str(info.value)
    assert message.startswith(f"{path}: {key} ") and words in message and "\n" not in message


def test_direct_construction_is_checked_like_a_file():
    from haptic_pin.config import ControllerConfig, DeviceConfig
    from haptic_pin.environment import VirtualWall

    with pytest.raises(ConfigError) as info:
        DeviceConfig(delay="2")
    assert info.value.key == "delay" and "integer" in str(info.value)
    with pytest.raises(ConfigError):
        ControllerConfig(inertia="some")
    with pytest.raises(ConfigError) as info:
        VirtualWall(normal=(0.0, 0.0, 0.0))
    assert info.value.key == "normal"
    import numpy as np

    assert DeviceConfig(delay=np.int64(2)).delay == 2  # NumPy scalars are numbers
    assert ControllerConfig(kp=np.float32(0.5)).kp == 0.5


def test_a_per_joint_list_of_the_wrong_length_is_refused_against_the_mechanism(mech):
    config = SimulationConfig().replace({"device": {"viscous_friction": [1e-6, 1e-6]}})
    with pytest.raises(ConfigError) as info:
        config.for_joints(mech.independent_joints)
    assert info.value.key == "device.viscous_friction" and "2 values for 5 independent joints" in str(info.value)


def test_the_mechanism_section_round_trips_with_resolved_paths(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    (tmp_path / "delta.toml").write_text((root / "examples/delta/delta_sim.toml").read_text()
                                         + f'\n[mechanism]\nloops = "{root}/examples/delta/delta.toml"\n')
    config = load_config(tmp_path / "delta.toml")
    assert config.mechanism.loops == str(root / "examples/delta/delta.toml") and config.axes == 3
    again = SimulationConfig.from_mapping(json.loads(json.dumps(config.to_dict())))
    assert again == config
    rel = tmp_path / "sub"
    rel.mkdir()
    (rel / "run.toml").write_text('[mechanism]\nloops = "../delta_loops.toml"\n')
    with pytest.raises(ConfigError, match=r"mechanism\.loops = '\.\./delta_loops\.toml' is relative to the config's "
                       r"folder .*sub, where it names no file"):
        load_config(rel / "run.toml")  # (moved without its device: said where it looked)
    (tmp_path / "delta_loops.toml").write_text("")
    assert load_config(rel / "run.toml").mechanism.loops == str(tmp_path / "delta_loops.toml")
    assert "mechanism" not in SimulationConfig().to_dict()  # the built-in device's configs read as before


def test_the_realtime_section_round_trips_and_is_left_out_at_its_defaults(tmp_path):
    (tmp_path / "rt.toml").write_text("[realtime]\nmax_misses = 3\ndevice_timeout = 0.02\nlock_memory = false\n")
    config = load_config(tmp_path / "rt.toml")
    assert (config.realtime.max_misses, config.realtime.device_timeout, config.realtime.lock_memory) == (3, 0.02, False)
    assert config.realtime.priority == 80 and config.realtime.cpu is None  # (the rest: defaults)
    written = config.to_dict()["realtime"]
    assert "cpu" not in written  # (None: not a TOML value)
    assert SimulationConfig.from_mapping(json.loads(json.dumps(config.to_dict()))) == config
    assert "realtime" not in SimulationConfig().to_dict()  # (the other commands' configs read as before)
    for bad, key in (({"priority": 100}, "realtime.priority"), ({"cpu": -1}, "realtime.cpu"),
                     ({"device_timeout": 0.0}, "realtime.device_timeout"),
                     ({"max_misses": 2.5}, "realtime.max_misses")):
        with pytest.raises(ConfigError) as info:
            config.replace({"realtime": bad})
        assert info.value.key == key


# --- a property: any value of any type at any key is a whole config or one ConfigError ----------
def _keys():
    config = SimulationConfig().to_dict()
    out = []
    for section, value in config.items():
        if isinstance(value, dict):
            out += [(section, k) for k in value if k != "type"] + [(section, "bogus")]
        else:
            out.append((section,))
    return out + [("mechanism", "urdf"), ("mechanism", "backend"), ("realtime", "priority"), ("realtime", "cpu"),
                  ("bogus",)]


@pytest.mark.slow
def test_random_values_at_random_keys_are_a_config_or_one_config_error():
    from hypothesis import example, given, settings
    from hypothesis import strategies as st

    leaf = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30), st.floats(allow_nan=True),
                     st.text(max_size=20), st.lists(st.floats(allow_nan=True), max_size=7))
    value = st.recursive(leaf, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                         max_leaves=12)

    @settings(max_examples=300, deadline=None)
    @given(st.sampled_from(_keys()), value)
    @example(("controller",), {"\n": False})  # a key spelled with a newline is quoted on one line
    def check(key, v):
        mapping = v
        for part in reversed(key):
            mapping = {part: mapping}
        try:
            config = SimulationConfig.from_mapping(mapping)
        except ConfigError as exc:
            assert "\n" not in str(exc) and exc.key is not None
        else:  # a config it accepts is a whole one: it writes and reads back the same
            assert SimulationConfig.from_mapping(config.to_dict()) == config

    check()


def test_every_key_of_the_tree_is_documented_with_its_default():
    """The configuration reference is generated from the schema: a key without a docstring
    would be a blank row."""
    from haptic_pin.schema import describe

    rows = describe(SimulationConfig)
    assert len(rows) > 60 and len({r.key for r in rows}) == len(rows)
    undocumented = [r.key for r in rows if not r.doc]
    assert undocumented == []
    by_key = {r.key: r for r in rows}
    assert by_key["substeps"].range == "from 1 to 1000" and by_key["device.delay"].kind == "integer"
    assert by_key["environment[wall].stiffness"].default == "3000"
    assert by_key["sensor.bandwidth"].range == "> 0 (inf: none)"
