"""The coupled loop compiled: :class:`CompiledLoop`, the twin of a
:class:`~haptic_pin.simulation.coupled.CoupledLoop` whose tick (encoders, the law's computed torque
and force loop, the drives, the delay line) and physics (RK4 on device + hand with the torque
held, the friction step, the sensor at the period's end) run in C++ (``haptic_pin._kernel``,
src/loop.cpp), step for step the Python loop's (tested equal to it).

Structure as MuJoCo's ``rollout``: Python checks the inputs, allocates the outputs and draws the
sensor's white noise beforehand (the same stream the Python sensor reads, so both loops see the
same numbers); :meth:`CompiledLoop.run` then runs a whole session in one call, and
:meth:`CompiledLoop.tick_at` is the per-tick entry of a real-time loop.

Parameters cross to C++ as typed structs (src/loop_params.hpp, :mod:`haptic_pin.kernel_types`),
each built by its element's own ``kernel_params()``: the loop's (``CoupledLoop.kernel_params``),
the law's, its environment's, the drives', the encoders', the sensor's, the hand's, and the
passivity layer's, the acceleration observer's and the torque compensation's when the law has
them; the state as named structs (``LoopState``, ``LawState``, ``ObserverState``, the layer's
named arrays), laid out in :meth:`CompiledLoop.state_vector` by the Python loop's
``state_layout()`` names.

Covered (:func:`~.kernel_coverage.unsupported` returns None): both models on the compiled backend;
the laws :class:`~haptic_pin.control.OpenLoopController` (Eq. 9) and
:class:`~haptic_pin.control.ClosedLoopController` (PI(D), Eq. 12, anti-windup and the integral
clamp, ``rotation_scale``, the sensor-bias observer of ``bias_cutoff``), inertia "full", "none" or
"observer" (:class:`~haptic_pin.observer.KalmanAcceleration`), the passivity layer
(:class:`~haptic_pin.passivity.PassivityLayer`, its record and the true port energy beside it),
the torque compensation of an identified model
(:class:`~haptic_pin.identification.model.DriveCompensation`); the drives, the encoders (quantised or
exact, filtered), the sensor (bias, white noise, low-pass) and the command delay of
:mod:`.device`; the :class:`~haptic_pin.simulation.hand.Hand`; any task space with the law's
environment one of :class:`~haptic_pin.environment.VirtualEnvironment` (the paper's task),
:class:`~haptic_pin.environment.VirtualWall`, :class:`~haptic_pin.environment.VirtualSphere`.
The law's elements are src/law_elements.cpp, step for step their Python reference's, to rounding
(the matrix-vector products are Eigen's, not NumPy's BLAS). Anything else runs the Python loop
(:func:`~.kernel_coverage.unsupported` says why). The replay's compiled force loop is
:mod:`.kernel_replay`.

Threads: a CompiledLoop holds the two chains' compiled objects (their warm starts move with
every tick); do not share one between threads. It copies the elements' constants and holds the
chains' compiled objects of the moment it is built: build it after the models are final
(``Mechanism.sync_backend`` makes new compiled objects).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_vector
from ..exceptions import InputError, LoopClosureError
from ..kernel_types import compiled, kernel_struct
from .coupled import CoupledLoop
from .kernel_coverage import unsupported, unsupported_plant
from .kernel_replay import estimates_along, passivity_record, replay_force_loop

__all__ = [
    "CompiledLoop",
    "compiled_loop",
    "compiled_plant",
    "estimates_along",
    "kernel_parameters",
    "replay_force_loop",
    "unsupported",
    "unsupported_plant",
]

# the kernel's statuses (src/loop.cpp)
_CONTROLLER_CLOSURE, _PLANT_CLOSURE, _LIMITS, _SINGULAR, _BAD_INPUT = 1, 2, 3, 4, 5
_LAW_MEMORY = ("integral", "previous_error", "observer", "sensor_bias", "last_f_in")
"""The law's memory (``controller.memory()``'s names) the kernel keeps."""


def compiled_plant(loop: CoupledLoop) -> CompiledLoop | None:
    """The compiled physics of ``loop`` whose law runs in Python (e.g. the excitation's
    :class:`~haptic_pin.identification.tracking.JointTrackingLaw`): a :class:`CompiledLoop`
    of which only :meth:`~CompiledLoop.physics`, :meth:`~CompiledLoop.pull` and
    :meth:`~CompiledLoop.push_plant` are used (its own tick is no law: it must not be called), or
    None when :func:`unsupported_plant` gives a reason (then run ``loop.physics``)."""
    if unsupported_plant(loop) is not None:
        return None
    return CompiledLoop(loop, None, plant_only=True)


def compiled_loop(loop: CoupledLoop, environment) -> CompiledLoop | None:
    """The :class:`CompiledLoop` of ``loop`` at its current state, or None when
    :func:`unsupported` gives a reason (then run ``loop`` itself)."""
    if unsupported(loop, environment) is not None:
        return None
    return CompiledLoop(loop, environment)


def kernel_parameters(loop: CoupledLoop, plant_only: bool = False) -> dict:
    """The typed parameters the compiled loop of ``loop`` is built from (``haptic_pin._kernel``'s
    structs, src/loop_params.hpp), by the kernel's argument names: "loop", "law", "environment",
    "drives", "encoders", "sensor", "hand", and "passivity", "observer", "compensation" (None when
    the law has none), each its element's own ``kernel_params()``. ``plant_only``: an idle law
    (:func:`compiled_plant`). The two chains go to the kernel as their compiled objects."""
    controller, n, m = loop.controller, loop.n, loop.controller.mech.task.n
    if plant_only:  # (the kernel's law and its elements unused)
        law, environment = _idle_law(m)
        passivity = observer = compensation = None
    else:
        law, environment = controller.kernel_params(loop.period), controller.environment.kernel_params()
        layer, observer, compensation = controller.passivity, controller.observer, controller.torque_compensation
        passivity = None if layer is None else layer.kernel_params(n)
        observer = None if observer is None else observer.kernel_params()
        compensation = None if compensation is None else compensation.kernel_params(n)
    return {"loop": loop.kernel_params(), "law": law, "environment": environment, "drives": loop.drives.kernel_params(),
            "encoders": loop.estimator.kernel_params(), "sensor": loop.sensor.kernel_params(m),
            "hand": loop.hand.kernel_params(), "passivity": passivity, "observer": observer,
            "compensation": compensation}


def _idle_law(m: int):
    """The kernel's law and environment of a plant-only loop (never ticked): an open loop on a
    wall of zero stiffness, ``m`` task rows."""
    zeros = np.zeros(m)
    law = kernel_struct("LawParams", closed=False, anti_windup=False, derivative=False, kp=zeros, ki=zeros, kd=zeros,
                        integral_limit=zeros)
    wall = kernel_struct("EnvironmentParams", kind=compiled.EnvironmentKind.wall, to_world=np.zeros((3, m)),
                         to_task=np.zeros((m, 3)))
    return law, wall


class CompiledLoop:
    """The compiled twin of a :class:`~haptic_pin.simulation.coupled.CoupledLoop` (see the module
    docstring): the same instruments, law, hand and models, its own copy of the loop's state
    (:meth:`pull` takes the Python loop's, :meth:`push` gives it back).

    Args:
        loop: the Python loop (covered: :func:`unsupported` is None).
        environment: the virtual environment of F_des (the law's).
    """

    def __init__(self, loop: CoupledLoop, environment, plant_only: bool = False):
        reason = unsupported_plant(loop) if plant_only else unsupported(loop, environment)
        if reason is not None:
            raise ValueError(f"this loop runs in Python only: {reason}")
        self.loop = loop
        task = loop.controller.mech.task
        self.plant_only = plant_only
        params = kernel_parameters(loop, plant_only)
        chains = (loop.controller.mech.chain.compiled, loop.true_mech.chain.compiled)
        self._kernel = compiled.CoupledLoop(*chains, **params)
        self.n_ind, self.n_task, self.n_translation = loop.n, task.n, len(task.translation)
        self.closed = params["law"].closed
        self.port_work = None
        """The energy the hand put into the device over the last :meth:`physics` period [J] per task
        row (n_task,) when the Python loop's ``measure_port_work`` is set, else None."""
        self._memory = () if plant_only else self._memory_names()  # (a Python law keeps its own)
        self.pull()

    # ------------------------------------------------------------------ the loop's state
    def pull(self, loop: CoupledLoop | None = None) -> None:
        """Take the Python loop's state (device, encoders, reading, sensor, delay line, law and
        its elements): this one's, or that of ``loop`` (another loop of the same models and
        instruments)."""
        loop = self.loop if loop is None else loop
        self._kernel.set_state(loop.kernel_state())
        if self.plant_only:
            return
        controller = loop.controller
        self._kernel.set_law_state(controller.kernel_state())
        if controller.observer is not None:
            self._kernel.set_observer_state(controller.observer.kernel_state())
        if controller.passivity is not None:
            self._kernel.set_passivity_state(
                {k: [float(x) for x in np.ravel(v)] for k, v in controller.passivity.kernel_state(self.n_ind).items()})

    def push(self) -> None:
        """Give the state back to the Python loop (which can then step on, or report its
        :meth:`~haptic_pin.simulation.coupled.CoupledLoop.state_vector`)."""
        loop = self.loop
        loop.set_kernel_state(self._kernel.get_state())
        controller = loop.controller
        controller.set_kernel_state(self._kernel.get_law_state())
        if controller.observer is not None:
            controller.observer.set_kernel_state(self._kernel.get_observer_state())
        if controller.passivity is not None:
            controller.passivity.set_kernel_state(self._kernel.get_passivity_state())

    def push_plant(self) -> None:
        """Give the plant's state back to the Python loop: the device (q, v, a), the sensor's
        reading and filter, what :meth:`physics` moves on (the encoders, the delay line and the
        law stay the Python loop's: a Python law's ticks change them)."""
        self.loop.set_kernel_state(self._kernel.get_state(), plant_only=True)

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
        noisy = sensor.noisy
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
        measure = bool(self.loop.measure_port_work)
        self._kernel.measure_port_work = measure
        self._raise(self._kernel.physics(*(np.ascontiguousarray(x) for x in args), noisy, f_user, f_des))
        self.port_work = np.array(self._kernel.port_work) if measure else None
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
            "error" the exception that ended it (None), and with a passivity layer "passivity" its
            record with the true port energy as
            :attr:`LoopResult.passivity <haptic_pin.simulation.runner.LoopResult.passivity>`};
            rows from the failed period on are NaN.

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
        noisy = sensor.noisy
        if noise is None:
            noise = sensor.white(n) if noisy else np.zeros((n, self.n_task))
        noise = c(noise, dtype=np.float64)
        if noise.shape != (n, self.n_task) or not np.all(np.isfinite(noise)):
            raise InputError(f"noise must be finite, shape ({n}, {self.n_task}), got {noise.shape}", "noise")
        out = {key: np.full((n, size), np.nan) for key, size in
               (("tau", self.n_ind), ("f_user", self.n_task), ("f_des", self.n_task), ("f_sensor", self.n_task),
                ("q", self.n_ind))}
        saturated = np.zeros(n, dtype=bool)
        layer = self.loop.controller.passivity
        if layer is not None:  # (the true port energy is counted from this run's start, as runner._run_coupled)
            self._kernel.begin_record(n)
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
        if layer is not None:
            out["passivity"] = passivity_record(self._kernel.end_record(), layer, n, True)
        return out

    # ------------------------------------------------------------------ failures
    def _error(self, status: int) -> Exception | None:
        """The exception the Python loop raises for a kernel status."""
        if status == _CONTROLLER_CLOSURE:
            return self.loop.controller.mech.chain.failure()
        if status == _PLANT_CLOSURE:
            return self.loop.true_mech.chain.failure()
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

    def _named_state(self) -> dict:
        """Every entry of :meth:`state_layout` by name, from the kernel's named state."""
        s, law, n = self._kernel.get_state(), self._kernel.get_law_state(), self.n_ind
        zeros = np.zeros(self.n_task)
        values = {"q": s.q, "v": s.v, "a": s.a, "estimator_q": s.estimator_q, "estimator_v": s.estimator_v,
                  "estimator_a": s.estimator_a, "reading": s.reading}
        pending = np.array(s.pending) if s.pending_primed else np.zeros((self.loop.delay, n))
        values.update({f"pending_{i}": row for i, row in enumerate(pending)})
        observer = self._kernel.get_observer_state()  # (the law's memory() gives zeros before a start)
        memory = {"integral": law.integral, "previous_error": law.previous_error if law.has_previous_error else zeros,
                  "sensor_bias": law.bias, "last_f_in": law.last_f_in if law.has_last_f_in else zeros,
                  "observer": (np.ravel(observer.x) if observer.started else np.zeros(3 * n)) if observer else None}
        values.update({"law_" + name: memory[name] for name in self._memory})
        layer = self._kernel.get_passivity_state()
        values.update({"passivity_" + k: v for k, v in (layer or {}).items()})
        return values

    def state_vector(self) -> np.ndarray:
        """Every state of the loop at a tick boundary, laid out as :meth:`state_layout`, shape
        (n_state,): the Python loop's :meth:`~haptic_pin.simulation.coupled.CoupledLoop.state_vector`
        of the same state."""
        values = self._named_state()
        return np.concatenate([np.ravel(values[name]) for name in self.state_layout()])

    def set_state_vector(self, x: np.ndarray) -> None:
        """Set every state from ``x`` laid out as :meth:`state_layout` (the sensor's filter state
        is the reading, the saturation flag cleared: as the Python loop's
        :meth:`~haptic_pin.simulation.coupled.CoupledLoop.set_state_vector`)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        values, i = {}, 0
        for name, size in self.state_layout().items():
            values[name], i = x[i : i + size], i + size
        n, delay, exact = self.n_ind, self.loop.delay, self.loop.estimator.exact
        zeros_n, zeros_m = np.zeros(n), np.zeros(self.n_task)
        reading = values["reading"]
        self._kernel.set_state(kernel_struct(
            "LoopState", q=values["q"], v=values["v"], a=values["a"], estimator_started=not exact,
            **{f"estimator_{k}": zeros_n if exact else values[f"estimator_{k}"] for k in "qva"},
            has_reading=True, reading=reading, sensor_started=True, sensor_state=reading, saturated=False,
            pending_primed=bool(delay),
            pending=np.array([values[f"pending_{i}"] for i in range(delay)]).reshape(delay, n),
        ))
        law = self._kernel.get_law_state()  # (the law's set_memory: what is in the layout, each started)
        law.integral = values.get("law_integral", zeros_m)
        law.has_previous_error = "law_previous_error" in values
        law.previous_error = values.get("law_previous_error", zeros_m)
        if "law_sensor_bias" in values:
            law.bias, law.last_f_in, law.has_last_f_in = values["law_sensor_bias"], values["law_last_f_in"], True
        self._kernel.set_law_state(law)
        if "law_observer" in values:
            self._kernel.set_observer_state(kernel_struct("ObserverState", started=True,
                                                          x=values["law_observer"].reshape(n, 3)))
        prefix = "passivity_"
        layer = {k[len(prefix):]: [float(v) for v in x] for k, x in values.items() if k.startswith(prefix)}
        if layer:
            self._kernel.set_passivity_state(layer)

    def _memory_names(self) -> tuple:
        """The law's memory in the state vector, in its order (``controller.memory()``'s keys)."""
        names = tuple(self.loop.controller.memory())
        unknown = set(names) - set(_LAW_MEMORY)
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
        return np.array(self._kernel.get_state().q)

    @property
    def v(self) -> np.ndarray:
        """Their velocities [rad/s], shape (n_ind,)."""
        return np.array(self._kernel.get_state().v)

    @property
    def a(self) -> np.ndarray:
        """Their accelerations at the last physics step's end [rad/s^2], shape (n_ind,)."""
        return np.array(self._kernel.get_state().a)

    @property
    def reading(self) -> np.ndarray:
        """The sensor's last reading the law takes [N, N m], shape (n_task,)."""
        return np.array(self._kernel.get_state().reading)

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
