"""Time-domain passivity: a passivity observer and controller as a layer on any force law
(Hannaford & Ryu 2002, "Time-domain passivity control of haptic interfaces", IEEE TRA 18(1)).

The port is the tool, where the hand meets the device. The *observer* sums, every sample, the
energy the user puts into the device (and through it into the virtual environment),

    E[n] = E[n-1] - (F_T[n] + F_T[n-1]) / 2 . dx[n]      per task axis, or summed ("port"),

with F_T the wrench the device applies to the hand (the force/torque sensor's readings at the
ends of the last period) and dx = J (q[n] - q[n-1]) the tool's displacement over it from the
encoder angles (world [dx, dy], tool-frame rotation) — a displacement, not a filtered velocity:
the observer sums the power of a reactive exchange (a spring pushed in and out), and a filter's
phase lag of a few degrees would read more energy than the wall makes. A passive
device never gives back more than it received: E >= 0. When E < 0 the *controller* adds a
damping wrench that dissipates the excess within the sample,

    alpha = -E / (T |v|^2)   (clipped to the damping limit),   F <- F - alpha v,   E <- E + T alpha |v|^2,

so that the device looks passive at the port whatever the law and the virtual environment do
(sampling, delay, a stiff wall, a lagging estimate). It needs no model. Its cost is
transparency: the added damping is a force error the user feels; :attr:`PassivityLayer.added`
records it. A window (``window`` [s]) lets the observer forget energy older than that (the
"windowed" observer: old stored energy does not hide new active behaviour); 0 keeps it all.

The layer is nonlinear (it switches on E < 0): the predictive analysis leaves it out (the loop's
small-signal behaviour is the law's while E >= 0); the nonlinear simulation shows its effect.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .environment import FULL_SCALE
from .exceptions import ConfigError

__all__ = ["PASSIVITY_MODES", "PassivityConfig", "PassivityLayer"]

PASSIVITY_MODES = ("off", "axis", "port")

_REFERENCE_SPEED = np.array([0.1, 0.1, 1.0, 1.0, 1.0])  # [m/s, rad/s]


@dataclass(frozen=True)
class PassivityConfig:
    """The passivity layer's parameters (the ``[passivity]`` table of a config)."""

    mode: str = "off"
    """"off", "axis" (an observer and a damper per task axis) or "port" (one observer of the
    total energy, the damping along the velocity)."""
    window: float = 0.0
    """Observer window [s]: energy older than this is forgotten (0: the whole history)."""
    damping_limit: tuple[float, ...] = tuple(float(x) for x in FULL_SCALE / _REFERENCE_SPEED)
    """Largest added damping per axis [N s/m, N s/m, N m s/rad x 3]: the full-scale wrench at
    0.1 m/s and 1 rad/s (the drives' current limit bounds what can be rendered anyway)."""

    def __post_init__(self):
        if self.mode not in PASSIVITY_MODES:
            raise ConfigError(f"passivity.mode must be one of {', '.join(PASSIVITY_MODES)}, got {self.mode!r}",
                              "passivity.mode")
        if not (np.isfinite(self.window) and self.window >= 0):
            raise ConfigError(f"passivity.window must be >= 0 s, got {self.window}", "passivity.window")
        limit = np.asarray(self.damping_limit, dtype=float)
        if limit.shape != (5,) or not np.all(np.isfinite(limit)) or np.any(limit < 0):
            raise ConfigError("passivity.damping_limit must be five finite values >= 0", "passivity.damping_limit")


class PassivityLayer:
    """The observer and controller at run time (see the module docstring).

    Args:
        config: :class:`PassivityConfig`.
        period: control period T [s].
    """

    def __init__(self, config: PassivityConfig, period: float):
        self.config = config
        self.period = period
        self.per_axis = config.mode == "axis"
        self.limit = np.asarray(config.damping_limit, dtype=float)
        self.window = int(round(config.window / period)) if config.window > 0 else 0
        self.reset()

    def reset(self) -> None:
        self.energy = np.zeros(5 if self.per_axis else 1)
        """Observed energy [J] per axis (or one for the port)."""
        self._history = []  # the last ``window`` power samples (windowed observer)
        self._q = self._f = None  # the last sample's angles and reading
        self.added = np.zeros(5)
        """The damping wrench added at the last sample [N, N m], shape (5,)."""
        self.alpha = np.zeros(5)
        """The damping of the last sample [N s/m, N m s/rad], shape (5,)."""

    def apply(self, wrench: np.ndarray, f_sensor: np.ndarray, jacobian: np.ndarray, q_ind: np.ndarray) -> np.ndarray:
        """The wrench to render [N, N m], shape (5,): ``wrench`` plus the controller's damping.

        Args:
            wrench: what the law would render, shape (5,).
            f_sensor: the sensed wrench on the hand (the last reading), shape (5,).
            jacobian: task Jacobian at the measured angles, shape (5, n_ind).
            q_ind: the encoders' angles [rad], shape (n_ind,).
        """
        T = self.period
        if self._q is None:
            self._q, self._f = q_ind, f_sensor
        v_task = jacobian @ (q_ind - self._q) / T  # the displacement over the last period / T
        power = -0.5 * (f_sensor + self._f) * v_task  # into the device, per axis [W]
        self._q, self._f = q_ind, f_sensor
        if not self.per_axis:
            power = np.array([power.sum()])
        if self.window:
            self._history.append(power)
            if len(self._history) > self.window:
                self.energy = self.energy - T * self._history.pop(0)
        self.energy = self.energy + T * power
        alpha = np.zeros(5)
        if self.per_axis:
            active = (self.energy < 0) & (np.abs(v_task) > 1e-9)
            alpha[active] = np.minimum(-self.energy[active] / (T * v_task[active] ** 2), self.limit[active])
            dissipated = T * alpha * v_task**2
        else:
            speed2 = float(v_task @ v_task)
            if self.energy[0] < 0 and speed2 > 1e-18:
                alpha[:] = np.minimum(-self.energy[0] / (T * speed2), self.limit)
            dissipated = np.array([T * float(alpha @ (v_task**2))])
        self.energy = self.energy + dissipated
        if self.window and self._history:
            self._history[-1] = self._history[-1] + dissipated / T
        self.alpha = alpha
        self.added = -alpha * v_task
        return wrench + self.added
