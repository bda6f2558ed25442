"""Design checks of the default device over the paper's workspace (Sec. 2)."""

import itertools

import numpy as np
import pytest

# the paper's peak loads: 4.5 N along x and y; 150 mN m about x' and y'; 10 mN m about z'
from haptic_pin.design import PEAK_WRENCH  # (the full scale: haptic_pin.taskspace.FULL_SCALE)

COND_J_BOUND = 30.0  # cond(J) of the 5x5 task Jacobian (m/rad and rad/rad entries)
COND_FIVEBAR_BOUND = 1.5  # the planar five-bar's 2x2 block [m/rad], dimensionally uniform


def workspace_poses():
    """Grid over the 0.1 m x 0.1 m square with the corners of the orientation ranges."""
    xs = np.linspace(-0.05, 0.05, 5)
    ys = 0.16 + np.linspace(-0.05, 0.05, 5)
    rolls, tilts = (-np.pi, 0.0, np.pi), (-np.pi / 6, 0.0, np.pi / 6)
    return itertools.product(xs, ys, rolls, tilts, tilts)


@pytest.fixture(scope="module")
def sweep(mech):
    rows = []
    for pose in workspace_poses():
        q_ind = mech.inverse_kinematics(pose)  # raises if out of reach or only outside the limits
        _, _, _, J = mech.task_dynamics(q_ind, np.zeros(5))
        rows.append((pose, q_ind, J, mech.gravity(q_ind)))
    return rows


def test_workspace_reachable_within_joint_limits(mech, sweep):
    assert len(sweep) == 5 * 5 * 3 * 3 * 3
    for pose, q_ind, _, _ in sweep:
        assert mech.within_limits(q_ind)
        np.testing.assert_allclose(mech.task_coordinates(q_ind)[:2], pose[:2], atol=1e-10)


def test_task_jacobian_well_conditioned(sweep):
    cond = max(np.linalg.cond(J) for _, _, J, _ in sweep)
    cond_fivebar = max(np.linalg.cond(J[:2, :2]) for _, _, J, _ in sweep)
    assert cond < COND_J_BOUND
    assert cond_fivebar < COND_FIVEBAR_BOUND


def test_peak_loads_within_motor_peak_torque(mech, sweep):
    """Worst case over the workspace: |gravity| + |J^T| |F_peak| per joint <= peak joint torque."""
    peak = np.array([a.peak_joint_torque for a in mech.actuators])
    for _, _, J, gravity in sweep:
        assert np.all(np.abs(gravity) + np.abs(J.T) @ PEAK_WRENCH <= peak)


def test_planar_map_agrees_with_the_jacobian(mech):
    from haptic_pin.design import planar_map

    pm = planar_map(mech, nx=5, ny=5, margin=0.0)
    assert np.all(np.isfinite(pm.cond)) and np.all(pm.torque_use < 1.0)
    i, j = 1, 3
    q_ind = mech.inverse_kinematics([pm.x[j], pm.y[i], 0.0, 0.0, 0.0])
    J = mech.task_dynamics(q_ind, np.zeros(5))[3]
    assert pm.cond[i, j] == pytest.approx(np.linalg.cond(J))
    assert pm.cond_planar[i, j] == pytest.approx(np.linalg.cond(J[:2, :2]))


def test_singularity_map_signs(mech):
    from haptic_pin.design import singularity_map

    q1, q2, det_pas, det_task = singularity_map(mech, n=9)
    # inside the joint limits: one assembly mode, no serial singularity
    assert np.all(np.isfinite(det_pas)) and len(np.unique(np.sign(det_pas))) == 1
    assert len(np.unique(np.sign(det_task))) == 1
    # wider: the task Jacobian's determinant changes sign (a singular curve)
    _, _, _, wide = singularity_map(mech, n=21, q1_range=(0.8, 4.8), q2_range=(-1.6, 2.3))
    finite = wide[np.isfinite(wide)]
    assert finite.min() < 0 < finite.max()
