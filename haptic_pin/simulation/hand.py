"""The hand of coupled mode: a mass-spring-damper in task space that holds the tool.

:class:`Hand` pulls the tool towards a :class:`HandReference` (the recorded motion, or a still
pose) with its spring and damper; its mass moves with the tool (the equations of motion are in
:mod:`.coupled`). :func:`coupled_hand` is the hand a config's coupled loop simulates: the
handle's mass plus the hand's (:mod:`haptic_pin.hands`, the published set).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..config import HandConfig
from ..hands import handle_mass, resolved_hand
from ..kernel_types import kernel_struct
from ..taskspace import PAPER_TASK

__all__ = ["Hand", "HandReference", "coupled_hand"]


@dataclass(frozen=True)
class Hand:
    """The user's hand as a diagonal mass-spring-damper on the task rows.

    Arrays of shape (n_task,): ``mass`` [kg on translation rows, kg m^2 on rotation rows: the
    diagonal inertia I_h in the tool frame], ``stiffness`` [N/m, N m/rad], ``damping`` [N s/m,
    N m s/rad]; for the paper's task [kg, kg, kg m^2 x 3] and so on. ``task``: the rows (default:
    the paper's five).
    """

    mass: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    task: object = PAPER_TASK

    @classmethod
    def from_config(cls, config: HandConfig, task=None) -> Hand:
        return cls(*(np.array(getattr(config, name), dtype=float) for name in ("mass", "stiffness", "damping")),
                   task or PAPER_TASK)

    def kernel_params(self):
        """The hand for the compiled loop (``haptic_pin._kernel.HandParams``, src/loop_params.hpp)."""
        return kernel_struct("HandParams", mass=self.mass, stiffness=self.stiffness, damping=self.damping)

    def spring(self, x_error: np.ndarray, velocity_error: np.ndarray) -> np.ndarray:
        """F_s = K_h x_err + B_h v_err: the arm's pull on the hand [N, N m], shape (5,)."""
        return self.stiffness * x_error + self.damping * velocity_error

    def gyroscopic(self, v_task: np.ndarray) -> np.ndarray:
        """g_h: omega x (I_h omega) on the rotation rows, 0 on the translations [N m], shape
        (n_task,); omega the angular velocity of the rotation rows (tool frame; 0 about a tool
        axis that is not a row, which then has no inertia either). Euler's equations."""
        task = self.task
        if task.is_paper:
            (wx, wy, wz), (ix, iy, iz) = v_task[2:].tolist(), self.mass[2:].tolist()
            return np.array([0.0, 0.0, (iz - iy) * wy * wz, (ix - iz) * wz * wx, (iy - ix) * wx * wy])
        out = np.zeros(task.n)
        if len(task.rotation) == 0:
            return out
        w, inertia = np.zeros(3), np.zeros(3)
        w[task.rotation_axes], inertia[task.rotation_axes] = v_task[task.rotation], self.mass[task.rotation]
        (wx, wy, wz), (ix, iy, iz) = w.tolist(), inertia.tolist()
        g = np.array([(iz - iy) * wy * wz, (ix - iz) * wz * wx, (iy - ix) * wx * wy])
        out[task.rotation] = g[task.rotation_axes]
        return out

    def pose_error(self, p_ref: np.ndarray, r_ref: np.ndarray, position: np.ndarray, rotation: np.ndarray):
        """x_err on the task rows: p_ref - axis . p on the translations [m] (p_ref: the reference's
        translation coordinates), log3(R^T R_ref) about the rotation rows' tool axes [rad]."""
        task = self.task
        if task.is_paper:
            return np.concatenate((p_ref - position[:2], pin.log3(rotation.T @ r_ref)))
        out = np.empty(task.n)
        out[task.translation] = p_ref - task.translation_coordinates(position)
        if len(task.rotation):
            out[task.rotation] = pin.log3(rotation.T @ r_ref)[task.rotation_axes]
        return out

    def reference_rotation(self, reference, t: float) -> np.ndarray:
        """The reference orientation at t [s] into the period: turned at its angular velocity."""
        task = self.task
        if task.is_paper:
            return reference.rotation @ pin.exp3(reference.velocity[2:] * t)
        if len(task.rotation) == 0:
            return reference.rotation
        w = np.zeros(3)
        w[task.rotation_axes] = reference.velocity[task.rotation]
        return reference.rotation @ pin.exp3(w * t)


@dataclass(frozen=True)
class HandReference:
    """Where the hand pulls the tool over one control period [t_k, t_k+1]: the tool point [m]
    (shape (2,)) and task velocity (shape (5,)) at both ends (linearly interpolated), the
    orientation at t_k (shape (3, 3), turned at the angular velocity of t_k)."""

    position: np.ndarray
    position_next: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    velocity_next: np.ndarray

    @classmethod
    def still(cls, position: np.ndarray, rotation: np.ndarray, n_task: int = 5) -> HandReference:
        """A hand holding still at a tool point (its translation coordinates: shape (2,) for the
        paper's task) and orientation; ``n_task`` task rows."""
        zero = np.zeros(n_task)
        return cls(position, position, rotation, zero, zero)




def coupled_hand(config, task) -> Hand:
    """The :class:`Hand` the coupled loop simulates: its mass the handle's plus the hand's
    (everything rigidly beyond the sensor, :mod:`haptic_pin.hands`), the hand's spring and damper."""
    mass, stiffness, damping = resolved_hand(config.hand, task)
    return Hand(handle_mass(config.device, task) + mass, stiffness, damping, task)
