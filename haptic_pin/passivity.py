"""Time-domain passivity: a passivity observer and controller as a layer on any force law
(Hannaford & Ryu 2002, "Time-domain passivity control of haptic interfaces", IEEE TRA 18(1)),
with the observer's drift bounded and the samples it cannot keep passive counted.

**The port** is the tool, where the hand meets the device, restricted to the task rows named in
``axes`` (e.g. ["x", "y"] for a wall; every row of the device's
:class:`~haptic_pin.taskspace.TaskSpace` by default). Energy is counted positive *into* the
device: a passive device never gives back more than it received, E(t) >= -E_0 for a constant E_0.

**The observer** sums, every sample n (period T), the energy the hand puts into the device,

    E[n] = E[n-1] - F_o[n] . dx_o[n],     dx_o[n] = J(q_m[n]) (q_o[n] - q_o[n-1]),

per task axis ("axis") or summed ("port"), with

* F[n] the sensor's reading of the wrench on the hand with its first-order filter inverted,
  F[n] = (y[n] - a y[n-1]) / (1 - a), a = exp(-2 pi f_s T) (``invert_sensor_filter``; f_s the
  sensor's bandwidth): a lagging force on a spring reads as an active element, by k tau int v^2,
  tau = a T / (1 - a);
* q_m the encoder angles and J the task Jacobian there (translations in world, rotations in the
  tool frame);
* F_o, q_o: F and q_m through the same first-order low-pass (``observer_cutoff``), a *matched*
  filter: a spring stays a spring through it, so a lossless exchange stays lossless and a lossy
  one sign-true (activity at f is read scaled by 1 / (1 + (f / f_o)^2)); it removes most of the
  drift that quantisation causes, for the rendered wrench reacts to every count;
* the pairing: the reading at the end of a period with the displacement over it. The drives hold
  each command over a period and the sensor reads at its end, so that reading is the first to
  carry the period's command: for a zero-order-held force the pair is the exact energy (Ryu, Kim
  & Hannaford 2004, IEEE TRA 20(4)), and a held spring reads its sampling activity k T / 2 int v^2
  (Colgate & Schenkel 1997). The hand's mass beyond the sensor takes its share of each command
  step at once, which a trapezoid of consecutive readings would pair half a period late (it reads
  a held spring twice as active; docs/guide/passivity.md has what that did on bone).

**The drift bound.** Against the true port energy E_true(t_n) = -int_0^t_n F_T . v_t dt (the
wrench on the hand times the tool's true velocity), what the observer still gets wrong is

* the sensor's bias b, which passes the unit-gain filters: it adds -b . X[n], X[n] = sum dx_o
  the net displacement, so |error| <= B_b[n] = sum_i b_max,i |X_i[n]| (``bias_bound``: the
  sensor's specified bias), bounded by where the tool is, not by how long it moved;
* encoder quantisation: q_m = q + e with |e_j| <= r_j / 2 (r_j a count at joint j), and the
  low-pass keeps |e_o| <= r_j / 2. With C[n] = J^T F_o[n] the port wrench's image per joint
  (summed over the port, or per axis), the error sum_n C[n] . (e_o[n] - e_o[n-1]) summed by
  parts is C[N] e_o[N] - C[1] e_o[0] - sum_{n<N} (C[n+1] - C[n]) . e_o[n], so
  |error| <= B_q[n] = sum_j r_j / 2 (|C_j[n]| + |C_j[1]| + TV_j[n]), TV_j the total variation of
  C_j (it grows with the wrench's changes, the sensor's noise among them: a worst case);
* not in the bound, second order in the sample: the Jacobian at the counted angle, the change of
  the wrench within a period that the hand's own stiffness and damping make (the pairing takes
  it at the period's end), and the matched filter's weighting of what is dissipated above f_o.
  The tests and ``benchmarks/bench_passivity.py`` measure them.

So |E[n] - E_true(t_n)| <= B[n] = B_b[n] + B_q[n] (:attr:`PassivityLayer.bound`), every sample,
given the sensor's filter and bias bound as configured and encoders that are ideal quantisers.
A windowed observer (``window``) bounds itself over its window the same way.

**The controller** adds a damping wrench when the energy it expects, E_exp = E + the dissipation
it has commanded that the observer cannot have measured yet, is below the margin,

    E_exp < -M[n],   M[n] = E_m + B_b[n] (with ``bias_margin``; E_m = ``energy_margin``),
    alpha = -(E_exp + M[n]) / (T |v_f|^2)   (clipped to the damping limit),   dF = -alpha v_f,

v_f the port velocity dx/T through a first-order low-pass (``velocity_cutoff``; chosen from the
loop's unstable modes with ``velocity_cutoff_from_modes``, :mod:`haptic_pin.stability.damper`).
The damping joins the law's *reference* F_des (:meth:`haptic_pin.control.OpenLoopController.command`),
so a closed force loop renders it; it reaches the port after the command delay d, the hold and
the sensor, so the commanded dissipation T alpha |v_f|^2 is counted in E_exp for ``d + 2``
samples, then left to the observer (counting it longer would count it twice). Unclipped, the
controller leaves E_exp = -M exactly. **Where it cannot** -- the damping limit binds, or the port
does not move -- the sample is *not passive*: the deficit left is its shortfall S[n]
(:attr:`PassivityLayer.shortfall`), counted in the run's summary, never hidden. At every sample

    E_true[n] >= -(M[n] + B[n] + D[n] + S[n]),   D[n] = E_exp[n] - E[n] (the dissipation in flight),

with S = 0 where passive: the device is passive at the port with the stated E_0.

**State** (per tick, explicit for a compiled port; n task rows, m = n ("axis") or 1 ("port"),
n_ind joints, d the delay): the last raw angles q_m and filtered angles q_o (n_ind each), the
last reading y and filtered wrench F_o (n each), the damper's filtered velocity v_f (n), the
observed energy E (m), the ring of commanded dissipations (d + 2, m), the net displacement X (n),
the per-joint wrench image C (m, n_ind), its first value |C[1]| and total variation TV
(m, n_ind); with a window of W samples, rings of the last W powers (W, m), X (W, n) and TV, |C|
(W, m, n_ind). Arithmetic: sums, products, absolute values, one division, a min.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from .exceptions import ConfigError
from .filters import low_pass_pole
from .kernel_types import kernel_struct
from .schema import Boolean, Name, NonNegative, PositiveOrInf, number, record
from .taskspace import PAPER_TASK

__all__ = ["PASSIVITY_MODES", "PassivityConfig", "PassivityLayer", "default_damping_limit"]

PASSIVITY_MODES = ("off", "axis", "port")

REFERENCE_SPEED = {"translation": 0.1, "rotation": 1.0}
"""The speeds at which the default damping limit renders the full scale [m/s, rad/s]."""


def default_damping_limit(task=PAPER_TASK) -> np.ndarray:
    """The largest added damping per task row by default [N s/m or N m s/rad], shape (n,): the
    row's full scale at 0.1 m/s (a translation) or 1 rad/s (a rotation)."""
    speed = np.array([REFERENCE_SPEED[r.kind] for r in task.rows])
    return task.full_scale / speed


@record
class PassivityConfig:
    """The passivity layer's parameters (the ``[passivity]`` table of a config)."""

    mode: Literal["off", "axis", "port"] = "off"
    """"off", "axis" (an observer and a damper per task axis) or "port" (one observer of the
    total energy on :attr:`axes`, the damping along the port velocity)."""
    window: number(ge=0, le=3600.0) = 0.0
    """Observer window [s]: energy older than this is forgotten (0: the whole history; at most 1 h)."""
    damping_limit: tuple[NonNegative, ...] | None = None
    """Largest added damping per task row [N s/m for a translation, N m s/rad for a rotation],
    one value per row; None: :func:`default_damping_limit`, the row's full-scale wrench at
    0.1 m/s or 1 rad/s (the drives' current limit bounds what can be rendered anyway)."""
    axes: tuple[Name, ...] | None = None
    """The task rows of the port (coordinate names of the device's task, e.g. "x", "rz"), distinct;
    the others are neither observed nor damped. None: every row."""
    velocity_cutoff: PositiveOrInf = 30.0
    """Cut-off [Hz] of the first-order low-pass on the port velocity the damper acts along
    (``inf``: the raw dx/T); see :attr:`velocity_cutoff_from_modes`."""
    velocity_cutoff_from_modes: Boolean = False
    """True: the simulation chooses :attr:`velocity_cutoff` from the loop's unstable modes
    (:func:`haptic_pin.stability.damper.choose_velocity_cutoff`: the lowest cut-off that holds
    them with little damping), and warns of those none can hold; :attr:`velocity_cutoff` stays
    when there is none it can hold."""
    observer_cutoff: PositiveOrInf = 100.0
    """Cut-off [Hz] of the observer's matched first-order low-pass, applied alike to its wrench
    and to the encoder angles (inf: none). It keeps a lossless exchange lossless and a lossy one
    sign-true, reads activity at f scaled by 1 / (1 + (f / f_o)^2), and removes most of the
    drift that encoder quantisation causes (the rendered wrench reacts to each count)."""
    energy_margin: number(ge=0, le=1e3) = 0.0
    """[J] The controller acts on the deficit beyond this: E_exp < -energy_margin (0: the
    textbook controller). The observer's error is bounded apart (:attr:`PassivityLayer.bound`);
    a margin keeps the controller from damping the phantom deficits inside it."""
    bias_margin: Boolean = True
    """The controller also allows the deficit the sensor's bias could explain, the bias term of
    the drift bound |b| . |X| (it depends on where the tool is, not on how long it moved): it
    acts on E_exp < -(energy_margin + |b| . |X|). False: on E_exp < -energy_margin."""
    invert_sensor_filter: Boolean = True
    """Undo the force sensor's first-order filter in the observer (its bandwidth is the
    simulated sensor's): its lag reads a spring as active. False: the reading as it comes."""
    bias_bound: tuple[NonNegative, ...] | None = None
    """The sensor's bias the drift bound allows per task row [N, N m]; None: the magnitude of
    the configured sensor's bias (its specification)."""

    def __post_init__(self):
        for key in ("damping_limit", "bias_bound"):
            if getattr(self, key) is not None and not getattr(self, key):
                raise ConfigError("must be finite values >= 0, one per task row", key)
        if self.axes is not None and (not self.axes or len(set(self.axes)) != len(self.axes)):
            raise ConfigError(f"must be distinct task row names, got {list(self.axes)}", "axes")

    def for_task(self, task=PAPER_TASK) -> tuple[np.ndarray, np.ndarray]:
        """The port's rows and damping limits on a device's task: (mask, limit), shape (n,) each
        (limit [N s/m, N m s/rad], zero off the port).

        Raises:
            ConfigError: ``axes`` names a row the task does not have, or ``damping_limit`` or
                ``bias_bound`` has not one value per task row.
        """
        axes = task.axes if self.axes is None else self.axes
        unknown = [a for a in axes if a not in task.axes]
        if unknown:
            raise ConfigError(f"passivity.axes names {unknown}, not rows of the device's task ({', '.join(task.axes)})",
                              "passivity.axes")
        for key in ("damping_limit", "bias_bound"):
            value = getattr(self, key)
            if value is not None and len(value) != task.n:
                raise ConfigError(f"passivity.{key} has {len(value)} values for the task's {task.n} rows "
                                  f"({', '.join(task.axes)})", f"passivity.{key}")
        limit = default_damping_limit(task) if self.damping_limit is None else np.asarray(self.damping_limit)
        mask = np.array([axis in axes for axis in task.axes])
        return mask, np.where(mask, limit, 0.0)


def _smoothing(cutoff: float, period: float) -> float:
    """The gain 1 - exp(-2 pi f_c T) of a first-order low-pass at f_c [Hz] (1: none, f_c = inf)."""
    return 1.0 - low_pass_pole(cutoff, period)


class PassivityLayer:
    """The observer and controller at run time (see the module docstring).

    Args:
        config: :class:`PassivityConfig`.
        period: control period T [s].
        delay: the device's command delay [periods] (how long the damping takes to be measured).
        task: the device's :class:`~haptic_pin.taskspace.TaskSpace` (default: the paper's five rows).
        sensor_bandwidth: the force sensor's first-order cut-off [Hz] (inf: unfiltered), which
            the observer inverts (``config.invert_sensor_filter``).
        bias_bound: the sensor's bias per task row [N, N m], shape (n_task,), for the drift bound
            when ``config.bias_bound`` is None (None: zero).
        resolution: the encoders' joint angle per count [rad], shape (n_ind,), for the drift
            bound (None: exact encoders).

    Raises:
        ConfigError: as :meth:`PassivityConfig.for_task`.
    """

    def __init__(self, config: PassivityConfig, period: float, delay: int = 0, task=PAPER_TASK,
                 sensor_bandwidth: float = float("inf"), bias_bound=None, resolution=None):
        self.config = config
        self.period = period
        self.task = task
        self.per_axis = config.mode == "axis"
        self.mask, self.limit = config.for_task(task)
        self.window = int(round(config.window / period)) if config.window > 0 else 0
        self.in_flight_samples = int(delay) + 2
        self._smoothing = _smoothing(config.velocity_cutoff, period)
        self._observer_gain = _smoothing(config.observer_cutoff, period)
        invert = config.invert_sensor_filter and np.isfinite(sensor_bandwidth)
        self._sensor_pole = low_pass_pole(sensor_bandwidth, period) if invert else 0.0
        bias = config.bias_bound if config.bias_bound is not None else bias_bound
        bias = np.zeros(task.n) if bias is None else np.abs(np.asarray(bias, dtype=float))
        self.bias_bound = np.where(self.mask, bias, 0.0)
        """The bias the drift bound allows per task row [N, N m], zero off the port, shape (n_task,)."""
        self.resolution = None if resolution is None else np.asarray(resolution, dtype=float)
        """The encoders' joint angle per count [rad], shape (n_ind,), or None (exact)."""
        self.reset()

    def reset(self) -> None:
        """Forget everything: the next :meth:`apply` starts the observer."""
        n, m = self.task.n, (self.task.n if self.per_axis else 1)
        self.energy = np.zeros(m)
        """Observed energy [J] per axis (or one for the port): what the readings say."""
        self.expected = np.zeros(m)
        """The energy the controller expects once its last dampings are measured [J], shape (m,)."""
        self.bound = 0.0
        self.margin = self.config.energy_margin
        """The margin the controller allowed at the last sample [J] (summed over the columns)."""
        self.bias_term = np.zeros(m)
        """The bias part of :attr:`bound` per energy column [J], shape (m,)."""
        """The drift bound B[n] [J] (summed over the energy's columns): |E - E_true| <= B."""
        self.shortfall = 0.0
        """The deficit left after the last sample's damping [J] (> 0: not passive there)."""
        self.added = np.zeros(n)
        """The damping wrench added at the last sample [N, N m], shape (n_task,)."""
        self.alpha = np.zeros(n)
        """The damping of the last sample [N s/m, N m s/rad], shape (n_task,)."""
        self._q = self._q_filtered = self._y = self._f = None  # the last angles (raw, filtered), reading, wrench
        self._v_filtered = np.zeros(n)
        self._in_flight = np.zeros((self.in_flight_samples, m))  # ring of commanded dissipations [J]
        self._displacement = np.zeros(n)  # X: the net measured displacement [m, rad]
        self._image = self._image_first = self._variation = None  # C, |C[1]|, TV: (m, n_ind)
        self._tick = 0
        if self.window:
            self._power_ring = np.zeros((self.window, m))
            self._displacement_ring = np.zeros((self.window, n))
            self._variation_ring = self._image_ring = None  # (window, m, n_ind) on the first sample

    def kernel_params(self, n_ind: int):
        """The layer's constants for the compiled loop (``haptic_pin._kernel.PassivityParams``,
        src/law_elements.hpp); ``n_ind`` the joints (the resolution's size)."""
        return kernel_struct(
            "PassivityParams", period=float(self.period), per_axis=bool(self.per_axis), window=int(self.window),
            in_flight=int(self.in_flight_samples), smoothing=float(self._smoothing),
            observer_gain=float(self._observer_gain), sensor_pole=float(self._sensor_pole),
            energy_margin=float(self.config.energy_margin), bias_margin=bool(self.config.bias_margin),
            has_resolution=self.resolution is not None, mask=[bool(x) for x in self.mask], limit=self.limit,
            bias_bound=self.bias_bound, resolution=np.zeros(n_ind) if self.resolution is None else self.resolution,
        )

    _STARTED = ("q", "q_filtered", "y", "f")
    _IMAGE = ("image", "image_first", "variation")

    def kernel_state(self, n_ind: int) -> dict:
        """The layer's state (the module docstring's **State**) by name, as the compiled loop
        keeps it: arrays, with zeros and a 0/1 flag ("started", "has_image", "has_rings") for
        what is None here; ``n_ind`` the joints."""
        n, m, w = self.task.n, len(self.energy), self.window
        sizes = {"q": n_ind, "q_filtered": n_ind, "y": n, "f": n}
        out = {"started": float(self._q is not None), "has_image": float(self._image is not None),
               "has_rings": float(bool(w) and self._variation_ring is not None), "tick": float(self._tick)}
        for key in self._STARTED:
            value = getattr(self, "_" + key)
            out[key] = np.zeros(sizes[key]) if value is None else value
        for key in self._IMAGE:
            value = getattr(self, "_" + key)
            out[key] = np.zeros((m, n_ind)) if value is None else value
        out.update(v_filtered=self._v_filtered, energy=self.energy, expected=self.expected,
                   displacement=self._displacement, in_flight=self._in_flight, bias_term=self.bias_term,
                   added=self.added, alpha=self.alpha, bound=self.bound, margin=self.margin, shortfall=self.shortfall)
        rings = out["has_rings"]
        out.update(power_ring=self._power_ring if w else np.zeros(0),
                   displacement_ring=self._displacement_ring if w else np.zeros(0),
                   variation_ring=self._variation_ring if rings else np.zeros((w, m, n_ind)),
                   image_ring=self._image_ring if rings else np.zeros((w, m, n_ind)))
        return out

    def set_kernel_state(self, state: dict) -> None:
        """Set the state :meth:`kernel_state` names (flat arrays or lists of its sizes)."""
        a = {key: np.array(value, dtype=float).ravel() for key, value in state.items()}
        n, m, w = self.task.n, len(self.energy), self.window
        n_ind = len(a["q"])
        started, has_image, rings = (bool(a[key][0]) for key in ("started", "has_image", "has_rings"))
        for key in self._STARTED:
            setattr(self, "_" + key, a[key] if started else None)
        for key in self._IMAGE:
            setattr(self, "_" + key, a[key].reshape(m, n_ind) if has_image else None)
        self._v_filtered, self._displacement = a["v_filtered"], a["displacement"]
        self.energy, self.expected, self.bias_term, self.added, self.alpha = (
            a[key] for key in ("energy", "expected", "bias_term", "added", "alpha"))
        self._in_flight = a["in_flight"].reshape(self.in_flight_samples, m)
        self._tick = int(a["tick"][0])
        self.bound, self.margin, self.shortfall = (float(a[key][0]) for key in ("bound", "margin", "shortfall"))
        if w:
            self._power_ring = a["power_ring"].reshape(w, m)
            self._displacement_ring = a["displacement_ring"].reshape(w, n)
            self._variation_ring, self._image_ring = (
                a[key].reshape(w, m, n_ind) if rings else None for key in ("variation_ring", "image_ring"))

    @property
    def not_passive(self) -> bool:
        """Whether the last sample ended with a deficit the damping could not remove."""
        return self.shortfall > 0.0

    def columns(self, rows: np.ndarray) -> np.ndarray:
        """Per-row energies [J] (n_task,) as the observer's columns (m,): the port rows' sum, or
        each row (zero off the port)."""
        rows = np.where(self.mask, rows, 0.0)
        return rows if self.per_axis else np.array([rows.sum()])

    def apply(self, wrench: np.ndarray, f_sensor: np.ndarray, jacobian: np.ndarray, q_ind: np.ndarray) -> np.ndarray:
        """The wrench to render [N, N m], shape (n_task,): ``wrench`` plus the controller's damping.

        Args:
            wrench: what the law would render (its reference F_des), shape (n_task,).
            f_sensor: the sensed wrench on the hand (the last reading), shape (n_task,).
            jacobian: task Jacobian at the measured angles, shape (n_task, n_ind).
            q_ind: the encoders' angles [rad], shape (n_ind,).
        """
        T = self.period
        if self._q is None:  # the first sample: the observer starts here
            self._q, self._q_filtered, self._y, self._f = q_ind, q_ind, f_sensor, f_sensor
        f_hat = f_sensor
        if self._sensor_pole:  # the sensor's filter undone: y[n] = a y[n-1] + (1 - a) F[n]
            a = self._sensor_pole
            f_hat = (f_sensor - a * self._y) / (1.0 - a)
        b = self._observer_gain  # the observer's matched low-pass, on the wrench and the angles alike
        f_obs = self._f + b * (f_hat - self._f)
        q_filtered = self._q_filtered + b * (q_ind - self._q_filtered)
        dx_obs = np.where(self.mask, jacobian @ (q_filtered - self._q_filtered), 0.0)
        f_port = np.where(self.mask, f_obs, 0.0)
        power = self.columns(-f_port * dx_obs / T)  # into the device [W]: the period's end reading
        dx = np.where(self.mask, jacobian @ (q_ind - self._q), 0.0)  # the damper's displacement
        self._q, self._q_filtered, self._y, self._f = q_ind, q_filtered, f_sensor, f_obs
        self._bound_step(dx_obs, f_port, jacobian)
        self._v_filtered = self._v_filtered + self._smoothing * (dx / T - self._v_filtered)
        v_f = self._v_filtered
        if self.window:
            i = self._tick % self.window
            self.energy = self.energy - T * self._power_ring[i]
            self._power_ring[i] = power
        self.energy = self.energy + T * power
        expected = self.energy + self._in_flight.sum(axis=0)
        margin = self.config.energy_margin + (self.bias_term if self.config.bias_margin else 0.0)
        deficit = -(expected + margin)  # > 0: to dissipate
        alpha = np.zeros(self.task.n)
        if self.per_axis:
            active = (deficit > 0) & (np.abs(v_f) > 1e-9)
            alpha[active] = np.minimum(deficit[active] / (T * v_f[active] ** 2), self.limit[active])
            dissipation = T * alpha * v_f**2
        else:
            speed2 = float(v_f @ v_f)
            if deficit[0] > 0 and speed2 > 1e-18:
                alpha[:] = np.minimum(deficit[0] / (T * speed2), self.limit)
            dissipation = np.array([T * float(alpha @ (v_f**2))])
        self._in_flight[self._tick % self.in_flight_samples] = dissipation
        self._tick += 1
        self.margin = float(np.sum(margin))
        self.expected = expected + dissipation
        # unclipped, the dissipation equals the deficit (to rounding): what is left is the shortfall
        left = np.maximum(deficit - dissipation, 0.0)
        self.shortfall = float(np.where(left > 1e-9 * np.maximum(deficit, 0.0), left, 0.0).sum())
        self.alpha = alpha
        self.added = -alpha * v_f
        return wrench + self.added

    def _bound_step(self, dx: np.ndarray, f_port: np.ndarray, jacobian: np.ndarray) -> None:
        """Advance the drift bound B = B_bias + B_quantisation by one sample (module docstring):
        ``dx`` the observer's displacement and ``f_port`` its wrench on the port rows (n_task,)."""
        self._displacement = self._displacement + dx
        displacement = self._displacement
        quantised = self.resolution is not None and self._tick > 0  # (the first sample only starts)
        if quantised:
            image = f_port[:, None] * jacobian  # (n_task, n_ind): each port row's wrench per joint
            image = image if self.per_axis else image.sum(axis=0, keepdims=True)
            if self._image is None:  # C[1]: the by-parts sum starts at the first increment
                self._image_first, self._variation = np.abs(image), np.zeros_like(image)
            else:
                self._variation = self._variation + np.abs(image - self._image)
            self._image = image
        variation, first = self._variation, self._image_first
        if self.window:  # the same bound over the window, from the values W samples ago
            i = self._tick % self.window
            displacement = displacement - self._displacement_ring[i]
            self._displacement_ring[i] = self._displacement
            if quantised:
                if self._variation_ring is None:
                    self._variation_ring = np.zeros((self.window, *variation.shape))
                    self._image_ring = np.repeat(first[None], self.window, axis=0)
                if self._tick >= self.window:  # (|C[n-W]| + TV[n] - TV[n-W] >= its value at n-W+1)
                    variation, first = variation - self._variation_ring[i], self._image_ring[i].copy()
                self._variation_ring[i], self._image_ring[i] = self._variation, np.abs(self._image)
        self.bias_term = self.columns(self.bias_bound * np.abs(displacement))
        bound = float(self.bias_term.sum())
        if quantised:
            bound += float(((0.5 * self.resolution) * (np.abs(self._image) + first + variation)).sum())
        self.bound = bound
