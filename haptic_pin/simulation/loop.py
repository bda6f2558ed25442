"""The control loop as one object with declared state: the :class:`Loop` protocol and the one
factory :func:`build_loop` that assembles it from a configuration.

A loop is what the simulator iterates, the predictive analysis linearises and the real-time
runner ticks: the law (its model, environment, filters, memory), the true device with its drives,
encoders and F/T sensor, and the hand beyond the sensor. Its state at a tick boundary is one
vector laid out by :meth:`Loop.state_layout` (as Drake declares a system's state, or MuJoCo's
``mj_getState``): the device's (q, v, a), the encoders' filters, the law's reading, the commands
in the delay line, the law's memory. Two implementations keep the same contract and are tested
equal: :class:`~haptic_pin.simulation.coupled.CoupledLoop` (numpy, the readable reference) and
:class:`~haptic_pin.simulation.kernel_loop.CompiledLoop` (the same arithmetic in C++,
``haptic_pin._kernel``), which :func:`build_loop` returns where the kernel covers the law
(``backend="auto"``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..config import SimulationConfig, laws_of
from ..control import LAWS, make_law
from ..exceptions import ConfigError
from ..observer import law_observer
from ..passivity import PassivityLayer
from .coupled import CoupledLoop, coupled_hand
from .device import Drives, ForceSensor, JointEstimator
from .kernel_loop import CompiledLoop, unsupported

__all__ = ["BACKENDS", "Loop", "build_law", "build_loop", "law_seed", "passivity_layer", "small_signal_config"]

BACKENDS = ("auto", "compiled", "python")
"""``build_loop``'s backends: the compiled loop where the kernel covers the law ("auto"), always
("compiled": an error where it does not), or the Python reference."""


@runtime_checkable
class Loop(Protocol):
    """The coupled control loop with every state explicit (see the module docstring).

    Attributes read by the analysis: ``n`` (independent joints), ``period`` [s], ``substeps``,
    ``delay`` (periods), ``controller`` (the law), ``true_mech`` (the simulated device),
    ``drives``, ``estimator``, ``sensor``, ``hand``, and after :meth:`physics` the device's ``q``
    [rad], ``v`` [rad/s], ``a`` [rad/s^2] (n,) and ``last_wrench`` (n_task,) [N, N m].
    """

    def state_layout(self) -> dict:
        """{name: size} of :meth:`state_vector`, in order."""

    def state_vector(self) -> np.ndarray:
        """Every state at a tick boundary, shape (n_state,)."""

    def set_state_vector(self, x: np.ndarray) -> None:
        """Set every state from a vector laid out as :meth:`state_layout`."""

    def tick(self) -> np.ndarray:
        """Encoders, law, drives, delay line: the torque the drives hold over the next period [N m] (n,)."""

    def physics(self, tau_applied: np.ndarray, reference):
        """Device and hand over one period with ``tau_applied`` held; the sensor reads at its end."""

    def step(self, reference):
        """:meth:`tick` then :meth:`physics`: (tau [N m] (n,), F_T (n_task,), F_des (n_task,) or None, q at t_k)."""

    def set_environment(self, environment) -> None:
        """The law's virtual environment replaced (same class and task rows), the state kept."""


def small_signal_config(config: SimulationConfig) -> SimulationConfig:
    """The config of the small-signal loop the predictive analysis linearises: the sensor's noise,
    the drives' saturation and Coulomb friction off, the zero-order hold on (viscous friction, the
    filters, the delay and every gain kept)."""
    coulomb = config.device.coulomb_friction  # (per joint: a list, or a table by joint name)
    coulomb = {name: 0.0 for name in coulomb} if isinstance(coulomb, dict) else [0.0] * len(coulomb)
    changes = {"sensor": {"noise": [0.0] * config.axes},
               "device": {"saturation": False, "zero_order_hold": True, "coulomb_friction": coulomb}}
    return config.replace(changes)


def law_seed(config: SimulationConfig, law: str) -> np.random.SeedSequence:
    """The seed of ``law``'s sensor-noise stream in a run of ``config`` (one stream per law of
    :data:`~haptic_pin.control.LAWS`, spawned from ``config.seed``: a law's numbers do not depend
    on which other laws run beside it)."""
    return dict(zip(LAWS, np.random.SeedSequence(config.seed).spawn(len(LAWS))))[law]


def build_law(config: SimulationConfig, mech, law: str | None = None, *, model=None, environment=None,
              passivity: bool = True, torque_compensation=None):
    """The configured law ``law`` ("open", "closed"; default the config's last: "both" is the
    closed loop) on the controller's model.

    Args:
        config: checked against ``mech`` (``for_joints``, ``for_task``).
        mech: the device whose model the law uses (its task, its joints).
        model: the law's own model (default: a clone of ``mech``, with its own warm starts).
        environment: the virtual environment of F_des (default: the config's, on ``mech``'s task).
        passivity: False leaves the configured passivity layer out (the small-signal analysis).
        torque_compensation: see :func:`~haptic_pin.simulation.runner.simulate`.
    """
    law = laws_of(config)[-1] if law is None else law
    environment = config.environment.for_task(mech.task) if environment is None else environment
    layer = passivity_layer(config, mech) if passivity and config.passivity.mode != "off" else None
    return make_law(law, mech.clone() if model is None else model, environment, config.controller,
                    mech.task.full_scale, layer, torque_compensation, law_observer(config, mech))


def passivity_layer(config: SimulationConfig, mech):
    """The configured passivity layer, told what the instruments are: the sensor's filter (which
    its observer inverts) and bias (its drift bound), the encoders' resolution.

    Raises:
        ConfigError: ``velocity_cutoff_from_modes`` still set (the analysis chooses that filter,
            above this layer: :func:`~haptic_pin.simulation.runner.simulate` resolves it first).
    """
    if config.passivity.velocity_cutoff_from_modes:
        raise ConfigError("passivity.velocity_cutoff_from_modes must be resolved to a cut-off before the loop is "
                          "built (simulate does it)", "passivity.velocity_cutoff_from_modes")
    resolution = JointEstimator(config.encoder, Drives(mech.actuators, config.device).ratio, 1.0).resolution
    return PassivityLayer(config.passivity, 1.0 / config.rate, config.device.delay, mech.task,
                          sensor_bandwidth=config.sensor.bandwidth, bias_bound=np.abs(config.sensor.bias),
                          resolution=resolution)


def build_loop(config: SimulationConfig, mech, *, law: str | None = None, controller=None,
               small_signal: bool = False, gains: tuple[float, float] | None = None, backend: str = "auto",
               rng: np.random.Generator | None = None, start=None, substeps: int | None = None, true_mech=None,
               own_model: bool = False) -> Loop:
    """The coupled loop of ``config`` on the device ``mech``: what ``simulate`` runs in coupled
    mode, ``haptic run`` ticks and the predictive analysis linearises.

    Args:
        config: every parameter; checked against ``mech`` (per-joint tables, task rows).
        mech: the controller's model of the device; the simulated device is this model with
            ``config.device.mass_scale`` (or ``true_mech``).
        law: "open" or "closed" (default: the config's last law). controller: a law already
            built (:func:`build_law`; then ``law``, ``gains`` and ``own_model`` are not used).
        small_signal: the loop the predictive analysis linearises (:func:`small_signal_config`,
            the encoders' filters on exact angles, no passivity layer).
        gains: the translational stiffness and damping (k [N/m], b [N s/m]) of the law's
            environment (default: the config's).
        backend: one of :data:`BACKENDS`.
        rng: the sensor's noise stream (default: the law's stream of ``config.seed``,
            :func:`law_seed`; the small-signal loop's sensor is noiseless).
        start: (q, v, a) [rad, rad/s, rad/s^2] (n_ind,) each: the device there, law and
            instruments fresh (default: not started).
        substeps: physics steps per period (default: the config's).
        true_mech: the simulated device (default: ``mech.with_mass_scale(config.device.mass_scale)``).
        own_model: the law's model is ``mech`` itself (a copy the caller made), not a clone.

    Raises:
        ConfigError: an unknown backend, or "compiled" for a law the kernel does not cover (the
            message says what).
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}", "backend")
    config = config.for_joints(mech.independent_joints, mech.actuators).for_task(mech.task)
    if small_signal:
        config = small_signal_config(config)
    if controller is None:
        environment = config.environment.for_task(mech.task)
        if gains is not None:
            environment = environment.with_gains(*gains)
        controller = build_law(config, mech, law, model=mech if own_model else None, environment=environment,
                               passivity=not small_signal)
    period = 1.0 / config.rate
    drives = Drives(mech.actuators, config.device)
    estimator = JointEstimator(config.encoder, drives.ratio, period, **({"quantise": False} if small_signal else {}))
    if rng is None:
        rng = np.random.default_rng(0 if small_signal else law_seed(config, law or laws_of(config)[-1]))
    sensor = ForceSensor(config.sensor, period, rng)
    hand = coupled_hand(config, mech.task)  # the device's handle and the hand, beyond the sensor
    true_mech = mech.with_mass_scale(config.device.mass_scale) if true_mech is None else true_mech
    loop = CoupledLoop(controller, true_mech, drives, estimator, sensor, hand, period, substeps or config.substeps)
    if start is not None:
        loop.start(*start)
    if backend == "python":
        return loop
    reason = unsupported(loop, controller.environment)
    if reason is None:
        return CompiledLoop(loop, controller.environment)
    if backend == "compiled":
        raise ConfigError(f"the compiled loop does not run {reason}: use backend 'python' or 'auto'", "backend")
    return loop
