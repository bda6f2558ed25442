"""``haptic run`` against the simulated device in its own process: equal to ``haptic simulate
--mode coupled`` when no deadline was missed, and the faults of a device and an operator (the
device process killed at t = 1 s, blocked for 50 ms; SIGINT and SIGTERM to ``haptic run``), each
ending with zero torque written within one period of its detection, the device disabled, a
complete result folder with the reason and the documented exit code.

These tests start processes and run in real time (seconds each): marked slow."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import write_identified_model

from haptic_pin import Mechanism
from haptic_pin.cli.main import main
from haptic_pin.device import SimulatedDevice
from haptic_pin.realtime import RealtimeConfig, default_cpus, run_realtime, write_realtime_results
from haptic_pin.simulation import SimulationConfig, simulate

pytestmark = pytest.mark.slow

FORCE_ATOL = 1e-9  # [N, N m] (the bound; the runs below are equal to the bit)
LAW_CPU, DEVICE_CPU = default_cpus()


def _config(duration, rate=1000.0):
    return SimulationConfig().replace({"mode": "coupled", "control": "closed", "rate": rate,
                                       "session": {"duration": duration}})


def _device(config, mech):
    return SimulatedDevice(config, mech, "closed", cpu=DEVICE_CPU, priority=70, lock_memory=False)


def _options(**kw):
    """SCHED_FIFO where allowed; a device timeout of 25 ms (under 50 ms: the block must trip it),
    above the stalls of a loaded 2-core machine (the default, 10 ms, is for a machine of one's own)."""
    return RealtimeConfig(**{"cpu": LAW_CPU, "lock_memory": False, "device_timeout": 0.025, **kw})


# the fault tests' watchdog for missed deadlines out of the way: a run of 10 late periods in a row
# (this VM's vCPUs stall for milliseconds, seen at 0.85 s of a clean checkout's serial run) would
# stop the run before the fault it injects
NO_MISS_STOP = {"max_misses": 10**6}


def _first_miss(result) -> int:
    """The first period whose command missed its deadline (late or skipped), or the run's length.
    Up to it the device took every command in its window, as simulate's loop does (the device
    counts a period late only when the loop wrote its command after the window)."""
    missed = np.flatnonzero((result.status == 2) | (result.status == 3))
    return int(missed[0]) if len(missed) else len(result.status)


def _equal_to_simulate(result, config, upto):
    ref = simulate(config, Mechanism.default()).loops["closed_loop"]
    for key in ("f_user", "f_des", "f_sensor", "tau", "q"):
        np.testing.assert_allclose(getattr(result.loop, key)[:upto], getattr(ref, key)[:upto], rtol=0,
                                   atol=FORCE_ATOL, err_msg=key)
    np.testing.assert_array_equal(result.loop.saturated[:upto], ref.saturated[:upto])


def _report(result) -> str:
    return (f"{result.statistics['misses']} missed deadlines, {result.device_facts['late_commands']} periods late "
            f"at the device, the first miss at period {_first_miss(result)} of {len(result.status)}; load "
            f"{os.getloadavg()[0]:.1f}")


_PATIENT = {"device_timeout": 1.0, "max_misses": 10**9}
"""The equality runs go to their end whatever the machine's stalls (the comparison stops at the
first missed deadline)."""


def test_a_short_run_is_simulate_coupled_up_to_its_first_missed_deadline():
    config = _config(0.5, rate=200.0)
    result = run_realtime(config, Mechanism.default(), _device(config, Mechanism.default()),
                          options=_options(**_PATIENT))
    assert result.completed, result.stop
    print(_report(result))
    if result.statistics["misses"] == 0:
        assert result.device_facts["late_commands"] == 0
    _equal_to_simulate(result, config, _first_miss(result))


def test_a_run_of_a_law_with_every_element_is_simulate_coupled():
    """The passivity layer (per axis on x, y, no bias margin: it damps 29 % of the samples), inertia
    "observer" and the sensor-bias observer in the real-time law: equal to simulate up to the
    first missed deadline."""
    config = _config(0.5, rate=200.0).replace({"controller": {"inertia": "observer", "bias_cutoff": 0.5},
                                               "passivity": {"mode": "axis", "axes": ["x", "y"], "bias_margin": False}})
    result = run_realtime(config, Mechanism.default(), _device(config, Mechanism.default()),
                          options=_options(**_PATIENT))
    assert result.completed, result.stop
    print(_report(result))
    _equal_to_simulate(result, config, _first_miss(result))
    assert simulate(config, Mechanism.default()).loops["closed_loop"].passivity_metrics()["active_fraction"] > 0.2


def test_five_seconds_at_1khz_without_missed_deadline_are_simulate_coupled():
    """The issue's check: 5 s at 1 kHz equal to simulate (1e-9 N) when no deadline was missed;
    each run's misses reported, up to three runs for one without; a run with misses is compared
    up to its first (the device took every command before it in its window)."""
    config = _config(5.0)
    for attempt in range(3):
        result = run_realtime(config, Mechanism.default(), _device(config, Mechanism.default()),
                              options=_options(**_PATIENT))
        assert result.completed, result.stop
        print(f"run {attempt + 1}: {_report(result)}")
        upto = _first_miss(result)
        _equal_to_simulate(result, config, upto)
        if upto == len(result.status):
            assert result.device_facts["late_commands"] == 0
            return
    pytest.skip("every run missed a deadline: compared up to the first miss only")


def test_haptic_run_with_a_model_is_haptic_simulate_coupled_with_it(tmp_path):
    """``haptic run --model M`` (the law on an identified model and its drive compensation, the
    simulated device the configured one) against ``haptic simulate --mode coupled --model M`` of
    the same config and seed, through the CLI: equal (1e-9 N) up to the first missed deadline,
    whole runs when none was missed (up to two runs for one without, else a skip saying so)."""
    model = write_identified_model(tmp_path / "model", Mechanism.default(), mass_scale=1.1, gain=0.97)
    config = tmp_path / "config.toml"
    config.write_text('mode = "coupled"\ncontrol = "closed"\nrate = 200.0\nseed = 7\n[session]\nduration = 1.0\n'
                      f'[realtime]\ncpu = {LAW_CPU}\nlock_memory = false\ndevice_timeout = 1.0\n'
                      'max_misses = 1000000000\n')
    common = ["--config", str(config), "--model", str(model), "--no-plots"]
    result = CliRunner().invoke(main, ["simulate", *common, "--out", str(tmp_path / "sim")])
    assert result.exit_code == 0, result.output
    ref = np.load(tmp_path / "sim/timeseries.npz")
    for attempt in range(2):
        out = tmp_path / f"run{attempt}"
        result = CliRunner().invoke(main, ["run", *common, "--out", str(out)])
        assert result.exit_code == 0, result.output
        assert "the identified Coulomb friction is not compensated" in result.output  # (the note, as simulate's)
        run = np.load(out / "timeseries.npz")
        missed = np.flatnonzero((run["status"] == 2) | (run["status"] == 3))
        upto = int(missed[0]) if len(missed) else len(run["status"])
        summary = json.loads((out / "summary.json").read_text())
        print(f"run {attempt + 1}: first missed deadline at period {upto} of {len(run['status'])}, "
              f"{summary['device_facts']['late_commands']} late at the device; load {os.getloadavg()[0]:.1f}")
        assert upto > 0
        for key in ("f_user", "f_des", "f_sensor", "tau", "q"):
            np.testing.assert_allclose(run[f"closed_loop_{key}"][:upto], ref[f"closed_loop_{key}"][:upto], rtol=0,
                                       atol=FORCE_ATOL, err_msg=key)
        np.testing.assert_array_equal(run["closed_loop_saturated"][:upto], ref["closed_loop_saturated"][:upto])
        if upto == len(run["status"]):
            assert summary["device_facts"]["late_commands"] == 0
            return
    pytest.skip("every run missed a deadline: compared up to the first miss only")


def _at_period(result_holder, period, action):
    """A progress callback that calls ``action`` once the loop has done ``period`` periods."""
    state = {"done": 0, "fired": False}

    def progress(n):
        state["done"] += n
        if not state["fired"] and state["done"] >= period:
            state["fired"] = True
            action()

    return progress


def _check_stop(result, name, tmp_path):
    stop = result.stop
    assert stop["name"] == name, stop
    assert result.exit_code == 4 and stop["reason"].startswith("stopped: ")
    assert 0 <= stop["zero_after_detection"] <= 1.0 / result.rate
    assert stop["disabled_at"] >= stop["zero_torque_at"]
    assert result.device_facts["enabled"] is False  # the law disabled the device
    written = {p.name for p in write_realtime_results(result, tmp_path / "out")}
    assert written == {"summary.json", "timeseries.npz", "timeseries_closed_loop.csv", "fig_deadlines.png",
                       "fig10_closed_loop_errors.png"}
    summary = json.loads((tmp_path / "out/summary.json").read_text())
    assert summary["stopped"] == stop["reason"] and summary["status"] == "stopped"
    return stop


def test_the_device_process_killed_at_1s_stops_the_run(tmp_path):
    config = _config(3.0)
    mech = Mechanism.default()
    device = _device(config, mech)
    result = run_realtime(config, mech, device, options=_options(**NO_MISS_STOP),
                          progress=_at_period(None, 1000, lambda: os.kill(device.pid, signal.SIGKILL)))
    stop = _check_stop(result, "device_timeout", tmp_path)
    assert "its process died" in stop["reason"]
    assert 1000 <= stop["period"] <= 1300, stop  # (the kill lands within the progress poll of 50 ms)
    rows = np.isfinite(result.loop.f_user[:, 0]).sum()
    assert stop["period"] - 2 <= rows <= stop["period"]  # the truth up to the kill survives the process


def test_the_device_blocked_for_50ms_stops_the_run(tmp_path):
    config = _config(3.0)
    mech = Mechanism.default()
    device = _device(config, mech)

    def block():
        os.kill(device.pid, signal.SIGSTOP)
        threading.Timer(0.05, os.kill, (device.pid, signal.SIGCONT)).start()

    result = run_realtime(config, mech, device, options=_options(**NO_MISS_STOP),
                          progress=_at_period(None, 1000, block))
    stop = _check_stop(result, "device_timeout", tmp_path)
    assert "its process died" not in stop["reason"] and 1000 <= stop["period"] <= 1300, stop
    # the device, running again, saw the disable
    assert result.device_facts["disabled_at_period"] is not None


@pytest.mark.parametrize("signo, name, code", [(signal.SIGINT, "SIGINT", 130), (signal.SIGTERM, "SIGTERM", 143)])
def test_a_signal_to_haptic_run_stops_it(tmp_path, signo, name, code):
    out = tmp_path / "out"
    config = tmp_path / "config.toml"
    config.write_text('mode = "coupled"\ncontrol = "closed"\n'
                      f'[realtime]\nmax_misses = {NO_MISS_STOP["max_misses"]}\n')
    proc = subprocess.Popen(
        [sys.executable, "-m", "haptic_pin.cli.main", "run", "--config", str(config), "--duration", "20", "--out",
         str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    # the device's shared memory is unlinked once it is ready, just before the loop starts
    deadline, seen = time.monotonic() + 240, False
    while time.monotonic() < deadline and proc.poll() is None:
        ports = [p for p in os.listdir("/dev/shm") if p.startswith(f"haptic-pin-{proc.pid}-")]
        if ports:
            seen = True
        elif seen:
            break
        time.sleep(0.02)
    assert seen and proc.poll() is None, proc.communicate()
    time.sleep(1.0)
    proc.send_signal(signo)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, (stdout, stderr)
    assert stderr.strip().splitlines()[-1].startswith(f"Error: stopped: {name}"), stderr
    assert "deadline misses" in stdout
    summary = json.loads((out / "summary.json").read_text())
    stop = summary["stop"]
    assert summary["exit_code"] == code and stop["name"] == name.lower()
    assert 0 <= stop["zero_after_detection"] <= 1e-3 and stop["disabled_at"] >= stop["zero_torque_at"]
    assert summary["device_facts"]["enabled"] is False
    assert 50 <= stop["period"] < 19000 and summary["periods_run"] == stop["period"] + 1  # (stopped mid-run)
    assert {p.name for p in out.iterdir()} >= {"summary.json", "timeseries.npz", "timeseries_closed_loop.csv",
                                               "fig_deadlines.png"}
