"""One call runs a force-control simulation: :func:`simulate`.

Replay (the paper's test): the user's hand imposes the recorded motion (q, v, a from the
session's inverse kinematics). The wrench the device applies to the hand is what its drives
produce minus what its own (true) dynamics and friction take,

    F_T = J^-T (tau_drive - tau_friction - tau_needed),  tau_needed = S^T rnea_true(q, v, S a + Sdot v),

with J, tau_needed of the real device (heavier than the model, see DeviceConfig); these depend
on the motion only, so they are computed once per session and shared by the control laws. So
does what the controller derives from its encoders: the estimates are of the imposed motion
(quantisation and filters, no noise), hence so are its states, its model torque
J^T (M_m vdot + V_m + G_m) and F_des. All of these are computed along the whole motion first,
with the batched forms of the per-tick calls (:meth:`ClosedChain.states`,
:func:`dynamics.inverse_dynamics_along`, :meth:`VirtualEnvironment.wrenches`); only the force
loop (sensor, F_in, drives) runs tick by tick. The result is the tick-by-tick replay's (tested).

Coupled: the hand is a mass-spring-damper that pulls the tool along the recorded motion, and the
device's constrained dynamics are integrated with the hand's mass moving with the tool
(:mod:`.coupled`: the equations, the integrator and the loop with its states explicit).

On the compiled backend the per-tick loops run in C++ (:mod:`.kernel_loop`: the replay's force
loop, the encoders along the motion, the whole coupled loop) for the laws and options covered
there (the passivity layer, the observers and an identified torque compensation among them); the
rest (a custom law, instrument or environment) and the Python backend run the Python loops,
which are the reference.

Control tick (period T, both modes): encoders and the F/T sensor are sampled, the law computes
tau, the drives apply it (saturated, true gains) and hold it for T (zero-order hold). With the
hold switched off the plant sees the command of the same sample (the closed loop then uses the
previous sensor sample, as any discrete loop must).
"""

from __future__ import annotations

import dataclasses
import os
import time as _time
import warnings
from dataclasses import dataclass

import numpy as np

from ..config import SimulationConfig, laws_of
from ..control import OpenLoopController
from ..exceptions import ConfigError, HapticError, HapticWarning, LoopClosureError
from ..mechanism import Mechanism
from ..observer import law_observer
from ..session import JointTrajectory, Session
from .checks import warn_run
from .coupled import CoupledLoop, HandReference, coupled_hand
from .device import Drives, ForceSensor
from .kernel_loop import CompiledLoop, replay_force_loop
from .loop import build_law, build_loop, law_seed
from .metrics import force_error_metrics, steady_window_start
from .rendering import rendering_metrics
from .replay import ReplayEstimates, ReplayLoop, ReplayPlant
from .results import LoopResult, SimulationResult
from .sessions import make_session

__all__ = ["CoupledSetup", "LoopResult", "SimulationResult", "check_mode", "coupled_setup", "simulate"]


def _check_arguments(config, mech, session, progress, controller_mech, torque_compensation) -> None:
    """:func:`simulate`'s arguments of the right kinds, or a ConfigError saying what to pass."""
    if config is not None and not isinstance(config, SimulationConfig):
        hint = " (a dict of parameters: SimulationConfig.from_mapping(it))" if isinstance(config, dict) else ""
        raise ConfigError(f"simulate: config must be a SimulationConfig or None, got {type(config).__name__}{hint}")
    for name, value in (("mech", mech), ("controller_mech", controller_mech)):
        if value is not None and not isinstance(value, Mechanism):
            path = isinstance(value, (str, os.PathLike))
            hint = " (a URDF or loop-closure path: Mechanism.from_urdf(...))" if path else ""
            raise ConfigError(f"simulate: {name} must be a Mechanism or None, got {type(value).__name__}{hint}")
    if session is not None and not isinstance(session, Session):
        raise ConfigError(f"simulate: session must be a Session or None, got {type(session).__name__}")
    for name, value in (("progress", progress), ("torque_compensation", torque_compensation)):
        if value is not None and not callable(value):
            raise ConfigError(f"simulate: {name} must be callable or None, got {type(value).__name__}")


def simulate(
    config: SimulationConfig | None = None,
    mech: Mechanism | None = None,
    session: Session | None = None,
    progress=None,
    controller_mech: Mechanism | None = None,
    torque_compensation=None,
) -> SimulationResult:
    """Run the configured force-control simulation.

    Args:
        config: every parameter (default: :class:`SimulationConfig` defaults).
        mech: the controller's model of the device (default: the paper's device); the simulated
            device is this model with ``config.device.mass_scale`` applied.
        session: the user motion (default: from ``config.session``, generated or read from CSV).
        progress: optional callable(n_samples_done_since_last_call) for a progress bar; the
            total is :func:`progress_total`.
        controller_mech: the controller's model when it is not ``mech`` (e.g. an identified
            one); the simulated device stays ``mech`` with the mass scale.
        torque_compensation: optional callable(tau_ind, v_ind) -> demand, affine in tau with a
            ``gain`` attribute (tau + f(v)) / gain (the identified drives,
            :class:`~haptic_pin.identification.model.DriveCompensation`), applied to the laws' torques.

    Returns:
        :class:`SimulationResult`.

    Raises:
        SessionError: unreadable session file. WorkspaceError: the session leaves the workspace.
        ConfigError: inconsistent parameters.
    """
    _check_arguments(config, mech, session, progress, controller_mech, torque_compensation)
    config = SimulationConfig() if config is None else config
    check_mode(config)
    started = _time.perf_counter()
    mech = Mechanism.from_config(config) if mech is None else mech
    session = make_session(config, mech.task) if session is None else session
    config = config.for_joints(mech.independent_joints, mech.actuators)  # per-joint tables by name, checked
    config = config.for_task(mech.task)  # per-task-row parameters and the environment, checked
    if session.pose.shape[1] != mech.task.n:
        raise ConfigError(
            f"the session has {session.pose.shape[1]} task coordinates per sample; the device's task has "
            f"{mech.task.n} ({', '.join(mech.task.axes)})",
            "session",
        )
    steady_window_start(session.time, config.steady_start)  # (raises before computing)
    warn_run(config)
    if abs(session.rate - config.rate) > 1e-9 * config.rate:
        session = session.resampled(config.rate)
    true_mech = mech.with_mass_scale(config.device.mass_scale)
    traj = session.joint_trajectory(mech.clone(), progress)
    env = config.environment.for_task(mech.task)
    plant = estimates = reference = None  # what the laws share: the device along the motion and
    # the controller's estimates of it (replay), or the hand's reference (coupled)
    ctrl_model = controller_mech or mech
    if config.mode == "replay":
        plant = ReplayPlant(true_mech, Drives(mech.actuators, config.device), env, traj, progress)
        law = OpenLoopController(ctrl_model.clone(), env, config.controller, observer=law_observer(config, mech))
        estimates = ReplayEstimates(law, config, plant, traj, progress)
        if torque_compensation is not None:  # (tau + f(v_e)) / gain, on the precomputed terms
            estimates.tau_model = torque_compensation(estimates.tau_model, estimates.v)
            estimates.jac_t = estimates.jac_t / np.asarray(torque_compensation.gain)[:, None]
    else:
        reference = _reference(true_mech.clone(), traj)
    wall = {"prepare": _time.perf_counter() - started}
    loops = {}
    law_config = resolved_damper(config, mech)  # (the passivity damper's filter chosen once for the laws)
    for law in laws_of(config):
        name = result_name(law)
        t0 = _time.perf_counter()
        # the model given, with its own warm starts
        controller = build_law(law_config, mech, law, model=ctrl_model.clone(), environment=env,
                               torque_compensation=torque_compensation)
        rng = np.random.default_rng(law_seed(config, law))  # one stream per law
        if config.mode == "replay":
            loop = _run_replay(name, controller, config, traj, plant, estimates, rng, progress)
        else:
            loop = _run_coupled(name, controller, config, mech, reference, traj, true_mech, rng, progress)
        metrics = force_error_metrics(traj.time, loop.error, config.steady_start,
                                      task=None if mech.task.is_paper else mech.task)
        loops[name] = dataclasses.replace(loop, metrics=metrics, joints=tuple(mech.independent_joints))
        wall[name] = _time.perf_counter() - t0
        # (after the law's wall time: the spectra are the metrics' cost, not the law's)
        coupled = config.mode == "coupled"  # (a replay's handle follows the imposed motion: no buzz to read)
        rendering = rendering_metrics(traj.time, loop.error, loop.f_user, loop.saturated, config.steady_start,
                                      mech.task, position=_handle_position(true_mech, traj, loop) if coupled else None,
                                      hand=coupled_hand(config, mech.task) if coupled else None)
        loops[name] = dataclasses.replace(loops[name], rendering=rendering)
    return SimulationResult(config, session, traj, loops, wall, mech.task, tuple(mech.independent_joints))


def check_mode(config: SimulationConfig) -> None:
    """The device options that hold in one mode only, checked against ``config.mode``.

    Raises:
        ConfigError: ``device.zero_order_hold = false`` in coupled mode (the drives hold each
            command for the period there), ``device.joint_stiffness`` in replay.
    """
    if config.mode == "coupled" and not config.device.zero_order_hold:
        raise ConfigError(
            "device.zero_order_hold = false is a replay idealisation; in coupled mode the drives hold "
            "each command for the control period (set it true)",
            "device.zero_order_hold",
        )
    if config.mode == "replay" and _any_value(config.device.joint_stiffness):
        raise ConfigError("device.joint_stiffness: a compliant drive runs in coupled mode only (replay imposes the "
                          "links' motion, not the rotors')", "device.joint_stiffness")


def resolved_damper(config: SimulationConfig, mech) -> SimulationConfig:
    """``config`` with ``passivity.velocity_cutoff_from_modes`` resolved: the damper's velocity
    cut-off [Hz] chosen from the coupled loop's unstable modes (the configured one when there is
    none it can hold), the option then cleared; unchanged without it. A warning names the
    unstable modes the damper cannot hold."""
    layer = config.passivity
    if layer.mode == "off" or not layer.velocity_cutoff_from_modes:
        return config
    return config.replace({"passivity": {"velocity_cutoff": _damper_cutoff(config, mech),
                                         "velocity_cutoff_from_modes": False}})


def _damper_cutoff(config: SimulationConfig, mech) -> float:
    """The passivity damper's velocity cut-off [Hz] chosen from the coupled loop's unstable modes."""
    from ..stability.damper import choose_velocity_cutoff  # (the analysis: only for this option)

    mask, limit = config.passivity.for_task(mech.task)
    limit = float(limit[mask].min())
    try:
        cutoff, _, not_held = choose_velocity_cutoff(config.replace({"mode": "coupled"}), mech, limit)
    except HapticError as exc:  # (e.g. a loop the analysis cannot linearise)
        warnings.warn(f"the passivity damper's filter could not be chosen from the loop's modes ({exc}): it stays at "
                      f"{config.passivity.velocity_cutoff:g} Hz", HapticWarning, stacklevel=4)
        return config.passivity.velocity_cutoff
    if not_held:
        modes = ", ".join(f"{m.frequency:.0f} Hz (|z| = {m.abs_z:.5f})" for m in not_held)
        warnings.warn(f"the passivity layer's damper cannot hold the loop's unstable mode(s) {modes}: no velocity "
                      f"filter lets a damping within its limit ({limit:.3g} N s/m) bring them inside the unit circle",
                      HapticWarning, stacklevel=4)
    return config.passivity.velocity_cutoff if cutoff is None else cutoff


def result_name(law: str) -> str:
    """The name a law's results go by: "open_loop", "closed_loop" for the paper's two laws."""
    return {"open": "open_loop", "closed": "closed_loop"}.get(law, law)


def _any_value(values) -> bool:
    """Whether a per-joint parameter (a list or a table by joint name) is nonzero anywhere."""
    return any(values.values() if isinstance(values, dict) else values)


def progress_total(config: SimulationConfig, session: Session | None = None) -> int:
    """Samples a :func:`simulate` call reports to ``progress`` (for a progress bar's length);
    a whole session file's length needs the ``session``."""
    duration = session.duration if session is not None else config.duration or 0.0
    n = int(np.floor(duration * config.rate + 1e-9)) + 1
    loops = 2 if config.control == "both" else 1
    return n * (1 + 2 * (config.mode == "replay") + loops)


def _run_replay(name, controller, config, traj, plant, estimates, rng, progress) -> LoopResult:
    """The force loop of one law along the replayed motion, tick by tick, on the terms
    precomputed along it: tau = [M_ind a + h_ind] + J^T F with F from ``force_command``."""
    period = 1.0 / config.rate
    drives = plant.drives
    sensor = ForceSensor(config.sensor, period, rng)
    n = len(traj.time)
    n_task = controller.mech.task.n
    f_user, f_sensor, tau_out = np.empty((n, n_task)), np.empty((n, n_task)), np.empty((n, controller.mech.n_ind))
    saturated = np.zeros(n, dtype=bool)
    hold = config.device.zero_order_hold  # (the plant sees the command held since the last sample)
    layer = controller.passivity
    passivity = {}  # (the layer's record, with one)
    compiled = replay_force_loop(controller, drives, sensor, period, hold, plant, estimates, passivity)
    if compiled is not None:  # (None: a law or option only the Python loop covers)
        f_user, f_sensor, tau_out, saturated = compiled
        if progress is not None:
            progress(n)
        return LoopResult(name, plant.f_des.copy(), f_user, f_sensor, tau_out, traj.q.copy(), saturated,
                          passivity=passivity or None)
    record = _PassivityRecord(n, layer)
    loop = ReplayLoop(controller, drives, sensor, period, hold, plant, estimates)
    loop.start()
    for k in range(n):
        tau_out[k], f_user[k], f_sensor[k], saturated[k] = loop.step(k)
        record.add(k, layer)
        if progress is not None and k % 500 == 499:
            progress(500)
    return LoopResult(name, plant.f_des.copy(), f_user, f_sensor, tau_out, traj.q.copy(), saturated,
                      passivity=record.arrays())


@dataclass(frozen=True)
class CoupledSetup:
    """A coupled run of one law as :func:`simulate` prepares it (:func:`coupled_setup`)."""

    config: SimulationConfig
    """The config checked against the mechanism (per-joint tables as tuples)."""
    session: Session | None
    trajectory: JointTrajectory | None
    reference: tuple | None
    """The hand's reference: translation coordinates [m] (N, n_t), orientation (N, 3, 3), task
    velocity (N, n_task)."""
    loop: CoupledLoop
    """The loop, its device at the session's start, its sensor's noise stream the law's."""
    environment: object
    """The law's virtual environment (on the device's task)."""


def coupled_setup(config: SimulationConfig, mech: Mechanism, law: str, session: Session | None = None,
                  device: bool = True, controller_mech: Mechanism | None = None,
                  torque_compensation=None) -> CoupledSetup:
    """The coupled loop of ``law`` ("open", "closed") built and started exactly as
    :func:`simulate` builds it for a coupled run of that law alone (``config.control`` = law): the
    same session, models, warm starts and sensor-noise stream, so that a loop stepped by other
    means (``haptic run``'s simulated device) repeats ``simulate``'s numbers. The law's options
    (passivity layer, observer) are :func:`simulate`'s too.

    Args:
        device: False builds the loop for its law alone (``haptic run``'s law side): no session
            (``session``, ``trajectory`` and ``reference`` None), the device at its home pose.
        controller_mech, torque_compensation: the law's own model and drive compensation, as
            :func:`simulate` takes them (an identified model); the device stays ``mech``.

    Raises:
        ConfigError: as :func:`simulate` (:func:`check_mode` among them).
    """
    config = config.replace({"mode": "coupled", "control": law})
    check_mode(config)
    if device:
        session = session or make_session(config, mech.task)
    config = config.for_joints(mech.independent_joints).for_task(mech.task)
    traj = reference = None
    if device and abs(session.rate - config.rate) > 1e-9 * config.rate:
        session = session.resampled(config.rate)
    true_mech = mech.with_mass_scale(config.device.mass_scale)
    if device:
        traj = session.joint_trajectory(mech.clone())
    env = config.environment.for_task(mech.task)
    if device:
        reference = _reference(true_mech.clone(), traj)
    zero = np.zeros(mech.n_ind)
    start = (traj.q[0], traj.v[0], traj.a[0]) if device else (mech.home, zero, zero)
    config = resolved_damper(config, mech)
    controller = None
    if controller_mech is not None or torque_compensation is not None:  # (as simulate builds the law then)
        controller = build_law(config.for_joints(mech.independent_joints, mech.actuators), mech, law,
                               model=(controller_mech or mech).clone(), environment=env,
                               torque_compensation=torque_compensation)
    loop = build_loop(config, mech, law=law, controller=controller, backend="python", start=start,
                      true_mech=true_mech)
    return CoupledSetup(config, session if device else None, traj, reference, loop, env)


def _run_coupled(name, controller, config, mech, reference, traj, true_mech, rng, progress) -> LoopResult:
    loop = build_loop(config, mech, controller=controller, rng=rng, start=(traj.q[0], traj.v[0], traj.a[0]),
                      true_mech=true_mech)
    n, n_ind, n_task = len(traj.time), controller.mech.n_ind, controller.mech.task.n
    f_user, f_sensor, f_des = (np.full((n, n_task), np.nan) for _ in range(3))
    tau_out, q_out = np.full((n, n_ind), np.nan), np.full((n, n_ind), np.nan)
    saturated = np.zeros(n, dtype=bool)
    ref_p, ref_r, ref_v = reference
    if isinstance(loop, CompiledLoop):  # (else a law or option only the Python loop covers)
        out = loop.run(ref_p, ref_r, ref_v, progress=progress)
        diverged = None if out["diverged"] is None else float(traj.time[out["diverged"]])
        return LoopResult(name, out["f_des"], out["f_user"], out["f_sensor"], out["tau"], out["q"], out["saturated"],
                          diverged_at=diverged, passivity=out.get("passivity"))
    record = _PassivityRecord(n, controller.passivity, truth=True)
    loop.measure_port_work = controller.passivity is not None
    true_energy = np.zeros(n_task)  # the energy the hand put into the device up to t_k, per row [J]
    diverged = None
    for k in range(n):
        kn = min(k + 1, n - 1)
        target = HandReference(ref_p[k], ref_p[kn], ref_r[k], ref_v[k], ref_v[kn])
        try:
            tau_out[k], f_user[k], f_des[k], q_out[k] = loop.step(target, controller.environment)
        except (LoopClosureError, np.linalg.LinAlgError):
            diverged = float(traj.time[k])
            f_user[k:], f_des[k:], tau_out[k:], q_out[k:] = np.nan, np.nan, np.nan, np.nan
            break
        f_sensor[k], saturated[k] = loop.reading, loop.saturated
        record.add(k, controller.passivity, true_energy)
        if loop.port_work is not None:
            true_energy = true_energy + loop.port_work
        if progress is not None and k % 500 == 499:
            progress(500)
    return LoopResult(name, f_des, f_user, f_sensor, tau_out, q_out, saturated, diverged_at=diverged,
                      passivity=record.arrays())


class _PassivityRecord:
    """The passivity layer's record, sample by sample (nothing without a layer): see
    :attr:`LoopResult.passivity`."""

    def __init__(self, n: int, layer, truth: bool = False):
        self.arrays_ = None
        if layer is not None:
            m, n_task = len(layer.energy), len(layer.added)
            self.arrays_ = {"energy": np.full((n, m), np.nan), "expected": np.full((n, m), np.nan),
                            "bound": np.full(n, np.nan), "shortfall": np.full(n, np.nan), "margin": np.full(n, np.nan),
                            "added": np.full((n, n_task), np.nan)}
            if truth:
                self.arrays_["true_energy"] = np.full((n, m), np.nan)
            self.axes = tuple(layer.task.wrench_axes)

    def add(self, k: int, layer, true_energy=None) -> None:
        if self.arrays_ is None:
            return
        a = self.arrays_
        a["energy"][k], a["expected"][k], a["added"][k] = layer.energy, layer.expected, layer.added
        a["bound"][k], a["shortfall"][k], a["margin"][k] = layer.bound, layer.shortfall, layer.margin
        if true_energy is not None and "true_energy" in a:
            a["true_energy"][k] = layer.columns(true_energy)

    def arrays(self) -> dict | None:
        if self.arrays_ is None:
            return None
        return {**self.arrays_, "axes": self.axes}


def _handle_position(mech: Mechanism, traj: JointTrajectory, loop: LoopResult) -> np.ndarray:
    """The handle's motion in a coupled run: the tool point's translation coordinates [m]
    (N, n_t), forward kinematics of the run's joint log (NaN from a divergence on, or all of it
    when the loops cannot close along the log)."""
    finite = np.all(np.isfinite(loop.q), axis=1)
    out = np.full((len(loop.q), len(mech.task.translation)), np.nan)
    if finite.any():
        guess = None if traj.configuration is None else traj.configuration[finite]
        log = JointTrajectory(traj.time[finite], loop.q[finite], np.zeros_like(loop.q[finite]),
                              np.zeros_like(loop.q[finite]), guess)
        try:
            out[finite] = _reference(mech, log)[0]
        except LoopClosureError:
            pass  # (a run that left the workspace: no motion to read)
    return out


def _reference(mech: Mechanism, traj: JointTrajectory):
    """The hand's reference in coupled mode: the tool point's translation coordinates [m] (N, n_t)
    (x, y for the paper's device), orientation (N, 3, 3) and task velocity (N, n_task) of the
    recorded motion."""
    st = mech.chain.states(traj.q, traj.v, traj.configuration)
    task = mech.task
    world = st.position_tool_in_world
    position = world[:, :2] if task.is_paper else world @ task.translation_axes.T
    return position, st.rotation_tool_to_world, np.einsum("kij,kj->ki", st.jacobian, traj.v)
