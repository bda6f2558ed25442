"""The simulated device and its instruments: drives, friction, encoders, force/torque sensor.

The device differs from the controller's model by the parameters of
:class:`~haptic_pin.simulation.config.DeviceConfig` (masses, friction, drive gains, current
limit). Joint-side quantities: tau = N K_T i for a current i = K_amp u (u the command [V]), the
friction of each drive tau_f = N c tanh(v / v_s) + N^2 b v (c, b at the motor shaft).

Wrenches are in task coordinates ([N] world x, y; [N m] tool frame), shape (5,).
"""

from __future__ import annotations

import numpy as np

from .config import DeviceConfig, EncoderConfig, SensorConfig

__all__ = ["Drives", "ForceSensor", "JointEstimator"]


class Drives:
    """The amplifiers and motors of the independent joints, as built (true gains) and as modelled.

    Args:
        actuators: the controller's :class:`~haptic_pin.model.Actuator` per independent joint.
        config: the device's imperfections.
    """

    def __init__(self, actuators, config: DeviceConfig):
        self.ratio = np.array([a.ratio for a in actuators])
        self.nominal_gain = np.array([a.joint_torque_per_volt for a in actuators])
        """K_T K_amp N of the controller's model [N m/V], shape (n_ind,)."""
        self.amplifier_gain = np.array([a.amplifier_gain for a in actuators]) * config.amplifier_gain_scale
        self.torque_per_amp = np.array([a.torque_constant * a.ratio for a in actuators]) * config.torque_constant_scale
        peak = np.array([a.peak_current for a in actuators])
        self.peak_current = peak if config.saturation else np.full(len(actuators), np.inf)
        self.coulomb = np.asarray(config.coulomb_friction) * self.ratio
        self.viscous = np.asarray(config.viscous_friction) * self.ratio**2
        self.friction_velocity = config.friction_velocity

    def command(self, tau_ind: np.ndarray) -> np.ndarray:
        """Controller side: u = (K_T K_amp N)^-1 tau with the model's constants [V] (Eq. 7)."""
        return tau_ind / self.nominal_gain

    def torque(self, u: np.ndarray) -> tuple[np.ndarray, bool]:
        """Device side: joint torques [N m] of the real drives for command u [V], and whether
        any amplifier hit its current limit."""
        current = self.amplifier_gain * u
        clipped = np.clip(current, -self.peak_current, self.peak_current)
        return self.torque_per_amp * clipped, bool(np.any(clipped != current))

    def friction(self, v_ind: np.ndarray) -> np.ndarray:
        """Joint-side friction torque opposing v_ind [N m], shape (n_ind,)."""
        return self.coulomb * np.tanh(v_ind / self.friction_velocity) + self.viscous * v_ind

    def friction_slope(self, v_ind: np.ndarray) -> np.ndarray:
        """d(friction)/dv [N m s/rad], shape (n_ind,): steep near v = 0 (c / v_s), which makes an
        explicit integrator unstable; the coupled simulation treats this part implicitly."""
        x = np.minimum(np.abs(v_ind) / self.friction_velocity, 350.0)  # cosh overflows past ~710
        return self.coulomb / self.friction_velocity / np.cosh(x) ** 2 + self.viscous


class JointEstimator:
    """What the controller knows of the joints: quantised angles, velocity and acceleration by
    first-order-filtered backward differences. With zero counts it passes the true state through.

    Args:
        config: counts per motor revolution and filter cut-offs.
        ratio: drive ratio per joint (joint counts = motor counts x ratio), shape (n_ind,).
        period: sampling period T [s].
    """

    def __init__(self, config: EncoderConfig, ratio: np.ndarray, period: float):
        counts = np.asarray(config.counts_per_rev) * ratio
        self.exact = bool(np.all(counts == 0))
        self.resolution = np.where(counts > 0, 2.0 * np.pi / np.where(counts > 0, counts, 1.0), 0.0)
        self.period = period
        self.alpha_v = float(np.exp(-2.0 * np.pi * config.velocity_cutoff * period))
        self.alpha_a = float(np.exp(-2.0 * np.pi * config.acceleration_cutoff * period))
        self.q = self.v = self.a = None

    def quantise(self, q: np.ndarray) -> np.ndarray:
        """Encoder reading of joint angles q [rad] (exact where the resolution is 0)."""
        r = self.resolution
        return np.where(r > 0, np.round(q / np.where(r > 0, r, 1.0)) * r, q)

    def update(self, q: np.ndarray, v: np.ndarray, a: np.ndarray):
        """One sample: the true (q, v, a) of the device in, the estimate (q, v, a) out."""
        if self.exact:
            return q, v, a
        q_meas = self.quantise(q)
        if self.q is None:  # start at rest at the first reading
            self.q, self.v, self.a = q_meas, np.zeros_like(q), np.zeros_like(q)
            return q_meas, self.v, self.a
        v_raw = (q_meas - self.q) / self.period
        v_new = self.alpha_v * self.v + (1.0 - self.alpha_v) * v_raw
        a_raw = (v_new - self.v) / self.period
        self.a = self.alpha_a * self.a + (1.0 - self.alpha_a) * a_raw
        self.q, self.v = q_meas, v_new
        return q_meas, v_new, self.a


class ForceSensor:
    """Six-axis F/T sensor at the tool (its five task components): bias, white noise, then a
    first-order low-pass filter, sampled every ``period``.

    Args:
        config: noise std, bias, bandwidth.
        period: T [s].
        rng: numpy Generator for the noise (seeded by the run).
    """

    def __init__(self, config: SensorConfig, period: float, rng: np.random.Generator):
        self.noise = np.asarray(config.noise, dtype=float)
        self.bias = np.asarray(config.bias, dtype=float)
        self.alpha = (
            0.0 if not np.isfinite(config.bandwidth) else float(np.exp(-2.0 * np.pi * config.bandwidth * period))
        )
        self.rng = rng
        self.state = None

    def read(self, wrench: np.ndarray) -> np.ndarray:
        """The reading [N, N m], shape (5,), of the wrench the device applies to the hand."""
        raw = wrench + self.bias
        if np.any(self.noise):
            raw = raw + self.noise * self.rng.standard_normal(5)
        if self.state is None or self.alpha == 0.0:
            self.state = raw
        else:
            self.state = self.alpha * self.state + (1.0 - self.alpha) * raw
        return self.state
