"""Force-control laws of the paper: open loop (Eq. 5, 7, 9) and closed-loop PI(D) (Eq. 10-12).

Both are computed-torque laws in task space,

    tau = J^T (M_m vdot + V_m + G_m + F),     u = (K_T K_amp N)^-1 tau,

with F = F_r (open loop, Eq. 9) or F = F_in (closed loop, Eq. 12). Since M_m, V_m, G_m come
from the joint-space terms (see :mod:`haptic_pin.dynamics`) and vdot = J a_ind + Jdot v_ind,

    J^T (M_m vdot + V_m + G_m) = M_ind a_ind + h_ind = S^T rnea(q, v, S a_ind + Sdot v_ind),

so :func:`computed_torque` evaluates the law with one RNEA instead of forming the 5x5 task
matrices (the identity is checked against :meth:`Mechanism.task_dynamics` in the tests).

Closed loop: F_err = F_des - F_sen, F_in = F_des + K_p F_err + K_i integral(F_err) + K_d dF_err/dt
(backward differences, integral by the rectangle rule), with anti-windup: the integral is frozen
while the drive saturates and clamped to +-``integral_limit``.

Sampled-loop stability (:func:`force_loop_poles`): in replay the user's hand imposes the motion,
so the wrench applied to the hand follows the command one sample later, F_T[k+1] = F_in[k] - d
(d: friction and model errors). With the sensor's first-order filter the loop is a polynomial
in z whose roots must lie in the unit circle. Without the filter it is
z^2 + (K_p + K_i T - 1) z - K_p = 0: stable iff 0 < K_i T < 2 (1 - K_p) and K_p < 1. The paper's
continuous-time gains (K_p = 1000, Table 1) are therefore unstable in this sampled loop; the
defaults here (K_p = 0.5, K_i = 200 1/s at 1 kHz) put the poles at 0.87 and -0.57. The 1-dof
sampled analysis (:mod:`haptic_pin.stability.sampled`, ``haptic stability``) says the same of
the paper's loop: at 1 kHz K_p = 1000 is unstable at 2483 N/m, gains in the tens are not. In
coupled mode the hand's compliance sits between the device and the wrench, which relaxes the
bound (K_p = 1.5 stays stable there with the default hand).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .config import ControllerConfig
from .environment import VirtualEnvironment
from .exceptions import ConfigError
from .filters import low_pass_pole
from .kernel_types import kernel_struct
from .kinematics import ChainState, ChainStates

__all__ = [
    "LAWS",
    "ClosedLoopController",
    "ForceLaw",
    "OpenLoopController",
    "computed_torque",
    "force_loop_poles",
    "make_law",
]


def computed_torque(mech, state: ChainState, a_ind: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """tau_ind = J^T (M_m vdot + V_m + G_m + F) with vdot = J a_ind + Jdot v_ind [N m], shape (n_ind,).

    Args:
        mech: the controller's :class:`~haptic_pin.mechanism.Mechanism`.
        state: its kinematics at the (estimated) state, ``mech.state(q_ind, v_ind)``.
        a_ind: (estimated) independent accelerations [rad/s^2], shape (n_ind,).
        wrench: F, the wrench to apply to the user's hand ([N] world x, y; [N m] tool frame), shape (5,).
    """
    return mech.chain.inverse_dynamics(state, a_ind) + state.jacobian.T @ wrench


def force_loop_poles(kp: float, ki: float, kd: float, period: float, sensor_bandwidth: float = np.inf) -> np.ndarray:
    """Closed-loop poles (z-plane) of the sampled force loop in replay (see module docstring).

    Loop: F_T[k+1] = F_in[k] - d;  F_s[k] = alpha F_s[k-1] + (1 - alpha) F_T[k] (first-order
    sensor filter, alpha = exp(-2 pi f_c T); alpha = 0 for an ideal sensor);
    F_in = (1 + K_p) F_des + ... - C(z) F_s with C(z) = K_p + K_i T z/(z - 1) + K_d (1 - z^-1)/T.

    Args:
        kp [-], ki [1/s], kd [s]: gains. period: T [s]. sensor_bandwidth: f_c [Hz].

    Returns:
        the roots of the characteristic polynomial; the loop is stable iff all |z| < 1.
    """
    alpha = low_pass_pole(sensor_bandwidth, period)
    # 1 + z^-1 * (1 - alpha) z / (z - alpha) * C(z) = 0, multiplied by z (z - 1) (z - alpha):
    #   z (z - 1)(z - alpha) + (1 - alpha) [kp z (z - 1) + ki T z^2 + kd/T (z - 1)^2] = 0
    # (without the integral every term has the factor z - 1: divided out, or it is a spurious root)
    if ki:
        z_z1_za = np.polymul(np.polymul([1.0, 0.0], [1.0, -1.0]), [1.0, -alpha])
        controller = kp * np.array([1.0, -1.0, 0.0]) + ki * period * np.array([1.0, 0.0, 0.0])
        controller = controller + (kd / period) * np.array([1.0, -2.0, 1.0])
    else:
        z_z1_za = np.polymul([1.0, 0.0], [1.0, -alpha])
        controller = kp * np.array([1.0, 0.0]) + (kd / period) * np.array([1.0, -1.0])
    return np.roots(np.polyadd(z_z1_za, (1.0 - alpha) * controller))


class OpenLoopController:
    """Eq. 9: tau = J^T (M_m vdot + V_m + G_m + K_r x_e + B_r v) from the controller's model.

    A control tick is :meth:`command`: the desired wrench F_des at the estimated state, the
    wrench to render F (:meth:`force_command`: F_des here, F_in in closed loop) and the
    computed torque. The two parts that need the mechanism, F_des and
    J^T (M_m vdot + V_m + G_m), have batched forms (:meth:`desired_wrenches`,
    :func:`~haptic_pin.dynamics.inverse_dynamics_along`) for a replay, where the motion and
    hence the estimated states are known before the loop runs.

    Args:
        mech: the controller's model of the device (nominal masses, drives).
        environment: the virtual environment (Eq. 8).
        torque_compensation: optional callable(tau_ind, v_ind) -> the torque demand [N m], applied
            to the computed torque (e.g. identified friction and drive gains,
            :class:`haptic_pin.identification.model.DriveCompensation`); None sends tau as is.
    """

    closed = False

    def __init__(
        self, mech, environment: VirtualEnvironment, gains: ControllerConfig | None = None, passivity=None,
        torque_compensation=None, observer=None,
    ):
        self.mech = mech
        task = getattr(mech, "task", None)
        if task is not None and hasattr(environment, "for_task"):
            environment = environment.for_task(task)
        self.environment = environment
        self.gains = gains or ControllerConfig()
        self.compensates_inertia = self.gains.inertia == "full"
        self.passivity = passivity
        """A :class:`~haptic_pin.passivity.PassivityLayer` on the rendered wrench, or None."""
        self.torque_compensation = torque_compensation
        """Optional callable(tau_ind, v_ind) -> drive demand (e.g. identified friction and gains)."""
        self.observer = observer
        """The :class:`~haptic_pin.observer.KalmanAcceleration` of inertia "observer", or None."""
        if self.gains.inertia == "observer" and observer is None:
            raise ConfigError('controller.inertia = "observer" needs the encoders\' observer', "controller.inertia")

    def desired_wrench(self, state: ChainState, v_ind: np.ndarray) -> np.ndarray:
        """F_des = F_r at the (estimated) tool pose and velocity, shape (5,)."""
        return self.environment.wrench(
            state.position_tool_in_world, state.rotation_tool_to_world, state.jacobian @ v_ind
        )

    def desired_wrenches(self, states: ChainStates, v_ind: np.ndarray) -> np.ndarray:
        """:meth:`desired_wrench` along N states (``v_ind`` shape (N, n_ind)), shape (N, 5)."""
        velocity = np.einsum("kij,kj->ki", states.jacobian, v_ind)
        return self.environment.wrenches(states.position_tool_in_world, states.rotation_tool_to_world, velocity)

    def reset(self) -> None:
        """Clear the controller's memory (integral, previous error, the passivity observer)."""
        if self.passivity is not None:
            self.passivity.reset()
        if self.observer is not None:
            self.observer.reset()

    def memory(self) -> dict:
        """The law's states that carry from tick to tick, {name: array}: the acceleration
        observer's (inertia "observer"), none else in open loop."""
        return {} if self.observer is None else {"observer": self.observer.memory()}

    def set_memory(self, memory: dict) -> None:
        """Set the states named by :meth:`memory` (arrays of the same shapes)."""
        if "observer" in memory:
            self.observer.set_memory(memory["observer"])

    def kernel_params(self, period: float):
        """The force law for the compiled loop (``haptic_pin._kernel.LawParams``, src/loop_params.hpp):
        F_in = F_des (no gains), the encoders' acceleration fed forward for inertia "full";
        ``period`` the control period T [s]."""
        zeros = np.zeros(self.mech.task.n)
        return kernel_struct("LawParams", closed=False, anti_windup=False, derivative=False, kp=zeros, ki=zeros,
                             kd=zeros, integral_limit=zeros, acceleration_feedforward=self.compensates_inertia)

    def kernel_state(self):
        """The force law's memory for the compiled loop (``haptic_pin._kernel.LawState``): none
        in open loop (zeros)."""
        zeros = np.zeros(self.mech.task.n)
        return kernel_struct("LawState", integral=zeros, previous_error=zeros, bias=zeros, last_f_in=zeros)

    def set_kernel_state(self, state) -> None:
        """Take the compiled loop's :meth:`kernel_state` (nothing to take in open loop)."""

    def force_command(self, f_des, f_sensor, saturated: bool, period: float, f_des_of_reading=None) -> np.ndarray:
        """The wrench the computed torque renders this tick: F_des in open loop, shape (5,).

        Args:
            f_des: desired wrench now, shape (5,).
            f_sensor: force/torque sensor reading, shape (5,) (unused in open loop).
            saturated: whether the drive saturated at the previous tick (anti-windup).
            period: control period T [s].
            f_des_of_reading: F_des at the instant the reading was taken when that is not now.
        """
        return f_des

    def command(self, state: ChainState, v_ind, a_ind, f_sensor, saturated: bool, period: float, f_des_of_reading=None):
        """The torque command for one control tick.

        Args:
            state: ``mech.state`` at the estimated (q_ind, v_ind).
            v_ind, a_ind: estimated velocities [rad/s] and accelerations [rad/s^2], shape (n_ind,).
            f_sensor, saturated, period, f_des_of_reading: as :meth:`force_command`.

        Returns:
            (tau_ind [N m] shape (n_ind,), F_des shape (5,)).
        """
        f_des = self.desired_wrench(state, v_ind)
        reference = f_des
        if self.passivity is not None:  # its damping joins the reference: the force loop renders it
            q_ind = self.mech.chain.independent_coordinates(state.q)
            reference = self.passivity.apply(f_des, f_sensor, state.jacobian, q_ind)
            if f_des_of_reading is not None:
                f_des_of_reading = f_des_of_reading + self.passivity.added
        wrench = self.force_command(reference, f_sensor, saturated, period, f_des_of_reading)
        a_ff = self.observed_acceleration(state) if self.observer is not None else self.feed_forward_acceleration(a_ind)
        tau = computed_torque(self.mech, state, a_ff, wrench)
        if self.torque_compensation is not None:
            tau = self.torque_compensation(tau, v_ind)
        return tau, f_des

    def feed_forward_acceleration(self, a_ind: np.ndarray) -> np.ndarray:
        """The acceleration the computed torque compensates the inertia for: the encoders'
        estimate (inertia "full") or zero ("none"), shape like a_ind ("observer": see
        :meth:`observed_acceleration`)."""
        return a_ind if self.compensates_inertia else np.zeros_like(a_ind)

    def observed_acceleration(self, state) -> np.ndarray:
        """Inertia "observer": one sample of the Kalman filter on the state's joint angles."""
        return self.observer.update(self.mech.chain.independent_coordinates(state.q))


class ClosedLoopController(OpenLoopController):
    """Eq. 10-12: F_in = F_des + K_p F_err + K_i integral(F_err) (+ K_d dF_err/dt), then
    tau = J^T (M_m vdot + V_m + G_m + F_in).

    Args:
        mech, environment, torque_compensation: as :class:`OpenLoopController`.
        gains: :class:`ControllerConfig`.
        full_scale: per-axis full scale (for the integral clamp), shape (5,).
    """

    closed = True

    def __init__(
        self, mech, environment: VirtualEnvironment, gains: ControllerConfig, full_scale: np.ndarray,
        torque_compensation=None, observer=None,
    ):
        super().__init__(mech, environment, gains, torque_compensation=torque_compensation, observer=observer)
        self.limit = gains.integral_limit * np.asarray(full_scale, dtype=float)
        self._kp, self._ki, self._kd = gains.axis_gains(getattr(mech, "task", None))
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.integral = np.zeros(len(self.limit))
        self.previous_error = None
        self.bias = np.zeros(len(self.limit))
        """The sensor bias estimate [N, N m] (``bias_cutoff``; zero when off)."""
        self._last_f_in = None

    def memory(self) -> dict:
        """{"integral": K_i integral(F_err) [N, N m] (5,)} when K_i != 0, and {"previous_error":
        F_err of the last tick (5,)} when K_d != 0 (a state that never changes is left out)."""
        out = super().memory()
        if self.gains.ki:
            out["integral"] = self.integral.copy()
        if self.gains.kd:
            out["previous_error"] = (
                np.zeros(len(self.limit)) if self.previous_error is None else self.previous_error.copy()
            )
        if self.gains.bias_cutoff:
            out["sensor_bias"] = self.bias.copy()
            out["last_f_in"] = np.zeros(len(self.limit)) if self._last_f_in is None else self._last_f_in.copy()
        return out

    def set_memory(self, memory: dict) -> None:
        super().set_memory(memory)
        if "integral" in memory:
            self.integral = np.array(memory["integral"], dtype=float)
        if "previous_error" in memory:
            self.previous_error = np.array(memory["previous_error"], dtype=float)
        if "sensor_bias" in memory:
            self.bias = np.array(memory["sensor_bias"], dtype=float)
            self._last_f_in = np.array(memory["last_f_in"], dtype=float)

    def kernel_params(self, period: float):
        """Eq. 12 for the compiled loop (``haptic_pin._kernel.LawParams``): the per-row gains, the
        integral clamp, anti-windup, the D term, and with ``bias_cutoff`` the bias observer's
        smoothing 1 - exp(-2 pi f_b T) at the control period T = ``period`` [s]."""
        g, m = self.gains, len(self.limit)
        return kernel_struct(
            "LawParams", closed=True, anti_windup=bool(g.anti_windup), derivative=bool(g.kd), kp=self._kp,
            ki=self._ki, kd=self._kd, integral_limit=np.broadcast_to(self.limit, (m,)),
            bias_observer=bool(g.bias_cutoff),
            bias_smoothing=1.0 - low_pass_pole(g.bias_cutoff, period) if g.bias_cutoff else 0.0,
            acceleration_feedforward=self.compensates_inertia,
        )

    def kernel_state(self):
        """The law's memory for the compiled loop (``haptic_pin._kernel.LawState``): the
        integral, the previous error, the bias estimate and the last F_in [N, N m] (n_task,),
        with flags for what is None here."""
        zeros = np.zeros(len(self.limit))
        previous, last = self.previous_error, self._last_f_in
        return kernel_struct(
            "LawState", integral=np.broadcast_to(self.integral, zeros.shape), has_previous_error=previous is not None,
            previous_error=zeros if previous is None else previous, bias=np.broadcast_to(self.bias, zeros.shape),
            has_last_f_in=last is not None, last_f_in=zeros if last is None else last,
        )

    def set_kernel_state(self, state) -> None:
        """Take the compiled loop's :meth:`kernel_state` (``haptic_pin._kernel.LawState``)."""
        self.integral = np.array(state.integral)
        self.previous_error = np.array(state.previous_error) if state.has_previous_error else None
        if self.gains.bias_cutoff:
            self.bias = np.array(state.bias)
            self._last_f_in = np.array(state.last_f_in) if state.has_last_f_in else None

    def force_command(self, f_des, f_sensor, saturated, period, f_des_of_reading=None):
        """F_in of Eq. 12, shape (5,); the error is F_des - F_sen with F_des of the reading's
        instant (``f_des_of_reading``, default F_des now)."""
        g = self.gains
        if g.bias_cutoff:
            if self._last_f_in is not None and not saturated:
                smoothing = 1.0 - low_pass_pole(g.bias_cutoff, period)
                self.bias = self.bias + smoothing * ((f_sensor - self._last_f_in) - self.bias)
            f_sensor = f_sensor - self.bias
        error = (f_des if f_des_of_reading is None else f_des_of_reading) - f_sensor
        if not (g.anti_windup and saturated):
            self.integral = np.minimum(np.maximum(self.integral + self._ki * period * error, -self.limit), self.limit)
        f_in = f_des + self._kp * error + self.integral
        if g.kd:
            previous = error if self.previous_error is None else self.previous_error
            f_in = f_in + self._kd * (error - previous) / period
        self.previous_error = error
        if g.bias_cutoff:
            self._last_f_in = f_in
        return f_in


class ForceLaw(Protocol):
    """What every force law provides (the same object drives replay, coupled mode and a
    real-time tick): ``mech`` (the controller's model), ``environment``, ``gains``,
    ``passivity``, and the calls below."""

    mech: object
    closed: bool

    def reset(self) -> None: ...

    def memory(self) -> dict: ...

    def set_memory(self, memory: dict) -> None: ...

    def desired_wrench(self, state: ChainState, v_ind: np.ndarray) -> np.ndarray: ...

    def force_command(self, f_des, f_sensor, saturated: bool, period: float, f_des_of_reading=None) -> np.ndarray: ...

    def feed_forward_acceleration(self, a_ind: np.ndarray) -> np.ndarray: ...

    def command(self, state, v_ind, a_ind, f_sensor, saturated: bool, period: float, f_des_of_reading=None): ...


LAWS: dict[str, type] = {"open": OpenLoopController, "closed": ClosedLoopController}
"""The force laws by name (``--control``, ``[controller]``): "open" (Eq. 9) and "closed" (PI(D),
Eq. 12). A new law is a class with the :class:`ForceLaw` calls, registered here."""


def make_law(name: str, mech, environment: VirtualEnvironment, gains: ControllerConfig, full_scale=None, passivity=None,
             torque_compensation=None, observer=None):
    """The law registered as ``name``, for the controller's model ``mech``.

    Raises:
        ConfigError: no law of that name (the message lists the known ones).
    """
    task = getattr(mech, "task", None)
    if task is not None and hasattr(environment, "for_task"):
        environment = environment.for_task(task)  # checks the environment renders on these rows
    if name not in LAWS:
        raise ConfigError(f"unknown control law {name!r}; known: {', '.join(LAWS)}", "control")
    cls = LAWS[name]
    if cls is OpenLoopController:
        return cls(mech, environment, gains, passivity, torque_compensation, observer)
    law = cls(mech, environment, gains, mech.task.full_scale if full_scale is None else full_scale,
              torque_compensation, observer)
    law.passivity = passivity
    return law
