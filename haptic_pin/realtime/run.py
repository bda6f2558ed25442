"""``haptic run``: the config's law in a real-time loop against a device (:func:`run_realtime`).

The law runs in compiled code on a thread of its own (``haptic_pin._kernel.RealtimeLoop``,
src/rt.cpp): absolute-deadline waits on the monotonic clock (``clock_nanosleep`` with
``TIMER_ABSTIME``: no drift), SCHED_FIFO at :attr:`RealtimeConfig.priority` and one CPU where the
system allows them (a :class:`~haptic_pin.exceptions.HapticWarning` says so where it does not),
memory locked (``mlockall``), nothing allocated between the first period and the last (the
records are arrays allocated here). Python builds the law and the device, starts the thread,
supervises it (progress) and records.

The law is the compiled loop's law half (``haptic_pin._kernel.LawTick``: the encoders' filters,
the PI(D) or open-loop law with the controller's model, the torque demand), built as
``haptic simulate`` builds it (:func:`~haptic_pin.simulation.runner.coupled_setup`), with its
passivity layer, inertia "observer" and sensor-bias observer when configured, and on an identified
model with its drive compensation when given (``controller_mech``, ``torque_compensation``, as
``simulate`` takes them: ``haptic run --model``). Laws the compiled
loop does not cover (:func:`~haptic_pin.simulation.kernel_loop.unsupported`: a law, observer or
layer of another class) are refused.

The watchdog (src/rt.cpp) ends a run early, writing zero torque at once and then disabling the
device, on: SIGINT or SIGTERM; a device that gives no sample of period k within
:attr:`RealtimeConfig.device_timeout` of t_k (stopped, killed, or its own failure); a non-finite
reading; a non-finite command; a command beyond the drives' torque limit for more than
:attr:`RealtimeConfig.max_saturated` [s] in a row; more than :attr:`RealtimeConfig.max_misses`
deadlines missed in a row; a law that fails (its model cannot close at the angles read). A
complete run also ends with zero torque and the device disabled.
"""

from __future__ import annotations

import dataclasses
import errno as _errno
import math
import os
import time as _time
import warnings

import numpy as np

from ..config import RealtimeConfig
from ..control import LAWS
from ..exceptions import ConfigError, HapticWarning
from ..simulation.checks import warn_run
from ..simulation.kernel_loop import CompiledLoop, unsupported
from ..simulation.runner import coupled_setup
from .result import RealtimeResult, stop_of
from .stats import TIMES

__all__ = ["MAX_RATE", "PreparedRun", "check_run", "default_cpus", "law_of", "prepare_law",
           "run_realtime"]

MAX_RATE = 10_000.0
"""The highest rate ``haptic run`` runs a law at [Hz]."""


def default_cpus() -> tuple[int, int]:
    """(the loop's CPU, the simulated device's): the last two this process may run on (one
    for both on a single CPU)."""
    allowed = sorted(os.sched_getaffinity(0))
    return allowed[-1], allowed[-2] if len(allowed) > 1 else allowed[-1]


def law_of(config, law: str | None) -> str:
    """The one law a run runs: ``law``, else the config's (which must not be "both")."""
    law = law or config.control
    if law == "both":
        raise ConfigError("haptic run runs one law: set control = \"open\" or \"closed\" (or --control)", "control")
    if law not in LAWS:
        raise ConfigError(f"control must be one of {', '.join(LAWS)}, got {law!r}", "control")
    return law


def prepare_law(config, mech, law: str, controller_mech=None, torque_compensation=None):
    """The compiled law of a run, built as ``haptic simulate`` builds it: (the LawTick, the
    compiled loop it was copied from, the checked config, the measurements it reads of the
    device). ``controller_mech``, ``torque_compensation``: the law's own model and drive
    compensation, as :func:`~haptic_pin.simulation.runner.simulate` takes them.

    Raises:
        ConfigError: a law or option the compiled loop does not cover.
    """
    from .._kernel_chain import _kernel

    setup = coupled_setup(config, mech, law, device=False, controller_mech=controller_mech,
                          torque_compensation=torque_compensation)
    reason = unsupported(setup.loop, setup.environment)
    if reason is not None:
        raise ConfigError(
            f"haptic run cannot run this law: the compiled loop does not cover {reason} (it runs in "
            "haptic simulate's Python loop only)", "controller")
    compiled = CompiledLoop(setup.loop, setup.environment)
    needs = {"wrench"} if law == "closed" else set()
    if setup.loop.estimator.exact:  # (exact encoders: the law takes v and a from the device)
        needs |= {"velocity", "acceleration"}
    return _kernel.LawTick(compiled._kernel), compiled, setup.config, needs


def periods_of(config, device) -> int:
    """How many periods a run has: those of the config's duration (as a session of that length:
    floor(duration x rate) + 1), at most the device's."""
    duration = config.duration
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"the duration must be > 0 s, got {duration}", "session.duration")
    periods = device.periods
    if duration is not None:
        own = int(math.floor(duration * config.rate + 1e-9)) + 1
        periods = own if periods is None else min(own, periods)
    if periods is None:
        raise ConfigError("give the run a duration (session.duration, --duration)", "session.duration")
    return periods


@dataclasses.dataclass(frozen=True)
class PreparedRun:
    """A run checked and its law built (:func:`check_run`), not started."""

    law: str
    tick: object
    """The compiled law (``haptic_pin._kernel.LawTick``)."""
    compiled: object
    """The compiled loop it was copied from (kept alive with it)."""
    config: object
    """The config checked against the mechanism."""
    periods: int


def check_run(config, mech, device, law: str | None = None, controller_mech=None,
              torque_compensation=None) -> PreparedRun:
    """Every check of a run, before anything starts, and its law built (on ``controller_mech``
    with ``torque_compensation`` when given: :func:`prepare_law`).

    Raises:
        ConfigError: "both" laws, a rate above :data:`MAX_RATE`, a duration <= 0, a law the
            compiled loop does not cover, what :func:`~haptic_pin.simulation.runner.simulate`
            refuses in coupled mode (``device.zero_order_hold = false``).

    Warns:
        HapticWarning: what makes ``simulate`` warn (a negative gain, a rate below twice a
            filter's cut-off: :func:`~haptic_pin.simulation.checks.run_warnings`).
        DeviceError: a device of another mechanism, a rate above what it declares, a
            measurement the law needs that it does not report.
    """
    law = law_of(config, law)
    if not (0 < config.rate <= MAX_RATE):
        raise ConfigError(f"haptic run runs at rates up to {MAX_RATE:g} Hz, got {config.rate:g} Hz", "rate")
    periods = periods_of(config, device)
    device.check(mech, config.rate, set())  # (its mechanism and rate first: a config for another fails on them)
    tick, compiled, checked, needs = prepare_law(config, mech, law, controller_mech, torque_compensation)
    device.check(mech, config.rate, needs)
    warn_run(checked)  # (once the run is valid: simulate's warnings of a negative gain, a filter above the rate)
    return PreparedRun(law, tick, compiled, checked, periods)


def run_realtime(config, mech, device, law: str | None = None, options: RealtimeConfig | None = None,
                 progress=None, prepared: PreparedRun | None = None, controller_mech=None,
                 torque_compensation=None) -> RealtimeResult:
    """Run the config's law against ``device`` for the config's duration, in real time.

    Args:
        config: the :class:`~haptic_pin.simulation.SimulationConfig` (its rate, law, duration).
        mech: the mechanism the law models (the device must declare it).
        device: a :class:`~haptic_pin.device.Device`, not yet opened.
        law: "open" or "closed" (default: the config's ``control``).
        options: the loop and watchdog settings when they are not the config's ``[realtime]``
            (:class:`~haptic_pin.config.RealtimeConfig`); the result's config holds those used.
        progress: optional callable(periods done since the last call), every ~50 ms.
        prepared: :func:`check_run`'s of these arguments, when the caller checked them first.
        controller_mech: the law's model when it is not ``mech`` (an identified one, as
            :func:`~haptic_pin.simulation.runner.simulate` takes it); the device is not changed.
        torque_compensation: the identified drives the law's torques go through
            (:class:`~haptic_pin.identification.model.DriveCompensation`), as for ``simulate``.

    Returns:
        :class:`~haptic_pin.realtime.RealtimeResult` (complete or stopped: see its ``stop``).

    Raises:
        ConfigError, DeviceError: as :func:`check_run`, before anything starts; DeviceError: the
            device failed to open.
    """
    from .._kernel_chain import _kernel

    started = _time.perf_counter()
    if options is not None:
        config = dataclasses.replace(config, realtime=options)
    options = config.realtime
    prepared = prepared or check_run(config, mech, device, law, controller_mech, torque_compensation)
    prepared = dataclasses.replace(prepared, config=dataclasses.replace(prepared.config, realtime=options))
    law, tick, checked, periods = prepared.law, prepared.tick, prepared.config, prepared.periods
    n, m = len(mech.independent_joints), mech.task.n
    times = np.full((periods, len(TIMES)), -1, dtype=np.int64)
    status = np.zeros(periods, dtype=np.int32)
    flags = np.zeros(periods, dtype=np.uint32)
    samples = np.full((periods, 3 * n + m), np.nan)
    tau = np.full((periods, n), np.nan)
    cpu = default_cpus()[0] if options.cpu is None else int(options.cpu)
    info = device.info
    saturated_periods = int(math.floor(options.max_saturated * config.rate + 1e-9))
    load_before = os.getloadavg()
    with device:
        device.open(config.rate, periods)
        prepared = _time.perf_counter()
        loop = _kernel.RealtimeLoop(tick, device.compiled(), 1.0 / config.rate, periods, options.device_timeout,
                                    int(options.max_misses), saturated_periods, cpu, int(options.priority),
                                    bool(options.lock_memory), times, status, flags, samples, tau)
        setup = _setup_warnings(loop.start(options.start_delay), cpu, options)
        reported = 0
        while not loop.wait(0.05):
            if progress is not None:
                done = loop.done
                progress(done - reported)
                reported = done
        out = loop.result()
        if progress is not None:
            progress(max(loop.done - reported, 0))
    truth, facts = device.truth(), device.facts()
    setup.update(policy="SCHED_FIFO" if out["policy"] == 1 else f"policy {out['policy']}",
                 priority=out["priority"], cpus=list(out["cpus"]))
    stop = stop_of(out, options, config.rate, facts)
    wall = {"prepare": prepared - started, "run": _time.perf_counter() - prepared}
    return RealtimeResult.build(checked, law, mech, info, times, status, flags, samples, tau, truth, stop, out,
                                setup, facts, {"before": list(load_before), "after": list(os.getloadavg())}, wall)


def _setup_warnings(errnos, cpu: int, options: RealtimeConfig) -> dict:
    """A warning per real-time request the system refused; the setup as granted."""
    fifo, affinity, memory = errnos
    refused = {
        "SCHED_FIFO": (fifo, f"priority {options.priority}", "its deadlines depend on what else runs"),
        "CPU affinity": (affinity, f"CPU {cpu}", "the scheduler may move it between CPUs"),
        "locked memory": (memory, "mlockall", "a page fault can delay a period"),
    }
    for what, (code, asked, cost) in refused.items():
        if code > 0:
            reason = _errno.errorcode.get(code, str(code))
            warnings.warn(f"the real-time loop runs without {what} ({asked}: {os.strerror(code)}, {reason}): {cost}",
                          HapticWarning, stacklevel=3)
    return {"fifo": fifo == 0, "affinity": affinity == 0, "locked_memory": memory == 0,
            "errno": {"fifo": fifo, "affinity": affinity, "memory": memory}, "cpu": cpu,
            "asked_priority": options.priority}
