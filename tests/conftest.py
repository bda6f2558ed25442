"""Shared fixtures: the paper's device, loaded once, and random task poses inside its workspace."""

import os
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before NumPy: the toolkit's matrices are small
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from haptic_pin import Mechanism  # noqa: E402

# The default device's geometry, read from urdf/fivebar_haptic.urdf (used by closed-form checks).
BASE_HALF_SEPARATION = 0.02  # [m] motors at x = -0.02 and +0.02
L_PROXIMAL = 0.12  # [m]
L_DISTAL = 0.18  # [m]


@pytest.fixture(scope="session")
def mech():
    return Mechanism.default()


def random_task_poses(n, seed=0, margin=1.0):
    """n task poses [x, y, theta_x', theta_y', theta_z'] drawn over the paper's workspace."""
    rng = np.random.default_rng(seed)
    half = 0.05 * margin
    poses = np.column_stack(
        (
            rng.uniform(-half, half, n),
            0.16 + rng.uniform(-half, half, n),
            rng.uniform(-np.pi, np.pi, n) * margin,
            rng.uniform(-np.pi / 6, np.pi / 6, n) * margin,
            rng.uniform(-np.pi / 6, np.pi / 6, n) * margin,
        )
    )
    return poses


BACKENDS = ("kernel", "python")


@pytest.fixture(params=BACKENDS)
def backend(request):
    """Each backend in turn (for physics tests that build their own mechanism)."""
    return request.param


@pytest.fixture(scope="module", params=BACKENDS)
def mech_each_backend(request):
    """The paper's device on each backend in turn (a module's own ``mech`` can alias it)."""
    return Mechanism.default(backend=request.param)


@pytest.fixture(scope="module")
def paper():
    """The paper's device, one per test module (tests that change its closure's warm start)."""
    return Mechanism.default()


@pytest.fixture(scope="module")
def delta():
    """The delta of examples/delta (its sidecar delta.toml and delta.urdf), one per test module."""
    return Mechanism.from_urdf(None, loops=Path(__file__).resolve().parents[1] / "examples" / "delta" / "delta.toml")


@pytest.fixture(scope="module")
def random_states(mech):
    return make_random_states(mech)


def make_random_states(mech):
    """(q_ind, v_ind, a_ind) triples at random poses over the workspace, seeded."""
    rng = np.random.default_rng(1)
    states = []
    for pose in random_task_poses(12, seed=2):
        q_ind = mech.inverse_kinematics(pose)
        states.append((q_ind, rng.normal(0.0, 1.0, 5), rng.normal(0.0, 5.0, 5)))
    return states


def write_identified_model(folder, mech, mass_scale=1.0, gain=1.0, armature=1e-5, coulomb=0.01, viscous=1e-4):
    """An identified model of ``mech`` (``haptic identify``'s model.json) written to ``folder``:
    the links' inertias of ``mech.with_mass_scale(mass_scale)``, per independent joint the
    armature [kg m^2], Coulomb [N m] and viscous [N m s/rad] friction given, drive gains ``gain``
    [-], friction velocity 1 mrad/s. Returns the folder."""
    from haptic_pin.identification.model import IdentifiedModel
    from haptic_pin.identification.regressor import INERTIAL_NAMES

    model = mech.with_mass_scale(mass_scale).model
    names, theta = [], []
    for i in range(1, model.njoints):
        names += [f"{model.names[i]}.{p}" for p in INERTIAL_NAMES]
        theta += list(model.inertias[i].toDynamicParameters())
    for kind, value in (("armature", armature), ("coulomb", coulomb), ("viscous", viscous)):
        names += [f"{j}.{kind}" for j in mech.independent_joints]
        theta += [value] * mech.n_ind
    n = mech.n_ind
    IdentifiedModel(tuple(names), np.array(theta), tuple(mech.independent_joints), np.full(n, gain), np.zeros(n),
                    1e-3).write(folder)
    return folder
