"""Mechanism description: a URDF tree plus a loop-closure file, turned into Pinocchio objects.

URDF can only describe a tree. A closed-chain mechanism is described here by its spanning tree
(the URDF, cut at one joint of each loop) and a small sidecar that declares, for each loop, two
frames that must coincide: a ``"point"`` loop (the default) makes their origins coincide (3-D,
a ``pinocchio.PointAnchorConstraintModel``), a ``"frame"`` loop makes the whole frames coincide,
position and orientation (6-D, :class:`FrameLoop`), a ``"hinge"`` loop makes their origins
coincide and keeps one axis common to both frames (5-D, :class:`HingeLoop`: a tree cut exactly at
a revolute joint). The sidecar also names the independent
joints (actuated or measured; they parameterise the configuration), the tool frame, gravity and
the actuators' drive parameters.

Two sidecar formats are read (:mod:`haptic_pin.sidecar`): this package's TOML and the
``robot.yaml`` of Gepetto's example-parallel-robots, whose joint replacements
``joint_name``/``joint_type`` :func:`replace_joints` applies.

Joints: every joint Pinocchio's URDF parser builds (revolute, continuous, prismatic, floating,
planar) and the replacements' spherical and universal joints; configuration spaces that are not
vectors (a continuous joint's (cos, sin), a spherical joint's quaternion) are handled with
Pinocchio's ``integrate``/``difference``/``neutral`` (:mod:`haptic_pin.kinematics`).
:func:`joint_kinds` names each joint's kind with its nq and nv.

The loops' constraints (point, frame, hinge; the independent rows of their stack) are
:mod:`haptic_pin.loop_constraints`, the URDF's safe reading :mod:`haptic_pin.urdf_reader`; both
re-exported here. Rows that constrain nothing (a planar loop's out-of-plane rows) are found
numerically over the stack of all loops and dropped (:func:`constraint_rows`); the mechanism's
mobility is then nv minus the number of rows kept.

The sidecar itself (its TOML and robot.yaml formats, their schemas) is :mod:`haptic_pin.sidecar`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import HapticWarning, ModelError
from .loop_constraints import FrameLoop, HingeLoop, PointLoop, build_loops, constraint_rows
from .sidecar import MechanismSpec
from .urdf_reader import check_urdf_physics, parse_urdf

__all__ = [
    "FrameLoop",
    "HingeLoop",
    "PointLoop",
    "build_loops",
    "build_model",
    "constraint_rows",
    "check_urdf_physics",
    "joint_kinds",
    "parse_urdf",
    "replace_joints",
]


_UJOINT_AXES = {"X": pin.JointModelRX, "Y": pin.JointModelRY, "Z": pin.JointModelRZ}


def replace_joints(model: pin.Model, replacements, source: str | None = None) -> pin.Model:
    """The tree with some joints replaced, as Gepetto's example-parallel-robots loader does it
    (``loader_tools.completeRobotLoader``): the joints rebuilt in order, a ``SPHERICAL`` joint in
    place of the named one (same placement, same body), a ``UJOINT_<A><B>`` as two revolute joints
    about the joint frame's A then B axes (``<name>_<A>``, ``<name>_<B>``, the body and the frames
    on the second), every frame re-attached to its joint, then the ``FIXED`` joints locked at
    q = 0 (``pinocchio.buildReducedModel``). Unlike the loader, the kept joints keep their URDF
    limits (the loader's rebuilt joints have none), and its ``simplifyModel`` (three massless
    concurrent revolute joints read as one spherical: the same motion in other coordinates) is not
    applied.

    Args:
        model: the parsed URDF tree.
        replacements: (joint name, ``SPHERICAL`` | ``FIXED`` | ``UJOINT_<A><B>``) pairs.

    A named joint that is not in the tree is left out with a :class:`HapticWarning` (the loader
    skips it silently: Gepetto's disney_robot names 'left_spherical_free_foot', whose URDF joint
    is spelt 'left_sĥerical_free_foot').
    """
    replacements = dict(replacements)
    for name in list(replacements):
        if not model.existJointName(name):
            warnings.warn(
                HapticWarning(
                    f"{source}: joint_name '{name}' (replaced by {replacements.pop(name)}) is not a joint of the URDF: "
                    "left as it is (as Gepetto's loader does)"
                ),
                stacklevel=2,
            )
    if not replacements:
        return model
    new = pin.Model()
    new.name = model.name
    new.gravity = model.gravity
    fixed = []
    for jid in range(1, model.njoints):
        name, joint = model.names[jid], model.joints[jid]
        parent = new.getJointId(model.names[model.parents[jid]])
        placement = model.jointPlacements[jid]
        kind = replacements.get(name)
        if kind is None or kind == "FIXED":
            iq, nq, iv, nv = joint.idx_q, joint.nq, joint.idx_v, joint.nv
            new_id = new.addJoint(
                parent,
                joint,
                placement,
                name,
                model.effortLimit[iv : iv + nv],
                model.velocityLimit[iv : iv + nv],
                model.lowerPositionLimit[iq : iq + nq],
                model.upperPositionLimit[iq : iq + nq],
            )
            if kind == "FIXED":
                fixed.append(new_id)
        elif kind == "SPHERICAL":
            new_id = new.addJoint(parent, pin.JointModelSpherical(), placement, name)
        else:  # UJOINT_<A><B>
            first = new.addJoint(parent, _UJOINT_AXES[kind[7]](), placement, f"{name}_{kind[7]}")
            new_id = new.addJoint(first, _UJOINT_AXES[kind[8]](), pin.SE3.Identity(), f"{name}_{kind[8]}")
        new.appendBodyToJoint(new_id, model.inertias[jid], pin.SE3.Identity())
    for frame in list(model.frames)[1:]:
        parent_name = model.names[frame.parentJoint]
        kind = replacements.get(parent_name, "")
        if kind.startswith("UJOINT"):
            if frame.type == pin.FrameType.JOINT and frame.name == parent_name:  # the joint's own frame: one per axis
                for axis in kind[7:]:
                    joint_id = new.getJointId(f"{parent_name}_{axis}")
                    new.addFrame(pin.Frame(f"{parent_name}_{axis}", joint_id, pin.SE3.Identity(), frame.type), False)
                continue
            parent = new.getJointId(f"{parent_name}_{kind[8]}")
        else:
            parent = new.getJointId(parent_name)
        new.addFrame(pin.Frame(frame.name, parent, frame.placement, frame.type), False)
    if fixed:
        new = pin.buildReducedModel(new, fixed, pin.neutral(new))
    return new


_JOINT_KINDS = {
    "JointModelRX": "revolute",
    "JointModelRY": "revolute",
    "JointModelRZ": "revolute",
    "JointModelRevoluteUnaligned": "revolute",
    "JointModelRUBX": "continuous",
    "JointModelRUBY": "continuous",
    "JointModelRUBZ": "continuous",
    "JointModelRevoluteUnboundedUnaligned": "continuous",
    "JointModelPX": "prismatic",
    "JointModelPY": "prismatic",
    "JointModelPZ": "prismatic",
    "JointModelPrismaticUnaligned": "prismatic",
    "JointModelSpherical": "spherical",
    "JointModelSphericalZYX": "spherical-zyx",
    "JointModelUniversal": "universal",
    "JointModelFreeFlyer": "free-flyer",
    "JointModelPlanar": "planar",
    "JointModelTranslation": "translation",
    "JointModelHelical": "helical",
    "JointModelHelicalUnaligned": "helical",
    "JointModelComposite": "composite",
}


def joint_kinds(model: pin.Model) -> list[tuple[str, str, int, int]]:
    """(name, kind, nq, nv) of every joint of the tree, Pinocchio order: kind "revolute",
    "continuous" (nq 2: cos, sin), "prismatic", "spherical" (nq 4: a unit quaternion, nv 3),
    "universal", "free-flyer" (nq 7, nv 6), "planar", ... (Pinocchio's joint type otherwise)."""
    out = []
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        short = joint.shortname()
        out.append((model.names[jid], _JOINT_KINDS.get(short, short), int(joint.nq), int(joint.nv)))
    return out


def build_model(urdf_path: str | Path, spec: MechanismSpec) -> pin.Model:
    """Parse the URDF tree into a ``pinocchio.Model``, apply the sidecar's joint replacements
    (:func:`replace_joints`), gravity and armature.

    Every joint kind Pinocchio builds is accepted (see :func:`joint_kinds`); an independent joint
    must have one degree of freedom (revolute, continuous or prismatic), so that each *_ind entry
    is one joint coordinate (a continuous joint's angle, unwrapped).

    Raises:
        ModelError: the URDF cannot be parsed, names in the sidecar are not in it, it has no
            moving joint, an independent joint has several degrees of freedom, or a passive seed
            names a joint that is not one-dof.
    """
    urdf_path = str(urdf_path)
    model = parse_urdf(urdf_path)
    check_urdf_physics(urdf_path)
    model = replace_joints(model, spec.joint_replacements, spec.path or urdf_path)
    if model.nv == 0:
        raise ModelError(f"{urdf_path}: the tree has no moving joint (nv = 0): nothing to move", urdf_path)
    kinds = {name: (kind, nq, nv) for name, kind, nq, nv in joint_kinds(model)}
    for name in spec.independent_joints:
        if not model.existJointName(name):
            raise ModelError(
                f"independent joint '{name}' is not a joint of {urdf_path} (joints: {', '.join(model.names[1:])})",
                spec.path,
            )
        kind, nq, nv = kinds[name]
        if nv != 1:
            raise ModelError(
                f"independent joint '{name}' is a {kind} joint (nq {nq}, nv {nv}): an independent joint must have "
                "one degree of freedom (revolute, continuous or prismatic)",
                spec.path,
            )
    for name in list(spec.passive_seed) + list(spec.actuators):
        if not model.existJointName(name):
            raise ModelError(f"joint '{name}' named in {spec.path} is not in {urdf_path}", spec.path)
    for name in spec.passive_seed:
        if kinds[name][2] != 1:
            raise ModelError(
                f"passive_seed '{name}': a {kinds[name][0]} joint (nv {kinds[name][2]}); seed one-dof joints only",
                spec.path,
            )
    for name in spec.actuators:
        if kinds[name][2] != 1:
            raise ModelError(f"actuators.{name}: a {kinds[name][0]} joint; drives are for one-dof joints", spec.path)
    if spec.gravity is not None:
        model.gravity.linear = np.array(spec.gravity)
    for name, actuator in spec.actuators.items():
        idx_v = model.joints[model.getJointId(name)].idx_v
        model.armature[idx_v] += actuator.reflected_inertia
    return model


