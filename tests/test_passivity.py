"""The passivity layer's observer and controller (haptic_pin.passivity) against closed forms:
the zero-order-hold spring's energy (Colgate & Schenkel's b > kT/2), a first-order filter's
phantom energy, the bias and quantisation terms of the drift bound, and the samples the
controller cannot keep passive; the damper analysis (haptic_pin.stability.damper) against
finite differences of the linearised loop."""

import numpy as np
import pytest

from haptic_pin import ConfigError
from haptic_pin.passivity import PassivityConfig, PassivityLayer
from haptic_pin.taskspace import TASK_AXES

T = 1e-3
JAC = np.eye(5)


def _layer(**config):
    kwargs = {k: config.pop(k) for k in ("sensor_bandwidth", "bias_bound", "resolution", "delay") if k in config}
    delay = kwargs.pop("delay", 0)
    return PassivityLayer(PassivityConfig(mode="port", axes=("x",), **config), T, delay, **kwargs)


def _zoh_spring(k=2000.0, amplitude=0.01, frequency=3.0, n=3000):
    """A tool moving x = A sin(w t) against a virtual spring whose command F[n] = -k x[n] is held
    over [t_n, t_n+1] and read at the period's end: the reading at t_n is F[n-1]. Returns x (n,)
    and the readings (n,), and the exact energy put into the device up to each t_n: the held
    force times the displacement over its period, -sum F[n-1] (x[n] - x[n-1])."""
    t = np.arange(n) * T
    x = amplitude * np.sin(2 * np.pi * frequency * t)
    held = -k * x
    reading = np.concatenate(([held[0]], held[:-1]))
    exact = np.concatenate(([0.0], np.cumsum(-reading[1:] * np.diff(x))))
    return x, reading, exact


def _run(layer, x, reading, wrench=None):
    energy, bound, shortfall = [], [], []
    for k in range(len(x)):
        f = np.zeros(5) if wrench is None else wrench[k]
        layer.apply(f, np.array([reading[k], 0, 0, 0, 0]), JAC, np.array([x[k], 0, 0, 0, 0]))
        energy.append(layer.energy[0])
        bound.append(layer.bound)
        shortfall.append(layer.shortfall)
    return np.array(energy), np.array(bound), np.array(shortfall)


def test_observer_reads_the_zero_order_hold_springs_energy_exactly():
    """The held command and the displacement over its period: the observer's sum is the exact
    energy of the ZOH spring (Ryu, Kim & Hannaford 2004, IEEE TRA 20(4): the held force times the
    displacement is the continuous-time energy), to rounding. Over whole cycles it is the
    sampled spring's activity, -(k T / 2) int v^2 dt: the negative damping kT/2 that a device's
    physical damping must exceed (Colgate & Schenkel 1997, J. Robotic Systems 14(1)). The
    trapezoid of consecutive readings (the former observer) reads twice that: it pairs each
    displacement with a force a period older on average."""
    k = 2000.0
    x, reading, exact = _zoh_spring(k)
    energy, _, _ = _run(_layer(observer_cutoff=np.inf, energy_margin=1e3), x, reading)
    np.testing.assert_allclose(energy, exact, rtol=0, atol=1e-15)
    v = np.diff(x) / T
    closed_form = -(k * T / 2) * np.sum(v**2) * T  # 9 whole cycles of 3 Hz in 3 s (x back at 0)
    assert energy[-1] == pytest.approx(closed_form, rel=0.01)
    trapezoid = np.concatenate(([0.0], np.cumsum(-0.5 * (reading[1:] + reading[:-1]) * np.diff(x))))
    assert trapezoid[-1] == pytest.approx(2 * closed_form, rel=0.02)


@pytest.mark.slow
def test_sensor_filter_inverted_exactly_and_its_lag_reads_as_the_filter_s_phantom_damping():
    """The reading through the sensor's first-order filter y[n] = a y[n-1] + (1 - a) F[n]: the
    observer that inverts it reads the unfiltered energy to rounding; one that does not reads
    the spring more active by k tau int v^2 dt, tau = a T / (1 - a) the filter's lag (a lagging
    force on a spring is an active element: the phantom deficit of 0.5-1.8 mJ in 4 s on bone)."""
    k, bandwidth = 2000.0, 300.0
    x, reading, exact = _zoh_spring(k)
    a = np.exp(-2 * np.pi * bandwidth * T)
    y = np.empty_like(reading)
    y[0] = reading[0]
    for i in range(1, len(y)):
        y[i] = a * y[i - 1] + (1 - a) * reading[i]
    inverted, _, _ = _run(_layer(observer_cutoff=np.inf, energy_margin=1e3, sensor_bandwidth=bandwidth), x, y)
    np.testing.assert_allclose(inverted, exact, rtol=0, atol=1e-12)
    raw, _, _ = _run(_layer(observer_cutoff=np.inf, energy_margin=1e3, invert_sensor_filter=False,
                            sensor_bandwidth=bandwidth), x, y)
    tau = a * T / (1 - a)
    phantom = -k * tau * np.sum((np.diff(x) / T) ** 2) * T
    assert raw[-1] - exact[-1] == pytest.approx(phantom, rel=0.02)


@pytest.mark.slow
def test_bias_drift_is_the_bias_times_the_net_displacement_and_inside_the_bound():
    """A constant bias b on the reading adds exactly -b X[n] (X the net displacement, with the
    observer's filter or without it: the bias passes a unit-gain low-pass), and the bound's bias
    term is |b| |X| -- a function of where the tool is, not how long it moved."""
    x, reading, exact = _zoh_spring()
    x = x + np.linspace(0, 0.03, len(x))  # a drift of 3 cm on top of the oscillation
    bias = 0.05
    for cutoff in (np.inf, 100.0):
        clean, _, _ = _run(_layer(observer_cutoff=cutoff, energy_margin=1e3), x, reading)
        biased, bound, _ = _run(_layer(observer_cutoff=cutoff, energy_margin=1e3, bias_bound=[bias] * 5),
                                x, reading + bias)
        if cutoff == np.inf:
            np.testing.assert_allclose(biased - clean, -bias * (x - x[0]), rtol=0, atol=1e-14)
        assert np.all(np.abs(biased - clean) <= bound + 1e-15)
        assert bound[-1] == pytest.approx(bias * 0.03, rel=0.02)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.slow
def test_quantisation_drift_stays_inside_its_summation_by_parts_bound(seed):
    """Encoder counts of r: the observer's energy from the counted angles against its energy
    from the true ones (the same readings, noisy), two joints seen through a Jacobian: the
    difference stays within sum_j r_j / 2 (|C_j[n]| + |C_j[1]| + TV_j[n]) at every sample, and
    that bound is not loose by orders of magnitude (a quantiser's error is what it bounds)."""
    rng = np.random.default_rng(seed)
    n, r = 4000, np.array([2e-4, 3e-4])
    jac = np.array([[0.2, -0.05], [0.03, 0.15], [0, 0], [0, 0], [0, 0]])
    t = np.arange(n) * T
    q = np.column_stack((0.02 * np.sin(2 * np.pi * 1.3 * t), 0.015 * np.sin(2 * np.pi * 0.7 * t + 1.0)))
    q_counted = np.round(q / r) * r
    force = np.column_stack((-3000 * (jac @ q_counted.T)[:2].T, np.zeros((n, 3))))  # a wall on the counts
    force = force + rng.normal(scale=0.02, size=force.shape)
    differences, bounds = [], []
    for cutoff in (np.inf, 100.0):
        exact = PassivityLayer(PassivityConfig(mode="port", axes=("x", "y"), observer_cutoff=cutoff,
                                               energy_margin=1e3), T)
        counted = PassivityLayer(PassivityConfig(mode="port", axes=("x", "y"), observer_cutoff=cutoff,
                                                 energy_margin=1e3), T, resolution=r)
        for k in range(n):
            exact.apply(np.zeros(5), force[k], jac, q[k])
            counted.apply(np.zeros(5), force[k], jac, q_counted[k])
            differences.append(abs(counted.energy[0] - exact.energy[0]))
            bounds.append(counted.bound)
    differences, bounds = np.array(differences), np.array(bounds)
    assert np.all(differences <= bounds)
    assert differences.max() > 0.02 * bounds.max()


def test_samples_the_damping_cannot_make_passive_are_counted_with_their_shortfall():
    """An active damper F = +b v renders energy into the hand; with a damping limit far below b
    the controller cannot remove the deficit: every sample after the deficit crosses the margin
    is counted not passive, its shortfall is exactly the deficit left (E_exp + E_m + shortfall =
    0), and an unclipped controller leaves none. Where the port is still (v = 0) the deficit
    stays, counted too."""
    b, margin = 5.0, 1e-4
    x, _, _ = _zoh_spring(amplitude=0.005, frequency=2.0, n=2000)
    x = np.concatenate((x, np.full(200, x[-1])))  # then the tool stops
    for limit, expect_shortfall in ((0.5, True), (1e4, False)):
        layer = _layer(observer_cutoff=np.inf, velocity_cutoff=np.inf, energy_margin=margin,
                       damping_limit=[limit] * 5)
        reading = np.zeros(5)
        shortfalls, flagged_ok = [], True
        for k in range(len(x)):
            v = (x[k] - x[k - 1]) / T if k else 0.0
            rendered = layer.apply(np.array([b * v, 0, 0, 0, 0]), reading, JAC, np.array([x[k], 0, 0, 0, 0]))
            reading = rendered  # held, read at the period's end
            deficit_left = -(layer.expected[0] + margin)
            if layer.shortfall > 0:
                flagged_ok &= layer.shortfall == pytest.approx(deficit_left, rel=1e-9, abs=1e-18)
            else:
                flagged_ok &= deficit_left <= 1e-12 * max(1.0, abs(layer.expected[0]))
            shortfalls.append(layer.shortfall)
        shortfalls = np.array(shortfalls)
        assert flagged_ok
        if expect_shortfall:
            assert (shortfalls > 0).mean() > 0.5 and np.all(shortfalls[-200:] > 0)  # (still: nothing to damp along)
        else:
            assert not np.any(shortfalls[:-200] > 0)


def test_config_checks_the_new_fields():
    for bad in ({"observer_cutoff": 0.0}, {"observer_cutoff": float("nan")}, {"bias_bound": (-1.0,) * 5},
                {"invert_sensor_filter": 1}, {"velocity_cutoff_from_modes": "yes"}):
        with pytest.raises(ConfigError):
            PassivityConfig(mode="port", **bad)
    with pytest.raises(ConfigError, match="bias_bound has 3 values"):
        PassivityConfig(mode="port", bias_bound=(0.1,) * 3).for_task()
    from haptic_pin.simulation import SimulationConfig

    parsed = SimulationConfig().replace({"passivity": {"mode": "port", "bias_bound": [0.01] * 5, "bias_margin": False,
                                                       "observer_cutoff": 50.0, "velocity_cutoff_from_modes": True}})
    assert parsed.passivity.bias_bound == (0.01,) * 5 and parsed.passivity.observer_cutoff == 50.0
    layer = PassivityLayer(PassivityConfig(mode="axis", bias_bound=(0.1,) * 5), T, bias_bound=np.ones(5))
    np.testing.assert_allclose(layer.bias_bound, 0.1)  # the config's bound before the sensor's
    assert len(layer.columns(np.arange(5.0))) == len(TASK_AXES)


def test_windowed_bound_covers_the_windowed_drift():
    """With a window of W samples the observer forgets older energy, and its bound is the same
    bound over the window: the counted-angle energy stays within it of the exact one."""
    rng = np.random.default_rng(3)
    n, r = 3000, np.array([2e-4])
    jac = np.zeros((5, 1))
    jac[0, 0] = 0.2
    q = 0.03 * np.sin(2 * np.pi * 1.1 * np.arange(n) * T)[:, None]
    counted_q = np.round(q / r) * r
    force = np.zeros((n, 5))
    force[:, 0] = -2000 * 0.2 * counted_q[:, 0] + rng.normal(scale=0.02, size=n)
    config = PassivityConfig(mode="port", axes=("x",), window=0.5, observer_cutoff=100.0, energy_margin=1e3)
    exact, counted = PassivityLayer(config, T), PassivityLayer(config, T, resolution=r)
    for k in range(n):
        exact.apply(np.zeros(5), force[k], jac, q[k])
        counted.apply(np.zeros(5), force[k], jac, counted_q[k])
        assert abs(counted.energy[0] - exact.energy[0]) <= counted.bound


# ---------------------------------------------------------------- in the coupled simulation

BONE_PASSIVE = "docs/bone_passive.toml"
LIGHT_GRIP = {"stiffness": [75.0, 75.0, 0.025, 0.1875, 0.1875], "damping": [1.0, 1.0, 2.5e-4, 2.5e-3, 2.5e-3]}


def _bone(**overrides):
    from pathlib import Path

    from haptic_pin.config import load_config

    config = load_config(Path(__file__).resolve().parents[1] / BONE_PASSIVE).replace({"session": {"duration": 2.0}})
    return config.replace(overrides) if overrides else config


def _negative_damping(config, b=3.0):
    """The tissue's x, y damping made -b [N s/m]: an active virtual environment (the config's
    checker refuses a negative damping; the environment object takes it)."""
    import dataclasses

    env = dataclasses.replace(config.environment)
    object.__setattr__(env, "damping", (-b, -b) + tuple(config.environment.damping[2:]))
    env.__dict__.pop("_gains", None)
    return dataclasses.replace(config, environment=env)


def _assert_bounds_hold(loop):
    """The drift bound and the energy bound, at every sample: |E - E_true| <= B, and
    E_true >= -(margin + B + dissipation in flight + shortfall) (shortfall 0 where passive)."""
    record = loop.passivity
    energy, true = record["energy"].sum(axis=1), record["true_energy"].sum(axis=1)
    in_flight = record["expected"].sum(axis=1) - energy
    assert np.all(np.abs(energy - true) <= record["bound"])
    assert np.all(true >= -(record["margin"] + record["bound"] + in_flight + record["shortfall"]))
    summary = loop.passivity_metrics()
    assert summary["drift_within_bound"] and summary["not_passive_samples"] == int(np.sum(record["shortfall"] > 0))
    return summary


@pytest.mark.slow
def test_bounds_hold_on_bone_with_two_periods_of_delay():
    """docs/bone_passive.toml's law and layer, 2 s of the default session, every imperfection on,
    the command two periods late (predicted unstable: a 17 Hz mode). The observer's drift stays
    inside its bound and the true port energy inside the energy bound at every sample; over these
    2 s the device is passive at the port (the simulator's truth) and the layer lets it be: it
    damps under 10 % of the samples and no drive saturates (the former observer damped 30-43 %
    for phantom deficits over 10 s: docs/guide/passivity.md)."""
    from haptic_pin import Mechanism
    from haptic_pin.simulation import simulate

    loop = simulate(_bone(device={"delay": 2}), Mechanism.default()).loops["closed_loop"]
    summary = _assert_bounds_hold(loop)
    assert summary["true_min_energy"] > -1e-4
    assert summary["active_fraction"] < 0.1 and not loop.saturated.any()


@pytest.mark.slow
def test_bounds_hold_on_bone_with_a_light_grip_as_at_a_quarter_of_the_step():
    """docs/bone_passive.toml's law and layer, 2 s of the default session, every imperfection on,
    the light grip (the hand's stiffness and damping / 4, where the law alone limit-cycles), at
    the default step and at 4x its substeps (the reference). In both the observer's drift stays
    inside its bound and the true port energy inside the energy bound at every sample; the limit
    cycle starts in the last 0.3 s, the device gives the hand ~1.3 mJ (more than the layer's
    margin) and the layer, damping under 10 % of the samples, stops it, no drive saturating.
    The default step gives what the reference gives to 0.3 mJ (1.43 against 1.32 mJ; the
    converged runs, 16-64 substeps with either friction split, 1.21-1.43 mJ:
    benchmarks/bench_friction_split.py). This test asserted the device passive here (-0.2 uJ):
    the Lie split's at the default step, where a joint held by its friction crept and dissipated;
    that split gives 1.2-1.3 mJ at 2, 4, 16, 32 and 64 substeps (-0.2 uJ again at 8)."""
    from haptic_pin import Mechanism
    from haptic_pin.simulation import simulate

    config = _bone(hand=LIGHT_GRIP)
    summaries = []
    for substeps in (config.substeps, 4 * config.substeps):
        loop = simulate(config.replace({"substeps": substeps}), Mechanism.default()).loops["closed_loop"]
        summary = _assert_bounds_hold(loop)
        assert 0.0 < summary["active_fraction"] < 0.1 and not loop.saturated.any()
        assert summary["true_min_energy"] < -config.passivity.energy_margin  # (the layer acted on a deficit)
        summaries.append(summary)
    default, resolved = summaries
    assert default["true_min_energy"] == pytest.approx(resolved["true_min_energy"], abs=3e-4)


@pytest.mark.slow
def test_bounds_hold_and_the_layer_takes_out_what_a_negative_virtual_damping_injects():
    """The tissue's damping at -3 N s/m on x, y: the law alone (the layer observing, never
    acting) gives the hand energy -- the true port energy falls by ~b int v^2 -- while with the
    layer it stays within the energy bound, and the observer within its drift bound."""
    from haptic_pin import Mechanism
    from haptic_pin.simulation import simulate

    mech = Mechanism.default()
    config = _negative_damping(_bone())  # (a config with it cannot be re-validated: changes go first)
    idle = simulate(_negative_damping(_bone(passivity={"energy_margin": 1e3})), mech).loops["closed_loop"]
    injected = -idle.passivity_metrics()["true_min_energy"]
    layered = simulate(config, mech).loops["closed_loop"]
    summary = _assert_bounds_hold(layered)
    assert injected > 20 * max(1e-4, -summary["true_min_energy"])
    assert summary["active_fraction"] > 0.1


# ---------------------------------------------------------------- the damper against the analysed modes

def test_damper_sensitivity_is_the_eigenvalues_derivative_in_the_damping():
    """d|z|/db of the unstable mode (first-order perturbation, left and right eigenvectors)
    against central differences of |z| of the linearised loop A(k, b) over b."""
    from haptic_pin import Mechanism
    from haptic_pin.stability.damper import damper_modes
    from haptic_pin.stability.predictive import linearise

    mech = Mechanism.default()
    config = _bone(device={"delay": 2})
    (mode,) = [m for m in damper_modes(config, mech, cutoffs=(30.0,)) if m.frequency > 5]
    lin, _ = linearise(config.replace({"passivity": {"mode": "off"}, "encoder": {"velocity_cutoff": 30.0}}), mech)

    def radius(b):
        z = np.linalg.eigvals(lin.matrix(lin.k0, b))
        return abs(z[np.argmin(np.abs(z - mode.abs_z * np.exp(2j * np.pi * mode.frequency * lin.period)))])

    h = 1e-3
    assert mode.sensitivity == pytest.approx((radius(lin.b0 + h) - radius(lin.b0 - h)) / (2 * h), rel=1e-4)
    assert mode.sensitivity < 0 and 16 < mode.frequency < 18


@pytest.mark.slow
def test_choose_velocity_cutoff_holds_the_delay_mode_and_says_when_none_can():
    """Two periods of delay: the 17 Hz mode is held by a few N s/m along the filter chosen.
    With K_p = 3 the force loop's own 155 Hz delay mode is unstable too: no velocity filter
    lets a damper within the layer's limit hold it (its damping would have to exceed 100 N s/m,
    or feeds it): it is named as not held, while the 17 Hz mode still is."""
    from haptic_pin import Mechanism
    from haptic_pin.stability.damper import choose_velocity_cutoff

    mech = Mechanism.default()
    cutoff, held, not_held = choose_velocity_cutoff(_bone(device={"delay": 2}), mech)
    assert cutoff is not None and not not_held and [round(m.frequency) for m in held] == [17]
    assert held[0].hold < 3.0
    cutoff, held, not_held = choose_velocity_cutoff(_bone(device={"delay": 2}, controller={"kp": 3.0}), mech)
    assert cutoff is not None and [round(m.frequency) for m in held] == [17]
    assert not_held and all(150 < m.frequency < 160 and m.hold > 100.0 for m in not_held)


@pytest.mark.slow
def test_simulate_chooses_the_damper_filter_from_the_modes_and_warns_of_those_it_cannot_hold():
    """velocity_cutoff_from_modes on a loop whose force loop has an unstable 155 Hz delay mode:
    the run goes, and a one-line warning names that mode as out of the damper's reach."""
    from haptic_pin import Mechanism
    from haptic_pin.exceptions import HapticWarning
    from haptic_pin.simulation import simulate

    config = _bone(device={"delay": 2}, controller={"kp": 3.0}, session={"duration": 0.1},
                   passivity={"velocity_cutoff_from_modes": True})
    with pytest.warns(HapticWarning, match=r"cannot hold the loop's unstable mode\(s\) 15[0-9] Hz"):
        simulate(config, Mechanism.default())
