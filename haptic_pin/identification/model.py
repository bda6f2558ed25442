"""The identified model: written to a folder, read back, and turned into what a controller uses.

``model.json`` holds, in SI units: the mechanism's files (URDF and loop-closure sidecar, so the
tree and loops are rebuilt from them), the standard parameters by name (10 per body in
Pinocchio's order, then armature, Coulomb and viscous friction per independent joint, all at the
joint), the base parameters with their relative standard deviations, the drive gains (true torque
per commanded torque) and the friction velocity v_s. :meth:`IdentifiedModel.mechanism` rebuilds a
:class:`~haptic_pin.mechanism.Mechanism` with the identified inertias and armature (its URDF and
sidecar unchanged: what the CAD model got wrong is in the parameters), and
:meth:`IdentifiedModel.compensation` the drive model a control law applies to its torque demand.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pinocchio as pin
from pydantic import Field, Strict

from ..exceptions import ConfigError, ModelError
from ..kernel_types import kernel_struct
from ..mechanism import Mechanism
from ..reader import load_tree
from ..schema import Name, NonNegative, Positive, Real, record, validate
from .regressor import INERTIAL_NAMES

__all__ = ["FORMAT", "DriveCompensation", "IdentifiedModel", "ModelFile", "load_identified_model"]

FORMAT = "haptic-pin identified model 1"


@dataclass(frozen=True)
class DriveCompensation:
    """The identified drives as a controller uses them: the demand that makes the drives deliver
    tau to the mechanism, through its friction and the drives' gain error,

        tau_demand = (tau + c tanh(v / v_c) + b v) / G     [N m], per independent joint,

    with v the controller's velocity estimate and v_c the identified model's v_s unless widened
    (``sign_velocity`` of :meth:`IdentifiedModel.compensation`): a sharp sign turns encoder
    noise at rest into torque chatter, a wide one under-compensates slow motion; on the default
    session the identified v_s (1 mrad/s) gave the smallest open-loop force error.
    """

    gain: np.ndarray
    """G: true joint torque per commanded one [-], shape (n_ind,)."""
    coulomb: np.ndarray
    """c [N m], shape (n_ind,)."""
    viscous: np.ndarray
    """b [N m s/rad], shape (n_ind,)."""
    velocity: float
    """v_c [rad/s]."""

    def friction(self, v_ind: np.ndarray) -> np.ndarray:
        """c tanh(v / v_c) + b v [N m], the shape of v_ind ((n_ind,) or (N, n_ind))."""
        return self.coulomb * np.tanh(v_ind / self.velocity) + self.viscous * v_ind

    def __call__(self, tau_ind: np.ndarray, v_ind: np.ndarray) -> np.ndarray:
        """The demand for joint torques tau_ind at velocities v_ind (shapes (n_ind,) or (N, n_ind))."""
        return (tau_ind + self.friction(v_ind)) / self.gain

    def kernel_params(self, n_ind: int):
        """The compensation for the compiled loop (``haptic_pin._kernel.CompensationParams``,
        src/law_elements.hpp), each array on the ``n_ind`` joints."""
        return kernel_struct("CompensationParams", velocity=float(self.velocity),
                             **{k: np.broadcast_to(np.asarray(getattr(self, k), dtype=float), (n_ind,))
                                for k in ("gain", "coulomb", "viscous")})


@dataclass(frozen=True)
class IdentifiedModel:
    """What identification found (module docstring)."""

    names: tuple[str, ...]
    theta: np.ndarray
    """Standard parameters, shape (n_params,)."""
    joints: tuple[str, ...]
    gain: np.ndarray
    """Drive gains [-], shape (n_ind,)."""
    gain_sigma: np.ndarray
    """Their standard deviations [-], shape (n_ind,)."""
    friction_velocity: float
    base_names: tuple[str, ...] = ()
    theta_base: np.ndarray | None = None
    sigma_percent: np.ndarray | None = None
    urdf: str | None = None
    loops: str | None = None
    info: dict | None = None

    def _values(self, kind: str) -> np.ndarray:
        index = {n: i for i, n in enumerate(self.names)}
        return np.array([self.theta[index[f"{j}.{kind}"]] for j in self.joints])

    @property
    def coulomb(self) -> np.ndarray:
        """Coulomb friction per independent joint, at the joint [N m]."""
        return self._values("coulomb")

    @property
    def viscous(self) -> np.ndarray:
        """Viscous friction per independent joint, at the joint [N m s/rad]."""
        return self._values("viscous")

    @property
    def armature(self) -> np.ndarray:
        """Armature per independent joint [kg m^2]."""
        return self._values("armature")

    def mechanism(self, mech=None):
        """A :class:`Mechanism` with the identified inertias and armature.

        Args:
            mech: the mechanism of the same files to start from (default: rebuilt from ``urdf``
                and ``loops``).

        Raises:
            ModelError: the parameters do not match the mechanism's bodies and joints.
        """
        if mech is None:
            mech = Mechanism.from_urdf(self.urdf, loops=self.loops)
        out = mech.clone()
        model = out.model
        if tuple(out.independent_joints) != self.joints:
            raise ModelError(f"the identified model is of joints {self.joints}, not {out.independent_joints}")
        index = {n: i for i, n in enumerate(self.names)}

        for i in range(1, model.njoints):
            body = model.names[i]
            try:
                params = np.array([self.theta[index[f"{body}.{p}"]] for p in INERTIAL_NAMES])
            except KeyError:
                raise ModelError(f"the identified model has no parameters for body {body!r}") from None
            model.inertias[i] = pin.Inertia.FromDynamicParameters(params)
        model.armature[out.chain.idx_ind] = self.armature
        out.sync_backend()  # (the compiled kernel holds its own copy of the inertias)
        return out

    def compensation(self, sign_velocity: float = 0.0, coulomb: bool = True) -> DriveCompensation:
        """The identified drives for a control law (:class:`DriveCompensation`), its Coulomb
        velocity max(v_s, ``sign_velocity``) [rad/s].

        ``coulomb=False`` leaves the Coulomb term out. When the device moves under the law (the
        coupled mode, a real hand), a Coulomb term computed from the filtered, quantised velocity
        estimate lags the true velocity and feeds the hand-device resonance: on the default
        device even the TRUE friction, compensated so, turns the 3 s coupled open loop into a
        limit cycle (force RMS 1.7 / 4.7 N against 0.2 / 0.3 N without it; half of it is
        stable). In replay the hand imposes the motion and the full compensation is right.
        """
        return DriveCompensation(
            self.gain.copy(),
            self.coulomb if coulomb else np.zeros(len(self.joints)),
            self.viscous,
            max(self.friction_velocity, sign_velocity),
        )

    def to_dict(self) -> dict:
        out = {
            "format": FORMAT,
            "units": "SI: kg, m, s, rad, N m; inertial parameters about each body's joint frame origin",
            "urdf": self.urdf,
            "loops": self.loops,
            "independent_joints": list(self.joints),
            "friction_velocity": self.friction_velocity,
            "drive_gain": self.gain.tolist(),
            "drive_gain_sigma": self.gain_sigma.tolist(),
            "parameters": {n: float(v) for n, v in zip(self.names, self.theta)},
        }
        if self.theta_base is not None:
            out["base_parameters"] = [
                {"name": n, "value": float(v), "sigma_percent": float(s)}
                for n, v, s in zip(self.base_names, self.theta_base, self.sigma_percent)
            ]
        if self.info:
            out["info"] = self.info
        return out

    def write(self, folder: str | Path) -> Path:
        """Write ``model.json`` into ``folder`` (created); returns its path."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "model.json"
        path.write_text(json.dumps(self.to_dict(), indent=2))
        return path


_SigmaPercent = Annotated[float, Strict(), Field(ge=0)]
"""A relative standard deviation [%]: >= 0, inf for a parameter whose value is 0 (never NaN)."""


@record
class _BaseParameterEntry:
    name: Annotated[str, Strict(), Field(min_length=1, max_length=4096)]
    value: Real
    sigma_percent: _SigmaPercent


@record
class ModelFile:
    """The schema of ``model.json`` (module docstring): types, ranges and, checked by
    :func:`load_identified_model` after it, the physics (each body's ten inertial parameters a
    rigid body's, friction and armature >= 0, one drive gain per independent joint)."""

    format: Literal["haptic-pin identified model 1"]
    independent_joints: Annotated[tuple[Name, ...], Field(min_length=1, max_length=64)]
    friction_velocity: Positive
    """v_s [rad/s]."""
    drive_gain: tuple[Positive, ...]
    parameters: dict[Name, Real]
    """Standard parameters by name, SI."""
    units: str | None = None
    urdf: Name | None = None
    loops: Name | None = None
    drive_gain_sigma: tuple[NonNegative, ...] | None = None
    base_parameters: tuple[_BaseParameterEntry, ...] | None = None
    info: dict[str, Any] | None = None


_JOINT_PARAMETERS = ("armature", "coulomb", "viscous")
"""Per independent joint, >= 0: [kg m^2], [N m], [N m s/rad]."""


def _check_physics(raw: ModelFile, path: str) -> None:
    """A model file's physics (see :class:`ModelFile`); ModelError naming the dotted key."""
    n = len(raw.independent_joints)
    if len(set(raw.independent_joints)) != n:
        raise ModelError(f"{path}: independent_joints names a joint twice", path)
    for key in ("drive_gain", "drive_gain_sigma"):
        values = getattr(raw, key)
        if values is not None and len(values) != n:
            raise ModelError(f"{path}: {key} must hold {n} numbers (one per independent joint), got {len(values)}",
                             path)
    params = raw.parameters
    for joint in raw.independent_joints:
        for kind in _JOINT_PARAMETERS:
            key = f"{joint}.{kind}"
            if key not in params:
                raise ModelError(f"{path}: parameters.{key} is required", path)
            if params[key] < 0:
                raise ModelError(f"{path}: parameters.{key} must be >= 0, got {params[key]:g}", path)
    bodies = {}
    for name in params:
        body, _, kind = name.rpartition(".")
        if body and kind in INERTIAL_NAMES:
            bodies.setdefault(body, {})[kind] = params[name]
    for body, found in bodies.items():
        missing = [k for k in INERTIAL_NAMES if k not in found]
        if missing:
            raise ModelError(f"{path}: parameters.{body}.{missing[0]} is required (a body has ten)", path)
        p = np.array([found[k] for k in INERTIAL_NAMES])
        if not p[0] > 0:
            raise ModelError(f"{path}: parameters.{body}.m must be > 0 kg, got {p[0]:g}", path)
        # a rigid body's: its 4x4 pseudo-inertia positive semi-definite (Wensing, Kim & Slotine,
        # "Linear matrix inequalities for physically consistent inertial parameter
        # identification", IEEE RA-L 2018, Eq. 8): positive mass, moments >= 0 and each at most
        # the sum of the two others about the centre of mass
        inertia = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
        pseudo = np.zeros((4, 4))
        pseudo[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
        pseudo[:3, 3] = pseudo[3, :3] = p[1:4]
        pseudo[3, 3] = p[0]
        eig = np.linalg.eigvalsh(pseudo)
        if eig[0] < -1e-9 * max(abs(eig[-1]), 1e-300):
            raise ModelError(
                f"{path}: parameters of body {body!r} are not a rigid body's (pseudo-inertia not positive "
                f"semi-definite: smallest eigenvalue {eig[0]:.3g})",
                path,
            )


def load_identified_model(folder: str | Path) -> IdentifiedModel:
    """Read ``model.json`` from a folder written by :meth:`IdentifiedModel.write` (or the file),
    checked against :class:`ModelFile` and its physics before anything is computed.

    Raises:
        ModelError: missing, unreadable, not an identified model, or a value of the wrong type,
            out of range or physically impossible (the dotted key and the file named).
    """
    path = Path(folder)
    if path.is_dir():
        path = path / "model.json"
    path = str(path)
    data = load_tree(path, "the identified model", fmt="json", error=ModelError)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ModelError(f"{path} is not a haptic-pin identified model (format {FORMAT!r})", path)
    try:
        raw = validate(ModelFile, data, path)
    except ConfigError as exc:
        raise ModelError(str(exc), path) from None
    _check_physics(raw, path)
    n = len(raw.independent_joints)
    base = raw.base_parameters or ()
    return IdentifiedModel(
        names=tuple(raw.parameters),
        theta=np.array(list(raw.parameters.values()), dtype=float),
        joints=tuple(raw.independent_joints),
        gain=np.array(raw.drive_gain, dtype=float),
        gain_sigma=np.array(raw.drive_gain_sigma if raw.drive_gain_sigma is not None else [0.0] * n, dtype=float),
        friction_velocity=float(raw.friction_velocity),
        base_names=tuple(b.name for b in base),
        theta_base=np.array([b.value for b in base]) if base else None,
        sigma_percent=np.array([b.sigma_percent for b in base]) if base else None,
        urdf=raw.urdf,
        loops=raw.loops,
        info=raw.info,
    )
