"""`haptic tune` and haptic_pin.tuning: the released handle's check (a law it makes unstable is
never proposed), the buzz limit's refusal rule, bad targets;
a law a released handle holds, over the hand set (slow)."""

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from haptic_pin import ConfigError
from haptic_pin.cli.main import main
from haptic_pin.simulation import load_config, simulate
from haptic_pin.stability.predictive import predict

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_tune_for_bone_refuses_what_the_released_handle_makes_unstable(tmp_path):
    """`haptic tune --target 2483` on the default device at 1 kHz: laws stable at 1.25 x 2483 N/m
    with the configured hand exist (docs/bone.toml's), but none with the handle released (its
    contact, with only the handle's inertia beyond the sensor, needs damping): one line naming it,
    no TOML. The released handle's k_max of docs/bone.toml's law, re-derived: unstable."""
    out = tmp_path / "bone.toml"
    result = CliRunner().invoke(main, ["tune", "--target", "2483", "--duration", "1.0", "--out", str(out)])
    assert result.exit_code == 1, result.output
    message = result.output.strip().splitlines()[-1]
    assert message.startswith("Error: no law reaches 1.25 x 2483 N/m with the handle released")
    assert "--allow-damping" in message and "--device-options" in message and not out.exists()
    bone = load_config(ROOT / "docs" / "bone.toml")
    assert predict(bone).stable  # with the configured hand
    released = predict(bone.replace({"hand": {"grip": "released"}}))
    assert released.k_max_sampled == 0.0 and not released.stable


def test_a_buzz_limit_refuses_a_law_whose_coupled_run_buzzes_above_it():
    """With ``buzz_limit`` the buzz is a condition: a ratio above it, or unknown, refuses the law
    and says why; at the limit, or with no limit, nothing is refused."""
    from haptic_pin.tuning import _buzz_refusal

    loud = {"buzz_ratio": 165.0, "buzz_axis": "fy", "buzz_band": 329.0}
    assert _buzz_refusal(loud, None) is None
    why = _buzz_refusal(loud, 1.0)
    assert why.startswith("buzz on the hand 165 x the detection threshold on fy (329 Hz)") and "above 1" in why
    assert _buzz_refusal({**loud, "buzz_ratio": 1.0}, 1.0) is None
    assert _buzz_refusal({**loud, "buzz_ratio": float("nan")}, 1.0) == "buzz on the hand unknown"


@pytest.mark.slow
def test_bad_and_unreachable_targets_are_one_line_errors(tmp_path):
    for target in ("0", "-5", "nan"):
        result = CliRunner().invoke(main, ["tune", "--target", target])
        assert result.exit_code == 2 and "Traceback" not in result.output
    out = tmp_path / "never.toml"
    result = CliRunner().invoke(main, ["tune", "--target", "1e6", "--out", str(out)])
    assert result.exit_code == 1, result.output
    message = result.output.strip().splitlines()[-1]
    assert message.startswith("Error: no law reaches") and "best k_max found" in message and "made ideal" in message
    assert not out.exists()


@pytest.mark.slow
def test_a_slow_integral_and_virtual_damping_hold_bone_at_every_hand_of_the_set_at_1_khz():
    """docs/bone.toml's law with K_i = 2 1/s and b = 5 N s/m (what a released handle needs,
    docs/guide/hand.md): the linearised loop stable at 1.25 x 2483 N/m at every hand of the set,
    the released handle included, and its coupled bone run at the configured hand, every
    imperfection on, stable and unsaturated. (Whether it is felt is the design search's question:
    docs/bone_every_hand.toml and the test below.)"""
    from haptic_pin import Mechanism
    from haptic_pin.stability.handset import hand_set_stability

    mech = Mechanism.default()
    config = load_config(ROOT / "docs" / "bone.toml").replace(
        {"controller": {"ki": 2.0}, "environment": {"damping": [5.0, 5.0, 2e-3, 1.2e-2, 5e-4]},
         "session": {"duration": 2.0}})
    margins = hand_set_stability(config, mech)
    assert margins.k_max_worst is None or margins.k_max_worst >= 1.25 * 2483.0, margins.worst
    loop = simulate(config, mech).loops["closed_loop"]
    assert loop.diverged_at is None and loop.saturated.mean() <= 0.01


def test_a_candidate_that_buzzes_above_the_threshold_ranks_below_a_quiet_one_with_a_larger_error():
    from haptic_pin.tuning import rank_candidates

    rows = [
        {"name": "unstable", "score": np.inf, "buzz_ratio": 0.1},
        {"name": "loud, small error", "score": 0.05, "buzz_ratio": 300.0},
        {"name": "unknown buzz", "score": 0.04, "buzz_ratio": float("nan")},
        {"name": "quiet, larger error", "score": 0.30, "buzz_ratio": 0.8},
        {"name": "quiet, smallest error", "score": 0.20, "buzz_ratio": 1.0},  # at the threshold: not felt
    ]
    ranked = [row["name"] for row in rank_candidates(rows)]
    assert ranked == ["quiet, smallest error", "quiet, larger error", "unknown buzz", "loud, small error", "unstable"]
    assert [row["name"] for row in rank_candidates(rows, limit=1000.0)][:3] == [
        "loud, small error", "quiet, smallest error", "quiet, larger error"]  # (all quiet: by the error)


def test_tune_cli_states_the_threshold_and_its_source(monkeypatch, tmp_path):
    """The CLI's text says which threshold ranked the laws, its source, the chosen law's buzz and,
    when none is quiet, that every stable candidate buzzes (the search replaced by a canned result)."""
    import haptic_pin.tuning as tuning
    from haptic_pin.perception import pen_hold_threshold
    from haptic_pin.simulation import SimulationConfig

    law = {"kp": 2.5, "ki": 250.0, "rotation_scale": 0.3, "inertia": "none", "velocity_cutoff": 50.0,
           "acceleration_cutoff": 10.0, "damping": None, "k_max_sampled": None, "score": 0.08, "buzz_ratio": 165.0}
    coupled = {"fx_rms": 0.03, "fy_rms": 0.05, "diverged": False, "saturated_fraction": 0.0, "buzz_ratio": 165.0,
               "buzz_axis": "fy", "buzz_band": 329.0}
    best = {**law, "errors": {"replay": {**coupled, "why": "K_p > 1"}, "coupled": coupled}}
    threshold = pen_hold_threshold()
    canned = tuning.TuneResult(SimulationConfig(), best, [best], 3, 2483.0, 1.25,
                               {"name": threshold.name, "source": threshold.describe()})
    monkeypatch.setattr(tuning, "tune", lambda *args, **kwargs: canned)
    out = tmp_path / "t.toml"
    result = CliRunner().invoke(main, ["tune", "--target", "2483", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "165 x the detection threshold on fy" in result.output and "329 Hz" in result.output
    assert "below the pen-hold detection threshold of Israr, Choi & Tan 2006 first" in result.output
    assert "IEEE/RSJ IROS" in result.output and "no simulated candidate stays below the threshold" in result.output
    assert "165 x the detection threshold" in out.read_text()  # in the TOML's header too


def test_design_tries_the_device_changes_in_order_and_stops_at_the_first_that_renders(monkeypatch):
    """interface_design.design with the tune replaced: the device as configured first, then each
    single change cheapest first, then the pairs; it stops at the first that renders (here: 2 kHz
    with 16 x the counts, the first pair), passes the buzz limit on, and keeps why each other failed."""
    import haptic_pin.interface_design as interface_design
    import haptic_pin.tuning as tuning
    from haptic_pin import Mechanism
    from haptic_pin.config import SimulationConfig
    from haptic_pin.interface_design import design

    mech = Mechanism.default()
    config = SimulationConfig(mode="coupled", control="closed")
    counts = np.asarray(config.for_joints(mech.independent_joints).encoder.counts_per_rev)
    seen = []

    def fake_tune(cfg, target, *args, buzz_limit=None, **kwargs):
        fine = np.allclose(cfg.for_joints(mech.independent_joints).encoder.counts_per_rev, 16 * counts)
        seen.append((cfg.rate, fine, buzz_limit))
        if cfg.rate == 2000.0 and fine:
            return "the law"
        raise tuning.TuningError(f"buzz at {cfg.rate:g} Hz")

    monkeypatch.setattr(interface_design, "tune", fake_tune)  # (the name design calls)
    found = design(config, 2483.0, mech)
    assert found.found.option.name == "control rate 2 kHz and encoders with 16 x the counts"
    assert found.found.result == "the law" and all(limit == 1.0 for *_, limit in seen)
    names = [o.name for o in found.outcomes]
    assert names[:7] == ["F/T sensor bandwidth 450 Hz (from 300)", "encoders with 4 x the counts", "control rate 2 kHz",
                         "encoders with 16 x the counts", "control rate 4 kHz",
                         "a physical damper of 2 N s/m at the tool (joint viscous damping)",
                         "a physical damper of 5 N s/m at the tool (joint viscous damping)"]
    assert len(names) == 8 and found.baseline.error == "buzz at 1000 Hz" and not found.baseline.renders


@pytest.mark.slow
def test_the_bone_design_for_every_hand_holds_at_every_hand_and_is_not_felt():
    """docs/bone_every_hand.toml, what `haptic tune --target 2483 --device-options` wrote (the
    paper's device with encoders of 4 x the counts; docs/guide/hand.md), checked apart from the
    search that chose it: the linearised loop at 1.25 x 2483 N/m for every hand of the set, the
    released handle included; and the nonlinear coupled bone run (every imperfection on) at the
    configured hand and at the two hands whose buzz came closest to the threshold in the search's
    runs (the light grip, the light and lightly damped corner): stable, unsaturated, not felt."""
    from haptic_pin import Mechanism
    from haptic_pin.hands import hand_set
    from haptic_pin.stability.handset import hand_set_stability

    mech = Mechanism.default()
    # the search's own coupled runs: 3 s sessions (tune's duration); the buzz is read over t >= 1 s
    config = load_config(ROOT / "docs" / "bone_every_hand.toml").replace({"session": {"duration": 3.0}})
    margins = hand_set_stability(config, mech)
    assert margins.k_max_worst is None or margins.k_max_worst >= 1.25 * 2483.0, margins.worst
    assert all(c.error is None for c in margins.cases)
    cases = {c.name: c for c in hand_set(config, mech.task)}
    for name in ("configured hand", "light stylus grip", "stylus spread: mass low, damping low, stiffness high"):
        loop = simulate(cases[name].apply(config), mech).loops["closed_loop"]
        assert loop.diverged_at is None and loop.saturated.mean() <= 0.01, name
        assert loop.rendering["buzz_ratio"] < 1.0, (name, loop.rendering["buzz_ratio"])


def test_a_tuned_config_names_its_device_relative_to_its_own_folder(monkeypatch, tmp_path):
    """`haptic tune --loops DEVICE --out DIR/t.toml` writes the device's files relative to DIR
    (a config resolves them against its own folder), so the config and the device move together;
    loaded back from another working folder it names the same files (the search replaced by a
    canned result on the delta)."""
    import shutil

    import haptic_pin.tuning as tuning
    from haptic_pin.perception import pen_hold_threshold
    from haptic_pin.simulation import SimulationConfig

    shutil.copytree(ROOT / "examples" / "delta", tmp_path / "devices")  # (the device and the designs: one tree)
    delta = tmp_path / "devices" / "delta.toml"
    config = SimulationConfig().replace({"mechanism": {"loops": str(delta), "urdf": str(delta.with_suffix(".urdf"))}})
    law = {"kp": 1.0, "ki": 10.0, "rotation_scale": 1.0, "inertia": "none", "velocity_cutoff": 50.0,
           "acceleration_cutoff": 10.0, "damping": None, "k_max_sampled": None, "score": 0.1, "buzz_ratio": 0.5}
    coupled = {"fx_rms": 0.03, "fy_rms": 0.05, "diverged": False, "saturated_fraction": 0.0, "buzz_ratio": 0.5,
               "buzz_axis": "fy", "buzz_band": 329.0}
    law["errors"] = {"replay": {**coupled, "why": "K_p > 1"}, "coupled": coupled}
    threshold = pen_hold_threshold()
    canned = tuning.TuneResult(config, law, [law], 1, 3000.0, 1.25,
                               {"name": threshold.name, "source": threshold.describe()})
    monkeypatch.setattr(tuning, "tune", lambda *args, **kwargs: canned)
    out = tmp_path / "designs" / "t.toml"
    out.parent.mkdir()
    sim = delta.with_name("delta_sim.toml")
    result = CliRunner().invoke(main, ["tune", "--loops", str(delta), "--config", str(sim), "--target", "3000",
                                       "--out", str(out)])
    assert result.exit_code == 0, result.output
    import tomllib

    written = tomllib.loads(out.read_text())["mechanism"]  # (the header repeats the command as typed)
    assert not Path(written["loops"]).is_absolute() and not Path(written["urdf"]).is_absolute()
    monkeypatch.chdir(ROOT / "docs")
    loaded = load_config(out)
    assert Path(loaded.mechanism.loops) == delta.resolve()
    assert Path(loaded.mechanism.urdf) == delta.with_suffix(".urdf").resolve()
    # moved without its device: one line naming the key, the value as written, the folder
    moved = tmp_path / "a" / "b" / "c" / "t.toml"
    moved.parent.mkdir(parents=True)
    moved.write_text(out.read_text())
    with pytest.raises(ConfigError, match=r"mechanism\.(loops|urdf) = '.*' is relative to the config's folder"):
        load_config(moved)


def test_a_device_in_no_common_tree_with_the_tuned_config_is_named_absolutely(tmp_path):
    """Relative [mechanism] paths only where the device and the config share a folder below the
    root: a path that climbs to / would break as soon as the config moved."""
    from haptic_pin.cli.tune_cmd import _relative_mechanism

    data = {"mechanism": {"loops": "/opt/devices/x.toml", "urdf": str(tmp_path / "dev" / "x.urdf")}}
    written = _relative_mechanism(data, tmp_path / "designs")["mechanism"]
    assert written["loops"] == "/opt/devices/x.toml" or tmp_path.parts[1] == "opt"
    assert written["urdf"] == "../dev/x.urdf"
