"""The 3-D view (haptic_pin.view, ``haptic view``): its numbers against an independent forward
kinematics (yourdfpy's), the recorded run, the loop closure; its decimation; its bad inputs; and
the written page opened in headless Chromium (the device drawn, two poses differing, one animation
frame per decimated sample ending at the session's last pose, nothing fetched)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from click.testing import CliRunner

from haptic_pin import Mechanism, ResultError, SimulationConfig, simulate
from haptic_pin.cli.main import main
from haptic_pin.simulation.output import write_results
from haptic_pin.view import (
    chromium,
    frame_samples,
    mechanism_view,
    read_result,
    recording_view,
    result_view,
    saturated_frames,
)

ROOT = Path(__file__).resolve().parents[1]
DELTA = ROOT / "examples" / "delta" / "delta.toml"
FK_TOL = 1e-12  # [m] (and rotation entries): two forward kinematics of the same closed configuration
# three.js keeps keyframe tracks in Float32Array: a position of |x| <= 0.3 m is off by <= 2^-24 x
# 0.3 m = 1.8e-8 m, a quaternion's entries by 6e-8, so a rotation entry by a few 1e-7
BROWSER_TOL = 5e-7  # [m] and rotation entries; times [s] by 2^-24 x 10 s = 6e-7 s
TIME_TOL = 1e-6  # [s]


def _browser_required() -> bool:
    return bool(os.environ.get("CI")) or os.environ.get("HAPTIC_REQUIRE_BROWSER") == "1"


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium, or a skip with the reason (a failure where CI or .ci/run runs the suite)."""
    if chromium.find_chromium() is None:
        message = "no headless Chromium on PATH (Debian: apt-get install chromium)"
        if _browser_required():
            pytest.fail(message + ": required here (CI or HAPTIC_REQUIRE_BROWSER=1)")
        pytest.skip(message)
    return chromium


@pytest.fixture(scope="module")
def replay_result(tmp_path_factory, paper):
    """A 10 s replay of the generated session on the paper's device, written as a result folder."""
    folder = tmp_path_factory.mktemp("replay") / "run"
    result = simulate(SimulationConfig(), paper)
    write_results(result, folder, plots=False)
    return folder, result


@pytest.fixture(scope="module")
def delta_result(tmp_path_factory, delta):
    """A short replay of the delta probing its wall (examples/delta/delta_sim.toml, replayed)."""
    from haptic_pin.config import load_config

    config = load_config(ROOT / "examples" / "delta" / "delta_sim.toml").replace(
        {"mode": "replay", "session": {"duration": 0.5}})
    folder = tmp_path_factory.mktemp("delta") / "run"
    write_results(simulate(config, delta), folder, plots=False)
    return folder


def _yourdfpy_placements(mech, robot, q_ind, joint_names):
    """world_M_joint of each named joint by yourdfpy at the closed configuration of q_ind."""
    q = mech.full_configuration(q_ind)
    model = mech.model
    robot.update_cfg({model.names[j]: q[model.joints[j].idx_q] for j in range(1, model.njoints)})
    root = robot.base_link
    return np.array([robot.get_transform(frame_to=robot.joint_map[name].child, frame_from=root)
                     for name in joint_names])


# ---------------------------------------------------------------------- the numbers
@pytest.mark.slow
def test_the_recorded_frames_are_the_forward_kinematics_of_the_recorded_angles(replay_result, paper):
    folder, result = replay_result
    page = result_view(folder, paper)
    scene = page.scene
    q = result.loops["closed_loop"].q
    robot = yourdfpy.URDF.load(paper.urdf_path, load_meshes=False, build_collision_scene_graph=False)
    for k in range(0, scene.n_frames, 15):
        q_ind = q[scene.samples[k]]
        expected = _yourdfpy_placements(paper, robot, q_ind, scene.joint_names)
        np.testing.assert_allclose(scene.joint_placements[k], expected, atol=FK_TOL)
        tool = robot.get_transform(frame_to=paper.tool_frame, frame_from=robot.base_link)
        np.testing.assert_allclose(scene.tool_placements[k], tool, atol=FK_TOL)
    assert np.max(scene.closure_gaps) < FK_TOL  # the five-bar closed at every frame


@pytest.mark.slow
def test_the_tool_point_follows_the_recorded_x_y(replay_result, paper):
    folder, _ = replay_result
    scene = result_view(folder, paper).scene
    with open(folder / "timeseries_closed_loop.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    recorded = np.array([[float(rows[i]["x"]), float(rows[i]["y"])] for i in scene.samples])
    np.testing.assert_allclose(scene.tool_positions[:, :2], recorded, atol=FK_TOL)
    f_des = np.array([[float(rows[i]["f_des_fx"]), float(rows[i]["f_des_fy"])] for i in scene.samples])
    np.testing.assert_allclose(scene.force_desired[:, :2], f_des, rtol=0, atol=0)  # world x, y are the task rows
    assert np.all(scene.force_desired[:, 2] == 0.0)


def test_the_delta_at_random_poses_against_yourdfpy(delta):
    robot = yourdfpy.URDF.load(delta.urdf_path, load_meshes=False, build_collision_scene_graph=False)
    rng = np.random.default_rng(3)
    for _ in range(4):
        q_ind = delta.home + rng.uniform(-0.3, 0.3, 3)
        scene = mechanism_view(delta, q_ind).scene
        expected = _yourdfpy_placements(delta, robot, q_ind, scene.joint_names)
        np.testing.assert_allclose(scene.joint_placements[0], expected, atol=FK_TOL)
        assert np.max(scene.closure_gaps) < FK_TOL
    # the massless platform slides are not drawn; the generated links reach every rod end
    assert "platform_x" not in scene.joint_names and "platform_z" in scene.joint_names
    assert scene.visual_model is None and len(scene.segments) >= 9
    assert scene.workspace_edges.shape == (12, 2, 3)  # a cube


def test_frame_samples_and_saturation_are_kept_by_the_decimation():
    time = np.arange(10001) / 1000.0
    samples = frame_samples(time, fps=30.0)
    step = round(1000 / 30)
    assert samples[0] == 0 and samples[-1] == 10000
    assert np.all(np.diff(samples[:-1]) == step) and len(samples) == 10000 // step + 2
    assert len(frame_samples(time, fps=1000.0, max_frames=500)) <= 500
    assert np.array_equal(frame_samples(time[:5], fps=float("inf")), np.arange(5))
    rng = np.random.default_rng(0)
    saturated = rng.random(10001) < 0.002
    marked = saturated_frames(saturated, samples)
    for k, s in enumerate(samples):  # brute force: any saturated sample since the previous frame
        start = 0 if k == 0 else samples[k - 1] + 1
        assert marked[k] == saturated[start : s + 1].any()


def test_a_pose_view_of_the_paper_device_draws_its_path_and_workspace(paper):
    scene = mechanism_view(paper).scene  # home
    assert scene.n_frames == 1 and scene.environment.kind == "path"
    assert scene.workspace_edges.shape == (4, 2, 3)  # the x-y square of the sidecar
    assert set(scene.visual_names) == {"proximal_left_0", "distal_left_0", "endoscope_0", "proximal_right_0",
                                       "distal_right_0"}
    np.testing.assert_allclose(scene.up, [0.0, 1.0, 0.0])  # gravity along -y
    pose = [0.01, 0.17, 0.2, 0.1, -0.1]
    np.testing.assert_allclose(paper.task_coordinates(paper.inverse_kinematics(pose)), pose, atol=1e-12)
    at_pose = mechanism_view(paper, pose=pose).scene
    np.testing.assert_allclose(at_pose.tool_positions[0, :2], pose[:2], atol=FK_TOL)


@pytest.mark.slow
def test_loop_result_view_is_the_result_folders_view(replay_result, paper):
    folder, result = replay_result
    inline = result.view(mech=paper)  # SimulationResult.view -> LoopResult.view
    written = result_view(folder, paper).scene
    np.testing.assert_array_equal(inline.scene.samples, written.samples)
    np.testing.assert_allclose(inline.scene.joint_placements, written.joint_placements, atol=0)
    html = inline._repr_html_()
    assert html.startswith("<iframe srcdoc=") and "&lt;script&gt;" in html and "http" not in html[:200]


_TETRAHEDRON_STL = """solid tetra
facet normal 0 0 -1
 outer loop
  vertex 0 0 0
  vertex 0.05 0 0
  vertex 0 0.05 0
 endloop
endfacet
facet normal 1 1 1
 outer loop
  vertex 0.05 0 0
  vertex 0 0 0.05
  vertex 0 0.05 0
 endloop
endfacet
endsolid tetra
"""

_ARM_URDF = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <link name="upper">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><geometry><mesh filename="meshes/tetra.stl" scale="2 1 1"/></geometry></visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <link name="fore">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="tip_joint" type="fixed"><parent link="fore"/><child link="tip"/><origin xyz="0.08 0 0"/></joint>
  <link name="tip"/>
</robot>
"""


def _page_commands(html: str) -> list[dict]:
    """The meshcat commands a page replays (base64 of msgpack, in order)."""
    import base64
    import json
    import re

    import msgpack

    packed = json.loads(re.search(r"var commands = (\[.*?\]);", html, re.S).group(1))
    return [msgpack.unpackb(base64.b64decode(c), strict_map_key=False) for c in packed]


def test_a_urdf_mesh_is_drawn_with_its_scale_and_the_bare_link_generated(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tetra.stl").write_text(_TETRAHEDRON_STL)
    (tmp_path / "arm.urdf").write_text(_ARM_URDF)
    arm = Mechanism.from_urdf(tmp_path / "arm.urdf")  # a tree: both joints independent
    q_ind = np.array([0.4, -0.7])
    page = mechanism_view(arm, q_ind)
    scene = page.scene
    assert scene.visual_names == ("upper_0",)
    # the forearm has no visual: a cylinder from the elbow to the tip frame, in the elbow's frame
    (segment,) = [s for s in scene.segments if s.joint >= 0]
    assert scene.joint_names[segment.joint] == "elbow"
    np.testing.assert_allclose(segment.end, [0.08, 0.0, 0.0], atol=1e-15)
    commands = {(c["type"], c["path"]): c for c in _page_commands(page.html)}
    mesh = commands[("set_object", "/meshcat/haptic/urdf/visuals/upper_0")]["object"]["geometries"][0]
    assert mesh["type"] == "_meshfile" and mesh["format"] == "stl"
    placement = np.reshape(commands[("set_transform", "/meshcat/haptic/urdf/visuals/upper_0")]["matrix"], (4, 4)).T
    expected = scene.visual_placements[0, 0] @ np.diag([2.0, 1.0, 1.0, 1.0])  # the URDF's mesh scale
    np.testing.assert_allclose(placement, expected, atol=1e-15)
    robot = yourdfpy.URDF.load(str(tmp_path / "arm.urdf"), load_meshes=False, build_collision_scene_graph=False)
    np.testing.assert_allclose(scene.joint_placements[0], _yourdfpy_placements(arm, robot, q_ind, scene.joint_names),
                               atol=FK_TOL)


# ---------------------------------------------------------------------- bad input
def _invoke(args):
    return CliRunner().invoke(main, args, catch_exceptions=False)


def _one_line_error(result):
    assert result.exit_code == 1, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.output
    return lines[0]


def test_a_result_of_another_mechanism_is_refused(tmp_path, replay_result, delta_result):
    folder, _ = replay_result
    out = tmp_path / "view.html"
    line = _one_line_error(_invoke(["view", "--loops", str(DELTA), "--result", str(folder), "--html", str(out)]))
    assert "another mechanism" in line
    _one_line_error(_invoke(["view", "--result", str(delta_result), "--html", str(out)]))
    assert not out.exists() and list(tmp_path.iterdir()) == []  # nothing half-written


def test_a_replay_on_another_geometry_is_refused(replay_result, paper, tmp_path):
    """The same joints and task, proximal links 1 mm longer: the recorded angles put its tool off
    the session's path."""
    folder, _ = replay_result
    text = Path(paper.urdf_path).read_text()
    assert text.count('<origin xyz="0.12 0 0" rpy="0 0 0"/>') == 2  # the two elbows
    urdf = tmp_path / "longer.urdf"
    urdf.write_text(text.replace('<origin xyz="0.12 0 0" rpy="0 0 0"/>', '<origin xyz="0.121 0 0" rpy="0 0 0"/>'))
    longer = Mechanism.from_urdf(urdf, loops=paper.spec)
    assert longer.independent_joints == paper.independent_joints
    with pytest.raises(ResultError, match="another mechanism"):
        recording_view(read_result(folder), longer)


def test_a_folder_that_is_not_a_result_is_refused(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "summary.json").write_text("{ not json")
    (tmp_path / "bad" / "timeseries.npz").write_bytes(b"not a zip")
    out = tmp_path / "view.html"
    for folder in (empty, tmp_path / "bad", tmp_path / "missing"):
        line = _one_line_error(_invoke(["view", "--result", str(folder), "--html", str(out)]))
        assert str(folder) in line
    assert not out.exists()


def test_a_pose_out_of_reach_and_joints_outside_the_limits_are_refused(tmp_path):
    out = tmp_path / "view.html"
    _one_line_error(_invoke(["view", "--pose", "1,1,0,0,0", "--html", str(out)]))
    line = _one_line_error(_invoke(["view", "--joints", "9,0,0,0,0", "--html", str(out)]))
    assert "limits" in line
    result = _invoke(["view", "--pose", "0,0.16", "--html", str(out)])  # two values for five rows
    assert result.exit_code == 1 and result.output.startswith("Error: ")
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_html_path_is_refused_before_computing(tmp_path):
    for path in (tmp_path / "no" / "such" / "folder" / "view.html", Path("/proc/haptic-view.html"), tmp_path):
        line = _one_line_error(_invoke(["view", "--html", str(path)]))
        assert str(path) in line
    existing = tmp_path / "view.html"
    existing.write_text("mine")
    line = _one_line_error(_invoke(["view", "--html", str(existing)]))
    assert "--force" in line and existing.read_text() == "mine"
    assert _invoke(["view", "--html", str(existing), "--force"]).exit_code == 0
    assert existing.read_text().startswith("<!DOCTYPE html>")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["view.html"]  # no temporary left


def test_the_server_serves_the_page_on_the_loopback(paper):
    page = mechanism_view(paper)
    server = page.serve()
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        assert server.server_address[0] == "127.0.0.1"
        url = f"http://127.0.0.1:{server.server_port}/"
        with urllib.request.urlopen(url, timeout=10) as response:
            assert response.read().decode("utf-8") == page.html
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.slow
def test_haptic_view_without_html_prints_the_url_and_serves(tmp_path):
    process = subprocess.Popen([sys.executable, "-m", "haptic_pin.cli.main", "view"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        line = process.stdout.readline()
        assert line.startswith("serving the view on http://127.0.0.1:"), line + process.stderr.read()
        url = line.split()[4]
        with urllib.request.urlopen(url, timeout=10) as response:
            assert response.read().startswith(b"<!DOCTYPE html>")
    finally:
        process.send_signal(2)  # Ctrl-C
        assert process.wait(timeout=20) == 0
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------- in the browser
def _pixels(png: Path) -> np.ndarray:
    import matplotlib.image

    return matplotlib.image.imread(str(png))[..., :3]


@pytest.mark.slow
def test_the_page_draws_the_device_and_two_poses_differ(tmp_path, paper, browser):
    shots = []
    for name, pose in (("home", None), ("moved", [0.04, 0.2, 0.5, 0.3, 0.3])):
        html = mechanism_view(paper, pose=pose).write(tmp_path / f"{name}.html")
        assert html.stat().st_size < 20e6
        shots.append(_pixels(browser.screenshot(html, tmp_path / f"{name}.png", 900, 650)))
    home, moved = shots
    background = home[5, 5]  # the top-left corner: the background's top colour
    region = (slice(100, 550), slice(200, 700))  # the middle of the window, where the camera looks
    drawn = np.abs(home[region] - background).max(axis=2) > 0.1
    assert drawn.mean() > 0.02, drawn.mean()  # the links, joints and tool occupy the middle
    corner = np.abs(home[:60, :60] - background).max(axis=2) > 0.1
    assert corner.mean() < 0.01  # and not the corner (the view is not all drawn over)
    changed = np.abs(home[region] - moved[region]).max(axis=2) > 0.1
    assert changed.mean() > 0.005, changed.mean()


_ANIMATION_PROBE = """(function () {
  var a = viewer.animator;
  a.pause();
  a.seek(a.duration);
  var root = viewer.scene_tree.find(["meshcat", "haptic"]).object;
  root.updateMatrixWorld(true);
  var inverse = root.matrixWorld.clone().invert();
  function placement(path) {
    var object = viewer.scene_tree.find(["meshcat", "haptic"].concat(path)).object;
    return inverse.clone().multiply(object.matrixWorld).elements;  // column-major
  }
  var joints = {};
  window.hapticProbeJoints.forEach(function (name) { joints[name] = placement(["joints", name]); });
  return {
    duration: a.duration,
    tracks: a.actions.map(function (action) {
      return action._clip.tracks.map(function (t) {
        return [t.name, t.times.length, t.times[0], t.times[t.times.length - 1]];
      });
    }),
    tool: placement(["tool"]),
    joints: joints,
    fetched: performance.getEntriesByType("resource").map(function (e) { return e.name; }),
    frames: window.hapticView.frames
  };
})()"""


@pytest.mark.slow
def test_the_animation_has_a_frame_per_decimated_sample_and_ends_at_the_last_pose(tmp_path, replay_result, paper,
                                                                                    browser):
    folder, result = replay_result
    page = result_view(folder, paper)
    html = page.write(tmp_path / "run.html")
    assert html.stat().st_size < 20e6
    scene = page.scene
    names = ", ".join(f'"{n}"' for n in scene.joint_names)
    value = browser.evaluate(html, f"(window.hapticProbeJoints = [{names}], {_ANIMATION_PROBE})")
    assert "error" not in value, value
    assert value["fetched"] == []  # the page loads nothing
    assert value["frames"] == scene.n_frames == len(frame_samples(result.time))
    np.testing.assert_allclose(value["duration"], result.time[-1], atol=TIME_TOL)
    lengths = {length for tracks in value["tracks"] for _, length, _, _ in tracks}
    assert lengths == {scene.n_frames}  # every track: one key per frame
    assert all(first == 0.0 and abs(last - result.time[-1]) < TIME_TOL for tracks in value["tracks"]
               for _, _, first, last in tracks)
    # the last frame is the session's last sample, and the page shows its forward kinematics
    last_q = result.loops["closed_loop"].q[-1]
    assert scene.samples[-1] == len(result.time) - 1
    robot = yourdfpy.URDF.load(paper.urdf_path, load_meshes=False, build_collision_scene_graph=False)
    expected = _yourdfpy_placements(paper, robot, last_q, scene.joint_names)
    for name, placement in zip(scene.joint_names, expected):
        np.testing.assert_allclose(np.reshape(value["joints"][name], (4, 4)).T, placement, atol=BROWSER_TOL)
    tool = robot.get_transform(frame_to=paper.tool_frame, frame_from=robot.base_link)
    np.testing.assert_allclose(np.reshape(value["tool"], (4, 4)).T, tool, atol=BROWSER_TOL)


@pytest.mark.slow
def test_the_delta_against_its_wall_in_the_browser(tmp_path, delta_result, delta, browser):
    page = result_view(delta_result, delta)
    assert page.scene.environment.kind == "wall"
    html = page.write(tmp_path / "delta.html")
    value = browser.evaluate(html, "[window.hapticView.frames, viewer.animator.actions.length, "
                                   "viewer.scene_tree.find(['meshcat', 'haptic', 'environment', 'wall', '<object>'])"
                                   ".object.type]")
    assert value[0] == page.scene.n_frames and value[1] > 0 and value[2] == "Mesh"
