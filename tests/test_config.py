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
