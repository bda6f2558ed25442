"""The coupled loop compiled: :class:`CompiledLoop`, the twin of a
:class:`~haptic_pin.simulation.coupled.CoupledLoop` whose tick (encoders, the law's computed torque
and force loop, the drives, the delay line) and physics (RK4 on device + hand with the torque
held, the friction step, the sensor at the period's end) run in C++ (``haptic_pin._kernel``,
src/loop.cpp), step for step the Python loop's (tested equal to it).

Structure as MuJoCo's ``rollout``: Python checks the inputs, allocates the outputs and draws the
sensor's white noise beforehand (the same stream the Python sensor reads, so both loops see the
same numbers); :meth:`CompiledLoop.run` then runs a whole session in one call, and
:meth:`CompiledLoop.tick_at` is the per-tick entry of a real-time loop.

Covered (:func:`unsupported` returns None): both models on the compiled backend; the laws
:class:`~haptic_pin.control.OpenLoopController` (Eq. 9) and
:class:`~haptic_pin.control.ClosedLoopController` (PI(D), Eq. 12, anti-windup and the integral
clamp, ``rotation_scale``), inertia "full" or "none"; the drives, the encoders (quantised or
exact, filtered), the sensor (bias, white noise, low-pass) and the command delay of
:mod:`.device`; the :class:`~haptic_pin.simulation.coupled.Hand`; any task space
(:class:`~haptic_pin.taskspace.TaskSpace`: the paper's five rows, the delta's x, y, z, ...) with
the law's environment one of :class:`~haptic_pin.environment.VirtualEnvironment` (the paper's
task), :class:`~haptic_pin.environment.VirtualWall`, :class:`~haptic_pin.environment.VirtualSphere`.
Anything else runs the Python loop (:func:`unsupported` says why): the Python backend, a passivity
layer, inertia "observer", a torque compensation, a law, environment or instrument of another
class, models or a hand on different task rows.

Replay: :func:`replay_force_loop` runs :class:`~.replay.ReplayLoop`'s force loop (the sensor, F_in,
the drives, the delay line, with or without the hold) on the terms precomputed along the motion,
for the same laws (any inertia option and torque compensation: those are in the precomputed
terms), the passivity layer excepted; :func:`estimates_along` is the encoders' filters along a
motion (``JointEstimator.along`` without importing scipy.signal).

Threads: a CompiledLoop holds the two chains' compiled objects (their warm starts move with
every tick); do not share one between threads. It copies the instruments', hand's, law's and
environment's constants and holds the chains' compiled objects of the moment it is built: build
it after the models are final (``Mechanism.sync_backend`` makes new compiled objects).
"""

from __future__ import annotations

import numpy as np

from .._kernel_chain import KernelChain
from .._kernel_chain import _kernel as _compiled
from .._validation import as_vector
from ..control import ClosedLoopController, OpenLoopController
from ..environment import VirtualEnvironment, VirtualSphere, VirtualWall
from ..exceptions import InputError, LoopClosureError
from .coupled import CoupledLoop, Hand
from .device import Drives, ForceSensor, JointEstimator

__all__ = ["CompiledLoop", "compiled_loop", "estimates_along", "replay_force_loop", "unsupported"]

# the kernel's statuses (src/loop.cpp)
_CONTROLLER_CLOSURE, _PLANT_CLOSURE, _LIMITS, _SINGULAR, _BAD_INPUT = 1, 2, 3, 4, 5
_ENVIRONMENTS = {VirtualEnvironment: 0, VirtualWall: 1, VirtualSphere: 2}  # the kernel's kinds


def unsupported(loop: CoupledLoop, environment) -> str | None:
    """Why ``loop`` (with this virtual environment) cannot run compiled, or None when it can."""
    controller = loop.controller
    reason = _unsupported_law(controller)
    if reason is not None:
        return reason
    if not isinstance(loop.true_mech.chain, KernelChain):
        return "the Python backend"
    if controller.observer is not None or controller.gains.inertia not in ("full", "none"):
        return f'inertia "{controller.gains.inertia}"'
    if controller.torque_compensation is not None:
        return "a torque compensation"
    if type(environment) not in _ENVIRONMENTS or not _same_environment(environment, controller.environment):
        return "an environment other than the law's VirtualEnvironment, VirtualWall or VirtualSphere"
    for obj, cls in ((loop.drives, Drives), (loop.estimator, JointEstimator), (loop.sensor, ForceSensor),
                     (loop.hand, Hand)):
        if type(obj) is not cls:
            return f"the instrument {type(obj).__name__}"
    task = controller.mech.task
    for other in (loop.true_mech.task, loop.hand.task):
        if other.axes != task.axes or not np.array_equal(other.selection, task.selection):
            return "the law's model, the device and the hand on different task rows"
    if type(environment) is VirtualEnvironment and not task.is_paper:
        return "the urethra environment on task rows other than the paper's"
    return None


def _same_environment(environment, law_environment) -> bool:
    """Whether ``environment`` is the law's (the same object, or a contact environment with the
    same parameters: the law's is bound to its task by ``for_task``, a copy)."""
    if environment is law_environment:
        return True
    if type(environment) is VirtualEnvironment or type(environment) is not type(law_environment):
        return False
    return environment == law_environment


def _environment_constants(environment, m: int) -> tuple[dict, dict]:
    """The environment's constants for the kernel: ({name: value}, {name: array})."""
    kind = _ENVIRONMENTS[type(environment)]
    if kind == 0:  # VirtualEnvironment: the urethra path and the tissue gains per row
        path = environment.path
        return {"environment": 0}, {"env_stiffness": environment._gains[0], "env_damping": environment._gains[1],
                                    "path": list(path._geometry) + [float(path.angles[1])]}
    to_world, to_task = environment._maps
    scalars = {"environment": kind, "env_k": float(environment.stiffness), "env_b": float(environment.damping),
               "env_bilateral": float(bool(environment.bilateral))}
    arrays = {"env_to_world": to_world, "env_to_task": to_task}
    if kind == 1:  # VirtualWall._depth_normal: the unit normal as it computes it
        normal = np.asarray(environment.normal, dtype=float)
        arrays.update(env_point=np.asarray(environment.point, dtype=float), env_normal=normal / np.linalg.norm(normal))
    else:
        arrays["env_centre"] = np.asarray(environment.centre, dtype=float)
        scalars["env_radius"] = float(environment.radius)
    return scalars, arrays


def _unsupported_law(controller) -> str | None:
    """Why the law's force loop cannot run compiled (None: it can)."""
    if _compiled is None:
        return "the compiled kernel is not available"
    if not isinstance(controller.mech.chain, KernelChain):
        return "the Python backend"
    if type(controller) not in (OpenLoopController, ClosedLoopController):
        return f"the law {type(controller).__name__}"
    if controller.passivity is not None:
        return "the passivity layer"
    if getattr(controller.gains, "bias_cutoff", 0.0):
        return "the sensor-bias observer"
    return None


def _law_arrays(controller, m: int) -> tuple[dict, list]:
    """The law's gains for the kernel ({name: list}) and its flags [closed, anti-windup, derivative]."""
    closed = isinstance(controller, ClosedLoopController)
    if closed:
        kp, ki, kd, limit = controller._kp, controller._ki, controller._kd, controller.limit
    else:
        kp = ki = kd = limit = np.zeros(m)
    arrays = {"kp": kp, "ki": ki, "kd": kd, "integral_limit": np.broadcast_to(limit, (m,))}
    flags = [closed, closed and controller.gains.anti_windup, closed and bool(controller.gains.kd)]
    return arrays, flags


def _lists(arrays: dict) -> dict:
    return {k: [float(x) for x in np.ravel(v)] for k, v in arrays.items()}


def replay_force_loop(controller, drives: Drives, sensor: ForceSensor, period: float, hold: bool, plant, estimates):
    """:class:`~.replay.ReplayLoop` along a whole motion in one compiled call, on the terms precomputed along
    the motion (``plant``: J^-T, the torque the device takes, F_des; ``estimates``: the law's
    model torque, J^T, F_des): (F_T (N, n_task), the readings (N, n_task), the applied torque (N, n_ind),
    saturated (N,)), or None when the law is not covered (a passivity layer, a law of another
    class, the Python backend: the Python loop runs). The sensor's noise is drawn from ``sensor``
    beforehand (the stream the Python loop reads)."""
    if _unsupported_law(controller) is not None or type(drives) is not Drives or type(sensor) is not ForceSensor:
        return None
    c = np.ascontiguousarray
    tau_model, f_des = c(estimates.tau_model, dtype=np.float64), c(estimates.f_des, dtype=np.float64)
    n, m = tau_model.shape[0], f_des.shape[1]
    draws = n + (not hold)
    noise = np.zeros((n + 1, m))
    if sensor._noisy:
        noise[:draws] = sensor.white(draws)
    law, flags = _law_arrays(controller, m)
    arrays = _lists({"peak_demand": drives._peak_demand, "demand_gain": drives._demand_gain,
                     "sensor_bias": np.broadcast_to(sensor.bias, (m,)), **law})
    scalars = {"period": period, "delay": drives.delay, "sensor_alpha": sensor.alpha}
    f_user, f_sensor = np.empty((n, m)), np.empty((n, m))
    tau, saturated = np.empty_like(tau_model), np.zeros(n, dtype=bool)
    controller.reset()
    _compiled.replay(
        c(plant.jac_inv_t, dtype=np.float64), c(plant.tau_taken, dtype=np.float64), tau_model,
        c(estimates.jac_t, dtype=np.float64), f_des, noise, sensor._noisy, scalars, arrays,
        [int(bool(x)) for x in (*flags, hold)], f_user, f_sensor, tau, saturated,
    )
    return f_user, f_sensor, tau, saturated


def _encoder_arrays(est: JointEstimator) -> tuple[dict, dict]:
    """The encoders' constants for the kernel: ({name: value}, {name: list})."""
    scalars = {"alpha_v": est.alpha_v, "alpha_a": est.alpha_a, "gain_v": est._gain_v, "gain_a": est._gain_a}
    arrays = {"counts_per_rad": est._counts_per_rad, "rad_per_count": est._rad_per_count,
              "resolution": est.resolution}
    return scalars, _lists(arrays)


def estimates_along(estimator: JointEstimator, q: np.ndarray, v: np.ndarray, a: np.ndarray):
    """:meth:`JointEstimator.along <haptic_pin.simulation.device.JointEstimator.along>` compiled
    (the same recursion as its ``update``, without importing scipy.signal): the estimates (q, v,
    a) along the motion (shapes (N, n_ind)), the estimator left as after the last sample; None
    without the compiled kernel."""
    if _compiled is None or type(estimator) is not JointEstimator:
        return None
    if estimator.exact:
        return q, v, a
    q = np.ascontiguousarray(q, dtype=np.float64)
    out = tuple(np.empty_like(q) for _ in range(3))
    scalars, arrays = _encoder_arrays(estimator)
    _compiled.estimate_along(q, scalars, arrays, [int(estimator.quantised), int(estimator._partly_exact)], *out)
    if len(q):
        estimator.q, estimator.v, estimator.a = (x[-1].copy() for x in out)
    return out


def compiled_loop(loop: CoupledLoop, environment) -> CompiledLoop | None:
    """The :class:`CompiledLoop` of ``loop`` at its current state, or None when
    :func:`unsupported` gives a reason (then run ``loop`` itself)."""
    if unsupported(loop, environment) is not None:
        return None
    return CompiledLoop(loop, environment)


class CompiledLoop:
    """The compiled twin of a :class:`~haptic_pin.simulation.coupled.CoupledLoop` (see the module
    docstring): the same instruments, law, hand and models, its own copy of the loop's state
    (:meth:`pull` takes the Python loop's, :meth:`push` gives it back).

    Args:
        loop: the Python loop (covered: :func:`unsupported` is None).
        environment: the virtual environment of F_des (the law's).
    """

    def __init__(self, loop: CoupledLoop, environment):
        reason = unsupported(loop, environment)
        if reason is not None:
            raise ValueError(f"this loop runs in Python only: {reason}")
        self.loop = loop
        controller, drives, est, sensor, hand = loop.controller, loop.drives, loop.estimator, loop.sensor, loop.hand
        task = controller.mech.task
        n, m = loop.n, task.n
        law, law_flags = _law_arrays(controller, m)
        closed = law_flags[0]
        env_scalars, env_arrays = _environment_constants(controller.environment, m)
        encoder_scalars, encoder_arrays = _encoder_arrays(est)
        scalars = {
            "period": loop.period,
            "substeps": loop.substeps,
            "delay": loop.delay,
            "friction_velocity": drives.friction_velocity,
            "sensor_alpha": sensor.alpha,
            **encoder_scalars,
            **env_scalars,
        }
        arrays = {
            "peak_demand": drives._peak_demand,
            "demand_gain": drives._demand_gain,
            "coulomb": drives.coulomb,
            "viscous": drives.viscous,
            **encoder_arrays,
            "lower": loop.true_mech.lower_limits,
            "upper": loop.true_mech.upper_limits,
            "sensor_bias": np.broadcast_to(sensor.bias, (m,)),
            "hand_mass": hand.mass,
            "hand_stiffness": hand.stiffness,
            "hand_damping": hand.damping,
            "translation_axes": task.translation_axes,
            **env_arrays,
            **law,
        }
        arrays = _lists(arrays)
        flags = [
            est.exact,
            est.quantised,
            est._partly_exact,
            *law_flags,
            controller.gains.inertia == "full",
            drives.has_friction,
        ]
        row_axes = [-1] * m  # per task row: -1 a translation, else the tool axis of the rotation
        for row, axis in zip(task.rotation, task.rotation_axes):
            row_axes[int(row)] = int(axis)
        self._kernel = _compiled.CoupledLoop(
            controller.mech.chain._kernel, loop.true_mech.chain._kernel, scalars, arrays, row_axes,
            [int(bool(f)) for f in flags],
        )
        self.n_ind, self.n_task, self.n_translation, self.closed = n, m, len(task.translation), closed
        self._memory = self._memory_names()
        self.pull()

    # ------------------------------------------------------------------ the loop's state
    def pull(self, loop: CoupledLoop | None = None) -> None:
        """Take the Python loop's state (device, encoders, reading, sensor, delay line, law):
        this one's, or that of ``loop`` (another loop of the same models and instruments)."""
        loop = self.loop if loop is None else loop
        n, m = self.n_ind, self.n_task
        est, sensor, controller = loop.estimator, loop.sensor, loop.controller
        zeros_n, zeros_m = np.zeros(n), np.zeros(m)
        started = not est.exact and est.q is not None
        closed = self.closed
        previous = getattr(controller, "previous_error", None) if closed else None

        def vec(x, size):
            return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (size,)))

        self._kernel.set_state(
            vec(zeros_n if loop.q is None else loop.q, n),
            vec(zeros_n if loop.v is None else loop.v, n),
            vec(zeros_n if loop.a is None else loop.a, n),
            started,
            vec(est.q if started else zeros_n, n),
            vec(est.v if started else zeros_n, n),
            vec(est.a if started else zeros_n, n),
            loop.reading is not None,
            vec(zeros_m if loop.reading is None else loop.reading, m),
            sensor.state is not None,
            vec(zeros_m if sensor.state is None else sensor.state, m),
            bool(loop.saturated),
            bool(loop._pending),
            np.ascontiguousarray(np.ravel(loop._pending) if loop._pending else np.zeros(loop.delay * n)),
            vec(controller.integral if closed else zeros_m, m),
            previous is not None,
            vec(zeros_m if previous is None else previous, m),
        )

    def push(self) -> None:
        """Give the state back to the Python loop (which can then step on, or report its
        :meth:`~haptic_pin.simulation.coupled.CoupledLoop.state_vector`)."""
        loop, n = self.loop, self.n_ind
        (q, v, a, started, est_q, est_v, est_a, has_reading, reading, has_sensor, sensor_state, saturated, primed,
         pending, integral, has_previous, previous) = self._kernel.get_state()
        loop.q, loop.v, loop.a = np.array(q), np.array(v), np.array(a)
        loop._cached = None
        est = loop.estimator
        if not est.exact:
            est.q, est.v, est.a = (np.array(x) if started else None for x in (est_q, est_v, est_a))
        loop.reading = np.array(reading) if has_reading else None
        loop.sensor.state = np.array(sensor_state) if has_sensor else None
        loop.saturated = bool(saturated)
        pending = np.array(pending).reshape(loop.delay, n)
        loop._pending = [row.copy() for row in pending] if primed else []
        if self.closed:
            loop.controller.integral = np.array(integral)
            loop.controller.previous_error = np.array(previous) if has_previous else None

    # ------------------------------------------------------------------ one tick
    @property
    def saturated(self) -> bool:
        """Whether a drive hit its current limit at the last tick."""
        return bool(self._kernel.saturated)

    def tick(self) -> np.ndarray:
        """:meth:`CoupledLoop.tick <haptic_pin.simulation.coupled.CoupledLoop.tick>` on this
        loop's state: the torque the drives apply over the next period [N m], shape (n_ind,).

        Raises:
            LoopClosureError: the controller's model cannot close at the encoders' angles.
        """
        tau = np.empty(self.n_ind)
        self._raise(self._kernel.tick(tau))
        return tau

    def tick_at(self, q_ind, v_ind, a_ind, reading, out: np.ndarray | None = None) -> np.ndarray:
        """The per-tick entry of a real-time loop: the device's joints (q [rad], v [rad/s], a
        [rad/s^2], shapes (n_ind,), through the encoders' quantisation and filters) and the F/T
        sensor's reading ([N, N m], shape (n_task,), task rows) in, the torque the drives apply [N m]
        (shape (n_ind,), into ``out`` when given) out. The encoders' filters, the law's memory,
        the saturation flag and the delay line carry over from tick to tick.

        Raises:
            InputError: an argument of the wrong shape or with NaN/inf entries.
            LoopClosureError: the controller's model cannot close at the encoders' angles.
        """
        out = np.empty(self.n_ind) if out is None else out
        try:  # (the kernel checks sizes and finiteness: status _BAD_INPUT)
            status = self._kernel.tick_at(q_ind, v_ind, a_ind, reading, out)
        except (TypeError, ValueError):  # (not a float64 vector: a list, another dtype, a bad out)
            status = _BAD_INPUT
        if status == _BAD_INPUT:  # the checks raise the InputError; converted inputs are taken
            n = self.n_ind
            args = (as_vector(q_ind, n, "q_ind"), as_vector(v_ind, n, "v_ind"), as_vector(a_ind, n, "a_ind"),
                    as_vector(reading, self.n_task, "reading"))
            if not (type(out) is np.ndarray and out.dtype == np.float64 and out.shape == (n,)
                    and out.flags.c_contiguous):
                raise InputError(f"out must be a C-contiguous float64 array of shape ({n},)", "out")
            status = self._kernel.tick_at(*args, out)
        self._raise(status)
        return out

    def physics(self, tau_applied, reference, noise=None):
        """:meth:`CoupledLoop.physics <haptic_pin.simulation.coupled.CoupledLoop.physics>`
        with the drive torque held [N m] (n_ind,) and the hand's
        :class:`~haptic_pin.simulation.coupled.HandReference`; ``noise`` the sensor's white
        noise of this reading (n_task,) (default: the next of the sensor's stream).

        Returns:
            (F_T at the period's start (n_task,), F_des of the true state there (n_task,)).

        Raises:
            InputError: an array of the wrong shape or with NaN/inf entries.
            LoopClosureError: the device left its joint limits or its workspace.
            numpy.linalg.LinAlgError: singular mass matrix.
        """
        sensor = self.loop.sensor
        noisy = sensor._noisy
        if noise is None:
            noise = sensor.white(1)[0] if noisy else np.zeros(self.n_task)
        n, m, n_t = self.n_ind, self.n_task, self.n_translation
        args = (
            as_vector(tau_applied, n, "tau_applied"),
            as_vector(reference.position, n_t, "reference.position"),
            as_vector(reference.position_next, n_t, "reference.position_next"),
            as_vector(np.ravel(reference.rotation), 9, "reference.rotation"),
            as_vector(reference.velocity, m, "reference.velocity"),
            as_vector(reference.velocity_next, m, "reference.velocity_next"),
            as_vector(noise, m, "noise"),
        )
        f_user, f_des = np.empty(m), np.empty(m)
        self._raise(self._kernel.physics(*(np.ascontiguousarray(x) for x in args), noisy, f_user, f_des))
        return f_user, f_des

    # ------------------------------------------------------------------ a session
    def run(self, positions, rotations, velocities, noise=None, progress=None, chunk: int = 500) -> dict:
        """N periods of a session (``runner._run_coupled``): period k ticks, then moves device
        and hand on with the hand's reference from sample k to sample min(k + 1, N - 1).

        Args:
            positions: the hand's reference translation coordinates [m], shape (N, n_translation); rotations: its
                orientation (tool -> world), shape (N, 3, 3); velocities: its task velocity, shape (N, n_task).
            noise: the sensor's white noise per period [N, N m], shape (N, n_task) (default: the
                next N of the sensor's stream, as the Python loop would read them).
            progress: optional callable(samples done since the last call), every ``chunk`` periods.

        Returns:
            {"tau" (N, n_ind) applied [N m], "f_user" (N, n_task) F_T at t_k, "f_des" (N, n_task) at the
            true state at t_k, "f_sensor" (N, n_task) the reading after period k, "q" (N, n_ind) at t_k,
            "saturated" (N,) bool, "diverged" the first period that failed (None if none),
            "error" the exception that ended it (None)}; rows from the failed period on are NaN.

        Raises:
            InputError: a reference or noise array of the wrong shape or with NaN/inf entries.
        """
        c = np.ascontiguousarray
        positions, rotations, velocities = (c(x, dtype=np.float64) for x in (positions, rotations, velocities))
        n = len(positions)
        for name, x, shape in (("positions", positions, (n, self.n_translation)), ("rotations", rotations, (n, 3, 3)),
                               ("velocities", velocities, (n, self.n_task))):
            if x.shape != shape or not np.all(np.isfinite(x)):
                raise InputError(f"{name} must be finite, shape {shape}, got {x.shape}", name, shape, x.shape)
        sensor = self.loop.sensor
        noisy = sensor._noisy
        if noise is None:
            noise = sensor.white(n) if noisy else np.zeros((n, self.n_task))
        noise = c(noise, dtype=np.float64)
        if noise.shape != (n, self.n_task) or not np.all(np.isfinite(noise)):
            raise InputError(f"noise must be finite, shape ({n}, {self.n_task}), got {noise.shape}", "noise")
        out = {key: np.full((n, size), np.nan) for key, size in
               (("tau", self.n_ind), ("f_user", self.n_task), ("f_des", self.n_task), ("f_sensor", self.n_task),
                ("q", self.n_ind))}
        saturated = np.zeros(n, dtype=bool)
        done, status, step = 0, 0, n if progress is None else max(int(chunk), 1)
        while done < n and not status:
            stop = min(done + step, n)
            reached, status = self._kernel.run(
                positions, rotations, velocities, noise, noisy, done, stop, out["tau"], out["f_user"], out["f_des"],
                out["f_sensor"], out["q"], saturated,
            )
            if progress is not None:
                progress(reached - done)
            done = reached
        out["saturated"] = saturated
        out["diverged"], out["error"] = (done, self._error(status)) if status else (None, None)
        return out

    # ------------------------------------------------------------------ failures
    def _error(self, status: int) -> Exception | None:
        """The exception the Python loop raises for a kernel status."""
        if status == _CONTROLLER_CLOSURE:
            return self.loop.controller.mech.chain._failure()
        if status == _PLANT_CLOSURE:
            return self.loop.true_mech.chain._failure()
        if status == _LIMITS:
            return LoopClosureError("the device left its joint limits", float("nan"), 0)
        if status == _SINGULAR:
            return np.linalg.LinAlgError("singular mass matrix")
        return None

    def _raise(self, status: int) -> None:
        if status:
            raise self._error(status)

    # ------------------------------------------------------------------ the Loop protocol
    # (haptic_pin.simulation.loop.Loop: the declared state the simulator iterates and the
    # analysis linearises, laid out as the Python loop's CoupledLoop.state_layout)
    @property
    def twin(self) -> CoupledLoop:
        """The Python loop this one was built from (its parameters; its state is not kept in step:
        :meth:`push` gives it this one's)."""
        return self.loop

    def state_layout(self) -> dict:
        """:meth:`CoupledLoop.state_layout <haptic_pin.simulation.coupled.CoupledLoop.state_layout>`
        (the same names, sizes and order)."""
        return self.loop.state_layout()

    def state_vector(self) -> np.ndarray:
        """Every state of the loop at a tick boundary, laid out as :meth:`state_layout`, shape
        (n_state,): the Python loop's :meth:`~haptic_pin.simulation.coupled.CoupledLoop.state_vector`
        of the same state."""
        (q, v, a, started, est_q, est_v, est_a, _, reading, _, _, _, primed, pending, integral, has_previous,
         previous) = self._kernel.get_state()
        parts = [q, v, a]
        if not self.loop.estimator.exact:
            parts += [est_q, est_v, est_a]
        parts.append(reading)
        if self.loop.delay:
            parts.append(pending if primed else [0.0] * len(pending))
        for name in self._memory:
            parts.append(integral if name == "integral" else previous if has_previous else [0.0] * self.n_task)
        return np.concatenate(parts)

    def set_state_vector(self, x: np.ndarray) -> None:
        """Set every state from ``x`` laid out as :meth:`state_layout` (the sensor's filter state
        is the reading, the saturation flag cleared: as the Python loop's
        :meth:`~haptic_pin.simulation.coupled.CoupledLoop.set_state_vector`)."""
        n, m, delay = self.n_ind, self.n_task, self.loop.delay
        x = np.ascontiguousarray(x, dtype=np.float64)
        q, v, a = x[:n], x[n : 2 * n], x[2 * n : 3 * n]
        i = 3 * n
        exact = self.loop.estimator.exact
        if exact:
            est = (np.zeros(n),) * 3
        else:
            est, i = (x[i : i + n], x[i + n : i + 2 * n], x[i + 2 * n : i + 3 * n]), i + 3 * n
        reading, i = x[i : i + m], i + m
        pending, i = (x[i : i + delay * n], i + delay * n) if delay else (np.zeros(0), i)
        memory = {}
        for name in self._memory:
            memory[name], i = x[i : i + m], i + m
        zeros = np.zeros(m)
        integral, previous = memory.get("integral", zeros), memory.get("previous_error")
        self._kernel.set_state(q, v, a, not exact, *est, True, reading, True, reading, False, bool(delay), pending,
                               integral, previous is not None, zeros if previous is None else previous)

    def _memory_names(self) -> tuple:
        """The law's memory in the state vector, in its order (``controller.memory()``'s keys)."""
        names = tuple(self.loop.controller.memory())
        unknown = set(names) - {"integral", "previous_error"}
        if unknown:  # (unsupported() refuses the laws that keep other memory)
            raise ValueError(f"the compiled loop does not keep the law's {sorted(unknown)}")
        return names

    def step(self, reference, environment=None):
        """One control period: :meth:`tick`, then :meth:`physics` with the torque held
        (:meth:`CoupledLoop.step <haptic_pin.simulation.coupled.CoupledLoop.step>`).

        Returns:
            (tau_applied [N m] (n_ind,), F_T at t_k (n_task,), F_des at the true state at t_k
            (n_task,), q at t_k [rad] (n_ind,)).
        """
        q_start = self.q
        tau = self.tick()
        f_user, f_des = self.physics(tau, reference)
        return tau, f_user, f_des, q_start

    def set_environment(self, environment) -> None:
        """The law's virtual environment (F_des) replaced by ``environment`` (same class and task;
        e.g. ``environment.with_gains(k, b)``): the kernel's constants rebuilt, the state kept."""
        x = self.state_vector()
        self.loop.controller.environment = environment
        self.__init__(self.loop, environment)
        self.set_state_vector(x)

    # the device's state at the tick boundary, and what the analysis reads of the loop's parameters
    @property
    def q(self) -> np.ndarray:
        """The device's independent joint angles [rad], shape (n_ind,)."""
        return np.array(self._kernel.get_state()[0])

    @property
    def v(self) -> np.ndarray:
        """Their velocities [rad/s], shape (n_ind,)."""
        return np.array(self._kernel.get_state()[1])

    @property
    def a(self) -> np.ndarray:
        """Their accelerations at the last physics step's end [rad/s^2], shape (n_ind,)."""
        return np.array(self._kernel.get_state()[2])

    @property
    def reading(self) -> np.ndarray:
        """The sensor's last reading the law takes [N, N m], shape (n_task,)."""
        return np.array(self._kernel.get_state()[8])

    @property
    def last_wrench(self) -> np.ndarray | None:
        """The wrench on the hand at the last period's end [N, N m], shape (n_task,) (None before
        the first period, as the Python loop's)."""
        wrench = self._kernel.last_wrench
        return np.array(wrench) if len(wrench) else None

    n = property(lambda self: self.n_ind, doc="Independent joints.")
    period = property(lambda self: self.loop.period, doc="Control period T [s].")
    substeps = property(lambda self: self.loop.substeps, doc="Physics steps per period.")
    delay = property(lambda self: self.loop.delay, doc="Periods of command delay.")
    controller = property(lambda self: self.loop.controller, doc="The law (its parameters).")
    true_mech = property(lambda self: self.loop.true_mech, doc="The simulated device.")
    drives = property(lambda self: self.loop.drives, doc="The drives (their parameters).")
    estimator = property(lambda self: self.loop.estimator, doc="The encoders (their parameters).")
    sensor = property(lambda self: self.loop.sensor, doc="The F/T sensor (its parameters and noise stream).")
    hand = property(lambda self: self.loop.hand, doc="The hand beyond the sensor.")

    def acceleration(self, *args, **kwargs):
        """The Python loop's continuous-time dynamics
        (:meth:`CoupledLoop.acceleration <haptic_pin.simulation.coupled.CoupledLoop.acceleration>`:
        stateless; the exact-ZOH linearisation reads it)."""
        return self.loop.acceleration(*args, **kwargs)

    def start(self, q_ind, v_ind, a_ind) -> None:
        """:meth:`CoupledLoop.start <haptic_pin.simulation.coupled.CoupledLoop.start>`: the
        device at (q, v, a), instruments and law fresh."""
        self.loop.start(q_ind, v_ind, a_ind)
        self.pull()
