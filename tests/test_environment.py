"""The virtual environment of Eq. 8: the path's geometry against brute force, F_r's signs,
continuity and its spring part as the gradient of a potential."""

import numpy as np
import pinocchio as pin
import pytest

from haptic_pin.environment import FULL_SCALE, UrethraPath, VirtualEnvironment
from haptic_pin.kinematics import rotation_zyx

PATHS = [UrethraPath(), UrethraPath(c=(0.04, 0.19)), UrethraPath(corner_radius=0.0)]


@pytest.mark.parametrize("path", PATHS, ids=["default", "left-turn", "sharp"])
def test_closest_point_matches_a_dense_search(path):
    """Independent reference: the nearest of 50 001 points sampled along the path (spacing < 2 um)."""
    s_dense = np.linspace(0.0, path.length, 50_001)
    dense = path.point_at(s_dense)
    rng = np.random.default_rng(3)
    lo, hi = path.points.min(axis=0) - 0.01, path.points.max(axis=0) + 0.01
    points = rng.uniform(lo, hi, size=(150, 2))
    closest_all, s_all = path.closest_along(points)  # the batched search, checked point by point too
    for point, closest_b, s_b in zip(points, closest_all, s_all):
        closest, s = path.closest(point)
        k = np.argmin(((dense - point) ** 2).sum(axis=1))
        # same distance (to the sampling resolution), and the returned s names the returned point
        assert np.linalg.norm(closest - point) == pytest.approx(np.linalg.norm(dense[k] - point), abs=2e-6)
        np.testing.assert_allclose(path.point_at(s), closest, atol=1e-12)
        np.testing.assert_allclose(closest_b, closest, atol=1e-15)
        assert s_b == pytest.approx(s, abs=1e-15)


@pytest.mark.parametrize("path", PATHS, ids=["default", "left-turn", "sharp"])
def test_wrenches_along_poses_equal_the_wrench_at_each(path):
    env = VirtualEnvironment(path=path)
    rng = np.random.default_rng(4)
    lo, hi = path.points.min(axis=0) - 0.01, path.points.max(axis=0) + 0.01
    positions = np.column_stack((rng.uniform(lo, hi, size=(200, 2)), np.zeros(200)))
    rotations = np.array([pin.exp3(w) for w in rng.normal(0.0, 0.3, size=(200, 3))])
    velocities = rng.normal(0.0, 0.1, size=(200, 5))
    expected = [env.wrench(p, r, v) for p, r, v in zip(positions, rotations, velocities)]
    np.testing.assert_allclose(env.wrenches(positions, rotations, velocities), expected, rtol=0, atol=1e-12)


def test_path_is_arc_length_parametrised_and_tangent():
    path = UrethraPath()
    s = np.linspace(0.0, path.length, 20_001)
    p = path.point_at(s)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(s)
    np.testing.assert_allclose(speed, 1.0, atol=1e-6)
    # the tangent angle is the direction of the curve (finite differences): a chord's direction
    # is the mid tangent's on a line or an arc, off by at most curvature * ds where a chord
    # straddles a line-arc junction
    d = np.diff(p, axis=0)
    mid = 0.5 * (s[1:] + s[:-1])
    bound = (s[1] - s[0]) / path.corner_radius
    np.testing.assert_allclose(np.arctan2(d[:, 1], d[:, 0]), path.tangent_angle(mid), atol=bound)
    np.testing.assert_allclose(path.point_at([0.0, path.length]), [path.a, path.c], atol=1e-12)


def test_offset_along_the_normal_projects_back():
    path = UrethraPath()
    for s in np.linspace(0.001, path.length - 0.001, 50):
        for offset in (-0.008, 0.005):
            point = path.point_at(s) + offset * path.normal_at(s)
            closest, s_found = path.closest(point)
            assert s_found == pytest.approx(s, abs=1e-9)
            assert np.linalg.norm(point - closest) == pytest.approx(abs(offset), abs=1e-9)


def test_wrench_restores_and_damps():
    env = VirtualEnvironment()
    path = env.path
    s = 0.5 * path.length
    base = path.point_at(s)
    normal = path.normal_at(s)
    rotation = env.desired_rotation(s)
    f = env.wrench(base + 0.004 * normal, rotation, np.zeros(5))
    np.testing.assert_allclose(f[:2], -331.0 * 0.004 * normal, atol=1e-12)
    np.testing.assert_allclose(f[2:], 0.0, atol=1e-12)
    # damping opposes every velocity component
    v = np.array([0.1, -0.05, 2.0, -1.0, 0.5])
    f_v = env.wrench(base, rotation, v)
    np.testing.assert_allclose(f_v, -np.array(env.damping) * v, atol=1e-12)
    # a small tilt delta about the tool's Z' gives -K delta about z'
    delta = 0.01
    tilted = rotation @ rotation_zyx([0.0, 0.0, delta])
    assert env.wrench(base, tilted, np.zeros(5))[4] == pytest.approx(-env.stiffness[4] * delta, rel=1e-9)


def test_spring_is_the_gradient_of_its_potential():
    """-K (p - p_c) = -grad(K/2 |p - p_c|^2): a second derivation, by finite differences."""
    env = VirtualEnvironment()
    k = env.stiffness[0]
    rotation = np.eye(3)

    def potential(p):
        closest, _ = env.path.closest(p)
        return 0.5 * k * float((p - closest) @ (p - closest))

    rng = np.random.default_rng(5)
    h = 1e-7
    for s in rng.uniform(0.0, env.path.length, 40):
        p = env.path.point_at(s) + rng.uniform(-0.008, 0.008) * env.path.normal_at(s)
        rotation = env.desired_rotation(env.path.closest(p)[1])
        grad = [(potential(p + h * e) - potential(p - h * e)) / (2 * h) for e in np.eye(2)]
        np.testing.assert_allclose(env.wrench(p, rotation, np.zeros(5))[:2], -np.array(grad), atol=1e-6)


def test_wrench_is_continuous_through_the_corner():
    """Walk across the corner at B, 6 mm inside the turn, in 10 um steps: no jump in F_r."""
    env = VirtualEnvironment()
    path = env.path
    s0, s1 = path.corner_s - 0.01, path.corner_s + 0.01
    steps = np.linspace(s0, s1, 2001)
    points = path.point_at(steps) - 0.006 * path.normal_at(steps)
    wrenches = np.array([env.wrench(p, env.desired_rotation(path.closest(p)[1]), np.zeros(5)) for p in points])
    jumps = np.abs(np.diff(wrenches, axis=0)).max(axis=0)
    # a Lipschitz bound: K times the step (and the orientation part stays small)
    assert jumps[0] < 331.0 * 2e-5 and jumps[1] < 331.0 * 2e-5
    assert np.all(jumps[2:] < 1e-3 * FULL_SCALE[2:])


def test_bad_parameters_rejected():
    with pytest.raises(ValueError):
        UrethraPath(a=(0.0, 0.1), b=(0.0, 0.1))
    with pytest.raises(ValueError):
        UrethraPath(corner_radius=1.0)
    with pytest.raises(ValueError):
        VirtualEnvironment(stiffness=(1.0, 2.0))
    with pytest.raises(ValueError):
        VirtualEnvironment(damping=(-1.0, 0, 0, 0, 0))


def test_rotation_error_is_log3_in_the_tool_frame():
    env = VirtualEnvironment()
    s = 0.01
    rd = env.desired_rotation(s)
    omega = np.array([0.2, -0.1, 0.05])
    rotation = rd @ pin.exp3(omega)
    x_e = env.pose_error(env.path.point_at(s), rotation)
    np.testing.assert_allclose(x_e[2:], omega, atol=1e-12)
