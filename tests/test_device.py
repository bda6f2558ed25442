"""The real-time split and the device interface without a device process: the law tick and the
device step (src/loop.cpp) stepped in lockstep against ``haptic simulate``; the real-time loop
(src/rt.cpp) against a replayed log and a plugin device, its watchdog's stops (zero torque, then
disabled), the checks made before anything starts, and the CLI's one-line errors."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import write_identified_model

from haptic_pin import DeviceError, Mechanism
from haptic_pin.cli.main import main
from haptic_pin.device import DeviceInfo, LogDevice, PluginDevice, include_dir
from haptic_pin.exceptions import ConfigError, HapticWarning
from haptic_pin.realtime import RealtimeConfig, run_realtime, write_realtime_results
from haptic_pin.realtime.run import check_run
from haptic_pin.simulation import SimulationConfig, load_config, simulate
from haptic_pin.simulation.kernel_loop import CompiledLoop
from haptic_pin.simulation.runner import coupled_setup

ROOT = Path(__file__).resolve().parent.parent
DELTA, DELTA_SIM = ROOT / "examples/delta/delta.toml", ROOT / "examples/delta/delta_sim.toml"


def _config(overrides=None, base=None, duration=0.5, rate=1000.0):
    base = base or SimulationConfig().replace({"mode": "coupled", "control": "closed"})
    return base.replace({"rate": rate, "session": {"duration": duration}, **(overrides or {})})


def lockstep(config, mech, law, **model):
    """The law tick and the device step, built in two separate loops as the two processes of
    ``haptic run`` build them, stepped one after the other: (truth rows (N, 2n + 3m + 1), the
    samples the law read {q, v, a, wrench, flags}, the commands (N, n)). ``model``: the law's
    ``controller_mech`` and ``torque_compensation`` (the device stays ``mech``)."""
    from haptic_pin._kernel_chain import _kernel

    law_side = coupled_setup(config, mech.clone(), law, device=False, **model)
    tick = _kernel.LawTick(CompiledLoop(law_side.loop, law_side.environment)._kernel)
    device_side = coupled_setup(config, mech.clone(), law)
    compiled = CompiledLoop(device_side.loop, device_side.environment)
    p, r, v = (np.ascontiguousarray(x) for x in device_side.reference)
    sensor = device_side.loop.sensor
    noisy = bool(np.any(sensor.noise))
    noise = sensor.white(len(p)) if noisy else np.zeros((len(p), len(sensor.noise)))
    step = _kernel.DeviceStep(compiled._kernel, p, r, v, noise, noisy)
    N, n, m = step.periods, step.n_ind, step.n_task
    samples = {"q": np.zeros((N, n)), "v": np.zeros((N, n)), "a": np.zeros((N, n)), "wrench": np.zeros((N, m)),
               "flags": np.zeros(N, dtype=np.uint32)}
    rows, commands = np.zeros((N, step.row_width)), np.zeros((N, n))
    q, vel, acc, wrench = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(m)
    flags = step.initial(q, vel, acc, wrench)
    for k in range(N):
        for key, value in (("q", q), ("v", vel), ("a", acc), ("wrench", wrench)):
            samples[key][k] = value
        samples["flags"][k] = flags
        assert tick.tick(q, vel, acc, wrench, flags, commands[k]) == 0
        status, flags = step.step(k, commands[k], rows[k], q, vel, acc, wrench)
        assert status == 0
    return rows, samples, commands


LOCKSTEP = {
    "default closed loop": (_config(), None, "closed"),
    "bone.toml": (_config(base=load_config(ROOT / "docs/bone.toml")), None, "closed"),
    "open loop, delay 2, 2 substeps": (_config({"control": "open", "device": {"delay": 2}, "substeps": 2}), None,
                                       "open"),
    "exact encoders, no sensor noise": (_config({"encoder": {"counts_per_rev": [0.0] * 5},
                                                 "sensor": {"noise": [0.0] * 5}}), None, "closed"),
    "delta, wall": (_config(base=load_config(DELTA_SIM)), DELTA, "closed"),
}


@pytest.mark.parametrize("name", list(LOCKSTEP))
def test_law_tick_and_device_step_in_lockstep_are_simulate_coupled(name):
    """The split is the coupled loop's period: q, tau, F_T, F_des, the readings and the
    saturation of simulate's coupled run, to the bit."""
    config, loops, law = LOCKSTEP[name]
    mech = Mechanism.from_urdf(None, loops=loops) if loops else Mechanism.default()
    rows, _, _ = lockstep(config, mech, law)
    ref = simulate(config.replace({"control": law}), mech.clone()).loops[f"{law}_loop"]
    n, m = mech.n_ind, mech.task.n
    q, tau, f_user, f_des, f_sensor, saturated = np.split(rows, np.cumsum([n, n, m, m, m]), axis=1)
    for mine, theirs in ((q, ref.q), (tau, ref.tau), (f_user, ref.f_user), (f_des, ref.f_des),
                         (f_sensor, ref.f_sensor)):
        np.testing.assert_array_equal(mine, theirs)
    np.testing.assert_array_equal(saturated[:, 0] > 0.5, ref.saturated)


def test_the_law_on_an_identified_model_in_lockstep_is_simulate_coupled_with_it(tmp_path):
    """haptic run --model's split: the law tick on the identified model and its drive compensation
    (no Coulomb term: coupled), the device the configured one, is simulate's coupled run with that
    controller_mech and torque_compensation, to the bit; and the model changes the commands (the
    comparison would see a law that ignored it)."""
    from haptic_pin.identification.model import load_identified_model

    mech, config = Mechanism.default(), _config(duration=0.3)
    # (the true device's inertias, drive gains 0.97: a model other than the CAD one)
    identified = load_identified_model(write_identified_model(tmp_path / "model", mech, mass_scale=1.1, gain=0.97))
    model = {"controller_mech": identified.mechanism(mech),
             "torque_compensation": identified.compensation(coulomb=False)}
    rows, _, commands = lockstep(config, mech, "closed", **model)
    ref = simulate(config, mech.clone(), **model).loops["closed_loop"]
    n, m = mech.n_ind, mech.task.n
    q, tau, f_user, f_des, f_sensor, _ = np.split(rows, np.cumsum([n, n, m, m, m]), axis=1)
    for mine, theirs in ((q, ref.q), (tau, ref.tau), (f_user, ref.f_user), (f_des, ref.f_des),
                         (f_sensor, ref.f_sensor)):
        np.testing.assert_array_equal(mine, theirs)
    cad = simulate(config, mech.clone()).loops["closed_loop"]
    assert np.max(np.abs(ref.tau - cad.tau)) > 1e-3  # [N m]: the model is in the law


# ---------------------------------------------------------------------------- the loop against a log
RATE = 250.0


@pytest.fixture(scope="module")
def recorded():
    """A 0.4 s default closed-loop session at 250 Hz in lockstep: the device's samples and the
    law's commands, and the device's declaration."""
    mech = Mechanism.default()
    config = _config(duration=0.4, rate=RATE)
    _, samples, commands = lockstep(config, mech, "closed")
    info = DeviceInfo("simulated", mech.model.name, mech.independent_joints, mech.task.axes, 1e4, 0.5,
                      (np.inf,) * mech.n_ind, frozenset({"wrench"}))
    return config, mech, samples, commands, info


def _options(**kw):
    """SCHED_FIFO where the system allows it (else a warning: the loop may then fall behind on a
    loaded machine, which the tests allow for), memory not locked (the test process is large)."""
    return RealtimeConfig(**{"lock_memory": False, **kw})


def test_a_log_replayed_through_the_law_in_real_time_repeats_its_commands(recorded):
    """The real-time loop's law (on its own thread, against the clock) is the lockstep's: a log
    of the lockstep's samples makes it write the lockstep's commands, to the bit (up to the first
    skipped period, after which the law has not seen the same samples)."""
    config, mech, samples, commands, info = recorded
    device = LogDevice(samples, info, RATE)
    result = run_realtime(config, mech, device, options=_options())
    assert result.completed, result.stop
    skipped = np.flatnonzero(result.status == 3)
    upto = skipped[0] if len(skipped) else len(commands)
    assert upto > 20, f"the loop fell behind at period {upto}"
    np.testing.assert_array_equal(result.tau_command[:upto], commands[:upto])
    np.testing.assert_array_equal(result.samples["q"][:upto], samples["q"][:upto])
    # the device saw each command of its period, then zero torque and the disable at the end
    written = device.commands()
    np.testing.assert_array_equal(written[:upto], commands[:upto])
    assert device.facts()["disabled_at_period"] == len(commands) - 1
    stats = result.statistics
    assert stats["commanded"] + stats["skipped"] == len(commands)
    assert result.loop is None  # (a log tells no truth)


def test_a_nan_reading_stops_the_run_with_zero_torque_then_disabled(recorded, tmp_path):
    config, mech, samples, _, info = recorded
    samples = {k: v.copy() for k, v in samples.items()}
    samples["wrench"][60, 2] = np.nan
    device = LogDevice(samples, info, RATE)
    result = run_realtime(config, mech, device, options=_options())
    stop = result.stop
    assert stop["name"] == "bad_reading" and stop["period"] == 60, stop
    assert "non-finite reading" in stop["reason"] and result.exit_code == 4
    assert 0 <= stop["zero_after_detection"] <= 1.0 / RATE
    assert stop["disabled_at"] >= stop["zero_torque_at"]
    np.testing.assert_array_equal(device.commands()[60], 0.0)  # zero torque written for that period
    assert device.facts()["disabled_at_period"] == 60
    assert result.status[60] == 4 and np.all(result.status[61:] == 0)
    written = write_realtime_results(result, tmp_path / "out", plots=False)
    assert {p.name for p in written} == {"summary.json", "timeseries.npz", "timeseries_closed.csv"}
    summary = json.loads((tmp_path / "out/summary.json").read_text())
    assert summary["status"] == "stopped" and summary["stopped"] == stop["reason"] and summary["exit_code"] == 4


def test_device_declarations_are_checked_before_anything_starts(recorded):
    config, mech, samples, _, info = recorded
    delta = Mechanism.from_urdf(None, loops=DELTA)
    with pytest.raises(DeviceError, match="delta_haptic"):
        info.check(delta, RATE, set())
    with pytest.raises(DeviceError, match="above what the simulated device declares"):
        info.check(mech, 2e4, set())
    with pytest.raises(DeviceError, match="velocity"):
        info.check(mech, RATE, {"velocity", "wrench"})
    log = LogDevice(samples, info, RATE)
    with pytest.raises(DeviceError, match="above what the log device declares"):
        run_realtime(config.replace({"rate": 2 * RATE}), mech, log, options=_options())
    with pytest.raises(DeviceError, match="recorded at"):
        run_realtime(config.replace({"rate": RATE / 2}), mech, log, options=_options())
    with pytest.raises(ConfigError, match="the Python backend"):  # (a law the compiled loop does not cover)
        run_realtime(config, mech.clone(backend="python"), log, options=_options())
    with pytest.raises(ConfigError, match="one law"):
        run_realtime(config.replace({"control": "both"}), mech, log, options=_options())
    with pytest.raises(ConfigError, match="priority"):
        RealtimeConfig(priority=100)


def test_the_run_refuses_and_warns_as_simulate_coupled_does(recorded):
    """What simulate --mode coupled refuses (the drives' hold switched off) and warns about (a
    negative gain, a rate below twice a filter's cut-off), check_run refuses and warns about too."""
    config, mech, samples, _, info = recorded
    log = LogDevice(samples, info, RATE)
    no_hold = config.replace({"device": {"zero_order_hold": False}})
    for run in (lambda: check_run(no_hold, mech, log), lambda: simulate(no_hold, mech)):
        with pytest.raises(ConfigError, match="zero_order_hold = false is a replay idealisation"):
            run()
    with pytest.warns(HapticWarning, match="negative gain K_p = -0.5"):
        check_run(config.replace({"controller": {"kp": -0.5}}), mech, log)
    with pytest.warns(HapticWarning, match="sensor.bandwidth is 200 Hz"):
        check_run(config.replace({"sensor": {"bandwidth": 200.0}}), mech, log)


# ---------------------------------------------------------------------------- a plugin device
@pytest.fixture(scope="module")
def plugin(tmp_path_factory):
    """tests/data/still_device.c compiled against haptic_device.h (a C compiler needed)."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    out = tmp_path_factory.mktemp("plugin") / "still.so"
    subprocess.run([compiler, "-shared", "-fPIC", "-O2", f"-I{include_dir()}", "-o", str(out),
                    str(ROOT / "tests/data/still_device.c")], check=True)
    return out


def _still(plugin, mech, log, **options):
    args = {"mechanism": mech.model.name, "joints": ",".join(mech.independent_joints),
            "axes": ",".join(mech.task.axes), "q": ",".join(repr(x) for x in mech.home.tolist()), "log": str(log),
            **options}
    return PluginDevice(plugin, ";".join(f"{k}={v}" for k, v in args.items()))


def _log(path) -> dict:
    out = {}
    for line in Path(path).read_text().splitlines():
        key, *values = line.split()
        out[key] = [float(v) for v in values]
    return out


def test_a_device_that_goes_silent_is_stopped_within_its_timeout(plugin, tmp_path):
    mech = Mechanism.default()
    config = _config(duration=1.0, rate=RATE)
    device = _still(plugin, mech, tmp_path / "log.txt", silent_after=50)
    assert device.info.name == "still" and device.info.max_rate == 1000.0
    result = run_realtime(config, mech, device, options=_options(device_timeout=0.004))
    stop = result.stop
    assert stop["name"] == "device_timeout" and stop["period"] == 50, stop
    assert "did not answer" in stop["reason"] and "4 ms" in stop["reason"]
    detected = stop["detected_at"]
    assert 50 / RATE + 0.004 <= detected < 50 / RATE + 0.004 + 0.05  # (at the timeout, give or take the load)
    assert stop["zero_after_detection"] <= 1.0 / RATE
    log = _log(tmp_path / "log.txt")
    assert log["last_index"] == [50.0] and log["last_tau"] == [0.0] * mech.n_ind  # the zero command, last
    assert log["writes"] == [51.0] and log["disabled_at"] == [49.0] and log["enabled_at"] == [0.0]


def test_missed_deadlines_beyond_their_bound_stop_the_run(plugin, tmp_path):
    """Each write takes 2.5 ms, past the 2 ms window of a 250 Hz period: the fourth late period
    in a row (bound 3) stops the run."""
    mech = Mechanism.default()
    device = _still(plugin, mech, tmp_path / "log.txt", slow_write_us=2500)
    result = run_realtime(_config(duration=1.0, rate=RATE), mech, device, options=_options(max_misses=3))
    assert result.stop["name"] == "missed_deadlines" and result.stop["period"] == 3, result.stop
    assert np.all(result.status[:4] == 2)
    assert result.statistics["misses"] == 4 and result.statistics["lateness_us"]["p50"] > 2500.0
    assert _log(tmp_path / "log.txt")["last_tau"] == [0.0] * mech.n_ind


def test_a_command_saturated_beyond_its_bound_stops_the_run(plugin, tmp_path):
    """Drives that follow 1 uN m at most: the law's first command already exceeds it; the sixth
    in a row (0.02 s at 250 Hz) stops the run before it is written."""
    mech = Mechanism.default()
    device = _still(plugin, mech, tmp_path / "log.txt", limit="1e-6")
    result = run_realtime(_config(duration=1.0, rate=RATE), mech, device, options=_options(max_saturated=0.02))
    assert result.stop["name"] == "saturated" and result.stop["period"] == 5, result.stop
    log = _log(tmp_path / "log.txt")
    assert log["writes"] == [6.0] and log["last_index"] == [5.0] and log["last_tau"] == [0.0] * mech.n_ind


def test_a_refused_affinity_is_a_warning_and_the_run_goes_on(plugin, tmp_path):
    mech = Mechanism.default()
    device = _still(plugin, mech, tmp_path / "log.txt")
    with pytest.warns(HapticWarning, match="without CPU affinity"):
        result = run_realtime(_config(duration=0.05, rate=RATE), mech, device, options=_options(cpu=1000))
    assert result.completed and result.setup["affinity"] is False


def test_a_plugin_that_cannot_open_is_one_error(plugin, tmp_path):
    with pytest.raises(DeviceError, match="unknown option colour"):
        PluginDevice(plugin, "colour=blue")
    with pytest.raises(DeviceError, match="cannot load"):
        PluginDevice(tmp_path / "none.so")


# ---------------------------------------------------------------------------- the CLI's bad input
@pytest.fixture(scope="module")
def log_folder(recorded, tmp_path_factory):
    """A result folder of a run against the recorded log (a log device replays it), one that
    skipped no period (a skipped period's sample is not recorded: a replay stops at its NaN; on a
    loaded machine the recording is made again, up to five times)."""
    config, mech, samples, _, info = recorded
    for _ in range(5):
        result = run_realtime(config, mech, LogDevice(samples, info, RATE), options=_options())
        if result.statistics["skipped"] == 0:
            break
    assert result.completed and result.statistics["skipped"] == 0, result.statistics
    folder = tmp_path_factory.mktemp("log") / "run"
    write_realtime_results(result, folder, plots=False)
    config_file = folder.parent / "config.toml"
    config_file.write_text(f'control = "closed"\nrate = {RATE}\n')
    return folder, config_file


@pytest.mark.parametrize(
    "args, message, code",
    [
        (["--rate", "2000"], "above what the log device declares (250 Hz)", 1),
        (["--urdf", str(ROOT / "examples/delta/delta.urdf"), "--loops", str(DELTA)], "'delta_haptic'", 1),
        (["--duration", "0"], "--duration", 2),
        (["--duration", "-1"], "--duration", 2),
        (["--control", "both"], "--control", 2),
    ],
)
def test_bad_input_is_one_line_before_anything_starts(log_folder, tmp_path, args, message, code):
    folder, config_file = log_folder
    out = tmp_path / "never"
    result = CliRunner().invoke(main, ["run", "--config", str(config_file), "--device", f"log:{folder}",
                                       "--out", str(out), *args])
    assert result.exit_code == code, result.output
    assert message in result.output and result.output.count("\n") == 1, result.output
    assert result.output.startswith("Error:") and not out.exists()


def _bad_model(kind, folder):
    """A --model folder that is wrong in one way: missing, invalid, or of another mechanism."""
    if kind == "missing":
        return folder / "none"
    write_identified_model(folder, Mechanism.default())
    if kind == "a negative mass":
        data = json.loads((folder / "model.json").read_text())
        data["parameters"]["motor_left.m"] = -1.0
        (folder / "model.json").write_text(json.dumps(data))
    return folder


@pytest.mark.parametrize(
    "kind, args, message",
    [
        ("missing", [], "none"),
        ("a negative mass", [], "motor_left.m must be > 0 kg"),
        ("another mechanism", ["--urdf", str(ROOT / "examples/delta/delta.urdf"), "--loops", str(DELTA)],
         "the identified model is of joints"),
    ],
)
def test_a_bad_model_is_one_line_before_anything_starts(tmp_path, kind, args, message):
    """haptic run --model: a missing folder, an invalid model.json, a model of the default device
    given for the delta: one line, exit 1, no folder written and no device started (its shared
    memory port would be named after this process)."""
    model, out = _bad_model(kind, tmp_path / "model"), tmp_path / "never"
    result = CliRunner().invoke(main, ["run", "--device", "sim", "--control", "closed", "--duration", "0.5", "--out",
                                       str(out), "--model", str(model), *args])
    assert result.exit_code == 1, result.output
    assert result.output.startswith("Error:") and result.output.count("\n") == 1, result.output
    assert message in result.output and not out.exists()
    assert not any(p.startswith(f"haptic-pin-{os.getpid()}-") for p in os.listdir("/dev/shm"))


def test_a_log_run_through_the_cli_writes_its_folder(log_folder, tmp_path):
    folder, config_file = log_folder
    out = tmp_path / "replay"
    result = CliRunner().invoke(main, ["run", "--config", str(config_file), "--device", f"log:{folder}",
                                       "--out", str(out), "--no-plots", "--max-misses", "1000", "--device-timeout",
                                       "0.05"])
    assert result.exit_code == 0, result.output
    assert "closed loop at 250 Hz on the log device" in result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["device"]["name"] == "log"
    # the watchdog's bounds given are the run's parameters: its summary.json repeats them
    assert summary["parameters"]["realtime"] == {**summary["parameters"]["realtime"], "max_misses": 1000,
                                                 "device_timeout": 0.05}
    assert load_config(out / "summary.json").realtime.max_misses == 1000
    recorded = np.load(folder / "timeseries.npz")["tau_command"]
    replayed = np.load(out / "timeseries.npz")
    ok = replayed["status"] == 1
    np.testing.assert_array_equal(replayed["tau_command"][ok][:20], recorded[ok][:20])


# ---------------------------------------------------------------------------- nothing allocated
_COUNTED_RUN = """
import json, sys, numpy as np
from haptic_pin import Mechanism
from haptic_pin.device import DeviceInfo, LogDevice
from haptic_pin.realtime import RealtimeConfig, run_realtime
from haptic_pin.simulation import SimulationConfig
data = np.load(sys.argv[1])
mech = Mechanism.default()
config = SimulationConfig().replace({"mode": "coupled", "control": "closed", "rate": %r,
                                     "session": {"duration": 0.4}}).replace(json.loads(sys.argv[2]))
info = DeviceInfo("simulated", mech.model.name, mech.independent_joints, mech.task.axes, 1e4, 0.5,
                  (np.inf,) * 5, frozenset({"wrench"}))
samples = {k: data[k] for k in ("q", "v", "a", "wrench", "flags")}
result = run_realtime(config, mech, LogDevice(samples, info, %r), options=RealtimeConfig(lock_memory=False))
print(result.stop["name"], result.statistics["commanded"], result.statistics["allocations"])
"""


@pytest.mark.parametrize("overrides", [{}, {"controller": {"inertia": "observer", "bias_cutoff": 0.5}, "passivity": {
    "mode": "axis", "axes": ["x", "y"], "bias_margin": False}}], ids=["the law", "with its elements"])
def test_the_loop_allocates_nothing_from_its_first_period_to_its_last(recorded, tmp_path, overrides):
    """The law's thread under a counting allocator (tests/data/count_malloc.c preloaded): no
    allocation between period 0 and the end, the law's ticks included (with the passivity layer
    and both observers too)."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    shim = tmp_path / "count_malloc.so"
    subprocess.run([compiler, "-shared", "-fPIC", "-O2", "-o", str(shim), str(ROOT / "tests/data/count_malloc.c")],
                   check=True)
    _, _, samples, _, _ = recorded
    np.savez(tmp_path / "samples.npz", **samples)
    env = {**os.environ, "LD_PRELOAD": str(shim)}
    out = subprocess.run([sys.executable, "-c", _COUNTED_RUN % (RATE, RATE), str(tmp_path / "samples.npz"),
                          json.dumps(overrides)],
                         env=env, capture_output=True, text=True, cwd=tmp_path, check=True)
    name, commanded, allocations = out.stdout.split()
    assert name == "completed" and int(commanded) > 50, out.stdout
    assert allocations == "0", out.stdout
    # (and the count is real: without the shim there is none)
    assert run_realtime(*recorded[:2], LogDevice(samples, recorded[4], RATE),
                        options=_options()).statistics["allocations"] is None


def test_deadline_statistics_count_late_and_skipped_periods_and_time_only_commands():
    """Six periods of 1 ms: on time, late (0.7 ms after its instant, window 0.5 ms), skipped,
    on time, on time, stopped. Jitter only between consecutive commands."""
    from haptic_pin.realtime.stats import deadline_statistics

    T = 1e-3
    release = np.arange(6) * T
    written = release + np.array([100e-6, 700e-6, np.nan, 50e-6, 60e-6, np.nan])
    times = {"release": release, "wake": release + 10e-6, "ready": release + 20e-6, "computed": release + 25e-6,
             "written": written}
    stats = deadline_statistics(times, np.array([1, 2, 3, 1, 1, 4]), T, 0.5 * T)
    assert stats["commanded"] == 4 and stats["skipped"] == 1 and stats["stopped"] == 1
    assert stats["misses"] == 2 and stats["miss_fraction"] == 2 / 5
    lateness = np.array([100.0, 700.0, 50.0, 60.0])
    assert stats["lateness_us"]["max"] == pytest.approx(700.0)
    assert stats["lateness_us"]["p50"] == pytest.approx(np.percentile(lateness, 50))
    assert stats["jitter_us"]["max"] == pytest.approx(600.0)  # (periods 0-1; 3-4: 10 us; none across the skip)
    assert stats["jitter_us"]["p50"] == pytest.approx(np.percentile([600.0, 10.0], 50))
    assert stats["compute_us"]["p50"] == pytest.approx(5.0) and stats["wake_latency_us"]["max"] == pytest.approx(10.0)
