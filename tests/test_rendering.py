"""haptic_pin.simulation.rendering: the rendered-quality metrics against closed forms (a known
sine on a slow signal: its RMS and peak-to-peak above each cut-off through the Butterworth's own
gain, its frequency, its amplitude, its ratio to the threshold; white noise's band power; a
handle moving sinusoidally at the displacement threshold, below and above it, under a large slow
motion; a known saturation pattern), their window, the handle's displacement in a coupled run
against an independent forward kinematics of its joint log and against the force the hand's own
equation gives from it, and the simulator's own buzz (issue 21's cases)."""

from pathlib import Path

import numpy as np
import pytest

from haptic_pin.perception import pen_hold_threshold
from haptic_pin.simulation.rendering import (
    band_content,
    buzz_spectrum,
    dominant_frequency,
    perceptibility,
    rendering_metrics,
    third_octave_amplitude,
)

ROOT = Path(__file__).resolve().parents[1]
RATE = 1000.0  # [Hz]
A, F0 = 0.2, 211.0  # the buzz: [N], [Hz] (not on a Welch bin: 211 / 1.953 = 108.0...)


def _signal(duration=3.0, slow=True):
    t = np.arange(int(duration * RATE) + 1) / RATE
    x = A * np.sin(2 * np.pi * F0 * t)
    if slow:  # the voluntary part: a 0.7 Hz swing and a drift
        x = x + 1.5 * np.sin(2 * np.pi * 0.7 * t) + 0.8 * t
    return t, x


def _butterworth_gain(f, cutoff, order=4):
    """|H|^2 of a Butterworth high-pass: the forward-backward (zero-phase) filter's gain."""
    return 1.0 / (1.0 + (cutoff / f) ** (2 * order))


@pytest.mark.parametrize("cutoff", [30.0, 100.0])
def test_rms_and_p2p_above_the_cutoff_of_a_sine_on_a_slow_signal(cutoff):
    t, x = _signal()
    rms, p2p = band_content(x, RATE, cutoff, t >= 1.0)
    gain = _butterworth_gain(F0, cutoff)
    assert rms == pytest.approx(gain * A / np.sqrt(2), rel=2e-3)
    assert p2p == pytest.approx(gain * 2 * A, rel=2e-3)
    # the slow part alone leaves nothing above the cut-off
    _, slow = _signal()
    rms_slow, _ = band_content(slow - A * np.sin(2 * np.pi * F0 * t), RATE, cutoff, t >= 1.0)
    assert rms_slow < 1e-5


def test_columns_at_once_equal_each_column_and_nan_columns_are_nan():
    t, x = _signal()
    both = np.column_stack((x, 2 * x, np.where(t > 2.0, np.nan, x)))
    rms, p2p = band_content(both, RATE, 30.0, t >= 1.0)
    one = band_content(x, RATE, 30.0, t >= 1.0)
    np.testing.assert_allclose([rms[0], p2p[0]], one, rtol=1e-12)
    np.testing.assert_allclose([rms[1], p2p[1]], 2 * np.array(one), rtol=1e-12)
    assert np.isnan(rms[2]) and np.isnan(p2p[2])


def test_the_dominant_frequency_amplitude_and_ratio_of_a_sine():
    t, x = _signal()
    frequency, psd = buzz_spectrum(x[t >= 1.0], RATE)
    df = frequency[1] - frequency[0]
    assert abs(dominant_frequency(frequency, psd) - F0) <= df
    assert third_octave_amplitude(frequency, psd, dominant_frequency(frequency, psd)) == pytest.approx(A, rel=0.01)
    threshold = pen_hold_threshold()
    ratio, band = perceptibility(frequency, psd, threshold, quantity="force")  # (x as a force [N])
    assert ratio == pytest.approx(A / threshold.at(F0), rel=0.02)
    assert abs(np.log2(band / F0)) <= 1 / 6 + 1e-9  # a band that holds the tone
    ratio, band = perceptibility(frequency, psd * 1e-12, threshold)  # (x as a displacement [um] -> [m])
    assert ratio == pytest.approx(A * 1e-6 / threshold.displacement_at(F0), rel=0.02)
    with pytest.raises(ValueError, match="quantity"):
        perceptibility(frequency, psd, threshold, quantity="velocity")


def test_white_noise_ratio_is_its_band_power_over_the_threshold():
    """One-sided PSD of white noise of variance s^2 sampled at fs: 2 s^2 / fs; in the band centred
    at f_c the ratio is sqrt(integral of 2 PSD / threshold(f)^2 df) over the band."""
    rng = np.random.default_rng(3)
    sigma = 0.01
    x = rng.normal(0.0, sigma, int(60 * RATE))
    frequency, psd = buzz_spectrum(x, RATE)
    threshold = pen_hold_threshold()
    ratio, band = perceptibility(frequency, psd, threshold, quantity="force")
    f = np.linspace(band / 2 ** (1 / 6), band * 2 ** (1 / 6), 2001)
    expected = np.sqrt(np.trapezoid(2 * (2 * sigma**2 / RATE) / threshold.at(f) ** 2, f))
    assert ratio == pytest.approx(expected, rel=0.1)
    assert 150.0 < band < 190.0  # white force is felt most where the threshold is lowest (160 Hz)
    ratio, band = perceptibility(frequency, psd, threshold)  # white displacement [m]: the 160-500 Hz floor
    f = np.linspace(band / 2 ** (1 / 6), band * 2 ** (1 / 6), 2001)
    expected = np.sqrt(np.trapezoid(2 * (2 * sigma**2 / RATE) / threshold.displacement_at(f) ** 2, f))
    assert ratio == pytest.approx(expected, rel=0.1) and band > 300.0  # the widest band on the floor


def test_the_displacement_threshold_interpolates_the_source_log_log_and_holds_its_ends():
    """The values at their rows (the 160 Hz one: 26 um at 10 Hz less the source's -13 dB/octave
    mean slope over 4 octaves); between 20 and 160 Hz the straight log-log line (-14.1
    dB/octave); below 10 Hz and above 320 Hz (the last reported row) the end values held."""
    t = pen_hold_threshold()
    np.testing.assert_allclose(t.displacement_at([10.0, 20.0, 160.0, 320.0]), [26e-6, 8.5e-6, 0.0653e-6, 0.06e-6],
                               rtol=1e-12)
    slope = 20 * np.log10(t.displacement_at(80.0) / t.displacement_at(40.0))  # [dB/octave]
    assert slope == pytest.approx(20 * np.log10(0.0653 / 8.5) / 3, rel=1e-9) and -15.0 < slope < -13.0
    assert 26e-6 * 10 ** (-13 * 4 / 20) == pytest.approx(0.0653e-6, rel=2e-3)
    np.testing.assert_allclose(t.displacement_at([5.0, 500.0, 900.0]), [26e-6, 0.06e-6, 0.06e-6], rtol=1e-12)


@pytest.mark.parametrize("f0, level", [(241.3, 1.0), (241.3, 0.5), (241.3, 3.0), (47.7, 1.0), (140.9, 1.0)])
def test_a_handle_moving_at_the_displacement_threshold_gives_ratio_one(f0, level):
    """The handle moves as a sinusoid of ``level`` x the displacement threshold at f0 on top of a
    1 cm, 0.7 Hz voluntary swing and a drift (which the 30 Hz high-pass must remove: its Hann
    leakage alone would be felt); the force is silent. The ratio is level times the zero-phase
    high-pass's gain 1 / (1 + (30 / f0)^8) (0.977 at 47.7 Hz), in a band holding f0, and the
    band's amplitude is the sinusoid's."""
    t = np.arange(int(3.0 * RATE) + 1) / RATE
    threshold = pen_hold_threshold()
    amplitude = level * float(threshold.displacement_at(f0))
    x = amplitude * np.sin(2 * np.pi * f0 * t) + 0.01 * np.sin(2 * np.pi * 0.7 * t) + 0.004 * t
    position = np.column_stack((x, np.zeros_like(t)))
    silent = np.zeros((len(t), 5))
    r = rendering_metrics(t, silent, silent, np.zeros(len(t), bool), 1.0, position=position)
    gain = _butterworth_gain(f0, 30.0)
    fx = r["axes"]["fx"]
    assert fx["buzz_ratio"] == pytest.approx(level * gain, rel=0.02)
    assert fx["buzz_displacement"] == pytest.approx(amplitude * gain, rel=0.02)
    assert abs(np.log2(fx["buzz_band"] / f0)) <= 1 / 6 + 1e-9
    assert r["buzz_axis"] == "fx" and r["buzz_ratio"] == fx["buzz_ratio"]
    assert r["axes"]["fy"]["buzz_ratio"] < 1e-6 and r["axes"]["tz"]["buzz_ratio"] is None
    if level != 1.0:  # below the threshold: not felt; above: felt
        assert (r["buzz_ratio"] > 1.0) == (level > 1.0)


def test_metrics_of_a_run_window_saturation_and_torque_rows():
    t, x = _signal()
    error = np.column_stack([x] * 5)
    error[:200, 0] += 50.0 * np.exp(-((t[:200] - 0.1) / 0.01) ** 2)  # a transient before the steady window
    saturated = (np.arange(len(t)) % 4 == 0) | (t < 0.5)  # 25 % in the steady window, all of the first 0.5 s
    position = 1e-6 * np.column_stack((x, x))  # the handle moving as the force [um]
    r = rendering_metrics(t, error, error, saturated, steady_start=1.0, position=position)
    assert r["steady_saturated_fraction"] == pytest.approx(0.25, abs=1e-3)
    fx, fy = r["axes"]["fx"], r["axes"]["fy"]
    assert fx["hf30_p2p"] == pytest.approx(fy["hf30_p2p"], rel=1e-6)  # the transient is outside the window
    for axis in ("tx", "ty", "tz"):
        row = r["axes"][axis]
        assert row["buzz_ratio"] is None and row["buzz_displacement"] is None and row["hf30_rms"] > 0
    assert r["buzz_axis"] in ("fx", "fy") and r["buzz_ratio"] == pytest.approx(fy["buzz_ratio"])
    assert fx["buzz_ratio"] == pytest.approx(A * 1e-6 / pen_hold_threshold().displacement_at(F0), rel=0.02)
    replay = rendering_metrics(t, error, error, saturated, steady_start=1.0)  # no handle motion: unknown
    assert np.isnan(replay["buzz_ratio"]) and replay["buzz_axis"] is None and replay["hand"] is None
    assert np.isnan(replay["axes"]["fx"]["buzz_ratio"]) and replay["axes"]["fx"]["hf30_p2p"] == fx["hf30_p2p"]
    error[1500:, 2] = np.nan  # a diverged run: NaN everywhere on that axis, and no loop ratio
    position[1500:, 1] = np.nan  # (a diverged handle: its ratio NaN, so no loop ratio)
    r = rendering_metrics(t, error, error, saturated, steady_start=1.0, position=position)
    assert np.isnan(r["axes"]["tx"]["hf30_rms"]) and r["axes"]["tx"]["buzz_ratio"] is None
    assert np.isnan(r["axes"]["fy"]["buzz_ratio"]) and r["buzz_axis"] is None and np.isnan(r["buzz_ratio"])


def test_simulate_reports_the_rendering_in_its_summary():
    from haptic_pin.simulation import SimulationConfig, simulate, summary_json

    config = SimulationConfig().replace({"session": {"duration": 1.5}, "control": "closed"})
    result = simulate(config)
    loop = result.loops["closed_loop"]
    r = result.summary()["closed_loop"]["rendering"]
    steady = result.time >= 1.0
    assert r["steady_saturated_fraction"] == pytest.approx(np.mean(loop.saturated[steady]))
    rms, p2p = band_content(loop.error[:, 1], config.rate, 100.0, steady)
    assert r["axes"]["fy"]["hf100_rms"] == pytest.approx(rms) and r["axes"]["fy"]["hf100_p2p"] == pytest.approx(p2p)
    assert "Israr" in r["threshold"] and '"buzz_ratio"' in summary_json(result)


def test_simulate_cli_prints_the_rendered_quality(tmp_path):
    from click.testing import CliRunner

    from haptic_pin.cli.main import main

    result = CliRunner().invoke(main, ["simulate", "--duration", "1.2", "--control", "closed", "--no-plots",
                                       "--mode", "coupled", "--out", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    assert "rendered quality (steady window)" in result.output and "Israr, Choi & Tan 2006" in result.output
    assert "x the threshold on f" in result.output and "% of the steady window" in result.output
    result = CliRunner().invoke(main, ["simulate", "--duration", "1.2", "--control", "closed", "--no-plots",
                                       "--out", str(tmp_path / "replay")])
    assert result.exit_code == 0, result.output
    assert "buzz unknown (replay" in result.output


def _zoh_acceleration_gain(f, period):
    """|a / x| of samples of a mass driven by a zero-order-held force, the acceleration sampled
    just after each step: x[k+1] - 2 x[k] + x[k-1] = T^2 (a[k] + a[k-1]) / 2, so |a / x| =
    4 sin^2(w T / 2) / (T^2 cos(w T / 2)) (-> w^2 as w T -> 0)."""
    half = np.pi * f * period
    return 4.0 * np.sin(half) ** 2 / (period**2 * np.cos(half))


def test_the_handle_displacement_of_a_coupled_run_is_its_joint_log_and_the_hand_equation():
    """A coupled run, the hand held still 1 mm into the tissue. (1) The metric's displacement is
    the forward kinematics of the joint log: the ratios again from the tool point computed sample
    by sample by :meth:`Mechanism.task_coordinates` (Pinocchio's forward kinematics, not the
    batched chain pass the simulator uses) are the same. (2) That motion is the one the force on
    the hand says: the hand's own equation F_T = m a + b v + k x + const (its arm still) gives, band
    by band from 63 to 315 Hz, F_T's power from the displacement's through |k + j w b - m a/x|^2
    (a / x the zero-order hold's sampled gain). The drives' friction is off: with it, the sampled
    F_T carries the friction evaluated explicitly at the sample (the motion integrates it
    implicitly), 1.4-1.5 x the hand equation's force here (measured; not the metric's concern)."""
    from haptic_pin import Mechanism
    from haptic_pin.simulation import SimulationConfig, simulate
    from haptic_pin.simulation.rendering import _band_sums
    from haptic_pin.stability.predictive import operating_point, still_session

    mech = Mechanism.default()
    config = SimulationConfig().replace({"mode": "coupled", "control": "closed",
                                         "device": {"coulomb_friction": [0.0] * 5, "viscous_friction": [0.0] * 5}})
    pose = operating_point(config, mech).pose
    result = simulate(config, mech, still_session(config, pose, -0.001, 1.5))
    loop = result.loops["closed_loop"]
    r = loop.rendering
    # the mass beyond the sensor: the handle's 0.02 kg and the hand's 0.18 kg (haptic_pin.hands)
    assert r["hand"]["stiffness"] == [300.0, 300.0] and r["hand"]["damping"] == [4.0, 4.0]
    assert r["hand"]["mass"] == pytest.approx([0.2, 0.2], rel=1e-12)
    assert np.isfinite(r["buzz_ratio"]) and r["buzz_axis"] in ("fx", "fy")
    position = np.array([mech.task_coordinates(q)[:2] for q in loop.q])  # [m] world x, y of the tool point
    again = rendering_metrics(result.time, loop.error, loop.f_user, loop.saturated, 1.0, position=position)
    for axis in ("fx", "fy"):
        for name in ("buzz_ratio", "buzz_band", "buzz_displacement"):
            assert again["axes"][axis][name] == pytest.approx(r["axes"][axis][name], rel=1e-9)
    steady = result.time >= 1.0
    f, force_psd = buzz_spectrum(loop.f_user[steady], config.rate)
    _, position_psd = buzz_spectrum(position[steady], config.rate)
    mass, stiffness, damping = 0.2, 300.0, 4.0
    gain = np.abs(stiffness + 2j * np.pi * f * damping - mass * _zoh_acceleration_gain(f, 1.0 / config.rate)) ** 2
    centres = np.array([63.0, 80.0, 100.0, 125.0, 160.0, 200.0, 250.0, 315.0])
    for j in (0, 1):
        said = _band_sums(f, gain * position_psd[:, j], centres)
        np.testing.assert_allclose(np.sqrt(_band_sums(f, force_psd[:, j], centres) / said), 1.0, atol=0.06)


@pytest.mark.slow
def test_the_stiff_stable_laws_buzz_as_the_converged_physics_says():
    """Issue 21's cases at 20 kN/m. The delta's tuned law (the hand 3 mm beyond the analysed
    contact) at the default step and at 4x its substeps (the reference: its buzz has converged,
    the ratio 0.30-0.33 from 4 to 64 substeps, 0.34 at 64 with the plain Lie split, benchmarks/
    bench_friction_split.py): the force on the hand swings over 260-500 Hz (0.86 of its power
    above 30 Hz), its 95 % range 0.53 N (bursts to 0.9 N peak-to-peak), and the handle's
    displacement stays below the threshold (0.33 x): stable, buzzing in force, not felt. The
    default step renders the same to 20 % (0.39 x, the range 0.49 N; its force spectrum's peak
    is not resolved there: 209 Hz). Issue 21's 0.96 N at 456 Hz, felt 1.6 x, was the Lie split's
    at the default step (a joint held by friction crept at a dt / 2 and shook the handle; 0.72,
    0.46, 0.34 x at 4, 16, 64 substeps). The metrics read the raw series (hf30_p2p is its steady
    swing) and the displacement their ratio names. The paper's bone law at 20 kN/m buzzes ~2 N
    at ~460 Hz, felt (5.0 x; 4.1-5.2 x at 4-64 substeps), at the current limit 4.8 % of the
    time: its start (the hand placed 2 mm into the tissue; the last saturated sample at
    0.17-0.28 s over 1-64 substeps and both splits), none of it in the steady window."""
    from haptic_pin import Mechanism
    from haptic_pin.simulation import load_config, simulate
    from haptic_pin.stability.predictive import operating_point, still_session

    delta = Mechanism.from_urdf(None, loops=ROOT / "examples" / "delta" / "delta.toml")
    tuned = load_config(ROOT / "examples" / "delta" / "delta_wall_3000.toml").replace(
        {"environment": {"stiffness": 20e3}})
    pose = operating_point(tuned, delta).pose
    session = still_session(tuned, pose, -0.003, 2.0, task=delta.task)
    runs = {}
    for substeps in (tuned.substeps, 4 * tuned.substeps):
        result = simulate(tuned.replace({"substeps": substeps}), delta, session)
        loop = result.loops["closed_loop"]
        fz = loop.rendering["axes"]["fz"]
        force = loop.f_user[result.time >= 1.0, 2]  # [N] the steady window's F_T along the wall's normal
        assert fz["hf30_p2p"] == pytest.approx(np.ptp(force), rel=0.05)
        assert fz["buzz_displacement"] == pytest.approx(
            fz["buzz_ratio"] * pen_hold_threshold().displacement_at(fz["buzz_band"]), rel=0.15)
        runs[substeps] = fz, np.percentile(force, 97.5) - np.percentile(force, 2.5), force
    (default, spread, _), (resolved, resolved_spread, force) = runs.values()
    f, psd = buzz_spectrum(force[:, None], tuned.rate)
    assert psd[(f >= 260.0) & (f <= 500.0), 0].sum() > 0.7 * psd[f >= 30.0, 0].sum()
    assert 0.4 < resolved_spread < 0.7 and resolved["buzz_ratio"] < 1.0  # (not felt)
    assert default["buzz_ratio"] == pytest.approx(resolved["buzz_ratio"], rel=0.3)
    assert spread == pytest.approx(resolved_spread, rel=0.15)
    paper = Mechanism.default()
    bone = load_config(ROOT / "docs" / "bone.toml").replace(
        {"environment": {"stiffness": [20e3, 20e3, 0.2, 1.2, 0.05]}})
    pose = operating_point(bone.replace({"mode": "coupled"}), paper).pose
    loop = simulate(bone, paper, still_session(bone, pose, -0.002, 2.0)).loops["closed_loop"]
    r = loop.rendering
    assert loop.saturated.mean() == pytest.approx(0.048, abs=0.005)
    assert not loop.saturated[300:].any() and r["steady_saturated_fraction"] == 0.0
    assert 440.0 < r["axes"]["fy"]["buzz_frequency"] < 500.0 and 1.5 < r["axes"]["fy"]["hf30_p2p"] < 3.0
    assert r["buzz_ratio"] > 1.0  # (5.0 x, measured)
