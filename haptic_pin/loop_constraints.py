"""The loop constraints of a closed chain cut into a tree: two frames that must coincide
(:class:`PointLoop`, 3 rows [m]), coincide as frames (:class:`FrameLoop`, 6 rows [m; rad]: log6
of the relative placement) or share an origin and one axis (:class:`HingeLoop`, 5 rows), built
from the sidecar's loops (:func:`build_loops`); their stacked residual and Jacobian; and the
independent rows of the stack (:func:`constraint_rows`: rows that constrain nothing, such as a
planar loop's out-of-plane rows, found numerically and dropped). Re-exported by
:mod:`haptic_pin.model`. Frames: WORLD for positions, the loop frames' LOCAL for rotations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .exceptions import LoopError, ModelError
from .sidecar import LOOP_KINDS, LoopSpec, MechanismSpec

__all__ = [
    "ROW_TOLERANCE",
    "FrameLoop",
    "HingeLoop",
    "PointLoop",
    "body_frame_id",
    "build_loops",
    "constraint_rows",
    "hinge_basis",
    "random_configuration",
    "stacked_residual_jacobian",
]


def body_frame_id(model: pin.Model, link: str, source: str | None) -> int:
    """Frame id of URDF link ``link`` (a BODY frame in Pinocchio).

    Raises:
        ModelError: no such link.
    """
    if not model.existFrame(link, pin.FrameType.BODY):
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise ModelError(f"link '{link}' is not a link of the URDF (links: {', '.join(links)})", source)
    return model.getFrameId(link, pin.FrameType.BODY)


def _loop_frame(model: pin.Model, loop: LoopSpec, name: str, index: int, source: str | None) -> pin.Frame:
    """The Pinocchio frame of one side of a loop (a link, or any frame by name)."""
    if not loop.frames:
        try:
            return model.frames[body_frame_id(model, name, source)]
        except ModelError as exc:
            raise LoopError(f"loop {index} ({loop.link_a} = {loop.link_b}): {exc}", source, index) from None
    if not model.existFrame(name):
        raise LoopError(
            f"loop {index} ({loop.link_a} = {loop.link_b}): '{name}' is not a frame of the URDF "
            f"(frames: {', '.join(f.name for f in model.frames[1:])})",
            source,
            index,
        )
    return model.frames[model.getFrameId(name)]


@dataclass
class PointLoop:
    """A point loop (3 rows) as a Pinocchio point-anchor constraint.

    Its residual is the position of side b's origin minus side a's, expressed in side a's frame
    [m], shape (3,); its Jacobian (3, nv) is Pinocchio's (exact: the derivative of the residual).
    """

    spec: LoopSpec
    constraint: object  # pinocchio.PointAnchorConstraintModel
    data: object  # its constraint data
    size = 3

    @property
    def sides(self) -> tuple[int, pin.SE3, int, pin.SE3]:
        """(joint of side a, placement of a in that joint, joint of side b, placement of b)."""
        c = self.constraint
        return int(c.joint1_id), c.joint1_placement, int(c.joint2_id), c.joint2_placement

    def residual_jacobian(self, model, data, residual: np.ndarray, jacobian: np.ndarray) -> None:
        """Fill residual (3,) [m] and Jacobian (3, nv) at the configuration whose placements and
        joint Jacobians are in ``data`` (after ``computeJointJacobians``)."""
        self.constraint.calc(model, data, self.data)
        residual[:] = self.data.constraint_position_error
        jacobian[:] = self.constraint.jacobian(model, data, self.data)

    def drift(self, model, data, out: np.ndarray) -> None:
        """Jdot v (3,) [m/s^2] after ``forwardKinematics(q, v, 0)`` (v tangent to the loop)."""
        self.constraint.calc(model, data, self.data)
        out[:] = self.data.constraint_acceleration_error


@dataclass
class FrameLoop:
    """A frame loop (6 rows): frames a and b coincide, position and orientation.

    Residual: r = log6(aMb) [m; rad], shape (6,), with aMb = (oMa)^-1 oMb the placement of
    frame b in frame a; linear part first (close to the position of b's origin in a, as for a
    point loop), then the rotation vector of aMb. The value of Pinocchio's
    ``FrameAnchorConstraintModel.constraint_position_error`` (and of its CONTACT_6D constraint).

    Jacobian (6, nv), exact at every q (Pinocchio's anchor Jacobian omits Jlog6):
        dr/dq = Jlog6(aMb) (J_b - bXa J_a),
    with J_a, J_b the LOCAL Jacobians of frames a and b (twists in their own frames) and bXa the
    action matrix of bMa: the velocity of b relative to a in frame b's LOCAL coordinates (at
    closure frame b is frame a). Drift, after ``forwardKinematics(q, v, 0)`` with J v = 0:
        Jdot v = Jlog6(aMb) (a_b - bXa a_a),
    the LOCAL spatial accelerations of the frames (the terms in the relative twist vanish).
    """

    spec: LoopSpec
    joint1_id: int
    joint1_placement: pin.SE3
    joint2_id: int
    joint2_placement: pin.SE3
    size = 6

    @property
    def sides(self) -> tuple[int, pin.SE3, int, pin.SE3]:
        """(joint of side a, placement of a in that joint, joint of side b, placement of b)."""
        return self.joint1_id, self.joint1_placement, self.joint2_id, self.joint2_placement

    def _relative(self, data) -> pin.SE3:
        """aMb from the joint placements in ``data``."""
        oMa = data.oMi[self.joint1_id] * self.joint1_placement
        oMb = data.oMi[self.joint2_id] * self.joint2_placement
        return oMa.actInv(oMb)

    def residual_jacobian(self, model, data, residual: np.ndarray, jacobian: np.ndarray) -> None:
        """Fill residual (6,) [m; rad] and Jacobian (6, nv) (after ``computeJointJacobians``)."""
        aMb = self._relative(data)
        residual[:] = pin.log6(aMb).vector
        local = pin.ReferenceFrame.LOCAL
        jac_b = np.zeros((6, model.nv))
        if self.joint2_id:
            jac_b = self.joint2_placement.inverse().action @ pin.getJointJacobian(model, data, self.joint2_id, local)
        if self.joint1_id:
            jac_a = self.joint1_placement.inverse().action @ pin.getJointJacobian(model, data, self.joint1_id, local)
            jac_b = jac_b - aMb.inverse().action @ jac_a
        jacobian[:] = pin.Jlog6(aMb) @ jac_b

    def drift(self, model, data, out: np.ndarray) -> None:
        """Jdot v (6,) after ``forwardKinematics(q, v, 0)`` (v tangent to the loop)."""
        aMb = self._relative(data)
        acc_a = self.joint1_placement.actInv(data.a[self.joint1_id])
        acc_b = self.joint2_placement.actInv(data.a[self.joint2_id])
        out[:] = pin.Jlog6(aMb) @ (acc_b.vector - aMb.actInv(acc_a).vector)


def _skew(x: np.ndarray) -> np.ndarray:
    """[x]_x, shape (3, 3): [x]_x y = x cross y."""
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def hinge_basis(axis) -> np.ndarray:
    """(n1, n2, u) as rows, shape (3, 3), orthonormal and right-handed: u the unit hinge axis, n1
    the component normal to u of the coordinate axis least aligned with it (z -> n1 = x, n2 = y)."""
    u = np.asarray(axis if axis is not None else (0.0, 0.0, 1.0), dtype=float)
    u = u / np.linalg.norm(u)
    e = np.eye(3)[int(np.argmin(np.abs(u)))]
    n1 = e - (e @ u) * u
    n1 /= np.linalg.norm(n1)
    return np.array([n1, np.cross(u, n1), u])


@dataclass
class HingeLoop(FrameLoop):
    """A hinge loop (5 rows): the origins of frames a and b coincide and the two frames keep one
    common axis u (the same coordinates in both frames), about which they may turn: a revolute
    joint cut out of the tree.

    Residual r (5,): the position of b's origin in frame a [m] (a point loop's), then
    [n1 . (aRb u), n2 . (aRb u)] [-], the components of b's axis, seen in frame a, normal to a's
    (n1, n2, u the rows of :func:`hinge_basis`).

    With xi = J_rel v (J_rel = J_b - bXa J_a, the relative twist of b in b's LOCAL coordinates,
    as :class:`FrameLoop`) and d(aMb)/dt = aMb xi^:
        Jacobian (5, nv):  [aRb J_rel,lin;  -N aRb [u]_x J_rel,ang]  (N = (n1, n2) as rows),
    exact at every q; the drift Jdot v, after ``forwardKinematics(q, v, 0)`` (any v):
        [aRb (xi_ang x xi_lin + xidot_lin);  N aRb (xi_ang x (xi_ang x u) + xidot_ang x u)],
        xidot = a_b - bXa a_a + xi x (bXa v_a)   (LOCAL spatial velocities and accelerations),
    where the relative twist need not vanish (the turn about u).
    """

    basis: np.ndarray = field(default_factory=lambda: hinge_basis(None))
    size = 5

    def _relative_jacobian(self, model, data) -> np.ndarray:
        """J_rel = J_b - bXa J_a, shape (6, nv) (after ``computeJointJacobians``)."""
        aMb = self._relative(data)
        local = pin.ReferenceFrame.LOCAL
        jac = np.zeros((6, model.nv))
        if self.joint2_id:
            jac = self.joint2_placement.inverse().action @ pin.getJointJacobian(model, data, self.joint2_id, local)
        if self.joint1_id:
            jac_a = self.joint1_placement.inverse().action @ pin.getJointJacobian(model, data, self.joint1_id, local)
            jac = jac - aMb.inverse().action @ jac_a
        return jac

    def residual_jacobian(self, model, data, residual: np.ndarray, jacobian: np.ndarray) -> None:
        """Fill residual (5,) [m; -] and Jacobian (5, nv) (after ``computeJointJacobians``)."""
        aMb = self._relative(data)
        rotation, u = aMb.rotation, self.basis[2]
        residual[:3] = aMb.translation
        residual[3:] = self.basis[:2] @ (rotation @ u)
        jac = self._relative_jacobian(model, data)
        jacobian[:3] = rotation @ jac[:3]
        jacobian[3:] = -(self.basis[:2] @ rotation @ _skew(u)) @ jac[3:]

    def drift(self, model, data, out: np.ndarray) -> None:
        """Jdot v (5,) after ``forwardKinematics(q, v, 0)``."""
        aMb = self._relative(data)
        vel_a_in_b = aMb.actInv(self.joint1_placement.actInv(data.v[self.joint1_id]))
        xi = self.joint2_placement.actInv(data.v[self.joint2_id]) - vel_a_in_b
        acc_a = self.joint1_placement.actInv(data.a[self.joint1_id])
        xi_dot = self.joint2_placement.actInv(data.a[self.joint2_id]) - aMb.actInv(acc_a) + xi.cross(vel_a_in_b)
        rotation, u, w = aMb.rotation, self.basis[2], xi.angular
        out[:3] = rotation @ (np.cross(w, xi.linear) + xi_dot.linear)
        out[3:] = self.basis[:2] @ (rotation @ (np.cross(w, np.cross(w, u)) + np.cross(xi_dot.angular, u)))


ROW_TOLERANCE = 1e-9
"""Rank tolerance of the loop constraints: singular values below ROW_TOLERANCE times the largest
(of the Jacobians stacked over the sampled configurations) count as zero."""


def build_loops(model: pin.Model, spec: MechanismSpec) -> list[PointLoop | FrameLoop | HingeLoop]:
    """Create the loops of ``spec.loops``: a :class:`PointLoop`, :class:`FrameLoop` or
    :class:`HingeLoop` each.

    Raises:
        LoopError (a ModelError): a loop names a link or frame that does not exist, or both of its
            sides are on one rigid body.
    """
    loops = []
    for index, loop in enumerate(spec.loops):
        if loop.kind not in LOOP_KINDS:
            raise LoopError(
                f'loop {index}: kind must be "point", "frame" or "hinge", got {loop.kind!r}', spec.path, index
            )
        frame_a = _loop_frame(model, loop, loop.link_a, index, spec.path)
        frame_b = _loop_frame(model, loop, loop.link_b, index, spec.path)
        if frame_a.parentJoint == frame_b.parentJoint:
            raise LoopError(f"loop {loop.link_a} = {loop.link_b}: both sides are on one rigid body", spec.path, index)
        sides = (frame_a.parentJoint, frame_a.placement, frame_b.parentJoint, frame_b.placement)
        if loop.kind == "point":
            constraint = pin.PointAnchorConstraintModel(model, *sides)
            loops.append(PointLoop(loop, constraint, constraint.createData()))
        elif loop.kind == "frame":
            loops.append(FrameLoop(loop, int(sides[0]), pin.SE3(sides[1]), int(sides[2]), pin.SE3(sides[3])))
        else:
            placements = (int(sides[0]), pin.SE3(sides[1]), int(sides[2]), pin.SE3(sides[3]))
            loops.append(HingeLoop(loop, *placements, basis=hinge_basis(loop.axis)))
    return loops


def stacked_residual_jacobian(model, data, loops) -> tuple[np.ndarray, np.ndarray]:
    """All rows of all loops: residual (n_rows,) and Jacobian (n_rows, nv), loop after loop, at
    the configuration whose joint Jacobians are in ``data``."""
    n_rows = sum(loop.size for loop in loops)
    residual, jacobian = np.empty(n_rows), np.empty((n_rows, model.nv))
    row = 0
    for loop in loops:
        loop.residual_jacobian(model, data, residual[row : row + loop.size], jacobian[row : row + loop.size])
        row += loop.size
    return residual, jacobian


def random_configuration(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    """A configuration with each coordinate uniform in [-pi, pi] (a vector space), or
    ``integrate(neutral, v)`` with v uniform in [-pi, pi]^nv (otherwise), shape (nq,)."""
    if model.nq == model.nv:
        return rng.uniform(-np.pi, np.pi, model.nq)
    return pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))


def constraint_rows(model: pin.Model, loops, n_samples: int = 8, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The independent rows of the stack of all loops' constraints, found numerically.

    The Jacobians of all loops' rows (3 per point loop, 6 per frame loop, 5 per hinge; n_rows in
    all) are stacked over ``n_samples`` random configurations (seeded, each joint coordinate in
    [-pi, pi]; on a configuration space that is not a vector, ``integrate(neutral, v)`` with each
    velocity coordinate in [-pi, pi]). The
    directions w of the stacked residual with w^T J(q) = 0 at every sample (singular values of
    [J(q_1) ... J(q_K)] below :data:`ROW_TOLERANCE` times the largest) constrain nothing: w^T r is
    constant (e.g. a planar loop's out-of-plane rows). The rows kept are an orthonormal basis of
    the others, the coordinate rows themselves when they span them (the usual planar loop: its
    in-plane rows). Then n_c = rank and the mobility is nv - n_c.

    Returns:
        rows (n_rows, n_c), orthonormal columns: the residual used is rows^T r, the Jacobian
        rows^T J; and the sampled Jacobians (n_samples, n_rows, nv).

    Raises:
        LoopError (a ModelError): the loops are redundant only configuration by configuration
            (each sample's Jacobian has a lower rank than the rows kept): an overconstrained
            declaration that no fixed choice of rows can reduce.
    """
    n_rows = sum(loop.size for loop in loops)
    if n_rows == 0:
        return np.zeros((0, 0)), np.zeros((n_samples, 0, model.nv))
    rng = np.random.default_rng(seed)
    data = model.createData()
    samples = np.empty((n_samples, n_rows, model.nv))
    for k in range(n_samples):
        q = random_configuration(model, rng)
        pin.computeJointJacobians(model, data, q)
        samples[k] = stacked_residual_jacobian(model, data, loops)[1]
    u, sing, _ = np.linalg.svd(np.hstack(list(samples)))
    rank = int(np.sum(sing > ROW_TOLERANCE * max(sing[0], 1e-300)))
    rows = u[:, :rank].copy()
    # prefer the coordinate rows when they span the same directions: then the rows are a
    # selection of the residual's components, not a product
    axes = [i for i in range(n_rows) if np.linalg.norm(rows[i]) > 1.0 - 1e-9]
    if len(axes) == rank:
        rows = np.eye(n_rows)[:, axes]
    per_sample = max(
        (int(np.sum(s > ROW_TOLERANCE * max(s[0], 1e-300))) for s in np.linalg.svd(rows.T @ samples, compute_uv=False)),
        default=0,
    )
    if rank and per_sample < rank:
        raise LoopError(
            f"the loops' {rank} independent constraint rows have rank {per_sample} at every sampled configuration: "
            "they are redundant in a configuration-dependent way (an overconstrained loop declaration); "
            "declare fewer loops or point loops instead of frame loops",
            None,
            None,
        )
    return rows, samples
