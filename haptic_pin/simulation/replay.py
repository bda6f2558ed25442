"""Replay (the paper's test): the user's hand imposes the recorded motion, and each law's force
loop runs on what the device and the controller see along it.

:class:`ReplayPlant` is the real device along the motion (J^-T, the torque its own dynamics and
friction take, F_des at the true pose), :class:`ReplayEstimates` what the controller derives from
its encoders along it (its model torque, J^T, F_des at the estimates): both depend on the motion
only, so they are computed once, with the batched per-tick calls, and shared by the laws.
:class:`ReplayLoop` is the force loop of one law on them as a :class:`~.loop.Loop` whose plant is
the recorded motion: its state the torque the drives hold, the sensor's reading, the delay line
and the law's memory; its reference the sample index. The compiled replay
(:func:`~.kernel_loop.replay_force_loop`) runs the same loop in one call and is tested equal.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..config import SimulationConfig
from ..control import OpenLoopController
from ..mechanism import Mechanism
from ..session import JointTrajectory
from .device import Drives, ForceSensor, JointEstimator
from .kernel_loop import estimates_along

__all__ = ["ReplayEstimates", "ReplayLoop", "ReplayPlant"]


class ReplayPlant:
    """The real device along a recorded motion (replay), per sample: J^-T, the joint torques
    its own dynamics and friction take, tau_needed + tau_friction [N m], and F_des (F_r at the
    true pose). They depend on the motion only, so both control laws share them, and the
    drives (stateless) that turn the laws' commands into torques."""

    def __init__(self, true_mech: Mechanism, drives: Drives, environment, traj: JointTrajectory, progress):
        self.drives = drives
        self.states = states = true_mech.chain.states(traj.q, traj.v, traj.configuration, progress)
        needed = true_mech.chain.inverse_dynamics_along(states, traj.a)
        self.tau_taken = drives.friction(traj.v) + needed  # (N, n_ind)
        self.jac_inv_t = np.linalg.inv(states.jacobian.transpose(0, 2, 1))  # (N, n_task, n_task)
        velocity = np.einsum("kij,kj->ki", states.jacobian, traj.v)
        self.f_des = environment.wrenches(states.position_tool_in_world, states.rotation_tool_to_world, velocity)


class ReplayEstimates:
    """What the controller computes from its encoders along a replayed motion, per sample. The
    estimates (quantised angles, filtered differences) are of the imposed motion alone, so the
    terms of the law that need the mechanism are the same for both laws and computed once:
    J^T, the computed torque without the wrench, J^T (M_m vdot + V_m + G_m) = M_ind a + h_ind
    [N m], and F_des at the estimated pose and velocity. Only the force loop, cheap, runs tick
    by tick."""

    def __init__(self, controller: OpenLoopController, config: SimulationConfig, plant: ReplayPlant, traj, progress):
        mech = controller.mech
        estimator = JointEstimator(config.encoder, plant.drives.ratio, 1.0 / config.rate)
        estimates = estimates_along(estimator, traj.q, traj.v, traj.a) if mech.backend == "kernel" else None
        q_e, v_e, a_e = estimates if estimates is not None else estimator.along(traj.q, traj.v, traj.a)
        # what the law compensates the inertia for (its Kalman filter runs on the angles alone)
        a_ff = (
            controller.observer.along(q_e)
            if controller.observer is not None
            else controller.feed_forward_acceleration(a_e)
        )
        # the loops close near the true configurations, moved to first order: q + S (q_e - q)
        true = plant.states
        step = np.einsum("kij,kj->ki", true.S, q_e - traj.q)
        if mech.chain.is_vector_space:
            guess = true.q + step
        else:  # (q on the manifold: continuous, spherical joints)
            guess = np.array([pin.integrate(mech.model, q, dq) for q, dq in zip(true.q, step)])
        states = mech.chain.states(q_e, v_e, guess, progress)
        self.tau_model = mech.chain.inverse_dynamics_along(states, a_ff)  # (N, n_ind)
        self.jac_t = np.ascontiguousarray(states.jacobian.transpose(0, 2, 1))  # (N, n_ind, 5)
        self.f_des = controller.desired_wrenches(states, v_e)  # (N, 5)
        self.jacobian, self.q_ind = states.jacobian, q_e  # (for a passivity layer) (N, 5, n_ind), (N, n_ind)
        self.v = v_e  # (N, n_ind), for a torque compensation


class ReplayLoop:
    """The force loop of one law along a replayed motion, tick by tick, on the terms precomputed
    along it: tau = [M_ind a + h_ind] + J^T F with F from the law's ``force_command``, the drives
    (saturation, true gain, delay line) and the F/T sensor reading F_T = J^-T (tau - tau_taken).

    The reference of :meth:`tick`, :meth:`physics` and :meth:`step` is the sample index k. With
    the zero-order hold the wrench at t_k comes from the command held since t_(k-1) (physics,
    then the tick of sample k); without it the plant sees the command of the same sample (the
    tick, then physics, the law then reading the previous sample's wrench).

    Args:
        controller: the law (with its passivity layer, if any). drives: the true drives.
        sensor: the F/T sensor (its noise stream). period: T [s]. hold: the zero-order hold.
        plant: :class:`ReplayPlant`. estimates: :class:`ReplayEstimates` of this law's model.
    """

    def __init__(self, controller, drives: Drives, sensor: ForceSensor, period: float, hold: bool,
                 plant: ReplayPlant, estimates: ReplayEstimates):
        self.controller, self.drives, self.sensor = controller, drives, sensor
        self.period, self.hold, self.plant, self.estimates = period, bool(hold), plant, estimates
        self.n, self.m = estimates.tau_model.shape[1], estimates.f_des.shape[1]
        self.delay = int(drives.delay)
        self.tau = self.reading = self.wrench = None
        self.saturated = False
        self._pending = []

    def start(self) -> None:
        """The law fresh; the device starts with the open-loop command of the first sample (no
        error yet); without the hold, the first tick's reading (the previous sample's) is of that
        command too."""
        est, plant = self.estimates, self.plant
        self.controller.reset()
        self.tau, self.saturated = self.drives.apply(est.tau_model[0] + est.jac_t[0] @ est.f_des[0])
        self.reading = None if self.hold else self.sensor.read(plant.jac_inv_t[0] @ (self.tau - plant.tau_taken[0]))
        self._pending = [self.tau] * self.delay  # the commands not applied yet, oldest first

    # ------------------------------------------------------------------ state
    def state_layout(self) -> dict:
        """{name: size} of :meth:`state_vector`: the torque the drives hold [N m], the sensor's
        last reading [N, N m], the commands in the delay line, the law's memory."""
        layout = {"tau": self.n, "reading": self.m}
        for i in range(self.delay):
            layout[f"pending_{i}"] = self.n
        for name, value in self.controller.memory().items():
            layout["law_" + name] = len(value)
        return layout

    def state_vector(self) -> np.ndarray:
        """Every state between two samples, shape (n_state,)."""
        reading = np.zeros(self.m) if self.reading is None else self.reading
        return np.concatenate([self.tau, reading, *self._pending, *self.controller.memory().values()])

    def set_state_vector(self, x: np.ndarray) -> None:
        """Set every state from a vector laid out as :meth:`state_layout` (the sensor's filter
        state is the reading, the saturation flag cleared)."""
        values, i = {}, 0
        for name, size in self.state_layout().items():
            values[name], i = np.array(x[i : i + size], dtype=float), i + size
        self.tau, self.reading = values["tau"], values["reading"]
        self.sensor.state = self.reading.copy()
        self._pending = [values[f"pending_{i}"] for i in range(self.delay)]
        self.controller.set_memory({k[4:]: v for k, v in values.items() if k.startswith("law_")})
        self.saturated = False

    def set_environment(self, environment) -> None:
        """Not possible here: F_des along the motion is precomputed with the law's environment."""
        raise NotImplementedError("a replay's F_des is precomputed along the motion: build a new ReplayEstimates")

    # ------------------------------------------------------------------ the loop
    def tick(self, k: int) -> np.ndarray:
        """The law at sample k on the reading it has, the drives, the delay line: the torque the
        drives apply [N m] (n_ind,) (and ``saturated``)."""
        est, layer = self.estimates, self.controller.passivity
        hold = self.hold
        reference, of_reading = est.f_des[k], None if hold else (est.f_des[k - 1] if k else est.f_des[0])
        if layer is not None:  # its damping joins the reference, as in the law's command
            reference = layer.apply(reference, self.reading, est.jacobian[k], est.q_ind[k])
            of_reading = None if of_reading is None else of_reading + layer.added
        # without the hold the reading is the previous sample's: compared with that sample's F_des
        f_in = self.controller.force_command(reference, self.reading, self.saturated, self.period, of_reading)
        tau, self.saturated = self.drives.apply(est.tau_model[k] + est.jac_t[k] @ f_in)
        if self._pending:
            self._pending.append(tau)
            tau = self._pending.pop(0)
        self.tau = tau
        return tau

    def physics(self, tau: np.ndarray, k: int) -> np.ndarray:
        """The wrench on the hand at sample k from the torque ``tau`` held [N m] (n_ind,):
        F_T = J^-T (tau - tau_taken) [N, N m] (n_task,); the sensor reads it."""
        plant = self.plant
        self.wrench = plant.jac_inv_t[k] @ (tau - plant.tau_taken[k])
        self.reading = self.sensor.read(self.wrench)
        return self.wrench

    def step(self, k: int):
        """Sample k (see the class docstring for the order): (tau [N m] (n_ind,), F_T (n_task,),
        the reading (n_task,), saturated)."""
        if self.hold:  # the wrench at t_k comes from the command held since t_(k-1)
            self.physics(self.tau, k)
            self.tick(k)
        else:
            self.physics(self.tick(k), k)
        return self.tau, self.wrench, self.reading, self.saturated
