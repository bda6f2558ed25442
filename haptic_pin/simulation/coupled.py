"""Coupled mode: the hand holds the tool, the device's constrained dynamics are integrated.

The hand (:class:`Hand`) is a mass-spring-damper in task space that pulls the tool towards a
reference (the recorded motion, or a still pose); its mass moves with the tool. With the task
velocity v_t = J v_ind (world [xdot, ydot], tool-frame angular velocity omega) the equations of
motion of device + hand, in the independent coordinates, are

    (M_ind + J^T M_h J) a = tau_drive - tau_friction - h_ind + J^T (F_s - M_h Jdot v - g_h),
    F_s = K_h [x_ref - x; log3(R^T R_ref)] + B_h (v_ref - v_t),
    g_h = [0, 0, omega x (I_h omega)]       (Euler's equations of the hand's rotational inertia),
    F_T = M_h (J a + Jdot v) + g_h - F_s    (the wrench the device applies to the hand).

One control period (:meth:`CoupledLoop.step`) is: the tick (encoders and the last sensor reading
in, the law's torque out, through the drives: saturated, true gains) and ``substeps`` physics
steps with that torque held (zero-order hold): RK4 on the dynamics without friction, the
friction (its Coulomb slope is steep near zero speed) by backward Euler solved to convergence
(:meth:`CoupledLoop.friction_step`). The
instruments sample at the period's end: the sensor reads the wrench there, exact encoders pass
the acceleration there. :class:`CoupledLoop` keeps every state of this loop explicit
(:meth:`~CoupledLoop.state_vector`), so the stability analysis linearises exactly the map that
the simulation iterates (:mod:`haptic_pin.stability.predictive`).

This is the reference; :mod:`.kernel_loop` is its compiled twin (the same tick and physics in
C++, tested equal period by period), which :func:`~haptic_pin.simulation.simulate` runs when
the law and its options are covered there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv

from ..config import HandConfig
from ..exceptions import LoopClosureError
from ..hands import handle_mass, resolved_hand
from ..integrators import rk4_step
from ..taskspace import PAPER_TASK
from .device import Drives, ForceSensor, JointEstimator

__all__ = ["CoupledLoop", "Hand", "HandReference", "coupled_hand"]

_FRICTION_ITERATIONS = 50
_FRICTION_TOLERANCE = 1e-10
"""The friction step's Newton stops after a step below this times the friction velocity v_s."""
_FRICTION_NEWTON_REGION = 1e-3
"""Below this times v_s a Newton step is taken whole (no line search)."""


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


class CoupledLoop:
    """The coupled control loop with every state explicit: device, encoders, sensor, law.

    Args:
        controller: the law (``command``, ``reset``; see :mod:`haptic_pin.control`), holding the
            controller's model ``controller.mech``.
        true_mech: the simulated device.
        drives, estimator, sensor: the device's instruments (:mod:`.device`).
        hand: :class:`Hand`.
        period: control period T [s]. substeps: physics steps per period.
    """

    def __init__(self, controller, true_mech, drives: Drives, estimator: JointEstimator, sensor: ForceSensor,
                 hand: Hand, period: float, substeps: int):
        self.controller, self.true_mech = controller, true_mech
        self.drives, self.estimator, self.sensor, self.hand = drives, estimator, sensor, hand
        self.period, self.substeps = period, int(substeps)
        self.dt = period / self.substeps
        self.n = true_mech.n_ind
        self._diagonal = np.diag_indices(self.n)
        self.delay = int(getattr(drives, "delay", 0))
        self._pending = []  # the commands computed but not applied yet, oldest first
        self.q = self.v = self.a = None
        self._cached = None
        self.reading = None
        self.saturated = False
        self.measure_port_work = False
        """Set True to have :meth:`physics` integrate the true port work (:attr:`port_work`)."""
        self.port_work = None
        """The energy the hand put into the device over the last period [J], per task row, shape
        (n_task,): -int F_T,i v_t,i dt (F_T the wrench on the hand, v_t = J v the tool's true task
        velocity), integrated with the physics (see :meth:`physics`); None unless
        :attr:`measure_port_work`."""

    # ------------------------------------------------------------------ state
    def start(self, q_ind: np.ndarray, v_ind: np.ndarray, a_ind: np.ndarray) -> None:
        """Device at (q, v, a) [rad, rad/s, rad/s^2] (shapes (n_ind,)), instruments and law fresh."""
        self.q, self.v, self.a = (np.array(x, dtype=float) for x in (q_ind, v_ind, a_ind))
        self.controller.reset()
        self.reading, self.saturated = None, False
        self._pending = []

    def state_layout(self) -> dict:
        """{name: size} of :meth:`state_vector`, in order: the device (q, v and the last physics
        step's a, which exact encoders pass on), the estimator's memory (when it filters), the
        sensor's last reading, the commands still in the delay line, and the law's memory
        (``controller.memory``)."""
        layout = {"q": self.n, "v": self.n, "a": self.n}
        if not self.estimator.exact:
            layout.update(estimator_q=self.n, estimator_v=self.n, estimator_a=self.n)
        layout["reading"] = self.true_mech.task.n
        for i in range(self.delay):
            layout[f"pending_{i}"] = self.n
        for name, value in self.controller.memory().items():
            layout["law_" + name] = len(value)
        return layout

    def state_vector(self) -> np.ndarray:
        """Every state of the loop at a tick boundary (before the tick), shape (n_state,)."""
        parts = [self.q, self.v, self.a]
        if not self.estimator.exact:
            parts += [self.estimator.q, self.estimator.v, self.estimator.a]
        parts.append(self.reading)
        parts += self._pending or [np.zeros(self.n)] * self.delay  # (none yet before the first tick)
        parts += list(self.controller.memory().values())
        return np.concatenate(parts)

    def set_state_vector(self, x: np.ndarray) -> None:
        """Set every state from a vector laid out as :meth:`state_layout`."""
        values, i = {}, 0
        for name, size in self.state_layout().items():
            values[name] = np.array(x[i : i + size], dtype=float)
            i += size
        self.q, self.v, self.a = values["q"], values["v"], values["a"]
        if not self.estimator.exact:
            est = self.estimator
            est.q, est.v, est.a = values["estimator_q"], values["estimator_v"], values["estimator_a"]
        self.reading = values["reading"]
        self.sensor.state = self.reading.copy()  # the sensor's filter state is its last reading
        self._pending = [values[f"pending_{i}"] for i in range(self.delay)]
        self.controller.set_memory({k[4:]: v for k, v in values.items() if k.startswith("law_")})
        self.saturated = False

    def set_environment(self, environment) -> None:
        """The law's virtual environment (F_des) replaced by ``environment`` (same class and task
        rows; e.g. ``environment.with_gains(k, b)``), the state kept."""
        self.controller.environment = environment

    # ------------------------------------------------------------------ the loop
    def tick(self) -> np.ndarray:
        """The control tick: encoders, state, law, drives. Returns the torque the drives apply
        over the next period [N m], shape (n_ind,) (and sets ``saturated``)."""
        controller = self.controller
        q_e, v_e, a_e = self.estimator.update(self.q, self.v, self.a)
        st_c = controller.mech.chain.state(q_e, v_e, False)
        if self.reading is None:  # first tick: no reading yet, no error
            self.reading = controller.desired_wrench(st_c, v_e)
        tau_cmd, _ = controller.command(st_c, v_e, a_e, self.reading, self.saturated, self.period)
        tau_applied, self.saturated = self.drives.apply(tau_cmd)
        if self.delay:  # the drives apply the command of ``delay`` ticks before (the first until then)
            if not self._pending:
                self._pending = [tau_applied] * self.delay
            self._pending.append(tau_applied)
            tau_applied = self._pending.pop(0)
        return tau_applied

    def _terms(self, q, v):
        """The true device's chain state, M_ind and h_ind at (q, v), kept for the next call at
        the same arrays (the end of a period is the start of the next)."""
        if self._cached is not None and self._cached[0] is q and self._cached[1] is v:
            return self._cached[2]
        mech = self.true_mech
        st = mech.chain.state(q, v)  # (internal, finite arrays: no input checks)
        terms = (st, *mech.chain.mass_and_bias(st))
        self._cached = (q, v, terms)
        return terms

    def acceleration(self, q, v, tau_applied, reference: HandReference, t: float, friction: bool = True):
        """The continuous-time dynamics at time t [s] into the period: (a [rad/s^2] shape
        (n_ind,), F_T [N, N m] shape (5,), the true chain state, the mass M_ind + J^T M_h J).
        ``friction`` False leaves the drives' friction out (the integrator treats it apart)."""
        hand, drives = self.hand, self.drives
        st, mass, h_ind = self._terms(q, v)
        jac, jdv = st.jacobian, st.jacobian_dot_v
        v_task = jac @ v
        frac = t / self.period
        p_ref = reference.position + frac * (reference.position_next - reference.position)
        r_ref = hand.reference_rotation(reference, t)
        v_ref = reference.velocity + frac * (reference.velocity_next - reference.velocity)
        x_err = hand.pose_error(p_ref, r_ref, st.position_tool_in_world, st.rotation_tool_to_world)
        f_spring = hand.spring(x_err, v_ref - v_task)
        gyro = hand.gyroscopic(v_task)
        rhs = tau_applied - h_ind + jac.T @ (f_spring - hand.mass * jdv - gyro)
        if friction:
            rhs = rhs - drives.friction(v)
        lhs = mass + (jac.T * hand.mass) @ jac  # the hand's mass on the tool: J^T M_h J
        _, _, a, info = dgesv(lhs, rhs)
        if info:
            raise np.linalg.LinAlgError("singular mass matrix")
        wrench = hand.mass * (jac @ a + jdv) + gyro - f_spring
        return a, wrench, st, lhs

    def step(self, reference: HandReference, environment=None):
        """One control period: :meth:`tick`, then :meth:`physics` with the torque held.

        Returns:
            (tau_applied [N m] (n_ind,), F_T at t_k [N, N m] (5,), F_des at the true state at
            t_k (5,) (None without ``environment``), q at t_k (n_ind,)).

        Raises:
            LoopClosureError: the device left its joint limits or the state is not finite.
            numpy.linalg.LinAlgError: singular mass matrix.
        """
        q_start = self.q
        tau_applied = self.tick()
        f_user, f_des = self.physics(tau_applied, reference, environment)
        return tau_applied, f_user, f_des, q_start

    def friction_step(self, mass: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """The drives' friction over a step dt [s] by backward Euler: the velocity change dv
        [rad/s] (n_ind,) with M dv + dt f(v + dv) = 0, M (n_ind, n_ind) the mass matrix of device
        and hand [kg m^2].

        dv minimises phi(dv) = dv^T M dv / 2 + dt sum P(v + dv), P the friction's convex
        potential (:meth:`~haptic_pin.simulation.device.Drives.friction_potential`): one
        solution, which Newton's method with a backtracking (Armijo) line search on phi reaches
        from any start. Solved to convergence -- a single linearised step overshoots the steep
        Coulomb slope c / v_s near |v| ~ v_s, and the loop then amplifies rounding errors.
        """
        drives = self.drives

        def phi(dv_):
            return 0.5 * dv_ @ mass @ dv_ + dt * float(drives.friction_potential(v + dv_).sum())

        dv = np.zeros_like(v)
        value = phi(dv)
        for _ in range(_FRICTION_ITERATIONS):
            w = v + dv
            gradient = mass @ dv + dt * drives.friction(w)
            hessian = mass.copy()
            hessian[self._diagonal] += dt * drives.friction_slope(w)
            _, _, step, info = dgesv(hessian, -gradient)
            if info:
                raise np.linalg.LinAlgError("singular mass matrix")
            size = np.max(np.abs(step))
            if size <= _FRICTION_NEWTON_REGION * drives.friction_velocity:
                # the slope f' hardly changes over the step: plain Newton, which converges
                # quadratically here (and phi's changes may be below its rounding)
                dv = dv + step
                if size <= _FRICTION_TOLERANCE * drives.friction_velocity:
                    break
                continue
            slope = float(gradient @ step)  # < 0: a descent direction (the Hessian is SPD)
            t = 1.0
            while True:
                trial = dv + t * step
                trial_value = phi(trial)
                if trial_value <= value + 1e-4 * t * slope or t < 1e-6:
                    break
                t *= 0.5
            dv, value = trial, trial_value
        else:
            raise np.linalg.LinAlgError("the friction step did not converge")
        return dv

    def physics(self, tau_applied: np.ndarray, reference: HandReference, environment=None):
        """The device and hand over one period with the drive torque held [N m] (n_ind,): moves
        (q, v) on, and samples the acceleration a and the wrench F_T at the period's end (the
        sensor reads F_T).

        Each of the ``substeps`` steps is a classic RK4 step of the dynamics without the drives'
        friction (fourth order, so the result does not depend on the step), then the friction
        over the step by backward Euler solved to convergence (:meth:`friction_step`): the
        Coulomb slope c / v_s near zero speed is far too steep for an explicit scheme, and so is
        a large viscous friction on a light joint (Lie splitting, first order in the friction
        alone).

        Returns:
            (F_T at the period's start [N, N m] (5,), F_des there (5,) or None).
        """
        q, v, dt, drives = self.q, self.v, self.dt, self.drives
        a, f_user, st, _ = self.acceleration(q, v, tau_applied, reference, 0.0)
        f_des = None
        if environment is not None:
            f_des = environment.wrench(st.position_tool_in_world, st.rotation_tool_to_world, st.jacobian @ v)
        measure = self.measure_port_work
        stage_power = []  # -F_T * v_t per task row at each RK4 stage (with ``measure_port_work``)

        def smooth(q_, v_, t_):
            a_, wrench_, st_, _ = self.acceleration(q_, v_, tau_applied, reference, t_, friction=False)
            if measure:
                stage_power.append(-wrench_ * (st_.jacobian @ v_))
            return a_

        work = np.zeros(len(f_user)) if measure else None
        for j in range(self.substeps):
            q, v = rk4_step(smooth, q, v, dt, j * dt)
            if measure:  # the energy as one more state of the same RK4 step: dE/dt = P(q, v, t)
                p1, p2, p3, p4 = stage_power
                work += dt / 6.0 * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
                stage_power.clear()
            if drives.has_friction:
                _, _, st_f, mass = self.acceleration(q, v, tau_applied, reference, (j + 1) * dt, friction=False)
                dv = self.friction_step(mass, v, dt)
                if measure:  # the hand, moving with the tool, gives up its kinetic energy to the step
                    v_t, dv_t = st_f.jacobian @ v, st_f.jacobian @ dv
                    work -= self.hand.mass * dv_t * (v_t + 0.5 * dv_t)
                v = v + dv
        if not np.all(np.isfinite(q)) or not self.true_mech.within_limits(q):
            raise LoopClosureError("the device left its joint limits", float("nan"), 0)
        # the instruments sample at the period's end: the wrench and the acceleration there
        a, wrench, _, _ = self.acceleration(q, v, tau_applied, reference, self.period)
        self.q, self.v, self.a = q, v, a
        self.last_wrench = wrench
        self.port_work = work
        self.reading = self.sensor.read(wrench)
        return f_user, f_des


def coupled_hand(config, task) -> Hand:
    """The :class:`Hand` the coupled loop simulates: its mass the handle's plus the hand's
    (everything rigidly beyond the sensor, :mod:`haptic_pin.hands`), the hand's spring and damper."""
    mass, stiffness, damping = resolved_hand(config.hand, task)
    return Hand(handle_mass(config.device, task) + mass, stiffness, damping, task)
