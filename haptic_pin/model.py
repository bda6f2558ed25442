"""Mechanism description: a URDF tree plus a loop-closure file, turned into Pinocchio objects.

URDF can only describe a tree. A closed-chain mechanism is described here by its spanning tree
(the URDF, cut at one joint of each loop) and a small TOML sidecar that declares, for each loop,
two URDF links whose origins must coincide. Each such loop becomes a
``pinocchio.PointAnchorConstraintModel`` (a 3-D point constraint). The sidecar also names the
independent joints (actuated or measured; they parameterise the configuration), the tool frame,
gravity and the actuators' drive parameters.

Sidecar format (all keys but ``independent.joints`` optional)::

    urdf = "my_robot.urdf"                  # relative to the sidecar; the CLI may override it
    gravity = [0.0, -9.81, 0.0]             # [m/s^2] in world (default: Pinocchio's -z)
    [[loops]]
    links = ["link_a", "link_b"]            # their origins coincide
    [independent]
    joints = ["j1", "j2"]                   # order of every *_ind array
    passive_seed = { j3 = 0.5 }             # [rad] or [m]; picks the assembly mode
    [tool]
    frame = "tool_link"                     # task frame (default: the last link)
    tip = "tip_link"                        # drawn and reported, not used in the task
    workspace_centre = [0.0, 0.16]          # [m] home endpoint along the task's translation rows (x-y)
    workspace_size = [0.1, 0.1]             # [m] (a box along the same rows)
    orientation_range = [3.14, 0.52, 0.52]  # [rad] half-ranges about X', Y', Z'
    [actuators.j1]
    torque_constant = 0.0234                # K_T [N m/A]
    amplifier_gain = 0.4                    # K_amp [A/V]
    rotor_inertia = 1.03e-6                 # [kg m^2]
    ratio = 13.0                            # drive reduction
    peak_current = 4.0                      # [A]
    continuous_torque = 0.028               # [N m] at the motor
    [task]                                  # the task rows (haptic_pin.taskspace; default: the paper's five)
    angles = "zyx"
    rows = [{ name = "x", translation = [1, 0, 0], wrench = "fx", full_scale = 4.5 }, ...]
"""

from __future__ import annotations

import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import ModelError
from .taskspace import TaskSpace

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "Actuator",
    "LoopSpec",
    "MechanismSpec",
    "PointLoop",
    "build_loops",
    "build_model",
    "check_urdf_physics",
    "default_spec_path",
    "load_spec",
    "parse_urdf",
]


@dataclass(frozen=True)
class Actuator:
    """Drive of one independent joint: a DC motor, its current amplifier and a capstan reduction.

    The joint torque for a command u [V] is ``torque_constant * amplifier_gain * ratio * u``.
    """

    torque_constant: float = 1.0
    """K_T, motor torque constant [N m/A]."""
    amplifier_gain: float = 1.0
    """K_amp, current-amplifier gain [A/V]."""
    rotor_inertia: float = 0.0
    """Motor rotor inertia [kg m^2], reflected to the joint as rotor_inertia * ratio^2."""
    ratio: float = 1.0
    """Drive reduction: motor angle / joint angle [-]."""
    peak_current: float = np.inf
    """Amplifier current limit [A]."""
    continuous_torque: float = np.inf
    """Continuous (thermal) torque at the motor shaft [N m]."""

    @property
    def joint_torque_per_volt(self) -> float:
        """K_T K_amp N: joint torque per command volt [N m/V]."""
        return self.torque_constant * self.amplifier_gain * self.ratio

    @property
    def peak_joint_torque(self) -> float:
        """Peak torque at the joint, K_T I_peak N [N m]."""
        return self.torque_constant * self.peak_current * self.ratio

    @property
    def reflected_inertia(self) -> float:
        """Rotor inertia seen at the joint, J_rotor N^2 [kg m^2] (Pinocchio's armature)."""
        return self.rotor_inertia * self.ratio**2


@dataclass(frozen=True)
class LoopSpec:
    """One loop closure: the origins of two URDF links coincide."""

    link_a: str
    link_b: str


@dataclass(frozen=True)
class MechanismSpec:
    """Everything the loop-closure sidecar declares (see the module docstring)."""

    independent_joints: tuple[str, ...]
    loops: tuple[LoopSpec, ...] = ()
    urdf: str | None = None
    gravity: tuple[float, float, float] | None = None
    passive_seed: dict[str, float] = field(default_factory=dict)
    tool_frame: str | None = None
    tip_frame: str | None = None
    workspace_centre: tuple[float, float] | None = None
    workspace_size: tuple[float, float] | None = None
    orientation_range: tuple[float, float, float] | None = None
    actuators: dict[str, Actuator] = field(default_factory=dict)
    task: TaskSpace | None = None
    """The declared task space (None: the paper's five directions, :data:`haptic_pin.taskspace.PAPER_TASK`)."""
    path: str | None = None
    """The sidecar file this spec was read from, if any."""


def default_spec_path() -> Path:
    """Path of the loop-closure file of the paper's device, shipped with the package."""
    from importlib.resources import files

    return Path(str(files("haptic_pin.urdf").joinpath("fivebar_haptic.toml")))


def _floats(value, n: int, key: str, path: str) -> tuple[float, ...]:
    try:
        out = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise ModelError(f"{path}: '{key}' must be a list of {n} numbers", path) from None
    if len(out) != n or not all(np.isfinite(out)):
        raise ModelError(f"{path}: '{key}' must be a list of {n} finite numbers", path)
    return out


_SIDECAR_KEYS = {"urdf", "gravity", "loops", "independent", "tool", "actuators", "task"}
_ACTUATOR_KEYS = set(Actuator.__dataclass_fields__)


def load_spec(path: str | Path) -> MechanismSpec:
    """Read a loop-closure sidecar file (TOML).

    Args:
        path: the sidecar file.

    Raises:
        ModelError: the file is missing, is not TOML, or has unknown or malformed keys.
    """
    path = str(path)
    try:
        with open(path, "rb") as stream:
            raw = tomllib.load(stream)
    except OSError as exc:
        hint = ""
        if Path(path).parts[:1] == ("examples",) and not Path(path).exists():
            hint = (
                " (examples/ is a folder of the source repository, not installed with the package: run from the "
                "repository's root or give the full path)"
            )
        raise ModelError(f"cannot read loop-closure file {path}: {exc.strerror}{hint}", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{path} is not valid TOML: {exc}", path) from None
    except UnicodeDecodeError as exc:
        raise ModelError(f"{path} is not UTF-8 text (byte {exc.start}): not a loop-closure file", path) from None
    unknown = set(raw) - _SIDECAR_KEYS
    if unknown:
        raise ModelError(f"{path}: unknown keys {sorted(unknown)}", path)
    independent = raw.get("independent", {})
    joints = independent.get("joints")
    if not joints or not all(isinstance(j, str) for j in joints):
        raise ModelError(f"{path}: [independent] joints must list joint names", path)
    loops = []
    for i, loop in enumerate(raw.get("loops", [])):
        links = loop.get("links") if isinstance(loop, dict) else None
        if not (isinstance(links, list) and len(links) == 2 and all(isinstance(x, str) for x in links)):
            raise ModelError(f"{path}: loops[{i}].links must be two link names", path)
        loops.append(LoopSpec(*links))
    tool = raw.get("tool", {})
    actuators = {}
    for name, params in raw.get("actuators", {}).items():
        bad = set(params) - _ACTUATOR_KEYS
        if bad:
            raise ModelError(f"{path}: actuators.{name} has unknown keys {sorted(bad)}", path)
        try:
            values = {k: float(v) for k, v in params.items()}
        except (TypeError, ValueError):
            raise ModelError(f"{path}: actuators.{name} parameters must be numbers", path) from None
        if any(not (v > 0 or (k == "rotor_inertia" and v == 0)) for k, v in values.items()):
            raise ModelError(f"{path}: actuators.{name} parameters must be positive", path)
        actuators[name] = Actuator(**values)
    seed = {str(k): float(v) for k, v in independent.get("passive_seed", {}).items()}
    task = TaskSpace.from_table(raw["task"], path) if "task" in raw else None
    n_t = 2 if task is None else len(task.translation)  # workspace coordinates: the translation rows
    return MechanismSpec(
        independent_joints=tuple(joints),
        loops=tuple(loops),
        urdf=raw.get("urdf"),
        gravity=_floats(raw["gravity"], 3, "gravity", path) if "gravity" in raw else None,
        passive_seed=seed,
        tool_frame=tool.get("frame"),
        tip_frame=tool.get("tip"),
        workspace_centre=(
            _floats(tool["workspace_centre"], n_t, "workspace_centre", path) if "workspace_centre" in tool else None
        ),
        workspace_size=(
            _floats(tool["workspace_size"], n_t, "workspace_size", path) if "workspace_size" in tool else None
        ),
        orientation_range=(
            _floats(tool["orientation_range"], 3, "orientation_range", path) if "orientation_range" in tool else None
        ),
        actuators=actuators,
        task=task,
        path=path,
    )


def parse_urdf(urdf_path: str | Path) -> pin.Model:
    """Parse a URDF with Pinocchio, turning urdfdom's console output into the error message.

    Raises:
        ModelError: the file is missing or is not a valid URDF.
    """
    urdf_path = str(urdf_path)
    if not Path(urdf_path).is_file():
        raise ModelError(f"URDF file not found: {urdf_path}", urdf_path)
    with tempfile.TemporaryFile() as captured:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(captured.fileno(), 2)  # urdfdom prints its errors on the C stderr
        try:
            model = pin.buildModelFromUrdf(urdf_path)
            error = None
        except (RuntimeError, ValueError) as exc:
            error = str(exc)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        console = captured.read().decode(errors="replace")
    if error is not None:
        detail = " ".join((console.strip() or error.strip() or "parse error").split())
        raise ModelError(f"cannot parse URDF {urdf_path}: {detail[:300]}", urdf_path)
    return model


def check_urdf_physics(urdf_path: str | Path) -> None:
    """Check what Pinocchio's URDF parser lets through: every link's mass finite and >= 0 (a
    mass urdfdom cannot read, such as "nan", is dropped by it and would read as 0 kg), its
    inertia finite, symmetric positive semi-definite and a rigid body's (each principal moment
    at most the sum of the two others), and every moving joint's axis finite and non-zero.

    Raises:
        ModelError: naming the link or joint and the file.
    """
    import xml.etree.ElementTree as ElementTree

    urdf_path = str(urdf_path)
    try:
        root = ElementTree.parse(urdf_path).getroot()
    except (ElementTree.ParseError, OSError):
        return  # (Pinocchio's parser, run first, reports what is wrong with the file itself)

    def number(element, attribute, what):
        text = element.get(attribute, "0")
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not np.isfinite(value):
            raise ModelError(f"{urdf_path}: {what} {attribute}={text!r} is not a finite number", urdf_path)
        return value

    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass = inertial.find("mass")
        if mass is not None:
            m = number(mass, "value", f"link '{name}': mass")
            if m < 0:
                raise ModelError(f"{urdf_path}: link '{name}' has a negative mass ({m:g} kg)", urdf_path)
        inertia = inertial.find("inertia")
        if inertia is not None:
            i = {k: number(inertia, k, f"link '{name}': inertia") for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            matrix = np.array(
                [[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]]
            )
            moments = np.linalg.eigvalsh(matrix)
            tol = 1e-9 * max(float(np.abs(moments).max()), 1e-300)
            if moments[0] < -tol or moments[2] > moments[0] + moments[1] + tol:
                raise ModelError(
                    f"{urdf_path}: link '{name}' has an inertia that is not a rigid body's (principal moments "
                    f"{', '.join(f'{x:.3g}' for x in moments)} kg m^2: each must be >= 0 and at most the sum of the "
                    "two others)",
                    urdf_path,
                )
    for joint in root.iter("joint"):
        if joint.get("type") not in ("revolute", "continuous", "prismatic"):
            continue
        axis = joint.find("axis")
        if axis is None:
            continue  # (the URDF default, 1 0 0)
        text = axis.get("xyz", "1 0 0")
        try:
            xyz = np.array([float(x) for x in text.split()])
        except ValueError:
            xyz = np.full(3, np.nan)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)) or np.linalg.norm(xyz) < 1e-12:
            raise ModelError(
                f"{urdf_path}: joint '{joint.get('name', '?')}' has axis xyz={text!r}: an axis must be three finite "
                "numbers, not all zero",
                urdf_path,
            )


def build_model(urdf_path: str | Path, spec: MechanismSpec) -> pin.Model:
    """Parse the URDF tree into a ``pinocchio.Model`` and apply the sidecar's gravity and armature.

    Only one-dof joints (revolute with limits, prismatic) are supported, so that q and v have the
    same size and each *_ind entry is one joint coordinate.

    Raises:
        ModelError: the URDF cannot be parsed, or names in the sidecar are not in it.
    """
    urdf_path = str(urdf_path)
    model = parse_urdf(urdf_path)
    check_urdf_physics(urdf_path)
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        if joint.nq != 1 or joint.nv != 1:
            raise ModelError(
                f"{urdf_path}: joint '{model.names[joint_id]}' has nq={joint.nq}, nv={joint.nv}; "
                "only one-dof revolute (with limits) and prismatic joints are supported",
                urdf_path,
            )
    for name in spec.independent_joints:
        if not model.existJointName(name):
            raise ModelError(
                f"independent joint '{name}' is not a joint of {urdf_path} (joints: {', '.join(model.names[1:])})",
                spec.path,
            )
    for name in list(spec.passive_seed) + list(spec.actuators):
        if not model.existJointName(name):
            raise ModelError(f"joint '{name}' named in {spec.path} is not in {urdf_path}", spec.path)
    if spec.gravity is not None:
        model.gravity.linear = np.array(spec.gravity)
    for name, actuator in spec.actuators.items():
        idx_v = model.joints[model.getJointId(name)].idx_v
        model.armature[idx_v] += actuator.reflected_inertia
    return model


def body_frame_id(model: pin.Model, link: str, source: str | None) -> int:
    """Frame id of URDF link ``link`` (a BODY frame in Pinocchio).

    Raises:
        ModelError: no such link.
    """
    if not model.existFrame(link, pin.FrameType.BODY):
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise ModelError(f"link '{link}' is not a link of the URDF (links: {', '.join(links)})", source)
    return model.getFrameId(link, pin.FrameType.BODY)


@dataclass
class PointLoop:
    """One loop closure as a Pinocchio point-anchor constraint with its independent rows.

    ``constraint`` keeps ``residual`` = position of link b's origin minus link a's, expressed in
    link a's frame [m], shape (3,). ``rows`` (3, r) is an orthonormal basis of the directions of
    that residual that actually constrain the mechanism: for a planar loop the component along the
    plane normal and its Jacobian row are identically zero, so r = 2 and the row is dropped.
    """

    spec: LoopSpec
    constraint: object  # pinocchio.PointAnchorConstraintModel
    data: object  # its constraint data
    rows: np.ndarray

    @property
    def selection(self) -> slice | None:
        """The rows as a slice of the residual's components when they are consecutive
        coordinate axes (the usual planar loop: slice(0, 2)), else None."""
        r = self.rows.shape[1]
        for start in range(4 - r):
            if np.array_equal(self.rows, np.eye(3)[:, start : start + r]):
                return slice(start, start + r)
        return None


def build_loops(model: pin.Model, spec: MechanismSpec, n_samples: int = 8, seed: int = 0) -> list[PointLoop]:
    """Create the point-anchor constraints of ``spec.loops`` and find each loop's independent rows.

    The redundant rows are found once, from the singular values of the constraint Jacobian
    stacked over ``n_samples`` random configurations (seeded): directions of frame a in which the
    Jacobian is zero at every sample carry no constraint (e.g. the normal of a planar loop).

    Raises:
        ModelError: a loop names a link that does not exist, or both links are on one body.
    """
    loops = []
    rng = np.random.default_rng(seed)
    data = model.createData()
    for loop in spec.loops:
        frame_a = model.frames[body_frame_id(model, loop.link_a, spec.path)]
        frame_b = model.frames[body_frame_id(model, loop.link_b, spec.path)]
        if frame_a.parentJoint == frame_b.parentJoint:
            raise ModelError(f"loop {loop.link_a} = {loop.link_b}: both links are on one rigid body", spec.path)
        constraint = pin.PointAnchorConstraintModel(
            model, frame_a.parentJoint, frame_a.placement, frame_b.parentJoint, frame_b.placement
        )
        cdata = constraint.createData()
        stacked = []
        for _ in range(n_samples):
            q = rng.uniform(-np.pi, np.pi, model.nq)
            pin.forwardKinematics(model, data, q)
            pin.computeJointJacobians(model, data, q)
            constraint.calc(model, data, cdata)
            stacked.append(constraint.jacobian(model, data, cdata).copy())
        # 3 x (n_samples * nv): the residual directions that the mechanism can move
        u, sing, _ = np.linalg.svd(np.hstack(stacked))
        rank = int(np.sum(sing > 1e-9 * max(sing[0], 1e-300)))
        rows = u[:, :rank].copy()
        # prefer the coordinate axes of frame a when they span the same directions (a planar
        # loop drawn in its frame's x-y plane): then the rows are a selection, not a product
        axes = [i for i in range(3) if np.linalg.norm(rows.T[:, i]) > 1.0 - 1e-9]
        if len(axes) == rank:
            rows = np.eye(3)[:, axes]
        loops.append(PointLoop(loop, constraint, cdata, rows))
    return loops
