"""Loop kinds (point and frame), several loops, the redundant rows and the mobility, Gepetto's
robot.yaml convention: closure, J_c, S and Sdot v by finite differences; inverse dynamics against
MuJoCo (connect and weld equalities); FD o ID = identity; kernel == Python; bad input.

The mechanisms (tests/data): a planar five-bar closed by a 6-D frame loop and the same five-bar
with a dyad closed by a 3-D point loop on one of its links (two loops sharing a body), both in
Gepetto's robot.yaml convention; a spatial loop of seven revolute joints welded to the base by a
frame loop in the TOML sidecar (6 rows, none redundant); and the paper's device (a point loop).
"""

import dataclasses
import json
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from haptic_pin import Mechanism
from haptic_pin.cli.main import main as cli
from haptic_pin.exceptions import LoopError, MobilityError, ModelError
from haptic_pin.loop_constraints import ROW_TOLERANCE
from haptic_pin.sidecar import load_spec

DATA = Path(__file__).resolve().parent / "data"
ROOT = Path(__file__).resolve().parent.parent
MECHANISMS = {
    "fivebar_frame": (DATA / "fivebar_frame.urdf", DATA / "fivebar_frame.yaml"),
    "two_loops": (DATA / "two_loops.urdf", DATA / "two_loops.yaml"),
    "spatial_7r": (None, DATA / "spatial_7r.toml"),
    "device": (None, ROOT / "urdf" / "fivebar_haptic.toml"),
    "delta": (None, ROOT / "examples" / "delta" / "delta.toml"),  # three point loops, prismatic joints
}
FD_STEP = 1e-6  # central differences: truncation ~ h^2, rounding ~ 1e-16 / h
FD_TOL = 1e-7  # relative to the largest entry
MUJOCO_TOL = 1e-8  # relative, the bound
KERNEL_TOL = 1e-10  # kernel vs Python, relative


def load(name, backend="python"):
    urdf, loops = MECHANISMS[name]
    return Mechanism.from_urdf(urdf, loops=loops, backend=backend)


@pytest.fixture(scope="module", params=list(MECHANISMS))
def mech(request):
    return load(request.param)


def random_states(mech, n=4, seed=5):
    rng = np.random.default_rng(seed)
    return [
        (mech.home + rng.uniform(-0.2, 0.2, mech.n_ind), rng.normal(0, 1, mech.n_ind), rng.normal(0, 5, mech.n_ind))
        for _ in range(n)
    ]


def assert_rel(x, y, tol, what=""):
    scale = max(float(np.abs(y).max()), 1e-300)
    np.testing.assert_allclose(x, y, rtol=0, atol=tol * scale, err_msg=what)


# ---------------------------------------------------------------------------- rows and mobility
def grubler_planar(n_moving_bodies, n_revolute):
    """Grübler's count of a planar linkage of revolute joints: 3 (bodies) - 2 (joints)."""
    return 3 * n_moving_bodies - 2 * n_revolute


@pytest.mark.parametrize(
    "name, mobility",
    [
        # five bodies (two proximal, two distal, the loop joint's link), five joints + the 6-D weld
        # of two bodies (a planar weld removes 3): Grübler counts the weld as 3 constraints
        ("fivebar_frame", grubler_planar(5, 5) - 3),
        # plus the dyad: two bodies, two joints, and the point loop (a planar revolute: 2)
        ("two_loops", grubler_planar(7, 7) - 3 - 2),
        # a spatial 7R loop: 7 joints minus the 6 constraints of the weld
        ("spatial_7r", 7 - 6),
        # the paper's device: the five-bar (2 dof) and the three wrist joints
        ("device", 2 + 3),
    ],
)
def test_mobility_is_the_kinematic_count(name, mobility):
    mech = load(name)
    assert mech.mobility == mobility == mech.n_ind
    assert mech.chain.n_constraints == mech.model.nv - mobility
    assert mech.chain.n_rows == sum(3 if kind == "point" else 6 for kind in mech.loop_kinds)


def test_dropped_rows_constrain_nothing(mech):
    """The rows dropped carry a zero Jacobian at random (unclosed) configurations and a zero
    residual at closed ones; the rows kept have full rank at the closed states."""
    chain = mech.chain
    dropped = np.eye(chain.n_rows) - chain.rows @ chain.rows.T
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, mech.model.nq)
        chain.residual(q)
        scale = np.abs(chain._full_jacobian).max()
        assert np.abs(dropped @ chain._full_jacobian).max() <= 10 * ROW_TOLERANCE * scale
    for q_ind, _, _ in random_states(mech):
        q = mech.full_configuration(q_ind)
        assert chain.dropped_residual(q) < 1e-12
        assert np.linalg.matrix_rank(chain.constraint_jacobian(q)) == chain.n_constraints


# ---------------------------------------------------------------------------- closure, J_c, S, Sdot v
def test_loop_frames_coincide(mech):
    """At a closed configuration the frames of each loop coincide (origins for a point loop, the
    whole placement for a frame loop), computed from Pinocchio's placements, not the residual."""
    data = mech.model.createData()
    for q_ind, _, _ in random_states(mech):
        q = mech.full_configuration(q_ind)
        pin.forwardKinematics(mech.model, data, q)
        for loop in mech.chain.loops:
            j1, m1, j2, m2 = loop.sides
            oMa, oMb = data.oMi[j1] * m1, data.oMi[j2] * m2
            np.testing.assert_allclose(oMa.translation, oMb.translation, atol=1e-12)
            if loop.size == 6:
                np.testing.assert_allclose(oMa.rotation.T @ oMb.rotation, np.eye(3), atol=1e-12)


def test_loop_jacobians_are_the_residuals_derivatives(mech):
    """dr/dq of every loop (all rows, point and frame) by central differences, at random
    configurations that are NOT closed (the frame loop's Jacobian is exact everywhere)."""
    model, data = mech.model, mech.model.createData()
    rng = np.random.default_rng(4)
    for loop in mech.chain.loops:
        for _ in range(3):
            q = rng.uniform(-np.pi, np.pi, model.nq)
            r, jac = np.empty(loop.size), np.empty((loop.size, model.nv))
            pin.computeJointJacobians(model, data, q)
            loop.residual_jacobian(model, data, r, jac)
            fd = np.empty_like(jac)
            for i in range(model.nv):
                e = FD_STEP * np.eye(model.nv)[i]
                rp, rm = np.empty(loop.size), np.empty(loop.size)
                for sign, out in ((1, rp), (-1, rm)):
                    pin.computeJointJacobians(model, data, pin.integrate(model, q, sign * e))
                    loop.residual_jacobian(model, data, out, np.empty_like(jac))
                fd[:, i] = (rp - rm) / (2 * FD_STEP)
            assert_rel(jac, fd, FD_TOL, f"{loop.spec.kind} loop Jacobian")


def test_velocity_map_and_drift_by_finite_differences(mech):
    """S = dq/dq_ind (closing the loops at q_ind +- h e_i) and Sdot v_ind = d/dt (S v_ind) along
    q_ind(t) = q_ind + t v_ind; and J_c S = 0."""
    for q_ind, v_ind, _ in random_states(mech, n=3):
        st = mech.state(q_ind, v_ind)
        fd = np.column_stack(
            [
                (mech.full_configuration(q_ind + FD_STEP * e) - mech.full_configuration(q_ind - FD_STEP * e))
                / (2 * FD_STEP)
                for e in np.eye(mech.n_ind)
            ]
        )
        assert_rel(st.S, fd, FD_TOL, "S")
        assert np.abs(mech.chain.constraint_jacobian(st.q) @ st.S).max() < 1e-12 * max(1.0, np.abs(st.S).max())
        h = 1e-5
        plus = mech.state(q_ind + h * v_ind, v_ind).S @ v_ind
        minus = mech.state(q_ind - h * v_ind, v_ind).S @ v_ind
        assert_rel(st.drift, (plus - minus) / (2 * h), 1e-6, "Sdot v")


# ---------------------------------------------------------------------------- dynamics
def test_forward_dynamics_inverts_inverse_dynamics(mech):
    for q_ind, v_ind, a_ind in random_states(mech):
        tau = mech.inverse_dynamics(q_ind, v_ind, a_ind)
        assert_rel(mech.forward_dynamics(q_ind, v_ind, tau), a_ind, 1e-9, "FD(ID)")


def mujoco_twin(mech):
    """The mechanism in MuJoCo: its URDF tree (MuJoCo's own parser), the armature and gravity
    copied, joint limits off, and each loop as an equality between two sites placed as the loop's
    frames: ``connect`` for a point loop, ``weld`` for a frame loop. Returns (MjModel, site
    names per loop)."""
    text = Path(mech.urdf_path).read_text()
    spec = mujoco.MjSpec.from_string(text)
    spec.option.gravity = mech.model.gravity.linear
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    # MuJoCo refuses massless moving bodies (the delta's universal-joint crosses, its platform's
    # prismatic carriages): 1e-14 kg and 1e-14 kg m^2 on them (above mjMINVAL, 1e-15), ~1e-11 of the torques
    for body in spec.bodies:
        if body.mass < 1e-12:
            body.mass, body.inertia, body.explicitinertial = 1e-14, [1e-14, 1e-14, 1e-14], True
    model = mech.model
    for joint in spec.joints:
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        joint.armature = float(model.armature[model.joints[model.getJointId(joint.name)].idx_v])
    child = {j.get("name"): j.find("child").get("link") for j in ElementTree.fromstring(text).iter("joint")}
    sites = []
    for k, loop in enumerate(mech.chain.loops):
        names = []
        for side, (joint, placement) in enumerate(zip(loop.sides[::2], loop.sides[1::2])):
            body = spec.worldbody if joint == 0 else spec.body(child[model.names[joint]])
            quat = pin.Quaternion(placement.rotation)
            names.append(f"loop{k}_{side}")
            body.add_site(name=names[-1], pos=placement.translation, quat=[quat.w, quat.x, quat.y, quat.z])
        kind = mujoco.mjtEq.mjEQ_CONNECT if loop.size == 3 else mujoco.mjtEq.mjEQ_WELD
        spec.add_equality(type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, name1=names[0], name2=names[1])
        sites.append(names)
    return spec.compile(), sites


def mujoco_closed_inverse_dynamics(mech, m, sites, q, v, a_ind):
    """Closed-chain inverse dynamics from MuJoCo's quantities only, the constraint forces resolved
    exactly (MuJoCo's own equality solver is soft: impedance < 1 by construction).

    At (q, v): MuJoCo's site Jacobians G (the velocity constraint of each loop in world: the
    sites' point velocities equal, and for a weld their angular velocities too) and their time
    derivatives (``mj_jacDot``) give Gdot v; the passive accelerations solve G a = -Gdot v with
    a_ind given; MuJoCo's tree inverse dynamics (``mj_inverse`` with constraints disabled) gives
    f = M a + h; then tau_ind solves f = B tau_ind + G^T lambda (least squares, consistent; the
    redundant rows of a planar weld leave lambda non-unique, not tau_ind).

    Returns (tau_ind, a, the equality residuals efc_pos, MuJoCo's equality Jacobian efc_J in
    Pinocchio's joint order).
    """
    model = mech.model
    d = mujoco.MjData(m)
    joints = range(1, model.njoints)
    qadr = np.array([m.joint(model.names[j]).qposadr[0] for j in joints])
    vadr = np.array([m.joint(model.names[j]).dofadr[0] for j in joints])
    d.qpos[qadr], d.qvel[vadr] = q, v
    mujoco.mj_forward(m, d)
    equality = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    efc_J = d.efc_J.reshape(d.nefc, m.nv)[equality][:, vadr]
    efc_pos = d.efc_pos[equality].copy()
    rows, rows_dot_v = [], []
    for names, loop in zip(sites, mech.chain.loops):
        jac = []
        for name in names:
            site = m.site(name).id
            jp, jr, jpd, jrd = (np.zeros((3, m.nv)) for _ in range(4))
            mujoco.mj_jacSite(m, d, jp, jr, site)
            mujoco.mj_jacDot(m, d, jpd, jrd, d.site_xpos[site], m.site_bodyid[site])
            jac.append((jp, jr, jpd, jrd))
        n = 1 if loop.size == 3 else 2
        rows.append(np.vstack([jac[1][i] - jac[0][i] for i in range(n)]))
        rows_dot_v.append(np.concatenate([(jac[1][2 + i] - jac[0][2 + i]) @ d.qvel for i in range(n)]))
    G, G_dot_v = np.vstack(rows)[:, vadr], np.concatenate(rows_dot_v)
    ind, pas = mech.chain.idx_ind, mech.chain.idx_pas
    a = np.zeros(model.nv)
    a[ind] = a_ind
    a[pas] = np.linalg.lstsq(G[:, pas], -G_dot_v - G[:, ind] @ a_ind, rcond=None)[0]
    d.qacc[vadr] = a
    flags = m.opt.disableflags
    m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    mujoco.mj_inverse(m, d)
    m.opt.disableflags = flags
    B = np.zeros((model.nv, len(ind)))
    B[ind, np.arange(len(ind))] = 1.0
    solution = np.linalg.lstsq(np.hstack((B, G.T)), d.qfrc_inverse[vadr], rcond=None)[0]
    return solution[: len(ind)], a, efc_pos, efc_J


def test_inverse_dynamics_agrees_with_mujoco(mech):
    """MuJoCo's equalities vanish at our closed q, its equality Jacobian annihilates S, and the
    closed-chain inverse dynamics from its quantities equals ours (and the accelerations)."""
    m, sites = mujoco_twin(mech)
    for q_ind, v_ind, a_ind in random_states(mech):
        st = mech.state(q_ind, v_ind)
        tau, a, efc_pos, efc_J = mujoco_closed_inverse_dynamics(mech, m, sites, st.q, st.v, a_ind)
        assert np.abs(efc_pos).max() < 1e-12
        assert np.abs(efc_J @ st.S).max() < 1e-12 * max(1.0, np.abs(efc_J).max() * np.abs(st.S).max())
        assert_rel(st.S @ a_ind + st.drift, a, MUJOCO_TOL, "accelerations")
        assert_rel(mech.inverse_dynamics(q_ind, v_ind, a_ind), tau, MUJOCO_TOL, "inverse dynamics")


# ---------------------------------------------------------------------------- kernel == Python
@pytest.mark.parametrize("name", ["fivebar_frame", "two_loops", "spatial_7r"])
def test_kernel_equals_the_reference(name):
    kernel, python = load(name, "kernel"), load(name, "python")
    assert kernel.chain.backend == "kernel" and python.chain.backend == "python"
    states = random_states(python, n=5)
    for q_ind, v_ind, a_ind in states:
        sk, sp = kernel.state(q_ind, v_ind), python.state(q_ind, v_ind)
        for field in ("q", "v", "S", "drift"):
            assert_rel(getattr(sk, field), getattr(sp, field), KERNEL_TOL, field)
        tau = python.inverse_dynamics(q_ind, v_ind, a_ind)
        assert_rel(kernel.inverse_dynamics(q_ind, v_ind, a_ind), tau, KERNEL_TOL, "inverse dynamics")
        assert_rel(kernel.forward_dynamics(q_ind, v_ind, tau), python.forward_dynamics(q_ind, v_ind, tau), KERNEL_TOL)
    q_ind = np.array([s[0] for s in states])
    v_ind = np.array([s[1] for s in states])
    stacked_k, stacked_p = kernel.chain.states(q_ind, v_ind), python.chain.states(q_ind, v_ind)
    for field in ("q", "v", "S", "drift"):
        assert_rel(getattr(stacked_k, field), getattr(stacked_p, field), KERNEL_TOL, f"stacked {field}")
    guessed_k = kernel.chain.states(q_ind, v_ind, q_guess=stacked_p.q + 1e-3)
    assert_rel(guessed_k.drift, stacked_p.drift, KERNEL_TOL, "stacked from a guess")


# ---------------------------------------------------------------------------- the conventions
def test_robot_yaml_is_read_as_gepetto_writes_it():
    spec = load_spec(DATA / "two_loops.yaml")
    assert spec.independent_joints == ("mot1", "mot2")
    assert [(loop.link_a, loop.link_b, loop.kind, loop.frames) for loop in spec.loops] == [
        ("closedloop1_A", "closedloop1_B", "frame", True),
        ("closedloop2_B", "closedloop2_A", "point", True),
    ]


def test_toml_frame_loop_equals_the_yaml_one(tmp_path):
    """The five-bar's frame loop declared in the TOML sidecar (by frame names) gives the same
    mechanism as the robot.yaml."""
    (tmp_path / "five.toml").write_text(
        f'urdf = "{DATA / "fivebar_frame.urdf"}"\n[[loops]]\nframes = ["closedloop1_A", "closedloop1_B"]\n'
        'kind = "frame"\n[independent]\njoints = ["mot1", "mot2"]\n'
    )
    toml, yaml = Mechanism.from_urdf(None, loops=tmp_path / "five.toml"), load("fivebar_frame", "kernel")
    for q_ind, v_ind, a_ind in random_states(yaml, n=2):
        np.testing.assert_array_equal(
            toml.inverse_dynamics(q_ind, v_ind, a_ind), yaml.inverse_dynamics(q_ind, v_ind, a_ind)
        )


def test_cli_model_reports_the_mobility():
    urdf, loops = MECHANISMS["two_loops"]
    result = CliRunner().invoke(cli, ["model", "--urdf", str(urdf), "--loops", str(loops), "--json"])
    assert result.exit_code == 1 and "mobility 2" in result.stderr  # (no [task]: the paper's five rows)
    summary = json.loads(result.stdout)
    assert summary["mobility"] == 2 and summary["loop_kinds"] == ["frame", "point"]
    assert summary["loop_residual_home"] < 1e-12


# ---------------------------------------------------------------------------- bad input
def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


YAML_GOOD = "closed_loop: [['closedloop1_A', 'closedloop1_B']]\ntype: ['6d']\nname_mot: ['mot1', 'mot2']\n"


@pytest.mark.parametrize(
    "old, new, error, attribute",
    [
        ("['6d']", "['4d']", LoopError, ("index", 0)),  # a loop kind that is neither
        ("'closedloop1_B'", "'no_such_frame'", LoopError, ("index", 0)),  # a frame that does not exist
        ("['mot1', 'mot2']", "['mot1']", MobilityError, ("mobility", 2)),  # too few
        ("['mot1', 'mot2']", "['mot1', 'mot2', 'free1']", MobilityError, ("mobility", 2)),  # too many
        ("type: ['6d']\n", "", None, None),  # no type: 6-D (the collection's default)
    ],
)
def test_bad_robot_yaml(tmp_path, old, new, error, attribute):
    assert old in YAML_GOOD
    path = _write(tmp_path, "robot.yaml", YAML_GOOD.replace(old, new))
    if error is None:
        assert Mechanism.from_urdf(DATA / "fivebar_frame.urdf", loops=path).loop_kinds == ["frame"]
        return
    with pytest.raises(error) as info:
        Mechanism.from_urdf(DATA / "fivebar_frame.urdf", loops=path)
    assert getattr(info.value, attribute[0]) == attribute[1]
    assert "\n" not in str(info.value)


def test_invalid_set_of_independent_joints():
    """The device with five independent joints (its mobility) but the wrong five: with an elbow
    independent and the wrist roll passive, the loop cannot solve the roll (its column of J_c is
    zero): the passive block is singular."""
    spec = load_spec(MECHANISMS["device"][1])
    joints = ("motor_left", "motor_right", "elbow_left", "wrist_yaw", "wrist_pitch")
    with pytest.raises(MobilityError) as info:
        Mechanism.from_urdf(None, loops=dataclasses.replace(spec, independent_joints=joints))
    assert info.value.mobility == 5 and info.value.unsolvable == ("wrist_roll",)
    assert "\n" not in str(info.value)


def test_bad_toml_loops(tmp_path):
    base = f'urdf = "{DATA / "fivebar_frame.urdf"}"\n[[loops]]\nframes = ["closedloop1_A", "closedloop1_B"]\n'
    tail = '[independent]\njoints = ["mot1", "mot2"]\n'
    with pytest.raises(LoopError) as info:
        Mechanism.from_urdf(None, loops=_write(tmp_path, "a.toml", base + 'kind = "weld"\n' + tail))
    assert info.value.index == 0
    with pytest.raises(LoopError):  # links = BODY frames: a joint's frame is not a link
        Mechanism.from_urdf(
            None, loops=_write(tmp_path, "b.toml", base.replace("frames", "links") + 'kind = "frame"\n' + tail)
        )
    with pytest.raises(LoopError):  # both sides on one body
        Mechanism.from_urdf(
            None, loops=_write(tmp_path, "c.toml", base.replace("closedloop1_B", "loop1") + 'kind = "frame"\n' + tail)
        )


def test_cli_bad_loops_is_one_line_exit_1(tmp_path):
    path = _write(tmp_path, "robot.yaml", YAML_GOOD.replace("['mot1', 'mot2']", "['mot1']"))
    result = CliRunner().invoke(cli, ["model", "--urdf", str(DATA / "fivebar_frame.urdf"), "--loops", str(path)])
    assert result.exit_code == 1
    assert len(result.output.strip().splitlines()) == 1 and "mobility" in result.output
    with_joints = _write(tmp_path, "j.yaml", YAML_GOOD + "joint_name: ['free1']\njoint_type: ['SPHERICAL']\n")
    with pytest.raises(ModelError):
        Mechanism.from_urdf(DATA / "fivebar_frame.urdf", loops=with_joints)


def test_frame_loop_mechanism_pickles_and_clones():
    import pickle

    mech = load("two_loops", "kernel")
    q_ind, v_ind, a_ind = random_states(mech, n=1)[0]
    tau = mech.inverse_dynamics(q_ind, v_ind, a_ind)
    for copy in (pickle.loads(pickle.dumps(mech)), mech.clone(), mech.clone(backend="python")):
        assert copy.loop_kinds == ["frame", "point"] and copy.mobility == 2
        assert_rel(copy.inverse_dynamics(q_ind, v_ind, a_ind), tau, KERNEL_TOL)
