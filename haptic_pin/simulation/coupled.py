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

import numpy as np
from scipy.linalg.lapack import dgesv

from ..exceptions import ConfigError, LoopClosureError
from ..integrators import rk4_step
from ..kernel_types import kernel_struct
from .compliant import CompliantDrives
from .device import Drives, ForceSensor, JointEstimator
from .hand import Hand, HandReference, coupled_hand

__all__ = ["CoupledLoop", "Hand", "HandReference", "coupled_hand"]

_FRICTION_ITERATIONS = 50
_FRICTION_TOLERANCE = 1e-10
"""The friction step's Newton stops after a step below this times the friction velocity v_s."""
_FRICTION_NEWTON_REGION = 1e-3
"""Below this times v_s a Newton step is taken whole (no line search)."""


def _positive_definite(matrix: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        return False
    return True


class CoupledLoop(CompliantDrives):
    """The coupled control loop with every state explicit: device, encoders, sensor, law.

    Args:
        controller: the law (``command``, ``reset``; see :mod:`haptic_pin.control`), holding the
            controller's model ``controller.mech``.
        true_mech: the simulated device.
        drives, estimator, sensor: the device's instruments (:mod:`.device`).
        hand: :class:`Hand`.
        period: control period T [s]. substeps: physics steps per period.
    """

    friction_position_share = 0.5
    """theta: the share of the friction's velocity change dv that the position takes in the
    friction step of :meth:`physics`, q += theta dt dv [-]. 1/2 (the friction's impulse spread
    over the step, as a torque held over it would be): a joint that friction holds stays where it
    is, and the port work integrates the same displacement. 0: the plain Lie split (the position
    moved by RK4 alone, which lets a joint held by its friction creep at its friction-free
    acceleration x dt / 2). The compiled loop has 1/2 only (another value runs in Python);
    ``benchmarks/bench_friction_split.py`` compares the two against converged runs."""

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
        self.compliant = np.flatnonzero(getattr(drives, "stiffness", np.zeros(self.n)) > 0)
        """The joints whose drive is compliant (``device.joint_stiffness`` > 0): their rotor moves
        on its own (:meth:`rotor_dynamics`), shape (n_c,)."""
        self.motor_q = self.motor_v = self.motor_a = None
        """The compliant joints' rotor angles [rad, joint side], velocities, accelerations, shapes (n_c,)."""
        if len(self.compliant):
            armature = np.asarray(true_mech.model.armature)[np.asarray(true_mech.chain.idx_ind)[self.compliant]]
            if np.any(armature <= 0):
                joint = true_mech.independent_joints[int(self.compliant[np.argmin(armature)])]
                raise ConfigError(f"device.joint_stiffness: joint {joint} has no rotor inertia (armature 0) to "
                                  "move on its own; make it rigid (0) or give its actuator a rotor inertia",
                                  "device.joint_stiffness")
            self.rotor_inertia = armature
            """J_m = N^2 J_rotor of each compliant joint [kg m^2] (its armature, off the link), shape (n_c,)."""
            self._friction_index = np.arange(self.n)
            self._friction_index[self.compliant] = self.n + np.arange(len(self.compliant))
            """Where each joint's friction acts in [v; omega_m]: its link, or its rotor."""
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
        if len(self.compliant):  # each spring pre-loaded with the gravity torque its joint holds at rest
            c = self.compliant
            self.motor_q = self.q[c] + self.true_mech.gravity(self.q)[c] / self.drives.stiffness[c]
            self.motor_v, self.motor_a = self.v[c].copy(), self.a[c].copy()
        self.controller.reset()
        self.reading, self.saturated = None, False
        self._pending = []

    def state_layout(self) -> dict:
        """{name: size} of :meth:`state_vector`, in order: the device (q, v and the last physics
        step's a, which exact encoders pass on), the estimator's memory (when it filters), the
        sensor's last reading, the commands still in the delay line, the law's memory
        (``controller.memory``) and with a passivity layer its state (``passivity_<name>``, the
        names of :meth:`PassivityLayer.kernel_state <haptic_pin.passivity.PassivityLayer.kernel_state>`,
        flags and counters as 0/1 and floats)."""
        layout = {"q": self.n, "v": self.n, "a": self.n}
        if len(self.compliant):
            layout.update(motor_q=len(self.compliant), motor_v=len(self.compliant), motor_a=len(self.compliant))
        if not self.estimator.exact:
            layout.update(estimator_q=self.n, estimator_v=self.n, estimator_a=self.n)
        layout["reading"] = self.true_mech.task.n
        if self.sensor.delay:  # the filter's state and the outputs not delivered yet
            layout["sensor_filter"] = self.true_mech.task.n
            for i in range(self.sensor.delay):
                layout[f"sensor_pending_{i}"] = self.true_mech.task.n
        layout.update(line_and_law_layout(self.delay, self.n, self.controller))
        return {**layout, **{"passivity_" + k: np.size(v) for k, v in self._passivity_state().items()}}

    def _passivity_state(self) -> dict:
        """The law's passivity layer's state by name ({} without one)."""
        layer = getattr(self.controller, "passivity", None)
        return {} if layer is None else layer.kernel_state(self.n)

    def state_vector(self) -> np.ndarray:
        """Every state of the loop at a tick boundary (before the tick), shape (n_state,)."""
        parts = [self.q, self.v, self.a]
        if len(self.compliant):
            parts += [self.motor_q, self.motor_v, self.motor_a]
        if not self.estimator.exact:
            parts += [self.estimator.q, self.estimator.v, self.estimator.a]
        parts.append(self.reading)
        if self.sensor.delay:
            m = self.true_mech.task.n
            parts.append(self.reading if self.sensor.state is None else self.sensor.state)
            held = self.reading if self.reading is not None else np.zeros(m)
            parts += self.sensor.pending or [held] * self.sensor.delay
        parts += self._pending or [np.zeros(self.n)] * self.delay  # (none yet before the first tick)
        parts += list(self.controller.memory().values())
        parts += [np.ravel(v) for v in self._passivity_state().values()]
        return np.concatenate(parts)

    def set_state_vector(self, x: np.ndarray) -> None:
        """Set every state from a vector laid out as :meth:`state_layout`."""
        values, i = {}, 0
        for name, size in self.state_layout().items():
            values[name] = np.array(x[i : i + size], dtype=float)
            i += size
        self.q, self.v, self.a = values["q"], values["v"], values["a"]
        if len(self.compliant):
            self.motor_q, self.motor_v, self.motor_a = values["motor_q"], values["motor_v"], values["motor_a"]
        if not self.estimator.exact:
            est = self.estimator
            est.q, est.v, est.a = values["estimator_q"], values["estimator_v"], values["estimator_a"]
        self.reading = values["reading"]
        self.sensor.state = self.reading.copy()  # the sensor's filter state is its last reading
        if self.sensor.delay:  # (or, delayed, its own state)
            self.sensor.state = values["sensor_filter"]
            self.sensor.pending = [values[f"sensor_pending_{i}"] for i in range(self.sensor.delay)]
        self._pending = [values[f"pending_{i}"] for i in range(self.delay)]
        self.controller.set_memory({k[4:]: v for k, v in values.items() if k.startswith("law_")})
        layer = {k[len("passivity_"):]: v for k, v in values.items() if k.startswith("passivity_")}
        if layer:
            self.controller.passivity.set_kernel_state(layer)
        self.saturated = False

    def set_environment(self, environment) -> None:
        """The law's virtual environment (F_des) replaced by ``environment`` (same class and task
        rows; e.g. ``environment.with_gains(k, b)``), the state kept."""
        self.controller.environment = environment

    # ------------------------------------------------------------------ the compiled twin's view
    def kernel_params(self):
        """The loop's own constants for the compiled loop (``haptic_pin._kernel.LoopParams``,
        src/loop_params.hpp): period, substeps, delay, the device's joint limits, the task rows
        (per row -1 for a translation, else the tool axis it rotates about; the translations'
        world axes)."""
        task = self.controller.mech.task
        row_axes = [-1] * task.n
        for row, axis in zip(task.rotation, task.rotation_axes):
            row_axes[int(row)] = int(axis)
        return kernel_struct(
            "LoopParams", period=float(self.period), substeps=self.substeps, delay=self.delay,
            lower=np.asarray(self.true_mech.lower_limits), upper=np.asarray(self.true_mech.upper_limits),
            row_axes=row_axes, translation_axes=np.asarray(task.translation_axes).reshape(len(task.translation), 3),
        )

    def kernel_state(self):
        """The state of device, encoders, sensor and delay line as the compiled loop keeps it
        (``haptic_pin._kernel.LoopState``: zeros and a false flag for what is None here)."""
        n, m, est, sensor = self.n, self.controller.mech.task.n, self.estimator, self.sensor
        zeros_n, zeros_m = np.zeros(n), np.zeros(m)
        started = not est.exact and est.q is not None

        def vec(x, size):
            return np.broadcast_to(np.asarray(x, dtype=np.float64), (size,))

        return kernel_struct(
            "LoopState", q=vec(zeros_n if self.q is None else self.q, n),
            v=vec(zeros_n if self.v is None else self.v, n), a=vec(zeros_n if self.a is None else self.a, n),
            estimator_started=started,
            estimator_q=vec(est.q if started else zeros_n, n), estimator_v=vec(est.v if started else zeros_n, n),
            estimator_a=vec(est.a if started else zeros_n, n), has_reading=self.reading is not None,
            reading=vec(zeros_m if self.reading is None else self.reading, m),
            sensor_started=sensor.state is not None,
            sensor_state=vec(zeros_m if sensor.state is None else sensor.state, m), saturated=bool(self.saturated),
            pending_primed=bool(self._pending),
            pending=np.array(self._pending).reshape(self.delay, n) if self._pending else np.zeros((self.delay, n)),
        )

    def set_kernel_state(self, state, plant_only: bool = False) -> None:
        """Take the compiled loop's :meth:`kernel_state`; ``plant_only``: the device and the
        sensor only (what the compiled physics moves on; the encoders and the delay line stay)."""
        self.q, self.v, self.a = np.array(state.q), np.array(state.v), np.array(state.a)
        self._cached = None
        self.reading = np.array(state.reading) if state.has_reading else None
        self.sensor.state = np.array(state.sensor_state) if state.sensor_started else None
        if plant_only:
            return
        est = self.estimator
        if not est.exact:
            est.q, est.v, est.a = (np.array(x) if state.estimator_started else None
                                   for x in (state.estimator_q, state.estimator_v, state.estimator_a))
        self.saturated = bool(state.saturated)
        self._pending = [row.copy() for row in np.array(state.pending)] if state.pending_primed else []

    # ------------------------------------------------------------------ the loop
    def tick(self) -> np.ndarray:
        """The control tick: encoders, state, law, drives. Returns the torque the drives apply
        over the next period [N m], shape (n_ind,) (and sets ``saturated``)."""
        controller = self.controller
        q_e, v_e, a_e = self.estimator.update(*self.measured())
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

    def measured(self, q=None, v=None, a=None):
        """What the encoders (on the motors) see of the device state (default: the current one):
        (q, v, a) [rad, rad/s, rad/s^2], shapes (n_ind,), the compliant joints' rotor values in
        place of their links'."""
        q, v, a = (self.q if q is None else q), (self.v if v is None else v), (self.a if a is None else a)
        if not len(self.compliant):
            return q, v, a
        q, v, a = q.copy(), v.copy(), a.copy()
        c = self.compliant
        q[c], v[c], a[c] = self.motor_q, self.motor_v, self.motor_a
        return q, v, a

    def exact_reading(self, tau_applied: np.ndarray, reference: HandReference):
        """What exact encoders read at the period's start under the torque now applied [N m]:
        (v [rad/s], a [rad/s^2]), shapes (n_ind,) (the rotors' on compliant joints)."""
        if not len(self.compliant):
            return self.v, self.acceleration(self.q, self.v, tau_applied, reference, 0.0)[0]
        x, w = np.concatenate((self.q, self.motor_q)), np.concatenate((self.v, self.motor_v))
        acc = self.rotor_dynamics(x, w, tau_applied, reference, 0.0)[0]
        n, c = self.n, self.compliant
        v, a = self.v.copy(), acc[:n].copy()
        v[c], a[c] = self.motor_v, acc[n:]
        return v, a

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
        jac, jdv, f_spring, gyro = self._hand_pull(st, v, reference, t)
        rhs = tau_applied - h_ind + jac.T @ (f_spring - hand.mass * jdv - gyro)
        if getattr(drives, "has_cogging", False):  # (drives that model none need not say so)
            rhs = rhs - drives.cogging(q)
        if friction:
            rhs = rhs - drives.friction(v)
        lhs = mass + (jac.T * hand.mass) @ jac  # the hand's mass on the tool: J^T M_h J
        _, _, a, info = dgesv(lhs, rhs)
        if info:
            raise np.linalg.LinAlgError("singular mass matrix")
        wrench = hand.mass * (jac @ a + jdv) + gyro - f_spring
        return a, wrench, st, lhs

    def _hand_pull(self, st, v, reference: HandReference, t: float):
        """The hand's terms at the chain state ``st`` and t [s] into the period: (J, Jdot v, F_s,
        g_h) of the module docstring."""
        hand = self.hand
        jac, jdv = st.jacobian, st.jacobian_dot_v
        v_task = jac @ v
        frac = t / self.period
        p_ref = reference.position + frac * (reference.position_next - reference.position)
        r_ref = hand.reference_rotation(reference, t)
        v_ref = reference.velocity + frac * (reference.velocity_next - reference.velocity)
        x_err = hand.pose_error(p_ref, r_ref, st.position_tool_in_world, st.rotation_tool_to_world)
        return jac, jdv, hand.spring(x_err, v_ref - v_task), hand.gyroscopic(v_task)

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

    def friction_step(self, mass: np.ndarray, v: np.ndarray, dt: float, index=None) -> np.ndarray:
        """The drives' friction over a step dt [s] by backward Euler: the velocity change dv
        [rad/s] (n_ind,) with M dv + dt f(v + dv) = 0, M (n_ind, n_ind) the mass matrix of device
        and hand [kg m^2]. ``index``: where each joint's friction acts in a longer velocity vector
        v (with compliant drives: [v; omega_m], :meth:`rotor_dynamics`), M its mass; None: v.

        dv minimises phi(dv) = dv^T M dv / 2 + dt sum P(v + dv), P the friction's convex
        potential (:meth:`~haptic_pin.simulation.device.Drives.friction_potential`): one
        solution, which Newton's method with a backtracking (Armijo) line search on phi reaches
        from any start. Solved to convergence -- a single linearised step overshoots the steep
        Coulomb slope c / v_s near |v| ~ v_s, and the loop then amplifies rounding errors.
        """
        drives = self.drives
        diagonal = self._diagonal if index is None else (index, index)
        pick = (lambda x: x) if index is None else (lambda x: x[index])

        def phi(dv_):
            return 0.5 * dv_ @ mass @ dv_ + dt * float(drives.friction_potential(pick(v + dv_)).sum())

        dv = np.zeros_like(v)
        value = phi(dv)
        for _ in range(_FRICTION_ITERATIONS):
            w = pick(v + dv)
            if index is None:
                gradient = mass @ dv + dt * drives.friction(w)
            else:
                gradient = mass @ dv
                gradient[index] += dt * drives.friction(w)
            hessian = mass.copy()
            slope = drives.friction_slope(w)
            hessian[diagonal] += dt * slope
            if drives.has_stribeck and not _positive_definite(hessian):
                # the friction falls with speed (f' < 0): phi is not convex there; Newton on the
                # positive part of the slope still descends (a local minimum: the step nearest
                # the start, of possibly several)
                hessian = mass.copy()
                hessian[diagonal] += dt * np.maximum(slope, 0.0)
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
        a large viscous friction on a light joint (Lie splitting: first order in the step, the
        wrist roll slowed by friction from 10 to 2.8 rad/s in 60 ms ends 7 mrad/s off at 1 ms; the position takes
        half the friction's velocity change, which holds a joint that friction holds exactly).

        Returns:
            (F_T at the period's start [N, N m] (5,), F_des there (5,) or None).
        """
        if len(self.compliant):
            return self._compliant_physics(tau_applied, reference, environment)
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
                # the position takes the friction's velocity change as a torque held over the
                # step would (half of it, friction_position_share): exact for a joint held at
                # rest by its friction (the split alone moved it by its friction-free
                # acceleration x dt^2 / 2 each step), and the angle's error of a sliding joint
                # 17 x smaller; the split stays first order in the step (tests/test_coupled.py:
                # the closed-form slide, the energy)
                shift = (self.friction_position_share * dt) * dv
                if measure:
                    # the friction's impulse spread over the step: the hand, moving with the tool,
                    # gives up its kinetic energy to it, and the tool's displacement J shift is
                    # made against the hand's pull there (its wrench at a = 0), so the port work
                    # integrates the displacement the position takes (tests/test_coupled.py: the
                    # hand's energy balance with friction)
                    jac_f = st_f.jacobian
                    v_t, dv_t = jac_f @ v, jac_f @ dv
                    _, jdv_f, f_spring, gyro = self._hand_pull(st_f, v, reference, (j + 1) * dt)
                    work -= self.hand.mass * dv_t * (v_t + 0.5 * dv_t)
                    work -= (self.hand.mass * jdv_f + gyro - f_spring) * (jac_f @ shift)
                q, v = q + shift, v + dv
        if not np.all(np.isfinite(q)) or not self.true_mech.within_limits(q):
            raise LoopClosureError("the device left its joint limits", float("nan"), 0)
        # the instruments sample at the period's end: the wrench and the acceleration there
        a, wrench, _, _ = self.acceleration(q, v, tau_applied, reference, self.period)
        self.q, self.v, self.a = q, v, a
        self.last_wrench = wrench
        self.port_work = work
        self.reading = self.sensor.read(wrench)
        return f_user, f_des


def line_and_law_layout(delay: int, n: int, controller) -> dict:
    """The state layout's tail every loop shares: the ``delay`` commands of ``n`` joints in the
    delay line (``pending_i``, oldest first) and the law's memory (``law_<name>``)."""
    layout = {f"pending_{i}": n for i in range(delay)}
    layout.update({"law_" + name: len(value) for name, value in controller.memory().items()})
    return layout
