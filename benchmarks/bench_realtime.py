"""Deadlines of ``haptic run`` with the simulated device on this machine (a table, not a test).

    python benchmarks/bench_realtime.py                    # 60 s at 1 kHz and at 4 kHz
    python benchmarks/bench_realtime.py --duration 10 --rates 1000 4000 10000 --json out.json

Targets (issue 23): at 1 kHz for 60 s, deadline misses <= 0.1 % and p99 lateness <= 100 us;
at 4 kHz the same reported; the law's compute time per period <= 10 us (p99).

Each run is the default device's closed loop in coupled mode (every default imperfection on)
against the simulated device in its own process (its physics step per period is timed too: a
device slower than the period cannot keep the rate, whatever the law does): the law on the last
CPU, the device on the one before, both SCHED_FIFO where allowed, memory locked. The watchdog's
bounds are lifted (no bound on missed deadlines, a device timeout of 1 s): a run goes to its end
and counts its misses (a device that stalls for more than a period shows as skipped periods).
Beside each run: the machine's load averages before and after, and the share of the two CPUs
that other work and the hypervisor (steal) took during it, from /proc/stat. Beside the in-loop
compute time: the compiled law tick called back to back from Python, and the Python reference
loop's tick (``CoupledLoop.tick``), and Pinocchio's own cost of the dynamics terms the law needs
each period (``crba`` + ``nonLinearEffects`` on the open tree, called from Python).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from haptic_pin import Mechanism
from haptic_pin.device import SimulatedDevice
from haptic_pin.realtime import RealtimeConfig, default_cpus, run_realtime
from haptic_pin.simulation import SimulationConfig
from haptic_pin.simulation.runner import coupled_setup


def _cpu_times() -> np.ndarray:
    """/proc/stat's first line: user, nice, system, idle, iowait, irq, softirq, steal [jiffies]."""
    with open("/proc/stat") as f:
        return np.array([int(x) for x in f.readline().split()[1:9]], dtype=float)


def run(rate: float, duration: float) -> dict:
    config = SimulationConfig().replace({"mode": "coupled", "control": "closed", "rate": rate,
                                         "session": {"duration": duration}})
    mech = Mechanism.default()
    law_cpu, device_cpu = default_cpus()
    device = SimulatedDevice(config, mech, "closed", cpu=device_cpu, priority=70)
    options = RealtimeConfig(cpu=law_cpu, max_misses=10**9, device_timeout=1.0)
    load_before = os.getloadavg()
    before = _cpu_times()
    result = run_realtime(config, mech, device, options=options)
    delta = _cpu_times() - before
    total = delta.sum()
    stats = result.statistics
    return {
        "rate": rate,
        "duration": duration,
        "stop": result.stop["name"],
        "periods": stats["commanded"] + stats["skipped"],
        "misses": stats["misses"],
        "miss_percent": 100 * (stats["miss_fraction"] or 0.0),
        "skipped": stats["skipped"],
        "device_late": stats["device_late_commands"],
        "device_step_us": result.device_facts["step_us"],
        "device_overruns": result.device_facts["overruns"],
        "lateness_us": stats["lateness_us"],
        "wake_us": stats["wake_latency_us"],
        "jitter_us": stats["jitter_us"],
        "compute_us": stats["compute_us"],
        "deadline_us": stats["deadline_us"],
        "fifo": result.setup["fifo"],
        "locked": result.setup["locked_memory"],
        "load_before": list(load_before),
        "load_after": list(os.getloadavg()),
        "busy_percent": 100 * (1 - (delta[3] + delta[4]) / total) if total else None,
        "steal_percent": 100 * delta[7] / total if total else None,
    }


def hot_tick_us(n: int = 5000) -> float:
    """Median cost of the compiled law tick called back to back from Python (a nanobind call
    included, the caches warm), on the samples of a lockstep run of the device step: the
    figure beside the in-loop compute time, whose periods run after others' work."""
    from haptic_pin._kernel_chain import _kernel
    from haptic_pin.simulation.kernel_loop import CompiledLoop

    config = SimulationConfig().replace({"mode": "coupled", "control": "closed", "session": {"duration": n / 1000}})
    law_side = coupled_setup(config, Mechanism.default(), "closed", device=False)
    tick = _kernel.LawTick(CompiledLoop(law_side.loop, law_side.environment)._kernel)
    device_side = coupled_setup(config, Mechanism.default(), "closed")
    p, r, v = (np.ascontiguousarray(x) for x in device_side.reference)
    noise = device_side.loop.sensor.white(len(p))
    step = _kernel.DeviceStep(CompiledLoop(device_side.loop, device_side.environment)._kernel, p, r, v, noise, True)
    q, vel, acc, wrench, tau = np.zeros(5), np.zeros(5), np.zeros(5), np.zeros(5), np.zeros(5)
    row = np.zeros(step.row_width)
    flags = step.initial(q, vel, acc, wrench)
    costs = []
    for k in range(step.periods):
        t0 = time.perf_counter()
        tick.tick(q, vel, acc, wrench, flags, tau)
        costs.append(time.perf_counter() - t0)
        _, flags = step.step(k, tau, row, q, vel, acc, wrench)
    return 1e6 * float(np.median(costs))


def python_tick_us(n: int = 2000) -> float:
    """Median cost of the Python reference law tick (CoupledLoop.tick: encoders, law, drives) [us]."""
    config = SimulationConfig().replace({"mode": "coupled", "control": "closed", "session": {"duration": n / 1000}})
    setup = coupled_setup(config, Mechanism.default(), "closed")
    loop = setup.loop
    costs = []
    for _ in range(n):
        t0 = time.perf_counter()
        loop.tick()
        costs.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(costs))


def pinocchio_us(n: int = 5000) -> float:
    """Median cost of Pinocchio's crba + nonLinearEffects on the default device's open tree at
    its home pose, called from Python [us] (the closed-chain law does these and the loop closure,
    S and the task Jacobian besides)."""
    import pinocchio as pin

    mech = Mechanism.default()
    model = mech.model
    data = model.createData()
    q = mech.full_configuration(mech.home)
    v = np.full(model.nv, 0.1)
    costs = []
    for _ in range(n):
        t0 = time.perf_counter()
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, v)
        costs.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(costs))


def _loads(loads) -> str:
    return " ".join(f"{x:.2f}" for x in loads)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds per run")
    parser.add_argument("--rates", type=float, nargs="+", default=[1000.0, 4000.0])
    parser.add_argument("--json", help="also write the rows to this file")
    args = parser.parse_args()
    rows = [run(rate, args.duration) for rate in args.rates]
    reference, hot, pinocchio = python_tick_us(), hot_tick_us(), pinocchio_us()
    header = (f"{'rate':>6} {'s':>4} {'periods':>8} {'misses':>7} {'%':>7} {'skip':>5} {'dev.late':>8} "
              f"{'late p50':>8} {'p99':>7} {'p99.9':>8} {'max':>8} {'wake p99':>8} {'jit p99':>8} "
              f"{'comp p50':>8} {'p99':>6} {'max':>7} {'dev.step':>8} {'overrun':>7} {'FIFO':>4} "
              f"{'load before':>16} {'after':>16} "
              f"{'busy%':>5} {'steal%':>6}")
    print(header)
    for r in rows:
        late, comp = r["lateness_us"], r["compute_us"]
        print(f"{r['rate']:>6.0f} {r['duration']:>4.0f} {r['periods']:>8} {r['misses']:>7} {r['miss_percent']:>7.3f} "
              f"{r['skipped']:>5} {r['device_late']:>8} {late['p50']:>8.1f} {late['p99']:>7.1f} {late['p99.9']:>8.1f} "
              f"{late['max']:>8.1f} {r['wake_us']['p99']:>8.1f} {r['jitter_us']['p99']:>8.1f} {comp['p50']:>8.2f} "
              f"{comp['p99']:>6.2f} {comp['max']:>7.1f} {r['device_step_us']['mean']:>8.1f} "
              f"{r['device_overruns']:>7} {'yes' if r['fifo'] else 'no':>4} "
              f"{_loads(r['load_before']):>16} {_loads(r['load_after']):>16} "
              f"{r['busy_percent']:>5.0f} {r['steal_percent']:>6.1f}")
    deadlines = ", ".join(f"{r['deadline_us']:.0f}" for r in rows)
    print(f"(us; stop: {', '.join(r['stop'] for r in rows)}; dev.step: the simulated device's mean step, overrun: "
          f"its steps that ended after their period; deadline = its command window: {deadlines} us; "
          f"the compiled law tick called back to back from Python: {hot:.1f} us median; the Python reference "
          f"law tick CoupledLoop.tick: {reference:.1f} us median; Pinocchio's crba + nonLinearEffects on the open "
          f"tree: {pinocchio:.1f} us median)")
    for r in rows:  # the targets, read off the row (1 kHz: all three; other rates: reported against them)
        checks = [("misses", r["miss_percent"], 0.1, "%"), ("p99 lateness", r["lateness_us"]["p99"], 100.0, "us"),
                  ("compute p99", r["compute_us"]["p99"], 10.0, "us")]
        said = "; ".join(f"{name} {value:.3g} {unit} {'<=' if value <= bound else '>'} {bound:g} {unit}"
                         for name, value, bound, unit in checks)
        met = all(value <= bound for _, value, bound, _ in checks)
        print(f"targets at {r['rate']:.0f} Hz: {said}: {'met' if met else 'NOT met'} (load before "
              f"{_loads(r['load_before'])}, after {_loads(r['load_after'])})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": rows, "python_tick_us": reference, "hot_tick_us": hot, "pinocchio_us": pinocchio}, f,
                      indent=1)


if __name__ == "__main__":
    main()
