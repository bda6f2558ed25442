"""Sessions: the generated motion (seeded, on the path at rest, inside the workspace), the CSV
reader (round trip, bad files), and the actuator histories by inverse kinematics."""

import numpy as np
import pytest

from haptic_pin import SessionError, WorkspaceError
from haptic_pin.environment import UrethraPath
from haptic_pin.session import CSV_COLUMNS, Session, generate_session, load_session_csv


def test_generated_session_is_seeded_and_starts_at_rest_on_the_path():
    a = generate_session(3.0, 1000.0, seed=4)
    b = generate_session(3.0, 1000.0, seed=4)
    c = generate_session(3.0, 1000.0, seed=5)
    np.testing.assert_array_equal(a.pose, b.pose)
    assert np.abs(a.pose - c.pose).max() > 1e-3
    assert len(a.time) == 3001 and a.rate == pytest.approx(1000.0) and a.duration == pytest.approx(3.0)
    path = UrethraPath()
    np.testing.assert_allclose(a.pose[0, :2], path.a, atol=1e-12)
    np.testing.assert_allclose(a.pose[0, 2:], [0.0, 0.0, path.angles[0]], atol=1e-12)
    velocity = np.diff(a.pose[:3], axis=0) * 1000.0
    assert np.abs(velocity).max() < 1e-4
    # ends at C with the BC direction (the wander faded in stays on; the insertion ends there)
    closest, s = path.closest(a.pose[-1, :2])
    assert s == pytest.approx(path.length, abs=1e-9) or np.linalg.norm(a.pose[-1, :2] - closest) < 0.009


def test_generated_session_wanders_as_specified():
    session = generate_session(10.0, 500.0, seed=1, wander=0.006)
    path = UrethraPath()
    off = [np.linalg.norm(p - path.closest(p)[0]) for p in session.pose[:, :2]]
    assert 0.004 < max(off) <= 0.006 + 1e-9
    assert 0.3 < np.abs(session.pose[:, 2]).max() <= 0.5 + 1e-12  # roll exercised


def test_joint_trajectory_inverts_to_the_session(mech):
    session = generate_session(1.5, 1000.0, seed=2)
    traj = session.joint_trajectory(mech)
    for k in range(0, len(session.time), 97):
        np.testing.assert_allclose(mech.task_coordinates(traj.q[k]), session.pose[k], atol=1e-10)
        assert mech.within_limits(traj.q[k])


def test_joint_velocities_and_accelerations_against_an_analytic_motion(mech):
    """A smooth analytic tool motion: J v_ind and J a_ind + Jdot v_ind must give its exact
    translational velocity and acceleration (IK, the spline and J checked together)."""
    t = np.arange(1501) / 1000.0
    w1, w2 = 2 * np.pi * 0.5, 2 * np.pi * 0.3
    x, xd, xdd = 0.02 * np.sin(w1 * t), 0.02 * w1 * np.cos(w1 * t), -0.02 * w1**2 * np.sin(w1 * t)
    y, yd, ydd = 0.16 + 0.01 * np.cos(w2 * t), -0.01 * w2 * np.sin(w2 * t), -0.01 * w2**2 * np.cos(w2 * t)
    angles = np.column_stack((0.3 * np.sin(w2 * t), 0.1 * np.sin(w1 * t), -0.2 + 0.1 * np.cos(w1 * t)))
    traj = Session(t, np.column_stack((x, y, angles))).joint_trajectory(mech)
    for k in range(20, len(t) - 20, 37):
        st = mech.state(traj.q[k], traj.v[k])
        np.testing.assert_allclose((st.jacobian @ traj.v[k])[:2], [xd[k], yd[k]], atol=1e-7)
        acc = st.jacobian @ traj.a[k] + st.jacobian_dot_v
        np.testing.assert_allclose(acc[:2], [xdd[k], ydd[k]], atol=1e-5)


def test_session_outside_the_workspace_names_the_time(mech):
    session = generate_session(1.0, 200.0, seed=0)
    pose = session.pose.copy()
    pose[120:, 0] += np.linspace(0.0, 0.5, len(pose) - 120)  # slide 0.5 m to the right
    with pytest.raises(WorkspaceError, match=r"leaves the workspace at t = 0\.\d+ s"):
        Session(session.time, pose).joint_trajectory(mech)


def _write(tmp_path, text, name="s.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_round_trip_and_resampling(tmp_path):
    session = generate_session(2.0, 1000.0, seed=3)
    rows = np.column_stack((session.time, session.pose))
    path = tmp_path / "session.csv"
    np.savetxt(path, rows, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.17g")
    loaded = load_session_csv(path)
    np.testing.assert_allclose(loaded.pose, session.pose, atol=1e-15)
    np.testing.assert_allclose(loaded.time, session.time, atol=1e-12)
    # a non-uniform file is resampled by a spline onto its mean rate
    t = np.sort(np.concatenate(([0.0, 2.0], np.random.default_rng(0).uniform(0.0, 2.0, 1999))))
    pose = np.column_stack([np.sin(t), 0.16 + 0.01 * np.cos(t), 0 * t, 0 * t, 0 * t])
    np.savetxt(path, np.column_stack((t, pose)), delimiter=",", header="t,x,y,rx,ry,rz", comments="")
    loaded = load_session_csv(path)
    np.testing.assert_allclose(np.diff(loaded.time), 2.0 / 2000, rtol=1e-9)
    np.testing.assert_allclose(loaded.pose[:, 0], np.sin(loaded.time), atol=1e-6)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty"),
        ("time,x,y\n0,1,2\n", "header must be t,x,y,rx,ry,rz"),
        ("t,x,y,rx,ry,rz\n0,0,0.16,0,0,0\n0.1,0,0.16,0,0\n", ":3: expected 6 columns"),
        ("t,x,y,rx,ry,rz\n0,0,0.16,0,0,0\n0.1,zero,0.16,0,0,0\n", ":3: not a number"),
        ("t,x,y,rx,ry,rz\n0,0,0.16,0,0,0\n0.1,nan,0.16,0,0,0\n", ":3: non-finite"),
        ("t,x,y,rx,ry,rz\n0,0,0.16,0,0,0\n0.1,0,0.16,0,0,0\n", "at least 4 samples"),
        ("t,x,y,rx,ry,rz\n0,0,.16,0,0,0\n0.1,0,.16,0,0,0\n0.1,0,.16,0,0,0\n0.3,0,.16,0,0,0\n", "increase strictly"),
    ],
)
def test_bad_csv_files_are_rejected_with_a_clear_message(tmp_path, text, message):
    with pytest.raises(SessionError, match=message):
        load_session_csv(_write(tmp_path, text))


def test_missing_csv_file(tmp_path):
    with pytest.raises(SessionError, match="cannot read"):
        load_session_csv(tmp_path / "nope.csv")


def test_bad_generation_arguments():
    with pytest.raises(SessionError):
        generate_session(duration=-1.0)
    with pytest.raises(SessionError):
        generate_session(rate=0.0)
