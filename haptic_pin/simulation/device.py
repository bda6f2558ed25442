"""The simulated device and its instruments: drives, friction, encoders, force/torque sensor.

The device differs from the controller's model by the parameters of
:class:`~haptic_pin.config.DeviceConfig` (masses, friction, drive gains, current
limit). Joint-side quantities: tau = N K_T i for a current i = K_amp u (u the command [V]), the
friction of each drive tau_f = N c tanh(v / v_s) + N^2 b v (c, b at the motor shaft).

Effects the identified model does not have (each off by default): Stribeck friction, the static
level f_s = c + s above the Coulomb level c decaying over v_st,
tau_f = N (c + s exp(-(v / v_st)^2)) tanh(v / v_s) + N^2 b v; cogging, a detent torque the
motor takes, tau_cog = N A sin(p N q) (p periods per motor revolution, N q the motor angle), the
gradient of the potential (A / p) (1 - cos(p N q)); and a drive's compliance, a spring k (and a
damper d) between the rotor and the joint (the coupled loop then carries the rotor's own angle,
:class:`~haptic_pin.simulation.coupled.CoupledLoop`).

Wrenches are in task coordinates ([N] world x, y; [N m] tool frame), shape (5,).
"""

from __future__ import annotations

import numpy as np

from ..config import DeviceConfig, EncoderConfig, SensorConfig
from ..encoder import joint_counts, joint_resolution
from ..kernel_types import kernel_struct

__all__ = ["Drives", "ForceSensor", "JointEstimator", "instruments"]


def instruments(actuators, config, rng: np.random.Generator, quantise: bool = True, gain=None, phase=0.0):
    """The device's drives, encoders and F/T sensor of a :class:`SimulationConfig` (its
    per-joint values in the order of ``actuators``: ``config.for_joints``), at its control rate:
    (:class:`Drives`, :class:`JointEstimator`, :class:`ForceSensor`); ``rng`` draws the sensor's
    noise; ``quantise`` and ``phase`` as :class:`JointEstimator`'s, ``gain`` as :class:`Drives`'."""
    period = 1.0 / config.rate
    drives = Drives(actuators, config.device, gain)
    estimator = JointEstimator(config.encoder, drives.ratio, period, quantise, phase)
    return drives, estimator, ForceSensor(config.sensor, period, rng)


def _effect(values, n: int) -> np.ndarray:
    """A per-joint effect's values, shape (n,): all zeros (the default, "none") of any length
    stand for none on each of the n joints."""
    out = np.asarray(values, dtype=float)
    return np.zeros(n) if out.shape != (n,) and not np.any(out) else out


class Drives:
    """The amplifiers and motors of the independent joints, as built (true gains) and as modelled.

    Args:
        actuators: the controller's :class:`~haptic_pin.sidecar.Actuator` per independent joint.
        config: the device's imperfections.
        gain: the real drives' joint torque per commanded torque [-], shape (n_ind,), in place of
            the config's torque-constant and amplifier scales (its error taken as the torque
            constant's: the current limit stays the config's); None: the config's.
    """

    def __init__(self, actuators, config: DeviceConfig, gain=None):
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
        self.delay = int(config.delay)
        """Command delay [control periods]."""
        # Eq. 7 folded into per-tick constants: the controller commands u = tau / (K_T K_amp N)
        # with its model's constants [V]; the amplifier gives i = K_amp' u, clipped to +-I_peak;
        # the motor and capstan give N K_T' i (primes: the real device's values)
        peak_voltage = self.peak_current / self.amplifier_gain
        self._peak_demand = peak_voltage * self.nominal_gain  # torque demand at the current limit
        self._demand_gain = self.torque_per_amp * self.amplifier_gain / self.nominal_gain
        if gain is not None:
            self._demand_gain = np.broadcast_to(np.asarray(gain, dtype=float), self.ratio.shape).copy()
            self.torque_per_amp = self._demand_gain * self.nominal_gain / self.amplifier_gain
        self._inverse_velocity = 1.0 / self.friction_velocity
        self.stribeck = _effect(config.stribeck_friction, len(actuators)) * self.ratio
        """s = f_s - c at the joint [N m], shape (n_ind,)."""
        self.stribeck_velocity = float(config.stribeck_velocity)
        self.has_stribeck = bool(np.any(self.stribeck))
        self.cogging_amplitude = _effect(config.cogging_torque, len(actuators)) * self.ratio
        """N A at the joint [N m], shape (n_ind,)."""
        self.cogging_frequency = float(config.cogging_periods) * self.ratio
        """p N: cogging periods per joint radian x 2 pi [1/rad], shape (n_ind,)."""
        self.has_cogging = bool(np.any(self.cogging_amplitude))
        self.stiffness = _effect(config.joint_stiffness, len(actuators))
        """k of each drive between its rotor and its joint [N m/rad], shape (n_ind,) (0: rigid)."""
        self.damping = np.where(self.stiffness > 0, _effect(config.joint_damping, len(actuators)), 0.0)
        """d in parallel with k [N m s/rad], shape (n_ind,) (0 where rigid)."""
        self.has_compliance = bool(np.any(self.stiffness > 0))
        self._has_friction = bool(np.any(self.coulomb) or np.any(self.viscous) or self.has_stribeck)
        self.has_friction = self._has_friction

    def kernel_params(self):
        """The drives for the compiled loop (``haptic_pin._kernel.DriveParams``, src/loop_params.hpp):
        the demand at the current limit and the true gain per joint, the friction (the Stribeck,
        cogging and compliance effects are not in it: ``kernel_loop.unsupported_plant`` refuses them)."""
        return kernel_struct("DriveParams", peak_demand=self._peak_demand, demand_gain=self._demand_gain,
                             coulomb=self.coulomb, viscous=self.viscous,
                             friction_velocity=float(self.friction_velocity), has_friction=self._has_friction)

    @property
    def peak_demand(self) -> np.ndarray:
        """The torque demand at which each amplifier reaches its current limit [N m], shape
        (n_ind,) (inf without saturation): larger demands are clipped to it."""
        return self._peak_demand.copy()

    def apply(self, tau_ind: np.ndarray) -> tuple[np.ndarray, bool]:
        """The real drives' joint torques [N m] for the controller's demand tau_ind [N m], shape
        (n_ind,), and whether any amplifier hit its current limit."""
        clipped = np.minimum(np.maximum(tau_ind, -self._peak_demand), self._peak_demand)
        return self._demand_gain * clipped, bool((clipped != tau_ind).any())

    def friction(self, v_ind: np.ndarray) -> np.ndarray:
        """Joint-side friction torque opposing v_ind [N m], shape (n_ind,) (or (N, n_ind))."""
        if not self._has_friction:
            return np.zeros_like(v_ind)
        if self.has_stribeck:
            level = self.coulomb + self.stribeck * np.exp(-((v_ind / self.stribeck_velocity) ** 2))
            return level * np.tanh(v_ind * self._inverse_velocity) + self.viscous * v_ind
        return self.coulomb * np.tanh(v_ind * self._inverse_velocity) + self.viscous * v_ind

    def cogging(self, q_ind: np.ndarray) -> np.ndarray:
        """The cogging torque the motors take at joint angles q_ind [N m], N A sin(p N q), shape
        of q_ind ((n_ind,) or (N, n_ind)); zeros without cogging."""
        if not self.has_cogging:
            return np.zeros_like(q_ind)
        return self.cogging_amplitude * np.sin(self.cogging_frequency * q_ind)

    def viscous_friction(self, v_ind: np.ndarray) -> np.ndarray:
        """The viscous part of :meth:`friction` [N m], shape (n_ind,)."""
        return self.viscous * v_ind

    def coulomb_friction(self, v_ind: np.ndarray) -> np.ndarray:
        """The Coulomb part of :meth:`friction`, c tanh(v / v_s) [N m], shape (n_ind,)."""
        return self.coulomb * np.tanh(v_ind * self._inverse_velocity)

    def coulomb_slope(self, v_ind: np.ndarray) -> np.ndarray:
        """d(Coulomb friction)/dv [N m s/rad], shape (n_ind,): c / v_s near v = 0."""
        x = np.minimum(np.abs(v_ind) / self.friction_velocity, 350.0)  # cosh overflows past ~710
        return self.coulomb / self.friction_velocity / np.cosh(x) ** 2

    def friction_potential(self, v_ind: np.ndarray) -> np.ndarray:
        """The friction's potential per joint, P(v) = c v_s log cosh(v / v_s) + b v^2 / 2
        [N m rad/s], shape (n_ind,): dP/dv is :meth:`friction`, and P is convex, which makes the
        implicit friction step of the coupled simulation a minimisation with one solution."""
        y = v_ind * self._inverse_velocity
        log_cosh = np.logaddexp(y, -y) - np.log(2.0)
        out = self.coulomb * self.friction_velocity * log_cosh + 0.5 * self.viscous * v_ind**2
        if self.has_stribeck:  # (not convex: the friction falls from f_s to c; see the friction step)
            out = out + self.stribeck * self._stribeck_potential(np.abs(v_ind))
        return out

    def _stribeck_potential(self, w: np.ndarray) -> np.ndarray:
        """int_0^w exp(-(u / v_st)^2) tanh(u / v_s) du for w >= 0 [rad/s], the Gaussian's closed
        form (erf) less int_0^w exp(-(u / v_st)^2) (1 - tanh(u / v_s)) du, whose integrand is
        below 1e-17 beyond 20 v_s: 40-point Gauss-Legendre over [0, min(w, 20 v_s)]."""
        from scipy.special import erf

        v_st, v_s = self.stribeck_velocity, self.friction_velocity
        gauss = 0.5 * np.sqrt(np.pi) * v_st * erf(w / v_st)
        x, weights = np.polynomial.legendre.leggauss(40)
        top = np.minimum(w, 20.0 * v_s)
        u = 0.5 * top[..., None] * (x + 1.0)
        deficit = np.exp(-((u / v_st) ** 2)) * (1.0 - np.tanh(u / v_s))
        return gauss - 0.5 * top * (deficit @ weights)

    def friction_slope(self, v_ind: np.ndarray) -> np.ndarray:
        """d(friction)/dv [N m s/rad], shape (n_ind,): steep near v = 0 (c / v_s), which makes an
        explicit integrator unstable; the coupled simulation treats this part implicitly."""
        x = np.minimum(np.abs(v_ind) / self.friction_velocity, 350.0)  # cosh overflows past ~710
        if self.has_stribeck:  # d/dv of (c + s E) tanh(v / v_s), E = exp(-(v / v_st)^2)
            E = np.exp(-((v_ind / self.stribeck_velocity) ** 2))
            level = self.coulomb + self.stribeck * E
            falling = (-2.0 * self.stribeck * E * v_ind / self.stribeck_velocity**2
                       * np.tanh(v_ind / self.friction_velocity))
            return level / self.friction_velocity / np.cosh(x) ** 2 + falling + self.viscous
        return self.coulomb / self.friction_velocity / np.cosh(x) ** 2 + self.viscous


class JointEstimator:
    """What the controller knows of the joints: quantised angles, velocity and acceleration by
    first-order-filtered backward differences. With zero counts it passes the true state through.

    Args:
        config: counts per motor revolution and filter cut-offs.
        ratio: drive ratio per joint (joint counts = motor counts x ratio), shape (n_ind,).
        period: sampling period T [s].
        quantise: False keeps the filters but reads the angles unrounded (the small-signal
            model of the encoders that a linear analysis uses).
        phase: where the count boundaries lie [counts], shape (n_ind,) or a scalar, in [0, 1):
            the reading is (round(q / r + phase) - phase) r, r the resolution (0: a count centred
            on q = 0). A real encoder's zero (an index pulse, a homing pose) puts its grid
            anywhere against the joint's angle.
    """

    def __init__(self, config: EncoderConfig, ratio: np.ndarray, period: float, quantise: bool = True,
                 phase=0.0):
        counts = joint_counts(config.counts_per_rev, ratio)
        self.quantised = quantise
        self.exact = bool(np.all(counts == 0))
        self.resolution = joint_resolution(counts)
        """Joint angle per count [rad], shape (n_ind,) (0: exact)."""
        self._partly_exact = bool(np.any(counts == 0)) and not self.exact
        self._counts_per_rad = np.where(counts > 0, counts / (2.0 * np.pi), 1.0)
        self._rad_per_count = np.where(counts > 0, self.resolution, 1.0)
        self.phase = np.broadcast_to(np.asarray(phase, dtype=float), counts.shape).copy()
        """The count grid's offset [counts], shape (n_ind,) (see the class docstring)."""
        self.period = period
        self.alpha_v = float(np.exp(-2.0 * np.pi * config.velocity_cutoff * period))
        self.alpha_a = float(np.exp(-2.0 * np.pi * config.acceleration_cutoff * period))
        self._gain_v = (1.0 - self.alpha_v) / period  # filter weight of the raw difference
        self._gain_a = (1.0 - self.alpha_a) / period
        self.q = self.v = self.a = None

    def kernel_params(self):
        """The encoders for the compiled loop (``haptic_pin._kernel.EncoderParams``): the count
        grid, the filters' poles and weights (the grid's phase is not in it: ``kernel_loop``
        refuses a loop with one)."""
        return kernel_struct(
            "EncoderParams", exact=self.exact, quantised=bool(self.quantised), partly_exact=self._partly_exact,
            counts_per_rad=self._counts_per_rad, rad_per_count=self._rad_per_count, resolution=self.resolution,
            alpha_v=self.alpha_v, alpha_a=self.alpha_a, gain_v=self._gain_v, gain_a=self._gain_a,
        )

    def quantise(self, q: np.ndarray) -> np.ndarray:
        """Encoder reading of joint angles q [rad] (exact where the resolution is 0)."""
        if not self.quantised:
            return q
        if self.phase.any():
            measured = (np.round(q * self._counts_per_rad + self.phase) - self.phase) * self._rad_per_count
        else:
            measured = np.round(q * self._counts_per_rad) * self._rad_per_count
        if self._partly_exact:
            measured = np.where(self.resolution > 0, measured, q)
        return measured

    def update(self, q: np.ndarray, v: np.ndarray, a: np.ndarray):
        """One sample: the true (q, v, a) of the device in, the estimate (q, v, a) out.

        v_k = alpha_v v_(k-1) + (1 - alpha_v) (q_k - q_(k-1)) / T, and the same for a from v.
        """
        if self.exact:
            return q, v, a
        q_meas = self.quantise(q)
        if self.q is None:  # start at rest at the first reading
            self.q, self.v, self.a = q_meas, np.zeros_like(q), np.zeros_like(q)
            return q_meas, self.v, self.a
        v_new = self.alpha_v * self.v + self._gain_v * (q_meas - self.q)
        self.a = self.alpha_a * self.a + self._gain_a * (v_new - self.v)
        self.q, self.v = q_meas, v_new
        return q_meas, v_new, self.a

    def along(self, q: np.ndarray, v: np.ndarray, a: np.ndarray):
        """:meth:`update` over a whole motion from a fresh start (the filters as one recursion
        each, scipy's ``lfilter``): the estimates (q, v, a), shapes (N, n_ind) like the inputs.
        Leaves the estimator as after the last sample."""
        if self.exact:
            return q, v, a
        from scipy.signal import lfilter  # (scipy.signal costs ~0.5 s to import: only when used)

        q_meas = self.quantise(q)
        # v_k = alpha_v v_(k-1) + gain_v (q_k - q_(k-1)), from v_0 = 0 (and the same for a from v)
        v_est = lfilter([self._gain_v], [1.0, -self.alpha_v], np.diff(q_meas, axis=0, prepend=q_meas[:1]), axis=0)
        a_est = lfilter([self._gain_a], [1.0, -self.alpha_a], np.diff(v_est, axis=0, prepend=v_est[:1]), axis=0)
        self.q, self.v, self.a = q_meas[-1], v_est[-1], a_est[-1]
        return q_meas, v_est, a_est


class ForceSensor:
    """Six-axis F/T sensor at the tool (its five task components): bias, white noise, then a
    first-order low-pass filter, sampled every ``period``, delivered ``config.delay`` periods late.

    Args:
        config: noise std, bias, bandwidth.
        period: T [s].
        rng: numpy Generator for the noise (seeded by the run).
    """

    def __init__(self, config: SensorConfig, period: float, rng: np.random.Generator, block: int = 4096):
        self.noise = np.asarray(config.noise, dtype=float)
        self.bias = np.asarray(config.bias, dtype=float)
        bandwidth = config.bandwidth
        self.alpha = 0.0 if not np.isfinite(bandwidth) else float(np.exp(-2.0 * np.pi * bandwidth * period))
        self.rng = rng
        self.state = None
        self.delay = int(config.delay)
        """Reading delay [periods]: :meth:`read` returns the filter's output of ``delay`` reads before."""
        self.pending = []
        """The filter's outputs not delivered yet, oldest first (``delay`` of them once started)."""
        self._noisy = bool(np.any(self.noise))
        self._block = block
        self._draws = np.empty((0, len(self.noise)))
        self._next = 0

    @property
    def noisy(self) -> bool:
        """Whether the readings carry white noise (any noise std > 0)."""
        return self._noisy

    def kernel_params(self, n_task: int):
        """The sensor for the compiled loop (``haptic_pin._kernel.SensorParams``): the bias on
        the ``n_task`` rows and the low-pass pole (the noise is drawn here, :meth:`white`; the
        reading delay is not in it: ``kernel_loop`` refuses it)."""
        return kernel_struct("SensorParams", bias=np.broadcast_to(self.bias, (n_task,)), alpha=float(self.alpha))

    def _white(self) -> np.ndarray:
        """Next white-noise sample (drawn in blocks: the same stream, fewer calls)."""
        if self._next == len(self._draws):
            self._refill()
        self._next += 1
        return self._draws[self._next - 1]

    def _refill(self) -> None:
        self._draws = self.noise * self.rng.standard_normal((self._block, len(self.noise)))
        self._next = 0

    def white(self, n: int) -> np.ndarray:
        """The next n white-noise samples [N, N m], shape (n, n_task): those the next n
        :meth:`read` calls would add (the same stream; the compiled loop takes them beforehand)."""
        out = np.empty((n, len(self.noise)))
        done = 0
        while done < n:
            if self._next == len(self._draws):
                self._refill()
            take = min(n - done, len(self._draws) - self._next)
            out[done : done + take] = self._draws[self._next : self._next + take]
            self._next += take
            done += take
        return out

    def read(self, wrench: np.ndarray) -> np.ndarray:
        """The reading [N, N m], shape (5,), of the wrench the device applies to the hand."""
        raw = wrench + self.bias
        if self._noisy:
            raw += self._white()
        if self.state is None or self.alpha == 0.0:
            self.state = raw
        else:
            self.state = self.alpha * (self.state - raw) + raw
        if self.delay:  # the reading of ``delay`` reads before (the first one until then)
            if not self.pending:
                self.pending = [self.state] * self.delay
            self.pending.append(self.state)
            return self.pending.pop(0)
        return self.state
