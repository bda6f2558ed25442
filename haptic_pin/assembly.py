"""The closed chain's assembly, checked when it is built: the mobility (nv minus the loops'
independent constraint rows) against the declared independent joints, the motions the loops leave
free when there are too few, the passive block's rank when the set is invalid; and the pivot ratio
of the passive block's LU factors, whose sign is the assembly mode and whose size is the distance
to a singular configuration. Used by :class:`haptic_pin.kinematics.ClosedChain`; each function takes
that chain as ``chain`` (not imported here: this module stands below kinematics).

Shapes as there: J_c (n_c, nv), samples of it (K, n_c, nv) [m, rad per rad or m].
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import lu_factor
from scipy.linalg.lapack import dgesv

from .exceptions import MobilityError
from .loop_constraints import stacked_residual_jacobian

__all__ = ["check_independent", "closed_near_neutral", "free_motions", "neg_inv_det", "pivot_ratio", "pivot_ratios"]


def closed_near_neutral(chain) -> np.ndarray | None:
    """J_c at a closed configuration found from the neutral one by least-squares Newton on all
    passive coordinates (the declared set may not be solvable), or None."""
    model, q = chain.model, pin.neutral(chain.model)
    for _ in range(chain.max_iterations):
        pin.computeJointJacobians(model, chain.data, q)
        residual, jacobian = (chain.rows.T @ x for x in stacked_residual_jacobian(model, chain.data, chain.loops))
        if np.linalg.norm(residual) < 1e-10:
            return jacobian
        step = np.linalg.lstsq(jacobian[:, chain.idx_pas], residual, rcond=None)[0]
        largest = np.linalg.norm(step)
        q = chain.move_passive(q, -(step if largest < 0.5 else step * (0.5 / largest)))
    return None


def free_motions(chain, samples: np.ndarray) -> list[tuple[str, ...]]:
    """The motions that the loops leave free with the declared independent joints held: the
    null space of [J_c; E_ind] (E_ind picks the independent velocities) at a closed
    configuration (else at the sampled one of largest rank: a motion that only closed loops
    leave free, such as two half-joints' common spin, shows at a closed configuration only),
    one group of joint names per basis motion (the joints it moves, largest first), after a
    reduction that makes the motions as local as it can (row echelon form of the basis)."""
    closed = closed_near_neutral(chain) if chain.n_constraints else None
    jac_c = chain.rows.T @ samples if closed is None else closed[None]  # (K, n_c, nv)
    nv = chain.model.nv
    select = np.zeros((len(chain.idx_ind), nv))
    select[np.arange(len(chain.idx_ind)), chain.idx_ind] = 1.0
    best = None
    for jac in jac_c:
        _, sing, vt = np.linalg.svd(np.vstack((jac, select)))
        rank = int(np.sum(sing > 1e-9 * max(sing[0] if len(sing) else 0.0, 1e-300)))
        null = vt[rank:]
        if best is None or len(null) < len(best):
            best = null
    if best is None or not len(best):
        return []
    # reduce the basis (Gauss-Jordan on its columns) so each motion involves few joints
    basis = best.copy()
    pivots = []
    for k in range(len(basis)):
        column = int(np.argmax(np.abs(basis[k:]).max(axis=0) * (~np.isin(np.arange(nv), pivots))))
        row = k + int(np.argmax(np.abs(basis[k:, column])))
        basis[[k, row]] = basis[[row, k]]
        basis[k] /= basis[k, column]
        for other in range(len(basis)):
            if other != k:
                basis[other] -= basis[other, column] * basis[k]
        pivots.append(column)
    groups = []
    for motion in basis:
        size = np.abs(motion)
        moved = [int(i) for i in np.argsort(-size) if size[i] > 1e-6 * size.max()]
        names = []
        for i in moved:
            if chain.joint_of_dof[i] not in names:
                names.append(chain.joint_of_dof[i])
        groups.append(tuple(names))
    return groups


def check_independent(chain, names: tuple[str, ...], samples: np.ndarray) -> None:
    """The declared independent joints against the mobility, and as a valid set: the block of
    J_c over the passive joints must be invertible at the sampled configurations (generic
    rank n_pas), else the loops cannot solve them.

    Raises:
        MobilityError: too few (naming the joints whose motion no loop constrains with the
            declared ones held, and the choices), too many, or an invalid set.
    """
    model, n_pas, mobility = chain.model, len(chain.idx_pas), chain.mobility
    by_v = dict(enumerate(chain.joint_of_dof))
    if len(names) < mobility:
        groups = free_motions(chain, samples)
        free = "; ".join(" + ".join(group) for group in groups) or "?"
        raise MobilityError(
            f"too few independent joints: {len(names)} declared ({', '.join(names)}) but the mechanism's "
            f"mobility is {mobility} (nv {model.nv} minus the loops' {chain.n_constraints} independent "
            f"constraints): with them held, no loop constrains the motion of {free}; declare one joint of each "
            "such motion independent, fix one of them (robot.yaml joint_type FIXED), or cut the loop at a hinge "
            '(kind = "hinge": a frame loop between the frames of two revolute half-joints leaves them a common '
            "spin)",
            mobility,
            names,
            unconstrained=tuple(groups),
        )
    if len(names) > mobility:
        raise MobilityError(
            f"too many independent joints: {len(names)} declared ({', '.join(names)}) but the mechanism's "
            f"mobility is {mobility} (nv {model.nv} minus the loops' {chain.n_constraints} independent constraints)",
            mobility,
            names,
        )
    if not n_pas:
        return
    blocks = (chain.rows.T @ samples)[:, :, chain.idx_pas]  # (K, n_c, n_pas)
    sing = np.linalg.svd(blocks, compute_uv=False)
    ranks = (sing > 1e-9 * np.maximum(sing[:, :1], 1e-300)).sum(axis=1)
    if ranks.max() == n_pas:
        return
    # the passive joints whose columns add nothing at the best sample (greedy, in order)
    block, kept, unsolvable = blocks[int(ranks.argmax())], [], []
    for j in range(n_pas):
        trial = block[:, kept + [j]]
        s_trial = np.linalg.svd(trial, compute_uv=False)
        if int(np.sum(s_trial > 1e-9 * max(s_trial[0], 1e-300))) == len(kept) + 1:
            kept.append(j)
        elif by_v[int(chain.idx_pas[j])] not in unsolvable:
            unsolvable.append(by_v[int(chain.idx_pas[j])])
    raise MobilityError(
        f"the independent joints {', '.join(names)} are not a valid set: the loops cannot solve the passive "
        f"joint(s) {', '.join(unsolvable)} from them (the passive block of the constraint Jacobian is singular); "
        "declare another set",
        mobility,
        names,
        unsolvable,
    )


def neg_inv_det(jacobian: np.ndarray, columns: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Minus the inverse (what every caller needs) and the signed pivot ratio of the square block
    jacobian[:, columns] (:func:`pivot_ratio`); the inverse is None when the block is singular."""
    block = jacobian[:, columns]
    n = len(columns)
    lu, piv, inverse, info = dgesv(block, -np.eye(n))
    return (None if info != 0 else inverse), pivot_ratio(lu, piv)


def pivot_ratio(lu: np.ndarray, piv: np.ndarray) -> float:
    """sign(det B) min_i |U_ii| / max_i |U_ii| of the LU factors of a square block B (LAPACK's
    getrf, 0-based pivots as scipy returns them): its sign is the assembly mode, its size (in [0, 1]) how far B is from
    singular whatever the units and the number of passive joints (a determinant of n columns of
    size ~0.1 m is ~0.1^n: a closure of 36 passive coordinates read as singular by it)."""
    diagonal = np.abs(np.diagonal(lu))
    if not len(diagonal):
        return 1.0
    sign = np.prod(np.sign(np.diagonal(lu))) * (-1.0) ** int(np.sum(piv != np.arange(len(piv))))
    largest = diagonal.max()
    return float(sign * (diagonal.min() / largest if largest > 0.0 else 0.0))


def pivot_ratios(blocks: np.ndarray) -> np.ndarray:
    """:func:`pivot_ratio` of a stack of square blocks (N, n, n), shape (N,)."""
    return np.array([pivot_ratio(*lu_factor(block, check_finite=False)) for block in blocks])
