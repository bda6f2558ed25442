"""The simulated device: coupled mode's true device, hand and environment in a process of their
own, advancing in real time, reached over shared memory.

The device process builds the coupled loop of the config as :func:`haptic_pin.simulate` does
(:func:`~haptic_pin.simulation.runner.coupled_setup`: the same session, models, warm starts and
sensor noise) and serves its device half (``haptic_pin._kernel.DeviceStep``: the drives with their
saturation and true gains, the delay line, friction, the hand, the environment, the sensor, the
encoders' quantisation) through ``haptic_pin._kernel.serve``: period k begins at t_k = t0 + k T on
the monotonic clock; the device takes the newest command written by t_k + T/2 (a later command
misses the period: the device holds the last one and counts it late), steps the physics over
[t_k, t_(k+1)] with it and publishes the sample of t_(k+1) at once (a simulation knows its next
state early; the loop reads it at t_(k+1)). Each period's truth (the wrench on the hand, the torque
applied, the true state) goes into the shared record, which survives the process.

Within the command window the device applies the command from t_k, as coupled mode's zero-order
hold does (it models a law whose computation takes no time): with no missed deadline, the run
is ``haptic simulate --mode coupled``'s, period for period.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import pickle
import signal
import subprocess
import sys
import uuid
import warnings

import numpy as np

from .._kernel_chain import _kernel
from ..exceptions import DeviceError, HapticWarning
from ..simulation.device import Drives, JointEstimator
from ..simulation.kernel_loop import CompiledLoop
from ..simulation.runner import coupled_setup
from ..simulation.sessions import make_session
from .base import Device, DeviceInfo, DeviceTruth

__all__ = ["COMMAND_WINDOW", "SIMULATED_MAX_RATE", "SimulatedDevice"]

SIMULATED_MAX_RATE = 10_000.0
"""The highest rate the simulated device declares [Hz] (whether its physics keeps up at a rate on
a machine is what the run's deadline statistics tell)."""
COMMAND_WINDOW = 0.5
"""The fraction of a period within which the simulated device takes the period's command."""
_STARTING, _READY, _RUNNING, _FAILED, _EXITED = 0, 1, 2, 3, 4  # (src/rt.cpp ServerState)
_STATES = {0: "starting", 1: "ready", 2: "running", 3: "failed", 4: "exited"}
# The device process: the parent's import path first (so that it imports the same haptic_pin and
# unpickles the config and mechanism), then the arguments of _serve.
_BOOT = ("import pickle, sys; sys.path[:] = pickle.load(sys.stdin.buffer); "
         "from haptic_pin.device.simulated import _serve; _serve(*pickle.load(sys.stdin.buffer))")


class SimulatedDevice(Device):
    """The config's simulated device (coupled mode) served by a process of its own.

    Args:
        config: the run's config (its rate, session, device, instruments, hand, seed).
        mech: the mechanism (the device is it with ``device.mass_scale``).
        law: the law whose noise stream the sensor reads ("open" or "closed": ``simulate`` gives
            each law its own).
        cpu: the CPU of the device process (None: any); priority: its SCHED_FIFO priority (0:
            none); lock_memory: mlockall in the device process.
        start_timeout: how long the process may take to build the device [s].
    """

    def __init__(self, config, mech, law: str, cpu: int | None = None, priority: int = 70,
                 lock_memory: bool = True, start_timeout: float = 300.0):
        self._config = config = config.replace({"mode": "coupled", "control": law})
        self._mech, self._law = mech, law
        self._cpu, self._priority, self._lock, self._start_timeout = cpu, priority, lock_memory, start_timeout
        checked = config.for_joints(mech.independent_joints).for_task(mech.task)
        drives = Drives(mech.actuators, checked.device)
        exact = JointEstimator(checked.encoder, drives.ratio, 1.0 / checked.rate).exact
        measures = {"wrench"} | ({"velocity", "acceleration"} if exact else set())
        self.info = DeviceInfo("simulated", mech.model.name, tuple(mech.independent_joints), tuple(mech.task.axes),
                               SIMULATED_MAX_RATE, COMMAND_WINDOW, tuple(drives.peak_demand.tolist()),
                               frozenset(measures))
        session = make_session(config, mech.task)
        if abs(session.rate - config.rate) > 1e-9 * config.rate:
            session = session.resampled(config.rate)
        self.periods = len(session.time)
        self._port = self.process = None

    @property
    def pid(self) -> int | None:
        """The device process's id (None before :meth:`open`)."""
        return None if self.process is None else self.process.pid

    def open(self, rate: float, periods: int) -> None:
        """Start the device process for ``periods`` periods (at most :attr:`periods`) and wait
        until it has built the device.

        Raises:
            DeviceError: a rate other than the config's, or the process failed to build it.
        """

        if abs(rate - self._config.rate) > 1e-9 * rate:
            raise DeviceError(f"the simulated device runs at its config's rate ({self._config.rate:g} Hz), not "
                              f"{rate:g} Hz", "simulated")
        periods = min(int(periods), self.periods)
        n, m = len(self.info.joints), len(self.info.task_axes)
        _remove_stale_ports()
        name = f"/{_PORT_PREFIX}{os.getpid()}-{uuid.uuid4().hex[:12]}"
        self._port = _kernel.ShmPort.create(name, periods, 2 * n + 3 * m + 1)
        self._port.set_info(*self.info.kernel_fields())
        args = (name, self._config, self._mech, self._law, periods, self._cpu, self._priority, self._lock)
        self.process = subprocess.Popen([sys.executable, "-c", _BOOT], stdin=subprocess.PIPE, close_fds=True)
        with self.process.stdin as stdin:
            stdin.write(pickle.dumps(list(sys.path)))
            stdin.write(pickle.dumps(args))
        waited, state = 0.0, _STARTING
        while state == _STARTING and waited < self._start_timeout and self.process.poll() is None:
            state = self._port.wait_state(_STARTING, 0.25)
            waited += 0.25
        self._port.unlink()  # (both processes hold the mapping: nothing to leak from here on)
        if state == _FAILED:
            self.close()
            raise DeviceError(self._port.error or "the simulated device failed to start", "simulated")
        if state != _READY:
            self.close()
            why = (f"its process ended (exit code {self.process.returncode})" if self.process.poll() is not None
                   else f"it was not ready after {self._start_timeout:g} s")
            raise DeviceError(f"the simulated device did not start: {why}", "simulated")
        for what, code in zip(("SCHED_FIFO", "CPU affinity", "locked memory"), self._port.server_setup()):
            if code > 0:
                warnings.warn(f"the simulated device's process runs without {what} ({os.strerror(code)})",
                              HapticWarning, stacklevel=2)

    def compiled(self):

        if self._port is None:
            raise DeviceError("open the simulated device first", "simulated")
        return _kernel.ShmClient(self._port)

    def truth(self) -> DeviceTruth | None:
        if self._port is None:
            return None
        rows = np.empty((self._port.record_rows, self._port.record_width))
        self._port.read_record(rows)
        return DeviceTruth.from_rows(rows, len(self.info.joints), len(self.info.task_axes))

    def facts(self) -> dict:
        if self._port is None:
            return {}
        port = self._port
        fifo, affinity, memory = port.server_setup()
        mean, largest, overruns = port.step_costs()
        return {
            "process": {"pid": self.pid, "exit_code": None if self.process is None else self.process.poll()},
            "state": _STATES.get(port.state, str(port.state)),
            "error": port.error or None,
            "steps": port.steps,
            "late_commands": port.late_commands,
            "step_us": {"mean": 1e-3 * mean, "max": 1e-3 * largest},
            "overruns": overruns,
            "enabled_at_period": None if port.enabled_at < 0 else port.enabled_at,
            "disabled_at_period": None if port.disabled_at < 0 else port.disabled_at,
            "enabled": port.enabled,
            "realtime_errno": {"fifo": fifo, "affinity": affinity, "memory": memory},
        }

    def close(self) -> None:
        """Stop the device process (asked first, killed after 5 s); the record stays readable."""
        if self._port is not None:
            self._port.request_shutdown()
        if self.process is not None:
            try:
                self.process.wait(5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5.0)


_PORT_PREFIX = "haptic-pin-"
"""Shared-memory ports are /dev/shm/haptic-pin-<pid of the run>-<random>."""


def _remove_stale_ports() -> None:
    """Remove the ports of runs whose process is gone (killed before its device was ready:
    a port is unlinked as soon as the device is, so only such a run leaves one)."""
    try:
        names = os.listdir("/dev/shm")
    except OSError:
        return
    for name in names:
        pid = name[len(_PORT_PREFIX):].split("-", 1)[0] if name.startswith(_PORT_PREFIX) else ""
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            with contextlib.suppress(OSError):
                os.unlink(os.path.join("/dev/shm", name))
        except OSError:  # (another user's process: alive)
            pass


def _die_with_parent() -> None:
    """The device process ends when the process that runs the law does (Linux prctl)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


def _serve(name, config, mech, law, periods, cpu, priority, lock) -> None:
    """The device process: build the device, then serve it until the run ends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (Ctrl-C is the law's to handle: it stops the run)
    warnings.simplefilter("ignore", HapticWarning)  # (the law's process issues them, as one line each)
    _die_with_parent()

    port = _kernel.ShmPort.attach(name)
    port.set_server_pid(os.getpid())
    try:
        setup = coupled_setup(config, mech, law)
        compiled = CompiledLoop(setup.loop, setup.environment)
        p, r, v = (np.ascontiguousarray(x[:periods], dtype=np.float64) for x in setup.reference)
        sensor = setup.loop.sensor
        noisy = bool(np.any(sensor.noise))
        noise = sensor.white(len(p)) if noisy else np.zeros((len(p), len(sensor.noise)))
        model = _kernel.DeviceStep(compiled._kernel, p, r, v, noise, noisy)
    except Exception as exc:  # (reported to the law's process through the port)
        port.set_state(_FAILED, f"the simulated device could not be built: {' '.join(str(exc).split())}")
        return
    _kernel.serve(port, model, -1 if cpu is None else int(cpu), int(priority), bool(lock))
