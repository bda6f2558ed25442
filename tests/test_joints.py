"""Joints whose configuration is not a vector (continuous, spherical, free-flyer), joint
replacements (robot.yaml / [joints]: SPHERICAL, UJOINT, FIXED), the hinge loop and the mobility
diagnosis.

References, each independent of the code under test: central finite differences on the manifold
(perturbations by ``pin.integrate``, differences by ``pin.difference``); FD o ID = identity;
Pinocchio's own proximal ``constraintDynamics`` (CONTACT_3D / CONTACT_6D; a hinge as two 3-D
contacts along its axis); MuJoCo (a twin built from the Pinocchio tree: ball, free, hinge and slide
joints; connect and weld equalities, a hinge as two connects); the same linkage described twice
(cut at a revolute joint by a hinge, or that joint kept and welded beside it by a frame loop);
``pin.rnea`` on every example-robot-data robot.

The mechanisms are written by tests/linkages.py (two branches whose loop frames coincide at q = 0).
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner
from linkages import Joint, linkage_urdf, write_toml, write_yaml

from haptic_pin import Mechanism
from haptic_pin.cli.main import main as cli
from haptic_pin.exceptions import HapticError, HapticWarning, MobilityError, ModelError
from haptic_pin.sidecar import load_spec

FD_STEP = 1e-6
FD_TOL = 1e-7  # relative to the largest entry
DRIFT_STEP, DRIFT_TOL = 1e-5, 1e-6
PIN_TOL = MUJOCO_TOL = 1e-8  # relative, the bound
TWIN_TOL = 1e-10  # the two descriptions of one linkage
KERNEL_TOL = 1e-10
HINGE_LEVER = 0.05  # [m] second point along a hinge's axis for the point-contact twins

END_A = pin.SE3(pin.rpy.rpyToMatrix(0.2, 0.1, 0.3), np.array([0.15, 0.05, 0.02]))


def assert_rel(x, y, tol, what=""):
    scale = max(float(np.abs(y).max()), 1e-300)
    np.testing.assert_allclose(x, y, rtol=0, atol=tol * scale, err_msg=what)


# ---------------------------------------------------------------------------- the mechanisms
def ball_hinge_branches():
    """A continuous crank (independent), a spherical joint (a replaced revolute), two revolute
    joints on the other branch; closed by a hinge (5 rows): 6 - 5 = 1 dof."""
    a = [
        Joint("crank", "continuous", axis=(0, 0, 1), mass=0.2),
        Joint("ball", "revolute", xyz=(0.03, 0, 0.01), axis=(0, 1, 0), mass=0.15),
    ]
    b = [
        Joint("r3", xyz=(0.05, 0.2, 0.0), rpy=(0.3, 0.1, 0), axis=(1, 0, 0), mass=0.12),
        Joint("r4", xyz=(0.0, 0.1, 0.1), rpy=(0.2, 0.4, 0.1), axis=(0, 0.6, 0.8), mass=0.1),
    ]
    return a, b


def build(folder: Path) -> dict[str, tuple]:
    """Every mechanism: name -> (urdf or None, sidecar)."""
    out = {}
    a, b = ball_hinge_branches()
    text, _ = linkage_urdf(a, b, end_a=END_A, seed=1)
    out["ball_hinge"] = (
        None,
        write_toml(folder, "ball_hinge", text, kind="hinge", independent=["crank"], replace={"ball": "SPHERICAL"}),
    )
    # RUSR: a universal joint (UJOINT_XY replacement) and a point loop: 1 + 2 + 1 - 3 = 1
    a = [
        Joint("crank", "continuous", axis=(0, 0, 1), mass=0.2),
        Joint("cardan", xyz=(0.03, 0, 0.01), axis=(1, 0, 0), mass=0.15),
    ]
    b = [Joint("rocker", xyz=(0.05, 0.2, 0.0), rpy=(0.3, 0.1, 0), axis=(0, 0, 1), mass=0.12)]
    text, _ = linkage_urdf(a, b, end_a=END_A, seed=2)
    out["cardan_point"] = (
        None,
        write_toml(folder, "cardan_point", text, kind="point", independent=["crank"], replace={"cardan": "UJOINT_ZX"}),
    )
    # a free-flying platform (nq 7, nv 6, passive) welded to a 2R leg: 2 + 6 - 6 = 2
    a = [
        Joint("hip", "continuous", axis=(0, 0, 1), mass=0.2),
        Joint("knee", xyz=(0.12, 0, 0.03), axis=(0, 1, 0), mass=0.15),
    ]
    b = [Joint("platform", "floating", xyz=(0.0, 0.0, 0.0), mass=0.3)]
    text, _ = linkage_urdf(a, b, end_a=END_A, seed=3)
    out["free_platform"] = (None, write_toml(folder, "free_platform", text, kind="frame", independent=["hip", "knee"]))
    # Gepetto's digit-like knee drive in robot.yaml: a motor crank, a rod on a spherical joint, a
    # passive knee and a universal joint at the rod's end, welded (6d): 1 + 3 + 1 + 2 - 6 = 1
    a = [
        Joint("motor", axis=(0, 0, 1), mass=0.2),
        Joint("spherical_free_rod", xyz=(0.03, 0, 0.01), axis=(0, 1, 0), mass=0.1),
    ]
    b = [
        Joint("knee", xyz=(0.0, 0.25, 0.0), rpy=(0.2, 0, 0.1), axis=(1, 0, 0), mass=0.3),
        Joint("foot_ujoint", xyz=(0.0, 0.05, 0.12), rpy=(0.1, 0.3, 0), axis=(0, 0, 1), mass=0.05),
    ]
    text, _ = linkage_urdf(a, b, end_a=END_A, seed=4)
    out["digit_knee"] = write_yaml(
        folder,
        "digit_knee",
        text,
        kind="6d",
        motors=["motor"],
        replace={"spherical_free_rod": "SPHERICAL", "foot_ujoint": "UJOINT_ZX"},
    )
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return build(tmp_path_factory.mktemp("joints"))


def load(files, name, backend="python"):
    urdf, sidecar = files[name]
    return Mechanism.from_urdf(urdf, loops=sidecar, backend=backend)


NAMES = ["ball_hinge", "cardan_point", "free_platform", "digit_knee"]


@pytest.fixture(scope="module", params=NAMES)
def mech(request, files):
    return load(files, request.param)


def random_states(mech, n=3, seed=5):
    rng = np.random.default_rng(seed)
    return [
        (mech.home + rng.uniform(-0.2, 0.2, mech.n_ind), rng.normal(0, 1, mech.n_ind), rng.normal(0, 5, mech.n_ind))
        for _ in range(n)
    ]


# ---------------------------------------------------------------------------- kinds and mobility
def test_joint_kinds_and_mobility(files):
    expected = {
        "ball_hinge": ({"crank": ("continuous", 2, 1), "ball": ("spherical", 4, 3)}, 1),
        "cardan_point": ({"cardan_Z": ("revolute", 1, 1), "cardan_X": ("revolute", 1, 1)}, 1),
        "free_platform": ({"platform": ("free-flyer", 7, 6), "hip": ("continuous", 2, 1)}, 2),
        "digit_knee": ({"spherical_free_rod": ("spherical", 4, 3), "foot_ujoint_Z": ("revolute", 1, 1)}, 1),
    }
    for name, (kinds, mobility) in expected.items():
        mech = load(files, name)
        table = {joint: (kind, nq, nv) for joint, kind, nq, nv in mech.joint_kinds}
        for joint, entry in kinds.items():
            assert table[joint] == entry, name
        assert mech.mobility == mobility == mech.n_ind
        assert mech.model.nq == sum(e[1] for e in table.values())
        assert mech.model.nv == sum(e[2] for e in table.values())


def test_too_few_independent_joints_names_the_free_motion(files, tmp_path):
    """RSSR (a spherical joint and a point loop: its rod spins freely about its axis): mobility 2,
    one motor; the error names the spin (the spherical joint alone) and the choices."""
    a = [Joint("crank", axis=(0, 0, 1), mass=0.2), Joint("ball", xyz=(0.1, 0, 0.02), axis=(0, 1, 0), mass=0.15)]
    b = [Joint("rocker", xyz=(0.05, 0.2, 0.0), rpy=(0.3, 0.1, 0), axis=(1, 0, 0), mass=0.12)]
    text, _ = linkage_urdf(a, b, end_a=END_A, seed=2)
    toml = write_toml(tmp_path, "rssr", text, kind="point", independent=["crank"], replace={"ball": "SPHERICAL"})
    with pytest.raises(MobilityError) as info:
        Mechanism.from_urdf(None, toml, backend="python")
    error = info.value
    assert error.mobility == 2 and error.declared == ("crank",)
    assert error.unconstrained == (("ball",),)
    assert "independent" in str(error) and "FIXED" in str(error) and "hinge" in str(error)


# ---------------------------------------------------------------------------- finite differences on the manifold
def test_loop_jacobians_on_the_manifold(mech):
    """dr/dq of every loop (hinge rows included) by central differences along pin.integrate, at
    random configurations that are not closed."""
    model, data = mech.model, mech.model.createData()
    rng = np.random.default_rng(4)
    for loop in mech.chain.loops:
        for _ in range(3):
            q = pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))
            r, jac = np.empty(loop.size), np.empty((loop.size, model.nv))
            pin.computeJointJacobians(model, data, q)
            loop.residual_jacobian(model, data, r, jac)
            fd = np.empty_like(jac)
            for i in range(model.nv):
                out = []
                for sign in (1, -1):
                    pin.computeJointJacobians(
                        model, data, pin.integrate(model, q, sign * FD_STEP * np.eye(model.nv)[i])
                    )
                    rk = np.empty(loop.size)
                    loop.residual_jacobian(model, data, rk, np.empty_like(jac))
                    out.append(rk)
                fd[:, i] = (out[0] - out[1]) / (2 * FD_STEP)
            assert_rel(jac, fd, FD_TOL, f"{loop.spec.kind} loop Jacobian")


def test_velocity_map_and_drift_on_the_manifold(mech):
    """S = d q / d q_ind (pin.difference of the closures at q_ind +- h e_i), J_c S = 0, and
    Sdot v_ind = d/dt (S v_ind) along q_ind + t v_ind (v is a tangent coordinate vector: local
    angular velocity for a spherical joint, local twist for the free-flyer)."""
    model = mech.model
    for q_ind, v_ind, _ in random_states(mech):
        st = mech.state(q_ind, v_ind)
        fd = np.column_stack(
            [
                pin.difference(
                    model, mech.full_configuration(q_ind - FD_STEP * e), mech.full_configuration(q_ind + FD_STEP * e)
                )
                / (2 * FD_STEP)
                for e in np.eye(mech.n_ind)
            ]
        )
        assert_rel(st.S, fd, FD_TOL, "S")
        assert np.abs(mech.chain.constraint_jacobian(st.q) @ st.S).max() < 1e-12 * max(1.0, np.abs(st.S).max())
        plus = mech.state(q_ind + DRIFT_STEP * v_ind, v_ind).S @ v_ind
        minus = mech.state(q_ind - DRIFT_STEP * v_ind, v_ind).S @ v_ind
        assert_rel(st.drift, (plus - minus) / (2 * DRIFT_STEP), DRIFT_TOL, "Sdot v")
        # (unit quaternions and unit (cos, sin): a free-flyer's last 4 coordinates)
        q_norms = [
            np.linalg.norm(st.q[j.idx_q + j.nq - min(j.nq, 4) : j.idx_q + j.nq])
            for j in model.joints[1:]
            if j.nq != j.nv
        ]
        np.testing.assert_allclose(q_norms, 1.0, atol=1e-14)


def test_forward_dynamics_inverts_inverse_dynamics(mech):
    for q_ind, v_ind, a_ind in random_states(mech):
        tau = mech.inverse_dynamics(q_ind, v_ind, a_ind)
        assert_rel(mech.forward_dynamics(q_ind, v_ind, tau), a_ind, 1e-9, "FD(ID)")


# ---------------------------------------------------------------------------- Pinocchio's constrained dynamics
def pinocchio_constraints(mech):
    """The loops as Pinocchio's legacy RigidConstraintModels: a point loop CONTACT_3D, a frame loop
    CONTACT_6D, a hinge two CONTACT_3D (its origin and a point HINGE_LEVER along its axis)."""
    models = pin.StdVec_RigidConstraintModel()
    for loop in mech.chain.loops:
        j1, m1, j2, m2 = loop.sides
        if loop.spec.kind == "hinge":
            offset = pin.SE3(np.eye(3), HINGE_LEVER * loop.basis[2])
            pairs = [(m1, m2), (m1 * offset, m2 * offset)]
        else:
            pairs = [(m1, m2)]
        kind = pin.ContactType.CONTACT_6D if loop.spec.kind == "frame" else pin.ContactType.CONTACT_3D
        for p1, p2 in pairs:
            models.append(
                pin.RigidConstraintModel(kind, mech.model, int(j1), p1, int(j2), p2, pin.ReferenceFrame.LOCAL)
            )
    datas = pin.StdVec_RigidConstraintData()
    for cm in models:
        datas.append(cm.createData())
    return models, datas


def check_against_pinocchio(mech, states):
    model, data = mech.model, mech.model.createData()
    models, datas = pinocchio_constraints(mech)
    pin.initConstraintDynamics(model, data, models, datas)
    settings = pin.ProximalSettings(1e-14, 1e-10, 50)  # mu > 0: a hinge's 6 contact rows have rank 5
    for q_ind, v_ind, a_ind in states:
        tau = mech.inverse_dynamics(q_ind, v_ind, a_ind)
        st = mech.state(q_ind, v_ind)
        tau_full = np.zeros(model.nv)
        tau_full[mech.chain.idx_ind] = tau
        a_full = pin.constraintDynamics(model, data, st.q, st.v, tau_full, models, datas, settings)
        assert_rel(a_full, st.S @ a_ind + st.drift, PIN_TOL, "constraintDynamics")


def test_agrees_with_pinocchio_constraint_dynamics(mech):
    check_against_pinocchio(mech, random_states(mech))


# ---------------------------------------------------------------------------- MuJoCo
def mujoco_twin(mech):
    """The Pinocchio tree as MJCF (one body per joint, placed by its joint placement; hinge,
    slide, ball and free joints; the inertias and armature copied; massless bodies 1e-14 kg) and
    the loops as equalities between sites at the loop frames: connect (point), weld (frame), two
    connects along the axis (hinge). Returns (MjModel, site name pairs, their loops)."""
    model = mech.model
    children = {i: [] for i in range(model.njoints)}
    for i in range(1, model.njoints):
        children[model.parents[i]].append(i)
    sites = {i: [] for i in range(model.njoints)}
    pairs = []
    for k, loop in enumerate(mech.chain.loops):
        j1, m1, j2, m2 = loop.sides
        points = [np.zeros(3), HINGE_LEVER * loop.basis[2]] if loop.spec.kind == "hinge" else [np.zeros(3)]
        for p, point in enumerate(points):
            names = []
            for side, (joint, placement) in enumerate(((j1, m1), (j2, m2))):
                name = f"loop{k}_{p}_{side}"
                sites[int(joint)].append((name, placement * pin.SE3(np.eye(3), point)))
                names.append(name)
            pairs.append((names, "weld" if loop.spec.kind == "frame" else "connect"))

    def numbers(x):
        return " ".join(repr(float(v)) for v in x)

    def quat(rotation):
        q = pin.Quaternion(rotation)
        return numbers([q.w, q.x, q.y, q.z])

    def site_xml(i):
        return "".join(
            f'<site name="{name}" pos="{numbers(m.translation)}" quat="{quat(m.rotation)}"/>' for name, m in sites[i]
        )

    def body(i):
        placement, inertia, joint = model.jointPlacements[i], model.inertias[i], model.joints[i]
        kind = joint.shortname()
        mass = max(float(inertia.mass), 1e-14)
        tensor = inertia.inertia if inertia.mass > 1e-12 else 1e-14 * np.eye(3)
        full = [tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]]
        armature = float(model.armature[joint.idx_v])
        axis = {"X": (1, 0, 0), "Y": (0, 1, 0), "Z": (0, 0, 1)}
        if kind.startswith("JointModelR"):  # revolute and continuous, any axis
            jaxis = joint.extract().axis if "Unaligned" in kind else axis[kind[-1]]
            jxml = f'<joint name="{model.names[i]}" type="hinge" axis="{numbers(jaxis)}" armature="{armature!r}"/>'
        elif kind in ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"):
            jaxis = joint.extract().axis if "Unaligned" in kind else axis[kind[-1]]
            jxml = f'<joint name="{model.names[i]}" type="slide" axis="{numbers(jaxis)}" armature="{armature!r}"/>'
        elif kind == "JointModelSpherical":
            jxml = f'<joint name="{model.names[i]}" type="ball" armature="{armature!r}"/>'
        elif kind == "JointModelFreeFlyer":
            jxml = f'<freejoint name="{model.names[i]}"/>'
        else:
            raise NotImplementedError(kind)
        inner = "".join(body(c) for c in children[i])
        return (
            f'<body name="b{i}" pos="{numbers(placement.translation)}" quat="{quat(placement.rotation)}">{jxml}'
            f'<inertial pos="{numbers(inertia.lever)}" mass="{mass!r}" fullinertia="{numbers(full)}"/>'
            f"{site_xml(i)}{inner}</body>"
        )

    equalities = "".join(f'<{kind} site1="{a}" site2="{b}"/>' for (a, b), kind in pairs)
    xml = (
        f'<mujoco><option gravity="{numbers(model.gravity.linear)}" jacobian="dense"/>'
        f"<worldbody>{site_xml(0)}{''.join(body(c) for c in children[0])}</worldbody>"
        f"<equality>{equalities}</equality></mujoco>"
    )
    return mujoco.MjModel.from_xml_string(xml), pairs


def to_mujoco(mech, m, q, v):
    """(qpos, qvel) of MuJoCo for Pinocchio's (q, v): a continuous angle from (cos, sin), a
    quaternion (x, y, z, w) -> (w, x, y, z), a free joint's local linear velocity in world."""
    model = mech.model
    qpos, qvel = np.zeros(m.nq), np.zeros(m.nv)
    for i in range(1, model.njoints):
        joint, mj = model.joints[i], m.joint(model.names[i])
        iq, iv, qa, va, kind = joint.idx_q, joint.idx_v, mj.qposadr[0], mj.dofadr[0], joint.shortname()
        if kind == "JointModelSpherical":
            x, y, z, w = q[iq : iq + 4]
            qpos[qa : qa + 4], qvel[va : va + 3] = (w, x, y, z), v[iv : iv + 3]
        elif kind == "JointModelFreeFlyer":
            x, y, z, w = q[iq + 3 : iq + 7]
            qpos[qa : qa + 3], qpos[qa + 3 : qa + 7] = q[iq : iq + 3], (w, x, y, z)
            rotation = pin.Quaternion(w, x, y, z).toRotationMatrix()
            qvel[va : va + 3], qvel[va + 3 : va + 6] = rotation @ v[iv : iv + 3], v[iv + 3 : iv + 6]
        elif joint.nq == 2:
            qpos[qa], qvel[va] = np.arctan2(q[iq + 1], q[iq]), v[iv]
        else:
            qpos[qa], qvel[va] = q[iq], v[iv]
    return qpos, qvel


def mujoco_closed_inverse_dynamics(mech, m, pairs, q, v, a_ind):
    """Closed-chain inverse dynamics from MuJoCo's quantities only (as tests/test_loops.py): the
    equality rows G from MuJoCo's site Jacobians (and Gdot v from mj_jacDot), the passive
    accelerations solving G a = -Gdot v, MuJoCo's tree inverse dynamics, tau_ind by least squares
    on f = B tau_ind + G^T lambda. Returns (tau_ind, the equality residuals)."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = to_mujoco(mech, m, q, v)
    mujoco.mj_forward(m, d)
    equality = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    efc_pos = d.efc_pos[equality].copy()
    rows, rows_dot_v = [], []
    for names, kind in pairs:
        jac = []
        for name in names:
            site = m.site(name).id
            jp, jr, jpd, jrd = (np.zeros((3, m.nv)) for _ in range(4))
            mujoco.mj_jacSite(m, d, jp, jr, site)
            mujoco.mj_jacDot(m, d, jpd, jrd, d.site_xpos[site], m.site_bodyid[site])
            jac.append((jp, jr, jpd, jrd))
        n = 2 if kind == "weld" else 1
        rows.append(np.vstack([jac[1][i] - jac[0][i] for i in range(n)]))
        rows_dot_v.append(np.concatenate([(jac[1][2 + i] - jac[0][2 + i]) @ d.qvel for i in range(n)]))
    G, G_dot_v = np.vstack(rows), np.concatenate(rows_dot_v)
    ind = np.array([m.joint(name).dofadr[0] for name in mech.independent_joints])
    pas = np.setdiff1d(np.arange(m.nv), ind)
    a = np.zeros(m.nv)
    a[ind] = a_ind
    a[pas] = np.linalg.lstsq(G[:, pas], -G_dot_v - G[:, ind] @ a_ind, rcond=None)[0]
    d.qacc[:] = a
    flags = m.opt.disableflags
    m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    mujoco.mj_inverse(m, d)
    m.opt.disableflags = flags
    B = np.zeros((m.nv, len(ind)))
    B[ind, np.arange(len(ind))] = 1.0
    solution = np.linalg.lstsq(np.hstack((B, G.T)), d.qfrc_inverse, rcond=None)[0]
    return solution[: len(ind)], efc_pos


def check_against_mujoco(mech, states):
    m, pairs = mujoco_twin(mech)
    for q_ind, v_ind, a_ind in states:
        st = mech.state(q_ind, v_ind)
        tau, efc_pos = mujoco_closed_inverse_dynamics(mech, m, pairs, st.q, st.v, a_ind)
        assert np.abs(efc_pos).max() < 1e-11
        assert_rel(mech.inverse_dynamics(q_ind, v_ind, a_ind), tau, MUJOCO_TOL, "inverse dynamics vs MuJoCo")


def test_inverse_dynamics_agrees_with_mujoco(mech):
    check_against_mujoco(mech, random_states(mech))


# ---------------------------------------------------------------------------- kernel == Python
def check_kernel(kernel, python, states):
    for q_ind, v_ind, a_ind in states:
        sk, sp = kernel.state(q_ind, v_ind), python.state(q_ind, v_ind)
        for name in ("q", "v", "S", "drift", "jacobian", "jacobian_dot_v"):
            assert_rel(getattr(sk, name), getattr(sp, name), KERNEL_TOL, name)
        tau = python.inverse_dynamics(q_ind, v_ind, a_ind)
        assert_rel(kernel.inverse_dynamics(q_ind, v_ind, a_ind), tau, KERNEL_TOL, "inverse dynamics")
        assert_rel(kernel.forward_dynamics(q_ind, v_ind, tau), python.forward_dynamics(q_ind, v_ind, tau), KERNEL_TOL)
    q_ind = np.array([s[0] for s in states])
    v_ind = np.array([s[1] for s in states])
    stacked_k, stacked_p = kernel.chain.states(q_ind, v_ind), python.chain.states(q_ind, v_ind)
    for name in ("q", "v", "S", "drift"):
        assert_rel(getattr(stacked_k, name), getattr(stacked_p, name), KERNEL_TOL, f"stacked {name}")
    guessed = kernel.chain.states(q_ind, v_ind, q_guess=stacked_p.q)
    assert_rel(guessed.drift, stacked_p.drift, KERNEL_TOL, "stacked from a guess")


@pytest.mark.parametrize("name", NAMES)
def test_kernel_equals_the_reference(files, name):
    python = load(files, name)
    check_kernel(load(files, name, "kernel"), python, random_states(python, n=4))


# ---------------------------------------------------------------------------- continuous independent joints
@pytest.mark.parametrize("backend", ["python", "kernel"])
def test_continuous_angle_is_unwrapped(files, backend):
    """A continuous crank driven through several turns: the pose repeats every 2 pi, the angle
    the mechanism keeps (its warm start, inverse kinematics' answer) does not wrap."""
    mech = load(files, "ball_hinge", backend)
    angles = np.linspace(0.0, 4.5 * np.pi, 200)  # small steps: the crank turns fully (a crank-rocker)
    q_first = None
    for angle in angles:
        q = mech.full_configuration([angle])
        if q_first is None:
            q_first = q
    np.testing.assert_allclose(mech.chain.independent_coordinates(q), [angles[-1]], atol=1e-12)
    q_turn = mech.full_configuration([4 * np.pi])
    np.testing.assert_allclose(pin.difference(mech.model, q_first, q_turn), 0.0, atol=1e-10)


# ---------------------------------------------------------------------------- the same linkage twice
def hinge_twins(folder: Path) -> tuple[Path, Path]:
    """One linkage, two descriptions: (1) cut exactly at the revolute joint 'cut' by a hinge loop
    between branch A's end and branch B's last link; (2) 'cut' kept in branch A, its link C welded
    by a frame loop to branch B's last link. C's inertia (in C's frame = the weld frame) is added
    to branch B's last link in (1)."""
    a, b = ball_hinge_branches()
    link_c = pin.Inertia(0.08, np.array([0.01, 0.02, -0.01]), np.diag([3e-5, 2e-5, 2.5e-5]))
    kept = a + [Joint("cut", axis=(0, 0, 1), placement=END_A, inertia=link_c)]
    text_frame, _ = linkage_urdf(kept, b, end_a=pin.SE3.Identity(), seed=1)
    model = pin.buildModelFromXML(text_frame)
    end_b = model.frames[model.getFrameId("end_b")].placement  # (in branch B's last link)
    text_hinge, _ = linkage_urdf(a, b, end_a=END_A, seed=1, extra_inertia_b=end_b.act(link_c))
    hinge = write_toml(
        folder, "twin_hinge", text_hinge, kind="hinge", independent=["crank"], replace={"ball": "SPHERICAL"}
    )
    frame = write_toml(
        folder, "twin_frame", text_frame, kind="frame", independent=["crank"], replace={"ball": "SPHERICAL"}
    )
    return hinge, frame


@pytest.mark.parametrize("backend", ["python", "kernel"])
def test_hinge_cut_equals_frame_cut_beside_the_joint(tmp_path, backend):
    hinge_toml, frame_toml = hinge_twins(tmp_path)
    hinge = Mechanism.from_urdf(None, hinge_toml, backend=backend)
    frame = Mechanism.from_urdf(None, frame_toml, backend=backend)
    assert hinge.mobility == frame.mobility == 1
    assert hinge.chain.n_constraints == 5 and frame.chain.n_constraints == 6
    rng = np.random.default_rng(3)
    for _ in range(4):
        q_ind, v_ind, a_ind = rng.uniform(-1, 1, 1), rng.normal(0, 1, 1), rng.normal(0, 5, 1)
        for f in ("inverse_dynamics", "forward_dynamics"):
            third = a_ind if f == "inverse_dynamics" else hinge.inverse_dynamics(q_ind, v_ind, a_ind)
            assert_rel(getattr(hinge, f)(q_ind, v_ind, third), getattr(frame, f)(q_ind, v_ind, third), TWIN_TOL, f)
        assert_rel(hinge.mass_matrix(q_ind), frame.mass_matrix(q_ind), TWIN_TOL, "M_ind")
        s_hinge, s_frame = hinge.state(q_ind, v_ind).S, frame.state(q_ind, v_ind).S
        rows = [
            frame.chain.joint_of_dof.index(name) + k for name, k in zip(hinge.chain.joint_of_dof, [0, 0, 1, 2, 0, 0])
        ]
        assert_rel(s_hinge, s_frame[rows], TWIN_TOL, "S (the joints both descriptions have)")


# ---------------------------------------------------------------------------- Gepetto's conventions
def fivebar_halves(folder: Path, fixed: bool) -> tuple[Path, Path]:
    """Gepetto's 5bar_linkage structure: a planar five-bar whose distal links end in revolute
    half-joints on one axis, their end links welded (6d). Optionally one half-joint FIXED."""
    a = [Joint("mot1", xyz=(-0.05, 0, 0)), Joint("free1", xyz=(0.0, 0.12, 0)), Joint("half_a", xyz=(0.08, 0.12, 0))]
    b = [Joint("mot2", xyz=(0.05, 0, 0)), Joint("free2", xyz=(0.0, 0.12, 0)), Joint("half_b", mass=0.02)]
    text, _ = linkage_urdf(a, b, seed=6, meet_last_joints=True)
    return write_yaml(
        folder, "fivebar_halves", text, kind="6d", motors=["mot1", "mot2"], replace={"half_b": "FIXED"} if fixed else {}
    )


def test_fivebar_halves_needs_one_half_fixed(tmp_path):
    urdf, yaml = fivebar_halves(tmp_path / "free", fixed=False)
    with pytest.raises(MobilityError) as info:
        Mechanism.from_urdf(urdf, yaml, backend="python")
    assert info.value.mobility == 3
    assert len(info.value.unconstrained) == 1 and {"half_a", "half_b"} <= set(info.value.unconstrained[0])
    urdf, yaml = fivebar_halves(tmp_path / "fixed", fixed=True)
    for backend in ("python", "kernel"):
        mech = Mechanism.from_urdf(urdf, yaml, backend=backend)
        assert mech.mobility == 2 and mech.independent_joints == ("mot1", "mot2")
        assert "half_b" not in mech.model.names


def test_robot_yaml_replacements_are_read(files):
    spec = load_spec(files["digit_knee"][1])
    assert spec.joint_replacements == (("spherical_free_rod", "SPHERICAL"), ("foot_ujoint", "UJOINT_ZX"))
    mech = load(files, "digit_knee")
    names = list(mech.model.names)
    assert "foot_ujoint" not in names and names.index("foot_ujoint_Z") + 1 == names.index("foot_ujoint_X")
    # the body rides on the universal joint's second axis, its frames too
    assert mech.model.frames[mech.model.getFrameId("end_b")].parentJoint == mech.model.getJointId("foot_ujoint_X")


@pytest.mark.parametrize(
    "names, types, error",
    [
        (["knee"], ["BALL"], "not a replacement"),
        (["knee", "motor"], ["FIXED"], "one type per joint_name"),
        (["knee", "knee"], ["FIXED", "FIXED"], "twice"),
        (["motor"], ["SPHERICAL"], "one degree of freedom"),
    ],
)
def test_bad_replacements(files, tmp_path, names, types, error):
    urdf, _ = files["digit_knee"]
    yaml = tmp_path / "robot.yaml"
    yaml.write_text(
        "closed_loop: [['end_a', 'end_b']]\ntype: ['6d']\nname_mot: ['motor']\n"
        f"joint_name: {names}\njoint_type: {types}\n"
    )
    with pytest.raises(ModelError, match=error):
        Mechanism.from_urdf(urdf, yaml, backend="python")


def test_unknown_replaced_joint_warns(files, tmp_path):
    urdf, _ = files["digit_knee"]
    yaml = tmp_path / "robot.yaml"
    yaml.write_text(
        "closed_loop: [['end_a', 'end_b']]\ntype: ['6d']\nname_mot: ['motor']\n"
        "joint_name: ['spherical_free_rod', 'foot_ujoint', 'no_such_joint']\n"
        "joint_type: ['SPHERICAL', 'UJOINT_ZX', 'FIXED']\n"
    )
    with pytest.warns(HapticWarning, match="no_such_joint"):
        Mechanism.from_urdf(urdf, yaml, backend="python")


def test_cli_model_reports_kinds(files):
    urdf, sidecar = files["ball_hinge"]
    result = CliRunner().invoke(cli, ["model", "--loops", str(sidecar), "--json"])
    assert result.exit_code == 1 and "mobility 1" in result.stderr  # (no [task]: the paper's five rows)
    joints = {j["name"]: j for j in json.loads(result.stdout)["joints"]}
    assert (joints["ball"]["kind"], joints["ball"]["nq"], joints["ball"]["nv"]) == ("spherical", 4, 3)
    assert (joints["crank"]["kind"], joints["crank"]["nq"], joints["crank"]["nv"]) == ("continuous", 2, 1)
    text = CliRunner().invoke(cli, ["model", "--loops", str(sidecar)]).stdout
    assert "spherical" in text and "nq 8, velocity nv 6" in text


# ---------------------------------------------------------------------------- example-robot-data
def example_robot_urdfs() -> list[Path]:
    """Every URDF example-robot-data installs (found through the distribution's files)."""
    dist = importlib.metadata.distribution("example-robot-data")
    return sorted(Path(dist.locate_file(f)) for f in dist.files or () if str(f).endswith(".urdf"))


@pytest.mark.slow
def test_every_example_robot_loads_and_its_inverse_dynamics_is_rnea():
    """Each robot as a tree (every joint independent, kernel backend) or refused with one line;
    S^T rnea through the closure == pin.rnea on the same model at random configurations."""
    urdfs = example_robot_urdfs()
    assert len(urdfs) > 40
    rng = np.random.default_rng(0)
    loaded = refused = 0
    reasons = (  # what the refusals name (none is a joint kind)
        "is not a rigid body's",  # an inertia that breaks the triangle inequality (check_urdf_physics)
        "no moving joint",  # a floating base alone
        "cannot parse URDF",  # urdfdom: no robot name
        "cannot move along task row",  # five joints but not the paper's task
    )
    for urdf in urdfs:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", HapticWarning)
                mech = Mechanism.from_urdf(urdf)
        except HapticError as exc:
            assert "\n" not in str(exc) and any(reason in str(exc) for reason in reasons), (urdf, str(exc))
            refused += 1
            continue
        loaded += 1
        model, data = mech.model, mech.model.createData()
        lower, upper = mech.lower_limits, mech.upper_limits
        for _ in range(2):
            q_ind = rng.uniform(np.where(np.isfinite(lower), lower, -np.pi), np.where(np.isfinite(upper), upper, np.pi))
            v_ind, a_ind = rng.normal(0, 1, mech.n_ind), rng.normal(0, 1, mech.n_ind)
            tau = mech.inverse_dynamics(q_ind, v_ind, a_ind)
            q = mech.full_configuration(q_ind)
            v, a = np.zeros(model.nv), np.zeros(model.nv)
            v[mech.chain.idx_ind], a[mech.chain.idx_ind] = v_ind, a_ind
            expected = pin.rnea(model, data, q, v, a)[mech.chain.idx_ind]
            assert_rel(tau, expected, 1e-12, str(urdf))
    assert loaded >= 40 and loaded + refused == len(urdfs)


# ---------------------------------------------------------------------------- the collection's own models
COLLECTION = os.environ.get("HAPTIC_PIN_PARALLEL_ROBOTS")
"""A checkout of Gepetto's example-parallel-robots ``robots/`` folder (not shipped: set this to run)."""


@pytest.mark.slow
@pytest.mark.skipif(not COLLECTION, reason="HAPTIC_PIN_PARALLEL_ROBOTS (Gepetto's robots/ folder) not set")
@pytest.mark.parametrize("name", ["battobot_6d", "digit_like_2legs"])
def test_collection_models_with_replacements(name):
    robots = Path(COLLECTION)
    python = Mechanism.from_urdf(robots / name / "robot.urdf", robots / name / "robot.yaml", backend="python")
    assert python.mobility == len(python.independent_joints) == 12
    states = random_states(python, n=2)
    for q_ind, v_ind, a_ind in states:
        tau = python.inverse_dynamics(q_ind, v_ind, a_ind)
        assert_rel(python.forward_dynamics(q_ind, v_ind, tau), a_ind, 1e-9, "FD(ID)")
    check_against_pinocchio(python, states)
    check_against_mujoco(python, states)
    kernel = Mechanism.from_urdf(robots / name / "robot.urdf", robots / name / "robot.yaml")
    check_kernel(kernel, python, states)


@pytest.mark.skipif(not COLLECTION, reason="HAPTIC_PIN_PARALLEL_ROBOTS (Gepetto's robots/ folder) not set")
def test_collection_fivebar_with_one_half_joint_fixed(tmp_path):
    robots = Path(COLLECTION)
    with pytest.raises(MobilityError) as info:
        Mechanism.from_urdf(robots / "5bar_linkage" / "robot.urdf", robots / "5bar_linkage" / "robot.yaml")
    assert {"closedloop1_A", "closedloop1_B"} <= set(info.value.unconstrained[0])
    yaml = tmp_path / "robot.yaml"
    yaml.write_text(
        (robots / "5bar_linkage" / "robot.yaml").read_text() + "joint_name: ['closedloop1_B']\njoint_type: ['FIXED']\n"
    )
    mech = Mechanism.from_urdf(robots / "5bar_linkage" / "robot.urdf", yaml)
    assert mech.mobility == 2 and mech.independent_joints == ("mot1", "mot2")
