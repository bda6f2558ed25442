"""The chain's states along N samples (:meth:`StatesAlong.states`): the closure of each sample
(one after the other, warm-started, or all from given guesses with the assembly mode checked over
the stack), then S, the drift and the task Jacobian for the whole stack at once. A mixin of
:class:`haptic_pin.kinematics.ClosedChain` (the notation is that module's: q (N, nq), S (N, nv,
n_ind), J (N, n_task, n_ind)).
"""

from __future__ import annotations

import numpy as np

from .assembly import pivot_ratios
from .exceptions import AssemblyModeError, LoopClosureError
from .states import ChainStates

__all__ = ["StatesAlong"]


class StatesAlong:
    """The stacked states of a chain (its ``close``, ``_newton``, ``_velocity_pass`` and
    ``_tool_jacobians`` at each sample)."""

    def states(
        self, q_ind: np.ndarray, v_ind: np.ndarray, q_guess: np.ndarray | None = None, progress=None
    ) -> ChainStates:
        """:meth:`state` (without Jdot v_ind) along a sequence of N states. The per-sample work
        is Pinocchio's passes and the closure; the products are done once for the whole stack.

        Args:
            q_ind: independent coordinates, shape (N, n_ind).
            v_ind: independent velocities, shape (N, n_ind).
            q_guess: full configurations near the solutions, shape (N, nq) (e.g. the closed
                configurations of a nearby motion): the loops of all samples are then closed
                together, Newton's iteration run on the stack. Without it, sample after sample,
                each warm-started from the last (:meth:`close`).
            progress: optional callable(n_done), called after the closure and at the end
                with the samples done since the last call (a progress bar).

        Raises:
            LoopClosureError: a loop cannot close, or closes in the other assembly mode or at
                a singular configuration (the message names the first such sample).
        """
        n, nv, n_c, n_pas = len(q_ind), self.model.nv, self.n_constraints, self._n_pas
        nq = self.model.nq
        placements, frame = self.data.oMf, self.tool_frame
        jac_c = np.zeros((n, n_c, nv))
        task = self.task
        jac_tree, position, rotation = np.empty((n, task.n, nv)), np.empty((n, 3)), np.empty((n, 3, 3))

        def keep_tool_terms(k):  # at a configuration just closed, its joint Jacobians in self.data
            jac_world, jac_local = self._tool_jacobians()
            jac_tree[k] = task.rows_of(np.concatenate((jac_world[:3], jac_local[3:])))
            placement = placements[frame]
            position[k], rotation[k] = placement.translation, placement.rotation

        if q_guess is None:
            q_all = np.empty((n, nq))
            for k in range(n):
                try:
                    q_all[k] = self.close(q_ind[k])
                except LoopClosureError as exc:
                    raise type(exc)(f"{exc.reason} at sample {k}", exc.residual, exc.iterations) from None
                jac_c[k] = self._jacobian_c
                keep_tool_terms(k)
        else:
            q_all = self._close_stack(q_ind, q_guess, jac_c, keep_tool_terms)
        if progress is not None:
            progress(n // 2)
        # S = [I; S_pas] with J_c,pas S_pas = -J_c,ind; the drift Sdot v_ind = -(J_c,pas)^-1 Jdot_c v
        S = np.broadcast_to(self._S_template, (n, nv, self.n_ind)).copy()
        if n_pas:
            jac_pas = jac_c[:, :, self.idx_pas]
            neg_inv = -np.linalg.inv(jac_pas)
            S[:, self.idx_pas] = neg_inv @ jac_c[:, :, self.idx_ind]
        v_all = np.einsum("kij,kj->ki", S, v_ind)
        drift = np.zeros((n, nv))
        if n_pas:
            jdot_v = np.empty((n, n_c))
            for k in range(n):
                jdot_v[k] = self._velocity_pass(q_all[k], v_all[k])
            drift[:, self.idx_pas] = np.einsum("kij,kj->ki", neg_inv, jdot_v)
        if progress is not None:
            progress(n - n // 2)
        return ChainStates(q_all, v_all, S, drift, jac_tree @ S, position, rotation)

    def _close_stack(self, q_ind, q_guess, jac_c, keep_tool_terms) -> np.ndarray:
        """:meth:`_newton` on each sample of a stack from its guess, the assembly mode checked
        over the stack. Fills ``jac_c`` (N, n_c, nv) at the solutions, calls
        ``keep_tool_terms(k)`` there, keeps the last sample as the warm start; returns the
        closed configurations (N, nq)."""
        n, pas = len(q_ind), self.idx_pas
        q_all = np.array(q_guess, dtype=np.float64)
        for k in range(n):
            self._set_independent(q_all[k], q_ind[k])
        if n == 0:
            return q_all
        residual = np.zeros((n, self.n_constraints))
        for k in range(n):
            try:
                q_all[k] = self._newton(q_ind[k], q_all[k], check=False)
            except LoopClosureError as exc:
                raise type(exc)(f"{exc.reason} at sample {k}", exc.residual, exc.iterations) from None
            residual[k], jac_c[k] = self._residual, self._jacobian_c
            keep_tool_terms(k)
        if self._n_pas:
            det = pivot_ratios(jac_c[:, :, pas])
            bad = np.flatnonzero((np.abs(det) < 1e-12) | (np.sign(det) != (self._mode_sign or np.sign(det[0]))))
            if len(bad):
                k = int(bad[0])
                singular = abs(det[k]) < 1e-12
                kind = "at a singular configuration" if singular else "in the other assembly mode"
                error = LoopClosureError if singular else AssemblyModeError
                raise error(f"the loop closes {kind} at sample {k}", float(np.linalg.norm(residual[k])), 0)
        self.close(q_ind[-1], q_all[-1])  # the last sample becomes the warm start (and fixes the mode if unset)
        return q_all
