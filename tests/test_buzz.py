"""haptic_pin.stability.buzz: the slow press into the environment, the buzz map over the Z-width
(points the linear analysis calls unstable are not run; a point's ratio against an independent
FFT of the same run), and `haptic stability --zwidth`'s buzz marks."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from haptic_pin import Mechanism
from haptic_pin.cli.main import main
from haptic_pin.perception import pen_hold_threshold
from haptic_pin.simulation import load_config, simulate
from haptic_pin.stability.buzz import buzz_map, contact_session
from haptic_pin.stability.predictive import operating_point
from haptic_pin.stability.zwidth import zwidth

ROOT = Path(__file__).resolve().parents[1]
DELTA = ROOT / "examples" / "delta" / "delta.toml"
TUNED = ROOT / "examples" / "delta" / "delta_wall_3000.toml"
SIM = ROOT / "examples" / "delta" / "delta_sim.toml"  # the paper's law on the delta: k_max 891 N/m at b = 0


def test_the_press_starts_outside_the_wall_and_holds_depth_beyond_the_pose(delta):
    config = load_config(TUNED)
    pose = operating_point(config, delta).pose
    session = contact_session(config, pose, depth=0.002, ramp=0.3, hold=0.5, task=delta.task)
    env = config.environment.for_task(delta.task)
    depth = env.depth(session.pose)  # [m] into the wall (the task rows are world x, y, z)
    start = env.depth(pose[None])[0]
    assert depth[0] == pytest.approx(-5e-4, abs=1e-12)  # 0.5 mm outside: no force at the start
    assert np.all(np.diff(depth) >= -1e-15)  # pressing in, never back
    hold = session.time >= 0.3
    np.testing.assert_allclose(depth[hold], start + 0.002, atol=1e-12)
    np.testing.assert_allclose(session.pose[:, :2], np.tile(pose[:2], (len(session.time), 1)), atol=1e-12)
    assert session.duration == pytest.approx(0.8)


def test_the_press_on_the_urethra_starts_on_the_path():
    mech = Mechanism.default()
    config = load_config(ROOT / "docs" / "bone.toml").replace({"mode": "coupled"})
    pose = operating_point(config, mech).pose
    session = contact_session(config, pose, depth=0.002)
    np.testing.assert_allclose(session.pose[0], pose, atol=1e-15)  # both sides of the path push back
    assert np.linalg.norm(session.pose[-1, :2] - pose[:2]) == pytest.approx(0.002, rel=1e-12)


@pytest.mark.slow
def test_the_buzz_map_runs_the_stable_points_and_reads_their_buzz(delta):
    config = load_config(SIM).replace({"control": "closed"})
    z = zwidth(config, delta, None, (0.0, 20.0), (0.0, 2e4), points=7)
    m = buzz_map(config, z, delta, k_points=3, b_points=2)
    ik = [int(np.argmin(np.abs(z.ks - k))) for k in m.k]
    ib = [int(np.argmin(np.abs(z.b - b))) for b in m.b]
    np.testing.assert_array_equal(m.simulated, z.radius[np.ix_(ik, ib)] < 1.0)
    assert m.simulated.any() and not m.simulated.all()  # stable at b = 20 N s/m, not at b = 0
    stable_k = z.ks[(z.radius < 1.0).any(axis=1)]
    assert m.k[0] == z.ks[1] and m.k[-1] == stable_k.max()  # spread over the stable region's k
    assert np.all(np.isnan(m.ratio[~m.simulated]))
    assert np.all(m.perceptible == (m.simulated & (m.ratio > 1.0)))
    # one point again, read by a plain FFT of the handle's motion over the hold (the tool point by
    # Mechanism.task_coordinates of the joint log, its linear trend out): its loudest tone over the
    # displacement threshold is at most the map's ratio (the band sums that tone's neighbours too)
    # and not far below it
    r, c = np.argwhere(m.simulated)[0]
    import dataclasses

    base = config.replace({"mode": "coupled", "control": "closed"})
    run = dataclasses.replace(base, environment=base.environment.with_gains(float(m.k[r]), float(m.b[c])))
    session = contact_session(run, z.pose, m.depth, m.ramp, m.hold, delta.task)
    loop = simulate(run, delta, session).loops["closed_loop"]
    from scipy.signal import detrend

    q_hold = loop.q[session.time >= m.ramp + 0.1]
    hold = detrend(np.array([delta.task_coordinates(q)[delta.task.translation] for q in q_hold]), axis=0)
    spectrum = 2 * np.abs(np.fft.rfft(hold * np.hanning(len(hold))[:, None], axis=0)) / np.hanning(len(hold)).sum()
    f = np.fft.rfftfreq(len(hold), 1.0 / run.rate)
    above = f >= 50.0  # (above the 30 Hz high-pass's skirt, which the plain FFT does not have)
    tone = (spectrum[above] / pen_hold_threshold().displacement_at(f[above])[:, None]).max()
    assert 0.3 * m.ratio[r, c] < tone <= 1.05 * m.ratio[r, c]
    assert np.nanmax(m.displacement) > 0 and np.all(np.isnan(m.displacement[~m.simulated]))


@pytest.mark.slow
def test_stability_zwidth_marks_the_buzz(tmp_path):
    out = tmp_path / "z"
    result = CliRunner().invoke(main, ["stability", "--zwidth", "--k-max", "6000", "--buzz-points", "2",
                                       "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "Z-width buzz (coupled runs" in result.output
    data = json.loads((out / "zwidth.json").read_text())
    buzz = data["buzz"]
    assert len(buzz["k"]) == 2 and len(buzz["b"]) == 2 and "Israr" in buzz["threshold"]
    assert (out / "zwidth.png").stat().st_size > 0
    assert sum(x is not None for row in buzz["ratio"] for x in row) == sum(map(sum, buzz["simulated"]))
